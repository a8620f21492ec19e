//! # asvm-core
//!
//! The run-time half of the Augmented-SVM (A-SVM) method of Shukla & Billard (NIPS 2012): a
//! `no_std`, allocation-free evaluator of multi-attractor dynamical systems, meant to run inside
//! a 1 kHz control loop on a microcontroller.
//!
//! A [`Model`] holds, per class m, the modulation function
//! h_m(x) = b + Σ α_i y_i k(x, x_i) + Σ β_j ∂k(x, x_j)/∂x_jᵀ v̂_j − Σ γ_c ∂k(x, x*)/∂x*_c
//! − Σ Z_ab ∂²k(x, x*)/∂x*_a∂x*_b (RBF kernel; the last term, from the multipliers Z of the
//! constraint that the Hessian of h_m at x* be ≼ −δI, is −k(x, x*)·(4λ²·dᵀZd − 2λ·tr Z) with
//! d = x − x*) and a stable base DS f_m. [`Model::evaluate`] returns every h_m(x), the winner
//! m̂ = argmax h_m, ∇h_m̂ and the modulated velocity, which climbs h_m̂ at all times, so the flow
//! never leaves its region and converges to that region's attractor.
//!
//! Models are written by the trainer (`asvm-train`) as bytes: see [`format`] and
//! `docs/model-format.md`. The scalar is generic ([`Scalar`]: `f32` on target, `f64` in tests).
#![cfg_attr(not(test), no_std)]
#![deny(missing_docs)]

#[cfg(feature = "std")]
extern crate alloc;

pub mod check;
pub mod crc;
pub mod eval;
pub mod format;
#[cfg(feature = "std")]
pub mod fs;
mod inplace;
pub mod linalg;
pub mod model;
pub mod reader;
pub mod rng;
pub mod scalar;

pub use check::{Invalid, InvalidModel, MAGNITUDE_LIMIT};
pub use crc::{crc32, Crc32};
pub use eval::{gradient_floor, modulate, EvalError, Evaluation, COORD_LIMIT, EVAL_LANES};
pub use format::{FormatError, Header};
pub use model::{BaseDs, BaseDsKind, Capacity, CapacityError, Centre, Class, Component, Label, Model};
pub use reader::{Budget, ModelReader};
pub use rng::SplitMix;
pub use scalar::{Scalar, ScalarKind};

/// The capacities of the standard evaluator: what `asvm eval`, `asvm fit`'s capacity check and
/// the firmware use. A model needing more is refused with the capacity it exceeds.
pub mod profile {
    use crate::Model;

    /// Most classes (attractors).
    pub const MAX_CLASSES: usize = 8;
    /// Most kernel centres (support vectors) per class.
    pub const MAX_CENTRES: usize = 2048;
    /// Most Gaussian components of a base DS.
    pub const MAX_COMPONENTS: usize = 8;
    /// The state dimensions the tools are built for.
    pub const DIMS: core::ops::RangeInclusive<usize> = 1..=6;

    /// The standard model type for dimension `N`.
    pub type Standard<T, const N: usize> = Model<T, N, MAX_CLASSES, MAX_CENTRES, MAX_COMPONENTS>;
}

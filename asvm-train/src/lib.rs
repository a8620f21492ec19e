//! # asvm-train
//!
//! The host-side trainer of Augmented-SVM multi-attractor dynamical systems (Shukla & Billard,
//! NIPS 2012): from demonstrations (CSV) to a verified model file that `asvm-core` evaluates on
//! the target. Each class's modulation function solves the dual QP of
//! `docs/method.md` (math §3) with a decomposition solver made for its shape ([`smo`]) followed
//! by an exact active-set polish, or with clarabel (directly or by a working-set method), and
//! every fit is checked (margins, Lyapunov, ∇h(x*) = 0, Hessian at x*).
pub mod analysis;
pub mod base_ds;
pub mod certify;
pub mod data;
pub mod error;
pub mod examples;
pub mod fit;
pub mod flash;
pub mod hfun;
pub mod kkt;
pub mod model_io;
pub mod newton;
pub mod outputs;
pub mod pdas;
pub mod problem;
pub mod progress;
pub mod qp;
pub mod robot;
pub mod scale;
pub mod schema;
pub mod sign;
pub mod smo;
pub mod stdio;
pub mod train;

//! The trained model as a fixed-capacity value: per class its attractor, kernel precision, bias,
//! kernel centres (support vectors) and base dynamics, plus the deflection settings shared by all
//! classes. Capacities are const generics: `N` state dimension, `M` classes, `S` kernel centres per
//! class, `K` Gaussian components of a class's base DS. Nothing here allocates.
//!
//! A kernel centre carries both kinds of support vector of the A-SVM dual: an α support vector
//! contributes `ay = α·y` and a β support vector contributes `beta·v` (β times the unit velocity);
//! a training point that is both is stored once. γ is kept apart, since its centre is the
//! attractor.

use heapless::{String, Vec};
use serde::{Deserialize, Serialize};
use serde_with::serde_as;

use crate::scalar::Scalar;

/// Bytes a class label may take (UTF-8).
pub const LABEL_CAPACITY: usize = 16;

/// A class label: a short UTF-8 name such as `"handle"` or `"2"`.
pub type Label = String<LABEL_CAPACITY>;

/// Which capacity of a model a value ran out of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Capacity {
    /// `M`, classes per model.
    Classes,
    /// `S`, kernel centres (support vectors) per class.
    Centres,
    /// `K`, Gaussian components per base DS.
    Components,
    /// Bytes of a class label.
    LabelBytes,
}

impl Capacity {
    /// The name used in messages and in the format spec.
    pub fn name(self) -> &'static str {
        match self {
            Capacity::Classes => "classes (M)",
            Capacity::Centres => "kernel centres per class (S)",
            Capacity::Components => "base-DS components per class (K)",
            Capacity::LabelBytes => "label bytes",
        }
    }
}

/// A value did not fit: `needed` items of `what`, room for `capacity`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CapacityError {
    /// Which capacity.
    pub what: Capacity,
    /// How many the value needs.
    pub needed: usize,
    /// How many fit.
    pub capacity: usize,
}

impl CapacityError {
    /// By how many items the value exceeds the capacity.
    pub fn excess(&self) -> usize {
        self.needed.saturating_sub(self.capacity)
    }
}

impl core::fmt::Display for CapacityError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "{} exceeded: needs {}, capacity {} (over by {})",
            self.what.name(),
            self.needed,
            self.capacity,
            self.excess()
        )
    }
}

/// One kernel centre of h(x): an α and/or β support vector at `x`.
#[serde_as]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Scalar")]
pub struct Centre<T, const N: usize> {
    /// Position of the training point.
    #[serde_as(as = "[_; N]")]
    pub x: [T; N],
    /// α·y: the classification weight (0 if this is not an α support vector).
    pub ay: T,
    /// β ≥ 0: the Lyapunov weight (0 if this is not a β support vector).
    pub beta: T,
    /// The unit demonstrated velocity at `x` (meaningful where `beta > 0`).
    #[serde_as(as = "[_; N]")]
    pub v: [T; N],
}

/// Which family a base DS belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum BaseDsKind {
    /// ẋ = A(x − x*): exactly one component, whose Gaussian is unused.
    Linear,
    /// ẋ = Σ_k γ_k(x) A_k (x − x*), γ_k the posterior of Gaussian component k.
    Lpv,
}

/// One component of a base DS: a Gaussian over positions and its system matrix.
#[serde_as]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Scalar")]
pub struct Component<T, const N: usize> {
    /// Mixing prior π_k > 0 (the priors of a base DS sum to 1).
    pub prior: T,
    /// Mean μ_k.
    #[serde_as(as = "[_; N]")]
    pub mean: [T; N],
    /// Lower Cholesky factor L_k of the covariance, Σ_k = L_k L_kᵀ (row-major, zero above the
    /// diagonal, positive diagonal).
    #[serde_as(as = "[[_; N]; N]")]
    pub chol: [[T; N]; N],
    /// ln π_k − Σ_i ln L_k[i][i] − (N/2) ln 2π, precomputed.
    pub log_norm: T,
    /// System matrix A_k (row-major): A_kᵀP + P A_k must be negative definite.
    #[serde_as(as = "[[_; N]; N]")]
    pub a: [[T; N]; N],
}

/// The stable base dynamics of one class, with the Lyapunov matrix P that proves it.
#[serde_as]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Scalar")]
pub struct BaseDs<T, const N: usize, const K: usize> {
    /// Linear or LPV.
    pub kind: BaseDsKind,
    /// Symmetric positive definite P of V(x) = (x − x*)ᵀP(x − x*).
    #[serde_as(as = "[[_; N]; N]")]
    pub p: [[T; N]; N],
    /// The components (exactly one for [`BaseDsKind::Linear`]).
    pub components: Vec<Component<T, N>, K>,
}

/// The learned modulation function h_m and base dynamics f_m of one class (attractor).
#[serde_as]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Scalar")]
pub struct Class<T, const N: usize, const S: usize, const K: usize> {
    /// The class's name.
    pub label: Label,
    /// The attractor x*.
    #[serde_as(as = "[_; N]")]
    pub attractor: [T; N],
    /// Kernel precision λ = 1/(2σ²) of k(a, b) = exp(−λ‖a − b‖²).
    pub precision: T,
    /// Bias b of h.
    pub bias: T,
    /// γ: the multipliers of the stationarity constraint ∇h(x*) = 0.
    #[serde_as(as = "[_; N]")]
    pub gamma: [T; N],
    /// The support vectors.
    pub centres: Vec<Centre<T, N>, S>,
    /// The class's own stable dynamics.
    pub base: BaseDs<T, N, K>,
}

/// A multi-attractor A-SVM model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Scalar")]
pub struct Model<T, const N: usize, const M: usize, const S: usize, const K: usize> {
    /// Deflection floor ε ≥ 0: the least rate (velocity units) at which the flow climbs h.
    pub epsilon: T,
    /// Distance from the attractor inside which ε fades linearly to 0, so that the attractor is
    /// a true equilibrium.
    pub fade_radius: T,
    /// The classes.
    pub classes: Vec<Class<T, N, S, K>, M>,
}

impl<T: Scalar, const N: usize> Centre<T, N> {
    /// A centre at `x` with classification weight `ay` and Lyapunov weight `beta` along the unit
    /// velocity `v`.
    pub fn new(x: [T; N], ay: T, beta: T, v: [T; N]) -> Self {
        Self { x, ay, beta, v }
    }
}

impl<T: Scalar, const N: usize> Component<T, N> {
    /// A component from its prior, mean, Cholesky factor and system matrix; the log
    /// normalisation is computed here.
    pub fn new(prior: T, mean: [T; N], chol: [[T; N]; N], a: [[T; N]; N]) -> Self {
        Self { prior, mean, chol, log_norm: log_norm(prior, &chol), a }
    }
}

/// ln π − Σ ln L_ii − (N/2) ln 2π.
pub(crate) fn log_norm<T: Scalar, const N: usize>(prior: T, chol: &[[T; N]; N]) -> T {
    let mut s = prior.ln();
    for (i, row) in chol.iter().enumerate() {
        s -= row[i].ln();
    }
    s - T::from_f64(0.5 * N as f64 * libm::log(2.0 * core::f64::consts::PI))
}

impl<T: Scalar, const N: usize, const K: usize> BaseDs<T, N, K> {
    /// The linear DS ẋ = A(x − x*) with Lyapunov matrix P.
    pub fn linear(a: [[T; N]; N], p: [[T; N]; N]) -> Result<Self, CapacityError> {
        let mut eye = [[T::ZERO; N]; N];
        for (i, row) in eye.iter_mut().enumerate() {
            row[i] = T::ONE;
        }
        let mut components = Vec::new();
        components.push(Component::new(T::ONE, [T::ZERO; N], eye, a)).map_err(|_| CapacityError {
            what: Capacity::Components,
            needed: 1,
            capacity: K,
        })?;
        Ok(Self { kind: BaseDsKind::Linear, p, components })
    }

    /// An LPV DS from its components.
    pub fn lpv(p: [[T; N]; N], parts: &[Component<T, N>]) -> Result<Self, CapacityError> {
        let components = Vec::from_slice(parts).map_err(|_| CapacityError {
            what: Capacity::Components,
            needed: parts.len(),
            capacity: K,
        })?;
        Ok(Self { kind: BaseDsKind::Lpv, p, components })
    }
}

impl<T: Scalar, const N: usize, const S: usize, const K: usize> Class<T, N, S, K> {
    /// A class with no support vectors yet.
    pub fn new(
        label: &str,
        attractor: [T; N],
        precision: T,
        bias: T,
        gamma: [T; N],
        base: BaseDs<T, N, K>,
    ) -> Result<Self, CapacityError> {
        let label = Label::try_from(label).map_err(|_| CapacityError {
            what: Capacity::LabelBytes,
            needed: label.len(),
            capacity: LABEL_CAPACITY,
        })?;
        Ok(Self { label, attractor, precision, bias, gamma, centres: Vec::new(), base })
    }

    /// Sets the support vectors; a list longer than `S` is an error saying by how much.
    pub fn set_centres(&mut self, centres: &[Centre<T, N>]) -> Result<(), CapacityError> {
        self.centres = Vec::from_slice(centres).map_err(|_| CapacityError {
            what: Capacity::Centres,
            needed: centres.len(),
            capacity: S,
        })?;
        Ok(())
    }
}

impl<T: Scalar, const N: usize, const M: usize, const S: usize, const K: usize> Model<T, N, M, S, K> {
    /// An empty model with deflection floor `epsilon` fading to 0 within `fade_radius` of an
    /// attractor.
    pub const fn new(epsilon: T, fade_radius: T) -> Self {
        Self { epsilon, fade_radius, classes: Vec::new() }
    }

    /// Adds a class; the `M + 1`-th is an error.
    pub fn push_class(&mut self, class: Class<T, N, S, K>) -> Result<(), CapacityError> {
        let needed = self.classes.len() + 1;
        self.classes.push(class).map_err(|_| CapacityError { what: Capacity::Classes, needed, capacity: M })
    }

    /// The same model in another scalar type (f64 → f32 for the target, or back for tests).
    pub fn convert<U: Scalar>(&self) -> Model<U, N, M, S, K> {
        let c = |v: T| U::from_f64(v.to_f64());
        let arr = |a: &[T; N]| a.map(c);
        let mat = |a: &[[T; N]; N]| a.map(|r| r.map(c));
        let mut out = Model::new(c(self.epsilon), c(self.fade_radius));
        for cl in &self.classes {
            let mut comps: Vec<Component<U, N>, K> = Vec::new();
            for k in &cl.base.components {
                // Capacities are equal, so this cannot fail.
                let _ = comps.push(Component {
                    prior: c(k.prior),
                    mean: arr(&k.mean),
                    chol: mat(&k.chol),
                    log_norm: c(k.log_norm),
                    a: mat(&k.a),
                });
            }
            let mut centres: Vec<Centre<U, N>, S> = Vec::new();
            for s in &cl.centres {
                let _ = centres.push(Centre { x: arr(&s.x), ay: c(s.ay), beta: c(s.beta), v: arr(&s.v) });
            }
            let _ = out.classes.push(Class {
                label: cl.label.clone(),
                attractor: arr(&cl.attractor),
                precision: c(cl.precision),
                bias: c(cl.bias),
                gamma: arr(&cl.gamma),
                centres,
                base: BaseDs { kind: cl.base.kind, p: mat(&cl.base.p), components: comps },
            });
        }
        out
    }

    /// The most kernel centres any class uses.
    pub fn max_centres(&self) -> usize {
        self.classes.iter().map(|c| c.centres.len()).max().unwrap_or(0)
    }

    /// The most base-DS components any class uses.
    pub fn max_components(&self) -> usize {
        self.classes.iter().map(|c| c.base.components.len()).max().unwrap_or(0)
    }
}

//! The trained model as a fixed-capacity value: per class its attractor, kernel precision, bias,
//! attractor multipliers (γ and the curvature Z), kernel centres (support vectors) and base
//! dynamics, plus the deflection settings shared by all classes. Capacities are const generics:
//! `N` state dimension, `M` classes, `S` kernel centres per class, `K` Gaussian components of a
//! class's base DS. Nothing here allocates.
//!
//! A kernel centre carries both kinds of support vector of the A-SVM dual: an α support vector
//! contributes `ay = α·y` and a β support vector contributes `beta·v` (β times the unit velocity);
//! a training point that is both is stored once. γ and Z are kept apart, since their centre is the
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

impl core::error::Error for CapacityError {}

/// One kernel centre of h(x): an α and/or β support vector at `x`.
///
/// In memory a centre also carries `q = 2λβ·v` for the λ of the class it belongs to (the
/// evaluator's per-centre weight vector, see [`Class::value_and_gradient`]). It is not part of the
/// model file: serialization writes `x, ay, beta, v` exactly as before, equality ignores `q`, and
/// a [`Class`] recomputes it whenever its centres or its precision are set (which is why a
/// class's centres and precision are reachable only through accessors and setters).
#[serde_as]
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(bound = "T: Scalar")]
#[repr(C)]
pub struct Centre<T, const N: usize> {
    /// Position of the training point.
    #[serde_as(as = "[_; N]")]
    pub x: [T; N],
    /// α·y: the classification weight (0 if this is not an α support vector).
    pub ay: T,
    /// 2λβ·v for the λ of the owning class (0 outside a class): derived, not in the model file.
    /// Kept between `ay` and `beta` so that `x, ay, q` are contiguous for the evaluator.
    #[serde(skip, default = "zeros")]
    pub(crate) q: [T; N],
    /// β ≥ 0: the Lyapunov weight (0 if this is not a β support vector).
    pub beta: T,
    /// The unit demonstrated velocity at `x` (meaningful where `beta > 0`).
    #[serde_as(as = "[_; N]")]
    pub v: [T; N],
}

fn zeros<T: Scalar, const N: usize>() -> [T; N] {
    [T::ZERO; N]
}

impl<T: PartialEq, const N: usize> PartialEq for Centre<T, N> {
    /// Compares the stored values (`x, ay, beta, v`), not the derived `q`.
    fn eq(&self, o: &Self) -> bool {
        self.x == o.x && self.ay == o.ay && self.beta == o.beta && self.v == o.v
    }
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
    /// ln π_k − Σ_i ln L_k\[i\]\[i\] − (N/2) ln 2π, precomputed.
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
///
/// The precision and the centres are private (read them with [`Class::precision`] and
/// [`Class::centres`], set them with [`Class::set_precision`], [`Class::set_centres`] and
/// [`Class::push_centre`]): every centre carries a term derived from both, which the setters keep
/// up to date.
#[serde_as]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Scalar", from = "ClassRepr<T, N, S, K>")]
pub struct Class<T, const N: usize, const S: usize, const K: usize> {
    /// The class's name.
    pub label: Label,
    /// The attractor x*.
    #[serde_as(as = "[_; N]")]
    pub attractor: [T; N],
    /// Kernel precision λ = 1/(2σ²) of k(a, b) = exp(−λ‖a − b‖²).
    pub(crate) precision: T,
    /// Bias b of h.
    pub bias: T,
    /// γ: the multipliers of the stationarity constraint ∇h(x*) = 0.
    #[serde_as(as = "[_; N]")]
    pub gamma: [T; N],
    /// Z: the multipliers of the Hessian constraint H(x*) ≼ −δI (symmetric positive semidefinite;
    /// 0 when the constraint is inactive). h gains −k(x, x*)·(4λ²·dᵀZd − 2λ·tr Z), d = x − x*
    /// (row-major; the model checks require it exactly symmetric).
    #[serde_as(as = "[[_; N]; N]")]
    pub curvature: [[T; N]; N],
    /// The support vectors.
    pub(crate) centres: Vec<Centre<T, N>, S>,
    /// The class's own stable dynamics.
    pub base: BaseDs<T, N, K>,
}

/// What a [`Class`] deserializes from: the same fields in the same order (so the same bytes),
/// before the centres' derived terms are computed.
#[serde_as]
#[derive(Deserialize)]
#[serde(bound = "T: Scalar")]
struct ClassRepr<T, const N: usize, const S: usize, const K: usize> {
    label: Label,
    #[serde_as(as = "[_; N]")]
    attractor: [T; N],
    precision: T,
    bias: T,
    #[serde_as(as = "[_; N]")]
    gamma: [T; N],
    #[serde_as(as = "[[_; N]; N]")]
    curvature: [[T; N]; N],
    centres: Vec<Centre<T, N>, S>,
    base: BaseDs<T, N, K>,
}

impl<T: Scalar, const N: usize, const S: usize, const K: usize> From<ClassRepr<T, N, S, K>> for Class<T, N, S, K> {
    fn from(r: ClassRepr<T, N, S, K>) -> Self {
        let mut c = Class {
            label: r.label,
            attractor: r.attractor,
            precision: r.precision,
            bias: r.bias,
            gamma: r.gamma,
            curvature: r.curvature,
            centres: r.centres,
            base: r.base,
        };
        c.refresh();
        c
    }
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
        Self { x, ay, q: [T::ZERO; N], beta, v }
    }

    /// Sets the derived q = 2λβ·v for kernel precision `lam`.
    fn refresh(&mut self, lam: T) {
        let w = (lam + lam) * self.beta;
        for i in 0..N {
            self.q[i] = w * self.v[i];
        }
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
    /// A class with no support vectors yet and curvature Z = 0 (set [`Class::curvature`]
    /// afterwards where the Hessian constraint is active).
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
        Ok(Self { label, attractor, precision, bias, gamma, curvature: [[T::ZERO; N]; N], centres: Vec::new(), base })
    }

    /// Sets the support vectors; a list longer than `S` is an error saying by how much.
    pub fn set_centres(&mut self, centres: &[Centre<T, N>]) -> Result<(), CapacityError> {
        self.centres = Vec::from_slice(centres).map_err(|_| CapacityError {
            what: Capacity::Centres,
            needed: centres.len(),
            capacity: S,
        })?;
        self.refresh();
        Ok(())
    }

    /// Appends one support vector; the `S + 1`-th is an error.
    pub fn push_centre(&mut self, centre: Centre<T, N>) -> Result<(), CapacityError> {
        let needed = self.centres.len() + 1;
        let mut c = centre;
        c.refresh(self.precision);
        self.centres.push(c).map_err(|_| CapacityError { what: Capacity::Centres, needed, capacity: S })
    }

    /// The support vectors.
    pub fn centres(&self) -> &[Centre<T, N>] {
        &self.centres
    }

    /// The kernel precision λ = 1/(2σ²) of k(a, b) = exp(−λ‖a − b‖²).
    pub fn precision(&self) -> T {
        self.precision
    }

    /// Sets the kernel precision λ (and the centres' terms derived from it).
    pub fn set_precision(&mut self, precision: T) {
        self.precision = precision;
        self.refresh();
    }

    /// Recomputes every centre's derived term from the current precision.
    fn refresh(&mut self) {
        let lam = self.precision;
        for c in self.centres.iter_mut() {
            c.refresh(lam);
        }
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

    /// The same model in another scalar type (f64 → f32 for the target, or back for tests),
    /// returned by value: for a large capacity use [`Model::convert_into`].
    pub fn convert<U: Scalar>(&self) -> Model<U, N, M, S, K> {
        let c = |v: T| U::from_f64(v.to_f64());
        let mut out = Model::new(c(self.epsilon), c(self.fade_radius));
        self.convert_into(&mut out);
        out
    }

    /// Writes this model, in another scalar type, into `out` (its classes replaced), class by
    /// class in place: no class or model passes through the stack (e.g. into a
    /// [`Model::boxed`]).
    pub fn convert_into<U: Scalar>(&self, out: &mut Model<U, N, M, S, K>) {
        let c = |v: T| U::from_f64(v.to_f64());
        let arr = |a: &[T; N]| a.map(c);
        let mat = |a: &[[T; N]; N]| a.map(|r| r.map(c));
        (out.epsilon, out.fade_radius) = (c(self.epsilon), c(self.fade_radius));
        out.classes.clear();
        for cl in &self.classes {
            // Capacities are equal, so neither the class nor a centre or component can overflow.
            let Some(class) = crate::inplace::push_empty_class(&mut out.classes) else { return };
            class.label = cl.label.clone();
            class.attractor = arr(&cl.attractor);
            class.precision = c(cl.precision);
            class.bias = c(cl.bias);
            class.gamma = arr(&cl.gamma);
            class.curvature = mat(&cl.curvature);
            class.base.kind = cl.base.kind;
            class.base.p = mat(&cl.base.p);
            for k in &cl.base.components {
                let _ = class.base.components.push(Component {
                    prior: c(k.prior),
                    mean: arr(&k.mean),
                    chol: mat(&k.chol),
                    log_norm: c(k.log_norm),
                    a: mat(&k.a),
                });
            }
            for s in &cl.centres {
                let _ = class.centres.push(Centre::new(arr(&s.x), c(s.ay), c(s.beta), arr(&s.v)));
            }
            class.refresh();
        }
    }

    /// Appends a class built in place (as [`Class::new`], no centres yet) and returns it, to set
    /// its centres ([`Class::set_centres`], [`Class::push_centre`]) and curvature where it lives:
    /// a class of a large capacity never passes through the stack. Errors: the `M + 1`-th class,
    /// or a label longer than [`LABEL_CAPACITY`] bytes.
    pub fn add_class(
        &mut self,
        label: &str,
        attractor: [T; N],
        precision: T,
        bias: T,
        gamma: [T; N],
        base: BaseDs<T, N, K>,
    ) -> Result<&mut Class<T, N, S, K>, CapacityError> {
        let label = Label::try_from(label).map_err(|_| CapacityError {
            what: Capacity::LabelBytes,
            needed: label.len(),
            capacity: LABEL_CAPACITY,
        })?;
        let needed = self.classes.len() + 1;
        let class = crate::inplace::push_empty_class(&mut self.classes).ok_or(CapacityError {
            what: Capacity::Classes,
            needed,
            capacity: M,
        })?;
        class.label = label;
        class.attractor = attractor;
        class.precision = precision;
        class.bias = bias;
        class.gamma = gamma;
        class.base = base;
        Ok(class)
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

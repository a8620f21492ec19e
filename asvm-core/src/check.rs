//! Validation of a model's contents: every number finite, every parameter in range, the
//! curvature Z symmetric, every base DS provably stable (P ≻ 0 and A_kᵀP + PA_k ≺ 0 by
//! Cholesky). The parser runs it on every model it reads, and the trainer on every model it
//! writes.

use crate::linalg::{cholesky, lyapunov_margin, max_abs};
use crate::model::{log_norm, BaseDsKind, Centre, Class, Component, Model};
use crate::scalar::Scalar;

/// The largest magnitude any number in a model may have. With every parameter within ±1e10
/// (and inputs clamped to ±1e18), no intermediate value of an f32 evaluation overflows: a kernel
/// term is non-zero only where λ‖d‖² < 104, which bounds ‖d‖ by √(104/λ), and then every product
/// in h and ∇h stays below ~1e36 even summed over 65 535 centres. (The curvature term is formed
/// from e = 2λd, ‖e‖² < 416λ, so that its products stay below ~1e30 for N ≤ 6.)
pub const MAGNITUDE_LIMIT: f64 = 1e10;

/// What is wrong with a model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Invalid {
    /// The model has no classes.
    NoClasses,
    /// A number is NaN or infinite.
    NonFinite,
    /// A number's magnitude exceeds [`MAGNITUDE_LIMIT`].
    OutOfRange,
    /// ε is negative.
    NegativeEpsilon,
    /// The fade radius is not positive.
    NonPositiveFadeRadius,
    /// The kernel precision λ is not positive.
    NonPositivePrecision,
    /// A class has an empty label.
    EmptyLabel,
    /// Two classes share a label.
    DuplicateLabel,
    /// A β weight is negative.
    NegativeBeta,
    /// A β support vector's velocity is not a unit vector (|‖v‖ − 1| > 1e-3).
    NonUnitVelocity,
    /// A base DS has no components.
    NoComponents,
    /// A linear base DS must have exactly one component.
    LinearNeedsOneComponent,
    /// The Lyapunov matrix P is not symmetric.
    LyapunovNotSymmetric,
    /// The curvature Z is not exactly symmetric (Z\[i\]\[j\] ≠ Z\[j\]\[i\]).
    CurvatureNotSymmetric,
    /// The Lyapunov matrix P is not positive definite.
    LyapunovNotPositiveDefinite,
    /// A_kᵀP + PA_k is not negative definite: this component is not provably stable.
    UnstableComponent,
    /// A prior is not in (0, 1].
    BadPrior,
    /// The priors do not sum to 1 (within 1e-4).
    PriorsDoNotSumToOne,
    /// A covariance factor is not lower triangular with a positive diagonal.
    BadCholesky,
    /// The stored log normalisation disagrees with the prior and Cholesky factor.
    LogNormMismatch,
}

impl Invalid {
    /// A short human description.
    pub fn describe(self) -> &'static str {
        match self {
            Invalid::NoClasses => "model has no classes",
            Invalid::NonFinite => "value is NaN or infinite",
            Invalid::OutOfRange => "value exceeds 1e10 in magnitude",
            Invalid::NegativeEpsilon => "epsilon is negative",
            Invalid::NonPositiveFadeRadius => "fade radius is not positive",
            Invalid::NonPositivePrecision => "kernel precision is not positive",
            Invalid::EmptyLabel => "label is empty",
            Invalid::DuplicateLabel => "label is used by another class",
            Invalid::NegativeBeta => "beta is negative",
            Invalid::NonUnitVelocity => "velocity of a beta support vector is not a unit vector",
            Invalid::NoComponents => "base DS has no components",
            Invalid::LinearNeedsOneComponent => "linear base DS must have exactly one component",
            Invalid::LyapunovNotSymmetric => "Lyapunov matrix P is not symmetric",
            Invalid::CurvatureNotSymmetric => "curvature Z is not symmetric",
            Invalid::LyapunovNotPositiveDefinite => "Lyapunov matrix P is not positive definite",
            Invalid::UnstableComponent => "A'P + PA is not negative definite (unstable base DS)",
            Invalid::BadPrior => "component prior is not in (0, 1]",
            Invalid::PriorsDoNotSumToOne => "component priors do not sum to 1",
            Invalid::BadCholesky => "covariance factor is not lower triangular with positive diagonal",
            Invalid::LogNormMismatch => "stored log normalisation is inconsistent",
        }
    }
}

/// A validation failure and where it is: class index, and the centre or component index inside
/// the class where that applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InvalidModel {
    /// What is wrong.
    pub reason: Invalid,
    /// The class, if the problem is inside one.
    pub class: Option<usize>,
    /// The centre or component index within the class, if any.
    pub item: Option<usize>,
    /// The field, e.g. `"attractor"`.
    pub field: &'static str,
}

impl core::fmt::Display for InvalidModel {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        if let Some(c) = self.class {
            write!(f, "class {c}: ")?;
        }
        if let Some(i) = self.item {
            write!(f, "{} {i}: ", self.field)?;
        } else if !self.field.is_empty() {
            write!(f, "{}: ", self.field)?;
        }
        f.write_str(self.reason.describe())
    }
}

impl core::error::Error for InvalidModel {}

/// Where a check failed, as [`InvalidModel`] names it.
pub(crate) struct Ctx {
    pub(crate) class: Option<usize>,
    pub(crate) item: Option<usize>,
}

impl Ctx {
    pub(crate) fn err(&self, reason: Invalid, field: &'static str) -> InvalidModel {
        InvalidModel { reason, class: self.class, item: self.item, field }
    }
    pub(crate) fn finite<T: Scalar>(&self, v: T, field: &'static str) -> Result<(), InvalidModel> {
        if !v.is_finite() {
            Err(self.err(Invalid::NonFinite, field))
        } else if v.abs() > T::from_f64(MAGNITUDE_LIMIT) {
            Err(self.err(Invalid::OutOfRange, field))
        } else {
            Ok(())
        }
    }
    pub(crate) fn all_finite<'a, T: Scalar + 'a>(
        &self,
        vs: impl IntoIterator<Item = &'a T>,
        field: &'static str,
    ) -> Result<(), InvalidModel> {
        for v in vs {
            self.finite(*v, field)?;
        }
        Ok(())
    }
}

/// The checks of the model's own fields, with its class count.
pub(crate) fn check_globals<T: Scalar>(epsilon: T, fade_radius: T, classes: usize) -> Result<(), InvalidModel> {
    let ctx = Ctx { class: None, item: None };
    ctx.finite(epsilon, "epsilon")?;
    ctx.finite(fade_radius, "fade_radius")?;
    if epsilon < T::ZERO {
        return Err(ctx.err(Invalid::NegativeEpsilon, "epsilon"));
    }
    if !(fade_radius > T::ZERO) {
        return Err(ctx.err(Invalid::NonPositiveFadeRadius, "fade_radius"));
    }
    if classes == 0 {
        return Err(ctx.err(Invalid::NoClasses, ""));
    }
    Ok(())
}

/// The priors of class `ci`'s components sum to 1.
pub(crate) fn check_prior_sum<T: Scalar, const N: usize>(
    components: &[Component<T, N>],
    ci: usize,
) -> Result<(), InvalidModel> {
    let sum = components.iter().fold(T::ZERO, |s, k| s + k.prior);
    if (sum - T::ONE).abs() > T::from_f64(1e-4) {
        return Err(Ctx { class: Some(ci), item: None }.err(Invalid::PriorsDoNotSumToOne, "base_ds"));
    }
    Ok(())
}

/// The checks of [`Model::validate`] on a class's own fields, in its order.
pub(crate) fn check_class_head<T: Scalar, const N: usize, const M: usize, const S: usize, const K: usize>(
    classes: &heapless::Vec<Class<T, N, S, K>, M>,
    ci: usize,
) -> Result<(), InvalidModel> {
    let ctx = Ctx { class: Some(ci), item: None };
    let c = &classes[ci];
    if c.label.is_empty() {
        return Err(ctx.err(Invalid::EmptyLabel, "label"));
    }
    if classes[..ci].iter().any(|o| o.label == c.label) {
        return Err(ctx.err(Invalid::DuplicateLabel, "label"));
    }
    ctx.all_finite(&c.attractor, "attractor")?;
    ctx.finite(c.precision, "precision")?;
    ctx.finite(c.bias, "bias")?;
    ctx.all_finite(&c.gamma, "gamma")?;
    ctx.all_finite(c.curvature.iter().flatten(), "curvature")?;
    for i in 0..N {
        if (0..i).any(|j| c.curvature[i][j] != c.curvature[j][i]) {
            return Err(ctx.err(Invalid::CurvatureNotSymmetric, "curvature"));
        }
    }
    if !(c.precision > T::ZERO) {
        return Err(ctx.err(Invalid::NonPositivePrecision, "precision"));
    }
    Ok(())
}

/// The checks of one centre.
pub(crate) fn check_centre<T: Scalar, const N: usize>(s: &Centre<T, N>, ctx: Ctx) -> Result<(), InvalidModel> {
    ctx.all_finite(s.x.iter().chain(s.v.iter()), "centre")?;
    ctx.finite(s.ay, "centre")?;
    ctx.finite(s.beta, "centre")?;
    if s.beta < T::ZERO {
        return Err(ctx.err(Invalid::NegativeBeta, "centre"));
    }
    if s.beta > T::ZERO {
        let n2: T = s.v.iter().fold(T::ZERO, |a, v| a + *v * *v);
        if (n2.sqrt() - T::ONE).abs() > T::from_f64(1e-3) {
            return Err(ctx.err(Invalid::NonUnitVelocity, "centre"));
        }
    }
    Ok(())
}

/// The checks of a base DS's own fields (with its component count).
pub(crate) fn check_base_head<T: Scalar, const N: usize, const S: usize, const K: usize>(
    class: &Class<T, N, S, K>,
    components: usize,
    ctx: Ctx,
) -> Result<(), InvalidModel> {
    let base = &class.base;
    let p = &base.p;
    ctx.all_finite(p.iter().flatten(), "P")?;
    if components == 0 {
        return Err(ctx.err(Invalid::NoComponents, "base_ds"));
    }
    if base.kind == BaseDsKind::Linear && components != 1 {
        return Err(ctx.err(Invalid::LinearNeedsOneComponent, "base_ds"));
    }
    let eps8 = T::EPSILON * T::from_f64(8.0);
    let pmax = max_abs(p);
    for i in 0..N {
        for j in 0..i {
            if (p[i][j] - p[j][i]).abs() > T::from_f64(1e-5) * pmax {
                return Err(ctx.err(Invalid::LyapunovNotSymmetric, "P"));
            }
        }
    }
    if cholesky(p, eps8 * pmax).is_none() {
        return Err(ctx.err(Invalid::LyapunovNotPositiveDefinite, "P"));
    }
    Ok(())
}

/// The checks of one component against the base DS's P.
pub(crate) fn check_component<T: Scalar, const N: usize>(
    p: &[[T; N]; N],
    k: &Component<T, N>,
    ctx: Ctx,
) -> Result<(), InvalidModel> {
    ctx.finite(k.prior, "component")?;
    ctx.finite(k.log_norm, "component")?;
    ctx.all_finite(k.mean.iter().chain(k.chol.iter().flatten()).chain(k.a.iter().flatten()), "component")?;
    if !(k.prior > T::ZERO) || k.prior > T::ONE + T::from_f64(1e-6) {
        return Err(ctx.err(Invalid::BadPrior, "component"));
    }
    for i in 0..N {
        if !(k.chol[i][i] > T::ZERO) || k.chol[i][i + 1..].iter().any(|v| *v != T::ZERO) {
            return Err(ctx.err(Invalid::BadCholesky, "component"));
        }
    }
    let ln = log_norm(k.prior, &k.chol);
    if (ln - k.log_norm).abs() > T::from_f64(1e-4) * (T::ONE + ln.abs()) {
        return Err(ctx.err(Invalid::LogNormMismatch, "component"));
    }
    let eps8 = T::EPSILON * T::from_f64(8.0);
    let q = lyapunov_margin(&k.a, p);
    if cholesky(&q, eps8 * max_abs(&q)).is_none() {
        return Err(ctx.err(Invalid::UnstableComponent, "component"));
    }
    Ok(())
}

impl<T: Scalar, const N: usize, const M: usize, const S: usize, const K: usize> Model<T, N, M, S, K> {
    /// Checks everything [`Invalid`] lists; the first problem found is returned. The same checks,
    /// in the same order, as [`Model::read_into`] runs while it decodes.
    pub fn validate(&self) -> Result<(), InvalidModel> {
        check_globals(self.epsilon, self.fade_radius, self.classes.len())?;
        for (ci, c) in self.classes.iter().enumerate() {
            check_class_head(&self.classes, ci)?;
            for (si, s) in c.centres.iter().enumerate() {
                check_centre(s, Ctx { class: Some(ci), item: Some(si) })?;
            }
            check_base_head(c, c.base.components.len(), Ctx { class: Some(ci), item: None })?;
            for (ki, k) in c.base.components.iter().enumerate() {
                check_component(&c.base.p, k, Ctx { class: Some(ci), item: Some(ki) })?;
            }
            check_prior_sum(&c.base.components, ci)?;
        }
        Ok(())
    }
}

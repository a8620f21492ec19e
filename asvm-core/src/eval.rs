//! Evaluation of a model at a point: h_m(x) and ∇h_m(x) of every class, the winning class, its
//! base dynamics and the modulated velocity. No allocation, no panics, a finite result for every
//! finite input.
//!
//! Coordinates are clamped to ±[`COORD_LIMIT`] first: beyond that no robot workspace exists, and
//! it keeps every intermediate value finite in f32 (squared distances stay below 10³⁷).

use crate::model::{BaseDs, BaseDsKind, Class, Model};
use crate::scalar::{Scalar, ScalarKind};

/// Inputs are clamped to ±1e18 per coordinate before evaluation.
pub const COORD_LIMIT: f64 = 1e18;

/// What [`Model::evaluate`] computes at one point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evaluation<T, const N: usize, const M: usize> {
    /// h_m(x) for m < the model's class count (the rest are 0).
    pub h: [T; M],
    /// m̂ = argmax_m h_m(x) (the lowest index on ties).
    pub winner: usize,
    /// ∇h_m̂(x).
    pub grad: [T; N],
    /// f_m̂(x): the winner's own base dynamics.
    pub base_velocity: [T; N],
    /// The modulated velocity ẋ.
    pub velocity: [T; N],
}

impl<T: Scalar, const N: usize, const M: usize> Default for Evaluation<T, N, M> {
    fn default() -> Self {
        Self { h: [T::ZERO; M], winner: 0, grad: [T::ZERO; N], base_velocity: [T::ZERO; N], velocity: [T::ZERO; N] }
    }
}

/// Why a point could not be evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum EvalError {
    /// A coordinate of the input is NaN or infinite.
    NonFiniteInput,
    /// The model has no classes.
    NoClasses,
}

impl core::fmt::Display for EvalError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            EvalError::NonFiniteInput => "input coordinate is NaN or infinite",
            EvalError::NoClasses => "model has no classes",
        })
    }
}

#[inline(always)]
fn clamp_point<T: Scalar, const N: usize>(x: &[T; N]) -> Result<[T; N], EvalError> {
    let lim = T::from_f64(COORD_LIMIT);
    let mut out = *x;
    for v in out.iter_mut() {
        if !v.is_finite() {
            return Err(EvalError::NonFiniteInput);
        }
        *v = v.max(-lim).min(lim);
    }
    Ok(out)
}

/// The kernel exp(−λr²) in f32 is 2^(−u) with u = λ·log₂e·r²; it is dropped as negligible
/// (below 2^−125 ≈ 2.4e−38, where f32 turns subnormal) once round(u) exceeds this.
const F32_KERNEL_LIMIT: u32 = 125;

/// 2^(−u) for 0 ≤ u < 125.5, `None` from there on (also for u = +∞), within 2.1e−7 relative
/// (≈ 3.4 units of 2^−24): u = n − w with n = round(u) and |w| ≤ ½, a degree-5 polynomial for
/// 2^w (near-minimax, 9e−8), then n subtracted from the exponent field. No call, one branch:
/// this is the kernel of every support vector. `u` must not be negative or NaN.
#[inline(always)]
fn exp2_neg_f32(u: f32) -> Option<f32> {
    // 1.5·2²³: adding it rounds u to an integer n, which lands in the low mantissa bits.
    const ROUND: f32 = 12_582_912.0;
    const C1: f32 = 0.693_147;
    const C2: f32 = 0.240_222_42;
    const C3: f32 = 0.055_507_34;
    const C4: f32 = 0.009_671_511;
    const C5: f32 = 0.001_326_470_9;
    let m = u + ROUND;
    let mb = m.to_bits();
    // n ≤ 125 keeps 2^−n·p normal (p ≥ 2^−½); larger u (and u ≥ 2²², and +∞) give larger bits.
    if mb > ROUND.to_bits() + F32_KERNEL_LIMIT {
        return None;
    }
    let n = m - ROUND; // round(u), exactly
    let w = n - u; // exactly, |w| ≤ ½
    let w2 = w * w;
    let p = (1.0 + C1 * w) + w2 * ((C2 + C3 * w) + w2 * (C4 + C5 * w)); // 2^w
                                                                        // The low bits of m hold n (two's complement); shifted by 23 only n·2²³ survives.
    Some(f32::from_bits(p.to_bits().wrapping_sub(mb << 23)))
}

/// What the kernel needs of λ: λ·log₂e for f32 (see [`exp2_neg_f32`]), λ itself for f64.
#[inline(always)]
fn kernel_scale<T: Scalar>(lam: T) -> T {
    if T::KIND == ScalarKind::F32 {
        lam * T::from_f64(core::f64::consts::LOG2_E)
    } else {
        lam
    }
}

/// exp(−λr²) given `scale` = [`kernel_scale`]`(λ)`, or `None` where it is negligible: below
/// 2^−125 in f32, exactly 0 in f64 (libm's exp, to full f64 accuracy). The f32 branch goes
/// through `to_f64`/`from_f64`, which for `T = f32` are an exact round trip that compiles away.
#[inline(always)]
fn kernel<T: Scalar>(scale: T, r2: T) -> Option<T> {
    if T::KIND == ScalarKind::F32 {
        exp2_neg_f32((scale * r2).to_f64() as f32).map(|k| T::from_f64(k as f64))
    } else {
        let k = (-(scale * r2)).exp();
        if k == T::ZERO {
            None
        } else {
            Some(k)
        }
    }
}

/// d = x − c, ‖d‖² and dᵀv (the sums start from their first term, not from 0).
#[inline(always)]
fn offset<T: Scalar, const N: usize>(x: &[T; N], c: &[T; N], v: &[T; N]) -> ([T; N], T, T) {
    let mut d = [T::ZERO; N];
    for i in 0..N {
        d[i] = x[i] - c[i];
    }
    let (mut r2, mut s) = match (d.first(), v.first()) {
        (Some(&d0), Some(&v0)) => (d0 * d0, d0 * v0),
        _ => (T::ZERO, T::ZERO),
    };
    for i in 1..N {
        r2 += d[i] * d[i];
        s += d[i] * v[i];
    }
    (d, r2, s)
}

impl<T: Scalar, const N: usize, const S: usize, const K: usize> Class<T, N, S, K> {
    /// h(x) and ∇h(x) (written to `grad`) in one pass over the support vectors.
    ///
    /// `x` must be finite and within ±[`COORD_LIMIT`] ([`Model::evaluate`] ensures both).
    ///
    /// In f32 the kernel is computed by a polynomial (within 2.1e−7 relative of exp, plus the
    /// rounding of λr² that any exp of it has) and kernel values below 2^−125 are dropped; in f64
    /// it is libm's exp.
    #[inline]
    pub fn value_and_gradient(&self, x: &[T; N], grad: &mut [T; N]) -> T {
        let lam = self.precision;
        let two_lam = lam + lam;
        let scale = kernel_scale(lam);
        let mut h = self.bias;
        // ∇h / 2λ = gv − gd: the factor 2λ common to every gradient term is applied once at the
        // end, and the two sums are kept apart so that neither waits on the other.
        let mut gv = [T::ZERO; N];
        let mut gd = [T::ZERO; N];
        for c in &self.centres {
            let (d, r2, s) = offset(x, &c.x, &c.v);
            let Some(k) = kernel(scale, r2) else { continue };
            // Contribution k·(ay + 2λ β dᵀv̂); gradient 2λk(βv̂ − d·coef).
            let coef = c.ay + two_lam * c.beta * s;
            let kc = k * coef;
            let kb = k * c.beta;
            h += kc;
            for i in 0..N {
                gv[i] += kb * c.v[i];
                gd[i] += kc * d[i];
            }
        }
        // The attractor term −2λk*γᵀ(x − x*) is a centre at x* with weight vector −γ.
        let (d, r2, s) = offset(x, &self.attractor, &self.gamma);
        if let Some(k) = kernel(scale, r2) {
            let coef = -(two_lam * s);
            let kc = k * coef;
            h += kc;
            for i in 0..N {
                gv[i] -= k * self.gamma[i];
                gd[i] += kc * d[i];
            }
        }
        for i in 0..N {
            grad[i] = two_lam * (gv[i] - gd[i]);
        }
        h
    }

    /// h(x) alone.
    pub fn value(&self, x: &[T; N]) -> T {
        let mut g = [T::ZERO; N];
        self.value_and_gradient(x, &mut g)
    }
}

impl<T: Scalar, const N: usize, const K: usize> BaseDs<T, N, K> {
    /// The posterior weights γ_k(x) of the components (log-sum-exp; written to `w`, which must
    /// have at least as many entries as there are components). Where every density underflows
    /// the weights fall back to the priors: any convex combination of the A_k is stable under
    /// the shared P, so the fallback keeps the DS stable.
    pub fn weights(&self, x: &[T; N], w: &mut [T]) {
        let n = self.components.len().min(w.len());
        let mut best = T::ZERO;
        let mut any = false;
        for (k, c) in self.components.iter().take(n).enumerate() {
            // ‖L⁻¹(x − μ)‖² by forward substitution.
            let mut z = [T::ZERO; N];
            let mut q = T::ZERO;
            for i in 0..N {
                let mut r = x[i] - c.mean[i];
                for (j, zj) in z.iter().enumerate().take(i) {
                    r -= c.chol[i][j] * *zj;
                }
                z[i] = r / c.chol[i][i];
                q += z[i] * z[i];
            }
            let logit = c.log_norm - T::from_f64(0.5) * q;
            w[k] = logit;
            if logit.is_finite() && (!any || logit > best) {
                best = logit;
                any = true;
            }
        }
        let mut sum = T::ZERO;
        for (k, c) in self.components.iter().take(n).enumerate() {
            w[k] = if any {
                if w[k].is_finite() {
                    (w[k] - best).exp()
                } else {
                    T::ZERO
                }
            } else {
                c.prior
            };
            sum += w[k];
        }
        for wk in w.iter_mut().take(n) {
            *wk = *wk / sum;
        }
    }

    /// f(x) = Σ_k γ_k(x) A_k (x − x*), written to `out`.
    pub fn velocity(&self, x: &[T; N], attractor: &[T; N], out: &mut [T; N]) {
        let mut d = [T::ZERO; N];
        for i in 0..N {
            d[i] = x[i] - attractor[i];
        }
        *out = [T::ZERO; N];
        if self.kind == BaseDsKind::Linear || self.components.len() == 1 {
            if let Some(c) = self.components.first() {
                mat_vec_acc(&c.a, &d, T::ONE, out);
            }
            return;
        }
        let mut w = [T::ZERO; K];
        self.weights(x, &mut w);
        for (c, &wk) in self.components.iter().zip(w.iter()) {
            mat_vec_acc(&c.a, &d, wk, out);
        }
    }
}

#[inline(always)]
fn mat_vec_acc<T: Scalar, const N: usize>(a: &[[T; N]; N], d: &[T; N], w: T, out: &mut [T; N]) {
    for i in 0..N {
        let mut s = T::ZERO;
        for j in 0..N {
            s += a[i][j] * d[j];
        }
        out[i] += w * s;
    }
}

/// Below this largest gradient component (MIN_POSITIVE / EPSILON: about 1e-31 in f32, 2e-292 in
/// f64) the gradient is treated as zero: its smaller components would be subnormal, and n could
/// not be formed to working precision.
pub fn gradient_floor<T: Scalar>() -> T {
    T::MIN_POSITIVE / T::EPSILON
}

/// The modulation of math §4: only the component of `v0` along n = ∇h/‖∇h‖ changes, to
/// max(ε_eff, nᵀv0). Where ∇h is below [`gradient_floor`] (numerically zero: at x*, or far from
/// every support vector), `v0` passes unchanged.
#[inline]
pub fn modulate<T: Scalar, const N: usize>(v0: &[T; N], grad: &[T; N], eps_eff: T) -> [T; N] {
    // n is formed from ∇h scaled to a largest entry of 1, so its norm is accurate even where
    // ‖∇h‖² would underflow.
    let mut gmax = T::ZERO;
    for g in grad {
        gmax = gmax.max(g.abs());
    }
    if !(gmax >= gradient_floor::<T>()) || !gmax.is_finite() {
        return *v0;
    }
    let inv_max = T::ONE / gmax;
    let mut n = [T::ZERO; N];
    let mut n2 = T::ZERO;
    for i in 0..N {
        n[i] = grad[i] * inv_max;
        n2 += n[i] * n[i];
    }
    let inv_norm = T::ONE / n2.sqrt();
    let mut d = T::ZERO;
    for i in 0..N {
        n[i] = n[i] * inv_norm;
        d += n[i] * v0[i];
    }
    let shift = d.max(eps_eff) - d;
    let mut out = *v0;
    for i in 0..N {
        out[i] += shift * n[i];
    }
    out
}

impl<T: Scalar, const N: usize, const M: usize, const S: usize, const K: usize> Model<T, N, M, S, K> {
    /// ε_eff at `x` for a class with attractor `attractor`: ε·min(1, ‖x − x*‖/fade_radius).
    pub fn effective_epsilon(&self, x: &[T; N], attractor: &[T; N]) -> T {
        let mut r2 = T::ZERO;
        for i in 0..N {
            let d = x[i] - attractor[i];
            r2 += d * d;
        }
        let r = r2.sqrt();
        if r >= self.fade_radius {
            self.epsilon
        } else {
            self.epsilon * (r / self.fade_radius)
        }
    }

    /// Evaluates every class at `x` and the modulated velocity of the winner.
    pub fn evaluate(&self, x: &[T; N]) -> Result<Evaluation<T, N, M>, EvalError> {
        let mut out = Evaluation::default();
        self.evaluate_into(x, &mut out)?;
        Ok(out)
    }

    /// [`Model::evaluate`] into a caller-owned output (the 1 kHz loop keeps one).
    pub fn evaluate_into(&self, x: &[T; N], out: &mut Evaluation<T, N, M>) -> Result<(), EvalError> {
        if self.classes.is_empty() {
            return Err(EvalError::NoClasses);
        }
        let x = clamp_point(x)?;
        out.h = [T::ZERO; M];
        let mut g = [T::ZERO; N];
        for (m, class) in self.classes.iter().enumerate() {
            let h = class.value_and_gradient(&x, &mut g);
            out.h[m] = h;
            if m == 0 || h > out.h[out.winner] {
                out.winner = m;
                out.grad = g;
            }
        }
        let class = &self.classes[out.winner];
        class.base.velocity(&x, &class.attractor, &mut out.base_velocity);
        let eps = self.effective_epsilon(&x, &class.attractor);
        out.velocity = modulate(&out.base_velocity, &out.grad, eps);
        Ok(())
    }
}

//! Evaluation of a model at a point: h_m(x) and ∇h_m(x) of every class, the winning class, its
//! base dynamics and the modulated velocity. No allocation, no panics, a finite result for every
//! finite input.
//!
//! Coordinates are clamped to ±[`COORD_LIMIT`] first: beyond that no robot workspace exists, and
//! it keeps every intermediate value finite in f32 (squared distances stay below 10³⁷).

use crate::model::{BaseDs, BaseDsKind, Centre, Class, Model};
use crate::scalar::{Scalar, ScalarKind};

#[cfg(all(target_arch = "arm", target_abi = "eabihf", target_os = "none"))]
mod m4;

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

impl core::error::Error for EvalError {}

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

/// The f32 kernel is computed in units of 2^−10·c (see [`exp2_neg_f32`]), so that its polynomial
/// can be monic (one multiplication fewer per support vector) while the kernel keeps about its
/// magnitude (the unit is 1.358); h and ∇h are multiplied by the unit once per class.
const F32_KERNEL_UNIT: f64 = 1.326_470_848_2e-3 * 1024.0;

/// 2^(−u)/[`F32_KERNEL_UNIT`] for 0 ≤ u < 125.5, `None` from there on (also for u = +∞),
/// within 2e−7 relative (≈ 3.3 units of 2^−24): u = n − w with n = round(u) and |w| ≤ ½, a monic
/// quintic for 2^w/c, then n + 10 subtracted from the exponent field (2^w/c lies in
/// [2^9.5, 2^10.1], so the result stays normal). No call, one branch: this is the kernel of every
/// support vector. `u` must not be negative or NaN.
#[inline(always)]
fn exp2_neg_f32(u: f32) -> Option<f32> {
    let m = u + F32_ROUND;
    if m.to_bits() > F32_KEPT_BITS {
        return None;
    }
    Some(exp2_neg_f32_tail(u, m))
}

/// 1.5·2²³ + 10: adding it to u rounds u to an integer n and adds 10, both of which land in the
/// low mantissa bits (the bits of 1.5·2²³ itself shift out below).
const F32_ROUND: f32 = 12_582_912.0 + 10.0;

/// The largest bits of m = u + [`F32_ROUND`] whose kernel is kept: n ≤ [`F32_KERNEL_LIMIT`]
/// (larger u, also u ≥ 2²² and +∞, give larger bits).
const F32_KEPT_BITS: u32 = F32_ROUND.to_bits() + F32_KERNEL_LIMIT;

/// E0…E4 of [`exp2_neg_f32_tail`]'s polynomial.
const F32_POLY: [f32; 5] = [753.880_1, 522.549_74, 181.098_83, 41.845_844, 7.291_159_6];

/// The rest of [`exp2_neg_f32`] given m = u + [`F32_ROUND`] (meaningful where n ≤ 125).
#[inline(always)]
fn exp2_neg_f32_tail(u: f32, m: f32) -> f32 {
    // c·(E0 + E1·w + … + E4·w⁴ + w⁵) ≈ 2^w on |w| ≤ ½ within 1.98e−7 relative, evaluated in f32
    // (a near-minimax quintic made monic, its coefficients then tuned by a few ulps in f32), with
    // c = 1.3264708482e−3.
    let [e0, e1, e2, e3, e4] = F32_POLY;
    let n = m - F32_ROUND; // round(u), exactly
    let w = n - u; // exactly, |w| ≤ ½
    let w2 = w * w;
    // 2^w / c
    let p = (e0 + e1 * w) + w2 * ((e2 + e3 * w) + w2 * (e4 + w));
    // The low bits of m hold n + 10; shifted by 23 only (n + 10)·2²³ survives.
    f32::from_bits(p.to_bits().wrapping_sub(m.to_bits() << 23))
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

/// The unit [`kernel`] returns its values in: [`F32_KERNEL_UNIT`] in f32, 1 in f64.
#[inline(always)]
fn kernel_unit<T: Scalar>() -> T {
    if T::KIND == ScalarKind::F32 {
        T::from_f64(F32_KERNEL_UNIT)
    } else {
        T::ONE
    }
}

/// exp(−λr²) in units of [`kernel_unit`], given `scale` = [`kernel_scale`]`(λ)`, or `None` where
/// it is negligible: below 2^−125 in f32, exactly 0 in f64 (libm's exp, to full f64 accuracy).
/// The f32 branch goes through `to_f64`/`from_f64`, which for `T = f32` are an exact round trip
/// that compiles away.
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

/// The contribution of one kernel term at offset d = x − c: h gains k·(ay + dᵀq) and ∇h gains
/// k·q − 2λ·k·(ay + dᵀq)·d. `q` is 2λβv̂ for a centre (precomputed, see [`Centre`]) and −2λγ for
/// the attractor term.
#[inline(always)]
fn accumulate<T: Scalar, const N: usize>(
    x: &[T; N],
    c: &[T; N],
    ay: T,
    q: &[T; N],
    scale: T,
    acc: &mut (T, [T; N], [T; N]),
) {
    let mut d = [T::ZERO; N];
    for i in 0..N {
        d[i] = x[i] - c[i];
    }
    let mut r2 = T::ZERO;
    if let Some(&d0) = d.first() {
        r2 = d0 * d0;
    }
    for &di in d.iter().skip(1) {
        r2 += di * di;
    }
    let Some(k) = kernel(scale, r2) else { return };
    let mut coef = ay;
    for i in 0..N {
        coef += d[i] * q[i];
    }
    let kc = k * coef;
    acc.0 += kc;
    for i in 0..N {
        acc.1[i] += k * q[i];
        acc.2[i] += kc * d[i];
    }
}

/// The attractor terms of one class at d = x − x*, k = k(x, x*), added to the sums in the form
/// of [`accumulate`] (h gains k·coef, ∇h gains k·q − 2λ·k·coef·d):
///
/// - γ: −2λk·γᵀd, a centre at x* with q = −2λγ (coef = dᵀq);
/// - Z: −k·(4λ²·dᵀZd − 2λ·tr Z), with ∇ = −k·[8λ²·Zd − 2λ·d·(4λ²·dᵀZd − 2λ·tr Z)]. With
///   e = 2λd and u = Ze this is coef += 2λ·tr Z − eᵀu and q −= 2·2λ·u (q varies with x here).
///
/// The kernel is the one of the centres ([`kernel`]: the same scale and unit, and both terms are
/// dropped together where it is negligible), and nothing of the Z term is computed before that
/// test: it is formed from e = 2λd, which is small wherever the kernel is kept (in f32
/// λ‖d‖² < 87, so ‖e‖² < 348λ), so that eᵀZe stays finite in f32 even for a tiny λ and an x far
/// from x*, where dᵀZd itself would overflow. Z = 0 adds only zeros.
#[inline(always)]
fn accumulate_attractor<T: Scalar, const N: usize>(
    x: &[T; N],
    attractor: &[T; N],
    gamma: &[T; N],
    z: &[[T; N]; N],
    two_lam: T,
    scale: T,
    acc: &mut Sums<T, N>,
) {
    let mut d = [T::ZERO; N];
    for i in 0..N {
        d[i] = x[i] - attractor[i];
    }
    let mut r2 = T::ZERO;
    if let Some(&d0) = d.first() {
        r2 = d0 * d0;
    }
    for &di in d.iter().skip(1) {
        r2 += di * di;
    }
    let Some(k) = kernel(scale, r2) else { return };
    // Sums start from their first term rather than from 0, which would cost an instruction each
    // (0 + v is not v for v = −0, so the compiler keeps the addition). coef starts at 2λ·tr Z,
    // +0 for Z = 0, so that the γ part is summed as `accumulate` sums it.
    let mut tr = T::ZERO;
    if let Some(z0) = z.first() {
        tr = z0[0];
    }
    for (i, zi) in z.iter().enumerate().skip(1) {
        tr += zi[i];
    }
    let mut coef = two_lam * tr;
    // γ, as a centre at x* with q = −2λγ.
    let mut q = [T::ZERO; N];
    for i in 0..N {
        q[i] = -(two_lam * gamma[i]);
    }
    for i in 0..N {
        coef += d[i] * q[i];
    }
    // Z: coef −= eᵀu and q −= 2·2λ·u, with e = 2λd and u = Ze.
    let mut e = [T::ZERO; N];
    for i in 0..N {
        e[i] = two_lam * d[i];
    }
    let four_lam = two_lam + two_lam;
    for i in 0..N {
        let mut u = z[i][0] * e[0];
        for j in 1..N {
            u += z[i][j] * e[j];
        }
        coef -= e[i] * u;
        q[i] -= four_lam * u;
    }
    let kc = k * coef;
    acc.0 += kc;
    for i in 0..N {
        acc.1[i] += k * q[i];
        acc.2[i] += kc * d[i];
    }
}

/// The sums of one class's kernel terms: Σ k·coef, Σ k·q, Σ k·coef·d (kept apart so that no
/// sum waits on another).
type Sums<T, const N: usize> = (T, [T; N], [T; N]);

/// How many support vectors [`Class::value_and_gradient`] takes side by side: 16 on hosts with
/// SIMD (x86-64, AArch64), where the lanes' arithmetic becomes vector instructions (four SSE
/// vectors per operation on x86-64's baseline; 16 measured about twice as fast as one after
/// another, and faster than 4, 8 or 32); 1 on everything else (the Cortex-M4F), where one
/// support vector after another with an early exit for a negligible kernel is cheapest (for
/// f32, N = 3 in hand-written Thumb-2 on hard-float bare-metal Arm: module `m4`). Both
/// compute the same terms and drop the same negligible kernels; the lanes change only the order
/// of the sums, so h and ∇h may differ between host and target in the last bits.
pub const EVAL_LANES: usize = if cfg!(any(target_arch = "x86_64", target_arch = "aarch64")) { 16 } else { 1 };

/// [`kernel`] without the branch, for the lane-wise sweep: the kernel (0 where it is negligible)
/// and whether it is kept (the same rule as [`kernel`]'s `None`).
#[inline(always)]
fn kernel_lane<T: Scalar>(scale: T, r2: T) -> (T, bool) {
    if T::KIND == ScalarKind::F32 {
        let (k, keep) = exp2_neg_f32_select((scale * r2).to_f64() as f32);
        (T::from_f64(k as f64), keep)
    } else {
        let k = (-(scale * r2)).exp();
        (k, k != T::ZERO)
    }
}

/// [`exp2_neg_f32`] as (value, kept) with a select instead of the early return (the value is 0
/// where it is not kept, whatever the polynomial gave there).
#[inline(always)]
fn exp2_neg_f32_select(u: f32) -> (f32, bool) {
    let m = u + F32_ROUND;
    let keep = m.to_bits() <= F32_KEPT_BITS;
    let k = exp2_neg_f32_tail(u, m);
    (if keep { k } else { 0.0 }, keep)
}

impl<T: Scalar, const N: usize, const S: usize, const K: usize> Class<T, N, S, K> {
    /// h(x) and ∇h(x) (written to `grad`) in one pass over the support vectors.
    ///
    /// `x` must be finite and within ±[`COORD_LIMIT`] ([`Model::evaluate`] ensures both).
    ///
    /// Per centre: d = x − c, k = exp(−λ‖d‖²), coef = ay + dᵀq with q = 2λβv̂ (precomputed when
    /// the centres or λ are set), then h += k·coef and ∇h += k·q − 2λ·k·coef·d; the factor 2λ of
    /// the second gradient sum and the kernel's unit are applied once at the end. In f32 the
    /// kernel is computed by a polynomial (within 2e−7 relative of exp, plus the rounding of
    /// λr² that any exp of it has) and kernel values below 2^−125 (round(λ·log₂e·‖d‖²) > 125) are
    /// dropped; in f64 it is libm's exp, and only values that underflow to 0 are dropped. The
    /// support vectors are taken [`EVAL_LANES`] at a time; one after another on the Cortex-M4F,
    /// where f32 classes of dimension 3 run a hand-written kernel with the same operations
    /// (module `m4`, bit-identical to the Rust loop). The attractor terms, γ and the curvature Z
    /// (h gains −2λk*·γᵀd − k*·(4λ²·dᵀZd − 2λ·tr Z), d = x − x*, k* = k(x, x*)), are added once
    /// per class after the sweep, in Rust on every path, with the same kernel and the same
    /// dropping rule.
    #[inline]
    pub fn value_and_gradient(&self, x: &[T; N], grad: &mut [T; N]) -> T {
        let scale = kernel_scale(self.precision);
        let sums = if EVAL_LANES > 1 { self.sweep_lanes::<EVAL_LANES>(x, scale) } else { self.sweep(x, scale) };
        self.finish(x, scale, sums, grad)
    }

    /// [`Class::value_and_gradient`] with one support vector after another whatever
    /// [`EVAL_LANES`] is (what the Cortex-M4F runs; for tests on the host).
    #[doc(hidden)]
    pub fn value_and_gradient_sequential(&self, x: &[T; N], grad: &mut [T; N]) -> T {
        let scale = kernel_scale(self.precision);
        let sums = self.sweep(x, scale);
        self.finish(x, scale, sums, grad)
    }

    /// [`Class::value_and_gradient_sequential`] without the Cortex-M4F kernel (module `m4`) even
    /// where it exists: the reference the M4 benchmark checks that kernel against, bit for bit.
    #[doc(hidden)]
    pub fn value_and_gradient_portable(&self, x: &[T; N], grad: &mut [T; N]) -> T {
        let scale = kernel_scale(self.precision);
        let sums = self.sweep_portable(x, scale);
        self.finish(x, scale, sums, grad)
    }

    /// The kernel sums, one support vector after another: the hand-written kernel where there is
    /// one (f32, N = 3 on hard-float Arm), [`Class::sweep_portable`] otherwise.
    #[inline(always)]
    fn sweep(&self, x: &[T; N], scale: T) -> Sums<T, N> {
        #[cfg(all(target_arch = "arm", target_abi = "eabihf", target_os = "none"))]
        {
            use core::any::Any;
            let mut acc = (T::ZERO, [T::ZERO; N], [T::ZERO; N]);
            if let (Some(c), Some(x), Some(&scale), Some(out)) = (
                (self as &dyn Any).downcast_ref::<Class<f32, 3, S, K>>(),
                (x as &dyn Any).downcast_ref::<[f32; 3]>(),
                (&scale as &dyn Any).downcast_ref::<f32>(),
                (&mut acc as &mut dyn Any).downcast_mut::<Sums<f32, 3>>(),
            ) {
                m4::sweep(&c.centres, x, scale, out);
                return acc;
            }
        }
        self.sweep_portable(x, scale)
    }

    /// The kernel sums, one support vector after another, in Rust.
    #[inline(always)]
    fn sweep_portable(&self, x: &[T; N], scale: T) -> Sums<T, N> {
        let mut acc = (T::ZERO, [T::ZERO; N], [T::ZERO; N]);
        // Four centres per iteration: the loop's own instructions (pointer step, count, branch)
        // are shared, and each centre keeps its own early exit for a negligible kernel.
        let mut quads = self.centres.chunks_exact(4);
        for p in &mut quads {
            if let [a, b, c, d] = p {
                accumulate(x, &a.x, a.ay, &a.q, scale, &mut acc);
                accumulate(x, &b.x, b.ay, &b.q, scale, &mut acc);
                accumulate(x, &c.x, c.ay, &c.q, scale, &mut acc);
                accumulate(x, &d.x, d.ay, &d.q, scale, &mut acc);
            }
        }
        for c in quads.remainder() {
            accumulate(x, &c.x, c.ay, &c.q, scale, &mut acc);
        }
        acc
    }

    /// The kernel sums, `L` support vectors side by side (lane l takes centres l, l + L, …, the
    /// last len mod L one after another), branch-free within a block: a negligible kernel and
    /// its coefficient are selected to 0 (not multiplied by 0, which could meet an overflowed
    /// coefficient far from the centre).
    #[inline(always)]
    fn sweep_lanes<const L: usize>(&self, x: &[T; N], scale: T) -> Sums<T, N> {
        let mut h = [T::ZERO; L];
        let mut gq = [[T::ZERO; L]; N];
        let mut gd = [[T::ZERO; L]; N];
        let mut blocks = self.centres.chunks_exact(L);
        for b in &mut blocks {
            let Ok(b) = <&[Centre<T, N>; L]>::try_from(b) else { continue };
            // Lane-major copies of the block (each line below is one vector operation).
            let mut d = [[T::ZERO; L]; N];
            let mut q = [[T::ZERO; L]; N];
            let mut coef = [T::ZERO; L];
            for l in 0..L {
                coef[l] = b[l].ay;
            }
            for i in 0..N {
                for l in 0..L {
                    d[i][l] = x[i] - b[l].x[i];
                    q[i][l] = b[l].q[i];
                }
            }
            let mut r2 = [T::ZERO; L];
            for di in &d {
                for l in 0..L {
                    r2[l] += di[l] * di[l];
                }
            }
            for i in 0..N {
                for l in 0..L {
                    coef[l] += d[i][l] * q[i][l];
                }
            }
            let mut k = [T::ZERO; L];
            let mut kc = [T::ZERO; L];
            for l in 0..L {
                let (kl, keep) = kernel_lane(scale, r2[l]);
                k[l] = kl;
                kc[l] = kl * if keep { coef[l] } else { T::ZERO };
                h[l] += kc[l];
            }
            for i in 0..N {
                for l in 0..L {
                    gq[i][l] += k[l] * q[i][l];
                    gd[i][l] += kc[l] * d[i][l];
                }
            }
        }
        let mut acc = (T::ZERO, [T::ZERO; N], [T::ZERO; N]);
        for c in blocks.remainder() {
            accumulate(x, &c.x, c.ay, &c.q, scale, &mut acc);
        }
        for l in 0..L {
            acc.0 += h[l];
            for i in 0..N {
                acc.1[i] += gq[i][l];
                acc.2[i] += gd[i][l];
            }
        }
        acc
    }

    /// Adds the attractor terms (γ and Z, [`accumulate_attractor`]) to the sums and forms h and
    /// ∇h. Every evaluation path ends here, so the attractor terms are the same Rust code
    /// whichever sweep (lanes, sequential, the M4 kernel) summed the centres.
    #[inline(always)]
    fn finish(&self, x: &[T; N], scale: T, mut acc: Sums<T, N>, grad: &mut [T; N]) -> T {
        let two_lam = self.precision + self.precision;
        accumulate_attractor(x, &self.attractor, &self.gamma, &self.curvature, two_lam, scale, &mut acc);
        let unit = kernel_unit::<T>();
        let (hs, gq, gd) = acc;
        for i in 0..N {
            grad[i] = unit * (gq[i] - two_lam * gd[i]);
        }
        self.bias + unit * hs
    }

    /// h(x) alone.
    pub fn value(&self, x: &[T; N]) -> T {
        let mut g = [T::ZERO; N];
        self.value_and_gradient(x, &mut g)
    }

    /// The Hessian of h at `x` (written to `out`, symmetric), in `T` with the evaluator's kernel
    /// (`kernel`: the same scale, unit and dropping rule as [`Class::value_and_gradient`]).
    ///
    /// The control loop never forms it: it is for checks of a stored model (the trainer's fit
    /// report: is x* a strict maximum of h as stored, in its own scalar type). Every term is
    /// k·f(d) with k = exp(−λ‖d‖²) and f = ay + dᵀq for a centre, f = 2λ·tr Z + dᵀq_γ − eᵀZe
    /// (e = 2λd, q_γ = −2λγ) for the attractor, so that
    /// ∇²(kf) = k·[∇²f − 2λ(d∇fᵀ + ∇f dᵀ) + f·(4λ²ddᵀ − 2λI)], with ∇f = q (centres) or
    /// q_γ − 2·2λ·Ze (attractor), and ∇²f = 0 or −4λ²·2Z. Summed one centre after another.
    /// `x` must be finite and within ±[`COORD_LIMIT`].
    pub fn hessian(&self, x: &[T; N], out: &mut [[T; N]; N]) {
        let scale = kernel_scale(self.precision);
        let two_lam = self.precision + self.precision;
        let mut acc = [[T::ZERO; N]; N];
        let term = |d: &[T; N], k: T, f: T, gf: &[T; N], acc: &mut [[T; N]; N]| {
            for i in 0..N {
                for j in 0..N {
                    let mut v = f * (two_lam * two_lam * d[i] * d[j]) - two_lam * (d[i] * gf[j] + gf[i] * d[j]);
                    if i == j {
                        v -= f * two_lam;
                    }
                    acc[i][j] += k * v;
                }
            }
        };
        for c in self.centres.iter() {
            let mut d = [T::ZERO; N];
            let mut r2 = T::ZERO;
            for i in 0..N {
                d[i] = x[i] - c.x[i];
                r2 += d[i] * d[i];
            }
            let Some(k) = kernel(scale, r2) else { continue };
            let mut f = c.ay;
            for i in 0..N {
                f += d[i] * c.q[i];
            }
            term(&d, k, f, &c.q, &mut acc);
        }
        let mut d = [T::ZERO; N];
        let mut r2 = T::ZERO;
        for i in 0..N {
            d[i] = x[i] - self.attractor[i];
            r2 += d[i] * d[i];
        }
        if let Some(k) = kernel(scale, r2) {
            let z = &self.curvature;
            let mut e = [T::ZERO; N];
            for i in 0..N {
                e[i] = two_lam * d[i];
            }
            let mut f = T::ZERO;
            for (i, zi) in z.iter().enumerate() {
                f += zi[i];
            }
            f = two_lam * f;
            let four_lam = two_lam + two_lam;
            let mut gf = [T::ZERO; N];
            for i in 0..N {
                gf[i] = -(two_lam * self.gamma[i]);
                f += d[i] * gf[i];
            }
            for i in 0..N {
                let mut u = T::ZERO;
                for j in 0..N {
                    u += z[i][j] * e[j];
                }
                f -= e[i] * u;
                gf[i] -= four_lam * u;
            }
            term(&d, k, f, &gf, &mut acc);
            for i in 0..N {
                for j in 0..N {
                    // ∇²f = −8λ²Z.
                    acc[i][j] -= k * (two_lam * four_lam * z[i][j]);
                }
            }
        }
        let unit = kernel_unit::<T>();
        for i in 0..N {
            for j in 0..N {
                let s = (acc[i][j] + acc[j][i]) * T::from_f64(0.5);
                out[i][j] = unit * s;
            }
        }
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
        n[i] *= inv_norm;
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

//! sin and cos of joint angles in single precision.
//!
//! libm's `sincosf` computes in f64, which a Cortex-M4F (single-precision FPU) runs in software:
//! about 2,150 instructions per call, and the forward kinematics needs 16 of them per step. In
//! f32, [`sin_cos`] reduces the angle by π/2 with a three-part Cody–Waite constant and evaluates
//! minimax polynomials on [−π/4, π/4] (the Cephes `sinf`/`cosf` coefficients): about 40
//! instructions, within 1.2e−7 of the true values (asserted in the tests over ±[`F32_RANGE`]).
//! Beyond that range the angle is first reduced by `x mod 2π_f32` (an exact `fmodf`), whose
//! error against the true reduction, `n·(2π_f32 − 2π)`, stays below half the spacing of f32 at
//! `x`: no f64 on any path (the M4 benchmark checks the step's call graph). For every other
//! scalar type it is `RealField::sin_cos` (libm).

use core::any::Any;

use nalgebra::RealField;

/// |x| up to which the f32 reduction is used (rad); the three-part π/2 keeps the reduced angle
/// accurate to about 2⁻²⁴ there.
pub const F32_RANGE: f32 = 8192.0;

/// `(sin x, cos x)`.
#[inline]
pub fn sin_cos<T: RealField + Copy>(x: T) -> (T, T) {
    if let Some(&x32) = (&x as &dyn Any).downcast_ref::<f32>() {
        let (s, c) = sin_cos_f32(x32);
        if let (Some(&s), Some(&c)) = ((&s as &dyn Any).downcast_ref::<T>(), (&c as &dyn Any).downcast_ref::<T>()) {
            return (s, c);
        }
    }
    x.sin_cos()
}

/// `(sin x, cos x)` in f32: polynomial for |x| ≤ [`F32_RANGE`], after an exact reduction by
/// 2π_f32 beyond; NaN for NaN and ±∞.
pub fn sin_cos_f32(x: f32) -> (f32, f32) {
    if !x.is_finite() {
        return (f32::NAN, f32::NAN);
    }
    let x = if x.abs() > F32_RANGE { libm::fmodf(x, core::f32::consts::TAU) } else { x };
    let a = x.abs();
    // j = the nearest even multiple of π/4 at or below…above |x|: |x| − j·π/4 ∈ [−π/4, π/4].
    const FOUR_OVER_PI: f32 = 1.273_239_5;
    const DP1: f32 = 0.785_156_25;
    const DP2: f32 = 2.418_756_5e-4;
    const DP3: f32 = 3.774_895e-8;
    let mut j = (a * FOUR_OVER_PI) as u32;
    j = (j + 1) & !1;
    let y = j as f32;
    let z = ((a - y * DP1) - y * DP2) - y * DP3;
    let zz = z * z;
    let sp = ((-1.951_529_6e-4 * zz + 8.332_161e-3) * zz - 1.666_665_5e-1) * zz * z + z;
    let cp = ((2.443_315_7e-5 * zz - 1.388_731_6e-3) * zz + 4.166_664_6e-2) * zz * zz - 0.5 * zz + 1.0;
    let (s, c) = match (j >> 1) & 3 {
        0 => (sp, cp),
        1 => (cp, -sp),
        2 => (-sp, -cp),
        _ => (-cp, sp),
    };
    (if x < 0.0 { -s } else { s }, c)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(x: f32) -> f64 {
        let (s, c) = sin_cos_f32(x);
        let (rs, rc) = (x as f64).sin_cos();
        ((s as f64 - rs).abs()).max((c as f64 - rc).abs())
    }

    #[test]
    fn matches_f64_over_the_range() {
        let mut worst = (0.0f64, 0.0f32);
        // Every 1e-3 rad over ±20 rad (joint angles), then sparse to ±F32_RANGE.
        let dense = (-20_000..=20_000).map(|i| i as f32 * 1e-3);
        let sparse = (-100_000..=100_000).map(|i| i as f32 * (F32_RANGE / 100_000.0));
        for x in dense.chain(sparse) {
            let e = check(x);
            if e > worst.0 {
                worst = (e, x);
            }
        }
        assert!(worst.0 < 1.2e-7, "error {:e} at {}", worst.0, worst.1);
    }

    #[test]
    fn exact_points_and_edges() {
        assert_eq!(sin_cos_f32(0.0), (0.0, 1.0));
        assert_eq!(sin_cos_f32(-0.0).1, 1.0);
        for &x in
            &[core::f32::consts::FRAC_PI_4, core::f32::consts::FRAC_PI_2, core::f32::consts::PI, -2.07, 2.97, F32_RANGE]
        {
            assert!(check(x) < 1.2e-7, "{x}");
        }
        // Beyond the range: within half the spacing of f32 at x (plus the polynomial's error).
        for x in [8192.5f32, -1e4, 1e5, 1e6, -3.3e7, 1e9, 3e38] {
            let half_ulp = (f32::from_bits(x.abs().to_bits() + 1) - x.abs()) as f64 / 2.0;
            let (s, c) = sin_cos_f32(x);
            let (rs, rc) = (x as f64).sin_cos();
            assert!((s as f64 - rs).abs() <= half_ulp + 2e-7, "sin {x}: {s} vs {rs}");
            assert!((c as f64 - rc).abs() <= half_ulp + 2e-7, "cos {x}: {c} vs {rc}");
        }
        let (s, c) = sin_cos_f32(f32::NAN);
        assert!(s.is_nan() && c.is_nan());
        let (s, c) = sin_cos_f32(f32::INFINITY);
        assert!(s.is_nan() && c.is_nan());
    }

    #[test]
    fn generic_dispatch() {
        assert_eq!(sin_cos(0.5f32), sin_cos_f32(0.5));
        assert_eq!(sin_cos(0.5f64), 0.5f64.sin_cos());
    }
}

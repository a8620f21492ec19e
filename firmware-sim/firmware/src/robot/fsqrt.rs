//! Square roots for the IK's inner loops (Jacobi rotations, Cholesky pivots, braking bounds).
//!
//! In `no_std`, nalgebra's `f32::sqrt` is libm's `sqrtf`: an integer routine of about 50
//! instructions on a Cortex-M4F. Its FPU has `vsqrt.f32`, one instruction with the same
//! correctly rounded result (IEEE 754 requires it of both). On hard-float bare-metal Arm
//! (`target_abi = "eabihf"`, `target_os = "none"`, as `asvm-core`'s M4 kernel) [`sqrt`] of an
//! f32 is that instruction; for every other target and scalar it is `RealField::sqrt`.

use core::any::Any;

use nalgebra::RealField;

/// `√x` (NaN for x < 0, as `RealField::sqrt`).
#[inline(always)]
pub fn sqrt<T: RealField + Copy>(x: T) -> T {
    if let Some(&x32) = (&x as &dyn Any).downcast_ref::<f32>() {
        let r = sqrt_f32(x32);
        if let Some(&r) = (&r as &dyn Any).downcast_ref::<T>() {
            return r;
        }
    }
    x.sqrt()
}

/// `√x` in f32: the FPU's `vsqrt.f32` on hard-float bare-metal Arm, else libm's `sqrtf`.
#[inline(always)]
pub fn sqrt_f32(x: f32) -> f32 {
    #[cfg(all(target_arch = "arm", target_abi = "eabihf", target_os = "none"))]
    {
        vfp::sqrt(x)
    }
    #[cfg(not(all(target_arch = "arm", target_abi = "eabihf", target_os = "none")))]
    {
        libm::sqrtf(x)
    }
}

#[cfg(all(target_arch = "arm", target_abi = "eabihf", target_os = "none"))]
mod vfp {
    //! The operand goes through a core register and s15, which the block declares clobbered:
    //! Rust 1.95 refuses floating-point register operands on `thumbv7em-none-eabihf` (the
    //! `sreg` class wants the `vfp2` feature, which the target does not report; see
    //! `asvm-core/src/eval/m4.rs`), but accepts an explicit FPU register as a clobber.
    #![allow(unsafe_code)]

    #[inline(always)]
    pub(super) fn sqrt(x: f32) -> f32 {
        let mut bits = x.to_bits();
        // SAFETY: three register moves and a square root: no memory, no stack, no flags but the
        // FPSCR's cumulative exception bits (which any f32 operation may set); s15 is declared.
        unsafe {
            core::arch::asm!(
                "vmov s15, {0}",
                "vsqrt.f32 s15, s15",
                "vmov {0}, s15",
                inout(reg) bits,
                out("s15") _,
                options(pure, nomem, nostack),
            )
        };
        f32::from_bits(bits)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_bits_as_libm() {
        let mut s = 5u64;
        for _ in 0..100_000 {
            let x = f32::from_bits(asvm_core::rng::splitmix64(&mut s) as u32 & 0x7fff_ffff);
            let (a, b) = (sqrt(x), libm::sqrtf(x));
            assert!(a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()), "{x:e}");
        }
        assert!(sqrt(-1.0f32).is_nan());
        assert_eq!(sqrt(2.0f64), 2.0f64.sqrt());
    }
}

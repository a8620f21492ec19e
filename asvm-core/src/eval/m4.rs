//! The kernel sums of an f32 class of dimension 3 in hand-written Thumb-2 for hard-float
//! bare-metal Arm (`target_abi = "eabihf"`, `target_os = "none"`: every such Rust target has
//! Thumb-2 and a VFP whose single-precision instructions this uses; measured and checked on the
//! Cortex-M4F): `sweep_f32x3_m4.s`, the evaluator's only `unsafe`.
//!
//! It runs the same operations in the same order as the portable loop (`accumulate` in the
//! parent module), so its sums are bit-identical to it (the M4 benchmark checks that on every
//! run); it saves the compiler's 7 separate loads per centre (one `vldm` instead) and its loop
//! overhead: 36.5 instead of 43 instructions per support vector (`scripts/bench-m4.sh`).
//!
//! It is a whole function in `global_asm!`, called through the C ABI, rather than an `asm!`
//! block of loads inside the Rust loop: Rust 1.95 refuses floating-point register operands on
//! `thumbv7em-none-eabihf` (the `sreg` class wants the `vfp2` feature, which this target does not
//! report; rust-lang/rust#159976). The function saves the callee-saved registers it uses (r4, r5,
//! d8–d15), so the call clobbers only what the AAPCS-VFP lets a call clobber.

#![allow(unsafe_code)]

use crate::model::Centre;

/// What the kernel reads besides the centres: the point, λ·log₂e and the constants of the f32
/// kernel (one `vldm`).
#[repr(C)]
struct Params {
    x: [f32; 3],
    scale: f32,
    round: f32,
    neg_round: f32,
    poly: [f32; 5],
    limit_bits: u32,
}

// The offsets `sweep_f32x3_m4.s` reads at.
const _: () = {
    use core::mem::{offset_of, size_of};
    assert!(size_of::<Centre<f32, 3>>() == 44);
    assert!(offset_of!(Centre<f32, 3>, x) == 0 && offset_of!(Centre<f32, 3>, ay) == 12);
    assert!(offset_of!(Centre<f32, 3>, q) == 16);
    assert!(offset_of!(Params, scale) == 12 && offset_of!(Params, poly) == 24);
    assert!(offset_of!(Params, limit_bits) == 44);
};

core::arch::global_asm!(include_str!("sweep_f32x3_m4.s"), options(raw));

extern "C" {
    fn asvm_core_sweep_f32x3_m4(c: *const Centre<f32, 3>, count: u32, p: *const Params, acc: *mut [f32; 7]);
}

/// Adds the kernel terms of `centres` at `x` to `acc` = (Σ k·coef, Σ k·q, Σ k·coef·d), as
/// `accumulate` does centre after centre.
pub(super) fn sweep(centres: &[Centre<f32, 3>], x: &[f32; 3], scale: f32, acc: &mut (f32, [f32; 3], [f32; 3])) {
    let p = Params {
        x: *x,
        scale,
        round: super::F32_ROUND,
        neg_round: -super::F32_ROUND,
        poly: super::F32_POLY,
        limit_bits: super::F32_KEPT_BITS,
    };
    let mut sums = [acc.0, acc.1[0], acc.1[1], acc.1[2], acc.2[0], acc.2[1], acc.2[2]];
    // A class holds at most u32::MAX centres on this 32-bit target.
    let count = centres.len() as u32;
    // SAFETY: `centres` is `count` valid, #[repr(C)] `Centre<f32, 3>` of 44 bytes each (the
    // layout the kernel reads); `p` and `sums` are live locals of the layouts it reads and
    // writes (12 words, 7 words). The function follows the AAPCS-VFP: it saves r4, r5 and
    // d8-d15 and returns with the stack as it found it.
    unsafe { asvm_core_sweep_f32x3_m4(centres.as_ptr(), count, &p, &mut sums) };
    *acc = (sums[0], [sums[1], sums[2], sums[3]], [sums[4], sums[5], sums[6]]);
}

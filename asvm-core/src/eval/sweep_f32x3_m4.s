@ The kernel sums of one class for f32 centres of dimension 3, on a hard-float Armv7-M
@ (Cortex-M4F: FPv4-SP). The same operations in the same order as `accumulate` in eval.rs, so
@ the sums are bit-identical to the portable path; what differs is the instruction selection:
@ one vldm per centre (the compiler issues 7 vldr), centres four per loop iteration.
@
@   void asvm_core_sweep_f32x3_m4(const Centre<f32, 3> *c, uint32_t count,
@                                 const SweepF32x3 *p, float acc[7]);
@
@ c: `count` centres, 44 bytes apart: x0 x1 x2 ay q0 q1 q2 beta v0 v1 v2 (#[repr(C)]).
@ p: x0 x1 x2 scale round -round E0 E1 E2 E3 E4, then the kept-kernel limit as bits of m.
@ acc: h, gq0..2, gd0..2; read on entry, written on return.
@
@ Registers: s0-s2 x, s3 scale, s4 round, s5 -round, s6-s10 E0-E4, s11 h, s12-s14 gq,
@ s15-s17 gd; s18-s28 the centre just loaded (s18-s20 become d, s21 coef; s25-s28 scratch);
@ s29-s31 scratch. r0 centre pointer, r1 count, r2 bits of m, r3 acc, r4 bits of p and k,
@ r5 quads left, r12 the limit.

    .syntax unified
    .fpu     fpv4-sp-d16
    .thumb

    .macro ASVM_SV3
    vldmia   r0!, {s18-s28}
    vsub.f32 s18, s0, s18           @ d = x - c
    vsub.f32 s19, s1, s19
    vsub.f32 s20, s2, s20
    vmul.f32 s29, s18, s18          @ r2 = d0^2 + d1^2 + d2^2
    vmla.f32 s29, s19, s19
    vmla.f32 s29, s20, s20
    vmul.f32 s29, s3, s29           @ u = scale * r2
    vadd.f32 s30, s29, s4           @ m = u + round
    vmov     r2, s30
    cmp      r2, r12
    bhi      2f                     @ the kernel is negligible
    vadd.f32 s30, s30, s5           @ n = m - round
    vsub.f32 s30, s30, s29          @ w = n - u
    vmov.f32 s31, s8                @ b = E2 + E3 w
    vmla.f32 s31, s9, s30
    vadd.f32 s29, s30, s10          @ E4 + w
    vmul.f32 s25, s30, s30          @ w2
    vmla.f32 s31, s25, s29          @ b += w2 (E4 + w)
    vmov.f32 s29, s6                @ p = E0 + E1 w
    vmla.f32 s29, s7, s30
    vmla.f32 s29, s25, s31          @ p += w2 b
    vmov     r4, s29
    sub.w    r4, r4, r2, lsl #23    @ k: n + 10 off the exponent field
    vmov     s29, r4
    vmla.f32 s21, s18, s22          @ coef = ay + d . q
    vmla.f32 s21, s19, s23
    vmla.f32 s21, s20, s24
    vmul.f32 s30, s29, s21          @ kc = k coef
    vadd.f32 s11, s11, s30          @ h += kc
    vmla.f32 s12, s29, s22          @ gq += k q
    vmla.f32 s13, s29, s23
    vmla.f32 s14, s29, s24
    vmla.f32 s15, s30, s18          @ gd += kc d
    vmla.f32 s16, s30, s19
    vmla.f32 s17, s30, s20
2:
    .endm

    .section .text.asvm_core_sweep_f32x3_m4,"ax",%progbits
    .globl   asvm_core_sweep_f32x3_m4
    .type    asvm_core_sweep_f32x3_m4,%function
    .p2align 2
    .thumb_func
asvm_core_sweep_f32x3_m4:
    push     {r4, r5}
    vpush    {d8-d15}
    vldmia   r2, {s0-s10}
    ldr      r12, [r2, #44]
    vldmia   r3, {s11-s17}
    lsrs     r5, r1, #2
    beq      .Lasvm_sweep3_rest
.Lasvm_sweep3_quads:
    ASVM_SV3
    ASVM_SV3
    ASVM_SV3
    ASVM_SV3
    subs     r5, r5, #1
    bne      .Lasvm_sweep3_quads
.Lasvm_sweep3_rest:
    ands     r1, r1, #3
    beq      .Lasvm_sweep3_done
.Lasvm_sweep3_one:
    ASVM_SV3
    subs     r1, r1, #1
    bne      .Lasvm_sweep3_one
.Lasvm_sweep3_done:
    vstmia   r3, {s11-s17}
    vpop     {d8-d15}
    pop      {r4, r5}
    bx       lr
    .size    asvm_core_sweep_f32x3_m4, . - asvm_core_sweep_f32x3_m4

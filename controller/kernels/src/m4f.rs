//! The f32 kernels in Thumb-2 VFP assembly for a Cortex-M4F (feature `m4f-asm`): the weight
//! sweep, the Gaussian basis and the FPU's square root, each with the portable code's
//! operations in its order (the same bits; `tools/mcu/run-qemu` checks on every run).

use crate::exp::{f32_exp, EXP_Q_F32};
use rbfst_controller::NJ;

const _: () = assert!(NJ == 6, "the assembly sweep is written for 6 joints");

/// The routine's in/out block: `c` (read), `out` (read as the initial sums, written), the
/// number of row pairs (at least 1).
#[repr(C)]
struct Io {
    c: [f32; NJ],
    out: [f32; NJ],
    pairs: u32,
}

extern "C" {
    /// `rows`: N x 6 weights, node-major; `a`, `phi`: N values each; N = 2 `io.pairs`.
    fn rbfst_m4f_adapt_rows_and_output(rows: *mut f32, a: *const f32, phi: *const f32, io: *mut Io);
}

/// [`crate::FastReal::adapt_rows_and_output`] for f32 and an even N >= 2 (the caller checks).
/// Two rows (12 weights) move with one VLDM and one VSTM; the six `c_k`, the six sums and both
/// nodes' `a_i`, `phi_i` stay in registers: per node i (ascending), per joint k,
/// `t = c_k * a_i` (VMUL), `w = W_ik + t` (VADD), `t = w * phi_i` (VMUL), `out_k = out_k + t`
/// (VADD), as [`crate::exp::adapt_rows_and_output_loop`].
/// Real-time safe: no allocation, no branch but the loop's; 56 bytes of stack (s16-s29).
#[inline(always)]
pub(crate) fn adapt_rows_and_output<const N: usize>(rows: &mut [[f32; NJ]; N], a: &[f32; N], phi: &[f32; N], c: &[f32; NJ]) -> [f32; NJ] {
    debug_assert!(N >= 2 && N % 2 == 0);
    let mut io = Io { c: *c, out: [0.0; NJ], pairs: (N / 2) as u32 };
    // SAFETY: `rows` holds 6 N f32 (N x [f32; 6], contiguous), `a` and `phi` N each, all
    // f32-aligned; the routine reads and writes exactly those (N / 2 >= 1 pairs) and `io`,
    // and follows the AAPCS-VFP calling convention (it saves s16-s29, uses r0-r3, r12).
    unsafe { rbfst_m4f_adapt_rows_and_output(rows.as_mut_ptr().cast(), a.as_ptr(), phi.as_ptr(), &mut io) };
    io.out
}

// `.fpu`: module-level assembly does not inherit the target's FPU features. Registers: r0 = W (advanced by 48 bytes per pair), r1 = a, r2 = phi, r3 = io, r12 = pairs
// left; s0-s11 the two rows, s12-s17 c_0..c_5, s18-s23 out_0..out_5, s24/s25 a_i/a_i+1,
// s26/s27 phi_i/phi_i+1, s28/s29 products.
core::arch::global_asm!(
    r#"
    .syntax unified
    .fpu fpv4-sp-d16
    .section .text.rbfst_m4f_adapt_rows_and_output,"ax",%progbits
    .global rbfst_m4f_adapt_rows_and_output
    .p2align 2
    .type rbfst_m4f_adapt_rows_and_output,%function
    .thumb
    .thumb_func
rbfst_m4f_adapt_rows_and_output:
    vpush {s16-s29}
    vldmia r3, {s12-s23}
    ldr r12, [r3, #48]
1:
    vldmia r0, {s0-s11}
    vldmia r1!, {s24-s25}
    vldmia r2!, {s26-s27}
    vmul.f32 s28, s12, s24
    vmul.f32 s29, s13, s24
    vadd.f32 s0, s0, s28
    vadd.f32 s1, s1, s29
    vmul.f32 s28, s14, s24
    vmul.f32 s29, s15, s24
    vadd.f32 s2, s2, s28
    vadd.f32 s3, s3, s29
    vmul.f32 s28, s16, s24
    vmul.f32 s29, s17, s24
    vadd.f32 s4, s4, s28
    vadd.f32 s5, s5, s29
    vmul.f32 s28, s0, s26
    vmul.f32 s29, s1, s26
    vadd.f32 s18, s18, s28
    vadd.f32 s19, s19, s29
    vmul.f32 s28, s2, s26
    vmul.f32 s29, s3, s26
    vadd.f32 s20, s20, s28
    vadd.f32 s21, s21, s29
    vmul.f32 s28, s4, s26
    vmul.f32 s29, s5, s26
    vadd.f32 s22, s22, s28
    vadd.f32 s23, s23, s29
    vmul.f32 s28, s12, s25
    vmul.f32 s29, s13, s25
    vadd.f32 s6, s6, s28
    vadd.f32 s7, s7, s29
    vmul.f32 s28, s14, s25
    vmul.f32 s29, s15, s25
    vadd.f32 s8, s8, s28
    vadd.f32 s9, s9, s29
    vmul.f32 s28, s16, s25
    vmul.f32 s29, s17, s25
    vadd.f32 s10, s10, s28
    vadd.f32 s11, s11, s29
    vmul.f32 s28, s6, s27
    vmul.f32 s29, s7, s27
    vadd.f32 s18, s18, s28
    vadd.f32 s19, s19, s29
    vmul.f32 s28, s8, s27
    vmul.f32 s29, s9, s27
    vadd.f32 s20, s20, s28
    vadd.f32 s21, s21, s29
    vmul.f32 s28, s10, s27
    vmul.f32 s29, s11, s27
    vadd.f32 s22, s22, s28
    vadd.f32 s23, s23, s29
    vstmia r0!, {s0-s11}
    subs r12, r12, #1
    bne 1b
    adds r3, r3, #24
    vstmia r3, {s18-s23}
    vpop {s16-s29}
    bx lr
    .size rbfst_m4f_adapt_rows_and_output, . - rbfst_m4f_adapt_rows_and_output
"#,
    options(raw)
);

/// The basis kernel's inputs (read only).
#[repr(C)]
struct BasisIo {
    x_term: f32,
    blocks: u32,
    coords_used: u32,
    coord_stride_bytes: u32,
    centre_terms: *const f32,
    coords: *const f32,
    xs: *const f32,
    exp_consts: *const f32,
    exp_bias_bits: u32,
    /// 0 when no exponent can fall below ln(MIN_POSITIVE): the clamp is left out.
    clamp: u32,
}

/// `exp_nonpositive`'s f32 constants in the order the kernel loads them into s14-s26.
static EXP_CONSTS: [f32; 13] = [
    f32_exp::LN_MIN_POSITIVE,
    f32_exp::FLUSH,
    f32_exp::LOG2E,
    f32_exp::MAGIC,
    f32_exp::LN2_HI,
    f32_exp::LN2_LO,
    EXP_Q_F32[0],
    EXP_Q_F32[1],
    EXP_Q_F32[2],
    EXP_Q_F32[3],
    EXP_Q_F32[4],
    EXP_Q_F32[5],
    1.0,
];

extern "C" {
    /// Writes `phi` (4 `io.blocks` values) and returns ||phi||^2 (in s0).
    fn rbfst_m4f_rbf_basis(io: *const BasisIo, phi: *mut f32) -> f32;
}

/// [`crate::FastReal::rbf_basis_kernel`] for f32 and N a multiple of 4 (the caller checks).
/// Real-time safe: no allocation; 88 bytes of stack (r4-r10, lr, s16-s29).
///
/// **The basis.** Per block of 4 nodes: the exponents `(x_term + ct_j) + sum_k xs_k z_kj`
/// stay in registers (one VLDM of 4 centre coordinates per k), then each goes through the
/// instructions of [`crate::exp::ExpNonPositive::exp_nonpositive`] for f32 (the clamp to FLUSH below
/// ln(MIN_POSITIVE) or for NaN, the sign mask, the Cody-Waite reduction, the Horner
/// polynomial, 2^k from the exponent bits) with its 13 constants held in s14-s26, and the
/// squares go into four partial sums. The Rust code stores the exponents and reloads them
/// for the exponentials (two loops, VLDR/VSTR per node); this does neither. When the step's
/// `x_term` and the centres' most negative `ct_min` prove that no exponent is below
/// ln(MIN_POSITIVE), a second copy of the loop leaves out the clamp (4 instructions per
/// node), which then could not change a bit.
#[inline(always)]
pub(crate) fn rbf_basis<const N: usize>(x_term: f32, ct: &[f32; N], ct_min: f32, coords: &[[f32; N]; 2 * NJ], xs: &[f32], phi: &mut [f32; N]) -> f32 {
    debug_assert!(N >= 4 && N % 4 == 0 && xs.len() <= 2 * NJ);
    // No exponent below ln(MIN_POSITIVE) = -87.34, so exp_nonpositive's clamp to FLUSH would
    // change nothing: a_j = s ||u - z_j||^2 + s ||y_perp||^2 >= 2 s ||y||^2 + 2 s ||z_j||^2
    // = 2 (x_term + ct_j) >= 2 (x_term + ct_min) exactly (s < 0, ||u - z||^2 <= 2 ||u||^2 +
    // 2 ||z||^2), and the computed sums differ from the exact ones by a few hundred eps of
    // their terms (|x_term|, |ct_j|, |xs_k z_kj| <= 2 (|x_term| + |ct_j|)), far inside the
    // margin from -86 to -87.34. NaN fails the comparison and keeps the clamp.
    let clamp = !(x_term + ct_min >= -43.0);
    let io = BasisIo {
        x_term,
        blocks: (N / 4) as u32,
        coords_used: xs.len().min(2 * NJ) as u32,
        coord_stride_bytes: (N * 4) as u32,
        centre_terms: ct.as_ptr(),
        coords: coords.as_ptr().cast(),
        xs: xs.as_ptr(),
        exp_consts: EXP_CONSTS.as_ptr(),
        // (k + 127) << 23 with k = bits(t) - bits(MAGIC): bits(t) << 23 plus this.
        exp_bias_bits: 127u32.wrapping_sub(f32_exp::MAGIC.to_bits()) << 23,
        clamp: clamp as u32,
    };
    // SAFETY: `ct` and `phi` hold N f32, `coords` 12 rows of N (row k at k N), `xs` at
    // least `coords_used` (<= 12) values, EXP_CONSTS 13; the routine reads only those and
    // `io`, writes only `phi`, and follows AAPCS-VFP (saves r4-r10, s16-s29).
    unsafe { rbfst_m4f_rbf_basis(&io, phi.as_mut_ptr()) }
}

// Registers: r0 = io, then the coordinate pointer; r1 = phi; r2 = centre terms; r3 = this
// block's column of coordinate row 0; r4 = coordinates left; r5 = xs pointer; r6 = r; r7 =
// row stride; r8 = xs; r9 = exponent bias; r10 = bits; r12 = blocks left. s0-s3 the block's
// exponents, then its Phi; s4-s7 loaded coordinates, then the exponential's temporaries;
// s8 x_term; s9 xs_k; s10-s13 the partial sums of ||Phi||^2; s14-s26 the constants; s27 a
// product.
core::arch::global_asm!(
    r#"
    .syntax unified
    .fpu fpv4-sp-d16
    .thumb

    .macro RBFST_EXP_NONPOSITIVE x, acc, clamp
    .if \clamp
    vcmp.f32 \x, s14
    vmrs APSR_nzcv, fpscr
    it lt
    vmovlt.f32 \x, s15
    .endif
    vmov r10, \x
    and r10, r10, r10, asr #31
    vmov \x, r10
    vmul.f32 s5, \x, s16
    vadd.f32 s5, s5, s17
    vmov r10, s5
    vsub.f32 s6, s5, s17
    vmul.f32 s7, s6, s18
    vsub.f32 s4, \x, s7
    vmul.f32 s7, s6, s19
    vsub.f32 s4, s4, s7
    vmul.f32 s5, s4, s25
    vadd.f32 s5, s5, s24
    vmul.f32 s5, s4, s5
    vadd.f32 s5, s5, s23
    vmul.f32 s5, s4, s5
    vadd.f32 s5, s5, s22
    vmul.f32 s5, s4, s5
    vadd.f32 s5, s5, s21
    vmul.f32 s5, s4, s5
    vadd.f32 s5, s5, s20
    vmul.f32 s5, s4, s5
    vadd.f32 s5, s5, s26
    add.w r10, r9, r10, lsl #23
    vmov s6, r10
    vmul.f32 \x, s5, s6
    vmul.f32 s7, \x, \x
    vadd.f32 \acc, \acc, s7
    .endm

    .macro RBFST_BASIS_BLOCKS clamp
1:
    vldmia r2!, {s4-s7}
    vadd.f32 s0, s8, s4
    vadd.f32 s1, s8, s5
    vadd.f32 s2, s8, s6
    vadd.f32 s3, s8, s7
    cbz r6, 3f
    mov r0, r3
    mov r5, r8
    mov r4, r6
2:
    vldmia r5!, {s9}
    vldmia r0, {s4-s7}
    add r0, r0, r7
    vmul.f32 s27, s9, s4
    vadd.f32 s0, s0, s27
    vmul.f32 s27, s9, s5
    vadd.f32 s1, s1, s27
    vmul.f32 s27, s9, s6
    vadd.f32 s2, s2, s27
    vmul.f32 s27, s9, s7
    vadd.f32 s3, s3, s27
    subs r4, r4, #1
    bne 2b
3:
    adds r3, r3, #16
    RBFST_EXP_NONPOSITIVE s0, s10, \clamp
    RBFST_EXP_NONPOSITIVE s1, s11, \clamp
    RBFST_EXP_NONPOSITIVE s2, s12, \clamp
    RBFST_EXP_NONPOSITIVE s3, s13, \clamp
    vstmia r1!, {s0-s3}
    subs r12, r12, #1
    bne 1b
    .endm

    .section .text.rbfst_m4f_rbf_basis,"ax",%progbits
    .global rbfst_m4f_rbf_basis
    .p2align 2
    .type rbfst_m4f_rbf_basis,%function
    .thumb_func
rbfst_m4f_rbf_basis:
    push {r4-r10, lr}
    vpush {s16-s29}
    ldr r12, [r0, #4]
    ldr r6, [r0, #8]
    ldr r7, [r0, #12]
    ldr r2, [r0, #16]
    ldr r3, [r0, #20]
    ldr r8, [r0, #24]
    ldr r4, [r0, #28]
    ldr r9, [r0, #32]
    ldr r5, [r0, #36]
    vldr s8, [r0]
    vldmia r4, {s14-s26}
    movs r10, #0
    vmov s10, s11, r10, r10
    vmov s12, s13, r10, r10
    cmp r5, #0
    beq.w 8f
    RBFST_BASIS_BLOCKS 1
    b 9f
8:
    RBFST_BASIS_BLOCKS 0
9:
    vadd.f32 s0, s10, s12
    vadd.f32 s1, s11, s13
    vadd.f32 s0, s0, s1
    vpop {s16-s29}
    pop {r4-r10, pc}
    .size rbfst_m4f_rbf_basis, . - rbfst_m4f_rbf_basis
"#,
    options(raw)
);

/// Square root by the FPU's `vsqrt.f32` (libm's `sqrtf` is a software loop on this target):
/// correctly rounded, so the bits of [`rbfst_controller::Real::sqrt_`]. Real-time safe.
#[inline(always)]
pub(crate) fn sqrt(x: f32) -> f32 {
    // Stable Rust offers no FPU register class for asm! on this target (the `sreg` class
    // asks for the `vfp2` feature, which thumbv7em-none-eabihf does not name, rust-lang/rust
    // #161826), so the value travels through core registers and s0 is restored.
    let mut bits = x.to_bits();
    // SAFETY: registers only; s0 is saved in a declared scratch register and restored, so
    // no undeclared register changes; an eabihf target runs with the FPU enabled.
    unsafe {
        core::arch::asm!(
            "vmov {save}, s0",
            "vmov s0, {v}",
            "vsqrt.f32 s0, s0",
            "vmov {v}, s0",
            "vmov s0, {save}",
            v = inout(reg) bits,
            save = out(reg) _,
            options(pure, nomem, nostack, preserves_flags),
        )
    };
    f32::from_bits(bits)
}

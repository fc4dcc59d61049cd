//! The scalar type of the core: `f64` on the host, `f32` on a Cortex-M4F.
// Constants are written with every digit of their definition; the clamps are written as
// max/min on purpose (NaN maps into the range).
#![allow(clippy::excessive_precision, clippy::manual_clamp)]

use nalgebra::RealField;

use crate::NJ;

/// A real scalar the core computes in. Implemented for `f32` and `f64`.
///
/// Real-time safe: every method is a pure arithmetic operation.
pub trait Real: RealField + Copy + core::fmt::Debug + Default {
    /// Converts an `f64` constant (model data, gains) to this scalar.
    fn c(x: f64) -> Self;
    /// Converts this scalar to `f64` (reports, comparisons on the host).
    fn to_f64(self) -> f64;
    /// `true` when the value is neither NaN nor infinite.
    fn finite(self) -> bool;
    /// `exp`, through libm so that host and MCU give the same results.
    fn exp_(self) -> Self;
    /// Square root, through libm.
    fn sqrt_(self) -> Self;
    /// `(sin, cos)` in one call, through libm.
    fn sin_cos_(self) -> (Self, Self);
    /// `exp(x)` for `x <= 0` (the Gaussian basis), branch-free so that loops over the RBF
    /// nodes vectorise: Cody-Waite reduction `x = k ln2 + r`, |r| <= ln2/2, a polynomial
    /// fitted to exp on that interval (degree 11 in f64, 6 in f32: error far below one ulp),
    /// and `2^k` built from the exponent bits. Arguments whose result would be subnormal give 0, and so does
    /// NaN (the basis of a non-finite input is 0); positive arguments give 1. Agrees with
    /// libm's `exp` to a few ulps (tested).
    ///
    /// No branch: an argument below ln(MIN_POSITIVE) (or NaN) is replaced by
    /// one whose `k` is the exponent-field value 0 below the smallest normal, so that `2^k` is
    /// built as +0.0 and the product is exactly 0 without a final select; a positive argument
    /// is replaced by 0 (in f32 with an integer mask, cheaper than a select on the Cortex-M4F).
    fn exp_nonpositive(self) -> Self;

    /// One sweep over W for the Euler step of eq. (8) and the output of eq. (3): for each
    /// node i in order, per joint k, `w = W_ik + c_k a_i` (one multiply, one add), stored,
    /// and `out_k += w phi_i`; returns `out` (= W^T phi of the updated W). The loop of
    /// [`adapt_rows_and_output_loop`]; the f32 build for a Cortex-M4F with the feature
    /// `m4f-asm` runs an assembly routine instead (`controller/src/m4f.rs`: the same
    /// operations in the same order, bit-identical, with VLDM/VSTM of two rows at a time).
    /// Real-time safe.
    #[inline(always)]
    fn adapt_rows_and_output<const N: usize>(rows: &mut [[Self; NJ]; N], a: &[Self; N], phi: &[Self; N], c: &[Self; NJ]) -> [Self; NJ] {
        adapt_rows_and_output_loop(rows, a, phi, c)
    }

    /// A target's own kernel for the whole Gaussian basis, when it has one: for every node j,
    /// `phi_j = exp_nonpositive((x_term + ct_j) + sum_k xs_k coords_kj)` (k = 0..xs.len() in
    /// order, each term one multiply and one add; `ct_min` = min_j ct_j), and returns ||phi||^2 as
    /// [`crate::RbfNetwork::activations_into`] sums it (node j into partial sum j mod 4,
    /// combined as (0 + 2) + (1 + 3)). `None` (the default): the caller runs its loops.
    /// The f32 build for a Cortex-M4F with the feature `m4f-asm` has one (`m4f.rs`,
    /// bit-identical). Real-time safe.
    #[inline(always)]
    fn rbf_basis_kernel<const N: usize>(x_term: Self, ct: &[Self; N], ct_min: Self, coords: &[[Self; N]; 2 * NJ], xs: &[Self], phi: &mut [Self; N]) -> Option<Self> {
        let _ = (x_term, ct, ct_min, coords, xs, phi);
        None
    }

    /// `phi_j = exp_nonpositive(phi_j)` for every node, in place, and ||phi||^2 summed as
    /// [`crate::RbfNetwork::activations_into`] sums it (node j into partial sum j mod 4,
    /// combined as (0 + 2) + (1 + 3)): the loop of [`exp_nonpositive_in_place_loop`]. The f64
    /// build on x86-64 with `std` runs an AVX2 version of it when the CPU has it (`x86`,
    /// four nodes per register); the same bits either way. Real-time safe.
    #[inline(always)]
    fn exp_nonpositive_in_place<const N: usize>(phi: &mut [Self; N]) -> Self {
        exp_nonpositive_in_place_loop(phi)
    }

    /// The articulated-body algorithm, [`crate::aba::aba_sin_cos`]: its body
    /// ([`crate::aba::aba_sin_cos_body`]). The f64 build on x86-64 with `std` runs the same
    /// body compiled for AVX2 when the CPU has it: its three-operand VEX encoding needs no
    /// register copy before each destructive SSE2 operation (in the ABA's machine code 3,656
    /// of 19,752 SSE2 instructions, 309 of 16,099 with AVX2), 11 % fewer instructions
    /// executed per 10 s experiment; no FMA is enabled and
    /// Rust does not contract or reorder floating-point operations, so the same bits.
    /// Real-time safe.
    #[inline(always)]
    fn aba_kernel(model: &crate::aba::AbaModel<Self>, ws: &mut crate::aba::AbaWorkspace<Self>, sc: &[(Self, Self); NJ], qd: &crate::JointVec<Self>, tau: &crate::JointVec<Self>) -> crate::JointVec<Self> {
        crate::aba::aba_sin_cos_body(model, ws, sc, qd, tau)
    }

    /// Inverse dynamics, [`crate::dynamics::rnea`]: its body ([`crate::dynamics::rnea_body`]);
    /// on x86-64 with `std` the f64 build runs it compiled for AVX2 when the CPU has it, as
    /// [`Real::aba_kernel`] (the same bits). Real-time safe.
    #[inline(always)]
    fn rnea_kernel(model: &crate::Model<Self>, ws: &mut crate::Workspace<Self>, q: &crate::JointVec<Self>, qd: &crate::JointVec<Self>, qdd: &crate::JointVec<Self>) -> crate::JointVec<Self> {
        crate::dynamics::rnea_body(model, ws, q, qd, qdd)
    }

    /// tool0's position, [`crate::dynamics::tool0_position`] (the tracking metrics' forward
    /// kinematics, twice per step): its body ([`crate::dynamics::tool0_position_body`]); on
    /// x86-64 with `std` the f64 build runs it compiled for AVX2 when the CPU has it, as
    /// [`Real::aba_kernel`] (the same bits). Real-time safe.
    #[inline(always)]
    fn tool0_position_kernel(model: &crate::Model<Self>, ws: &mut crate::Workspace<Self>, q: &crate::JointVec<Self>) -> crate::Vec3<Self> {
        crate::dynamics::tool0_position_body(model, ws, q)
    }

    /// `(sin q_i, cos q_i)` of every joint: [`Real::sin_cos_`] of each, to the bit. The f64
    /// build on x86-64 with `std` runs libm's short paths four joints per AVX2 register when
    /// the CPU has it (`x86::sin_cos_x4`; a lane off those paths sends its four to libm).
    /// Real-time safe.
    #[inline(always)]
    fn sin_cos_joints(q: &[Self; NJ]) -> [(Self, Self); NJ] {
        core::array::from_fn(|i| q[i].sin_cos_())
    }
}

/// The AVX2 `sincos` of four lanes (`x86::sin_cos_x4`, libm's bits) as [`Real::sin_cos_joints`]
/// runs it: `None` when this build or CPU has no AVX2 or a lane is off libm's short paths
/// (then the caller takes libm). For tests and benches. Real-time safe.
pub fn f64_sin_cos_x4(x: &[f64; 4]) -> Option<([f64; 4], [f64; 4])> {
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    if x86::avx2() {
        let (mut s, mut c) = ([0.0; 4], [0.0; 4]);
        // SAFETY: the CPU has AVX2.
        return unsafe { x86::sin_cos_x4(x, &mut s, &mut c) }.then_some((s, c));
    }
    let _ = x;
    None
}

/// Which f64 RBF kernels this build runs on this CPU: `"avx2"` (x86-64 with `std`, the CPU
/// has AVX2) or `"portable"`. The same bits either way; for reports and benches.
pub fn f64_rbf_kernels() -> &'static str {
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    if x86::avx2() {
        return "avx2";
    }
    "portable"
}

/// The loop of [`Real::exp_nonpositive_in_place`]. Real-time safe.
///
/// Vectorised, lane l of a 4-wide vector is partial sum l, so the sum order is the scalar
/// loop's; exp_nonpositive has no fused or reordered operation either: an AVX2 (or SSE2, or
/// scalar) build gives the same bits.
#[inline(always)]
pub fn exp_nonpositive_in_place_loop<T: Real, const N: usize>(phi: &mut [T; N]) -> T {
    let mut acc = [T::zero(); 4];
    let mut chunks = phi.chunks_exact_mut(4);
    for ch in &mut chunks {
        for l in 0..4 {
            let e = ch[l].exp_nonpositive();
            ch[l] = e;
            acc[l] += e * e;
        }
    }
    for (l, p) in chunks.into_remainder().iter_mut().enumerate() {
        let e = p.exp_nonpositive();
        *p = e;
        acc[l] += e * e;
    }
    (acc[0] + acc[2]) + (acc[1] + acc[3])
}

/// The f64 RBF kernels for AVX2, chosen at run time (`std` on x86-64 only): the weight sweep
/// is the portable loop compiled for AVX2, the basis exponential the portable loop's
/// operations written with AVX2 intrinsics; either way the same operations in the same order
/// (Rust never contracts `a * b + c` into a fused multiply-add, and FMA is not enabled here),
/// so the same bits, only in 4-wide registers. `is_x86_feature_detected!` is a load of a
/// cached word after its first call, and the first runs `cpuid` (an instruction: no syscall,
/// no allocation). Real-time safe.
#[cfg(all(feature = "std", target_arch = "x86_64"))]
pub(crate) mod x86 {
    use super::*;
    // (The module is std-only already; tools/mcu/check-no-std wants the cfg beside each std::.)
    #[cfg(feature = "std")]
    use std::arch::is_x86_feature_detected;

    /// Whether the AVX2 versions run (the CPU has AVX2).
    #[inline(always)]
    pub fn avx2() -> bool {
        is_x86_feature_detected!("avx2")
    }

    /// [`exp_nonpositive_in_place_loop`] for AVX2, written with intrinsics (LLVM's vectoriser
    /// kept the loop in 2-wide registers): four nodes per register, lane l = partial sum l;
    /// each lane does exactly the operations of f64 `exp_nonpositive` and
    /// [`exp_f64_in_range`] (the clamps as compare-and-blend and min, Cody-Waite, Estrin, the
    /// exponent bits), each `+ - *` separately rounded, so the bits are the scalar loop's
    /// (`controller/tests/simd_kernels.rs`: every exponent range, NaN and signed zeros).
    ///
    /// # Safety
    /// The CPU must have AVX2 ([`avx2`]).
    #[target_feature(enable = "avx2")]
    pub unsafe fn exp_nonpositive_in_place_avx2<const N: usize>(phi: &mut [f64; N]) -> f64 {
        use super::f64_exp::{FLUSH, LN2_HI, LN2_LO, LN_MIN_POSITIVE, LOG2E, MAGIC};
        use core::arch::x86_64::*;
        let c = &EXP_POLY_F64;
        let v = |x: f64| _mm256_set1_pd(x);
        let (ln_min, flush, zero, log2e, magic) = (v(LN_MIN_POSITIVE), v(FLUSH), _mm256_setzero_pd(), v(LOG2E), v(MAGIC));
        let (ln2_hi, ln2_lo) = (v(LN2_HI), v(LN2_LO));
        let magic_bits = _mm256_set1_epi64x(MAGIC.to_bits() as i64);
        let bias = _mm256_set1_epi64x(1023);
        let mut acc = zero;
        let blocks = N / 4;
        let p = phi.as_mut_ptr();
        for b in 0..blocks {
            // SAFETY: 4 b + 3 < N.
            let x = unsafe { _mm256_loadu_pd(p.add(4 * b)) };
            // `if x >= LN_MIN_POSITIVE { x } else { FLUSH }` (NaN: FLUSH), then `if xc < 0 { xc } else { 0 }`.
            let xc = _mm256_blendv_pd(flush, x, _mm256_cmp_pd::<_CMP_GE_OQ>(x, ln_min));
            let xc = _mm256_min_pd(xc, zero);
            let t = _mm256_add_pd(_mm256_mul_pd(xc, log2e), magic);
            let kf = _mm256_sub_pd(t, magic);
            let k = _mm256_sub_epi64(_mm256_castpd_si256(t), magic_bits);
            let r = _mm256_sub_pd(_mm256_sub_pd(xc, _mm256_mul_pd(kf, ln2_hi)), _mm256_mul_pd(kf, ln2_lo));
            let r2 = _mm256_mul_pd(r, r);
            let r4 = _mm256_mul_pd(r2, r2);
            let r8 = _mm256_mul_pd(r4, r4);
            let lin = |c0: f64, c1: f64| _mm256_add_pd(v(c0), _mm256_mul_pd(v(c1), r));
            let a0 = _mm256_add_pd(v(c[0]), r);
            let (a1, a2, a3, a4, a5) = (lin(c[2], c[3]), lin(c[4], c[5]), lin(c[6], c[7]), lin(c[8], c[9]), lin(c[10], c[11]));
            let b0 = _mm256_add_pd(a0, _mm256_mul_pd(a1, r2));
            let b1 = _mm256_add_pd(a2, _mm256_mul_pd(a3, r2));
            let b2 = _mm256_add_pd(a4, _mm256_mul_pd(a5, r2));
            let poly = _mm256_add_pd(_mm256_add_pd(b0, _mm256_mul_pd(b1, r4)), _mm256_mul_pd(b2, r8));
            let scale = _mm256_castsi256_pd(_mm256_slli_epi64::<52>(_mm256_add_epi64(k, bias)));
            let e = _mm256_mul_pd(poly, scale);
            // SAFETY: as the load.
            unsafe { _mm256_storeu_pd(p.add(4 * b), e) };
            acc = _mm256_add_pd(acc, _mm256_mul_pd(e, e));
        }
        let mut lanes = [0.0f64; 4];
        // SAFETY: 4 f64.
        unsafe { _mm256_storeu_pd(lanes.as_mut_ptr(), acc) };
        for (l, x) in phi[blocks * 4..].iter_mut().enumerate() {
            let e = x.exp_nonpositive();
            *x = e;
            lanes[l] += e * e;
        }
        (lanes[0] + lanes[2]) + (lanes[1] + lanes[3])
    }

    /// libm's `sincos` (0.2) of four lanes, to the bit, when every lane is on one of its short
    /// paths: `|x| < 2^-27 sqrt 2` gives `(x, 1)`; `|x| <= pi/4`, `k_sin(x, 0, 0)` and
    /// `k_cos(x, 0)`; `|x| <= 9 pi/4`, `rem_pio2`'s one-step reduction `x - n pi/2`
    /// (`n = ±1..±4` by its thresholds on the high word, `n pi/2` in two parts) then
    /// `k_sin(y0, y1, 1)`, `k_cos(y0, y1)` and the quadrant. The same operations in the same
    /// order as libm on each lane, both branches computed and blended. `false` (nothing
    /// written) if a lane needs another path: libm's medium reduction (the doubles next to
    /// pi/2, pi, 3 pi/2, 2 pi), a larger argument, NaN or an infinity.
    ///
    /// # Safety
    /// The CPU must have AVX2 ([`avx2`]).
    #[target_feature(enable = "avx2")]
    pub unsafe fn sin_cos_x4(x: &[f64; 4], sin: &mut [f64; 4], cos: &mut [f64; 4]) -> bool {
        use crate::fastmath::libm_kernels::{C1, C2, C3, C4, C5, C6, PIO2_1, PIO2_1T, S1, S2, S3, S4, S5, S6};
        use core::arch::x86_64::*;
        let v = |c: f64| _mm256_set1_pd(c);
        let iv = |c: i64| _mm256_set1_epi64x(c);
        // SAFETY: 4 f64.
        let xv = unsafe { _mm256_loadu_pd(x.as_ptr()) };
        let bits = _mm256_castpd_si256(xv);
        // libm's ix: the high word without the sign.
        let hi = _mm256_and_si256(_mm256_srli_epi64::<32>(bits), iv(0x7fff_ffff));
        let le = |c: i64| _mm256_cmpgt_epi64(iv(c + 1), hi); // ix <= c
        let eq = |c: i64| _mm256_cmpeq_epi64(hi, iv(c));
        let (tiny, small) = (_mm256_cmpgt_epi64(iv(0x3e46_a09e), hi), le(0x3fe9_21fb));
        let (r1, r2, r3, r4) = (le(0x4002_d97c), le(0x400f_6a7a), le(0x4015_fdbc), le(0x401c_463b));
        // rem_pio2's cases for its medium reduction, and what lies beyond 9 pi/4 (NaN, inf).
        let near_pio2 = _mm256_and_si256(r2, _mm256_cmpeq_epi64(_mm256_and_si256(hi, iv(0xfffff)), iv(0x921fb)));
        let medium = _mm256_or_si256(_mm256_or_si256(near_pio2, eq(0x4012_d97c)), _mm256_or_si256(eq(0x4019_21fb), _mm256_xor_si256(r4, iv(-1))));
        if _mm256_testz_si256(_mm256_andnot_si256(small, medium), iv(-1)) == 0 {
            return false;
        }
        // m = |n|: 1 up to 3 pi/4, 2 up to 5 pi/4, 3 up to 7 pi/4, else 4.
        let pick = |a: __m256d, b: f64, m: __m256i| _mm256_blendv_pd(a, v(b), _mm256_castsi256_pd(m));
        let mf = pick(pick(pick(v(4.0), 3.0, r3), 2.0, r2), 1.0, r1);
        let sign = _mm256_and_pd(xv, v(-0.0));
        // z = x -+ m PIO2_1, y0 = z -+ m PIO2_1T, y1 = (z - y0) -+ m PIO2_1T (x - (-c) is x + c).
        let c1 = _mm256_or_pd(_mm256_mul_pd(mf, v(PIO2_1)), sign);
        let c1t = _mm256_or_pd(_mm256_mul_pd(mf, v(PIO2_1T)), sign);
        let z = _mm256_sub_pd(xv, c1);
        let y0r = _mm256_sub_pd(z, c1t);
        let y1r = _mm256_sub_pd(_mm256_sub_pd(z, y0r), c1t);
        let smallf = _mm256_castsi256_pd(small);
        let y0 = _mm256_blendv_pd(y0r, xv, smallf);
        let y1 = _mm256_blendv_pd(y1r, _mm256_setzero_pd(), smallf);
        // k_sin: z = x^2, w = z^2, r = (S2 + z (S3 + z S4)) + (z w) (S5 + z S6), v = z x.
        let (mul, add, sub) = (|a, b| _mm256_mul_pd(a, b), |a, b| _mm256_add_pd(a, b), |a, b| _mm256_sub_pd(a, b));
        let zz = mul(y0, y0);
        let ww = mul(zz, zz);
        let r = add(add(v(S2), mul(zz, add(v(S3), mul(zz, v(S4))))), mul(mul(zz, ww), add(v(S5), mul(zz, v(S6)))));
        let vv = mul(zz, y0);
        // iy = 0: x + v (S1 + z r); iy = 1: x - ((z (0.5 y - v r) - y) - v S1).
        let s0 = add(y0, mul(vv, add(v(S1), mul(zz, r))));
        let s1 = sub(y0, sub(sub(mul(zz, sub(mul(v(0.5), y1), mul(vv, r))), y1), mul(vv, v(S1))));
        let sk = _mm256_blendv_pd(s1, s0, smallf);
        // k_cos: r = z (C1 + z (C2 + z C3)) + (w w) (C4 + z (C5 + z C6)), hz = z / 2,
        // w = 1 - hz, w + (((1 - w) - hz) + (z r - x y)).
        let rc = add(mul(zz, add(v(C1), mul(zz, add(v(C2), mul(zz, v(C3)))))), mul(mul(ww, ww), add(v(C4), mul(zz, add(v(C5), mul(zz, v(C6)))))));
        let hz = mul(v(0.5), zz);
        let wc = sub(v(1.0), hz);
        let ck = add(wc, add(sub(sub(v(1.0), wc), hz), sub(mul(zz, rc), mul(y0, y1))));
        // The quadrant n & 3 (n = 0 on the short paths, -m below zero).
        // The masks are -1 where true: m = 4 + r1 + r2 + r3.
        let m = _mm256_andnot_si256(small, _mm256_add_epi64(_mm256_add_epi64(_mm256_add_epi64(iv(4), r1), r2), r3));
        let neg = _mm256_cmpgt_epi64(_mm256_setzero_si256(), bits);
        let q = _mm256_and_si256(_mm256_blendv_epi8(m, _mm256_sub_epi64(_mm256_setzero_si256(), m), neg), iv(3));
        let swap = _mm256_castsi256_pd(_mm256_cmpeq_epi64(_mm256_and_si256(q, iv(1)), iv(1)));
        let sin_neg = _mm256_slli_epi64::<63>(_mm256_srli_epi64::<1>(q));
        let cos_neg = _mm256_slli_epi64::<63>(_mm256_srli_epi64::<1>(_mm256_add_epi64(q, iv(1))));
        let sv = _mm256_blendv_pd(sk, ck, swap);
        let cv = _mm256_blendv_pd(ck, sk, swap);
        let sv = _mm256_xor_pd(sv, _mm256_castsi256_pd(sin_neg));
        let cv = _mm256_xor_pd(cv, _mm256_castsi256_pd(cos_neg));
        // Tiny: (x, 1).
        let tinyf = _mm256_castsi256_pd(tiny);
        // SAFETY: 4 f64 each.
        unsafe {
            _mm256_storeu_pd(sin.as_mut_ptr(), _mm256_blendv_pd(sv, xv, tinyf));
            _mm256_storeu_pd(cos.as_mut_ptr(), _mm256_blendv_pd(cv, v(1.0), tinyf));
        }
        true
    }

    /// [`crate::aba::aba_sin_cos_body`] compiled for AVX2 ([`Real::aba_kernel`]).
    ///
    /// # Safety
    /// The CPU must have AVX2 ([`avx2`]).
    #[target_feature(enable = "avx2")]
    pub unsafe fn aba_avx2(model: &crate::aba::AbaModel<f64>, ws: &mut crate::aba::AbaWorkspace<f64>, sc: &[(f64, f64); NJ], qd: &crate::JointVec<f64>, tau: &crate::JointVec<f64>) -> crate::JointVec<f64> {
        crate::aba::aba_sin_cos_body(model, ws, sc, qd, tau)
    }

    /// [`crate::dynamics::rnea_body`] compiled for AVX2 ([`Real::rnea_kernel`]).
    ///
    /// # Safety
    /// The CPU must have AVX2 ([`avx2`]).
    #[target_feature(enable = "avx2")]
    pub unsafe fn rnea_avx2(model: &crate::Model<f64>, ws: &mut crate::Workspace<f64>, q: &crate::JointVec<f64>, qd: &crate::JointVec<f64>, qdd: &crate::JointVec<f64>) -> crate::JointVec<f64> {
        crate::dynamics::rnea_body(model, ws, q, qd, qdd)
    }

    /// [`crate::dynamics::tool0_position_body`] compiled for AVX2 ([`Real::tool0_position_kernel`]).
    ///
    /// # Safety
    /// The CPU must have AVX2 ([`avx2`]).
    #[target_feature(enable = "avx2")]
    pub unsafe fn tool0_position_avx2(model: &crate::Model<f64>, ws: &mut crate::Workspace<f64>, q: &crate::JointVec<f64>) -> crate::Vec3<f64> {
        crate::dynamics::tool0_position_body(model, ws, q)
    }

    /// [`Real::sin_cos_joints`] for AVX2: joints 0-3 in one [`sin_cos_x4`], 4-5 in another
    /// (lanes repeated); a call that refuses sends its joints to libm.
    ///
    /// # Safety
    /// The CPU must have AVX2 ([`avx2`]).
    #[target_feature(enable = "avx2")]
    pub unsafe fn sin_cos_joints_avx2(q: &[f64; NJ]) -> [(f64, f64); NJ] {
        let mut out = [(0.0, 0.0); NJ];
        for (lo, x) in [(0, [q[0], q[1], q[2], q[3]]), (4, [q[4], q[5], q[4], q[5]])] {
            let (mut s, mut c) = ([0.0; 4], [0.0; 4]);
            // SAFETY: the CPU has AVX2 (this function's contract).
            let ok = unsafe { sin_cos_x4(&x, &mut s, &mut c) };
            for l in 0..(NJ - lo).min(4) {
                out[lo + l] = if ok { (s[l], c[l]) } else { libm::sincos(x[l]) };
            }
        }
        out
    }

    /// [`adapt_rows_and_output_loop`] for AVX2.
    ///
    /// # Safety
    /// The CPU must have AVX2 ([`avx2`]).
    #[target_feature(enable = "avx2")]
    pub unsafe fn adapt_rows_and_output_avx2<const N: usize>(rows: &mut [[f64; NJ]; N], a: &[f64; N], phi: &[f64; N], c: &[f64; NJ]) -> [f64; NJ] {
        adapt_rows_and_output_loop(rows, a, phi, c)
    }
}

/// The loop of [`Real::adapt_rows_and_output`]. Real-time safe.
#[inline(always)]
pub fn adapt_rows_and_output_loop<T: Real, const N: usize>(rows: &mut [[T; NJ]; N], a: &[T; N], phi: &[T; N], c: &[T; NJ]) -> [T; NJ] {
    let mut out = [T::zero(); NJ];
    for ((r, &a), &p) in rows.iter_mut().zip(a.iter()).zip(phi.iter()) {
        for k in 0..NJ {
            let w = r[k] + c[k] * a;
            r[k] = w;
            out[k] += w * p;
        }
    }
    out
}

/// `exp(r) = 1 + r q(r)` on |r| <= ln2/2: the coefficients of p(r) = 1 + r q(r), degree 11,
/// from a Chebyshev fit of `(e^r - 1) / r` (mpmath `chebyfit`, 50 digits; relative error of
/// the fit 6e-18, below f64 rounding).
pub(crate) const EXP_POLY_F64: [f64; 12] = [
    1.0,
    1.0,
    0.500_000_000_000_000_561_692_459_3,
    0.166_666_666_666_666_709_863_326_2,
    0.041_666_666_666_573_142_610_602_33,
    0.008_333_333_333_326_140_883_978_706,
    0.001_388_888_893_248_859_818_134_173,
    0.000_198_412_698_748_004_919_807_579_7,
    0.000_024_801_504_346_997_687_255_393_51,
    0.000_002_755_725_542_574_643_428_181_815,
    0.000_000_276_263_572_414_472_228_551_535_6,
    2.510_520_637_395_701_111_603_821e-8,
];

/// `q(r)` of `exp(r) = 1 + r q(r)` on |r| <= ln2/2, degree 5, from a Chebyshev fit of
/// `(e^r - 1) / r` (relative error of the fit 4e-9, a fifteenth of an f32 ulp).
pub(crate) const EXP_Q_F32: [f32; 6] = [
    1.000_000_010_771_570_1,
    0.500_000_001_345_772_7,
    0.166_665_052_604_081_2,
    0.041_666_465_006_040_05,
    0.008_369_148_490_856_347,
    0.001_393_364_103_198_670_1,
];

impl Real for f64 {
    #[inline(always)]
    fn c(x: f64) -> Self {
        x
    }
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[inline(always)]
    fn exp_nonpositive_in_place<const N: usize>(phi: &mut [f64; N]) -> f64 {
        if x86::avx2() {
            // SAFETY: the CPU has AVX2.
            unsafe { x86::exp_nonpositive_in_place_avx2(phi) }
        } else {
            exp_nonpositive_in_place_loop(phi)
        }
    }
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[inline(always)]
    fn adapt_rows_and_output<const N: usize>(rows: &mut [[f64; NJ]; N], a: &[f64; N], phi: &[f64; N], c: &[f64; NJ]) -> [f64; NJ] {
        if x86::avx2() {
            // SAFETY: the CPU has AVX2.
            unsafe { x86::adapt_rows_and_output_avx2(rows, a, phi, c) }
        } else {
            adapt_rows_and_output_loop(rows, a, phi, c)
        }
    }
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[inline(always)]
    fn aba_kernel(model: &crate::aba::AbaModel<f64>, ws: &mut crate::aba::AbaWorkspace<f64>, sc: &[(f64, f64); NJ], qd: &crate::JointVec<f64>, tau: &crate::JointVec<f64>) -> crate::JointVec<f64> {
        if x86::avx2() {
            // SAFETY: the CPU has AVX2.
            unsafe { x86::aba_avx2(model, ws, sc, qd, tau) }
        } else {
            crate::aba::aba_sin_cos_body(model, ws, sc, qd, tau)
        }
    }
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[inline(always)]
    fn rnea_kernel(model: &crate::Model<f64>, ws: &mut crate::Workspace<f64>, q: &crate::JointVec<f64>, qd: &crate::JointVec<f64>, qdd: &crate::JointVec<f64>) -> crate::JointVec<f64> {
        if x86::avx2() {
            // SAFETY: the CPU has AVX2.
            unsafe { x86::rnea_avx2(model, ws, q, qd, qdd) }
        } else {
            crate::dynamics::rnea_body(model, ws, q, qd, qdd)
        }
    }
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[inline(always)]
    fn tool0_position_kernel(model: &crate::Model<f64>, ws: &mut crate::Workspace<f64>, q: &crate::JointVec<f64>) -> crate::Vec3<f64> {
        if x86::avx2() {
            // SAFETY: the CPU has AVX2.
            unsafe { x86::tool0_position_avx2(model, ws, q) }
        } else {
            crate::dynamics::tool0_position_body(model, ws, q)
        }
    }
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[inline(always)]
    fn sin_cos_joints(q: &[f64; NJ]) -> [(f64, f64); NJ] {
        if x86::avx2() {
            // SAFETY: the CPU has AVX2.
            unsafe { x86::sin_cos_joints_avx2(q) }
        } else {
            core::array::from_fn(|i| libm::sincos(q[i]))
        }
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self
    }
    #[inline(always)]
    fn finite(self) -> bool {
        self.is_finite()
    }
    #[inline(always)]
    fn exp_(self) -> Self {
        libm::exp(self)
    }
    #[inline(always)]
    fn sqrt_(self) -> Self {
        libm::sqrt(self)
    }
    #[inline(always)]
    fn sin_cos_(self) -> (Self, Self) {
        libm::sincos(self)
    }
    #[inline(always)]
    fn exp_nonpositive(self) -> Self {
        // Below ln(MIN_POSITIVE) the result would be subnormal: flush to 0. NaN fails the
        // comparison and goes the same way. FLUSH rounds to k = -1023: 2^k is built as +0.0.
        use f64_exp::{FLUSH, LN_MIN_POSITIVE};
        let xc = if self >= LN_MIN_POSITIVE { self } else { FLUSH };
        // Positive arguments give 0 (exp = 1). (A compare-and-mask on x86: SSE2 has no 64-bit
        // arithmetic shift for the f32 version's integer mask.)
        let xc = if xc < 0.0 { xc } else { 0.0 };
        exp_f64_in_range(xc)
    }
}

/// `e^x` for `x` in [-709, 709] (the callers clamp): Cody-Waite reduction `x = k ln2 + r`,
/// |r| <= ln2/2, p(r) of degree 11 ([`EXP_POLY_F64`]) by Estrin's scheme (short dependency
/// chains for the vector units), `2^k` from the exponent bits (x = -709 gives k = -1023: +0.0).
/// NaN gives NaN. The kernel of f64 `exp_nonpositive` and of `fastmath::exp`. Real-time safe.
#[inline(always)]
pub(crate) fn exp_f64_in_range(xc: f64) -> f64 {
    use f64_exp::{LN2_HI, LN2_LO, LOG2E, MAGIC};
    let t = xc * LOG2E + MAGIC;
    let kf = t - MAGIC;
    let k = t.to_bits().wrapping_sub(MAGIC.to_bits()); // k in two's complement
    let r = (xc - kf * LN2_HI) - kf * LN2_LO;
    let (r2, c) = (r * r, &EXP_POLY_F64);
    let r4 = r2 * r2;
    let r8 = r4 * r4;
    let a0 = c[0] + r; // c[1] = 1
    let a1 = c[2] + c[3] * r;
    let a2 = c[4] + c[5] * r;
    let a3 = c[6] + c[7] * r;
    let a4 = c[8] + c[9] * r;
    let a5 = c[10] + c[11] * r;
    let b0 = a0 + a1 * r2;
    let b1 = a2 + a3 * r2;
    let b2 = a4 + a5 * r2;
    let p = (b0 + b1 * r4) + b2 * r8;
    let scale = f64::from_bits(k.wrapping_add(1023) << 52);
    p * scale
}

impl Real for f32 {
    #[inline(always)]
    fn c(x: f64) -> Self {
        x as f32
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self as f64
    }
    #[inline(always)]
    fn finite(self) -> bool {
        self.is_finite()
    }
    #[inline(always)]
    fn exp_(self) -> Self {
        libm::expf(self)
    }
    #[inline(always)]
    fn sqrt_(self) -> Self {
        sqrt_f32(self)
    }
    #[inline(always)]
    fn sin_cos_(self) -> (Self, Self) {
        sincos_f32(self)
    }
    #[cfg(all(feature = "m4f-asm", target_arch = "arm", target_abi = "eabihf"))]
    #[inline(always)]
    fn adapt_rows_and_output<const N: usize>(rows: &mut [[f32; NJ]; N], a: &[f32; N], phi: &[f32; N], c: &[f32; NJ]) -> [f32; NJ] {
        if N >= 2 && N % 2 == 0 {
            crate::m4f::adapt_rows_and_output(rows, a, phi, c)
        } else {
            adapt_rows_and_output_loop(rows, a, phi, c)
        }
    }
    #[cfg(all(feature = "m4f-asm", target_arch = "arm", target_abi = "eabihf"))]
    #[inline(always)]
    fn rbf_basis_kernel<const N: usize>(x_term: f32, ct: &[f32; N], ct_min: f32, coords: &[[f32; N]; 2 * NJ], xs: &[f32], phi: &mut [f32; N]) -> Option<f32> {
        if N >= 4 && N % 4 == 0 {
            Some(crate::m4f::rbf_basis(x_term, ct, ct_min, coords, xs, phi))
        } else {
            None
        }
    }
    #[inline(always)]
    fn exp_nonpositive(self) -> Self {
        use f32_exp::*;
        let xc = if self >= LN_MIN_POSITIVE { self } else { FLUSH };
        // Positive arguments give +0 (exp = 1): the sign bit, spread over the word, masks it
        // (an integer AND instead of a compare-and-select: cheaper on the Cortex-M4F).
        let b = xc.to_bits();
        let xc = f32::from_bits(b & ((b as i32 >> 31) as u32));
        let t = xc * LOG2E + MAGIC;
        let kf = t - MAGIC;
        let k = t.to_bits().wrapping_sub(MAGIC.to_bits());
        let r = (xc - kf * LN2_HI) - kf * LN2_LO;
        // p(r) = 1 + r q(r) by Horner: 12 operations, the fewest for an in-order FPU.
        let c = &EXP_Q_F32;
        let p = 1.0 + r * (c[0] + r * (c[1] + r * (c[2] + r * (c[3] + r * (c[4] + r * c[5])))));
        let scale = f32::from_bits(k.wrapping_add(127) << 23);
        p * scale
    }
}

/// The constants of the f64 `exp_nonpositive` and [`exp_f64_in_range`] (also read by the AVX2
/// kernel, `x86`).
pub(crate) mod f64_exp {
    pub const LN2_HI: f64 = 6.931_471_803_691_238_2e-1;
    pub const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    pub const LOG2E: f64 = core::f64::consts::LOG2_E;
    pub const MAGIC: f64 = 6_755_399_441_055_744.0; // 1.5 * 2^52: adding it rounds to an integer
    pub const LN_MIN_POSITIVE: f64 = -708.396_418_532_264_1;
    pub const FLUSH: f64 = -709.0; // rounds to k = -1023: 2^k is built as +0.0
}

/// The constants of the f32 `exp_nonpositive` (also read by the Cortex-M4F basis kernel).
pub(crate) mod f32_exp {
    pub const LN2_HI: f32 = 6.931_457_5e-1;
    pub const LN2_LO: f32 = 1.428_606_8e-6;
    pub const LOG2E: f32 = core::f32::consts::LOG2_E;
    pub const LN_MIN_POSITIVE: f32 = -87.336_54;
    pub const MAGIC: f32 = 12_582_912.0; // 1.5 * 2^23
    pub const FLUSH: f32 = -88.0; // rounds to k = -127: 2^k is built as +0.0
}

/// Square root, correctly rounded (IEEE 754), so the same bits on every target: the FPU's
/// `vsqrt.f32` on an ARM hard-float target (libm's `sqrtf` is a software loop there), libm's
/// `sqrtf` elsewhere (SSE `sqrtss` on x86-64).
#[inline(always)]
pub fn sqrt_f32(x: f32) -> f32 {
    #[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
    {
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
    #[cfg(not(all(target_arch = "arm", target_abi = "eabihf")))]
    {
        libm::sqrtf(x)
    }
}

/// sin and cos in f32 arithmetic only (Cephes sinf/cosf: Cody-Waite reduction by pi/4 in three
/// parts, minimax polynomials on [-pi/4, pi/4]); branch-free quadrant selection.
#[inline]
pub fn sincos_f32(x: f32) -> (f32, f32) {
    const FOPI: f32 = 1.273_239_5;
    const DP1: f32 = 0.785_156_25;
    const DP2: f32 = 2.418_756_5e-4;
    const DP3: f32 = 3.774_895e-8;
    let neg = x < 0.0;
    let ax = if neg { -x } else { x };
    let mut j = (ax * FOPI) as i32;
    j += j & 1;
    let y = j as f32;
    let z = ((ax - y * DP1) - y * DP2) - y * DP3;
    let zz = z * z;
    let s = ((-1.951_529_6e-4 * zz + 8.332_161e-3) * zz - 1.666_665_5e-1) * zz * z + z;
    let c = ((2.443_315_7e-5 * zz - 1.388_731_6e-3) * zz + 4.166_664_6e-2) * zz * zz - 0.5 * zz + 1.0;
    let q = j & 7;
    let swap = q == 2 || q == 6;
    let (sv, cv) = if swap { (c, s) } else { (s, c) };
    let sin_neg = (q >= 4) != neg;
    let cos_neg = q == 2 || q == 4;
    (if sin_neg { -sv } else { sv }, if cos_neg { -cv } else { cv })
}

//! The f64 kernels for AVX2, chosen at run time (x86-64 with `std`): the reference's RNEA, ABA
//! and tool0 position compiled for AVX2 (no FMA: the same bits), and the basis exponential,
//! the joints' `sincos` and the weight sweep 4-wide with the scalar code's operations in order.

use crate::exp::ExpNonPositive;
use rbfst_controller::aba::{AbaModel, AbaWorkspace};
use rbfst_controller::{JointVec, Model, Vec3, Workspace, NJ};
// (The module is std-only already; tools/mcu/check-no-std wants the cfg beside each std::.)
#[cfg(feature = "std")]
use std::arch::is_x86_feature_detected;

/// Whether the AVX2 versions run (the CPU has AVX2): after the first call a load of a cached
/// word (the first runs `cpuid`: no syscall, no allocation). Real-time safe.
#[inline(always)]
pub fn avx2() -> bool {
    is_x86_feature_detected!("avx2")
}

/// [`crate::exp::exp_nonpositive_in_place_loop`] for AVX2, written with intrinsics (LLVM's vectoriser
/// kept the loop in 2-wide registers): four nodes per register, lane l = partial sum l;
/// each lane does exactly the operations of f64 `exp_nonpositive` and
/// [`crate::exp::exp_f64_in_range`] (the clamps as compare-and-blend and min, Cody-Waite, Estrin, the
/// exponent bits), each `+ - *` separately rounded, so the bits are the scalar loop's
/// (`tests/twins.rs`: every exponent range, NaN and signed zeros).
///
/// # Safety
/// The CPU must have AVX2 ([`avx2`]).
#[target_feature(enable = "avx2")]
pub unsafe fn exp_nonpositive_in_place_avx2<const N: usize>(phi: &mut [f64; N]) -> f64 {
    use crate::exp::f64_exp::{FLUSH, LN2_HI, LN2_LO, LN_MIN_POSITIVE, LOG2E, MAGIC};
    use core::arch::x86_64::*;
    let c = &crate::exp::EXP_POLY_F64;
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
    use crate::libm_consts::{C1, C2, C3, C4, C5, C6, PIO2_1, PIO2_1T, S1, S2, S3, S4, S5, S6};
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

/// [`crate::portable::aba_sin_cos`] compiled for AVX2.
///
/// # Safety
/// The CPU must have AVX2 ([`avx2`]).
#[target_feature(enable = "avx2")]
pub unsafe fn aba_sin_cos_avx2(model: &AbaModel<f64>, ws: &mut AbaWorkspace<f64>, sc: &[(f64, f64); NJ], qd: &JointVec<f64>, tau: &JointVec<f64>) -> JointVec<f64> {
    crate::portable::aba_sin_cos(model, ws, sc, qd, tau)
}

/// [`crate::portable::rnea_from_sin_cos`] compiled for AVX2, with the joints' `sincos` of
/// [`sin_cos_joints_avx2`].
///
/// # Safety
/// The CPU must have AVX2 ([`avx2`]).
#[target_feature(enable = "avx2")]
pub unsafe fn rnea_avx2(model: &Model<f64>, ws: &mut Workspace<f64>, q: &JointVec<f64>, qd: &JointVec<f64>, qdd: &JointVec<f64>) -> JointVec<f64> {
    // SAFETY: the CPU has AVX2 (this function's contract).
    let sc = unsafe { sin_cos_joints_avx2(&(*q).into()) };
    crate::portable::rnea_from_sin_cos(model, ws, q, &sc, qd, qdd)
}

/// [`rbfst_controller::dynamics::tool0_position`] compiled for AVX2, with the joints' `sincos`
/// of [`sin_cos_joints_avx2`].
///
/// # Safety
/// The CPU must have AVX2 ([`avx2`]).
#[target_feature(enable = "avx2")]
pub unsafe fn tool0_position_avx2(model: &Model<f64>, ws: &mut Workspace<f64>, q: &JointVec<f64>) -> Vec3<f64> {
    // SAFETY: the CPU has AVX2 (this function's contract).
    let sc = unsafe { sin_cos_joints_avx2(&(*q).into()) };
    rbfst_controller::dynamics::joint_rotations_from_sin_cos(model, ws, q, &sc);
    rbfst_controller::dynamics::tool0_position_from_rotations(model, ws)
}

/// libm's `sincos` of every joint: joints 0-3 in one [`sin_cos_x4`], 4-5 in another (lanes
/// repeated); a call that refuses sends its joints to libm. The same bits as libm.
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

/// [`crate::exp::adapt_rows_and_output_loop`] compiled for AVX2.
///
/// # Safety
/// The CPU must have AVX2 ([`avx2`]).
#[target_feature(enable = "avx2")]
pub unsafe fn adapt_rows_and_output_avx2<const N: usize>(rows: &mut [[f64; NJ]; N], a: &[f64; N], phi: &[f64; N], c: &[f64; NJ]) -> [f64; NJ] {
    crate::exp::adapt_rows_and_output_loop(rows, a, phi, c)
}

/// [`crate::lanes::aba_sin_cos_x4`] compiled for AVX2 (the lanes' SSE2 operations in their VEX
/// forms: the same bits).
///
/// # Safety
/// The CPU must have AVX2 ([`avx2`]).
#[target_feature(enable = "avx2")]
pub unsafe fn aba_sin_cos_x4_avx2(
    model: &AbaModel<crate::lanes::F64x4>,
    ws: &mut AbaWorkspace<crate::lanes::F64x4>,
    sc: &[(crate::lanes::F64x4, crate::lanes::F64x4); NJ],
    qd: &JointVec<crate::lanes::F64x4>,
    tau: &JointVec<crate::lanes::F64x4>,
) -> JointVec<crate::lanes::F64x4> {
    crate::portable::aba_sin_cos(model, ws, sc, qd, tau)
}

//! The branch-free exponential of the Gaussian basis (`exp(x)` for `x <= 0`, f64 and f32),
//! and the portable loops the SIMD and assembly kernels are built from or checked against.
// Constants are written with every digit of their definition.
#![allow(clippy::excessive_precision)]

use rbfst_controller::{Real, NJ};

/// `exp(x)` for `x <= 0` (the Gaussian basis), branch-free so that loops over the RBF nodes
/// vectorise: Cody-Waite reduction `x = k ln2 + r`, |r| <= ln2/2, a polynomial fitted to exp on
/// that interval (degree 11 in f64, 6 in f32), and `2^k` built from the exponent bits.
/// Arguments whose result would be subnormal give 0, and so does NaN; positive arguments give
/// 1. Within a few ulps of libm's `exp` (tested).
pub trait ExpNonPositive: Real {
    /// See the trait.
    fn exp_nonpositive(self) -> Self;
}

impl ExpNonPositive for f64 {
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

impl ExpNonPositive for f32 {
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

/// `e^x` for `x` in [-709, 709] (the callers clamp): Cody-Waite reduction `x = k ln2 + r`,
/// |r| <= ln2/2, p(r) of degree 11 ([`EXP_POLY_F64`]) by Estrin's scheme (short dependency
/// chains for the vector units), `2^k` from the exponent bits (x = -709 gives k = -1023: +0.0).
/// NaN gives NaN. The kernel of f64 `exp_nonpositive` (and of the plant's inlined `exp`). Real-time safe.
#[inline(always)]
pub fn exp_f64_in_range(xc: f64) -> f64 {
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

/// `exp(r) = 1 + r q(r)` on |r| <= ln2/2: the coefficients of p(r) = 1 + r q(r), degree 11,
/// from a Chebyshev fit of `(e^r - 1) / r` (mpmath `chebyfit`, 50 digits; relative error of
/// the fit 6e-18, below f64 rounding).
pub const EXP_POLY_F64: [f64; 12] = [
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
pub const EXP_Q_F32: [f32; 6] = [1.000_000_010_771_570_1, 0.500_000_001_345_772_7, 0.166_665_052_604_081_2, 0.041_666_465_006_040_05, 0.008_369_148_490_856_347, 0.001_393_364_103_198_670_1];

/// The constants of the f64 `exp_nonpositive` and [`exp_f64_in_range`] (also read by the AVX2 kernel).
pub mod f64_exp {
    pub const LN2_HI: f64 = 6.931_471_803_691_238_2e-1;
    pub const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    pub const LOG2E: f64 = core::f64::consts::LOG2_E;
    pub const MAGIC: f64 = 6_755_399_441_055_744.0; // 1.5 * 2^52: adding it rounds to an integer
    pub const LN_MIN_POSITIVE: f64 = -708.396_418_532_264_1;
    pub const FLUSH: f64 = -709.0; // rounds to k = -1023: 2^k is built as +0.0
}

/// The constants of the f32 `exp_nonpositive` (also read by the Cortex-M4F basis kernel).
pub mod f32_exp {
    pub const LN2_HI: f32 = 6.931_457_5e-1;
    pub const LN2_LO: f32 = 1.428_606_8e-6;
    pub const LOG2E: f32 = core::f32::consts::LOG2_E;
    pub const LN_MIN_POSITIVE: f32 = -87.336_54;
    pub const MAGIC: f32 = 12_582_912.0; // 1.5 * 2^23
    pub const FLUSH: f32 = -88.0; // rounds to k = -127: 2^k is built as +0.0
}

/// The loop of [`crate::FastReal::exp_nonpositive_in_place`]. Real-time safe.
///
/// Vectorised, lane l of a 4-wide vector is partial sum l, so the sum order is the scalar
/// loop's; exp_nonpositive has no fused or reordered operation either: an AVX2 (or SSE2, or
/// scalar) build gives the same bits.
#[inline(always)]
pub fn exp_nonpositive_in_place_loop<T: ExpNonPositive, const N: usize>(phi: &mut [T; N]) -> T {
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

/// The loop of [`crate::FastReal::adapt_rows_and_output`]. Real-time safe.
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

//! Inlinable f64 `sin_cos` and `exp` for the plant's per-evaluation transcendentals: the
//! disturbance's phase `2 pi f t` and the friction sigmoid's exponent (docs/integration.md,
//! Cost). The same kernels as libm, without its call and its branches on the argument's size,
//! so that the six joints' `exp` are straight-line code the compiler interleaves.
//!
//! The joint angles keep libm's bits ([`crate::Real::sin_cos_joints`]: libm's `sincos`, or
//! its short paths four joints per AVX2 register): [`sin_cos`] inlined into the ABA, RNEA and
//! FK saved 3 % of their instructions but made the plant 2 % slower in wall time (the longer
//! inlined joint loops), and is not libm's bits, so it is not used there.
//!
//! - [`sin_cos`]: libm's own reduction by pi/2 for medium arguments (`rem_pio2`, its first two
//!   Cody-Waite steps, always both: `pi/2` in three parts of 33, 33 and 53 bits, every product
//!   exact for `|n| < 2^20`) giving `x - n pi/2` as a double-double `y0 + y1`, then libm's
//!   `k_sin`/`k_cos` kernels with the tail, and the quadrant picked without a branch.
//!   Arguments with `|x| > 2^20 pi/2` (and NaN, infinities) go to `libm::sincos`. Agrees with
//!   `libm::sincos` to 1 ulp, nearly always bit for bit (tested: random angles in the joint range
//!   and up to 1e6 rad, and doubles next to multiples of pi/2, `controller/tests/fastmath.rs`).
//! - [`exp`]: Cody-Waite reduction `x = k ln2 + r`, `|r| <= ln2/2`, the degree-11 polynomial of
//!   [`crate::Real::exp_nonpositive`], `2^k` from the exponent bits. The argument is clamped to
//!   `[-708, 709]` (the normal range of the result); NaN gives NaN. Within that range it agrees
//!   with libm's `exp` to 2 ulp (tested). Beyond it the result is `exp(-708) = 3.3e-308` or
//!   `exp(709) = 8.2e307` instead of a subnormal, 0 or infinity: what the friction sigmoid
//!   `c3 / (1 + exp(z))` makes of either is `c3` or `~c3 * 1e-308`, which no sum with the other
//!   friction terms can tell from libm's `c3` or `0`.
//!
//! Real-time safe: pure arithmetic.

// Constants are written with every digit of their definition.
#![allow(clippy::excessive_precision)]

/// 1.5 * 2^52: adding it rounds a double of magnitude below 2^51 to an integer (in the low
/// bits of the sum).
const TO_INT: f64 = 6_755_399_441_055_744.0;
const INV_PIO2: f64 = core::f64::consts::FRAC_2_PI; // libm's 0x3FE45F30_6DC9C883
/// pi/2 = PIO2_1 + PIO2_2 + PIO2_2T (33 + 33 + 53 bits), libm's `rem_pio2` constants.
pub(crate) const PIO2_1: f64 = 1.57079632673412561417e+00;
const PIO2_2: f64 = 6.07710050630396597660e-11;
const PIO2_2T: f64 = 2.02226624879595063154e-21;
/// Largest |x| reduced here: 2^20 pi/2 (libm's `rem_pio2` medium range; `n * PIO2_1` and
/// `n * PIO2_2` exact).
const MEDIUM: f64 = 1_647_099.344_812_180_4;

/// libm's constants for the AVX2 `sincos` ([`crate::real`]'s `x86::sin_cos_x4`).
#[cfg(all(feature = "std", target_arch = "x86_64"))]
pub(crate) mod libm_kernels {
    pub(crate) use super::{C1, C2, C3, C4, C5, C6, PIO2_1, S1, S2, S3, S4, S5, S6};
    /// libm's `rem_pio2` PIO2_1T: pi/2 - PIO2_1 to 53 bits.
    pub(crate) const PIO2_1T: f64 = 6.07710050650619224932e-11;
}

pub(crate) const S1: f64 = -1.66666666666666324348e-01;
pub(crate) const S2: f64 = 8.33333333332248946124e-03;
pub(crate) const S3: f64 = -1.98412698298579493134e-04;
pub(crate) const S4: f64 = 2.75573137070700676789e-06;
pub(crate) const S5: f64 = -2.50507602534068634195e-08;
pub(crate) const S6: f64 = 1.58969099521155010221e-10;

pub(crate) const C1: f64 = 4.16666666666666019037e-02;
pub(crate) const C2: f64 = -1.38888888888741095749e-03;
pub(crate) const C3: f64 = 2.48015872894767294178e-05;
pub(crate) const C4: f64 = -2.75573143513906633035e-07;
pub(crate) const C5: f64 = 2.08757232129817482790e-09;
pub(crate) const C6: f64 = -1.13596475577881948265e-11;

/// libm's `k_sin(x, y, 1)`: sin(x + y) on |x| <= pi/4, |y| <= ulp(x)/2.
#[inline(always)]
fn k_sin(x: f64, y: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    let v = z * x;
    x - ((z * (0.5 * y - v * r) - y) - v * S1)
}

/// libm's `k_cos(x, y)`: cos(x + y) on |x| <= pi/4.
#[inline(always)]
fn k_cos(x: f64, y: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    w + (((1.0 - w) - hz) + (z * r - x * y))
}

/// `(sin x, cos x)`. See the module docs for accuracy and range.
#[inline(always)]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if x.is_nan() || x.abs() > MEDIUM {
        return cold_sin_cos(x);
    }
    // n = round(x 2/pi), as libm's rem_pio2 rounds it.
    let t = x * INV_PIO2 + TO_INT;
    let n = t.to_bits() as u32; // low bits of the sum: n mod 2^32 in two's complement
    let fnv = t - TO_INT;
    // x - n pi/2 as y0 + y1: both of libm's medium-range steps.
    let r = x - fnv * PIO2_1; // exact
    let w = fnv * PIO2_2; // exact
    let r2 = r - w;
    let w2 = fnv * PIO2_2T - ((r - r2) - w);
    let y0 = r2 - w2;
    let y1 = (r2 - y0) - w2;
    let s = k_sin(y0, y1);
    let c = k_cos(y0, y1);
    // Quadrant n mod 4: (s, c), (c, -s), (-s, -c), (-c, s).
    let swap = n & 1 != 0;
    let (sv, cv) = if swap { (c, s) } else { (s, c) };
    let sin_sign = ((n >> 1) & 1) as u64; // quadrants 2, 3
    let cos_sign = ((n.wrapping_add(1) >> 1) & 1) as u64; // quadrants 1, 2 (n mod 4)
    (f64::from_bits(sv.to_bits() ^ (sin_sign << 63)), f64::from_bits(cv.to_bits() ^ (cos_sign << 63)))
}

#[cold]
#[inline(never)]
fn cold_sin_cos(x: f64) -> (f64, f64) {
    libm::sincos(x)
}

/// `e^x`. See the module docs for accuracy and the clamp.
#[inline(always)]
pub fn exp(x: f64) -> f64 {
    // max/min: a NaN argument stays NaN through neither; see below.
    crate::real::exp_f64_in_range(x.clamp_nan(-708.0, 709.0))
}

trait ClampNan {
    fn clamp_nan(self, lo: f64, hi: f64) -> f64;
}

impl ClampNan for f64 {
    /// `lo.max(self).min(hi)` but NaN stays NaN (the comparisons are false for NaN).
    #[inline(always)]
    fn clamp_nan(self, lo: f64, hi: f64) -> f64 {
        let a = if self < lo { lo } else { self };
        if a > hi {
            hi
        } else {
            a
        }
    }
}

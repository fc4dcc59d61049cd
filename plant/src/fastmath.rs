//! The plant's inlined f64 `sin_cos` and `exp` (the disturbance's phase, the friction
//! sigmoid): libm's kernels without its call and its branches on the argument's size, within
//! 1 ulp and 2 ulp of libm (tests/fastmath.rs). Real-time safe: pure arithmetic.

// Constants are written with every digit of their definition.
#![allow(clippy::excessive_precision)]

/// 1.5 * 2^52: adding it rounds a double of magnitude below 2^51 to an integer (in the low
/// bits of the sum).
const TO_INT: f64 = 6_755_399_441_055_744.0;
const INV_PIO2: f64 = core::f64::consts::FRAC_2_PI; // libm's 0x3FE45F30_6DC9C883
/// pi/2 = PIO2_1 + PIO2_2 + PIO2_2T (33 + 33 + 53 bits), libm's `rem_pio2` constants.
use rbfst_kernels::libm_consts::PIO2_1;
const PIO2_2: f64 = 6.07710050630396597660e-11;
const PIO2_2T: f64 = 2.02226624879595063154e-21;
/// Largest |x| reduced here: 2^20 pi/2 (libm's `rem_pio2` medium range; `n * PIO2_1` and
/// `n * PIO2_2` exact).
const MEDIUM: f64 = 1_647_099.344_812_180_4;

use rbfst_kernels::libm_consts::{C1, C2, C3, C4, C5, C6, S1, S2, S3, S4, S5, S6};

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

/// `(sin x, cos x)`: libm's reduction by pi/2 for medium arguments (`rem_pio2`, its first two
/// Cody-Waite steps, always both: `pi/2` in three parts of 33, 33 and 53 bits, every product
/// exact for `|n| < 2^20`) giving `x - n pi/2` as a double-double `y0 + y1`, then libm's
/// `k_sin`/`k_cos` with the tail, the quadrant picked without a branch. `|x| > 2^20 pi/2`, NaN
/// and infinities go to `libm::sincos`. Within 1 ulp of libm.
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

/// `e^x`: the f64 basis exponential's reduction and polynomial
/// ([`rbfst_kernels::exp::exp_f64_in_range`]) on the argument clamped to `[-708, 709]` (the
/// result's normal range); NaN gives NaN. Beyond the range the result is `exp(-708)` or
/// `exp(709)` instead of a subnormal, 0 or infinity: what the sigmoid `c3 / (1 + exp(z))` makes
/// of either is `c3` or `~c3 * 1e-308`, which no sum with the other friction terms can tell
/// from libm's `c3` or `0`. Within 2 ulp of libm inside the range.
#[inline(always)]
pub fn exp(x: f64) -> f64 {
    // max/min: a NaN argument stays NaN through neither; see below.
    rbfst_kernels::exp::exp_f64_in_range(x.clamp_nan(-708.0, 709.0))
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

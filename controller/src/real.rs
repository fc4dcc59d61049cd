//! The scalar the core computes in: `f64` on the host, `f32` on a Cortex-M4F.
//! Scalar operations only (conversion, finiteness, exp, sqrt, sin/cos), through libm or in
//! the scalar's own arithmetic, so that every target rounds the same.

use nalgebra::{ClosedAddAssign, ClosedDivAssign, ClosedMulAssign, ClosedSubAssign, RealField, Scalar};
use num_traits::{One, Zero};

/// What the articulated-body algorithm's passes need of a scalar and no more: `+ - * /`,
/// negation, 0, 1 and equality. [`Real`] has it; so has a lane type of a fast layer that runs
/// four ABAs at once, each lane doing the `f64` operations (`rbfst_kernels::lanes`).
pub trait Arithmetic: Scalar + Copy + Zero + One + ClosedAddAssign + ClosedSubAssign + ClosedMulAssign + ClosedDivAssign + core::ops::Neg<Output = Self> {}

impl<T> Arithmetic for T where T: Scalar + Copy + Zero + One + ClosedAddAssign + ClosedSubAssign + ClosedMulAssign + ClosedDivAssign + core::ops::Neg<Output = T> {}

/// A real scalar the core computes in. Implemented for `f32` and `f64`.
///
/// Real-time safe: every method is a pure arithmetic operation.
pub trait Real: RealField + Arithmetic + Copy + core::fmt::Debug + Default {
    /// This scalar nearest to an `f64` constant (model data, gains, times).
    fn of_f64(x: f64) -> Self;
    /// This scalar as an `f64` (reports, comparisons on the host).
    fn to_f64(self) -> f64;
    /// `true` when the value is neither NaN nor infinite.
    fn finite(self) -> bool;
    /// `e^x`, through libm so that host and MCU give the same results.
    fn exp_(self) -> Self;
    /// Square root, correctly rounded (IEEE 754): the same bits on every target.
    fn sqrt_(self) -> Self;
    /// `(sin x, cos x)` in one call: libm's `sincos` in f64, [`sincos_f32`] in f32.
    fn sin_cos_(self) -> (Self, Self);
}

impl Real for f64 {
    #[inline(always)]
    fn of_f64(x: f64) -> Self {
        x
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
}

impl Real for f32 {
    #[inline(always)]
    fn of_f64(x: f64) -> Self {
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
        libm::sqrtf(self)
    }
    #[inline(always)]
    fn sin_cos_(self) -> (Self, Self) {
        sincos_f32(self)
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

//! The scalar type of the core: `f64` on the host, `f32` on a Cortex-M4F.

use nalgebra::RealField;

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
}

impl Real for f64 {
    #[inline(always)]
    fn c(x: f64) -> Self {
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
        libm::sqrtf(self)
    }
    #[inline(always)]
    fn sin_cos_(self) -> (Self, Self) {
        libm::sincosf(self)
    }
}

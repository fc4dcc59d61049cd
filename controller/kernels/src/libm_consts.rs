//! libm's (0.2) `sincos` constants, shared by the AVX2 `sincos` and the plant's inlined one.
// Written with every digit libm has.
#![allow(clippy::excessive_precision)]

/// pi/2 = PIO2_1 + PIO2_1T (33 + 53 bits), libm's `rem_pio2`.
pub const PIO2_1: f64 = 1.57079632673412561417e+00;
/// libm's `rem_pio2` PIO2_1T: pi/2 - PIO2_1 to 53 bits.
pub const PIO2_1T: f64 = 6.07710050650619224932e-11;
/// libm's `k_sin` coefficients.
pub const S1: f64 = -1.66666666666666324348e-01;
pub const S2: f64 = 8.33333333332248946124e-03;
pub const S3: f64 = -1.98412698298579493134e-04;
pub const S4: f64 = 2.75573137070700676789e-06;
pub const S5: f64 = -2.50507602534068634195e-08;
pub const S6: f64 = 1.58969099521155010221e-10;
/// libm's `k_cos` coefficients.
pub const C1: f64 = 4.16666666666666019037e-02;
pub const C2: f64 = -1.38888888888741095749e-03;
pub const C3: f64 = 2.48015872894767294178e-05;
pub const C4: f64 = -2.75573143513906633035e-07;
pub const C5: f64 = 2.08757232129817482790e-09;
pub const C6: f64 = -1.13596475577881948265e-11;

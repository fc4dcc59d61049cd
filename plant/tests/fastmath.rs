//! `fastmath::sin_cos` and `fastmath::exp` against libm (the accuracy the module docs claim).

use rbfst_plant::fastmath;

/// Distance in ulps between two finite doubles of the same sign (or both near 0).
fn ulps(a: f64, b: f64) -> u64 {
    if a == b {
        return 0;
    }
    let key = |x: f64| {
        let i = x.to_bits() as i64;
        if i < 0 {
            i64::MIN - i
        } else {
            i
        }
    };
    key(a).abs_diff(key(b))
}

/// A deterministic stream of doubles in [0, 1) (xorshift64*).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn check_sin_cos(x: f64, worst: &mut (u64, f64), differ: &mut u64) {
    let (s, c) = fastmath::sin_cos(x);
    let (ls, lc) = libm::sincos(x);
    let u = ulps(s, ls).max(ulps(c, lc));
    if u > 0 {
        *differ += 1;
    }
    if u > worst.0 {
        *worst = (u, x);
    }
}

#[test]
fn sin_cos_within_one_ulp_of_libm() {
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let mut worst = (0, 0.0);
    let mut differ = 0;
    let mut n = 0;
    // The joint range (+- 2 pi and the margin) and the disturbance's phase (2 pi f t, t <= 100 s).
    for &(lo, hi, count) in &[(-7.0, 7.0, 400_000), (-700.0, 700.0, 200_000), (-1.6e6, 1.6e6, 100_000), (-1e-3, 1e-3, 50_000)] {
        for _ in 0..count {
            check_sin_cos(lo + (hi - lo) * rng.next(), &mut worst, &mut differ);
            n += 1;
        }
    }
    // Doubles next to multiples of pi/2 (the hardest reductions: q0 = -pi/2 is one), 64 ulps
    // either side, for n up to 10^4.
    for k in -10_000i64..=10_000 {
        let m = k as f64 * core::f64::consts::FRAC_PI_2;
        let b = m.to_bits();
        for d in -64i64..=64 {
            let x = f64::from_bits((b as i64 + d) as u64);
            if m == 0.0 && d < 0 {
                continue;
            }
            check_sin_cos(x, &mut worst, &mut differ);
            n += 1;
        }
    }
    for x in [0.0, -0.0, 1e-300, -1e-300, f64::MIN_POSITIVE, 5e-324, core::f64::consts::FRAC_PI_4, 2.0f64.powi(20) * core::f64::consts::FRAC_PI_2] {
        check_sin_cos(x, &mut worst, &mut differ);
    }
    println!("sin_cos: {n} arguments, {differ} not bit-identical to libm, worst {} ulp at {:e}", worst.0, worst.1);
    assert!(worst.0 <= 1, "worst {} ulp at {:e}", worst.0, worst.1);
    assert!((differ as f64) < 1e-3 * n as f64, "{differ} of {n} differ from libm");
}

#[test]
fn sin_cos_out_of_range_is_libm() {
    for x in [1.7e6, -1e9, 1e300, f64::MAX, f64::INFINITY, f64::NEG_INFINITY, f64::NAN] {
        let (s, c) = fastmath::sin_cos(x);
        let (ls, lc) = libm::sincos(x);
        assert!(s.to_bits() == ls.to_bits() || (s.is_nan() && ls.is_nan()), "{x}");
        assert!(c.to_bits() == lc.to_bits() || (c.is_nan() && lc.is_nan()), "{x}");
    }
}

#[test]
fn exp_within_two_ulp_of_libm() {
    let mut rng = Rng(0x1234_5678_9abc_def1);
    let mut worst = (0, 0.0);
    let mut n = 0;
    let mut check = |x: f64| {
        let u = ulps(fastmath::exp(x), libm::exp(x));
        if u > worst.0 {
            worst = (u, x);
        }
        n += 1;
    };
    // The friction's exponents: c4 (qd + c5) with c4 up to 459 and |qd| up to a few rad/s.
    for &(lo, hi, count) in &[(-40.0, 40.0, 400_000), (-708.0, 709.0, 400_000), (-1e-6, 1e-6, 50_000)] {
        for _ in 0..count {
            check(lo + (hi - lo) * rng.next());
        }
    }
    for x in [0.0, -0.0, 1e-300, -1e-300, -708.0, 709.0, core::f64::consts::LN_2, -core::f64::consts::LN_2 / 2.0] {
        check(x);
    }
    println!("exp: {n} arguments, worst {} ulp at {:e}", worst.0, worst.1);
    assert!(worst.0 <= 2, "worst {} ulp at {:e}", worst.0, worst.1);
}

#[test]
fn exp_clamps_and_keeps_nan() {
    assert_eq!(fastmath::exp(-1000.0), fastmath::exp(-708.0));
    assert_eq!(fastmath::exp(f64::NEG_INFINITY), fastmath::exp(-708.0));
    assert_eq!(fastmath::exp(1000.0), fastmath::exp(709.0));
    assert_eq!(fastmath::exp(f64::INFINITY), fastmath::exp(709.0));
    assert!(fastmath::exp(f64::NAN).is_nan());
    assert!(fastmath::exp(-708.0) >= f64::MIN_POSITIVE && fastmath::exp(709.0).is_finite());
    // What the friction sigmoid makes of the clamp: c3 / (1 + e^z) is c3 or below 1e-307 c3.
    let c3 = 0.598;
    assert_eq!(c3 / (1.0 + fastmath::exp(-1000.0)), c3);
    assert!(c3 / (1.0 + fastmath::exp(1000.0)) < 1e-307);
}

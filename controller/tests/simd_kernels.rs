//! The f64 RBF kernels that the host runs compiled for AVX2 (src/real.rs, `x86`) give the
//! portable loops' bits: the exponential of the basis on every range (flushed, subnormal
//! boundary, NaN, signed zeros, positive arguments, a remainder after the 4-wide blocks) and
//! the weight sweep of eq. (8).

use rbfst_controller::real::{adapt_rows_and_output_loop, exp_nonpositive_in_place_loop, f64_rbf_kernels};
use rbfst_controller::{Real, NJ};

fn values(seed: u64, n: usize) -> Vec<f64> {
    let mut x = seed;
    let mut out = vec![0.0, -0.0, 1.0, -1e-300, -708.396_418_532_264_1, -708.3964185322642, -708.4, -709.0, -745.2, -1e6, f64::NAN, -f64::INFINITY, f64::INFINITY, 3.5, -f64::MIN_POSITIVE];
    while out.len() < n {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        let u = (x >> 11) as f64 / (1u64 << 53) as f64;
        // Mostly the basis' range (s ||x - c||^2 in [-50, 0]), some far below.
        out.push(if x.is_multiple_of(7) { -800.0 * u } else { -50.0 * u });
    }
    out
}

#[test]
fn this_host_runs_the_avx2_kernels_where_it_can() {
    let path = f64_rbf_kernels();
    println!("f64 RBF kernels: {path}");
    #[cfg(target_arch = "x86_64")]
    assert_eq!(path == "avx2", std::arch::is_x86_feature_detected!("avx2"), "the tests build the core with std");
}

#[test]
fn exp_kernel_equals_the_portable_loop_to_the_bit() {
    fn check<const N: usize>(seed: u64) {
        for round in 0..200u64 {
            let v = values(seed + round, N);
            let mut a: [f64; N] = core::array::from_fn(|i| v[(i + round as usize) % v.len()]);
            let mut b = a;
            let sa = <f64 as Real>::exp_nonpositive_in_place(&mut a);
            let sb = exp_nonpositive_in_place_loop(&mut b);
            assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits), "round {round}");
            assert_eq!(sa.to_bits(), sb.to_bits(), "||phi||^2, round {round}");
        }
    }
    check::<120>(1);
    check::<123>(2); // a remainder of 3 after the blocks
    check::<4>(3);
    check::<2>(4);
}

#[test]
fn weight_sweep_kernel_equals_the_portable_loop_to_the_bit() {
    const N: usize = 120;
    let v = values(9, 4 * N);
    for round in 0..50usize {
        let mut rows: [[f64; NJ]; N] = core::array::from_fn(|j| core::array::from_fn(|k| v[(j * NJ + k + round) % v.len()].max(-60.0) * 0.1));
        let mut rows_b = rows;
        let a: [f64; N] = core::array::from_fn(|j| (-v[(j + 3 * round) % v.len()].max(-40.0) * 0.1).exp_() * 0.5);
        let phi: [f64; N] = core::array::from_fn(|j| (v[(j + 7 * round) % v.len()].max(-40.0) * 0.1).exp_());
        let c: [f64; NJ] = core::array::from_fn(|k| (k as f64 - 2.5) * 1e-3 * (round as f64 + 1.0));
        let oa = <f64 as Real>::adapt_rows_and_output(&mut rows, &a, &phi, &c);
        let ob = adapt_rows_and_output_loop(&mut rows_b, &a, &phi, &c);
        assert_eq!(oa.map(f64::to_bits), ob.map(f64::to_bits), "output, round {round}");
        assert_eq!(rows.map(|r| r.map(f64::to_bits)), rows_b.map(|r| r.map(f64::to_bits)), "weights, round {round}");
    }
}

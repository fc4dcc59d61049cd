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

/// Angles for the sincos kernel: every branch of libm's short paths and the edges between
/// them (each threshold's double and its neighbours), the medium-reduction cases it must
/// refuse, and random angles over [-9 pi/4, 9 pi/4] and beyond.
fn angles(seed: u64, n: usize) -> Vec<f64> {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};
    let mut out = vec![0.0, -0.0, 1e-300, -1e-300, f64::MIN_POSITIVE, 5e-324, 1e-9, -1e-9, 1.0536712127723509e-8, FRAC_PI_4, -FRAC_PI_4, FRAC_PI_2, -FRAC_PI_2, PI, -PI, 1.5 * PI, -1.5 * PI, 2.0 * PI, -2.0 * PI, 2.25 * PI, -2.25 * PI, 2.3 * PI, 10.0, -1e6, f64::NAN, f64::INFINITY, -f64::INFINITY];
    // Doubles around libm's thresholds on the high word (both signs).
    for hi in [0x3e46_a09eu64, 0x3fe9_21fb, 0x4002_d97c, 0x400f_6a7a, 0x4015_fdbc, 0x401c_463b, 0x3ff9_21fb, 0x4009_21fb, 0x4012_d97c, 0x4019_21fb] {
        for d in [-1i64, 0, 1] {
            for lo in [0u64, 1, 0x8000_0000, 0xffff_ffff] {
                let b = ((hi as i64 + d) as u64) << 32 | lo;
                out.push(f64::from_bits(b));
                out.push(-f64::from_bits(b));
            }
        }
    }
    let mut x = seed;
    while out.len() < n {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        let u = (x >> 11) as f64 / (1u64 << 53) as f64;
        out.push(match x % 5 {
            0 => (2.0 * u - 1.0) * 0.8, // |x| <= pi/4 mostly
            4 => (2.0 * u - 1.0) * 9.0,
            _ => (2.0 * u - 1.0) * 2.25 * PI,
        });
    }
    out
}

/// The AVX2 sincos gives libm's bits on every lane it accepts, accepts every lane of libm's
/// short paths (all joint angles within 9 pi/4 but the doubles next to pi/2's multiples), and
/// `Real::sin_cos_joints` equals libm on every joint whatever path it takes.
#[test]
fn sincos_kernel_equals_libm_to_the_bit() {
    let v = angles(7, 40_000);
    let (mut accepted, mut refused) = (0, 0);
    for (i, w) in v.windows(4).enumerate() {
        let x = [w[0], w[1], w[2], w[3]];
        let want = x.map(libm::sincos);
        match rbfst_controller::real::f64_sin_cos_x4(&x) {
            Some((s, c)) => {
                accepted += 1;
                for l in 0..4 {
                    assert_eq!((s[l].to_bits(), c[l].to_bits()), (want[l].0.to_bits(), want[l].1.to_bits()), "x = {:e} ({:#x}): got ({:e}, {:e}), libm ({:e}, {:e})", x[l], x[l].to_bits(), s[l], c[l], want[l].0, want[l].1);
                }
            }
            None => refused += 1,
        }
        let q = [w[0], w[1], w[2], w[3], v[(i + 7) % v.len()], v[(i + 11) % v.len()]];
        let got = <f64 as Real>::sin_cos_joints(&q);
        for j in 0..NJ {
            let l = libm::sincos(q[j]);
            assert_eq!((got[j].0.to_bits(), got[j].1.to_bits()), (l.0.to_bits(), l.1.to_bits()), "joint {j}: q = {:e}", q[j]);
        }
    }
    println!("sincos x4: {accepted} accepted, {refused} refused");
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        assert!(accepted > refused, "the kernel runs: {accepted} accepted, {refused} refused");
        // Typical joint angles: all accepted.
        let q = [0.0, -std::f64::consts::FRAC_PI_2 + 0.1, 0.506, -1.2, 2.0, 1.255];
        assert!(rbfst_controller::real::f64_sin_cos_x4(&[q[0], q[1], q[2], q[3]]).is_some());
        assert!(rbfst_controller::real::f64_sin_cos_x4(&[q[4], q[5], q[4], q[5]]).is_some());
        // A double next to pi/2 takes libm's medium reduction: refused.
        assert!(rbfst_controller::real::f64_sin_cos_x4(&[0.1, std::f64::consts::FRAC_PI_2, 0.2, 0.3]).is_none());
    }
}

/// The dynamics the host runs compiled for AVX2 (`Real::aba_kernel`, `rnea_kernel`,
/// `tool0_position_kernel`: the same bodies in the VEX encoding) give the bits of the same
/// bodies in this test's own (SSE2) build, on states across and beyond the joint range.
#[test]
fn avx2_builds_of_the_dynamics_equal_the_portable_build_to_the_bit() {
    use rbfst_controller::aba::{aba_sin_cos, aba_sin_cos_body, joint_sin_cos, AbaModel, AbaWorkspace};
    use rbfst_controller::dynamics::{rnea, rnea_body, tool0_position, tool0_position_body};
    use rbfst_controller::{JointVec, Model, Workspace};
    #[cfg(target_arch = "x86_64")]
    if !std::arch::is_x86_feature_detected!("avx2") {
        println!("no AVX2 on this CPU: both calls run the portable build");
    }
    let model = Model::<f64>::ur10();
    let (abam, dense) = (AbaModel::new(&model), AbaModel::new(&model.with_dense_frames()));
    let (mut wa, mut wb) = (AbaWorkspace::new(), AbaWorkspace::new());
    let (mut ra, mut rb) = (Workspace::new(), Workspace::new());
    // Bits, with every NaN as one value: x86 propagates the NaN of an operation's first
    // source, and the VEX form may order a commutative operation's sources differently, so a
    // non-finite input's NaN may differ in sign or payload (never in being NaN).
    let canon = |x: f64| if x.is_nan() { u64::MAX } else { x.to_bits() };
    let bits = |v: &JointVec<f64>| v.map(canon);
    let a = angles(11, 6 * 3000);
    let v = values(5, 6 * 3000);
    for k in 0..3000 {
        let q = JointVec::from_fn(|i, _| a[6 * k + i]);
        // Velocities, accelerations and torques of either sign from the value set.
        let qd = JointVec::from_fn(|i, _| (v[6 * k + i] * 0.1).clamp(-5.0, 5.0) * if i % 2 == 0 { 1.0 } else { -1.0 });
        let tau = JointVec::from_fn(|i, _| qd[i] * 40.0 - 3.0 * i as f64);
        let sc = joint_sin_cos(&q);
        for m in [&abam, &dense] {
            let (x, y) = (aba_sin_cos(m, &mut wa, &sc, &qd, &tau), aba_sin_cos_body(m, &mut wb, &sc, &qd, &tau));
            assert_eq!(bits(&x), bits(&y), "ABA at state {k}: {x} vs {y}");
        }
        let (x, y) = (rnea(&model, &mut ra, &q, &qd, &tau), rnea_body(&model, &mut rb, &q, &qd, &tau));
        assert_eq!(bits(&x), bits(&y), "RNEA at state {k}: {x} vs {y}");
        let (x, y) = (tool0_position(&model, &mut ra, &q), tool0_position_body(&model, &mut rb, &q));
        assert_eq!(x.map(canon), y.map(canon), "tool0 at state {k}: {x} vs {y}");
    }
}

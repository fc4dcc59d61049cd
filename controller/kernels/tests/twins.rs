//! Each kernel of the fast layer against its reference twin in `rbfst-controller`: bit for bit
//! where the operations are the same (the AVX2 builds, the unrolled chains, the assembly's
//! portable twin), within a stated bound where they are not (the basis exponential, the
//! subspace basis, the ||W||^2 recurrence). On a CPU without AVX2 the AVX2 tests say they
//! skipped.

use rbfst_controller::aba::{aba_sin_cos, joint_sin_cos, AbaModel, AbaWorkspace};
use rbfst_controller::controller::flags;
use rbfst_controller::dynamics::{rnea, tool0_position};
use rbfst_controller::rbf::{RbfBasis, RbfNetwork, RBF_INPUTS};
use rbfst_controller::{ControllerKind, Gains, JointController, JointVec, Kernels, Model, Real, SlidingModeController, State, Workspace, NJ};
use rbfst_kernels::exp::{adapt_rows_and_output_loop, exp_nonpositive_in_place_loop, ExpNonPositive};
use rbfst_kernels::subspace::{SubspaceBasis, SUBSPACE_TOL_EPS};
use rbfst_kernels::{portable, FastReal, Tuned};

/// A xorshift64 generator for the random clouds.
struct XorShift(u64);

impl XorShift {
    fn next_u32(&mut self) -> u32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 32) as u32
    }
}

/// Whether this CPU runs the AVX2 kernels; prints that the AVX2 twin tests skipped if not.
fn avx2_or_skip(test: &str) -> bool {
    let path = rbfst_kernels::f64_kernels();
    if path != "avx2" {
        println!("{test}: SKIPPED (no AVX2 on this CPU: the fast layer runs the portable code, which the other tests cover)");
    }
    path == "avx2"
}

fn centres<T: Real, const N: usize>() -> RbfNetwork<T, N> {
    let c = core::array::from_fn(|j| core::array::from_fn(|k| T::of_f64((((j * 7 + k * 3) % 11) as f64 - 5.0) * 0.2)));
    RbfNetwork::new(c, T::of_f64(1.5)).unwrap()
}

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
    let path = rbfst_kernels::f64_kernels();
    println!("f64 kernels: {path}");
    #[cfg(target_arch = "x86_64")]
    assert_eq!(path == "avx2", std::arch::is_x86_feature_detected!("avx2"), "the tests build the kernels with std");
}

/// AVX2 twin: the basis exponential in 4-wide registers gives the portable loop's bits.
#[test]
fn exp_kernel_equals_the_portable_loop_to_the_bit() {
    if !avx2_or_skip("exp_kernel_equals_the_portable_loop_to_the_bit") {
        return;
    }
    fn check<const N: usize>(seed: u64) {
        for round in 0..200u64 {
            let v = values(seed + round, N);
            let mut a: [f64; N] = core::array::from_fn(|i| v[(i + round as usize) % v.len()]);
            let mut b = a;
            let sa = <f64 as FastReal>::exp_nonpositive_in_place(&mut a);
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

/// AVX2 twin: the weight sweep of eq. (8) gives the portable loop's bits.
#[test]
fn weight_sweep_kernel_equals_the_portable_loop_to_the_bit() {
    if !avx2_or_skip("weight_sweep_kernel_equals_the_portable_loop_to_the_bit") {
        return;
    }
    const N: usize = 120;
    let v = values(9, 4 * N);
    for round in 0..50usize {
        let mut rows: [[f64; NJ]; N] = core::array::from_fn(|j| core::array::from_fn(|k| v[(j * NJ + k + round) % v.len()].max(-60.0) * 0.1));
        let mut rows_b = rows;
        let a: [f64; N] = core::array::from_fn(|j| (-v[(j + 3 * round) % v.len()].max(-40.0) * 0.1).exp_() * 0.5);
        let phi: [f64; N] = core::array::from_fn(|j| (v[(j + 7 * round) % v.len()].max(-40.0) * 0.1).exp_());
        let c: [f64; NJ] = core::array::from_fn(|k| (k as f64 - 2.5) * 1e-3 * (round as f64 + 1.0));
        let oa = <f64 as FastReal>::adapt_rows_and_output(&mut rows, &a, &phi, &c);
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
    let mut out = vec![
        0.0,
        -0.0,
        1e-300,
        -1e-300,
        f64::MIN_POSITIVE,
        5e-324,
        1e-9,
        -1e-9,
        1.0536712127723509e-8,
        FRAC_PI_4,
        -FRAC_PI_4,
        FRAC_PI_2,
        -FRAC_PI_2,
        PI,
        -PI,
        1.5 * PI,
        -1.5 * PI,
        2.0 * PI,
        -2.0 * PI,
        2.25 * PI,
        -2.25 * PI,
        2.3 * PI,
        10.0,
        -1e6,
        f64::NAN,
        f64::INFINITY,
        -f64::INFINITY,
    ];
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

/// AVX2 twin: the joints' sincos gives libm's bits (the reference's `Real::sin_cos_`) on every
/// joint, whatever path each takes; typical joint angles take the 4-wide path.
#[test]
fn sincos_kernel_equals_libm_to_the_bit() {
    let v = angles(7, 40_000);
    for (i, w) in v.windows(4).enumerate() {
        let q = JointVec::from([w[0], w[1], w[2], w[3], v[(i + 7) % v.len()], v[(i + 11) % v.len()]]);
        let got = <Tuned as Kernels<f64>>::joint_sin_cos(&q);
        let want = joint_sin_cos(&q);
        for j in 0..NJ {
            assert_eq!((got[j].0.to_bits(), got[j].1.to_bits()), (want[j].0.to_bits(), want[j].1.to_bits()), "joint {j}: q = {:e}", q[j]);
        }
    }
    #[cfg(target_arch = "x86_64")]
    if avx2_or_skip("sincos_kernel_equals_libm_to_the_bit (the 4-wide path's acceptance)") {
        let (mut accepted, mut refused) = (0, 0);
        for w in v.windows(4) {
            let x = [w[0], w[1], w[2], w[3]];
            let (mut s, mut c) = ([0.0; 4], [0.0; 4]);
            // SAFETY: the CPU has AVX2 (checked above).
            if unsafe { rbfst_kernels::x86::sin_cos_x4(&x, &mut s, &mut c) } {
                accepted += 1;
                for l in 0..4 {
                    let want = libm::sincos(x[l]);
                    assert_eq!((s[l].to_bits(), c[l].to_bits()), (want.0.to_bits(), want.1.to_bits()), "x = {:e}", x[l]);
                }
            } else {
                refused += 1;
            }
        }
        println!("sincos x4: {accepted} accepted, {refused} refused");
        assert!(accepted > refused, "the kernel runs: {accepted} accepted, {refused} refused");
        let (mut s, mut c) = ([0.0; 4], [0.0; 4]);
        // SAFETY: as above. A double next to pi/2 takes libm's medium reduction: refused.
        assert!(!unsafe { rbfst_kernels::x86::sin_cos_x4(&[0.1, std::f64::consts::FRAC_PI_2, 0.2, 0.3], &mut s, &mut c) });
    }
}

/// Bits, with every NaN as one value: x86 propagates the NaN of an operation's first source,
/// and the VEX form may order a commutative operation's sources differently, so a non-finite
/// input's NaN may differ in sign or payload (never in being NaN). A zero's sign is kept out
/// too: the unrolled ABA's sparse cross products may give `-0` where the dense ones give `+0`.
fn canon(x: f64) -> u64 {
    if x.is_nan() {
        u64::MAX
    } else if x == 0.0 {
        0
    } else {
        x.to_bits()
    }
}

/// Twins of the dynamics: the fast layer's RNEA, ABA and tool0 position (unrolled for the
/// UR10's generated joint kinds, compiled for AVX2 where the CPU has it) give the reference's
/// bits on states across and beyond the joint range; a model of other kinds (dense frames)
/// takes the reference's loops, to the bit too.
#[test]
fn dynamics_kernels_equal_the_reference_to_the_bit() {
    if !avx2_or_skip("dynamics_kernels (AVX2 build)") {
        println!("dynamics_kernels: the portable unrolled build is still compared");
    }
    let model = Model::<f64>::ur10();
    let dense_model = model.with_dense_frames();
    let (abam, dense) = (AbaModel::new(&model), AbaModel::new(&dense_model));
    assert!(rbfst_kernels::chains::ur10::matches_aba(&abam) && rbfst_kernels::chains::ur10::matches_rnea(&model), "the UR10 takes the unrolled path");
    assert!(!rbfst_kernels::chains::ur10::matches_rnea(&dense_model));
    let (mut wa, mut wb) = (AbaWorkspace::new(), AbaWorkspace::new());
    let (mut ra, mut rb) = (Workspace::new(), Workspace::new());
    let bits = |v: &JointVec<f64>| v.map(canon);
    let a = angles(11, 6 * 3000);
    let v = values(5, 6 * 3000);
    for k in 0..3000 {
        let q = JointVec::from_fn(|i, _| a[6 * k + i]);
        let qd = JointVec::from_fn(|i, _| (v[6 * k + i] * 0.1).clamp(-5.0, 5.0) * if i % 2 == 0 { 1.0 } else { -1.0 });
        let tau = JointVec::from_fn(|i, _| qd[i] * 40.0 - 3.0 * i as f64);
        let sc = joint_sin_cos(&q);
        for m in [&abam, &dense] {
            let (x, y) = (<Tuned as Kernels<f64>>::aba_sin_cos(m, &mut wa, &sc, &qd, &tau), aba_sin_cos(m, &mut wb, &sc, &qd, &tau));
            assert_eq!(bits(&x), bits(&y), "ABA at state {k}: {x} vs {y}");
            let (x, y) = (portable::aba_sin_cos(m, &mut wa, &sc, &qd, &tau), aba_sin_cos(m, &mut wb, &sc, &qd, &tau));
            assert_eq!(bits(&x), bits(&y), "portable ABA at state {k}: {x} vs {y}");
        }
        for m in [&model, &dense_model] {
            let (x, y) = (<Tuned as Kernels<f64>>::rnea(m, &mut ra, &q, &qd, &tau), rnea(m, &mut rb, &q, &qd, &tau));
            assert_eq!(bits(&x), bits(&y), "RNEA at state {k}: {x} vs {y}");
            let (x, y) = (<Tuned as Kernels<f64>>::tool0_position(m, &mut ra, &q), tool0_position(m, &mut rb, &q));
            assert_eq!(x.map(canon), y.map(canon), "tool0 at state {k}: {x} vs {y}");
        }
    }
}

/// The unrolled chains in f32 (what the firmware runs) against the reference, to the bit.
#[test]
fn f32_unrolled_dynamics_equal_the_reference_to_the_bit() {
    let model = Model::<f64>::ur10().cast::<f32>();
    let abam = AbaModel::new(&model);
    let (mut wa, mut wb) = (AbaWorkspace::new(), AbaWorkspace::new());
    let (mut ra, mut rb) = (Workspace::new(), Workspace::new());
    let canon32 = |x: f32| {
        if x.is_nan() {
            u32::MAX
        } else if x == 0.0 {
            0
        } else {
            x.to_bits()
        }
    };
    for k in 0..2000 {
        let x = k as f64 * 0.37;
        let q = JointVec::from_fn(|i, _| ((x + i as f64).sin() * 6.0) as f32);
        let qd = JointVec::from_fn(|i, _| ((x * 1.3 + i as f64).cos() * 3.0) as f32);
        let qdd = JointVec::from_fn(|i, _| ((x * 0.7 - i as f64).sin() * 50.0) as f32);
        let (a, b) = (portable::rnea(&model, &mut ra, &q, &qd, &qdd), rnea(&model, &mut rb, &q, &qd, &qdd));
        assert_eq!(a.map(canon32), b.map(canon32), "RNEA at state {k}");
        let sc = joint_sin_cos(&q);
        let (a, b) = (portable::aba_sin_cos(&abam, &mut wa, &sc, &qd, &qdd), aba_sin_cos(&abam, &mut wb, &sc, &qd, &qdd));
        assert_eq!(a.map(canon32), b.map(canon32), "ABA at state {k}");
    }
}

/// The fast layer's square root is the reference's (correctly rounded either way).
#[test]
fn square_root_equals_the_reference_to_the_bit() {
    for i in 0..100_000u32 {
        let x = f32::from_bits(i.wrapping_mul(0x9e37_79b9) >> 1);
        assert_eq!(<Tuned as Kernels<f32>>::sqrt(x).to_bits(), x.sqrt_().to_bits(), "sqrt({x:e})");
        let y = x as f64 * 1.7;
        assert_eq!(<Tuned as Kernels<f64>>::sqrt(y).to_bits(), y.sqrt_().to_bits());
    }
}

/// Bound twin: the branch-free exp of the basis against the reference's libm `exp`, within
/// 4 eps relative over its whole range (the polynomial's fit error is below f64 and f32
/// rounding; the reduction and `2^k` add a few roundings), 0 where libm's result is subnormal.
#[test]
fn fast_exp_matches_libm() {
    let mut worst64: f64 = 0.0;
    let mut worst32: f32 = 0.0;
    for i in 0..200_000 {
        let x = -(i as f64) * 750.0 / 200_000.0;
        let (a, b) = (x.exp_nonpositive(), libm::exp(x));
        if b >= f64::MIN_POSITIVE {
            let rel = ((a - b) / b).abs();
            assert!(rel < 4.0 * f64::EPSILON, "exp({x}) = {a:e}, libm {b:e}");
            worst64 = worst64.max(rel);
        } else {
            assert!(a <= f64::MIN_POSITIVE);
        }
        let xf = (x as f32).max(-90.0);
        let (c, d) = (xf.exp_nonpositive(), libm::expf(xf));
        if d >= f32::MIN_POSITIVE {
            worst32 = worst32.max(((c - d) / d).abs());
        }
    }
    eprintln!("exp_nonpositive: worst relative error f64 {:.2} eps, f32 {:.2} eps", worst64 / f64::EPSILON, worst32 / f32::EPSILON);
    assert!(worst64 < 4.0 * f64::EPSILON, "f64 relative error {worst64:e}");
    assert!(worst32 < 4.0 * f32::EPSILON, "f32 relative error {worst32:e}");
    assert_eq!(f64::NAN.exp_nonpositive(), 0.0);
    assert_eq!(0.0f64.exp_nonpositive(), 1.0);
    assert_eq!(f64::NEG_INFINITY.exp_nonpositive(), 0.0);
    assert_eq!(f32::NAN.exp_nonpositive(), 0.0);
    assert_eq!(0.0f32.exp_nonpositive(), 1.0);
    assert_eq!(f32::NEG_INFINITY.exp_nonpositive(), 0.0);
    assert_eq!((3.5f64).exp_nonpositive(), 1.0);
    assert_eq!((3.5f32).exp_nonpositive(), 1.0);
    // Results that would be subnormal are +0.0 (bits 0), never a subnormal, on both sides of
    // ln(MIN_POSITIVE); from it on they are normal.
    for i in 0..20_000 {
        let x = -700.0 - i as f64 * 0.0025; // -700 .. -750
        let y = x.exp_nonpositive();
        assert!(y == 0.0 && y.to_bits() == 0 || y >= f64::MIN_POSITIVE * (1.0 - 4.0 * f64::EPSILON), "exp({x}) = {y:e}");
        assert_eq!(y == 0.0, x < -708.396_418_532_264_1, "exp({x}) = {y:e}");
        let xf = -85.0 - i as f32 * 0.0005; // -85 .. -95
        let yf = xf.exp_nonpositive();
        assert!(yf == 0.0 && yf.to_bits() == 0 || yf >= f32::MIN_POSITIVE * (1.0 - 4.0 * f32::EPSILON), "exp({xf}) = {yf:e}");
        assert_eq!(yf == 0.0, xf < -87.336_54, "exp({xf}) = {yf:e}");
    }
}

/// Bound twin of eq. (3): the subspace basis against the reference network on random centre
/// clouds (f32, what the firmware runs), Phi within 1e-6 relative (1e-30 absolute); a width
/// 10 times narrower than the rule scales the error by 100 (|s| = 1 / (2 b^2)): within 5e-5.
/// The rounding of the expanded exponent is relative to `|s| (||y||^2 + ||z_j||^2)` instead of
/// to the exponent itself, and the projection moves each centre by at most
/// `SUBSPACE_TOL_EPS eps max ||c_j||` (module docs of `subspace`).
#[test]
fn f32_basis_rounding_over_the_state_range() {
    const M: usize = 24;
    let mut rng = XorShift(0x5555_aaaa_1234_5678);
    for (narrow, bound) in [(1.0, 1e-6), (0.1, 5e-5)] {
        let mut worst = 0.0f64;
        for _ in 0..1000 {
            let mut u = |m: f64| (rng.next_u32() as f64 / u32::MAX as f64 * 2.0 - 1.0) * m;
            let spread = 0.05 + (u(1.0) + 1.0) * 1.5;
            let centre: [f64; RBF_INPUTS] = core::array::from_fn(|k| u(if k < NJ { core::f64::consts::TAU - spread } else { 2.2 }));
            let c: [[f32; RBF_INPUTS]; M] = core::array::from_fn(|_| core::array::from_fn(|k| (centre[k] + u(spread)) as f32));
            let mut b = 0.0;
            for i in 0..M {
                for j in i + 1..M {
                    b += (0..RBF_INPUTS).map(|k| (c[i][k] as f64 - c[j][k] as f64).powi(2)).sum::<f64>().sqrt();
                }
            }
            let b = (b / (M * (M - 1) / 2) as f64 * narrow) as f32;
            let net = SubspaceBasis::new(&RbfNetwork::<f32, M>::new(c, b).unwrap());
            let x: [f64; RBF_INPUTS] = core::array::from_fn(|k| (centre[k] + u(spread)) as f32 as f64);
            let bf = b as f64;
            let mut check = |x: &[f64; RBF_INPUTS]| {
                let (q, qd) = (JointVec::from_fn(|i, _| x[i] as f32), JointVec::from_fn(|i, _| x[NJ + i] as f32));
                let phi = net.activations(&q, &qd);
                for j in 0..M {
                    let d2: f64 = (0..RBF_INPUTS).map(|k| (x[k] - c[j][k] as f64).powi(2)).sum();
                    let want = (-d2 / (2.0 * bf * bf)).exp();
                    worst = worst.max((phi[j] as f64 - want).abs() / (want + 1e-30));
                }
            };
            check(&x);
            check(&core::array::from_fn(|k| c[3][k] as f64));
        }
        assert!(worst <= bound, "width x {narrow}: worst relative error of Phi {worst:e} > {bound:e}");
        eprintln!("width x {narrow}: worst relative error of the f32 basis {worst:e}");
    }
}

/// Centres in a 2-D affine subspace (as the k-means centres of a quintic are: x = [q0 + D p,
/// D p'] spans [D, 0] and [0, D] about [q0, 0]) give r = 2 in f64 and in f32 (the f32 cast's
/// rounding is below the tolerance); the projected centres (`centres()`) are within the
/// stated bound of the given ones, and the basis matches the direct formula on them. Centres
/// spanning all 12 directions keep r = 12 and the given centres to rounding.
#[test]
fn basis_in_the_centres_subspace() {
    use rbfst_controller::{Quintic, Trajectory};
    fn check<T: FastReal>(planar: bool) {
        const M: usize = 40;
        let traj = Quintic::<f64>::paper();
        let c: [[T; RBF_INPUTS]; M] = core::array::from_fn(|j| {
            let r = traj.sample(10.0 * j as f64 / (M - 1) as f64);
            core::array::from_fn(|k| {
                let x = if k < NJ { r.q[k] } else { r.qd[k - NJ] };
                // Off the plane: a different wiggle per coordinate.
                T::of_f64(if planar { x } else { x + 0.05 * ((j * (k + 1)) as f64 * 0.7).sin() })
            })
        });
        let width = T::of_f64(0.4);
        let reference = RbfNetwork::new(c, width).unwrap();
        let net = SubspaceBasis::new(&reference);
        assert_eq!(net.rank(), if planar { 2 } else { 12 }, "{}", core::any::type_name::<T>());
        let cs = net.centres();
        let eps = T::default_epsilon().to_f64();
        let scale = c.iter().map(|x| x.iter().map(|v| v.to_f64().powi(2)).sum::<f64>().sqrt()).fold(0.0, f64::max);
        let moved = cs.iter().zip(c.iter()).map(|(a, b)| (0..RBF_INPUTS).map(|k| (a[k].to_f64() - b[k].to_f64()).powi(2)).sum::<f64>().sqrt()).fold(0.0, f64::max);
        // The projection's bound plus the rounding of m + U z.
        assert!(moved <= (SUBSPACE_TOL_EPS + 8.0) * eps * scale, "centres moved by {moved:e}");
        let b = width.to_f64();
        for k in 0..60 {
            let r = traj.sample(k as f64 * 0.17);
            let q = JointVec::from_fn(|i, _| T::of_f64(r.q[i] + 0.02 * ((k + i) as f64).sin()));
            let qd = JointVec::from_fn(|i, _| T::of_f64(r.qd[i] + 0.05 * ((k * 3 + i) as f64).cos()));
            let phi = net.activations(&q, &qd);
            let phi_ref = reference.activations(&q, &qd);
            for j in 0..M {
                let d2: f64 = (0..RBF_INPUTS).map(|i| ((if i < NJ { q[i] } else { qd[i - NJ] }).to_f64() - cs[j][i].to_f64()).powi(2)).sum();
                let want = libm::exp(-d2 / (2.0 * b * b));
                // Rounding relative to the exponent's terms (module docs of rbf.rs).
                let tol = 64.0 * eps * (1.0 + d2 / (b * b)) * want + 1e-300;
                assert!((phi[j].to_f64() - want).abs() <= tol, "planar {planar}, node {j}: {:e} vs {want:e}", phi[j].to_f64());
                // And against the reference on the given centres: the projection's move adds
                // |d(d2)| <= 2 sqrt(d2) moved / (2 b^2) relative.
                let tol_ref = tol + 2.0 * (SUBSPACE_TOL_EPS + 8.0) * eps * scale * (d2.sqrt() + 1.0) / (b * b) * want + 64.0 * eps * want;
                assert!((phi[j].to_f64() - phi_ref[j].to_f64()).abs() <= tol_ref, "planar {planar}, node {j}: {:e} vs reference {:e}", phi[j].to_f64(), phi_ref[j].to_f64());
            }
        }
    }
    for planar in [true, false] {
        check::<f64>(planar);
        check::<f32>(planar);
    }
}

/// Bound twin of the norm: ||W||_F by the recurrence stays within 1e4 eps relative of the exact
/// norm (the reference's) of the stored W over a long run, with and without projections, f64 and f32; the reported norm
/// never exceeds W_max and neither does the exact one.
#[test]
fn weight_norm_recurrence_tracks_the_exact_norm() {
    use rbfst_controller::{Quintic, Trajectory};
    fn check<T: FastReal>(w_max: f64, gamma: f64) -> usize {
        let gains = Gains { w_max, gamma, ..Gains::default() };
        let mut c = SlidingModeController::<T, 13, Tuned>::new(ControllerKind::RbfStsmc, Model::<f64>::ur10().cast(), &gains, centres()).unwrap();
        let traj = Quintic::<f64>::paper();
        c.activate(T::zero(), &State { q: traj.sample(0.0).q.map(T::of_f64), qd: JointVec::zeros() });
        let mut projections = 0;
        let eps = T::default_epsilon().to_f64();
        for k in 0..6000 {
            let t = k as f64 * 1e-3;
            let r = traj.sample(t);
            let q = r.q + JointVec::from_fn(|i, _| 0.03 * (t * (1.0 + i as f64) + i as f64).sin());
            let qd = r.qd + JointVec::from_fn(|i, _| 0.2 * (t * (2.0 + i as f64)).cos());
            let cv = |v: JointVec<f64>| v.map(T::of_f64);
            let rr = rbfst_controller::Reference { q: cv(r.q), qd: cv(r.qd), qdd: cv(r.qdd) };
            // Every 500 steps a gap: the integration is skipped.
            let tt = if k % 500 == 499 { t + 1.0 } else { t };
            let out = c.step(T::of_f64(tt), &State { q: cv(q), qd: cv(qd) }, &rr);
            projections += (out.report.flags & flags::PROJECTED != 0) as usize;
            let exact = c.weights().norm().to_f64();
            let got = out.report.weight_norm.to_f64();
            assert!(exact <= w_max && got <= w_max, "step {k}: ||W|| {exact}, reported {got}, W_max {w_max}");
            assert!((got - exact).abs() <= 1e4 * eps * (exact + 1e-30), "step {k}: reported {got:e}, exact {exact:e}");
        }
        projections
    }
    assert_eq!(check::<f64>(200.0, 0.5), 0);
    assert_eq!(check::<f32>(200.0, 0.5), 0);
    assert!(check::<f64>(2.0, 400.0) > 100);
    assert!(check::<f32>(2.0, 400.0) > 100);
}

/// The whole step on the fast layer against the reference, f64, over a 6 s closed-loop-like
/// run: the same flags, and torques within 1e-12 relative (1e-12 N m absolute): the basis and
/// the norm differ by the bounds above, the rest to the bit.
#[test]
fn tuned_step_tracks_the_reference_step() {
    use rbfst_controller::{Quintic, Trajectory};
    let traj = Quintic::<f64>::paper();
    let c: [[f64; RBF_INPUTS]; 120] = core::array::from_fn(|j| {
        let r = traj.sample(j as f64 * 10.0 / 119.0);
        core::array::from_fn(|k| if k < 6 { r.q[k] } else { r.qd[k - 6] })
    });
    let net = RbfNetwork::new(c, 0.5).unwrap();
    let mut a = SlidingModeController::<f64, 120, Tuned>::new(ControllerKind::RbfStsmc, Model::ur10(), &Gains::default(), net.clone()).unwrap();
    let mut b = SlidingModeController::<f64, 120>::new(ControllerKind::RbfStsmc, Model::ur10(), &Gains::default(), net).unwrap();
    let st0 = State { q: traj.sample(0.0).q, qd: JointVec::zeros() };
    a.activate(0.0, &st0);
    b.activate(0.0, &st0);
    let mut worst = 0.0f64;
    for k in 0..6000 {
        let t = k as f64 * 1e-3;
        let r = traj.sample(t);
        let st = State { q: r.q + JointVec::from_fn(|i, _| 0.01 * (t * (1.0 + i as f64)).sin()), qd: r.qd };
        let (x, y) = (a.step(t, &st, &r), b.step(t, &st, &r));
        assert_eq!(x.report.flags, y.report.flags, "step {k}");
        for i in 0..NJ {
            let d = (x.tau[i] - y.tau[i]).abs();
            worst = worst.max(d / (y.tau[i].abs() + 1.0));
            assert!(d <= 1e-12 * (y.tau[i].abs() + 1.0), "step {k}, joint {i}: {} vs {}", x.tau[i], y.tau[i]);
        }
    }
    println!("tuned vs reference step: worst torque difference {worst:e} (relative to |tau| + 1 N m)");
}

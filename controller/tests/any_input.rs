//! Issue 6, point 5: the core's `step` under any input, for f32 and f64, every law, N = 8 and
//! N = 120, with the paper's W_max and with a small one that the projection must hold. Fixed
//! seed, thousands of cases. Sequences mix plausible states (so that v and W learn and the
//! projection acts) with arbitrary ones: NaN, ±inf, ±0, f64 and f32 subnormals, 1e300,
//! f64::MAX, values beside the range limits; the sample times advance by arbitrary steps:
//! zero, negative, subnormal, exactly dt_max, just above it, 1e300, inf, NaN.
//! Every step must give finite torques within the limits, keep ||W||_F <= W_max and
//! |v| <= v_clamp, flag and zero a bad state, and never panic.

use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
use rbfst_controller::controller::flags;
use rbfst_controller::trajectory::paper_q0;
use rbfst_controller::{ControllerKind, Gains, JointController, JointVec, Model, RbfNetwork, Real, Reference, SlidingModeController, State, NJ};

fn runner(cases: u32) -> TestRunner {
    TestRunner::new_with_rng(Config { cases, failure_persistence: None, ..Config::default() }, TestRng::from_seed(RngAlgorithm::ChaCha, &[6; 32]))
}

/// Values a broken sensor, a bad cast or a bug could produce.
fn wild() -> impl Strategy<Value = f64> {
    prop_oneof![
        3 => -8.0f64..8.0,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(0.0),
        1 => Just(-0.0),
        1 => Just(1e300),
        1 => Just(-1e300),
        1 => Just(f64::MAX),
        1 => Just(f64::MIN_POSITIVE / 8.0), // f64 subnormal
        1 => Just(5e-324),                  // smallest f64 subnormal
        1 => Just(-1e-40),                  // f32 subnormal
        1 => Just(1e39),                    // beyond f32: inf after the cast
        1 => Just(6.4832 + 1e-12),          // just outside the shoulder's range
        1 => Just(-3.3416),                 // exactly on the elbow's limit
    ]
}

fn dt() -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => Just(1e-3),
        2 => 0.0f64..0.05,
        1 => Just(0.0),
        1 => Just(-0.0),
        1 => Just(-1e-3),
        1 => Just(5e-324),
        1 => Just(0.02),
        1 => Just(0.020_000_1),
        1 => Just(1e300),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NAN),
    ]
}

/// One step's input: a plausible state and reference near the paper's pose (errors up to
/// ~0.3 rad, 1 rad/s), or arbitrary values in any of the six vectors.
#[derive(Clone, Debug)]
struct StepInput {
    q: [f64; NJ],
    qd: [f64; NJ],
    rq: [f64; NJ],
    rqd: [f64; NJ],
    rqdd: [f64; NJ],
    dt: f64,
}

fn plausible() -> impl Strategy<Value = StepInput> {
    let v = |r: f64| prop::array::uniform6(-r..r);
    (v(0.3), v(1.0), v(0.05), v(0.5), v(2.0), dt()).prop_map(|(e, qd, rq, rqd, rqdd, dt)| {
        let q0: [f64; NJ] = paper_q0::<f64>().into();
        StepInput { q: core::array::from_fn(|i| q0[i] + e[i]), qd, rq: core::array::from_fn(|i| q0[i] + rq[i]), rqd, rqdd, dt }
    })
}

fn arbitrary() -> impl Strategy<Value = StepInput> {
    let w = || prop::array::uniform6(wild());
    (w(), w(), w(), w(), w(), dt()).prop_map(|(q, qd, rq, rqd, rqdd, dt)| StepInput { q, qd, rq, rqd, rqdd, dt })
}

fn steps() -> impl Strategy<Value = Vec<StepInput>> {
    prop::collection::vec(prop_oneof![3 => plausible(), 2 => arbitrary()], 1..40)
}

fn centres<T: Real, const N: usize>() -> RbfNetwork<T, N> {
    let c = core::array::from_fn(|j| core::array::from_fn(|k| T::of_f64((((j * 7 + k * 3) % 11) as f64 - 5.0) * 0.2)));
    RbfNetwork::new(c, T::of_f64(1.5)).unwrap()
}

fn check<T: Real, const N: usize>(cases: u32, w_max: f64) {
    let gains = Gains { w_max, ..Gains::default() };
    let model: Model<T> = Model::<f64>::ur10().cast();
    runner(cases)
        .run(&steps(), |seq| {
            for kind in ControllerKind::ALL {
                let mut c = SlidingModeController::<T, N>::new(kind, model, &gains, centres()).unwrap();
                c.activate(T::zero(), &State { q: paper_q0(), qd: JointVec::zeros() });
                let mut t = T::zero();
                for s in &seq {
                    t += T::of_f64(s.dt);
                    let cv = |a: &[f64; NJ]| JointVec::<T>::from(a.map(T::of_f64));
                    let st = State { q: cv(&s.q), qd: cv(&s.qd) };
                    let r = Reference { q: cv(&s.rq), qd: cv(&s.rqd), qdd: cv(&s.rqdd) };
                    let out = c.step(t, &st, &r);
                    for i in 0..NJ {
                        let x = out.tau[i];
                        prop_assert!(x.finite() && x.abs() <= T::of_f64(gains.torque_limits_nm[i]), "{kind:?}: tau[{i}] = {x:?}");
                    }
                    let wn = c.weights().norm();
                    prop_assert!(wn.finite() && wn <= T::of_f64(w_max), "{kind:?}: ||W||_F = {wn:?} > {w_max}");
                    prop_assert!(out.report.weight_norm.finite() && out.report.weight_norm <= T::of_f64(w_max), "{kind:?}: reported ||W||_F = {:?}", out.report.weight_norm);
                    prop_assert!(c.v().iter().all(|v| v.finite() && v.abs() <= T::of_f64(gains.v_clamp)), "{kind:?}: v = {:?}", c.v());
                    let state_nonfinite = st.q.iter().chain(st.qd.iter()).any(|x| !x.finite());
                    let out_of_range = !state_nonfinite && (0..NJ).any(|i| st.q[i].abs() > T::of_f64(gains.q_max_rad[i]) || st.qd[i].abs() > T::of_f64(gains.qd_max_rad_s[i]));
                    let f = out.report.flags;
                    if state_nonfinite {
                        prop_assert!(f & flags::FAULT_NONFINITE_STATE != 0 && f & flags::SAFE_TORQUE != 0, "{kind:?}: non-finite state not flagged: {f:#x}");
                    }
                    if out_of_range {
                        prop_assert!(f & flags::FAULT_OUT_OF_RANGE != 0 && f & flags::SAFE_TORQUE != 0, "{kind:?}: out-of-range state not flagged: {f:#x}");
                    }
                    if f & flags::SAFE_TORQUE != 0 {
                        prop_assert!(out.tau.iter().all(|x| *x == T::zero()), "{kind:?}: the safe torque is 0");
                    }
                }
            }
            Ok(())
        })
        .unwrap();
}

#[test]
fn any_input_f64_small_network() {
    check::<f64, 8>(4000, 200.0);
}

#[test]
fn any_input_f64_small_network_tight_projection() {
    check::<f64, 8>(2000, 0.05);
}

#[test]
fn any_input_f64_paper_network() {
    check::<f64, 120>(1000, 200.0);
    check::<f64, 120>(1000, 0.05);
}

#[test]
fn any_input_f32_small_network() {
    check::<f32, 8>(4000, 200.0);
}

#[test]
fn any_input_f32_small_network_tight_projection() {
    check::<f32, 8>(2000, 0.05);
}

#[test]
fn any_input_f32_paper_network() {
    check::<f32, 120>(1000, 200.0);
    check::<f32, 120>(1000, 0.05);
}

/// The tight projection is exercised: plausible steps drive ||W||_F onto W_max = 0.05.
#[test]
fn the_projection_binds_in_these_runs() {
    let gains = Gains { w_max: 0.05, ..Gains::default() };
    let mut c = SlidingModeController::<f64, 8>::new(ControllerKind::RbfStsmc, Model::ur10(), &gains, centres()).unwrap();
    let q0 = paper_q0::<f64>();
    c.activate(0.0, &State { q: q0, qd: JointVec::zeros() });
    let mut q = q0;
    q[1] += 0.3;
    let mut projected = 0;
    for k in 0..2000 {
        let out = c.step(k as f64 * 1e-3, &State { q, qd: JointVec::zeros() }, &Reference::at_rest(q0));
        projected += (out.report.flags & flags::PROJECTED != 0) as u32;
    }
    assert!(projected > 100, "projection active in {projected} of 2000 steps");
    assert!((c.weights().norm() - 0.05).abs() < 1e-12);
}

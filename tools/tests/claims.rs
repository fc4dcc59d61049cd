//! The paper's claims that must hold on this model (SPEC §4), asserted on the default
//! scenario (`SimConfig::paper`: the URDF nominal model with armature, the perturbed plant
//! with the paper's friction and a 0.5 N m disturbance, the paper's gains, delay 0).
//! These are acceptance criteria: do not loosen them.
//!
//! 1. ITAE sum: RBF-STSMC at least 86 % below SMC; SMC's at least 10x below RBF's.
//! 2. RBF-STSMC steady-state |e| (mean over the last 0.5 s) below 1e-3 rad on at least 5 of 6
//!    joints.
//! 3. Chattering (mean |tau_k - tau_(k-1)|) of RBF-STSMC at least 20x below SMC's **on every
//!    joint** (per joint, the stricter reading), and RBF-STSMC's peak torques strictly below
//!    the UR10 limits [330, 330, 150, 56, 56, 56] N m (the controller clamps its output at the
//!    limits, so "within" is checked as "never reached").
//! 4. ||W||_F <= W_max at every step of the RBF-STSMC trace, and RBF-STSMC's RMSE on the
//!    sinusoid below 0.003 rad on every joint.
//! 5. Disturbance sweep A = 0.1, 0.5, 2.0 N m: RBF-STSMC RMSE below 0.005 rad on every joint;
//!    W_max sweep 50, 100, 200, 400: the mean RMSE over the joints moves by less than 10 % of
//!    its value at W_max = 200 (max - min).
//!
//! Plus determinism: two simulations of the same configuration give bit-identical JSON.
//!
//! The ten simulations run once, on two threads (`std::thread::scope`), shared by all tests.

use rbfst_controller::{ControllerKind, NJ, TORQUE_LIMITS_NM};
use rbfst_scenario::metrics::TrackingReport;
use rbfst_scenario::scenario::DesiredTrajectory;
use rbfst_tools::sim::{simulate, SimConfig, SimResult};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, OnceLock};

/// The runs, by index.
const Q_RBFSTSMC: usize = 0;
const Q_SMC: usize = 1;
const Q_RBF: usize = 2;
const SINE_RBFSTSMC: usize = 3;
const A_0_1: usize = 4;
const A_2_0: usize = 5;
const W_50: usize = 6;
const W_100: usize = 7;
const W_400: usize = 8;
const Q_RBFSTSMC_AGAIN: usize = 9;

fn quintic(kind: ControllerKind) -> SimConfig {
    SimConfig::paper(kind, DesiredTrajectory::from_name("quintic").unwrap())
}

fn configs() -> Vec<(SimConfig, bool)> {
    let base = quintic(ControllerKind::RbfStsmc);
    let with_a = |a: f64| {
        let mut c = base.clone();
        c.plant.disturbance_amplitude_nm = a;
        c
    };
    let with_w = |w: f64| {
        let mut c = base.clone();
        c.gains.w_max = w;
        c
    };
    vec![
        (base.clone(), true),
        (quintic(ControllerKind::Smc), false),
        (quintic(ControllerKind::Rbf), false),
        (SimConfig::paper(ControllerKind::RbfStsmc, DesiredTrajectory::from_name("sine").unwrap()), false),
        (with_a(0.1), false),
        (with_a(2.0), false),
        (with_w(50.0), false),
        (with_w(100.0), false),
        (with_w(400.0), false),
        (base, true),
    ]
}

/// Runs every configuration once, on two threads; every test reads the same results.
fn results() -> &'static [SimResult] {
    static R: OnceLock<Vec<SimResult>> = OnceLock::new();
    R.get_or_init(|| {
        let cfgs = configs();
        let next = AtomicUsize::new(0);
        let slots: Vec<Mutex<Option<SimResult>>> = cfgs.iter().map(|_| Mutex::new(None)).collect();
        std::thread::scope(|s| {
            for _ in 0..2 {
                s.spawn(|| loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some((cfg, record)) = cfgs.get(i) else { break };
                    let r = simulate(cfg, *record).unwrap_or_else(|e| panic!("run {i}: {e}"));
                    *slots[i].lock().unwrap() = Some(r);
                });
            }
        });
        let out: Vec<SimResult> = slots.into_iter().map(|m| m.into_inner().unwrap().expect("run finished")).collect();
        for (i, r) in out.iter().enumerate() {
            assert_eq!(r.plant_failures, 0, "run {i}: the plant's integration failed");
        }
        out
    })
}

fn report(i: usize) -> &'static TrackingReport {
    &results()[i].report
}

fn sum(v: &[f64; NJ]) -> f64 {
    v.iter().sum()
}

fn mean(v: &[f64; NJ]) -> f64 {
    sum(v) / NJ as f64
}

/// The sweeps' default points are the default scenario itself.
#[test]
fn default_scenario_is_the_sweeps_midpoint() {
    let c = quintic(ControllerKind::RbfStsmc);
    assert_eq!(c.plant.disturbance_amplitude_nm, 0.5);
    assert_eq!(c.gains.w_max, 200.0);
    assert_eq!(c.delay_samples, 0);
}

#[test]
fn claim1_itae_sum_rbf_stsmc_86_percent_below_smc_and_smc_far_below_rbf() {
    let (a, b, c) = (sum(&report(Q_RBFSTSMC).joints.itae), sum(&report(Q_SMC).joints.itae), sum(&report(Q_RBF).joints.itae));
    let reduction = 1.0 - a / b;
    eprintln!("ITAE sums [rad s^2]: RBF-STSMC {a:.4e}, SMC {b:.4e}, RBF {c:.4e}; reduction {:.2} %, RBF/SMC {:.1}x", 100.0 * reduction, c / b);
    assert!(reduction >= 0.86, "ITAE sum of RBF-STSMC only {:.2} % below SMC's (need >= 86 %)", 100.0 * reduction);
    assert!(c / b >= 10.0, "SMC's ITAE sum only {:.2}x below RBF's (need >= 10x)", c / b);
    // The paper scale is the same numbers without dt (1 ms): the ordering must agree.
    let ps = |i: usize| sum(&report(i).joints.itae_paper_scale);
    assert!((ps(Q_RBFSTSMC) / a - 1000.0).abs() < 1e-6 * 1000.0);
    assert!(ps(Q_RBFSTSMC) < ps(Q_SMC) && ps(Q_SMC) < ps(Q_RBF));
}

#[test]
fn claim2_rbf_stsmc_steady_state_error_below_1e_3_on_5_of_6_joints() {
    let ss = &report(Q_RBFSTSMC).joints.ss_abs_error;
    let n = ss.iter().filter(|&&e| e < 1e-3).count();
    eprintln!("RBF-STSMC ss|e| [rad]: {ss:?}");
    assert!(n >= 5, "only {n} of 6 joints below 1e-3 rad: {ss:?}");
}

#[test]
fn claim3_chattering_20x_below_smc_on_every_joint_and_peaks_within_limits() {
    let (rs, smc) = (report(Q_RBFSTSMC), report(Q_SMC));
    for j in 0..NJ {
        let ratio = smc.joints.chattering[j] / rs.joints.chattering[j];
        eprintln!("J{}: chattering SMC {:.4e} / RBF-STSMC {:.4e} N m = {ratio:.1}x", j + 1, smc.joints.chattering[j], rs.joints.chattering[j]);
        assert!(ratio >= 20.0, "J{}: RBF-STSMC's chattering only {ratio:.1}x below SMC's (need >= 20x)", j + 1);
    }
    for j in 0..NJ {
        let peak = rs.joints.peak_torque[j];
        assert!(peak < TORQUE_LIMITS_NM[j], "J{}: RBF-STSMC peak |tau| {peak} N m reaches the limit {} N m", j + 1, TORQUE_LIMITS_NM[j]);
    }
    assert_eq!(TORQUE_LIMITS_NM, [330.0, 330.0, 150.0, 56.0, 56.0, 56.0]);
}

#[test]
fn claim4_weight_norm_bounded_at_every_step_and_sine_rmse_below_0_003() {
    let r = &results()[Q_RBFSTSMC];
    let w_max = quintic(ControllerKind::RbfStsmc).gains.w_max;
    let tr = r.trace.as_ref().expect("trace recorded");
    assert_eq!(tr.weight_norm.len(), tr.t.len());
    assert!(tr.weight_norm.len() > 10_000, "the trace covers every step");
    for (k, &w) in tr.weight_norm.iter().enumerate() {
        assert!(w.is_finite() && w <= w_max, "step {k} (t = {} s): ||W||_F = {w} > W_max = {w_max}", tr.t[k]);
    }
    let wmax_trace = tr.weight_norm.iter().cloned().fold(0.0, f64::max);
    assert_eq!(wmax_trace, r.report.weight_norm_max, "the report's max is the trace's");
    // The sweeps' runs too, each against its own W_max.
    for (i, w) in [(W_50, 50.0), (W_100, 100.0), (W_400, 400.0)] {
        assert!(report(i).weight_norm_max <= w, "W_max {w}: max ||W||_F {}", report(i).weight_norm_max);
    }
    let rmse = &report(SINE_RBFSTSMC).joints.rmse;
    eprintln!("max ||W||_F {wmax_trace:.4e}; sine RMSE [rad] {rmse:?}");
    for j in 0..NJ {
        assert!(rmse[j] < 0.003, "sinusoid: J{} RMSE {} rad (need < 0.003)", j + 1, rmse[j]);
    }
}

#[test]
fn claim5_disturbance_sweep_rmse_below_0_005_and_w_max_barely_moves_it() {
    for (i, a) in [(A_0_1, 0.1), (Q_RBFSTSMC, 0.5), (A_2_0, 2.0)] {
        let rmse = &report(i).joints.rmse;
        eprintln!("A = {a} N m: RMSE [rad] {rmse:?}");
        for j in 0..NJ {
            assert!(rmse[j] < 0.005, "A = {a} N m: J{} RMSE {} rad (need < 0.005)", j + 1, rmse[j]);
        }
    }
    let means: Vec<(f64, f64)> = [(W_50, 50.0), (W_100, 100.0), (Q_RBFSTSMC, 200.0), (W_400, 400.0)].iter().map(|&(i, w)| (w, mean(&report(i).joints.rmse))).collect();
    let base = means[2].1;
    let hi = means.iter().map(|m| m.1).fold(f64::NEG_INFINITY, f64::max);
    let lo = means.iter().map(|m| m.1).fold(f64::INFINITY, f64::min);
    eprintln!("mean RMSE against W_max: {means:?}");
    assert!(hi - lo < 0.1 * base, "W_max 50..400 moves the mean RMSE by {:.2} % of its value at 200 (need < 10 %)", 100.0 * (hi - lo) / base);
}

#[test]
fn determinism_same_config_gives_bit_identical_json() {
    let (a, b) = (&results()[Q_RBFSTSMC], &results()[Q_RBFSTSMC_AGAIN]);
    let ja = serde_json::to_string_pretty(&a.report).unwrap();
    let jb = serde_json::to_string_pretty(&b.report).unwrap();
    assert_eq!(ja, jb, "two runs of the same configuration differ");
    // And every sample of the traces, bit for bit.
    let (ta, tb) = (a.trace.as_ref().unwrap(), b.trace.as_ref().unwrap());
    assert_eq!(ta.t.len(), tb.t.len());
    let bits = |v: &[[f64; NJ]]| v.iter().flat_map(|x| x.iter().map(|y| y.to_bits())).collect::<Vec<u64>>();
    assert!(bits(&ta.q) == bits(&tb.q), "q traces differ");
    assert!(bits(&ta.tau) == bits(&tb.tau), "torque traces differ");
    assert!(ta.weight_norm.iter().map(|w| w.to_bits()).eq(tb.weight_norm.iter().map(|w| w.to_bits())), "||W|| traces differ");
}

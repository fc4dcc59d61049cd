//! The f32 core (what runs on the Cortex-M4F) in the host closed loop, against the f64 core,
//! on the default scenario: paper's plant, quintic trajectory, 1 kHz, no delay.
//!
//! The f32 controller is wrapped in an adapter that implements `JointController<f64>`,
//! converting the state, the reference and the time to f32 and the torque back to f64 (what a
//! board does at its transport boundary). Centres and width: the host's k-means (f64), cast.
//!
//! Checked: (1) the f32 run tracks like the f64 run (per-joint RMSE, max |e|, steady-state
//! |e| and ITAE within the tolerances below); (2) in f32, SPEC §4 claim 1 (ITAE sum of
//! RBF-STSMC below SMC's by >= 86 %, SMC also in f32) and claim 2 (RBF-STSMC steady-state
//! error < 1e-3 rad on >= 5 of 6 joints).

use std::sync::OnceLock;

use rbfst_controller::controller::Report;
use rbfst_controller::rbf::RBF_INPUTS;
use rbfst_controller::{ControllerKind, Gains, JointController, JointVec, Model, RbfNetwork, Reference, SlidingModeController, State, Torque};
use rbfst_scenario::metrics::TrackingReport;
use rbfst_scenario::scenario::{rbf_centres, DesiredTrajectory, RBF_NODES};
use rbfst_tools::sim::{simulate_with, SimConfig};

/// Runs an f32 controller in the f64 host loop.
struct F32Loop(SlidingModeController<f32, RBF_NODES>);

fn to32(v: &JointVec<f64>) -> JointVec<f32> {
    v.map(|x| x as f32)
}
fn to64(v: &JointVec<f32>) -> JointVec<f64> {
    v.map(|x| x as f64)
}
fn widen(o: &Torque<f32>) -> Torque<f64> {
    let r = &o.report;
    Torque { tau: to64(&o.tau), report: Report { s: to64(&r.s), e: to64(&r.e), weight_norm: r.weight_norm as f64, u: to64(&r.u), saturated_mask: r.saturated_mask, flags: r.flags } }
}

impl JointController<f64> for F32Loop {
    fn activate(&mut self, t: f64, s: &State<f64>) {
        self.0.activate(t as f32, &State { q: to32(&s.q), qd: to32(&s.qd) });
    }
    fn step(&mut self, t: f64, s: &State<f64>, r: &Reference<f64>) -> Torque<f64> {
        let o = self.0.step(t as f32, &State { q: to32(&s.q), qd: to32(&s.qd) }, &Reference { q: to32(&r.q), qd: to32(&r.qd), qdd: to32(&r.qdd) });
        widen(&o)
    }
    fn deactivate(&mut self) -> Torque<f64> {
        widen(&self.0.deactivate())
    }
}

struct Runs {
    stsmc64: TrackingReport,
    stsmc32: TrackingReport,
    smc64: TrackingReport,
    smc32: TrackingReport,
}

fn cfg(kind: ControllerKind) -> SimConfig {
    SimConfig::paper(kind, DesiredTrajectory::from_name("quintic").unwrap())
}

fn run(kind: ControllerKind, f32_core: bool, centres: &[[f64; RBF_INPUTS]; RBF_NODES], width: f64) -> TrackingReport {
    let c = cfg(kind);
    let res = if f32_core {
        let rbf = RbfNetwork::new(centres.map(|r| r.map(|x| x as f32)), width as f32).unwrap();
        let mut ctrl = F32Loop(SlidingModeController::new(kind, Model::<f64>::ur10().cast::<f32>(), &Gains::default(), rbf).unwrap());
        simulate_with(&c, &mut ctrl, false)
    } else {
        let rbf = RbfNetwork::new(*centres, width).unwrap();
        let mut ctrl = SlidingModeController::<f64, RBF_NODES>::new(kind, Model::ur10(), &Gains::default(), rbf).unwrap();
        simulate_with(&c, &mut ctrl, false)
    };
    assert_eq!(res.plant_failures, 0, "{} f32={f32_core}: plant integration failed", kind.name());
    res.report
}

fn runs() -> &'static Runs {
    static R: OnceLock<Runs> = OnceLock::new();
    R.get_or_init(|| {
        let c = cfg(ControllerKind::RbfStsmc);
        let (centres, width) = rbf_centres(&c.trajectory, RBF_NODES, c.period_ns as f64 / 1e9).unwrap();
        let centres: [[f64; RBF_INPUTS]; RBF_NODES] = centres.try_into().unwrap();
        let (cr, w) = (&centres, width);
        // Two at a time: the machines this runs on have two cores.
        let (stsmc64, stsmc32) = std::thread::scope(|s| {
            let a = s.spawn(move || run(ControllerKind::RbfStsmc, false, cr, w));
            let b = run(ControllerKind::RbfStsmc, true, cr, w);
            (a.join().unwrap(), b)
        });
        let (smc64, smc32) = std::thread::scope(|s| {
            let a = s.spawn(move || run(ControllerKind::Smc, false, cr, w));
            let b = run(ControllerKind::Smc, true, cr, w);
            (a.join().unwrap(), b)
        });
        let r = Runs { stsmc64, stsmc32, smc64, smc32 };
        for (name, x) in [("rbf-stsmc f64", &r.stsmc64), ("rbf-stsmc f32", &r.stsmc32), ("smc f64", &r.smc64), ("smc f32", &r.smc32)] {
            let j = &x.joints;
            eprintln!(
                "{name:14} rmse {}\n{:14} ss   {}\n{:14} itae {} (sum {:.4e})\n{:14} chat {}",
                e6(&j.rmse),
                "",
                e6(&j.ss_abs_error),
                "",
                e6(&j.itae),
                j.itae.iter().sum::<f64>(),
                "",
                e6(&j.chattering)
            );
        }
        r
    })
}

/// `[1.234e-4, ...]`.
fn e6(v: &[f64; 6]) -> String {
    format!("[{}]", v.iter().map(|x| format!("{x:.3e}")).collect::<Vec<_>>().join(", "))
}

fn itae_sum(r: &TrackingReport) -> f64 {
    r.joints.itae.iter().sum()
}

/// Tolerance of an f32 metric against the f64 one: relative `rel` with an absolute floor
/// `abs` (rad or rad s^2), per joint.
fn close(name: &str, f32v: &[f64; 6], f64v: &[f64; 6], rel: f64, abs: f64) {
    for i in 0..6 {
        let (a, b) = (f32v[i], f64v[i]);
        assert!((a - b).abs() <= rel * b.abs() + abs, "{name}[{i}]: f32 {a:.6e} vs f64 {b:.6e} (|diff| {:.3e} > {rel} * |f64| + {abs:e})", (a - b).abs());
    }
}

#[test]
fn f32_core_tracks_like_the_f64_core() {
    let r = runs();
    let (a, b) = (&r.stsmc32.joints, &r.stsmc64.joints);
    // Tolerances, per joint, |f32 - f64| <= rel |f64| + abs. The floor abs = 1e-7 rad is about
    // one f32 ulp of q at |q| ~ 1 rad (the resolution of the f32 state itself); the relative
    // parts are about 3x what the runs show (rmse, max |e|: 0.1 %; steady state and ITAE of
    // the errors near the f32 resolution: up to 1.5 % plus the floor). Measured on the
    // default scenario: ITAE sum f64 1.2646e-3, f32 1.2634e-3 rad s^2.
    close("rmse", &a.rmse, &b.rmse, 0.01, 1e-7);
    close("max_abs_error", &a.max_abs_error, &b.max_abs_error, 0.01, 1e-7);
    close("ss_abs_error", &a.ss_abs_error, &b.ss_abs_error, 0.05, 1e-7);
    close("itae", &a.itae, &b.itae, 0.05, 2e-7);
    // Same for the SMC baseline in f32 vs f64.
    let (a, b) = (&r.smc32.joints, &r.smc64.joints);
    close("smc rmse", &a.rmse, &b.rmse, 0.01, 1e-7);
    close("smc ss_abs_error", &a.ss_abs_error, &b.ss_abs_error, 0.05, 1e-7);
    close("smc itae", &a.itae, &b.itae, 0.05, 2e-7);
    // ||W||_F stays within W_max in f32 too (claim 4's invariant).
    assert!(r.stsmc32.weight_norm_max <= 200.0, "||W||_F = {} > W_max", r.stsmc32.weight_norm_max);
}

#[test]
fn f32_core_meets_claim_1_itae_reduction_vs_smc() {
    let r = runs();
    let red32 = 1.0 - itae_sum(&r.stsmc32) / itae_sum(&r.smc32);
    let red64 = 1.0 - itae_sum(&r.stsmc64) / itae_sum(&r.smc64);
    eprintln!("ITAE reduction vs SMC: f32 {:.2} %, f64 {:.2} %", 100.0 * red32, 100.0 * red64);
    assert!(red32 >= 0.86, "f32: ITAE sum RBF-STSMC {:.4e} vs SMC {:.4e}: reduction {:.2} % < 86 % (f64: {:.2} %)", itae_sum(&r.stsmc32), itae_sum(&r.smc32), 100.0 * red32, 100.0 * red64);
}

#[test]
fn f32_core_meets_claim_2_steady_state_error() {
    let r = runs();
    let ss = &r.stsmc32.joints.ss_abs_error;
    let ok = ss.iter().filter(|&&e| e < 1e-3).count();
    assert!(ok >= 5, "f32: steady-state |e| below 1e-3 rad on {ok} of 6 joints: {} (f64: {})", e6(ss), e6(&r.stsmc64.joints.ss_abs_error));
}

/// `rbfst sim --core f32` is the firmware's core in the host loop: its report is that of
/// `simulate_with(F32Core(f32_controller))` to the bit (what `plant --serial` in lockstep with
/// the firmware equals), not the f64 core's; another law is refused, naming the flag.
#[test]
fn sim_core_f32_is_the_firmwares_core() {
    let dir = std::env::temp_dir().join(format!("rbfst-sim-core-f32-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let run = |core: &str| {
        let json = dir.join(format!("{core}.json"));
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_rbfst")).args(["sim", "--core", core, "--json"]).arg(&json).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_str::<TrackingReport>(&std::fs::read_to_string(&json).unwrap()).unwrap()
    };
    let cfg = SimConfig::paper(ControllerKind::RbfStsmc, DesiredTrajectory::from_name("quintic").unwrap());
    let mut ctrl = rbfst_tools::sim::F32Core(rbfst_tools::sim::f32_controller(&cfg).unwrap());
    let lib = simulate_with(&cfg, &mut ctrl, false).report;
    let (f32_run, f64_run) = (run("f32"), run("f64"));
    assert_eq!(f32_run, lib);
    assert_ne!(f32_run.joints.rmse, f64_run.joints.rmse, "--core f32 must not be the f64 core");
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_rbfst")).args(["sim", "--core", "f32", "--controller", "smc"]).output().unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--core f32: only with --controller rbf-stsmc"));
    let _ = std::fs::remove_dir_all(&dir);
}

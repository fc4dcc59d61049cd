//! The default plant integrator (RK3, one step per 1 ms period) against the reference (RK4,
//! 4 steps per ms) on the default scenario and the sinusoid (RBF-STSMC, SPEC §4 metrics),
//! with the tolerances stated in docs/integration.md:
//!
//! - within 1 % of the reference: per-joint RMSE, max |e|, peak torque, max |s|; the ITAE sum;
//!   max ||W||_F; max end-effector error;
//! - per-joint ITAE, steady-state |e| and chattering: within 1 %, except on the joints at the
//!   sliding-mode noise floor (the reference's time-weighted mean |e|, ITAE / (T^2/2), below
//!   1e-6 rad: joints 1-3, whose errors after the first second are ~1e-8 rad), where the
//!   tolerance is 10 % (ITAE), 30 % (steady-state |e|) and 5 % (chattering). There the
//!   reference is chaotic: changing the disturbance amplitude by 1e-12 (relative) moves its own
//!   ITAE by up to ~6 %, its steady-state error by up to ~17 % and its chattering by up to ~2 %
//!   (measured, docs/integration.md; the run below prints that floor beside each difference).
//!   No integrator can be asked to agree better than the reference agrees with itself.
//!
//! The final |e| (a single sample) is not compared: its floor is of the order of the value.

use rbfst_controller::{ControllerKind, Trajectory, NJ};
use rbfst_plant::Integrator;
use rbfst_scenario::metrics::TrackingReport;
use rbfst_scenario::scenario::{build_controller, DesiredTrajectory};
use rbfst_tools::sim::{simulate_with, SimConfig};

struct Runs {
    name: &'static str,
    candidate: TrackingReport,
    reference: TrackingReport,
    perturbed: Vec<TrackingReport>,
}

fn runs(trajectory: &'static str) -> Runs {
    let base = SimConfig::paper(ControllerKind::RbfStsmc, DesiredTrajectory::from_name(trajectory).unwrap());
    assert_eq!(base.plant.integrator, Integrator::Rk3, "RK3 is the default");
    assert_eq!(base.plant.substeps, 1);
    assert_eq!(base.trajectory.duration(), 10.0, "weighted_mean_error assumes T = 10 s");
    let mut reference = base.clone();
    reference.plant = reference.plant.with_integrator(Integrator::Rk4);
    assert_eq!(reference.plant.substeps, 4);
    let perturb = |eps: f64| {
        let mut c = reference.clone();
        c.plant.disturbance_amplitude_nm *= 1.0 + eps;
        c
    };
    let cfgs = [base.clone(), reference.clone(), perturb(1e-12)];
    // The RBF centres (k-means) once; every run starts from a copy of the same controller.
    let ctrl = build_controller(base.kind, &base.model, &base.gains, &base.trajectory, base.period_ns as f64 / 1e9).unwrap();
    let mut out: Vec<TrackingReport> = std::thread::scope(|s| {
        let handles: Vec<_> = cfgs.iter().map(|c| s.spawn(|| simulate_with(c, &mut ctrl.clone(), false))).collect();
        handles
            .into_iter()
            .map(|h| {
                let r = h.join().unwrap();
                assert_eq!(r.plant_failures, 0);
                r.report
            })
            .collect()
    });
    let perturbed = out.split_off(2);
    let reference = out.pop().unwrap();
    let candidate = out.pop().unwrap();
    Runs { name: trajectory, candidate, reference, perturbed }
}

/// Below this time-weighted mean |e| of the reference, ITAE / (T^2 / 2) (rad), a joint is at
/// the sliding-mode noise floor.
const NOISE_FLOOR_RAD: f64 = 1e-6;

/// The reference's time-weighted mean |e| per joint, rad (T = 10 s).
fn weighted_mean_error(m: &TrackingReport) -> [f64; NJ] {
    m.joints.itae.map(|x| x / 50.0)
}

/// Asserts |candidate - reference| <= 1 % |reference| per entry, or `noise_floor_tol`
/// |reference| on the joints at the noise floor (`None`: 1 % everywhere). Prints each relative
/// difference beside the reference's own change under the 1e-12 perturbation.
fn check(r: &Runs, what: &str, get: impl Fn(&TrackingReport) -> [f64; NJ], noise_floor_tol: Option<f64>, failures: &mut Vec<String>) {
    let (c, x) = (get(&r.candidate), get(&r.reference));
    let mut line = format!("{:8} {what:18}", r.name);
    for i in 0..NJ {
        let floor = r.perturbed.iter().map(|p| (get(p)[i] - x[i]).abs()).fold(0.0, f64::max);
        let rel = match noise_floor_tol {
            Some(t) if weighted_mean_error(&r.reference)[i] < NOISE_FLOOR_RAD => t,
            _ => 0.01,
        };
        let tol = rel * x[i].abs();
        let d = (c[i] - x[i]).abs();
        line += &format!(" {:+.1e}(floor {:.0e})", (c[i] - x[i]) / x[i], floor / x[i].abs());
        if d > tol {
            failures.push(format!("{} {what}[{i}]: RK3 {:e}, RK4x4 {:e}, |diff| {d:e} > tolerance {tol:e}", r.name, c[i], x[i]));
        }
    }
    eprintln!("{line}");
}

fn check_scalar(r: &Runs, what: &str, get: impl Fn(&TrackingReport) -> f64, failures: &mut Vec<String>) {
    let (c, x) = (get(&r.candidate), get(&r.reference));
    eprintln!("{:8} {what:18} {:+.1e}", r.name, (c - x) / x);
    if (c - x).abs() > 0.01 * x.abs() {
        failures.push(format!("{} {what}: RK3 {c:e}, RK4x4 {x:e}: more than 1 % apart", r.name));
    }
}

fn compare(trajectory: &'static str) {
    let r = runs(trajectory);
    let mut failures = Vec::new();
    check(&r, "rmse", |m| m.joints.rmse, None, &mut failures);
    check(&r, "max_abs_error", |m| m.joints.max_abs_error, None, &mut failures);
    check(&r, "peak_torque", |m| m.joints.peak_torque, None, &mut failures);
    check(&r, "chattering", |m| m.joints.chattering, Some(0.05), &mut failures);
    check(&r, "max_abs_s", |m| m.joints.max_abs_s, None, &mut failures);
    check(&r, "itae", |m| m.joints.itae, Some(0.10), &mut failures);
    check(&r, "ss_abs_error", |m| m.joints.ss_abs_error, Some(0.30), &mut failures);
    // The relaxed tolerance is for joints 1-3 only: joints 4-6 carry the ITAE sum.
    let at_floor = weighted_mean_error(&r.reference).map(|e| e < NOISE_FLOOR_RAD);
    assert_eq!(at_floor, [true, true, true, false, false, false], "{}: reference ITAE {:?}", r.name, r.reference.joints.itae);
    check_scalar(&r, "itae sum", |m| m.joints.itae.iter().sum(), &mut failures);
    check_scalar(&r, "weight_norm_max", |m| m.weight_norm_max, &mut failures);
    check_scalar(&r, "ee_max_error_m", |m| m.ee_max_error_m, &mut failures);
    assert!(failures.is_empty(), "RK3 x1 vs RK4 x4:\n{}", failures.join("\n"));
}

#[test]
fn rk3_matches_rk4_reference_on_the_default_scenario() {
    compare("quintic");
}

#[test]
fn rk3_matches_rk4_reference_on_the_sinusoid() {
    compare("sine");
}

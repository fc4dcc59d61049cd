//! Issue 18 item 4: RBF-STSMC on every shipped arm, SPEC §3's quintic and sinusoid, the UR10's
//! gains (they carry over: the robust terms act through M0), the plant the arm perturbed by
//! SPEC §1's rules. Per arm: steady state < 1e-3 rad on at least 5 of 6 joints, peak torques
//! within the arm's limits, sinusoid RMSE < 3e-3 rad; and both trajectories within the arm's
//! position and speed limits, so neither needs scaling. `-- --nocapture` prints the tables of
//! docs/robots.md.

use rbfst_controller::{ControllerKind, Trajectory, NJ};
use rbfst_scenario::metrics::TrackingReport;
use rbfst_scenario::scenario::DesiredTrajectory;
use rbfst_tools::sim::{simulate, SimConfig};
use rbfst_urdf::{Robot, ROBOT_NAMES};

const SS_BOUND_RAD: f64 = 1e-3;
const SINE_RMSE_BOUND_RAD: f64 = 3e-3;

fn run(robot: &Robot, trajectory: &str) -> TrackingReport {
    let cfg = SimConfig::for_robot(ControllerKind::RbfStsmc, DesiredTrajectory::from_name(trajectory).unwrap(), robot);
    let res = simulate(&cfg, false).unwrap();
    assert_eq!(res.plant_failures, 0, "{} {trajectory}", robot.name);
    res.report
}

/// The desired trajectory stays inside the arm's position range and below its speed limits
/// (sampled every ms): the largest |qd_d| / limit over the joints.
fn speed_share_within_limits(robot: &Robot, trajectory: &str) -> f64 {
    let traj = DesiredTrajectory::from_name(trajectory).unwrap();
    let mut share: f64 = 0.0;
    for k in 0..=(traj.duration() * 1e3).round() as u64 {
        let r = traj.sample(k as f64 * 1e-3);
        for j in 0..NJ {
            let [lo, hi] = robot.limits.position_rad[j];
            assert!(r.q[j] > lo && r.q[j] < hi, "{} {trajectory}: J{} q_d = {} outside [{lo}, {hi}]", robot.name, j + 1, r.q[j]);
            share = share.max(r.qd[j].abs() / robot.limits.velocity_rad_s[j]);
        }
    }
    assert!(share < 1.0, "{} {trajectory}: |qd_d| reaches {share:.2} of a speed limit", robot.name);
    share
}

fn row(name: &str, cells: impl Iterator<Item = String>) -> String {
    format!("| {name} | {} |\n", cells.collect::<Vec<_>>().join(" | "))
}

fn table(robot: &Robot, quintic: &TrackingReport, sine: &TrackingReport, speed_share: f64) -> String {
    let lim = &robot.limits.torque_nm;
    let share = |r: &TrackingReport| -> [f64; NJ] { core::array::from_fn(|j| r.joints.peak_torque[j] / lim[j]) };
    let mut s = format!("#### {} ({})\n\n| | J1 | J2 | J3 | J4 | J5 | J6 |\n|---|---|---|---|---|---|---|\n", robot.name, robot.source);
    for (name, v) in [
        ("quintic: steady-state abs(e), rad", quintic.joints.ss_abs_error),
        ("quintic: RMSE, rad", quintic.joints.rmse),
        ("quintic: peak abs(tau) / limit", share(quintic)),
        ("sine: RMSE, rad", sine.joints.rmse),
        ("sine: steady-state abs(e), rad", sine.joints.ss_abs_error),
        ("sine: peak abs(tau) / limit", share(sine)),
    ] {
        s.push_str(&row(name, v.iter().map(|x| format!("{x:.2e}"))));
    }
    s.push_str(&row("torque limit, N m", lim.iter().map(|x| format!("{x}"))));
    s.push_str(&format!("\nLargest desired joint speed: {:.0} % of the arm's limit.\n", 100.0 * speed_share));
    s
}

#[test]
fn rbf_stsmc_tracks_both_trajectories_on_every_shipped_arm() {
    let mut tables = String::new();
    for name in ROBOT_NAMES {
        let robot = Robot::from_name(name).unwrap();
        let speed_share = speed_share_within_limits(&robot, "quintic").max(speed_share_within_limits(&robot, "sine"));
        let quintic = run(&robot, "quintic");
        let sine = run(&robot, "sine");
        let settled = quintic.joints.ss_abs_error.iter().filter(|&&e| e < SS_BOUND_RAD).count();
        assert!(settled >= 5, "{name}: quintic steady state below {SS_BOUND_RAD} rad on {settled} of 6 joints: {:?}", quintic.joints.ss_abs_error);
        for (traj, r) in [("quintic", &quintic), ("sine", &sine)] {
            for j in 0..NJ {
                let (peak, limit) = (r.joints.peak_torque[j], robot.limits.torque_nm[j]);
                assert!(peak.is_finite() && peak < limit, "{name} {traj}: J{} peak |tau| {peak} N m reaches the limit {limit} N m", j + 1);
            }
        }
        for j in 0..NJ {
            let e = sine.joints.rmse[j];
            assert!(e.is_finite() && e < SINE_RMSE_BOUND_RAD, "{name}: sinusoid RMSE of J{} is {e} rad (bound {SINE_RMSE_BOUND_RAD})", j + 1);
        }
        tables.push_str(&table(&robot, &quintic, &sine, speed_share));
        tables.push('\n');
    }
    println!("{tables}");
}

/// The UR10 from the registry is the compiled-in scenario to the bit: the core's model, the
/// default gains and plant (`ur10_data::UR10`, SPEC §1's limits) give the same report.
#[test]
fn the_ur10_arm_is_the_compiled_in_scenario() {
    let traj = DesiredTrajectory::from_name("quintic").unwrap();
    let ur10 = SimConfig::for_robot(ControllerKind::RbfStsmc, traj, &Robot::from_name("ur10").unwrap());
    let compiled = SimConfig { model: rbfst_controller::Model::ur10(), gains: rbfst_controller::Gains::default(), plant: rbfst_plant::PlantConfig::default(), ..ur10.clone() };
    assert_eq!(ur10.model, compiled.model);
    assert_eq!(ur10.plant.torque_limits_nm, rbfst_controller::TORQUE_LIMITS_NM);
    let (a, b) = (simulate(&compiled, false).unwrap().report, simulate(&ur10, false).unwrap().report);
    assert_eq!(serde_json::to_string(&a).unwrap(), serde_json::to_string(&b).unwrap());
}

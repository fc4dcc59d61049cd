//! The plant's integrator: convergence order by step halving, and energy conservation of
//! the unactuated, frictionless arm.

use rbfst_controller::{dynamics, JointVec, Workspace};
use rbfst_plant::{Friction, Perturbation, Plant, PlantConfig};

fn q0() -> JointVec<f64> {
    JointVec::from([0.0, -std::f64::consts::FRAC_PI_2, 0.0, -std::f64::consts::FRAC_PI_2, 0.0, 0.0])
}

fn run(cfg: &PlantConfig, substeps: u32, horizon_s: f64, tau: JointVec<f64>) -> (JointVec<f64>, JointVec<f64>) {
    let mut p = Plant::new(cfg.clone(), q0());
    let dt = 1e-3;
    let n = (horizon_s / dt).round() as usize;
    for k in 0..n {
        let r = p.step_with(&tau, k as f64 * dt, dt, substeps);
        assert!(!r.diverged);
    }
    (p.q, p.qd)
}

/// Halving the RK4 step divides the error by about 2^4: the observed order is near 4,
/// with the paper's stiff friction and the disturbance on.
#[test]
fn rk4_converges_with_order_four() {
    let cfg = PlantConfig::default();
    // A torque that moves every joint: gravity compensation of the nominal model plus a bias.
    let nominal = rbfst_controller::Model::ur10();
    let mut ws = Workspace::new();
    let tau = dynamics::gravity(&nominal, &mut ws, &q0()) + JointVec::from([8.0, 6.0, 4.0, 1.0, 1.0, 0.5]);
    let h = 0.5;
    let (a, ad) = run(&cfg, 2, h, tau);
    let (b, bd) = run(&cfg, 4, h, tau);
    let (c, cd) = run(&cfg, 8, h, tau);
    let e1 = ((a - b).norm_squared() + (ad - bd).norm_squared()).sqrt();
    let e2 = ((b - c).norm_squared() + (bd - cd).norm_squared()).sqrt();
    let order = (e1 / e2).log2();
    eprintln!("step-halving differences {e1:e}, {e2:e}: observed order {order:.2}");
    assert!((3.5..4.6).contains(&order), "observed order {order}");
}

/// Energy drift of 10 s of unactuated, frictionless, undisturbed motion with the default
/// 4 substeps per ms stays below 1e-6 of the energy swing (the bound stated in the docs).
#[test]
fn energy_is_conserved_over_10_s_unactuated() {
    let cfg = PlantConfig {
        perturbation: Perturbation::none(),
        friction: Friction::none(),
        disturbance_amplitude_nm: 0.0,
        ..PlantConfig::default()
    };
    let mut p = Plant::new(cfg, JointVec::from([0.3, -1.2, 0.8, -1.0, 0.5, 0.2]));
    p.qd = JointVec::from([0.5, -0.3, 0.4, 1.0, -0.8, 1.5]);
    let mut ws = Workspace::new();
    let e0 = dynamics::total_energy(p.model(), &mut ws, &p.q, &p.qd);
    let ke0 = 0.5 * (p.qd.transpose() * dynamics::crba(p.model(), &mut ws, &p.q) * p.qd)[(0, 0)];
    let mut worst: f64 = 0.0;
    for k in 0..10_000 {
        let r = p.step(&JointVec::zeros(), k as f64 * 1e-3, 1e-3);
        assert!(!r.diverged);
        let e = dynamics::total_energy(p.model(), &mut ws, &p.q, &p.qd);
        worst = worst.max((e - e0).abs());
    }
    eprintln!("E0 = {e0:.6} J, KE0 = {ke0:.6} J, max |E - E0| over 10 s = {worst:e} J");
    assert!(worst < 1e-6 * ke0.max(1.0), "energy drift {worst:e} J");
}

/// The perturbation does what SPEC §1 says.
#[test]
fn perturbation_matches_the_paper() {
    let nominal = rbfst_controller::Model::ur10();
    let p = rbfst_plant::perturbed_model(&nominal, &Perturbation::paper());
    for i in 0..6 {
        let (a, b) = (&nominal.joints[i], &p.joints[i]);
        let ms = if i == 1 || i == 2 { 1.2 } else { 1.0 };
        assert!((b.mass - a.mass * ms).abs() < 1e-12);
        let dx = if i == 1 || i == 2 { 0.01 } else { 0.0 };
        assert!((b.com[0] - a.com[0] - dx).abs() < 1e-15 && b.com[1] == a.com[1] && b.com[2] == a.com[2]);
        let is = if i == 5 { 1.0 } else { 1.05 };
        assert!((b.inertia - a.inertia * is).abs().max() < 1e-15);
        assert_eq!(b.armature, a.armature);
    }
}

/// Friction formula with the typo fixed, saturation at the UR10 limits.
#[test]
fn friction_and_saturation() {
    let f = Friction::paper();
    let qd = JointVec::from([0.1, -0.2, 0.3, 0.0, 0.05, -0.05]);
    let t = f.torque(&qd);
    for i in 0..6 {
        let [c1, c2, c3, c4, c5] = f.coefficients[i];
        let want = c1 + c2 * qd[i] + c3 / (1.0 + (-c4 * (qd[i] + c5)).exp());
        assert_eq!(t[i], want);
    }
    // Joint 1 at qd = 0.1: 1.064 - 0.1006 + 2.05 / (1 + exp(-7.946 * 0.082)).
    assert!((t[0] - (1.064 - 0.1006 + 2.05 / (1.0 + (-7.946f64 * 0.082).exp()))).abs() < 1e-15);
    let p = Plant::new(PlantConfig::default(), q0());
    let (s, flags) = p.saturate(&JointVec::from([400.0, -400.0, 151.0, 10.0, f64::NAN, -57.0]));
    assert_eq!(s, JointVec::from([330.0, -330.0, 150.0, 10.0, 0.0, -56.0]));
    assert_eq!(flags, [true, true, true, false, false, true]);
}

//! The plant's integrators (docs/integration.md): convergence order by step halving from the
//! default step, energy conservation of the unactuated, frictionless arm, and the stiffness
//! bound that lets RK3 take one step per 1 ms control period.

use rbfst_controller::{dynamics, JointVec, Workspace};
use rbfst_plant::{Friction, Integrator, Perturbation, Plant, PlantConfig};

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

/// Observed order of `integrator` from the step-halving differences at `substeps`,
/// `2 substeps` and `4 substeps` per ms, over 0.5 s with the paper's stiff friction and the
/// disturbance on.
fn observed_order(integrator: Integrator, substeps: u32) -> f64 {
    let cfg = PlantConfig::default().with_integrator(integrator);
    // A torque that moves every joint: gravity compensation of the nominal model plus a bias.
    let nominal = rbfst_controller::Model::ur10();
    let mut ws = Workspace::new();
    let tau = dynamics::gravity(&nominal, &mut ws, &q0()) + JointVec::from([8.0, 6.0, 4.0, 1.0, 1.0, 0.5]);
    let h = 0.5;
    let (a, ad) = run(&cfg, substeps, h, tau);
    let (b, bd) = run(&cfg, 2 * substeps, h, tau);
    let (c, cd) = run(&cfg, 4 * substeps, h, tau);
    let e1 = ((a - b).norm_squared() + (ad - bd).norm_squared()).sqrt();
    let e2 = ((b - c).norm_squared() + (bd - cd).norm_squared()).sqrt();
    let order = (e1 / e2).log2();
    eprintln!("{integrator:?} from {substeps} steps/ms: step-halving differences {e1:e}, {e2:e}: observed order {order:.2}");
    order
}

/// Halving the RK4 step divides the error by about 2^4: the observed order is near 4.
#[test]
fn rk4_converges_with_order_four() {
    let order = observed_order(Integrator::Rk4, 2);
    assert!((3.5..4.6).contains(&order), "observed order {order}");
}

/// Halving the default RK3 step (1 ms) divides the error by about 2^3: the observed order is
/// near 3 (2.7-2.8 here: Kutta's method is still pre-asymptotic at 1 ms on the stiff joint-6
/// friction), and the 1 ms step is already in the convergent regime.
#[test]
fn rk3_converges_with_order_three_from_the_default_step() {
    assert_eq!(PlantConfig::default().integrator, Integrator::Rk3);
    assert_eq!(PlantConfig::default().substeps, 1);
    let order = observed_order(Integrator::Rk3, 1);
    assert!((2.5..3.5).contains(&order), "observed order {order}");
}

/// Max |E - E0| over 10 s of unactuated, frictionless, undisturbed motion at `substeps` per
/// ms, and the initial kinetic energy, J.
fn energy_drift(integrator: Integrator, substeps: u32) -> (f64, f64) {
    let cfg = PlantConfig { perturbation: Perturbation::none(), friction: Friction::none(), disturbance_amplitude_nm: 0.0, ..PlantConfig::default().with_integrator(integrator) };
    let mut p = Plant::new(cfg, JointVec::from([0.3, -1.2, 0.8, -1.0, 0.5, 0.2]));
    p.qd = JointVec::from([0.5, -0.3, 0.4, 1.0, -0.8, 1.5]);
    let mut ws = Workspace::new();
    let e0 = dynamics::total_energy(p.model(), &mut ws, &p.q, &p.qd);
    let ke0 = 0.5 * (p.qd.transpose() * dynamics::crba(p.model(), &mut ws, &p.q) * p.qd)[(0, 0)];
    let mut worst: f64 = 0.0;
    for k in 0..10_000 {
        let r = p.step_with(&JointVec::zeros(), k as f64 * 1e-3, 1e-3, substeps);
        assert!(!r.diverged);
        let e = dynamics::total_energy(p.model(), &mut ws, &p.q, &p.qd);
        worst = worst.max((e - e0).abs());
    }
    eprintln!("{integrator:?} x{substeps}: E0 = {e0:.6} J, KE0 = {ke0:.6} J, max |E - E0| over 10 s = {worst:e} J");
    (worst, ke0)
}

/// RK4 with its 4 substeps per ms: energy drift over 10 s below 1e-6 of the initial kinetic
/// energy (the bound stated in docs/integration.md).
#[test]
fn rk4_conserves_energy_over_10_s_unactuated() {
    let (worst, ke0) = energy_drift(Integrator::Rk4, 4);
    assert!(worst < 1e-6 * ke0.max(1.0), "energy drift {worst:e} J");
}

/// RK3 at its default 1 ms step: energy drift over 10 s below 5e-4 of the initial kinetic
/// energy (measured 2.1e-4 with joint speeds up to 1.5 rad/s; docs/integration.md), and it
/// shrinks by more than 2^2.5 when the step is halved (third order).
#[test]
fn rk3_conserves_energy_over_10_s_unactuated() {
    let (worst, ke0) = energy_drift(Integrator::Rk3, 1);
    assert!(worst < 5e-4 * ke0, "energy drift {worst:e} J, KE0 {ke0} J");
    let (half, _) = energy_drift(Integrator::Rk3, 2);
    assert!(worst / half > 2f64.powf(2.5), "halving the step: drift {worst:e} -> {half:e} J");
}

/// The stiffness bound (SPEC §1): the friction's velocity Jacobian `-M(q)^-1 D`, with `D` the
/// steepest slope of each joint's sigmoid (`c2 + c3 c4 / 4`), has a spectral radius rho such
/// that `h rho` at h = 1 ms stays far inside RK3's real stability interval [-2.51, 0] (and
/// RK4's [-2.78, 0]), along the desired trajectory and on random configurations.
#[test]
fn one_ms_step_is_inside_the_stiffness_bound() {
    let cfg = PlantConfig::default();
    let p = Plant::new(cfg.clone(), q0());
    let d = JointVec::from_fn(|i, _| {
        let [_, c2, c3, c4, _] = cfg.friction.coefficients[i];
        (c2 + c3 * c4 / 4.0).max(0.0)
    });
    let sqrt_d = nalgebra::SMatrix::<f64, 6, 6>::from_diagonal(&d.map(f64::sqrt));
    let mut ws = Workspace::new();
    let q_start = q0();
    let q_end = JointVec::from([0.316, 0.672, 0.506, 0.672, 0.0, 1.255]);
    let mut worst: f64 = 0.0;
    for k in 0..=200 {
        let s = k as f64 / 200.0;
        let lin = q_start + (q_end - q_start) * s;
        let wiggle = JointVec::from_fn(|i, _| (7.3 * s + i as f64).sin() * 3.0);
        for q in [lin, wiggle] {
            let m = dynamics::crba(p.model(), &mut ws, &q);
            // Eigenvalues of M^-1 D = those of the symmetric D^1/2 M^-1 D^1/2.
            let sym = sqrt_d * m.try_inverse().unwrap() * sqrt_d;
            let rho = sym.symmetric_eigenvalues().max();
            worst = worst.max(rho);
        }
    }
    let h = 1e-3;
    eprintln!("max spectral radius of M^-1 D = {worst:.1} 1/s: h rho = {:.3} at h = 1 ms", h * worst);
    assert!(h * worst < 1.0, "h rho = {}", h * worst);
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
    let t = rbfst_plant::friction_torque(&f, &qd);
    for i in 0..6 {
        let [c1, c2, c3, c4, c5] = f.coefficients[i];
        // Bit for bit with the exp the code uses (libm's kernel inlined, fastmath::exp) ...
        let want = c1 + c2 * qd[i] + c3 / (1.0 + rbfst_plant::fastmath::exp(-c4 * (qd[i] + c5)));
        assert_eq!(t[i], want);
        // ... and within 4 ulp of the sum with std's exp (fastmath::exp is within 2 ulp of libm,
        // the sum and the division add at most a rounding each).
        let with_std = c1 + c2 * qd[i] + c3 / (1.0 + (-c4 * (qd[i] + c5)).exp());
        assert!((t[i] - with_std).abs() <= 4.0 * f64::EPSILON * with_std.abs(), "joint {i}: {} vs std {with_std}", t[i]);
    }
    // Joint 1 at qd = 0.1: 1.064 - 0.1006 + 2.05 / (1 + exp(-7.946 * 0.082)).
    assert!((t[0] - (1.064 - 0.1006 + 2.05 / (1.0 + (-7.946f64 * 0.082).exp()))).abs() < 1e-15);
    let p = Plant::new(PlantConfig::default(), q0());
    let (s, flags) = p.saturate(&JointVec::from([400.0, -400.0, 151.0, 10.0, f64::NAN, -57.0]));
    assert_eq!(s, JointVec::from([330.0, -330.0, 150.0, 10.0, 0.0, -56.0]));
    assert_eq!(flags, [true, true, true, false, false, true]);
}

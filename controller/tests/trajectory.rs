//! Trajectories: boundary conditions of the quintic, the sinusoid's definition, and that the
//! derivatives are the derivatives (finite differences).

use rbfst_controller::trajectory::{paper_q0, paper_qf};
use rbfst_controller::{JointVec, Quintic, Sinusoid, Trajectory};

#[test]
fn quintic_meets_its_boundary_conditions() {
    let q = Quintic::<f64>::paper();
    let (a, b) = (q.sample(0.0), q.sample(10.0));
    assert_eq!(a.q, paper_q0());
    assert!((b.q - paper_qf::<f64>()).abs().max() < 1e-15);
    for r in [a, b] {
        assert!(r.qd.abs().max() < 1e-15 && r.qdd.abs().max() < 1e-15);
    }
    // Midpoint: half way, peak velocity 1.875 * (qf - q0) / T.
    let m = q.sample(5.0);
    let d = paper_qf::<f64>() - paper_q0::<f64>();
    assert!((m.q - (paper_q0::<f64>() + d * 0.5)).abs().max() < 1e-15);
    assert!((m.qd - d * (1.875 / 10.0)).abs().max() < 1e-14);
    // Held before 0 and after T, and NaN time gives the start.
    assert_eq!(q.sample(-1.0), a);
    assert_eq!(q.sample(20.0).q, b.q);
    assert_eq!(q.sample(f64::NAN).q, a.q);
}

fn check_derivatives(t: &dyn Trajectory<f64>, times: &[f64]) {
    let h = 1e-6;
    for &x in times {
        let (m, p, c) = (t.sample(x - h), t.sample(x + h), t.sample(x));
        let qd = (p.q - m.q) / (2.0 * h);
        let qdd = (p.qd - m.qd) / (2.0 * h);
        assert!((qd - c.qd).abs().max() < 1e-7, "qd at t = {x}");
        assert!((qdd - c.qdd).abs().max() < 1e-6, "qdd at t = {x}");
    }
}

#[test]
fn derivatives_are_consistent() {
    check_derivatives(&Quintic::<f64>::paper(), &[0.5, 2.0, 5.0, 7.7, 9.5]);
    check_derivatives(&Sinusoid::<f64>::paper(), &[0.0, 0.5, 2.0, 5.0, 9.9]);
}

#[test]
fn sinusoid_is_the_specs() {
    let s = Sinusoid::<f64>::paper();
    let r0 = s.sample(0.0);
    assert_eq!(r0.q, paper_q0());
    assert_eq!(r0.qd, JointVec::zeros());
    // q_d,1 at a quarter period of joint 1 (f = 0.1 Hz): q0 + A (1 - cos(pi/2)) = q0 + 0.4.
    let r = s.sample(2.5);
    assert!((r.q[0] - 0.4).abs() < 1e-12);
    // Peak at half a period: q0 + 2A.
    assert!((s.sample(5.0).q[0] - 0.8).abs() < 1e-12);
}

#[test]
fn f32_trajectories_follow_f64() {
    let (a, b) = (Quintic::<f64>::paper(), Quintic::<f32>::paper());
    for k in 0..=100 {
        let t = k as f64 * 0.1;
        let (x, y) = (a.sample(t), b.sample(t as f32));
        assert!((x.q - y.q.map(|v| v as f64)).abs().max() < 4e-6, "single precision: a few ulps of 1.6 rad");
    }
}

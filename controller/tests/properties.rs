//! Structural properties of the dynamics, on random states (proptest, fixed seed).

use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
use rbfst_controller::{dynamics, JointMat, JointVec, Model, Workspace, NJ};

fn runner(cases: u32) -> TestRunner {
    TestRunner::new_with_rng(Config { cases, ..Config::default() }, TestRng::from_seed(RngAlgorithm::ChaCha, &[7; 32]))
}

fn state() -> impl Strategy<Value = (JointVec<f64>, JointVec<f64>)> {
    (prop::array::uniform6(-3.2f64..3.2), prop::array::uniform6(-2.5f64..2.5)).prop_map(|(q, qd)| (JointVec::from(q), JointVec::from(qd)))
}

fn unit(i: usize) -> JointVec<f64> {
    JointVec::from_fn(|k, _| if k == i { 1.0 } else { 0.0 })
}

/// dM/dq_k by central differences.
fn dm_dq(model: &Model<f64>, ws: &mut Workspace<f64>, q: &JointVec<f64>, k: usize, h: f64) -> JointMat<f64> {
    (dynamics::crba(model, ws, &(q + unit(k) * h)) - dynamics::crba(model, ws, &(q - unit(k) * h))) / (2.0 * h)
}

#[test]
fn mass_matrix_is_symmetric_positive_definite() {
    let model: Model<f64> = Model::ur10();
    let bare: Model<f64> = Model::ur10_without_armature();
    runner(2000)
        .run(&state(), |(q, _)| {
            let mut ws = Workspace::new();
            for m in [&model, &bare] {
                let mm = dynamics::crba(m, &mut ws, &q);
                prop_assert!((mm - mm.transpose()).abs().max() == 0.0, "M not symmetric");
                let eig = mm.symmetric_eigenvalues();
                prop_assert!(eig.min() > 0.0, "M not positive definite: eigenvalues {eig}");
            }
            Ok(())
        })
        .unwrap();
}

/// Christoffel-symbol C from finite differences of M:
/// C_ij = sum_k 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) qd_k.
/// Then (1) C qd equals the RNEA's nle - g, and (2) dM/dt - 2C is skew-symmetric.
#[test]
fn mdot_minus_2c_is_skew_symmetric() {
    let model: Model<f64> = Model::ur10();
    let h = 1e-6;
    runner(300)
        .run(&state(), |(q, qd)| {
            let mut ws = Workspace::new();
            let d: Vec<JointMat<f64>> = (0..NJ).map(|k| dm_dq(&model, &mut ws, &q, k, h)).collect();
            let mdot = (0..NJ).fold(JointMat::zeros(), |acc, k| acc + d[k] * qd[k]);
            let c = JointMat::from_fn(|i, j| (0..NJ).map(|k| 0.5 * (d[k][(i, j)] + d[j][(i, k)] - d[i][(j, k)]) * qd[k]).sum());
            let s = mdot - c * 2.0;
            let skew_err = (s + s.transpose()).abs().max();
            prop_assert!(skew_err < 1e-7 * (1.0 + mdot.abs().max()), "Mdot - 2C not skew: |S + S^T| = {skew_err:e}");
            let cqd = dynamics::nonlinear_effects(&model, &mut ws, &q, &qd) - dynamics::gravity(&model, &mut ws, &q);
            let err = (c * qd - cqd).abs().max();
            prop_assert!(err < 1e-6 * (1.0 + cqd.abs().max()), "C qd from M differs from RNEA: {err:e}");
            Ok(())
        })
        .unwrap();
}

/// g(q) equals RNEA at rest and the gradient of the potential energy.
#[test]
fn gravity_is_rnea_at_rest_and_gradient_of_potential() {
    let model: Model<f64> = Model::ur10();
    let z = JointVec::zeros();
    runner(500)
        .run(&state(), |(q, _)| {
            let mut ws = Workspace::new();
            let g = dynamics::gravity(&model, &mut ws, &q);
            prop_assert_eq!(g, dynamics::rnea(&model, &mut ws, &q, &z, &z));
            prop_assert_eq!(g, dynamics::nonlinear_effects(&model, &mut ws, &q, &z));
            let h = 1e-6;
            for k in 0..NJ {
                let pe = |ws: &mut Workspace<f64>, q: &JointVec<f64>| dynamics::total_energy(&model, ws, q, &z);
                let grad = (pe(&mut ws, &(q + unit(k) * h)) - pe(&mut ws, &(q - unit(k) * h))) / (2.0 * h);
                prop_assert!((grad - g[k]).abs() < 1e-6 * (1.0 + g[k].abs()), "dV/dq{k} = {grad}, g = {}", g[k]);
            }
            Ok(())
        })
        .unwrap();
}

/// RNEA is consistent with M and nle, and forward dynamics inverts RNEA.
#[test]
fn rnea_crba_and_forward_dynamics_are_consistent() {
    let model: Model<f64> = Model::ur10();
    runner(1000)
        .run(&(state(), prop::array::uniform6(-5.0f64..5.0)), |((q, qd), qdd)| {
            let mut ws = Workspace::new();
            let qdd = JointVec::from(qdd);
            let tau = dynamics::rnea(&model, &mut ws, &q, &qd, &qdd);
            let (m, nle) = dynamics::mass_matrix_and_nle(&model, &mut ws, &q, &qd);
            prop_assert!((m * qdd + nle - tau).abs().max() < 1e-9 * (1.0 + tau.abs().max()));
            let back = dynamics::forward_dynamics(&model, &mut ws, &q, &qd, &tau).unwrap();
            prop_assert!((back - qdd).abs().max() < 1e-8);
            Ok(())
        })
        .unwrap();
}

/// The UR10's joints are specialised (plane rotations about y or z); the dense path on the
/// same model gives the same RNEA, CRBA and forward kinematics to rounding.
#[test]
fn specialised_joints_equal_the_dense_path() {
    use rbfst_controller::model::JointFrame;
    let model = Model::<f64>::ur10();
    assert!(model.frames().iter().all(|f| matches!(f, JointFrame::Y { .. } | JointFrame::Z { .. })), "{:?}", model.frames());
    let dense = model.with_dense_frames();
    let (mut ws, mut wd) = (Workspace::new(), Workspace::new());
    let mut worst: f64 = 0.0;
    for k in 0..200 {
        let x = k as f64 * 0.61;
        let q = JointVec::from_fn(|i, _| (x + i as f64).sin() * 3.0);
        let qd = JointVec::from_fn(|i, _| (x * 1.3 + i as f64).cos() * 2.0);
        let qdd = JointVec::from_fn(|i, _| (x * 0.7 - i as f64).sin() * 50.0);
        let a = dynamics::rnea(&model, &mut ws, &q, &qd, &qdd);
        let b = dynamics::rnea(&dense, &mut wd, &q, &qd, &qdd);
        worst = worst.max(((a - b).abs().max()) / b.abs().max().max(1.0));
        let (ma, mb) = (dynamics::crba(&model, &mut ws, &q), dynamics::crba(&dense, &mut wd, &q));
        worst = worst.max((ma - mb).abs().max() / mb.abs().max());
        let ((ra, pa), (rb, pb)) = (dynamics::tool0_pose(&model, &mut ws, &q), dynamics::tool0_pose(&dense, &mut wd, &q));
        worst = worst.max((ra - rb).abs().max()).max((pa - pb).abs().max());
        for i in 0..NJ {
            worst = worst.max((ws.world_pos[i] - wd.world_pos[i]).abs().max()).max((ws.world_rot[i] - wd.world_rot[i]).abs().max());
        }
        // Inwards (Horner-like) against the outward composition: rounding only.
        let pi = dynamics::tool0_position(&model, &mut ws, &q);
        assert!((pi - pa).abs().max() <= 1e-15, "tool0_position {pi:?} vs tool0_pose {pa:?}");
        worst = worst.max((pi - pb).abs().max());
    }
    assert!(worst < 1e-14, "specialised vs dense: {worst:e}");
}

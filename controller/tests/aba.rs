//! The articulated-body algorithm (controller/src/aba.rs) against the CRBA + Cholesky forward
//! dynamics on random states (1e-10), against Pinocchio's `aba` (data/ur10_pinocchio.json,
//! armature 0, 1e-9 relative with an absolute floor of 1e-9, SPEC §1), and on axes other than
//! the UR10's.

use proptest::prelude::*;
use rbfst_controller::aba::{aba, AbaModel, AbaWorkspace};
use rbfst_controller::{dynamics, JointVec, Model, Vec3, Workspace, NJ};
use serde_json::Value;

fn vec6(v: &Value) -> JointVec<f64> {
    JointVec::from_iterator(v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()))
}

/// |a - b| <= tol * max(1, |b|) per entry.
fn assert_close(what: &str, a: &JointVec<f64>, b: &JointVec<f64>, tol: f64) {
    for i in 0..NJ {
        let bound = tol * b[i].abs().max(1.0);
        assert!((a[i] - b[i]).abs() <= bound, "{what}: qdd[{i}] ABA {:e} vs {:e}, |diff| {:e} > {bound:e}", a[i], b[i], (a[i] - b[i]).abs());
    }
}

#[test]
fn aba_matches_pinocchio_to_1e_9() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/ur10_pinocchio.json");
    let r: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let model: Model<f64> = Model::ur10_without_armature();
    let am = AbaModel::new(&model);
    let mut ws = AbaWorkspace::new();
    let cases = r["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 16);
    for c in cases {
        let label = c["label"].as_str().unwrap();
        let got = aba(&am, &mut ws, &vec6(&c["q"]), &vec6(&c["qd"]), &vec6(&c["tau_fd"]));
        let want = vec6(&c["qdd_aba"]);
        for i in 0..NJ {
            let tol = (1e-9 * want[i].abs()).max(1e-9);
            assert!((got[i] - want[i]).abs() <= tol, "{label}: qdd[{i}] = {:e}, Pinocchio {:e}", got[i], want[i]);
        }
    }
}

fn state() -> impl Strategy<Value = (JointVec<f64>, JointVec<f64>, JointVec<f64>)> {
    let v = |r: f64| prop::array::uniform6(-r..r).prop_map(JointVec::from);
    (v(2.0 * std::f64::consts::PI), v(3.0), v(300.0))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    /// The ABA equals the CRBA + Cholesky solve with the default armature and the plant's
    /// perturbed inertias alike.
    #[test]
    fn aba_equals_crba_cholesky((q, qd, tau) in state()) {
        let mut ws = Workspace::new();
        let mut aws = AbaWorkspace::new();
        for model in [Model::<f64>::ur10(), Model::ur10_without_armature()] {
            let reference = dynamics::forward_dynamics(&model, &mut ws, &q, &qd, &tau).unwrap();
            let got = aba(&AbaModel::new(&model), &mut aws, &q, &qd, &tau);
            assert_close("random state", &got, &reference, 1e-10);
        }
    }
}

/// Axes that are not the UR10's (negative, x, and a skew unit axis) take the other branches
/// of the alignment; the result is still the CRBA's.
#[test]
fn aba_on_other_joint_axes() {
    let axes = [Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.0, -1.0, 0.0), Vec3::new(0.0, 0.0, -1.0), Vec3::new(-1.0, 0.0, 0.0), Vec3::new(0.48, 0.6, 0.64), Vec3::new(0.0, 0.6, -0.8)];
    let ur10 = Model::<f64>::ur10();
    let mut joints = ur10.joints;
    for (i, a) in axes.iter().enumerate() {
        joints[i].axis = *a;
    }
    // Model::new classifies the joints again (X, then General for the negative and skew
    // axes: the CRBA reference and the ABA take the dense path there).
    let model = Model::new(joints, ur10.gravity, ur10.tool0_rotation, ur10.tool0_translation);
    let am = AbaModel::new(&model);
    let (mut ws, mut aws) = (Workspace::new(), AbaWorkspace::new());
    for k in 0..50 {
        let x = k as f64 * 0.37;
        let q = JointVec::from_fn(|i, _| (x + i as f64).sin() * 3.0);
        let qd = JointVec::from_fn(|i, _| (x * 1.3 + i as f64).cos() * 2.0);
        let tau = JointVec::from_fn(|i, _| (x * 0.7 - i as f64).sin() * 50.0);
        let reference = dynamics::forward_dynamics(&model, &mut ws, &q, &qd, &tau).unwrap();
        assert_close("other axes", &aba(&am, &mut aws, &q, &qd, &tau), &reference, 1e-10);
    }
}

/// The specialised path (UR10: every joint a plane rotation about y or z) equals the dense
/// path on the same model to rounding.
#[test]
fn aba_specialised_equals_dense_path() {
    let model = Model::<f64>::ur10();
    let (am, ad) = (AbaModel::new(&model), AbaModel::new(&model.with_dense_frames()));
    let (mut ws, mut wd) = (AbaWorkspace::new(), AbaWorkspace::new());
    for k in 0..200 {
        let x = k as f64 * 0.53;
        let q = JointVec::from_fn(|i, _| (x + i as f64).sin() * 3.0);
        let qd = JointVec::from_fn(|i, _| (x * 1.3 + i as f64).cos() * 2.0);
        let tau = JointVec::from_fn(|i, _| (x * 0.7 - i as f64).sin() * 50.0);
        assert_close("dense path", &aba(&am, &mut ws, &q, &qd, &tau), &aba(&ad, &mut wd, &q, &qd, &tau), 1e-12);
    }
}

/// A non-finite input gives a non-finite output (the plant refuses the step), never a panic.
#[test]
fn aba_non_finite_input_gives_non_finite_output() {
    let am = AbaModel::new(&Model::<f64>::ur10());
    let mut ws = AbaWorkspace::new();
    let mut q = JointVec::zeros();
    q[2] = f64::NAN;
    assert!(aba(&am, &mut ws, &q, &JointVec::zeros(), &JointVec::zeros()).iter().any(|x| !x.is_finite()));
    let mut tau = JointVec::zeros();
    tau[0] = f64::INFINITY;
    assert!(aba(&am, &mut ws, &JointVec::zeros(), &JointVec::zeros(), &tau).iter().any(|x| !x.is_finite()));
}

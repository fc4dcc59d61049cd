//! The core's dynamics against Pinocchio's values on the same URDF (data/ur10_pinocchio.json,
//! armature 0), to 1e-9 relative per entry with an absolute floor of 1e-9 (SPEC §1), plus the
//! armature terms by their definition.

use rbfst_controller::{dynamics, JointMat, JointVec, Model, Workspace, NJ};
use serde_json::Value;

fn reference() -> Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/ur10_pinocchio.json");
    serde_json::from_str(&std::fs::read_to_string(path).expect("reference file")).expect("reference JSON")
}

fn vec6(v: &Value) -> JointVec<f64> {
    JointVec::from_iterator(v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()))
}

/// Row-major JSON matrix to a column-major Vec (nalgebra's `as_slice` order).
fn mat(v: &Value, n: usize) -> Vec<f64> {
    let rows = v.as_array().unwrap();
    (0..n * n).map(|k| rows[k % n][k / n].as_f64().unwrap()).collect()
}

fn close(label: &str, what: &str, got: &[f64], want: &[f64]) {
    assert_eq!(got.len(), want.len());
    for (k, (g, w)) in got.iter().zip(want).enumerate() {
        let tol = (1e-9 * w.abs()).max(1e-9);
        assert!((g - w).abs() <= tol, "{label}: {what}[{k}] = {g:e}, Pinocchio {w:e}, |diff| {:e} > {tol:e}", (g - w).abs());
    }
}

#[test]
fn every_reference_case_matches_pinocchio_to_1e_9() {
    let r = reference();
    let model: Model<f64> = Model::ur10_without_armature();
    let mut ws = Workspace::new();
    let cases = r["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 16);
    for c in cases {
        let label = c["label"].as_str().unwrap();
        let (q, qd, qdd) = (vec6(&c["q"]), vec6(&c["qd"]), vec6(&c["qdd"]));
        let m = dynamics::crba(&model, &mut ws, &q);
        let mref = mat(&c["mass_matrix"], NJ);
        close(label, "M", m.as_slice(), &mref);
        close(label, "nle", dynamics::nonlinear_effects(&model, &mut ws, &q, &qd).as_slice(), vec6(&c["nonlinear_effects"]).as_slice());
        close(label, "g", dynamics::gravity(&model, &mut ws, &q).as_slice(), vec6(&c["gravity"]).as_slice());
        close(label, "rnea", dynamics::rnea(&model, &mut ws, &q, &qd, &qdd).as_slice(), vec6(&c["tau_rnea"]).as_slice());
        let (m2, nle2) = dynamics::mass_matrix_and_nle(&model, &mut ws, &q, &qd);
        assert_eq!(m2, m);
        close(label, "nle (combined)", nle2.as_slice(), vec6(&c["nonlinear_effects"]).as_slice());
        let aba = dynamics::forward_dynamics(&model, &mut ws, &q, &qd, &vec6(&c["tau_fd"])).unwrap();
        close(label, "forward dynamics", aba.as_slice(), vec6(&c["qdd_aba"]).as_slice());
        let (rot, pos) = dynamics::tool0_pose(&model, &mut ws, &q);
        let pref: Vec<f64> = c["ee_tool0"]["position"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        close(label, "tool0 position", pos.as_slice(), &pref);
        close(label, "tool0 rotation", rot.as_slice(), &mat(&c["ee_tool0"]["rotation"], 3));
        let rref = mat(&c["ee_joint6"]["rotation"], 3);
        close(label, "joint6 rotation", ws.world_rot[5].as_slice(), &rref);
    }
}

#[test]
fn armature_adds_diag_to_m_and_a_qdd_to_rnea() {
    let a = [0.1, 0.2, 0.3, 0.05, 0.07, 0.11];
    let with: Model<f64> = Model::from_data(&rbfst_controller::ur10_data::UR10, a);
    let without: Model<f64> = Model::ur10_without_armature();
    let mut ws = Workspace::new();
    let r = reference();
    for c in r["cases"].as_array().unwrap() {
        let (q, qd, qdd) = (vec6(&c["q"]), vec6(&c["qd"]), vec6(&c["qdd"]));
        let dm = dynamics::crba(&with, &mut ws, &q) - dynamics::crba(&without, &mut ws, &q);
        let want = JointMat::from_diagonal(&JointVec::from(a));
        assert!((dm - want).abs().max() < 1e-12, "M(with) - M(without) != diag(a): {dm}");
        let dt = dynamics::rnea(&with, &mut ws, &q, &qd, &qdd) - dynamics::rnea(&without, &mut ws, &q, &qd, &qdd);
        let want = JointVec::from_fn(|i, _| a[i] * qdd[i]);
        assert!((dt - want).abs().max() < 1e-10, "rnea(with) - rnea(without) != a .* qdd");
        // nle and g do not see the armature.
        let dn = dynamics::nonlinear_effects(&with, &mut ws, &q, &qd) - dynamics::nonlinear_effects(&without, &mut ws, &q, &qd);
        assert!(dn.abs().max() < 1e-12);
    }
}

#[test]
fn f32_core_agrees_with_f64_to_single_precision() {
    let m64: Model<f64> = Model::ur10();
    let m32: Model<f32> = m64.cast();
    let (mut w64, mut w32) = (Workspace::<f64>::new(), Workspace::<f32>::new());
    let r = reference();
    for c in r["cases"].as_array().unwrap() {
        let (q, qd) = (vec6(&c["q"]), vec6(&c["qd"]));
        let (q32, qd32) = (q.map(|x| x as f32), qd.map(|x| x as f32));
        let (ma, na) = dynamics::mass_matrix_and_nle(&m64, &mut w64, &q, &qd);
        let (mb, nb) = dynamics::mass_matrix_and_nle(&m32, &mut w32, &q32, &qd32);
        let scale_m = ma.abs().max();
        let scale_n = na.abs().max().max(1.0);
        assert!((ma - mb.map(|x| x as f64)).abs().max() < 1e-5 * scale_m);
        assert!((na - nb.map(|x| x as f64)).abs().max() < 1e-4 * scale_n);
    }
}

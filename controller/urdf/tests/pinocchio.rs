//! The loader's model of every shipped arm, and of a UR5e with a gripper and payload on fixed
//! joints after tool0, against Pinocchio on the same URDF (data/pinocchio/*.json, armature 0):
//! M, nle, g, RNEA and the tool0 pose to 1e-9 (relative, absolute floor 1e-9).

use rbfst_controller::{dynamics, JointVec, Model, Workspace, NJ};
use rbfst_urdf::Robot;
use serde_json::Value;

fn data(p: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data").join(p)
}

fn vec6(v: &Value) -> JointVec<f64> {
    JointVec::from_iterator(v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()))
}

/// Row-major JSON matrix to column-major (nalgebra's `as_slice` order).
fn mat(v: &Value, n: usize) -> Vec<f64> {
    let rows = v.as_array().unwrap();
    (0..n * n).map(|k| rows[k % n][k / n].as_f64().unwrap()).collect()
}

/// Asserts each entry within 1e-9 (relative, floor 1e-9); returns the largest |difference|.
fn close(label: &str, got: &[f64], want: &[f64]) -> f64 {
    assert_eq!(got.len(), want.len());
    let mut worst = 0.0f64;
    for (k, (g, w)) in got.iter().zip(want).enumerate() {
        let tol = (1e-9 * w.abs()).max(1e-9);
        assert!((g - w).abs() <= tol, "{label}[{k}] = {g:e}, Pinocchio {w:e}, |diff| {:e} > {tol:e}", (g - w).abs());
        worst = worst.max((g - w).abs());
    }
    worst
}

/// Every case of `data/pinocchio/<name>.json` on `model`; the largest |difference| over all.
pub fn check_against_reference(name: &str, model: &Model<f64>) -> f64 {
    let r: Value = serde_json::from_str(&std::fs::read_to_string(data(&format!("pinocchio/{name}.json"))).unwrap()).unwrap();
    let mut ws = Workspace::new();
    let mut worst = 0.0f64;
    let cases = r["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 11);
    for c in cases {
        let label = format!("{name} {}", c["label"].as_str().unwrap());
        let (q, qd, qdd) = (vec6(&c["q"]), vec6(&c["qd"]), vec6(&c["qdd"]));
        worst = worst.max(close(&format!("{label} M"), dynamics::crba(model, &mut ws, &q).as_slice(), &mat(&c["mass_matrix"], NJ)));
        worst = worst.max(close(&format!("{label} nle"), dynamics::nonlinear_effects(model, &mut ws, &q, &qd).as_slice(), vec6(&c["nonlinear_effects"]).as_slice()));
        worst = worst.max(close(&format!("{label} g"), dynamics::gravity(model, &mut ws, &q).as_slice(), vec6(&c["gravity"]).as_slice()));
        worst = worst.max(close(&format!("{label} tau"), dynamics::rnea(model, &mut ws, &q, &qd, &qdd).as_slice(), vec6(&c["tau_rnea"]).as_slice()));
        let (rot, pos) = dynamics::tool0_pose(model, &mut ws, &q);
        let p: Vec<f64> = c["tool0"]["position"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        worst = worst.max(close(&format!("{label} tool0 position"), pos.as_slice(), &p));
        worst = worst.max(close(&format!("{label} tool0 rotation"), rot.as_slice(), &mat(&c["tool0"]["rotation"], 3)));
    }
    worst
}

#[test]
fn every_shipped_arm_matches_pinocchio_to_1e_9() {
    for name in rbfst_urdf::ROBOT_NAMES {
        let r = Robot::from_name(name).unwrap();
        let worst = check_against_reference(name, &r.model_without_armature());
        eprintln!("{name}: max |rbfst - Pinocchio| = {worst:e}");
    }
}

#[test]
fn a_gripper_and_payload_after_tool0_match_pinocchio_to_1e_9() {
    let r = Robot::from_urdf_file(&data("ur5e_gripper.urdf")).unwrap();
    let worst = check_against_reference("ur5e_gripper", &r.model_without_armature());
    eprintln!("ur5e_gripper: max |rbfst - Pinocchio| = {worst:e}");
    // The gripper (0.925 kg), two fingers (0.08 kg each) and the payload (1.5 kg) joined wrist 3's body.
    let bare = Robot::from_name("ur5e").unwrap();
    let added = r.chain.joints[5].data.mass - bare.chain.joints[5].data.mass;
    assert!((added - 2.585).abs() < 1e-12, "{added}");
    assert_eq!(r.chain.joints[..5], bare.chain.joints[..5]);
    assert_eq!(r.chain.tool0, bare.chain.tool0);
}

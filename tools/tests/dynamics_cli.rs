//! `rbfst dynamics --robot NAME` and `--urdf FILE` against Pinocchio on the same URDF
//! (data/pinocchio/*.json, armature 0; rbfst adds SPEC's 0.1 kg m^2: M + 0.1 I, tau + 0.1 qdd)
//! to 1e-9, on every shipped arm and a UR5e with a gripper after tool0; `--calibration`.

use serde_json::Value;
use std::process::Command;

const ARMATURE_KGM2: f64 = 0.1;

fn root(p: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(p)
}

fn csv(v: &Value) -> String {
    v.as_array().unwrap().iter().map(|x| format!("{:?}", x.as_f64().unwrap())).collect::<Vec<_>>().join(",")
}

fn dynamics(arm: &[&str], case: &Value) -> Value {
    let out = Command::new(env!("CARGO_BIN_EXE_rbfst")).arg("dynamics").args(arm).args(["--q", &csv(&case["q"]), "--qd", &csv(&case["qd"]), "--qdd", &csv(&case["qdd"])]).output().unwrap();
    assert!(out.status.success(), "rbfst dynamics {arm:?}: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

/// |rbfst - Pinocchio| over every number of one case, asserting each within 1e-9 (relative, floor 1e-9).
fn compare(label: &str, got: &Value, want: &Value) -> f64 {
    let mut worst = 0.0f64;
    let mut check = |what: String, g: f64, w: f64| {
        let tol = (1e-9 * w.abs()).max(1e-9);
        assert!((g - w).abs() <= tol, "{label} {what}: rbfst {g:e}, Pinocchio {w:e}");
        worst = worst.max((g - w).abs());
    };
    for i in 0..6 {
        for j in 0..6 {
            let arm = if i == j { ARMATURE_KGM2 } else { 0.0 };
            check(format!("M[{i}][{j}]"), f(&got["M"][i][j]), f(&want["mass_matrix"][i][j]) + arm);
        }
        check(format!("nle[{i}]"), f(&got["nle"][i]), f(&want["nonlinear_effects"][i]));
        check(format!("g[{i}]"), f(&got["g"][i]), f(&want["gravity"][i]));
        check(format!("tau[{i}]"), f(&got["tau"][i]), f(&want["tau_rnea"][i]) + ARMATURE_KGM2 * f(&want["qdd"][i]));
    }
    for k in 0..3 {
        check(format!("fk position[{k}]"), f(&got["fk"]["position"][k]), f(&want["tool0"]["position"][k]));
        for l in 0..3 {
            check(format!("fk rotation[{k}][{l}]"), f(&got["fk"]["rotation"][k][l]), f(&want["tool0"]["rotation"][k][l]));
        }
    }
    worst
}

fn reference(name: &str) -> Value {
    serde_json::from_str(&std::fs::read_to_string(root(&format!("data/pinocchio/{name}.json"))).unwrap()).unwrap()
}

#[test]
fn dynamics_of_every_arm_matches_pinocchio_to_1e_9() {
    for name in ["ur10", "ur3e", "ur5e", "ur10e", "ur16e", "ur20", "ur30", "ur5e_gripper"] {
        let urdf = root(&format!("data/{name}.urdf")).display().to_string();
        let r = reference(name);
        let mut worst = 0.0f64;
        for case in r["cases"].as_array().unwrap().iter().take(4) {
            let label = format!("{name} {}", case["label"].as_str().unwrap());
            worst = worst.max(compare(&format!("{label} --urdf"), &dynamics(&["--urdf", &urdf], case), case));
            if name != "ur5e_gripper" {
                worst = worst.max(compare(&format!("{label} --robot"), &dynamics(&["--robot", name], case), case));
            }
        }
        eprintln!("rbfst dynamics {name}: max |rbfst - Pinocchio| = {worst:e}");
    }
}

#[test]
fn the_default_arm_is_the_ur10_and_an_arms_own_calibration_changes_nothing() {
    let case = &reference("ur10")["cases"][3];
    assert_eq!(dynamics(&[], case), dynamics(&["--robot", "ur10"], case));
    let case = &reference("ur10e")["cases"][5];
    let cal = root("data/config/ur10e/default_kinematics.yaml").display().to_string();
    let (a, b) = (dynamics(&["--robot", "ur10e"], case), dynamics(&["--robot", "ur10e", "--calibration", &cal], case));
    compare("ur10e calibrated", &b, case);
    assert_ne!(a, dynamics(&["--robot", "ur16e"], case));
}

#[test]
fn a_wrong_arm_fails_with_a_message() {
    let run = |args: &[&str]| Command::new(env!("CARGO_BIN_EXE_rbfst")).args(["dynamics", "--q", "0,0,0,0,0,0"]).args(args).output().unwrap();
    let out = run(&["--robot", "ur7"]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("ur10e"));
    let cal = root("data/config/ur10e/default_kinematics.yaml").display().to_string();
    let out = run(&["--robot", "ur10", "--calibration", &cal]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.code() == Some(2) && err.contains("shoulder_lift_joint") && err.contains("default_kinematics.yaml"), "{err}");
    let out = run(&["--urdf", "/nonexistent/arm.urdf"]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("/nonexistent/arm.urdf"));
}

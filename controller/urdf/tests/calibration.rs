//! `default_kinematics.yaml` calibrations: the UR10e rebuilt from its own file is the URDF's
//! model (FK, M, nle), a perturbed file moves tool0 by what the perturbation says, masses stay,
//! and malformed or foreign files are refused with the field or joint named.

use rbfst_controller::{dynamics, JointVec, Model, Workspace};
use rbfst_urdf::{Calibration, CalibrationError, Robot, RobotError};

fn data(p: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data").join(p)
}

fn ur10e_yaml() -> String {
    std::fs::read_to_string(data("config/ur10e/default_kinematics.yaml")).unwrap()
}

/// A few joint states, rad and rad/s.
fn states() -> Vec<(JointVec<f64>, JointVec<f64>)> {
    (0..8)
        .map(|k| {
            let k = k as f64;
            (JointVec::from_fn(|i, _| ((i as f64 + 1.0) * 0.7 + k * 1.3).sin() * 2.5), JointVec::from_fn(|i, _| ((i as f64) * 0.3 - k).cos() * 1.5))
        })
        .collect()
}

fn tool0(m: &Model<f64>, q: &JointVec<f64>) -> nalgebra::Vector3<f64> {
    dynamics::tool0_pose(m, &mut Workspace::new(), q).1
}

#[test]
fn ur10e_from_its_own_calibration_is_the_urdf_model() {
    let urdf = Robot::from_name("ur10e").unwrap();
    let cal = Calibration::parse(&ur10e_yaml()).unwrap();
    assert_eq!(cal.hash, "calib_5119701370761913513");
    let calibrated = urdf.with_calibration(&cal, "default_kinematics.yaml").unwrap();
    assert_eq!(calibrated.calibration_hash.as_deref(), Some("calib_5119701370761913513"));
    let (a, b) = (urdf.model(), calibrated.model());
    let mut ws = Workspace::new();
    for (q, qd) in states() {
        let (ra, pa) = dynamics::tool0_pose(&a, &mut ws, &q);
        let (rb, pb) = dynamics::tool0_pose(&b, &mut ws, &q);
        assert!((pa - pb).amax() < 1e-9 && (ra - rb).amax() < 1e-9);
        assert!((dynamics::crba(&a, &mut ws, &q) - dynamics::crba(&b, &mut ws, &q)).amax() < 1e-9);
        assert!((dynamics::nonlinear_effects(&a, &mut ws, &q, &qd) - dynamics::nonlinear_effects(&b, &mut ws, &q, &qd)).amax() < 1e-9);
    }
}

/// The file with one joint's field replaced.
fn perturbed(key: &str, field: &str, value: f64) -> Calibration {
    let mut c = Calibration::parse(&ur10e_yaml()).unwrap();
    let i = rbfst_urdf::calibration::JOINT_KEYS.iter().position(|k| *k == key).unwrap();
    match field {
        "x" => c.joints[i].xyz[0] = value,
        "z" => c.joints[i].xyz[2] = value,
        "yaw" => c.joints[i].rpy[2] = value,
        _ => unreachable!(),
    }
    c
}

#[test]
fn a_perturbed_calibration_moves_tool0_by_the_perturbation() {
    let nominal = Robot::from_name("ur10e").unwrap();
    let m0 = nominal.model();
    // Shoulder 2 mm higher: tool0 2 mm higher at every q.
    let up = nominal.with_calibration(&perturbed("shoulder", "z", 0.1807 + 0.002), "test").unwrap().model();
    // Upper arm 1 mm longer (forearm origin x -0.6127 -> -0.6137): tool0 moves 1 mm at every q.
    let longer = nominal.with_calibration(&perturbed("forearm", "x", -0.6137), "test").unwrap().model();
    // Shoulder frame turned 5 mrad about the base z axis: tool0 turns with it; M and g stay.
    let turned = nominal.with_calibration(&perturbed("shoulder", "yaw", 0.005), "test").unwrap().model();
    let rz = nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), 0.005);
    let mut ws = Workspace::new();
    for (q, _) in states() {
        let p0 = tool0(&m0, &q);
        let d = tool0(&up, &q) - p0;
        assert!((d - nalgebra::Vector3::new(0.0, 0.0, 0.002)).amax() < 1e-12, "{d:?}");
        let d = (tool0(&longer, &q) - p0).norm();
        assert!((d - 0.001).abs() < 1e-12, "{d}");
        assert!((tool0(&turned, &q) - rz * p0).amax() < 1e-12);
        assert!((dynamics::crba(&turned, &mut ws, &q) - dynamics::crba(&m0, &mut ws, &q)).amax() < 1e-12);
        assert!((dynamics::gravity(&turned, &mut ws, &q) - dynamics::gravity(&m0, &mut ws, &q)).amax() < 1e-12);
    }
}

#[test]
fn masses_and_inertias_stay() {
    let nominal = Robot::from_name("ur10e").unwrap();
    let cal = nominal.with_calibration(&perturbed("wrist_1", "x", -0.5725), "test").unwrap();
    for (a, b) in nominal.chain.joints.iter().zip(cal.chain.joints.iter()) {
        assert_eq!((a.data.mass, a.data.com, a.data.inertia, a.data.effort_limit), (b.data.mass, b.data.com, b.data.inertia, b.data.effort_limit));
    }
    assert_eq!(cal.limits, nominal.limits);
    assert_ne!(cal.chain.joints[3].origin(), nominal.chain.joints[3].origin());
}

#[test]
fn every_shipped_calibration_applies_to_its_arm() {
    for name in ["ur3e", "ur5e", "ur10e", "ur16e", "ur20", "ur30"] {
        let r = Robot::from_name(name).unwrap();
        let c = r.with_calibration_file(&data(&format!("config/{name}/default_kinematics.yaml"))).unwrap();
        assert!((tool0(&r.model(), &JointVec::zeros()) - tool0(&c.model(), &JointVec::zeros())).amax() < 1e-9, "{name}");
    }
}

#[test]
fn malformed_or_foreign_calibrations_are_refused_naming_the_field() {
    let y = ur10e_yaml();
    let err = |text: &str| Calibration::parse(text).unwrap_err().to_string();
    let e = err(&y.replace("    x: -0.6127\n", ""));
    assert!(e.contains("kinematics.forearm.x") && e.contains("missing"), "{e}");
    let e = err(&y.replace("x: -0.6127", "x: .nan"));
    assert!(e.contains("kinematics.forearm.x") && e.contains("finite"), "{e}");
    let e = err(&y.replace("x: -0.6127", "x: long"));
    assert!(e.contains("kinematics.forearm.x") && e.contains("not a number"), "{e}");
    let e = err(&y.replace("  hash: calib_5119701370761913513\n", ""));
    assert!(e.contains("kinematics.hash"), "{e}");
    let e = err(&y.replace("  wrist_3:", "  wrist_4:"));
    assert!(e.contains("wrist_4") && e.contains("unknown"), "{e}");
    let e = err(&y.replace("    roll: 0\n    pitch: 0\n    yaw: 0\n  upper_arm", "    roll: 0\n    pitch: 0\n    yaw: 0\n    w: 1\n  upper_arm"));
    assert!(e.contains("kinematics.shoulder") && e.contains("unknown field"), "{e}");
    assert!(err("kinematics: [1, 2]").contains("kinematics"));
    assert!(matches!(Calibration::parse("a: [b"), Err(CalibrationError::Yaml(_))));
    // The UR10's URDF (ROS 1 frames) is not what a UR10e calibration describes.
    let e = Robot::from_name("ur10").unwrap().with_calibration(&Calibration::parse(&y).unwrap(), "ur10e.yaml").unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, RobotError::Calibration { .. }) && msg.contains("shoulder_lift_joint") && msg.contains("does not describe"), "{msg}");
    // A joint 20 cm off: refused, naming the joint and the distance.
    let e = Robot::from_name("ur10e").unwrap().with_calibration(&perturbed("wrist_1", "x", -0.37155), "big.yaml").unwrap_err().to_string();
    assert!(e.contains("big.yaml") && e.contains("wrist_1_joint") && e.contains("0.2000 m"), "{e}");
}

//! The registry: `ur10` is today's `Model::ur10()` to the bit, every shipped arm loads with
//! its URDF's limits, the flags choose one arm.

use rbfst_controller::{Model, NJ, TORQUE_LIMITS_NM};
use rbfst_urdf::{load, Robot, RobotError, ROBOT_NAMES};

/// Every f64 of a model, in a fixed order, as bits (so -0.0 != 0.0 and NaN are caught).
fn bits(m: &Model<f64>) -> Vec<u64> {
    let mut v = Vec::new();
    for j in &m.joints {
        v.extend(j.placement_rotation.iter().chain(j.placement_translation.iter()).chain(j.axis.iter()).chain(j.com.iter()).chain(j.inertia.iter()).map(|x| x.to_bits()));
        v.extend([j.mass.to_bits(), j.armature.to_bits()]);
    }
    v.extend(m.gravity.iter().chain(m.tool0_rotation.iter()).chain(m.tool0_translation.iter()).map(|x| x.to_bits()));
    v
}

#[test]
fn ur10_is_the_core_model_to_the_bit() {
    let r = Robot::from_name("ur10").unwrap();
    assert_eq!(bits(&r.model()), bits(&Model::ur10()));
    assert_eq!(bits(&r.model_without_armature()), bits(&Model::ur10_without_armature()));
    assert_eq!(r.model().frames(), Model::<f64>::ur10().frames());
    assert_eq!(r.limits.torque_nm, TORQUE_LIMITS_NM);
    assert!(!r.torque_limits_from_urdf());
    // The UR10 keeps its datasheet speeds (what the plant's safety check has always used);
    // its URDF's velocities stay in the chain.
    assert_eq!(r.limits.velocity_rad_s, rbfst_urdf::robot::UR10_SPEED_LIMITS_RAD_S);
    assert_eq!(r.chain.joints.each_ref().map(|j| j.data.velocity_limit), [2.16, 2.16, 3.15, 3.2, 3.2, 3.2]);
    let data = r.chain.model_data();
    let core = rbfst_controller::ur10_data::UR10;
    for (a, b) in data.joints.iter().zip(core.joints.iter()) {
        assert_eq!((a.mass, a.com, a.inertia, a.origin_xyz, a.origin_rpy, a.effort_limit, a.position_limit), (b.mass, b.com, b.inertia, b.origin_xyz, b.origin_rpy, b.effort_limit, b.position_limit));
    }
}

#[test]
fn every_shipped_arm_loads_with_its_urdf_limits() {
    // effort (N m) per joint as UR's joint_limits.yaml gives them.
    let efforts: [(&str, [f64; NJ]); 6] = [
        ("ur3e", [54.0, 54.0, 28.0, 9.0, 9.0, 9.0]),
        ("ur5e", [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]),
        ("ur10e", [330.0, 330.0, 150.0, 54.0, 54.0, 54.0]),
        ("ur16e", [330.0, 330.0, 150.0, 54.0, 54.0, 54.0]),
        ("ur20", [738.0, 738.0, 433.0, 107.0, 107.0, 107.0]),
        ("ur30", [738.0, 738.0, 433.0, 107.0, 107.0, 107.0]),
    ];
    for (name, eff) in efforts {
        let r = Robot::from_name(name).unwrap();
        assert_eq!(r.name, name);
        assert_eq!(r.limits.torque_nm, eff, "{name}");
        assert!(r.torque_limits_from_urdf());
        assert!(r.limits.velocity_rad_s.iter().all(|&v| v > 1.0 && v < 7.0), "{name}: {:?}", r.limits.velocity_rad_s);
        assert_eq!(r.chain.tip, "tool0");
        let m = r.model();
        assert!(m.joints.iter().all(|j| j.armature == 0.1 && j.mass > 0.0));
        // ur3e's wrist 3 is continuous: no position limits; every other joint has them.
        for (k, j) in r.chain.joints.iter().enumerate() {
            let continuous = name == "ur3e" && k == 5;
            assert_eq!(j.continuous, continuous, "{name} {}", j.name);
            assert_eq!(j.data.position_limit[1].is_infinite(), continuous);
        }
    }
}

#[test]
fn the_registry_knows_exactly_its_names() {
    for n in ROBOT_NAMES {
        assert!(Robot::from_name(n).is_ok(), "{n}");
    }
    let e = Robot::from_name("ur10x").unwrap_err();
    assert!(matches!(e, RobotError::UnknownName(_)));
    let msg = e.to_string();
    assert!(msg.contains("ur10x") && msg.contains("ur3e, ur5e"), "{msg}");
}

#[test]
fn load_defaults_to_the_ur10_and_refuses_two_arms() {
    assert_eq!(load(None, None, None).unwrap().name, "ur10");
    let urdf = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/ur5e.urdf"));
    let from_file = load(None, Some(urdf), None).unwrap();
    assert_eq!(from_file.chain, Robot::from_name("ur5e").unwrap().chain);
    let e = load(Some("ur5e"), Some(urdf), None).unwrap_err().to_string();
    assert!(e.contains("--robot ur5e") && e.contains("give one"), "{e}");
    let e = load(None, Some(std::path::Path::new("/nonexistent.urdf")), None).unwrap_err().to_string();
    assert!(e.contains("/nonexistent.urdf"), "{e}");
}

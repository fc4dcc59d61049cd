//! A robot's own kinematics in UR's `default_kinematics.yaml` format (what `ur_calibration`
//! extracts from a controller): x, y, z, roll, pitch, yaw per joint plus a `hash`. Applied to a
//! URDF it replaces the six moving joints' `<origin>`s; masses and inertias stay.

use crate::parse::{JointKind, Origin, Urdf};
use crate::CalibrationError;
use nalgebra::Vector3;
use yaml_rust2::{Yaml, YamlLoader};

/// The calibration's keys, base outwards (UR's names for the six joints' frames).
pub const JOINT_KEYS: [&str; 6] = ["shoulder", "upper_arm", "forearm", "wrist_1", "wrist_2", "wrist_3"];

/// How far a calibrated joint origin may lie from the URDF's: 0.1 m and 0.1 rad. A real arm's
/// calibration moves them by millimetres; more means the file describes other frames (a
/// ROS 1 URDF such as the CB3 UR10's, another arm).
pub const MAX_DEVIATION: (f64, f64) = (0.1, 0.1);

/// A parsed calibration.
#[derive(Clone, Debug, PartialEq)]
pub struct Calibration {
    /// Each joint's origin in its parent's frame, base outwards ([`JOINT_KEYS`]).
    pub joints: [Origin; 6],
    /// The controller's calibration checksum (`kinematics.hash`).
    pub hash: String,
}

fn field(field: String, problem: &str) -> CalibrationError {
    CalibrationError::Field { field, problem: problem.to_string() }
}

fn number(y: &Yaml, name: &str) -> Result<f64, CalibrationError> {
    let x = match y {
        Yaml::Integer(i) => *i as f64,
        Yaml::Real(_) => y.as_f64().ok_or_else(|| field(name.to_string(), "not a number"))?,
        Yaml::BadValue => return Err(field(name.to_string(), "missing")),
        _ => return Err(field(name.to_string(), "not a number")),
    };
    if x.is_finite() {
        Ok(x)
    } else {
        Err(field(name.to_string(), "not a finite number"))
    }
}

fn origin(y: &Yaml, key: &str) -> Result<Origin, CalibrationError> {
    let prefix = format!("kinematics.{key}");
    let map = y.as_hash().ok_or_else(|| field(prefix.clone(), "missing, or not a map of x, y, z, roll, pitch, yaw"))?;
    const FIELDS: [&str; 6] = ["x", "y", "z", "roll", "pitch", "yaw"];
    for k in map.keys() {
        if !k.as_str().is_some_and(|k| FIELDS.contains(&k)) {
            return Err(field(format!("{prefix}.{k:?}"), "unknown field: expected x, y, z, roll, pitch, yaw"));
        }
    }
    let v: Vec<f64> = FIELDS.iter().map(|f| number(&y[*f], &format!("{prefix}.{f}"))).collect::<Result<_, _>>()?;
    Ok(Origin { xyz: [v[0], v[1], v[2]], rpy: [v[3], v[4], v[5]] })
}

impl Calibration {
    /// Parses `default_kinematics.yaml` text. Errors name the field.
    pub fn parse(text: &str) -> Result<Calibration, CalibrationError> {
        let docs = YamlLoader::load_from_str(text)?;
        let k = docs.first().map(|d| &d["kinematics"]).filter(|k| k.as_hash().is_some()).ok_or_else(|| field("kinematics".into(), "missing: the file's top level is a `kinematics:` map"))?;
        for key in k.as_hash().into_iter().flat_map(|h| h.keys()) {
            if !key.as_str().is_some_and(|s| s == "hash" || JOINT_KEYS.contains(&s)) {
                return Err(field(format!("kinematics.{key:?}"), "unknown key: expected shoulder, upper_arm, forearm, wrist_1, wrist_2, wrist_3, hash"));
            }
        }
        let mut joints = [Origin::default(); 6];
        for (i, key) in JOINT_KEYS.iter().enumerate() {
            joints[i] = origin(&k[*key], key)?;
        }
        let hash = k["hash"].as_str().ok_or_else(|| field("kinematics.hash".into(), "missing, or not a string (the controller's checksum, e.g. calib_5119701370761913513)"))?;
        Ok(Calibration { joints, hash: hash.to_string() })
    }

    /// The URDF with its six moving joints' origins (base outwards, in file order along the
    /// chain) replaced by this calibration's. Each must lie within [`MAX_DEVIATION`] of the
    /// URDF's (translation, m; rotation angle, rad), or the error says by how much it does not.
    pub fn apply(&self, urdf: &Urdf, moving_joints: &[String; 6]) -> Result<Urdf, CalibrationError> {
        let mut out = urdf.clone();
        for (i, name) in moving_joints.iter().enumerate() {
            let j = out.joints.iter_mut().find(|j| &j.name == name && j.kind != JointKind::Fixed).expect("a moving joint of the chain");
            let (cal, key) = (&self.joints[i], JOINT_KEYS[i]);
            let dt = (Vector3::from(cal.xyz) - Vector3::from(j.origin.xyz)).norm();
            let dr = (crate::body::rotation(j.origin.rpy).transpose() * crate::body::rotation(cal.rpy)).trace();
            let angle = ((dr - 1.0) / 2.0).clamp(-1.0, 1.0).acos();
            if dt > MAX_DEVIATION.0 || angle > MAX_DEVIATION.1 {
                let problem = format!(
                    "the calibration's origin (xyz {:?}, rpy {:?}) is {dt:.4} m and {angle:.4} rad from the URDF's (xyz {:?}, rpy {:?}), accepted up to {} m and {} rad: the file does not describe this URDF's frames",
                    cal.xyz, cal.rpy, j.origin.xyz, j.origin.rpy, MAX_DEVIATION.0, MAX_DEVIATION.1
                );
                return Err(CalibrationError::Mismatch { joint: name.clone(), key, problem });
            }
            j.origin = *cal;
        }
        Ok(out)
    }
}

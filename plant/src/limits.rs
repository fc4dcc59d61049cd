//! The arm's own safety limits, as a UR controller's safety system enforces them: a joint
//! beyond its speed limit (the arm's URDF `velocity`; the UR10's datasheet: base and shoulder
//! 120 °/s, elbow and wrists 180 °/s) or beyond ±2π rad makes a protective stop. The iceoryx2
//! plant and the UR emulator share them.

use rbfst_controller::{JointVec, NJ};

/// The UR10's joint speed limits, rad/s (the default arm's; another's are in its
/// `PlantConfig::speed_limits_rad_s`).
pub const JOINT_SPEED_LIMITS_RAD_S: [f64; NJ] = rbfst_urdf::UR10_SPEED_LIMITS_RAD_S;

/// Joint position limit, rad (every joint of a UR10 turns ±360°).
pub const JOINT_POSITION_LIMIT_RAD: f64 = 2.0 * core::f64::consts::PI;

/// The joints' names, as UR's documentation gives them.
pub const JOINT_NAMES: [&str; NJ] = ["base", "shoulder", "elbow", "wrist 1", "wrist 2", "wrist 3"];

/// Which limit a joint crossed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LimitKind {
    /// |qd| above the speed limit, rad/s.
    Speed,
    /// |q| above ±2π, rad.
    Position,
}

/// A joint beyond one of its limits: the cause of a protective stop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LimitViolation {
    /// Joint index, 0-based.
    pub joint: usize,
    /// Which limit.
    pub kind: LimitKind,
    /// The value found (rad/s or rad; NaN for a non-finite one).
    pub value: f64,
    /// The limit it crossed.
    pub limit: f64,
}

impl core::fmt::Display for LimitViolation {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let (what, unit) = match self.kind {
            LimitKind::Speed => ("speed", "rad/s"),
            LimitKind::Position => ("position", "rad"),
        };
        write!(f, "joint J{} ({}) {what} {:.4} {unit} is beyond its limit ±{:.4} {unit}", self.joint + 1, JOINT_NAMES[self.joint], self.value, self.limit)
    }
}

/// |x| <= limit, false for a NaN.
fn within(x: f64, limit: f64) -> bool {
    x.is_finite() && x.abs() <= limit
}

/// The first joint beyond its speed limit (`speed_limits_rad_s`, rad/s) or position limit, if
/// any (a non-finite value counts as beyond). Real-time safe: no allocation, a fixed number of
/// comparisons.
pub fn check_joint_limits(q: &JointVec<f64>, qd: &JointVec<f64>, speed_limits_rad_s: &[f64; NJ]) -> Option<LimitViolation> {
    (0..NJ).find_map(|j| {
        if !within(qd[j], speed_limits_rad_s[j]) {
            Some(LimitViolation { joint: j, kind: LimitKind::Speed, value: qd[j], limit: speed_limits_rad_s[j] })
        } else if !within(q[j], JOINT_POSITION_LIMIT_RAD) {
            Some(LimitViolation { joint: j, kind: LimitKind::Position, value: q[j], limit: JOINT_POSITION_LIMIT_RAD })
        } else {
            None
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    const L: [f64; NJ] = JOINT_SPEED_LIMITS_RAD_S;

    #[test]
    fn limits_are_checked_per_joint_and_named() {
        let z = JointVec::zeros();
        assert_eq!(check_joint_limits(&z, &z, &L), None);
        let mut qd = z;
        qd[5] = 3.2;
        let v = check_joint_limits(&z, &qd, &L).unwrap();
        assert_eq!((v.joint, v.kind), (5, LimitKind::Speed));
        assert_eq!(v.to_string(), "joint J6 (wrist 3) speed 3.2000 rad/s is beyond its limit ±3.1416 rad/s");
        qd[5] = -3.1;
        assert_eq!(check_joint_limits(&z, &qd, &L), None, "just inside");
        let mut q = z;
        q[0] = -7.0;
        let v = check_joint_limits(&q, &qd, &L).unwrap();
        assert_eq!((v.joint, v.kind), (0, LimitKind::Position));
        q[0] = f64::NAN;
        assert!(check_joint_limits(&q, &z, &L).is_some(), "non-finite is beyond");
        qd[1] = 2.1;
        assert_eq!(check_joint_limits(&z, &qd, &L).unwrap().joint, 1, "the shoulder's limit is 120 °/s");
    }
}

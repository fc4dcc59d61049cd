//! The controller's RTDE variable tables (names and types), for the server
//! side and for checking a client's requests.
//!
//! Types are those of UR's RTDE guide. The tables cover every name that
//! ur_rtde's `RTDEReceiveInterface` asks for by default, the registers, and
//! the common I/O fields. Names marked e-Series-only are rejected
//! (`NOT_FOUND`) by [`crate::UrModel::cb3`]; the split is approximate (it does
//! not track the exact software release each name appeared in).

use crate::types::RtdeType;
use RtdeType::*;

/// An entry of the output table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VariableInfo {
    /// Variable name.
    pub name: &'static str,
    /// Its type.
    pub ty: RtdeType,
    /// Only on e-Series (software 5.x) controllers.
    pub e_series_only: bool,
}

const fn v(name: &'static str, ty: RtdeType) -> VariableInfo {
    VariableInfo { name, ty, e_series_only: false }
}

const fn e(name: &'static str, ty: RtdeType) -> VariableInfo {
    VariableInfo { name, ty, e_series_only: true }
}

/// Controller → client variables with fixed names (registers are matched
/// separately, see [`variable_type`]).
pub static OUTPUTS: &[VariableInfo] = &[
    v("timestamp", Double),
    v("target_q", Vector6D),
    v("target_qd", Vector6D),
    v("target_qdd", Vector6D),
    v("target_current", Vector6D),
    v("target_moment", Vector6D),
    v("actual_q", Vector6D),
    v("actual_qd", Vector6D),
    v("actual_current", Vector6D),
    e("actual_current_window", Vector6D),
    e("actual_current_as_torque", Vector6D),
    v("joint_control_output", Vector6D),
    v("actual_TCP_pose", Vector6D),
    v("actual_TCP_speed", Vector6D),
    v("actual_TCP_force", Vector6D),
    v("target_TCP_pose", Vector6D),
    v("target_TCP_speed", Vector6D),
    v("actual_digital_input_bits", UInt64),
    v("joint_temperatures", Vector6D),
    v("actual_execution_time", Double),
    v("robot_mode", Int32),
    v("joint_mode", Vector6Int32),
    v("safety_mode", Int32),
    e("safety_status", Int32),
    v("actual_tool_accelerometer", Vector3D),
    v("speed_scaling", Double),
    v("target_speed_fraction", Double),
    v("actual_momentum", Double),
    v("actual_main_voltage", Double),
    v("actual_robot_voltage", Double),
    v("actual_robot_current", Double),
    v("actual_joint_voltage", Vector6D),
    v("actual_digital_output_bits", UInt64),
    v("runtime_state", UInt32),
    v("elbow_position", Vector3D),
    v("elbow_velocity", Vector3D),
    v("robot_status_bits", UInt32),
    v("safety_status_bits", UInt32),
    v("analog_io_types", UInt32),
    v("standard_analog_input0", Double),
    v("standard_analog_input1", Double),
    v("standard_analog_output0", Double),
    v("standard_analog_output1", Double),
    v("io_current", Double),
    v("euromap67_input_bits", UInt32),
    v("euromap67_output_bits", UInt32),
    v("euromap67_24V_voltage", Double),
    v("euromap67_24V_current", Double),
    v("tool_mode", UInt32),
    v("tool_analog_input_types", UInt32),
    v("tool_analog_input0", Double),
    v("tool_analog_input1", Double),
    v("tool_output_voltage", Int32),
    v("tool_output_current", Double),
    v("tool_temperature", Double),
    v("tcp_force_scalar", Double),
    v("output_bit_registers0_to_31", UInt32),
    v("output_bit_registers32_to_63", UInt32),
    v("input_bit_registers0_to_31", UInt32),
    v("input_bit_registers32_to_63", UInt32),
    e("tool_output_mode", UInt8),
    e("tool_digital_output0_mode", UInt8),
    e("tool_digital_output1_mode", UInt8),
    v("payload", Double),
    v("payload_cog", Vector3D),
    e("payload_inertia", Vector6D),
    v("script_control_line", UInt32),
    e("ft_raw_wrench", Vector6D),
    e("joint_position_deviation_ratio", Double),
    e("collision_detection_ratio", Double),
    e("time_scale_source", Int32),
];

/// Client → controller variables with fixed names (registers are matched
/// separately, see [`input_variable_type`]).
pub static INPUTS: &[VariableInfo] = &[
    v("speed_slider_mask", UInt32),
    v("speed_slider_fraction", Double),
    v("standard_digital_output_mask", UInt8),
    v("standard_digital_output", UInt8),
    v("configurable_digital_output_mask", UInt8),
    v("configurable_digital_output", UInt8),
    v("tool_digital_output_mask", UInt8),
    v("tool_digital_output", UInt8),
    v("standard_analog_output_mask", UInt8),
    v("standard_analog_output_type", UInt8),
    v("standard_analog_output_0", Double),
    v("standard_analog_output_1", Double),
    v("input_bit_registers0_to_31", UInt32),
    v("input_bit_registers32_to_63", UInt32),
    v("external_force_torque", Vector6D),
    e("payload_mass", Double),
    e("payload_cog", Vector3D),
    e("payload_inertia", Vector6D),
];

/// Number of int and double registers per direction (0..=47; 0..=23 are
/// the "lower range", 24..=47 the "upper range" ur_rtde can be told to use).
pub const REGISTER_COUNT: u32 = 48;

/// Parses `prefix<N>` with N in `range`, no leading zeros except "0".
fn register_index(name: &str, prefix: &str, range: std::ops::Range<u32>) -> Option<u32> {
    let digits = name.strip_prefix(prefix)?;
    if digits.is_empty() || digits.len() > 3 || (digits.len() > 1 && digits.starts_with('0')) {
        return None;
    }
    if !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let n: u32 = digits.parse().ok()?;
    range.contains(&n).then_some(n)
}

fn register_type(name: &str, dir: &str) -> Option<RtdeType> {
    let rest = name.strip_prefix(dir)?;
    if register_index(rest, "int_register_", 0..REGISTER_COUNT).is_some() {
        return Some(Int32);
    }
    if register_index(rest, "double_register_", 0..REGISTER_COUNT).is_some() {
        return Some(Double);
    }
    if register_index(rest, "bit_register_", 64..128).is_some() {
        return Some(Bool);
    }
    None
}

/// Full information on an output (readable) variable.
pub fn output_info(name: &str) -> Option<VariableInfo> {
    if let Some(i) = OUTPUTS.iter().find(|i| i.name == name) {
        return Some(*i);
    }
    let ty = register_type(name, "output_").or_else(|| register_type(name, "input_"))?;
    Some(VariableInfo { name: "", ty, e_series_only: false })
}

/// Full information on an input (writable) variable.
pub fn input_info(name: &str) -> Option<VariableInfo> {
    if let Some(i) = INPUTS.iter().find(|i| i.name == name) {
        return Some(*i);
    }
    let ty = register_type(name, "input_")?;
    Some(VariableInfo { name: "", ty, e_series_only: false })
}

/// Type of an output variable a client may ask for in `SETUP_OUTPUTS`
/// (any controller generation); `None` → the controller answers
/// `NOT_FOUND`.
///
/// Covers the names in [`OUTPUTS`] plus `output_int_register_0..47`
/// (INT32), `output_double_register_0..47` (DOUBLE),
/// `output_bit_register_64..127` (BOOL), and the same three families with
/// the `input_` prefix, which are readable as outputs too.
pub fn variable_type(name: &str) -> Option<RtdeType> {
    output_info(name).map(|i| i.ty)
}

/// Type of an input variable a client may ask for in `SETUP_INPUTS`;
/// `None` → `NOT_FOUND`. Covers [`INPUTS`] plus `input_int_register_0..47`,
/// `input_double_register_0..47` and `input_bit_register_64..127`.
pub fn input_variable_type(name: &str) -> Option<RtdeType> {
    input_info(name).map(|i| i.ty)
}

/// The variables ur_rtde's `RTDEReceiveInterface` requests when given no
/// list (recent releases, lower register range: registers 0..=23 in the
/// names below; with `use_upper_range_registers` it asks for 24..=47 instead).
/// Useful to check that a simulated server can answer it.
pub fn ur_rtde_receive_defaults() -> Vec<String> {
    let mut v: Vec<String> = [
        "timestamp",
        "target_q",
        "target_qd",
        "target_qdd",
        "target_current",
        "target_moment",
        "actual_q",
        "actual_qd",
        "actual_current",
        "joint_control_output",
        "actual_TCP_pose",
        "actual_TCP_speed",
        "actual_TCP_force",
        "target_TCP_pose",
        "target_TCP_speed",
        "actual_digital_input_bits",
        "joint_temperatures",
        "actual_execution_time",
        "robot_mode",
        "joint_mode",
        "safety_mode",
        "actual_tool_accelerometer",
        "speed_scaling",
        "target_speed_fraction",
        "actual_momentum",
        "actual_main_voltage",
        "actual_robot_voltage",
        "actual_robot_current",
        "actual_joint_voltage",
        "actual_digital_output_bits",
        "runtime_state",
        "standard_analog_input0",
        "standard_analog_input1",
        "standard_analog_output0",
        "standard_analog_output1",
        "robot_status_bits",
        "safety_status_bits",
        "output_bit_registers0_to_31",
        "output_bit_registers32_to_63",
        "tool_mode",
        "payload",
        "payload_cog",
        "payload_inertia",
        "ft_raw_wrench",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    v.push("output_int_register_2".into());
    for i in 12..24 {
        v.push(format!("output_int_register_{i}"));
    }
    for i in 12..24 {
        v.push(format!("output_double_register_{i}"));
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn brief_variables() {
        assert_eq!(variable_type("timestamp"), Some(Double));
        for n in ["actual_q", "actual_qd", "target_q", "target_qd", "actual_current", "target_moment"] {
            assert_eq!(variable_type(n), Some(Vector6D), "{n}");
        }
        assert_eq!(variable_type("robot_mode"), Some(Int32));
        assert_eq!(variable_type("safety_mode"), Some(Int32));
        assert_eq!(variable_type("runtime_state"), Some(UInt32));
        assert_eq!(variable_type("input_bit_registers0_to_31"), Some(UInt32));
        assert_eq!(input_variable_type("input_bit_registers0_to_31"), Some(UInt32));
        for i in 0..48 {
            assert_eq!(variable_type(&format!("output_int_register_{i}")), Some(Int32));
            assert_eq!(variable_type(&format!("output_double_register_{i}")), Some(Double));
            assert_eq!(variable_type(&format!("input_double_register_{i}")), Some(Double));
            assert_eq!(input_variable_type(&format!("input_int_register_{i}")), Some(Int32));
            assert_eq!(input_variable_type(&format!("input_double_register_{i}")), Some(Double));
            assert_eq!(input_variable_type(&format!("output_int_register_{i}")), None);
        }
        for bad in ["output_int_register_48", "output_int_register_01", "output_int_register_", "output_int_register_+1", "bogus", ""] {
            assert_eq!(variable_type(bad), None, "{bad}");
        }
        assert_eq!(variable_type("output_bit_register_64"), Some(Bool));
        assert_eq!(variable_type("output_bit_register_63"), None);
        assert_eq!(input_variable_type("speed_slider_mask"), Some(UInt32));
        assert_eq!(input_variable_type("actual_q"), None);
    }

    #[test]
    fn ur_rtde_defaults_are_known() {
        for n in ur_rtde_receive_defaults() {
            assert!(variable_type(&n).is_some(), "{n}");
        }
    }

    #[test]
    fn tables_have_no_duplicates() {
        for t in [OUTPUTS, INPUTS] {
            for (i, a) in t.iter().enumerate() {
                assert!(t[i + 1..].iter().all(|b| b.name != a.name), "{}", a.name);
            }
        }
    }
}

//! Shared fixtures: one packet of every kind (both directions), recipes
//! covering every data type.
// Each test binary includes this module and uses a different part of it.
#![allow(dead_code)]

use rbfst_rtde::*;

pub fn names(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

/// Client → server packets, protocol v2.
pub fn client_packets() -> Vec<Packet> {
    vec![
        Packet::RequestProtocolVersion { version: 2 },
        Packet::GetUrControlVersion,
        Packet::SetupOutputs { frequency: Some(500.0), variables: names(&["timestamp", "actual_q", "robot_mode"]) },
        Packet::SetupOutputs { frequency: Some(125.0), variables: vec![] },
        Packet::SetupInputs { variables: names(&["input_double_register_24", "input_int_register_24"]) },
        Packet::Start,
        Packet::Pause,
        Packet::TextMessage(TextMessage { level: MessageLevel::Info, message: "hello from the bridge".into(), source: "rbfst".into() }),
        Packet::DataPackage { recipe_id: 1, data: vec![0x40, 0x09, 0x21, 0xfb, 0x54, 0x44, 0x2d, 0x18] },
    ]
}

/// Server → client packets, protocol v2.
pub fn server_packets() -> Vec<Packet> {
    vec![
        Packet::ProtocolVersionAnswer { accepted: true },
        Packet::ProtocolVersionAnswer { accepted: false },
        Packet::UrControlVersion(ControllerVersion::new(5, 23, 0, 12345)),
        Packet::SetupOutputsAnswer { recipe_id: Some(1), types: vec![FieldType::Type(RtdeType::Double), FieldType::Type(RtdeType::Vector6D), FieldType::NotFound] },
        Packet::SetupInputsAnswer { recipe_id: 0, types: vec![FieldType::InUse, FieldType::Type(RtdeType::Int32), FieldType::Other("STRING".into())] },
        Packet::StartAnswer { accepted: true },
        Packet::PauseAnswer { accepted: true },
        Packet::TextMessage(TextMessage { level: MessageLevel::Warning, message: "RTDE: frequency too high".into(), source: "RTDE".into() }),
        Packet::TextMessage(TextMessage { level: MessageLevel::Other(9), message: String::new(), source: String::new() }),
        Packet::DataPackage { recipe_id: 7, data: (0..=255).collect() },
    ]
}

/// A recipe with one field of every type, and matching values.
pub fn all_types_recipe() -> (Recipe, Vec<Value>) {
    let fields: Vec<(String, RtdeType)> = RtdeType::ALL.iter().enumerate().map(|(i, t)| (format!("f{i}_{t}"), *t)).collect();
    let values = vec![
        Value::Bool(true),
        Value::UInt8(0xab),
        Value::UInt32(0xdead_beef),
        Value::UInt64(u64::MAX - 1),
        Value::Int32(-123_456),
        Value::Double(-0.5e-300),
        Value::Vector3D([1.0, -2.0, f64::INFINITY]),
        Value::Vector6D([0.1, 0.2, 0.3, -0.4, 5e10, f64::MIN_POSITIVE]),
        Value::Vector6Int32([i32::MIN, -1, 0, 1, 2, i32::MAX]),
        Value::Vector6UInt32([0, 1, 2, 3, u32::MAX - 1, u32::MAX]),
    ];
    (Recipe::new(3, fields), values)
}

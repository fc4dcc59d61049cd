//! Round trips of every packet type (both directions, both protocol
//! versions where they differ) and every data type.

mod common;

use common::*;
use rbfst_rtde::*;

fn round_trip(dir: Direction, version: u16, p: &Packet) {
    let mut b = Vec::new();
    encode_versioned(p, version, &mut b).unwrap_or_else(|e| panic!("{p:?}: {e}"));
    assert_eq!(usize::from(u16::from_be_bytes([b[0], b[1]])), b.len(), "size includes header");
    assert_eq!(b[2], p.type_byte());
    let (q, n) = decode_versioned(dir, version, &b).unwrap_or_else(|e| panic!("{p:?}: {e}"));
    assert_eq!(n, b.len());
    assert_eq!(&q, p);
    // Followed by other bytes: still only the declared size is taken.
    b.extend_from_slice(&[0xff; 5]);
    assert_eq!(decode_versioned(dir, version, &b).unwrap(), (q, n));
}

#[test]
fn every_client_packet() {
    for p in client_packets() {
        assert_ne!(p.direction(), Some(Direction::ServerToClient));
        round_trip(Direction::ClientToServer, PROTOCOL_V2, &p);
    }
}

#[test]
fn every_server_packet() {
    for p in server_packets() {
        assert_ne!(p.direction(), Some(Direction::ClientToServer));
        round_trip(Direction::ServerToClient, PROTOCOL_V2, &p);
    }
}

#[test]
fn protocol_v1_variants() {
    round_trip(Direction::ClientToServer, PROTOCOL_V1, &Packet::SetupOutputs { frequency: None, variables: names(&["timestamp", "actual_q"]) });
    round_trip(Direction::ServerToClient, PROTOCOL_V1, &Packet::SetupOutputsAnswer { recipe_id: None, types: vec![FieldType::Type(RtdeType::Double), FieldType::Type(RtdeType::Vector6D)] });
    for dir in [Direction::ClientToServer, Direction::ServerToClient] {
        round_trip(dir, PROTOCOL_V1, &Packet::TextMessage(TextMessage { level: MessageLevel::Error, message: "x".repeat(1000), source: String::new() }));
    }
}

#[test]
fn known_wire_bytes() {
    // Text message v2: len, msg, len, source, level.
    let m = Packet::TextMessage(TextMessage { level: MessageLevel::Info, message: "hi".into(), source: "R".into() });
    assert_eq!(encode_to_vec(&m).unwrap(), [0, 9, b'M', 2, b'h', b'i', 1, b'R', 3]);
    let v = Packet::UrControlVersion(ControllerVersion::new(5, 23, 0, 1));
    assert_eq!(encode_to_vec(&v).unwrap(), [0, 19, b'v', 0, 0, 0, 5, 0, 0, 0, 23, 0, 0, 0, 0, 0, 0, 0, 1]);
    let a = Packet::SetupInputsAnswer { recipe_id: 2, types: vec![FieldType::InUse, FieldType::NotFound] };
    let b = encode_to_vec(&a).unwrap();
    assert_eq!(&b[..4], &[0, 4 + 16, b'I', 2]);
    assert_eq!(&b[4..], b"IN_USE,NOT_FOUND");
}

#[test]
fn every_data_type() {
    let (recipe, values) = all_types_recipe();
    let expected: usize = RtdeType::ALL.iter().map(|t| t.size()).sum();
    assert_eq!(recipe.payload_len(), expected);
    let mut b = Vec::new();
    recipe.encode_package(&values, &mut b).unwrap();
    let (p, _) = decode(Direction::ServerToClient, &b).unwrap();
    let Packet::DataPackage { recipe_id, data } = p else { panic!("{p:?}") };
    assert_eq!(recipe_id, 3);
    assert_eq!(recipe.decode_package(recipe_id, &data).unwrap(), values);
    // Same bytes from the client side (input package).
    let (p, _) = decode(Direction::ClientToServer, &b).unwrap();
    assert!(matches!(p, Packet::DataPackage { recipe_id: 3, .. }));
    // Each type alone, big-endian per element.
    for v in &values {
        let mut b = Vec::new();
        v.encode(&mut b);
        assert_eq!(Value::decode(v.rtde_type(), &b, "x").unwrap(), (*v, v.rtde_type().size()));
    }
    let mut b = Vec::new();
    Value::Vector6Int32([1, -1, 0, 0, 0, 0]).encode(&mut b);
    assert_eq!(&b[..8], &[0, 0, 0, 1, 0xff, 0xff, 0xff, 0xff]);
    // NaN survives bit for bit.
    let nan = f64::from_bits(0x7ff8_0000_dead_beef);
    let mut b = Vec::new();
    Value::Double(nan).encode(&mut b);
    let (v, _) = Value::decode(RtdeType::Double, &b, "x").unwrap();
    assert_eq!(v.as_f64().unwrap().to_bits(), nan.to_bits());
}

#[test]
fn wrong_data_length_is_an_error_naming_the_field() {
    let (recipe, values) = all_types_recipe();
    let mut b = Vec::new();
    recipe.encode_values(&values, &mut b).unwrap();
    for cut in [0, 1, b.len() / 2, b.len() - 1] {
        match recipe.decode_values(&b[..cut]) {
            Err(RtdeError::BadField { field, .. }) => assert!(field.starts_with('f'), "{field}"),
            other => panic!("cut {cut}: {other:?}"),
        }
    }
    b.push(0);
    assert!(matches!(recipe.decode_values(&b), Err(RtdeError::TrailingData { extra: 1, .. })));
}

//! Invariant checks shared by the fuzz target (`rtde/fuzz`), its stable
//! replay binary, and the proptest suite. Not part of the stable API.
//!
//! [`check_decode`] must never panic for any input; a panic is a bug (in
//! the decoder, or in an invariant below).

use crate::frame::FrameReader;
use crate::packet::{decode_versioned, encode_versioned, frame_len, Direction, Packet, PROTOCOL_V1, PROTOCOL_V2};
use crate::recipe::Recipe;
use crate::types::{RtdeType, Value};
use crate::RtdeError;

/// Recipes that data packages are decoded against.
pub fn recipes() -> Vec<Recipe> {
    let all: Vec<(String, RtdeType)> = RtdeType::ALL.iter().enumerate().map(|(i, t)| (format!("f{i}_{t}"), *t)).collect();
    vec![
        Recipe::new(1, vec![("timestamp".into(), RtdeType::Double), ("actual_q".into(), RtdeType::Vector6D), ("robot_mode".into(), RtdeType::Int32), ("runtime_state".into(), RtdeType::UInt32)]),
        Recipe::new(2, vec![("input_bit_register_64".into(), RtdeType::Bool)]),
        Recipe::new(3, all),
        Recipe::new(4, vec![]),
    ]
}

fn reencode(p: &Packet, version: u16) -> Option<Vec<u8>> {
    let mut v = Vec::new();
    encode_versioned(p, version, &mut v).ok().map(|_| v)
}

/// Runs every decoding path over `data` and checks the invariants.
pub fn check_decode(data: &[u8]) {
    let recipes = recipes();
    for dir in [Direction::ClientToServer, Direction::ServerToClient] {
        for version in [PROTOCOL_V1, PROTOCOL_V2] {
            check_one(dir, version, data, &recipes);
        }
        check_stream(dir, data, &recipes);
    }
    for ty in RtdeType::ALL {
        if let Ok((v, n)) = Value::decode(ty, data, "x") {
            assert_eq!(n, ty.size());
            let mut b = Vec::new();
            v.encode(&mut b);
            assert_eq!(b, data[..n]);
        }
    }
}

fn check_one(dir: Direction, version: u16, data: &[u8], recipes: &[Recipe]) {
    match decode_versioned(dir, version, data) {
        Ok((p, n)) => {
            assert!(n >= 3 && n <= data.len());
            assert_eq!(frame_len(data).ok(), Some(n));
            // Only the declared bytes matter.
            let (again, m) = decode_versioned(dir, version, &data[..n]).expect("prefix decodes");
            assert_eq!(m, n);
            assert_eq!(format!("{again:?}"), format!("{p:?}"));
            // What decodes and re-encodes must decode to the same bytes again.
            if let Some(b) = reencode(&p, version) {
                let (q, m) = decode_versioned(dir, version, &b).expect("re-encoded packet decodes");
                assert_eq!(m, b.len());
                assert_eq!(reencode(&q, version).as_deref(), Some(&b[..]));
            }
            if let Packet::DataPackage { recipe_id, data } = &p {
                for r in recipes {
                    if let Ok(values) = r.decode_values(data) {
                        assert_eq!(values.len(), r.len());
                        assert_eq!(data.len(), r.payload_len());
                        let mut b = Vec::new();
                        r.encode_values(&values, &mut b).expect("decoded values encode");
                        assert_eq!(&b, data);
                    }
                    let _ = r.decode_package(*recipe_id, data);
                }
            }
        }
        Err(RtdeError::Incomplete { needed }) => {
            assert!(needed > 0 && data.len() + needed <= crate::MAX_PACKET_LEN);
        }
        Err(RtdeError::SizeTooSmall { size }) => assert!(size < 3),
        Err(RtdeError::UnknownPacketType { byte }) => assert!(!crate::package_type::is_known(byte)),
        Err(RtdeError::Malformed { .. }) => {}
        Err(e) => panic!("unexpected decode error kind: {e:?}"),
    }
}

/// Feeds the bytes to a FrameReader whole and in chunks whose sizes come
/// from the data; both must yield the same sequence.
fn check_stream(dir: Direction, data: &[u8], recipes: &[Recipe]) {
    let whole = stream_results(dir, std::iter::once(data), recipes);
    let mut chunks = Vec::new();
    let mut rest = data;
    let mut i = 0usize;
    while !rest.is_empty() {
        let n = (usize::from(data[i % data.len()]) % 7 + 1).min(rest.len());
        chunks.push(&rest[..n]);
        rest = &rest[n..];
        i += 1;
    }
    let chunked = stream_results(dir, chunks.into_iter(), recipes);
    assert_eq!(whole, chunked);
}

fn stream_results<'a>(dir: Direction, chunks: impl Iterator<Item = &'a [u8]>, recipes: &[Recipe]) -> Vec<String> {
    let mut r = FrameReader::new(dir);
    let mut out = Vec::new();
    for c in chunks {
        r.push(c);
        loop {
            match r.next_packet() {
                Ok(Some(p)) => {
                    if let Packet::DataPackage { recipe_id, data } = &p {
                        for rc in recipes {
                            out.push(format!("{:?}", rc.decode_package(*recipe_id, data).map_err(|e| e.to_string())));
                        }
                    }
                    out.push(format!("{p:?}"));
                }
                Ok(None) => break,
                Err(RtdeError::FramingLost) => {
                    assert!(r.is_poisoned());
                    break;
                }
                Err(e) => out.push(e.to_string()),
            }
        }
    }
    out.push(format!("buffered {}", r.buffered()));
    out
}

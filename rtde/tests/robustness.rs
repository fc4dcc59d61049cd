//! Decoding never panics on truncated, garbage or oversized input
//! (proptest with a fixed seed), and the FrameReader copes with any
//! chunking of a valid stream.

mod common;

use common::*;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};
use rbfst_rtde::*;

fn config(cases: u32) -> Config {
    Config {
        cases,
        rng_seed: RngSeed::Fixed(0x5254_4445), // "RTDE"
        failure_persistence: None,
        ..Config::default()
    }
}

fn valid_stream() -> Vec<u8> {
    let mut b = Vec::new();
    for p in server_packets() {
        encode(&p, &mut b).unwrap();
    }
    b
}

/// Random bytes biased towards plausible headers.
fn framed_garbage() -> impl Strategy<Value = Vec<u8>> {
    let ty = prop_oneof![Just(b'V'), Just(b'v'), Just(b'M'), Just(b'U'), Just(b'O'), Just(b'I'), Just(b'S'), Just(b'P'), any::<u8>()];
    (0u16..80, ty, proptest::collection::vec(any::<u8>(), 0..90)).prop_map(|(size, ty, body)| {
        let mut v = size.to_be_bytes().to_vec();
        v.push(ty);
        v.extend(body);
        v
    })
}

proptest! {
    #![proptest_config(config(3000))]

    #[test]
    fn random_bytes_never_panic(data in proptest::collection::vec(any::<u8>(), 0..300)) {
        rbfst_rtde::fuzzing::check_decode(&data);
    }

    #[test]
    fn framed_garbage_never_panics(frames in proptest::collection::vec(framed_garbage(), 1..6)) {
        let data: Vec<u8> = frames.concat();
        rbfst_rtde::fuzzing::check_decode(&data);
    }
}

proptest! {
    #![proptest_config(config(300))]

    #[test]
    fn truncated_valid_stream(cut in 0usize..2000, flip in any::<(usize, u8)>()) {
        let mut b = valid_stream();
        let cut = cut % (b.len() + 1);
        b.truncate(cut);
        rbfst_rtde::fuzzing::check_decode(&b);
        if !b.is_empty() {
            let i = flip.0 % b.len();
            b[i] ^= flip.1;
            rbfst_rtde::fuzzing::check_decode(&b);
        }
    }

    #[test]
    fn any_chunking_of_a_valid_stream(sizes in proptest::collection::vec(1usize..64, 1..200)) {
        let b = valid_stream();
        let mut r = FrameReader::new(Direction::ServerToClient);
        let mut got = Vec::new();
        let mut pos = 0;
        let mut k = 0;
        while pos < b.len() {
            let n = sizes[k % sizes.len()].min(b.len() - pos);
            r.push(&b[pos..pos + n]);
            pos += n;
            k += 1;
            while let Some(p) = r.next_packet().unwrap() {
                got.push(p);
            }
        }
        prop_assert_eq!(got, server_packets());
        prop_assert_eq!(r.buffered(), 0);
    }
}

#[test]
fn oversized_and_extreme_inputs() {
    // Declared size 65535 but only a little data: Incomplete, no panic.
    let mut b = vec![0xff, 0xff, b'U', 1, 2, 3];
    assert!(matches!(decode(Direction::ServerToClient, &b), Err(RtdeError::Incomplete { needed }) if needed == 65535 - 6));
    // Full 65535-byte data package, with a megabyte of junk after it.
    b.resize(65535, 0xaa);
    b.extend(std::iter::repeat_n(0x55, 1 << 20));
    let (p, n) = decode(Direction::ServerToClient, &b).unwrap();
    assert_eq!(n, 65535);
    assert!(matches!(p, Packet::DataPackage { recipe_id: 1, ref data } if data.len() == 65531));
    // Every size below 3.
    for s in 0..3u16 {
        let h = [s.to_be_bytes()[0], s.to_be_bytes()[1], b'S'];
        assert!(matches!(decode(Direction::ClientToServer, &h), Err(RtdeError::SizeTooSmall { .. })));
    }
    // Every type byte, every direction, empty payload.
    for ty in 0..=255u8 {
        rbfst_rtde::fuzzing::check_decode(&[0, 3, ty]);
        rbfst_rtde::fuzzing::check_decode(&[0, 4, ty, 0]);
        rbfst_rtde::fuzzing::check_decode(&[0, 4, ty, 1, 0, 3]);
    }
    rbfst_rtde::fuzzing::check_decode(&b[..70000]);
}

#[test]
fn frame_reader_garbage_policy() {
    let mut r = FrameReader::new(Direction::ServerToClient);
    let mut good = Vec::new();
    encode(&Packet::StartAnswer { accepted: true }, &mut good).unwrap();
    // malformed payload with a sane size: skipped, stream goes on
    r.push(&[0, 6, b'S', 1, 2, 3]);
    r.push(&good);
    assert!(matches!(r.next_packet(), Err(RtdeError::Malformed { packet: "START", field: "end", .. })));
    assert_eq!(r.next_packet().unwrap(), Some(Packet::StartAnswer { accepted: true }));
    // size 0: framing lost until reset
    r.push(&[0, 0]);
    r.push(&good);
    let e = r.next_packet().unwrap_err();
    assert!(e.is_fatal(), "{e}");
    assert!(matches!(r.next_packet(), Err(RtdeError::FramingLost)));
    r.reset();
    r.push(&good);
    assert_eq!(r.next_packet().unwrap(), Some(Packet::StartAnswer { accepted: true }));
}

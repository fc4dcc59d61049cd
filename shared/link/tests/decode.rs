//! The decoder against any byte stream: frames or counted errors, never a panic, never a wrong
//! frame; frames survive noise around them, and a flipped bit is always refused.

use proptest::prelude::*;
use rbfst_link::{Decoded, Decoder, Frame, Hello, StateFrame, TorqueFrame, HELLO_LEN, MAX_FRAME_LEN, STATE_LEN, TORQUE_LEN};

fn frames_of(bytes: &[u8]) -> (Vec<Frame>, u32, Decoder) {
    let mut d = Decoder::new();
    let (mut out, mut crc) = (Vec::new(), 0);
    d.push_all(bytes, &mut |e| match e {
        Decoded::Frame(f) => out.push(f),
        Decoded::CrcError => crc += 1,
    });
    (out, crc, d)
}

fn encoded(f: &Frame) -> Vec<u8> {
    match f {
        Frame::State(s) => s.encode().to_vec(),
        Frame::Torque(t) => t.encode().to_vec(),
        Frame::Hello(h) => h.encode().to_vec(),
    }
}

fn any_f32() -> impl Strategy<Value = f32> {
    any::<u32>().prop_map(f32::from_bits)
}

fn any_frame() -> impl Strategy<Value = Frame> {
    let j = || proptest::array::uniform6(any_f32());
    prop_oneof![
        (any::<u32>(), any::<u32>(), j(), j(), any::<u32>()).prop_map(|(seq, tick, q, qd, flags)| Frame::State(StateFrame { seq, tick, q, qd, flags })),
        (any::<u32>(), any::<u32>(), j(), j(), any_f32(), any::<u32>(), any::<u32>())
            .prop_map(|(seq, tick, tau, s, weight_norm, flags, work_ticks)| Frame::Torque(TorqueFrame { seq, tick, tau, s, weight_norm, flags, work_ticks })),
        (any::<u32>(), any::<u32>(), any::<u32>(), any::<u32>()).prop_map(|(robot_hash, nodes, period_ns, firmware_flags)| Frame::Hello(Hello { robot_hash, nodes, period_ns, firmware_flags })),
    ]
}

#[test]
fn the_lengths_are_the_documented_ones() {
    assert_eq!((STATE_LEN, TORQUE_LEN, HELLO_LEN, MAX_FRAME_LEN), (68, 76, 32, 76));
}

#[test]
fn a_state_frame_round_trips_and_its_crc_is_crc32_iso_hdlc() {
    let f = StateFrame { seq: 7, tick: 5000, q: [0.1, -1.5, 0.2, -1.4, 0.0, 0.3], qd: [0.01; 6], flags: 1 << 3 };
    let b = f.encode();
    assert_eq!(&b[..4], &[0xA5, 0x5A, 1, 1]);
    assert_eq!(&b[4..8], &7u32.to_le_bytes());
    // CRC-32/ISO-HDLC's check value: "123456789" → 0xCBF43926.
    assert_eq!(rbfst_link::checksum(b"123456789"), 0xCBF4_3926);
    let (got, crc, d) = frames_of(&b);
    assert_eq!((got, crc), (vec![Frame::State(f)], 0));
    assert_eq!(d.stats().resyncs, 0);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    /// Any bytes: no panic, and whatever is accepted re-encodes to bytes that occur in the input.
    #[test]
    fn any_stream_gives_frames_or_counted_errors(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        let (got, _, d) = frames_of(&bytes);
        let s = d.stats();
        prop_assert_eq!(s.frames as usize, got.len());
        prop_assert!(s.bytes_discarded as usize <= bytes.len());
        for f in &got {
            let e = encoded(f);
            prop_assert!(bytes.windows(e.len()).any(|w| w == &e[..]), "accepted a frame that is not in the stream");
        }
    }

    /// Frames separated by noise: every frame comes out, in order, bit for bit (NaN payloads too).
    #[test]
    fn frames_survive_noise_between_them(
        frames in proptest::collection::vec(any_frame(), 1..8),
        noise in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 0..40), 8),
    ) {
        let mut bytes = Vec::new();
        for (f, n) in frames.iter().zip(&noise) {
            bytes.extend_from_slice(n);
            bytes.extend(encoded(f));
        }
        let (got, _, _) = frames_of(&bytes);
        let want: Vec<Vec<u8>> = frames.iter().map(encoded).collect();
        let got: Vec<Vec<u8>> = got.iter().map(encoded).collect();
        // Noise may itself hold a whole valid frame only by a CRC-32 collision; every sent
        // frame must be there, in order.
        let mut it = got.iter();
        for w in &want {
            prop_assert!(it.any(|g| g == w), "a frame was lost in the noise");
        }
    }

    /// One flipped bit anywhere in a frame: that frame is never accepted, and the next one is
    /// (once a frame's length of further bytes has come: a flipped kind byte makes the decoder
    /// wait for the longer frame it names before its CRC refuses it).
    #[test]
    fn a_flipped_bit_is_refused_and_the_next_frame_accepted(a in any_frame(), b in any_frame(), bit in 0usize..(8 * 76)) {
        let mut first = encoded(&a);
        let bit = bit % (8 * first.len());
        first[bit / 8] ^= 1 << (bit % 8);
        let mut bytes = first.clone();
        bytes.extend(encoded(&b));
        bytes.extend([0u8; MAX_FRAME_LEN]);
        let (got, crc, d) = frames_of(&bytes);
        let got: Vec<Vec<u8>> = got.iter().map(encoded).collect();
        prop_assert!(!got.contains(&encoded(&a)) || encoded(&a) == encoded(&b));
        prop_assert_eq!(got.last(), Some(&encoded(&b)));
        // A flip in the start bytes, version or kind is a resync; elsewhere a CRC error.
        prop_assert!(crc >= 1 || d.stats().resyncs >= 1);
    }

    /// Truncated frames (a byte lost on the wire) do not hide the frame after them.
    #[test]
    fn a_lost_byte_costs_one_frame_at_most(a in any_frame(), b in any_frame(), c in any_frame(), lost in 0usize..76) {
        let mut first = encoded(&a);
        first.remove(lost % first.len());
        let mut bytes = first;
        bytes.extend(encoded(&b));
        bytes.extend(encoded(&c));
        let (got, _, _) = frames_of(&bytes);
        let got: Vec<Vec<u8>> = got.iter().map(encoded).collect();
        prop_assert!(got.ends_with(&[encoded(&b), encoded(&c)]) || got.ends_with(&[encoded(&c)]) && got.len() <= 2);
    }
}

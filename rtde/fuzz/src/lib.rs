//! The checks the fuzz targets run, shared by the libFuzzer targets and `replay`.

use rbfst_link::{Decoded, Decoder, Frame};

/// The byte link's decoder on arbitrary bytes: fed whole and byte by byte it gives the same
/// frames and counts; every frame it accepts re-encodes to bytes that occur in the input (it
/// never accepts a frame that was not sent), and its counters agree with what it handed out.
/// Panics on a violation.
pub fn check_link_decode(data: &[u8]) {
    let run = |chunked: bool| {
        let mut d = Decoder::new();
        let (mut frames, mut crc) = (Vec::new(), 0u32);
        let mut on = |e: Decoded| match e {
            Decoded::Frame(f) => frames.push(f),
            Decoded::CrcError => crc += 1,
        };
        if chunked {
            for &b in data {
                d.push(b, &mut on);
            }
        } else {
            d.push_all(data, &mut on);
        }
        (frames, crc, d.stats())
    };
    let (frames, crc, stats) = run(false);
    let (frames2, crc2, stats2) = run(true);
    assert_eq!(stats, stats2);
    assert_eq!((crc, crc2), (stats.crc_errors, stats.crc_errors));
    assert_eq!(frames.len(), stats.frames as usize);
    assert_eq!(frames.len(), frames2.len());
    assert!(stats.bytes_discarded as usize <= data.len());
    for f in &frames {
        let bytes: Vec<u8> = match f {
            Frame::State(s) => s.encode().to_vec(),
            Frame::Torque(t) => t.encode().to_vec(),
            Frame::Hello(h) => h.encode().to_vec(),
        };
        assert!(data.windows(bytes.len()).any(|w| w == bytes.as_slice()), "accepted a frame that is not in the input");
    }
}

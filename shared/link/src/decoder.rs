//! The resynchronising decoder: bytes in, frames or counted errors out, in a fixed buffer of
//! one frame. Any byte stream is safe to feed; a frame is accepted only whole, of this layout
//! version, with its CRC.

use crate::{checksum, Frame, Kind, CRC_LEN, LAYOUT_VERSION, MAX_FRAME_LEN, START};

/// What a byte completed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Decoded {
    /// A whole frame whose CRC holds.
    Frame(Frame),
    /// A frame-shaped run of bytes (start, version, kind, length) whose CRC does not hold: the
    /// decoder drops its first byte and searches the rest for a start.
    CrcError,
}

/// The decoder's counters since [`Decoder::new`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DecoderStats {
    /// Frames accepted.
    pub frames: u32,
    /// Frames refused by their CRC.
    pub crc_errors: u32,
    /// Times the decoder lost the frame alignment and searched for the next start (garbage
    /// before the first frame, after a CRC error, or between frames).
    pub resyncs: u32,
    /// Bytes dropped while searching.
    pub bytes_discarded: u32,
}

/// Where the buffered bytes stand.
enum Check {
    /// A frame may start here: more bytes needed.
    Need,
    /// No frame starts at the first byte.
    NoStart,
    /// A whole frame of this kind is buffered.
    Whole(Kind),
}

/// Byte-at-a-time frame decoder. `push` is real-time safe: no allocation, and bounded work
/// (at most one frame's length of shifts per byte).
#[derive(Clone, Debug)]
pub struct Decoder {
    buf: [u8; MAX_FRAME_LEN],
    len: usize,
    /// The last byte consumed ended a frame (or nothing has been dropped yet).
    aligned: bool,
    stats: DecoderStats,
}

impl Default for Decoder {
    fn default() -> Self {
        Self::new()
    }
}

impl Decoder {
    /// An empty decoder. Not real-time relevant.
    pub const fn new() -> Self {
        Decoder { buf: [0; MAX_FRAME_LEN], len: 0, aligned: true, stats: DecoderStats { frames: 0, crc_errors: 0, resyncs: 0, bytes_discarded: 0 } }
    }

    /// Bytes buffered towards the next frame (0: the next byte may start one). Real-time safe.
    pub fn buffered(&self) -> usize {
        self.len
    }

    /// The counters so far. Real-time safe.
    pub fn stats(&self) -> DecoderStats {
        self.stats
    }

    /// Feeds one byte; `on` receives each frame or CRC error the byte completes (after a CRC
    /// error the rest of the buffer is searched again, so one byte may complete both). Real-time
    /// safe.
    pub fn push(&mut self, byte: u8, on: &mut impl FnMut(Decoded)) {
        self.buf[self.len] = byte;
        self.len += 1;
        loop {
            match self.check() {
                Check::Need => return,
                Check::NoStart => self.discard(),
                Check::Whole(kind) => {
                    let n = kind.frame_len();
                    let mut crc = [0u8; CRC_LEN];
                    crc.copy_from_slice(&self.buf[n - CRC_LEN..n]);
                    if u32::from_le_bytes(crc) == checksum(&self.buf[2..n - CRC_LEN]) {
                        let f = Frame::parse(kind, &self.buf[..n]);
                        self.stats.frames += 1;
                        // Bytes after the frame (left by a search) stay: they may hold more.
                        self.buf.copy_within(n..self.len, 0);
                        self.len -= n;
                        self.aligned = true;
                        on(Decoded::Frame(f));
                    } else {
                        self.stats.crc_errors += 1;
                        on(Decoded::CrcError);
                        self.discard();
                    }
                }
            }
        }
    }

    /// Feeds every byte of `bytes` ([`Self::push`]). Real-time safe.
    pub fn push_all(&mut self, bytes: &[u8], on: &mut impl FnMut(Decoded)) {
        for &b in bytes {
            self.push(b, on);
        }
    }

    /// Does a frame start at the first buffered byte, and is it whole?
    fn check(&self) -> Check {
        let b = &self.buf[..self.len];
        let prefix = [START[0], START[1], LAYOUT_VERSION];
        for (i, &want) in prefix.iter().enumerate() {
            match b.get(i) {
                None => return Check::Need,
                Some(&x) if x != want => return Check::NoStart,
                Some(_) => {}
            }
        }
        let Some(&k) = b.get(3) else { return Check::Need };
        match Kind::from_byte(k) {
            None => Check::NoStart,
            Some(kind) if b.len() < kind.frame_len() => Check::Need,
            Some(kind) => Check::Whole(kind),
        }
    }

    /// Drops the first buffered byte (no frame starts there).
    fn discard(&mut self) {
        self.buf.copy_within(1..self.len, 0);
        self.len -= 1;
        self.stats.bytes_discarded += 1;
        if self.aligned {
            self.aligned = false;
            self.stats.resyncs += 1;
        }
    }
}

//! Streaming reassembly of RTDE packets from TCP reads.
//!
//! # Recovery policy
//!
//! RTDE has no sync marker, so the only thing that locates the next packet
//! is the size field of the current one.
//!
//! * A frame whose size field is sane (≥ 3) but whose type byte is unknown
//!   or whose payload is malformed is **consumed whole** and its error is
//!   returned once; the next call goes on with the following frame. Such
//!   errors are not [`RtdeError::is_fatal`].
//! * A size field below 3 means the framing is lost: the error
//!   ([`RtdeError::SizeTooSmall`]) is returned, the reader is *poisoned*, and
//!   every later call returns [`RtdeError::FramingLost`] until
//!   [`FrameReader::reset`] (which drops all buffered bytes). The caller
//!   should close the connection; that is what [`crate::RtdeClient`] does.
//!
//! Memory is bounded by what the caller pushes and does not drain; the
//! largest complete frame is 65535 bytes.

use std::io::{self, Read};

use crate::error::RtdeError;
use crate::packet::{decode_payload, frame_len, Direction, Packet, HEADER_LEN, PROTOCOL_V2};

/// Accumulates bytes and yields complete packets.
#[derive(Debug, Clone)]
pub struct FrameReader {
    dir: Direction,
    version: u16,
    /// Storage; valid bytes are `buf[start..end]`, the rest is scratch so
    /// that reads need no zero-filling.
    buf: Vec<u8>,
    start: usize,
    end: usize,
    poisoned: bool,
}

/// Free space guaranteed before each `read_from` call.
const READ_CHUNK: usize = 16 * 1024;

impl FrameReader {
    /// A reader for packets sent in direction `dir`, protocol v2 layouts.
    pub fn new(dir: Direction) -> FrameReader {
        FrameReader { dir, version: PROTOCOL_V2, buf: Vec::new(), start: 0, end: 0, poisoned: false }
    }

    /// Switches the layouts used for later packets (after negotiation).
    pub fn set_protocol_version(&mut self, version: u16) {
        self.version = version;
    }

    /// The protocol version used for decoding.
    pub fn protocol_version(&self) -> u16 {
        self.version
    }

    /// Direction this reader decodes.
    pub fn direction(&self) -> Direction {
        self.dir
    }

    /// Appends received bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        self.make_room(bytes.len());
        self.buf[self.end..self.end + bytes.len()].copy_from_slice(bytes);
        self.end += bytes.len();
    }

    /// Performs one `read` on `r` into the buffer (up to 16 KiB). Returns
    /// the byte count (0 = end of stream); errors, including timeouts
    /// (`WouldBlock` / `TimedOut`), are passed through untouched.
    pub fn read_from<R: Read + ?Sized>(&mut self, r: &mut R) -> io::Result<usize> {
        self.make_room(READ_CHUNK);
        let n = r.read(&mut self.buf[self.end..self.end + READ_CHUNK])?;
        self.end += n.min(READ_CHUNK);
        Ok(n)
    }

    /// Bytes buffered and not yet returned as packets.
    pub fn buffered(&self) -> usize {
        self.end - self.start
    }

    /// True after a size field below 3 was seen.
    pub fn is_poisoned(&self) -> bool {
        self.poisoned
    }

    /// Drops every buffered byte and clears the poisoned state.
    pub fn reset(&mut self) {
        self.start = 0;
        self.end = 0;
        self.poisoned = false;
    }

    /// The next complete frame as raw bytes (header included), without
    /// decoding its payload. `Ok(None)` when more bytes are needed.
    pub fn next_frame(&mut self) -> Result<Option<&[u8]>, RtdeError> {
        if self.poisoned {
            return Err(RtdeError::FramingLost);
        }
        let avail = &self.buf[self.start..self.end];
        let size = match frame_len(avail) {
            Ok(s) => s,
            Err(RtdeError::Incomplete { .. }) => return Ok(None),
            Err(e) => {
                self.poisoned = true;
                return Err(e);
            }
        };
        if avail.len() < size {
            return Ok(None);
        }
        let s = self.start;
        self.start += size;
        Ok(Some(&self.buf[s..s + size]))
    }

    /// The next complete packet, `Ok(None)` when more bytes are needed. See
    /// the module docs for what happens after an error.
    pub fn next_packet(&mut self) -> Result<Option<Packet>, RtdeError> {
        let (dir, version) = (self.dir, self.version);
        match self.next_frame()? {
            None => Ok(None),
            Some(frame) => decode_payload(dir, version, frame[2], &frame[HEADER_LEN..]).map(Some),
        }
    }

    /// Ensures `n` free bytes after `end`, moving live bytes to the front
    /// when that is cheaper than growing.
    fn make_room(&mut self, n: usize) {
        if self.start == self.end {
            self.start = 0;
            self.end = 0;
        }
        if self.buf.len() - self.end >= n {
            return;
        }
        if self.start > 0 {
            self.buf.copy_within(self.start..self.end, 0);
            self.end -= self.start;
            self.start = 0;
        }
        if self.buf.len() - self.end < n {
            self.buf.resize(self.end + n, 0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::packet::encode;

    fn stream() -> (Vec<u8>, Vec<Packet>) {
        let pkts = vec![Packet::StartAnswer { accepted: true }, Packet::DataPackage { recipe_id: 1, data: (0..200).collect() }, Packet::PauseAnswer { accepted: false }];
        let mut b = Vec::new();
        for p in &pkts {
            encode(p, &mut b).unwrap();
        }
        (b, pkts)
    }

    #[test]
    fn byte_by_byte_and_all_at_once() {
        let (b, pkts) = stream();
        let mut r = FrameReader::new(Direction::ServerToClient);
        let mut got = Vec::new();
        for byte in &b {
            r.push(std::slice::from_ref(byte));
            while let Some(p) = r.next_packet().unwrap() {
                got.push(p);
            }
        }
        assert_eq!(got, pkts);
        r.push(&b);
        got.clear();
        while let Some(p) = r.next_packet().unwrap() {
            got.push(p);
        }
        assert_eq!(got, pkts);
        assert_eq!(r.buffered(), 0);
    }

    #[test]
    fn bad_frame_is_skipped_and_size_below_3_poisons() {
        let mut r = FrameReader::new(Direction::ServerToClient);
        r.push(&[0, 5, b'X', 1, 2]); // unknown type, sane size
        r.push(&[0, 4, b'S', 1]);
        assert!(matches!(r.next_packet(), Err(RtdeError::UnknownPacketType { byte: b'X' })));
        assert_eq!(r.next_packet().unwrap(), Some(Packet::StartAnswer { accepted: true }));
        r.push(&[0, 1, b'S', 0, 4, b'S', 1]);
        assert!(matches!(r.next_packet(), Err(RtdeError::SizeTooSmall { size: 1 })));
        assert!(matches!(r.next_packet(), Err(RtdeError::FramingLost)));
        r.reset();
        r.push(&[0, 4, b'S', 1]);
        assert_eq!(r.next_packet().unwrap(), Some(Packet::StartAnswer { accepted: true }));
    }
}

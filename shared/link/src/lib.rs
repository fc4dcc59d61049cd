//! The frames of a byte link (a UART, a CAN-FD or USB-CDC stream) between the plant and a
//! controller on a microcontroller: fixed-size, little-endian, CRC-32 protected, and a
//! resynchronising decoder that never allocates. Shared by the firmware and the host.
//!
//! One frame (docs/mcu.md, "closing the loop"):
//!
//! ```text
//! offset  size  field
//!      0     2  start bytes 0xA5 0x5A
//!      2     1  layout version (LAYOUT_VERSION)
//!      3     1  kind: 1 state, 2 torque, 3 hello
//!      4     4  seq  (u32: the state's sequence number; a torque carries the seq it answers)
//!      8     4  tick (u32: the plant's tick k, t = k x period)
//!     12     P  payload (f32 and u32, little-endian; P by kind)
//!   12+P     4  CRC-32/ISO-HDLC of bytes 2 .. 12+P (everything after the start bytes)
//! ```
#![no_std]

mod decoder;
mod frame;

pub use decoder::{Decoded, Decoder, DecoderStats};
pub use frame::{Frame, Hello, Kind, StateFrame, TorqueFrame};

/// Joints per arm.
pub const NJ: usize = 6;
/// The two start bytes of every frame.
pub const START: [u8; 2] = [0xA5, 0x5A];
/// Version of the frame layout; a frame of another version is not accepted.
pub const LAYOUT_VERSION: u8 = 1;
/// Bytes before the payload: start (2), version (1), kind (1), seq (4), tick (4).
pub const HEADER_LEN: usize = 12;
/// Bytes of the CRC after the payload.
pub const CRC_LEN: usize = 4;
/// Bytes of a state frame: q[6], qd[6] (f32, rad and rad/s), flags (u32).
pub const STATE_LEN: usize = HEADER_LEN + 4 * (2 * NJ + 1) + CRC_LEN;
/// Bytes of a torque frame: tau[6] (N m), s[6] (rad/s), ||W||_F (f32), flags, work ticks (u32).
pub const TORQUE_LEN: usize = HEADER_LEN + 4 * (2 * NJ + 3) + CRC_LEN;
/// Bytes of a hello frame: robot hash, RBF nodes, period (ns), firmware flags (u32).
pub const HELLO_LEN: usize = HEADER_LEN + 4 * 4 + CRC_LEN;
/// The longest frame.
pub const MAX_FRAME_LEN: usize = TORQUE_LEN;

/// CRC-32/ISO-HDLC (the Ethernet and zlib CRC), table-driven (1 KiB).
const CRC32: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

/// The CRC of a frame's bytes after the start bytes, up to the CRC field. Real-time safe.
pub fn checksum(bytes: &[u8]) -> u32 {
    CRC32.checksum(bytes)
}

/// FNV-1a of an arm's name: the hello frame's robot hash, so that the plant refuses a
/// firmware built for another arm. Real-time safe.
pub const fn robot_hash(name: &str) -> u32 {
    let b = name.as_bytes();
    let mut h: u32 = 0x811c_9dc5;
    let mut i = 0;
    while i < b.len() {
        h = (h ^ b[i] as u32).wrapping_mul(0x0100_0193);
        i += 1;
    }
    h
}

/// Bits of a torque frame's `flags` above the core's (`rbfst_controller::controller::flags`,
/// bits 0..8) and below the samples' wait window (bits 16..31): what the firmware's link layer
/// did. The plant maps the core's bits to its torque sample's (`torque_flags::from_core`).
pub mod link_flags {
    /// The firmware sent the safe torque because the state frame did not come (its watchdog:
    /// 1.5 periods after the previous one).
    pub const MISSING_STATE: u32 = 1 << 9;
    /// The firmware sent the safe torque because a frame failed its CRC.
    pub const BAD_FRAME: u32 = 1 << 10;
}

/// The bits of a state frame's `flags` the firmware reads: the same values as the plant's
/// `rbfst_wire::state_flags` (a test checks), here because the firmware cannot depend on it.
pub mod state_flags {
    /// The plant waits for the answer to this state (no deadline): no watchdog.
    pub const LOCKSTEP: u32 = 1 << 3;
    /// The last state of the run: the firmware answers nothing more, reports and stops.
    pub const END_OF_RUN: u32 = 1 << 5;
}

//! The three frames and their encoding to fixed-size byte arrays.

use crate::{checksum, CRC_LEN, HEADER_LEN, HELLO_LEN, LAYOUT_VERSION, NJ, START, STATE_LEN, TORQUE_LEN};

/// A frame's kind (byte 3).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Kind {
    /// Plant → controller: the measured state.
    State = 1,
    /// Controller → plant: the torque answering a state.
    Torque = 2,
    /// Controller → plant, once at boot: who it is.
    Hello = 3,
}

impl Kind {
    /// The kind of byte 3, if it is one.
    pub fn from_byte(b: u8) -> Option<Kind> {
        match b {
            1 => Some(Kind::State),
            2 => Some(Kind::Torque),
            3 => Some(Kind::Hello),
            _ => None,
        }
    }
    /// Its frame's length, bytes.
    pub fn frame_len(self) -> usize {
        match self {
            Kind::State => STATE_LEN,
            Kind::Torque => TORQUE_LEN,
            Kind::Hello => HELLO_LEN,
        }
    }
}

/// Plant → controller: state k.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StateFrame {
    /// Sequence number.
    pub seq: u32,
    /// Tick k.
    pub tick: u32,
    /// Joint positions, rad.
    pub q: [f32; NJ],
    /// Joint velocities, rad/s.
    pub qd: [f32; NJ],
    /// The plant's state flags (`rbfst_wire::state_flags`: lockstep, end of run, ...).
    pub flags: u32,
}

/// Controller → plant: the torque answering the state `seq`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TorqueFrame {
    /// The seq of the state it answers.
    pub seq: u32,
    /// That state's tick.
    pub tick: u32,
    /// Joint torques, N m.
    pub tau: [f32; NJ],
    /// Sliding variable of eq. (4), rad/s.
    pub s: [f32; NJ],
    /// ||W||_F after the step.
    pub weight_norm: f32,
    /// The core's flags (bits 0..8) and the link's ([`crate::link_flags`]).
    pub flags: u32,
    /// The firmware's work for this frame (step and encode), ticks of the board's 25 MHz clock (40 ns).
    pub work_ticks: u32,
}

/// Controller → plant at boot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Hello {
    /// [`crate::robot_hash`] of the arm the firmware's model is of.
    pub robot_hash: u32,
    /// RBF nodes N.
    pub nodes: u32,
    /// The control period the firmware was built for, ns.
    pub period_ns: u32,
    /// Firmware flags (bit 0: built with the M4F kernels).
    pub firmware_flags: u32,
}

/// A decoded frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Frame {
    /// A state frame.
    State(StateFrame),
    /// A torque frame.
    Torque(TorqueFrame),
    /// A hello frame.
    Hello(Hello),
}

/// Little-endian writer into a frame buffer.
struct Put<'a> {
    buf: &'a mut [u8],
    at: usize,
}

impl Put<'_> {
    fn u32(&mut self, x: u32) -> &mut Self {
        self.buf[self.at..self.at + 4].copy_from_slice(&x.to_le_bytes());
        self.at += 4;
        self
    }
    fn f32s(&mut self, xs: &[f32]) -> &mut Self {
        for x in xs {
            self.u32(x.to_bits());
        }
        self
    }
}

/// Little-endian reader of a checked frame.
struct Get<'a> {
    buf: &'a [u8],
    at: usize,
}

impl Get<'_> {
    fn u32(&mut self) -> u32 {
        let mut b = [0u8; 4];
        b.copy_from_slice(&self.buf[self.at..self.at + 4]);
        self.at += 4;
        u32::from_le_bytes(b)
    }
    fn f32(&mut self) -> f32 {
        f32::from_bits(self.u32())
    }
    fn joints(&mut self) -> [f32; NJ] {
        core::array::from_fn(|_| self.f32())
    }
}

/// Writes the header of `kind`, lets `payload` write the payload, then the CRC.
fn encode<const L: usize>(kind: Kind, seq: u32, tick: u32, payload: impl FnOnce(&mut Put)) -> [u8; L] {
    let mut buf = [0u8; L];
    buf[..2].copy_from_slice(&START);
    buf[2] = LAYOUT_VERSION;
    buf[3] = kind as u8;
    let mut p = Put { buf: &mut buf, at: 4 };
    p.u32(seq).u32(tick);
    payload(&mut p);
    debug_assert_eq!(p.at, L - CRC_LEN);
    let crc = checksum(&buf[2..L - CRC_LEN]);
    buf[L - CRC_LEN..].copy_from_slice(&crc.to_le_bytes());
    buf
}

impl StateFrame {
    /// Its bytes. Real-time safe.
    pub fn encode(&self) -> [u8; STATE_LEN] {
        encode(Kind::State, self.seq, self.tick, |p| {
            p.f32s(&self.q).f32s(&self.qd).u32(self.flags);
        })
    }
}

impl TorqueFrame {
    /// Its bytes. Real-time safe.
    pub fn encode(&self) -> [u8; TORQUE_LEN] {
        encode(Kind::Torque, self.seq, self.tick, |p| {
            p.f32s(&self.tau).f32s(&self.s).f32s(&[self.weight_norm]).u32(self.flags).u32(self.work_ticks);
        })
    }
}

impl Hello {
    /// Its bytes (seq and tick 0). Not real-time relevant.
    pub fn encode(&self) -> [u8; HELLO_LEN] {
        encode(Kind::Hello, 0, 0, |p| {
            p.u32(self.robot_hash).u32(self.nodes).u32(self.period_ns).u32(self.firmware_flags);
        })
    }
}

impl Frame {
    /// The frame of `bytes`, a whole frame whose start bytes, version, kind, length and CRC
    /// the decoder has checked.
    pub(crate) fn parse(kind: Kind, bytes: &[u8]) -> Frame {
        let mut g = Get { buf: bytes, at: 4 };
        let (seq, tick) = (g.u32(), g.u32());
        debug_assert_eq!(g.at, HEADER_LEN);
        match kind {
            Kind::State => Frame::State(StateFrame { seq, tick, q: g.joints(), qd: g.joints(), flags: g.u32() }),
            Kind::Torque => Frame::Torque(TorqueFrame { seq, tick, tau: g.joints(), s: g.joints(), weight_norm: g.f32(), flags: g.u32(), work_ticks: g.u32() }),
            Kind::Hello => Frame::Hello(Hello { robot_hash: g.u32(), nodes: g.u32(), period_ns: g.u32(), firmware_flags: g.u32() }),
        }
    }
}

//! RTDE packets: header, every package type in both directions, encode and
//! decode.
//!
//! Wire format: `u16 size` (big-endian, **including** the 3-byte header),
//! `u8 type`, payload. The same type byte carries different payloads from
//! client to server and from server to client, so decoding takes a
//! [`Direction`]. Protocol versions 1 and 2 differ in `TEXT_MESSAGE` and in
//! `SETUP_OUTPUTS` (v2 adds the frequency to the request and the recipe id
//! to the answer), so there is a version-aware variant of decode
//! ([`decode_versioned`]); [`decode`] assumes version 2.
//!
//! Decoding never panics, never looks at bytes past the declared size, and
//! rejects trailing bytes inside a packet whose payload has a fixed layout.

use crate::error::RtdeError;
use crate::types::FieldType;

/// RTDE protocol version 1 (CB3 before 3.4-ish; no recipe ids on outputs).
pub const PROTOCOL_V1: u16 = 1;
/// RTDE protocol version 2 (current controllers).
pub const PROTOCOL_V2: u16 = 2;
/// The RTDE TCP port.
pub const RTDE_PORT: u16 = 30004;
/// Size of the header (`u16 size`, `u8 type`).
pub const HEADER_LEN: usize = 3;
/// Largest packet the u16 size field can describe.
pub const MAX_PACKET_LEN: usize = u16::MAX as usize;

/// The package type bytes.
pub mod package_type {
    /// `'V'` REQUEST_PROTOCOL_VERSION
    pub const REQUEST_PROTOCOL_VERSION: u8 = b'V';
    /// `'v'` GET_URCONTROL_VERSION
    pub const GET_URCONTROL_VERSION: u8 = b'v';
    /// `'M'` TEXT_MESSAGE
    pub const TEXT_MESSAGE: u8 = b'M';
    /// `'U'` DATA_PACKAGE
    pub const DATA_PACKAGE: u8 = b'U';
    /// `'O'` CONTROL_PACKAGE_SETUP_OUTPUTS
    pub const SETUP_OUTPUTS: u8 = b'O';
    /// `'I'` CONTROL_PACKAGE_SETUP_INPUTS
    pub const SETUP_INPUTS: u8 = b'I';
    /// `'S'` CONTROL_PACKAGE_START
    pub const START: u8 = b'S';
    /// `'P'` CONTROL_PACKAGE_PAUSE
    pub const PAUSE: u8 = b'P';

    /// Whether `b` is one of the types above.
    pub const fn is_known(b: u8) -> bool {
        matches!(b, b'V' | b'v' | b'M' | b'U' | b'O' | b'I' | b'S' | b'P')
    }
}

/// Who sent the bytes being decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Direction {
    /// Requests and input data, client → controller.
    ClientToServer,
    /// Answers, output data and messages, controller → client.
    ServerToClient,
}

/// URControl version as answered to `GET_URCONTROL_VERSION`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct ControllerVersion {
    /// 3 for CB3, 5 for e-Series, 10 for PolyScope X controllers.
    pub major: u32,
    /// Minor.
    pub minor: u32,
    /// Bugfix.
    pub bugfix: u32,
    /// Build.
    pub build: u32,
}

impl ControllerVersion {
    /// Builds a version.
    pub const fn new(major: u32, minor: u32, bugfix: u32, build: u32) -> Self {
        ControllerVersion { major, minor, bugfix, build }
    }
}

impl std::fmt::Display for ControllerVersion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}.{}.{}.{}", self.major, self.minor, self.bugfix, self.build)
    }
}

/// Warning level of a `TEXT_MESSAGE`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MessageLevel {
    /// 0
    Exception,
    /// 1
    Error,
    /// 2
    Warning,
    /// 3
    Info,
    /// Any other byte, kept as is.
    Other(u8),
}

impl MessageLevel {
    /// The wire byte.
    pub const fn to_u8(self) -> u8 {
        match self {
            MessageLevel::Exception => 0,
            MessageLevel::Error => 1,
            MessageLevel::Warning => 2,
            MessageLevel::Info => 3,
            MessageLevel::Other(b) => b,
        }
    }

    /// From the wire byte.
    pub const fn from_u8(b: u8) -> Self {
        match b {
            0 => MessageLevel::Exception,
            1 => MessageLevel::Error,
            2 => MessageLevel::Warning,
            3 => MessageLevel::Info,
            b => MessageLevel::Other(b),
        }
    }
}

/// A `TEXT_MESSAGE`. In protocol v1 there is no source (decoded as `""`).
///
/// Text is decoded lossily (invalid UTF-8 becomes U+FFFD): a log line from
/// the controller is never worth failing over.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TextMessage {
    /// Level.
    pub level: MessageLevel,
    /// Message text (at most 255 bytes in v2).
    pub message: String,
    /// Source, e.g. `"RTDE"` (at most 255 bytes; absent in v1).
    pub source: String,
}

/// One RTDE package, either direction.
///
/// Variants are grouped by who sends them; [`Packet::TextMessage`] and
/// [`Packet::DataPackage`] are sent by both sides.
#[derive(Debug, Clone, PartialEq)]
pub enum Packet {
    // ---- client → server ----
    /// `'V'` u16 protocol version.
    RequestProtocolVersion {
        /// Version asked for.
        version: u16,
    },
    /// `'v'`, empty payload.
    GetUrControlVersion,
    /// `'O'` v2: f64 frequency, then comma-separated names. `frequency: None`
    /// encodes / decodes the v1 layout (names only).
    SetupOutputs {
        /// Output frequency in Hz (v2 only).
        frequency: Option<f64>,
        /// Variable names in recipe order.
        variables: Vec<String>,
    },
    /// `'I'` comma-separated names.
    SetupInputs {
        /// Variable names in recipe order.
        variables: Vec<String>,
    },
    /// `'S'`, empty payload.
    Start,
    /// `'P'`, empty payload.
    Pause,

    // ---- server → client ----
    /// `'V'` u8 accepted.
    ProtocolVersionAnswer {
        /// 1 = accepted.
        accepted: bool,
    },
    /// `'v'` u32 major, minor, bugfix, build.
    UrControlVersion(ControllerVersion),
    /// `'O'` v2: u8 output recipe id, comma-separated types. `recipe_id:
    /// None` is the v1 layout (types only).
    SetupOutputsAnswer {
        /// Output recipe id (v2 only).
        recipe_id: Option<u8>,
        /// One entry per requested name.
        types: Vec<FieldType>,
    },
    /// `'I'` u8 input recipe id, comma-separated types.
    SetupInputsAnswer {
        /// Input recipe id; 0 = refused.
        recipe_id: u8,
        /// One entry per requested name.
        types: Vec<FieldType>,
    },
    /// `'S'` u8 accepted.
    StartAnswer {
        /// 1 = accepted.
        accepted: bool,
    },
    /// `'P'` u8 accepted.
    PauseAnswer {
        /// 1 = accepted.
        accepted: bool,
    },

    // ---- both ----
    /// `'M'`.
    TextMessage(TextMessage),
    /// `'U'` u8 recipe id, then the fields; decode them with
    /// [`crate::Recipe::decode_values`].
    DataPackage {
        /// Recipe id.
        recipe_id: u8,
        /// Field bytes after the recipe id.
        data: Vec<u8>,
    },
}

impl Packet {
    /// The type byte.
    pub fn type_byte(&self) -> u8 {
        use package_type::*;
        match self {
            Packet::RequestProtocolVersion { .. } | Packet::ProtocolVersionAnswer { .. } => REQUEST_PROTOCOL_VERSION,
            Packet::GetUrControlVersion | Packet::UrControlVersion(_) => GET_URCONTROL_VERSION,
            Packet::SetupOutputs { .. } | Packet::SetupOutputsAnswer { .. } => SETUP_OUTPUTS,
            Packet::SetupInputs { .. } | Packet::SetupInputsAnswer { .. } => SETUP_INPUTS,
            Packet::Start | Packet::StartAnswer { .. } => START,
            Packet::Pause | Packet::PauseAnswer { .. } => PAUSE,
            Packet::TextMessage(_) => TEXT_MESSAGE,
            Packet::DataPackage { .. } => DATA_PACKAGE,
        }
    }

    /// Who sends this variant; `None` for the ones both sides send.
    pub fn direction(&self) -> Option<Direction> {
        match self {
            Packet::RequestProtocolVersion { .. } | Packet::GetUrControlVersion | Packet::SetupOutputs { .. } | Packet::SetupInputs { .. } | Packet::Start | Packet::Pause => {
                Some(Direction::ClientToServer)
            }
            Packet::ProtocolVersionAnswer { .. }
            | Packet::UrControlVersion(_)
            | Packet::SetupOutputsAnswer { .. }
            | Packet::SetupInputsAnswer { .. }
            | Packet::StartAnswer { .. }
            | Packet::PauseAnswer { .. } => Some(Direction::ServerToClient),
            Packet::TextMessage(_) | Packet::DataPackage { .. } => None,
        }
    }

    /// Short name of the package type, for messages.
    pub fn kind(&self) -> &'static str {
        type_name(self.type_byte())
    }
}

/// Name of a package type byte, `"UNKNOWN"` for others.
pub fn type_name(b: u8) -> &'static str {
    match b {
        b'V' => "REQUEST_PROTOCOL_VERSION",
        b'v' => "GET_URCONTROL_VERSION",
        b'M' => "TEXT_MESSAGE",
        b'U' => "DATA_PACKAGE",
        b'O' => "SETUP_OUTPUTS",
        b'I' => "SETUP_INPUTS",
        b'S' => "START",
        b'P' => "PAUSE",
        _ => "UNKNOWN",
    }
}

// ------------------------------------------------------------------ encode

/// Encodes `packet` (protocol v2 layout for `TEXT_MESSAGE`) and appends it
/// to `out`. On error nothing is appended.
pub fn encode(packet: &Packet, out: &mut Vec<u8>) -> Result<(), RtdeError> {
    encode_versioned(packet, PROTOCOL_V2, out)
}

/// Encodes `packet` for protocol `version` (1 or 2; anything else is
/// treated as 2). On error nothing is appended.
///
/// Errors: packet larger than 65535 bytes, a name that is empty or contains
/// a comma, text-message strings longer than 255 bytes (v2).
pub fn encode_versioned(packet: &Packet, version: u16, out: &mut Vec<u8>) -> Result<(), RtdeError> {
    let start = out.len();
    out.extend_from_slice(&[0, 0, packet.type_byte()]);
    if let Err(e) = encode_payload(packet, version, out) {
        out.truncate(start);
        return Err(e);
    }
    let size = out.len() - start;
    if size > MAX_PACKET_LEN {
        out.truncate(start);
        return Err(RtdeError::TooLarge { packet: packet.kind(), size });
    }
    out[start..start + 2].copy_from_slice(&(size as u16).to_be_bytes());
    Ok(())
}

/// Convenience: encode into a fresh vector.
pub fn encode_to_vec(packet: &Packet) -> Result<Vec<u8>, RtdeError> {
    let mut v = Vec::new();
    encode(packet, &mut v)?;
    Ok(v)
}

fn encode_payload(packet: &Packet, version: u16, out: &mut Vec<u8>) -> Result<(), RtdeError> {
    match packet {
        Packet::RequestProtocolVersion { version } => out.extend_from_slice(&version.to_be_bytes()),
        Packet::GetUrControlVersion | Packet::Start | Packet::Pause => {}
        Packet::SetupOutputs { frequency, variables } => {
            if let Some(f) = frequency {
                out.extend_from_slice(&f.to_be_bytes());
            }
            join_words(variables.iter().map(String::as_str), "SETUP_OUTPUTS", "variable_names", out)?;
        }
        Packet::SetupInputs { variables } => {
            join_words(variables.iter().map(String::as_str), "SETUP_INPUTS", "variable_names", out)?;
        }
        Packet::ProtocolVersionAnswer { accepted } | Packet::StartAnswer { accepted } | Packet::PauseAnswer { accepted } => out.push(u8::from(*accepted)),
        Packet::UrControlVersion(v) => {
            for x in [v.major, v.minor, v.bugfix, v.build] {
                out.extend_from_slice(&x.to_be_bytes());
            }
        }
        Packet::SetupOutputsAnswer { recipe_id, types } => {
            if let Some(id) = recipe_id {
                out.push(*id);
            }
            join_words(types.iter().map(FieldType::as_str), "SETUP_OUTPUTS", "variable_types", out)?;
        }
        Packet::SetupInputsAnswer { recipe_id, types } => {
            out.push(*recipe_id);
            join_words(types.iter().map(FieldType::as_str), "SETUP_INPUTS", "variable_types", out)?;
        }
        Packet::TextMessage(m) => {
            if version == PROTOCOL_V1 {
                out.push(m.level.to_u8());
                out.extend_from_slice(m.message.as_bytes());
            } else {
                short_string(&m.message, "message", out)?;
                short_string(&m.source, "source", out)?;
                out.push(m.level.to_u8());
            }
        }
        Packet::DataPackage { recipe_id, data } => {
            out.push(*recipe_id);
            out.extend_from_slice(data);
        }
    }
    Ok(())
}

fn short_string(s: &str, field: &'static str, out: &mut Vec<u8>) -> Result<(), RtdeError> {
    let len = u8::try_from(s.len()).map_err(|_| RtdeError::Malformed { packet: "TEXT_MESSAGE", field, reason: format!("{} bytes, at most 255 fit the u8 length", s.len()) })?;
    out.push(len);
    out.extend_from_slice(s.as_bytes());
    Ok(())
}

fn join_words<'a>(words: impl Iterator<Item = &'a str>, packet: &'static str, field: &'static str, out: &mut Vec<u8>) -> Result<(), RtdeError> {
    for (i, w) in words.enumerate() {
        if w.is_empty() || w.contains(',') {
            return Err(RtdeError::Malformed { packet, field, reason: format!("entry {i} ({w:?}) is empty or contains a comma") });
        }
        if i > 0 {
            out.push(b',');
        }
        out.extend_from_slice(w.as_bytes());
    }
    Ok(())
}

// ------------------------------------------------------------------ decode

/// Size of the first packet in `buf` as declared by its header.
///
/// `Incomplete` if fewer than 3 bytes; `SizeTooSmall` if the size is below
/// 3. Does not check the type byte.
pub fn frame_len(buf: &[u8]) -> Result<usize, RtdeError> {
    if buf.len() < HEADER_LEN {
        return Err(RtdeError::Incomplete { needed: HEADER_LEN - buf.len() });
    }
    let size = u16::from_be_bytes([buf[0], buf[1]]);
    if usize::from(size) < HEADER_LEN {
        return Err(RtdeError::SizeTooSmall { size });
    }
    Ok(usize::from(size))
}

/// Decodes the first packet of `buf` (protocol v2 layouts). Returns the
/// packet and the bytes it took (its declared size).
pub fn decode(dir: Direction, buf: &[u8]) -> Result<(Packet, usize), RtdeError> {
    decode_versioned(dir, PROTOCOL_V2, buf)
}

/// Decodes the first packet of `buf` for protocol `version` (1 selects the
/// v1 layouts of `TEXT_MESSAGE` and `SETUP_OUTPUTS`; anything else is v2).
///
/// Errors, in the order checked: `Incomplete` (header or declared body
/// missing), `SizeTooSmall`, `UnknownPacketType`, `Malformed` naming the
/// field. Only `buf[..size]` is ever read.
pub fn decode_versioned(dir: Direction, version: u16, buf: &[u8]) -> Result<(Packet, usize), RtdeError> {
    let size = frame_len(buf)?;
    if buf.len() < size {
        return Err(RtdeError::Incomplete { needed: size - buf.len() });
    }
    let ty = buf[2];
    let payload = &buf[HEADER_LEN..size];
    let packet = decode_payload(dir, version, ty, payload)?;
    Ok((packet, size))
}

/// Decodes a payload (the bytes after the header) of type `ty`.
pub fn decode_payload(dir: Direction, version: u16, ty: u8, payload: &[u8]) -> Result<Packet, RtdeError> {
    use package_type::*;
    use Direction::*;
    let v1 = version == PROTOCOL_V1;
    let name = type_name(ty);
    let mut r = Reader { buf: payload, pos: 0, packet: name };
    let p = match (ty, dir) {
        (REQUEST_PROTOCOL_VERSION, ClientToServer) => {
            let version = r.u16("protocol_version")?;
            r.end()?;
            Packet::RequestProtocolVersion { version }
        }
        (REQUEST_PROTOCOL_VERSION, ServerToClient) => {
            let accepted = r.flag("accepted")?;
            r.end()?;
            Packet::ProtocolVersionAnswer { accepted }
        }
        (GET_URCONTROL_VERSION, ClientToServer) => {
            r.end()?;
            Packet::GetUrControlVersion
        }
        (GET_URCONTROL_VERSION, ServerToClient) => {
            let major = r.u32("major")?;
            let minor = r.u32("minor")?;
            let bugfix = r.u32("bugfix")?;
            let build = r.u32("build")?;
            r.end()?;
            Packet::UrControlVersion(ControllerVersion { major, minor, bugfix, build })
        }
        (TEXT_MESSAGE, _) => {
            if v1 {
                let level = MessageLevel::from_u8(r.u8("message_type")?);
                let message = String::from_utf8_lossy(r.rest()).into_owned();
                Packet::TextMessage(TextMessage { level, message, source: String::new() })
            } else {
                let n = usize::from(r.u8("message_length")?);
                let message = String::from_utf8_lossy(r.bytes(n, "message")?).into_owned();
                let n = usize::from(r.u8("source_length")?);
                let source = String::from_utf8_lossy(r.bytes(n, "source")?).into_owned();
                let level = MessageLevel::from_u8(r.u8("warning_level")?);
                r.end()?;
                Packet::TextMessage(TextMessage { level, message, source })
            }
        }
        (DATA_PACKAGE, _) => {
            let recipe_id = r.u8("recipe_id")?;
            Packet::DataPackage { recipe_id, data: r.rest().to_vec() }
        }
        (SETUP_OUTPUTS, ClientToServer) => {
            let frequency = if v1 { None } else { Some(r.f64("output_frequency")?) };
            let variables = r.words("variable_names")?;
            Packet::SetupOutputs { frequency, variables }
        }
        (SETUP_OUTPUTS, ServerToClient) => {
            let recipe_id = if v1 { None } else { Some(r.u8("output_recipe_id")?) };
            let types = r.types("variable_types")?;
            Packet::SetupOutputsAnswer { recipe_id, types }
        }
        (SETUP_INPUTS, ClientToServer) => Packet::SetupInputs { variables: r.words("variable_names")? },
        (SETUP_INPUTS, ServerToClient) => {
            let recipe_id = r.u8("input_recipe_id")?;
            let types = r.types("variable_types")?;
            Packet::SetupInputsAnswer { recipe_id, types }
        }
        (START, ClientToServer) => {
            r.end()?;
            Packet::Start
        }
        (START, ServerToClient) => {
            let accepted = r.flag("accepted")?;
            r.end()?;
            Packet::StartAnswer { accepted }
        }
        (PAUSE, ClientToServer) => {
            r.end()?;
            Packet::Pause
        }
        (PAUSE, ServerToClient) => {
            let accepted = r.flag("accepted")?;
            r.end()?;
            Packet::PauseAnswer { accepted }
        }
        (byte, _) => return Err(RtdeError::UnknownPacketType { byte }),
    };
    Ok(p)
}

/// Bounds-checked reader over one payload.
struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
    packet: &'static str,
}

impl<'a> Reader<'a> {
    fn err(&self, field: &'static str, reason: String) -> RtdeError {
        RtdeError::Malformed { packet: self.packet, field, reason }
    }

    fn bytes(&mut self, n: usize, field: &'static str) -> Result<&'a [u8], RtdeError> {
        let left = self.buf.len() - self.pos;
        if n > left {
            return Err(self.err(field, format!("needs {n} byte(s), payload has {left} left")));
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn array<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N], RtdeError> {
        let b = self.bytes(N, field)?;
        let mut a = [0u8; N];
        a.copy_from_slice(b);
        Ok(a)
    }

    fn u8(&mut self, field: &'static str) -> Result<u8, RtdeError> {
        Ok(self.array::<1>(field)?[0])
    }

    fn flag(&mut self, field: &'static str) -> Result<bool, RtdeError> {
        // Controllers send 0 or 1; anything non-zero is read as accepted, as
        // UR's own clients do.
        Ok(self.u8(field)? != 0)
    }

    fn u16(&mut self, field: &'static str) -> Result<u16, RtdeError> {
        Ok(u16::from_be_bytes(self.array(field)?))
    }

    fn u32(&mut self, field: &'static str) -> Result<u32, RtdeError> {
        Ok(u32::from_be_bytes(self.array(field)?))
    }

    fn f64(&mut self, field: &'static str) -> Result<f64, RtdeError> {
        Ok(f64::from_be_bytes(self.array(field)?))
    }

    fn rest(&mut self) -> &'a [u8] {
        let s = &self.buf[self.pos..];
        self.pos = self.buf.len();
        s
    }

    fn end(&self) -> Result<(), RtdeError> {
        let extra = self.buf.len() - self.pos;
        if extra != 0 {
            return Err(self.err("end", format!("{extra} unexpected trailing byte(s)")));
        }
        Ok(())
    }

    /// Comma-separated UTF-8 words; an empty payload is an empty list.
    fn words(&mut self, field: &'static str) -> Result<Vec<String>, RtdeError> {
        let rest = self.rest();
        let s = std::str::from_utf8(rest).map_err(|e| self.err(field, format!("not UTF-8: {e}")))?;
        if s.is_empty() {
            return Ok(Vec::new());
        }
        Ok(s.split(',').map(str::to_owned).collect())
    }

    fn types(&mut self, field: &'static str) -> Result<Vec<FieldType>, RtdeError> {
        Ok(self.words(field)?.iter().map(|w| FieldType::parse(w)).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_counts_itself() {
        let b = encode_to_vec(&Packet::RequestProtocolVersion { version: 2 }).unwrap();
        assert_eq!(b, [0, 5, b'V', 0, 2]);
        let b = encode_to_vec(&Packet::Start).unwrap();
        assert_eq!(b, [0, 3, b'S']);
    }

    #[test]
    fn setup_outputs_layout() {
        let p = Packet::SetupOutputs { frequency: Some(125.0), variables: vec!["timestamp".into(), "actual_q".into()] };
        let b = encode_to_vec(&p).unwrap();
        assert_eq!(&b[..3], &[0, (3 + 8 + 18) as u8, b'O']);
        assert_eq!(&b[3..11], &125.0f64.to_be_bytes());
        assert_eq!(&b[11..], b"timestamp,actual_q");
        assert_eq!(decode(Direction::ClientToServer, &b).unwrap(), (p, b.len()));
    }

    #[test]
    fn same_byte_other_direction() {
        let b = [0, 4, b'V', 1];
        assert_eq!(decode(Direction::ServerToClient, &b).unwrap().0, Packet::ProtocolVersionAnswer { accepted: true });
        // From a client, 'V' needs a u16.
        match decode(Direction::ClientToServer, &b) {
            Err(RtdeError::Malformed { field: "protocol_version", .. }) => {}
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn never_reads_past_declared_size() {
        // Declared size 4, then a second packet follows.
        let b = [0, 4, b'S', 1, 0, 3, b'P'];
        let (p, n) = decode(Direction::ServerToClient, &b).unwrap();
        assert_eq!((p, n), (Packet::StartAnswer { accepted: true }, 4));
        let (p, n) = decode(Direction::ClientToServer, &b[4..]).unwrap();
        assert_eq!((p, n), (Packet::Pause, 3));
    }

    #[test]
    fn errors() {
        assert!(matches!(decode(Direction::ServerToClient, &[0]), Err(RtdeError::Incomplete { needed: 2 })));
        assert!(matches!(decode(Direction::ServerToClient, &[0, 10, b'U', 1]), Err(RtdeError::Incomplete { needed: 6 })));
        assert!(matches!(decode(Direction::ServerToClient, &[0, 2, b'U']), Err(RtdeError::SizeTooSmall { size: 2 })));
        assert!(matches!(decode(Direction::ServerToClient, &[0, 3, b'X']), Err(RtdeError::UnknownPacketType { byte: b'X' })));
        assert!(matches!(decode(Direction::ServerToClient, &[0, 5, b'S', 1, 1]), Err(RtdeError::Malformed { field: "end", .. })));
        assert!(matches!(decode(Direction::ServerToClient, &[0, 3, b'U']), Err(RtdeError::Malformed { field: "recipe_id", .. })));
        assert!(matches!(decode(Direction::ServerToClient, &[0, 8, b'M', 9, b'a', b'b', b'c', b'd']), Err(RtdeError::Malformed { field: "message", .. })));
        assert!(matches!(decode(Direction::ClientToServer, &[0, 5, b'I', 0xff, 0xfe]), Err(RtdeError::Malformed { field: "variable_names", .. })));
    }

    #[test]
    fn encode_refuses_bad_input() {
        let mut out = vec![7];
        let p = Packet::SetupInputs { variables: vec!["a,b".into()] };
        assert!(encode(&p, &mut out).is_err());
        assert_eq!(out, [7], "nothing appended on error");
        let p = Packet::DataPackage { recipe_id: 1, data: vec![0; 65532] };
        assert!(matches!(encode(&p, &mut out), Err(RtdeError::TooLarge { .. })));
        let p = Packet::DataPackage { recipe_id: 1, data: vec![0; 65531] };
        encode(&p, &mut out).unwrap();
        assert_eq!(out.len(), 1 + 65535);
        let long = "x".repeat(256);
        let p = Packet::TextMessage(TextMessage { level: MessageLevel::Info, message: long, source: String::new() });
        assert!(encode(&p, &mut out).is_err());
    }

    #[test]
    fn v1_layouts() {
        let m = Packet::TextMessage(TextMessage { level: MessageLevel::Warning, message: "hello".into(), source: String::new() });
        let mut b = Vec::new();
        encode_versioned(&m, PROTOCOL_V1, &mut b).unwrap();
        assert_eq!(b, [0, 9, b'M', 2, b'h', b'e', b'l', b'l', b'o']);
        assert_eq!(decode_versioned(Direction::ServerToClient, PROTOCOL_V1, &b).unwrap().0, m);
        let p = Packet::SetupOutputsAnswer { recipe_id: None, types: vec![FieldType::NotFound] };
        b.clear();
        encode_versioned(&p, PROTOCOL_V1, &mut b).unwrap();
        assert_eq!(&b[3..], b"NOT_FOUND");
        assert_eq!(decode_versioned(Direction::ServerToClient, PROTOCOL_V1, &b).unwrap().0, p);
    }
}

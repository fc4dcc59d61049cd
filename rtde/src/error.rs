//! The crate's error type.

use std::io;

use crate::types::RtdeType;

/// Everything that can go wrong while encoding, decoding or talking RTDE.
#[derive(Debug, thiserror::Error)]
pub enum RtdeError {
    /// The input ends before the packet does. `needed` is how many more
    /// bytes are needed at least (for a partial header, the bytes to
    /// complete the header; otherwise the rest of the declared size).
    #[error("incomplete packet: at least {needed} more byte(s) needed")]
    Incomplete {
        /// Additional bytes needed.
        needed: usize,
    },

    /// The header declares a size smaller than the 3-byte header itself.
    /// A stream that sends this has lost its framing.
    #[error("declared packet size {size} is smaller than the 3-byte header")]
    SizeTooSmall {
        /// The declared size.
        size: u16,
    },

    /// The type byte is not an RTDE package type.
    #[error("unknown packet type byte {byte:#04x} ({:?})", char::from(*byte))]
    UnknownPacketType {
        /// The byte.
        byte: u8,
    },

    /// A field of a packet could not be decoded or encoded.
    #[error("malformed {packet} packet, field `{field}`: {reason}")]
    Malformed {
        /// Packet kind, e.g. `"SETUP_OUTPUTS"`.
        packet: &'static str,
        /// Field name, e.g. `"variable_names"`.
        field: &'static str,
        /// What was wrong.
        reason: String,
    },

    /// The packet would not fit the u16 size field (max 65535 bytes).
    #[error("{packet} packet of {size} bytes exceeds the 65535-byte maximum")]
    TooLarge {
        /// Packet kind.
        packet: &'static str,
        /// Size it would have had.
        size: usize,
    },

    /// A [`crate::FrameReader`] saw a size below 3 earlier; the stream has
    /// no resynchronisation marker, so every later byte is suspect. Close
    /// the connection (or call `reset`).
    #[error("RTDE framing lost (earlier size field below 3); close the connection")]
    FramingLost,

    /// A data package's field did not decode (too short, BOOL not 0/1).
    #[error("data package field `{field}`: {reason}")]
    BadField {
        /// Variable name from the recipe.
        field: String,
        /// What was wrong.
        reason: String,
    },

    /// A data package had bytes left after the last recipe field.
    #[error("data package for recipe {recipe_id} has {extra} byte(s) beyond its {expected}-byte recipe")]
    TrailingData {
        /// Recipe id.
        recipe_id: u8,
        /// Payload length the recipe implies (without the recipe id byte).
        expected: usize,
        /// Extra bytes.
        extra: usize,
    },

    /// A data package carried another recipe id than the one decoded against.
    #[error("data package has recipe id {actual}, expected {expected}")]
    RecipeMismatch {
        /// The recipe's id.
        expected: u8,
        /// The package's id.
        actual: u8,
    },

    /// Values handed to encoding do not match the recipe.
    #[error("value {index} (`{name}`) is {actual}, recipe says {expected}")]
    ValueType {
        /// Position in the recipe.
        index: usize,
        /// Variable name.
        name: String,
        /// Type in the recipe.
        expected: RtdeType,
        /// Type given.
        actual: RtdeType,
    },

    /// Number of values handed to encoding differs from the recipe.
    #[error("{actual} value(s) given for a recipe of {expected} field(s)")]
    ValueCount {
        /// Fields in the recipe.
        expected: usize,
        /// Values given.
        actual: usize,
    },

    /// A setup answer lists another number of types than names were asked.
    #[error("{what} answer lists {actual} type(s) for {expected} variable(s)")]
    AnswerLength {
        /// `"SETUP_OUTPUTS"` or `"SETUP_INPUTS"`.
        what: &'static str,
        /// Names asked.
        expected: usize,
        /// Types answered.
        actual: usize,
    },

    /// The controller does not know these variables (`NOT_FOUND`).
    #[error("controller does not know variable(s): {}", .0.join(", "))]
    VariablesNotFound(Vec<String>),

    /// Setup of inputs failed: some are used by another client, some unknown.
    #[error("input setup refused: in use: [{}], not found: [{}]", in_use.join(", "), not_found.join(", "))]
    InputsRefused {
        /// Names answered `IN_USE`.
        in_use: Vec<String>,
        /// Names answered `NOT_FOUND`.
        not_found: Vec<String>,
    },

    /// A setup answer had recipe id 0, which controllers use for "failed".
    #[error("{what} refused by the controller (recipe id 0)")]
    RecipeRefused {
        /// `"SETUP_OUTPUTS"` or `"SETUP_INPUTS"`.
        what: &'static str,
    },

    /// A setup answer contained a type word this crate does not know.
    #[error("variable `{name}` has unsupported type `{word}`")]
    UnsupportedType {
        /// Variable name.
        name: String,
        /// Type word the controller sent.
        word: String,
    },

    /// The controller refused the protocol version(s) we asked for.
    #[error("controller refused RTDE protocol version {0}")]
    ProtocolVersionRefused(u16),

    /// START or PAUSE answered "not accepted".
    #[error("controller did not accept {0}")]
    NotAccepted(&'static str),

    /// A packet arrived that makes no sense at this point.
    #[error("unexpected {got} packet while waiting for {expected}")]
    UnexpectedPacket {
        /// What we were waiting for.
        expected: &'static str,
        /// What came.
        got: &'static str,
    },

    /// A data package for a recipe id we do not know.
    #[error("data package with unknown recipe id {0}")]
    UnknownRecipe(u8),

    /// No answer / data within the timeout.
    #[error("timed out waiting for {0}")]
    Timeout(&'static str),

    /// The peer closed the connection.
    #[error("connection closed by peer")]
    ConnectionClosed,

    /// Operation needs a state we are not in (e.g. send_inputs before setup).
    #[error("invalid state: {0}")]
    InvalidState(&'static str),

    /// Socket error.
    #[error("I/O error: {0}")]
    Io(#[from] io::Error),
}

impl RtdeError {
    /// True when the connection cannot be used any more (socket error,
    /// closed, framing lost). Other errors concern one packet or one request
    /// and the session can go on.
    pub fn is_fatal(&self) -> bool {
        matches!(self, RtdeError::Io(_) | RtdeError::ConnectionClosed | RtdeError::FramingLost | RtdeError::SizeTooSmall { .. })
    }
}

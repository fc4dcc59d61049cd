//! RTDE data types and values (all big-endian on the wire).

use std::fmt;

use crate::error::RtdeError;

/// One of the RTDE field types, as named in the controller's setup answers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RtdeType {
    /// `BOOL`: one byte, 0 or 1.
    Bool,
    /// `UINT8`
    UInt8,
    /// `UINT32`
    UInt32,
    /// `UINT64`
    UInt64,
    /// `INT32`
    Int32,
    /// `DOUBLE` (IEEE 754 binary64)
    Double,
    /// `VECTOR3D`: 3 doubles.
    Vector3D,
    /// `VECTOR6D`: 6 doubles.
    Vector6D,
    /// `VECTOR6INT32`: 6 signed 32-bit integers.
    Vector6Int32,
    /// `VECTOR6UINT32`: 6 unsigned 32-bit integers.
    Vector6UInt32,
}

impl RtdeType {
    /// Every type, in the order of the RTDE guide.
    pub const ALL: [RtdeType; 10] = [
        RtdeType::Bool,
        RtdeType::UInt8,
        RtdeType::UInt32,
        RtdeType::UInt64,
        RtdeType::Int32,
        RtdeType::Double,
        RtdeType::Vector3D,
        RtdeType::Vector6D,
        RtdeType::Vector6Int32,
        RtdeType::Vector6UInt32,
    ];

    /// The name used on the wire (`"VECTOR6D"`, ...).
    pub const fn name(self) -> &'static str {
        match self {
            RtdeType::Bool => "BOOL",
            RtdeType::UInt8 => "UINT8",
            RtdeType::UInt32 => "UINT32",
            RtdeType::UInt64 => "UINT64",
            RtdeType::Int32 => "INT32",
            RtdeType::Double => "DOUBLE",
            RtdeType::Vector3D => "VECTOR3D",
            RtdeType::Vector6D => "VECTOR6D",
            RtdeType::Vector6Int32 => "VECTOR6INT32",
            RtdeType::Vector6UInt32 => "VECTOR6UINT32",
        }
    }

    /// Parses a wire name (exact, case-sensitive as the controller sends it).
    pub fn from_name(name: &str) -> Option<RtdeType> {
        RtdeType::ALL.iter().copied().find(|t| t.name() == name)
    }

    /// Encoded size in bytes.
    pub const fn size(self) -> usize {
        match self {
            RtdeType::Bool | RtdeType::UInt8 => 1,
            RtdeType::UInt32 | RtdeType::Int32 => 4,
            RtdeType::UInt64 | RtdeType::Double => 8,
            RtdeType::Vector3D => 24,
            RtdeType::Vector6D => 48,
            RtdeType::Vector6Int32 | RtdeType::Vector6UInt32 => 24,
        }
    }
}

impl fmt::Display for RtdeType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One entry of a setup answer: a type, or the controller's `NOT_FOUND` /
/// `IN_USE` markers, or a type name this crate does not know (kept verbatim
/// so that a newer controller does not break decoding of the answer).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FieldType {
    /// A known data type.
    Type(RtdeType),
    /// `NOT_FOUND`: the controller has no variable of that name.
    NotFound,
    /// `IN_USE`: the input is owned by another RTDE client (inputs only).
    InUse,
    /// Any other word.
    Other(String),
}

impl FieldType {
    /// Parses one comma-separated word of a setup answer.
    pub fn parse(word: &str) -> FieldType {
        match word {
            "NOT_FOUND" => FieldType::NotFound,
            "IN_USE" => FieldType::InUse,
            w => match RtdeType::from_name(w) {
                Some(t) => FieldType::Type(t),
                None => FieldType::Other(w.to_owned()),
            },
        }
    }

    /// The word sent on the wire.
    pub fn as_str(&self) -> &str {
        match self {
            FieldType::Type(t) => t.name(),
            FieldType::NotFound => "NOT_FOUND",
            FieldType::InUse => "IN_USE",
            FieldType::Other(s) => s,
        }
    }

    /// The data type, if this is one.
    pub fn rtde_type(&self) -> Option<RtdeType> {
        match self {
            FieldType::Type(t) => Some(*t),
            _ => None,
        }
    }
}

impl From<RtdeType> for FieldType {
    fn from(t: RtdeType) -> Self {
        FieldType::Type(t)
    }
}

/// A value of one field of a data package.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    /// `BOOL`
    Bool(bool),
    /// `UINT8`
    UInt8(u8),
    /// `UINT32`
    UInt32(u32),
    /// `UINT64`
    UInt64(u64),
    /// `INT32`
    Int32(i32),
    /// `DOUBLE`
    Double(f64),
    /// `VECTOR3D`
    Vector3D([f64; 3]),
    /// `VECTOR6D`
    Vector6D([f64; 6]),
    /// `VECTOR6INT32`
    Vector6Int32([i32; 6]),
    /// `VECTOR6UINT32`
    Vector6UInt32([u32; 6]),
}

impl Value {
    /// The type of this value.
    pub const fn rtde_type(&self) -> RtdeType {
        match self {
            Value::Bool(_) => RtdeType::Bool,
            Value::UInt8(_) => RtdeType::UInt8,
            Value::UInt32(_) => RtdeType::UInt32,
            Value::UInt64(_) => RtdeType::UInt64,
            Value::Int32(_) => RtdeType::Int32,
            Value::Double(_) => RtdeType::Double,
            Value::Vector3D(_) => RtdeType::Vector3D,
            Value::Vector6D(_) => RtdeType::Vector6D,
            Value::Vector6Int32(_) => RtdeType::Vector6Int32,
            Value::Vector6UInt32(_) => RtdeType::Vector6UInt32,
        }
    }

    /// The all-zero (false) value of a type.
    pub const fn zero(ty: RtdeType) -> Value {
        match ty {
            RtdeType::Bool => Value::Bool(false),
            RtdeType::UInt8 => Value::UInt8(0),
            RtdeType::UInt32 => Value::UInt32(0),
            RtdeType::UInt64 => Value::UInt64(0),
            RtdeType::Int32 => Value::Int32(0),
            RtdeType::Double => Value::Double(0.0),
            RtdeType::Vector3D => Value::Vector3D([0.0; 3]),
            RtdeType::Vector6D => Value::Vector6D([0.0; 6]),
            RtdeType::Vector6Int32 => Value::Vector6Int32([0; 6]),
            RtdeType::Vector6UInt32 => Value::Vector6UInt32([0; 6]),
        }
    }

    /// Appends the big-endian encoding.
    pub fn encode(&self, out: &mut Vec<u8>) {
        match *self {
            Value::Bool(b) => out.push(u8::from(b)),
            Value::UInt8(v) => out.push(v),
            Value::UInt32(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::UInt64(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Int32(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Double(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Vector3D(v) => v.iter().for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6D(v) => v.iter().for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6Int32(v) => v.iter().for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6UInt32(v) => v.iter().for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
        }
    }

    /// Decodes one value of type `ty` from the front of `buf`; returns the
    /// value and the bytes it took. `field` names the variable in errors.
    pub fn decode(ty: RtdeType, buf: &[u8], field: &str) -> Result<(Value, usize), RtdeError> {
        let n = ty.size();
        let b = buf.get(..n).ok_or_else(|| RtdeError::BadField { field: field.to_owned(), reason: format!("{} needs {} bytes, {} left", ty, n, buf.len()) })?;
        let v = match ty {
            RtdeType::Bool => match b[0] {
                0 => Value::Bool(false),
                1 => Value::Bool(true),
                x => return Err(RtdeError::BadField { field: field.to_owned(), reason: format!("BOOL byte must be 0 or 1, got {x}") }),
            },
            RtdeType::UInt8 => Value::UInt8(b[0]),
            RtdeType::UInt32 => Value::UInt32(be_u32(b)),
            RtdeType::UInt64 => Value::UInt64(be_u64(b)),
            RtdeType::Int32 => Value::Int32(be_u32(b) as i32),
            RtdeType::Double => Value::Double(f64::from_bits(be_u64(b))),
            RtdeType::Vector3D => Value::Vector3D(std::array::from_fn(|i| f64::from_bits(be_u64(&b[i * 8..])))),
            RtdeType::Vector6D => Value::Vector6D(std::array::from_fn(|i| f64::from_bits(be_u64(&b[i * 8..])))),
            RtdeType::Vector6Int32 => Value::Vector6Int32(std::array::from_fn(|i| be_u32(&b[i * 4..]) as i32)),
            RtdeType::Vector6UInt32 => Value::Vector6UInt32(std::array::from_fn(|i| be_u32(&b[i * 4..]))),
        };
        Ok((v, n))
    }

    /// The value as f64 if it is a `DOUBLE`.
    pub fn as_f64(&self) -> Option<f64> {
        match *self {
            Value::Double(v) => Some(v),
            _ => None,
        }
    }

    /// The value as i64 if it is any scalar integer or a `BOOL`.
    pub fn as_i64(&self) -> Option<i64> {
        match *self {
            Value::Bool(b) => Some(i64::from(b)),
            Value::UInt8(v) => Some(i64::from(v)),
            Value::UInt32(v) => Some(i64::from(v)),
            Value::UInt64(v) => i64::try_from(v).ok(),
            Value::Int32(v) => Some(i64::from(v)),
            _ => None,
        }
    }

    /// The value as a 6-vector of f64 if it is a `VECTOR6D`.
    pub fn as_vector6d(&self) -> Option<[f64; 6]> {
        match *self {
            Value::Vector6D(v) => Some(v),
            _ => None,
        }
    }

    /// The value as a 3-vector of f64 if it is a `VECTOR3D`.
    pub fn as_vector3d(&self) -> Option<[f64; 3]> {
        match *self {
            Value::Vector3D(v) => Some(v),
            _ => None,
        }
    }
}

// Callers guarantee the slice holds at least 4 / 8 bytes.
fn be_u32(b: &[u8]) -> u32 {
    u32::from_be_bytes([b[0], b[1], b[2], b[3]])
}

fn be_u64(b: &[u8]) -> u64 {
    u64::from_be_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for t in RtdeType::ALL {
            assert_eq!(RtdeType::from_name(t.name()), Some(t));
            assert_eq!(FieldType::parse(t.name()), FieldType::Type(t));
        }
        assert_eq!(FieldType::parse("NOT_FOUND"), FieldType::NotFound);
        assert_eq!(FieldType::parse("IN_USE"), FieldType::InUse);
        assert_eq!(FieldType::parse("STRING"), FieldType::Other("STRING".into()));
    }

    #[test]
    fn sizes_match_encoding() {
        for t in RtdeType::ALL {
            let mut v = Vec::new();
            Value::zero(t).encode(&mut v);
            assert_eq!(v.len(), t.size(), "{t}");
        }
    }

    #[test]
    fn big_endian() {
        let mut v = Vec::new();
        Value::Int32(-2).encode(&mut v);
        assert_eq!(v, [0xff, 0xff, 0xff, 0xfe]);
        v.clear();
        Value::Double(1.0).encode(&mut v);
        assert_eq!(v, [0x3f, 0xf0, 0, 0, 0, 0, 0, 0]);
        v.clear();
        Value::UInt64(0x0102_0304_0506_0708).encode(&mut v);
        assert_eq!(v, [1, 2, 3, 4, 5, 6, 7, 8]);
    }

    #[test]
    fn bool_must_be_zero_or_one() {
        assert!(Value::decode(RtdeType::Bool, &[2], "x").is_err());
        assert_eq!(Value::decode(RtdeType::Bool, &[1], "x").unwrap().0, Value::Bool(true));
        assert!(Value::decode(RtdeType::Vector6D, &[0; 47], "x").is_err());
    }
}

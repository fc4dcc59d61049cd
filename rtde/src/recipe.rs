//! Recipes: the ordered (name, type) list a data package is laid out by.

use crate::error::RtdeError;
use crate::packet::{package_type, Packet, HEADER_LEN, MAX_PACKET_LEN};
use crate::types::{RtdeType, Value};

/// An output or input recipe: id plus the ordered fields of its data
/// packages.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Recipe {
    id: u8,
    fields: Vec<(String, RtdeType)>,
    payload_len: usize,
}

impl Recipe {
    /// A recipe with `id` and `fields` in wire order.
    pub fn new(id: u8, fields: Vec<(String, RtdeType)>) -> Recipe {
        let payload_len = fields.iter().map(|(_, t)| t.size()).sum();
        Recipe { id, fields, payload_len }
    }

    /// Recipe id as assigned by the controller.
    pub fn id(&self) -> u8 {
        self.id
    }

    /// Fields in wire order.
    pub fn fields(&self) -> &[(String, RtdeType)] {
        &self.fields
    }

    /// Variable names in wire order.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.fields.iter().map(|(n, _)| n.as_str())
    }

    /// Number of fields.
    pub fn len(&self) -> usize {
        self.fields.len()
    }

    /// No fields.
    pub fn is_empty(&self) -> bool {
        self.fields.is_empty()
    }

    /// Bytes of the fields (the data package payload minus the recipe id).
    pub fn payload_len(&self) -> usize {
        self.payload_len
    }

    /// Size of a whole data package of this recipe, header included.
    pub fn packet_len(&self) -> usize {
        HEADER_LEN + 1 + self.payload_len
    }

    /// Position of `name` in the recipe.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.fields.iter().position(|(n, _)| n == name)
    }

    /// Type of `name`.
    pub fn type_of(&self, name: &str) -> Option<RtdeType> {
        self.fields.iter().find(|(n, _)| n == name).map(|(_, t)| *t)
    }

    /// Decodes the field bytes (after the recipe id) into one value per
    /// field. Short input names the field that did not fit; extra bytes are
    /// an error too.
    pub fn decode_values(&self, data: &[u8]) -> Result<Vec<Value>, RtdeError> {
        let mut values = Vec::with_capacity(self.fields.len());
        self.decode_values_into(data, &mut values)?;
        Ok(values)
    }

    /// Like [`Recipe::decode_values`] into a reused vector (cleared first).
    pub fn decode_values_into(&self, data: &[u8], values: &mut Vec<Value>) -> Result<(), RtdeError> {
        values.clear();
        let mut pos = 0;
        for (name, ty) in &self.fields {
            let (v, n) = Value::decode(*ty, &data[pos..], name)?;
            values.push(v);
            pos += n;
        }
        if pos != data.len() {
            return Err(RtdeError::TrailingData { recipe_id: self.id, expected: self.payload_len, extra: data.len() - pos });
        }
        Ok(())
    }

    /// Decodes a data package's fields after checking its recipe id.
    pub fn decode_package(&self, recipe_id: u8, data: &[u8]) -> Result<Vec<Value>, RtdeError> {
        if recipe_id != self.id {
            return Err(RtdeError::RecipeMismatch { expected: self.id, actual: recipe_id });
        }
        self.decode_values(data)
    }

    fn check(&self, values: &[Value]) -> Result<(), RtdeError> {
        if values.len() != self.fields.len() {
            return Err(RtdeError::ValueCount { expected: self.fields.len(), actual: values.len() });
        }
        for (index, ((name, ty), v)) in self.fields.iter().zip(values).enumerate() {
            if v.rtde_type() != *ty {
                return Err(RtdeError::ValueType { index, name: name.clone(), expected: *ty, actual: v.rtde_type() });
            }
        }
        if self.packet_len() > MAX_PACKET_LEN {
            return Err(RtdeError::TooLarge { packet: "DATA_PACKAGE", size: self.packet_len() });
        }
        Ok(())
    }

    /// Appends the field bytes (no header, no recipe id). Checks count and
    /// types first; nothing is appended on error.
    pub fn encode_values(&self, values: &[Value], out: &mut Vec<u8>) -> Result<(), RtdeError> {
        self.check(values)?;
        out.reserve(self.payload_len);
        values.iter().for_each(|v| v.encode(out));
        Ok(())
    }

    /// Appends a complete `DATA_PACKAGE` (header, recipe id, fields).
    pub fn encode_package(&self, values: &[Value], out: &mut Vec<u8>) -> Result<(), RtdeError> {
        self.check(values)?;
        let size = self.packet_len() as u16;
        out.reserve(self.packet_len());
        out.extend_from_slice(&size.to_be_bytes());
        out.push(package_type::DATA_PACKAGE);
        out.push(self.id);
        values.iter().for_each(|v| v.encode(out));
        Ok(())
    }

    /// A `Packet::DataPackage` of these values.
    pub fn to_packet(&self, values: &[Value]) -> Result<Packet, RtdeError> {
        let mut data = Vec::with_capacity(self.payload_len);
        self.encode_values(values, &mut data)?;
        Ok(Packet::DataPackage { recipe_id: self.id, data })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::packet::{decode, Direction};

    fn recipe() -> Recipe {
        Recipe::new(3, vec![("timestamp".into(), RtdeType::Double), ("actual_q".into(), RtdeType::Vector6D), ("robot_mode".into(), RtdeType::Int32)])
    }

    #[test]
    fn package_round_trip() {
        let r = recipe();
        let vals = [Value::Double(1.5), Value::Vector6D([1., 2., 3., 4., 5., 6.]), Value::Int32(7)];
        let mut b = Vec::new();
        r.encode_package(&vals, &mut b).unwrap();
        assert_eq!(b.len(), r.packet_len());
        let (p, n) = decode(Direction::ServerToClient, &b).unwrap();
        assert_eq!(n, b.len());
        let Packet::DataPackage { recipe_id, data } = p else { panic!() };
        assert_eq!(r.decode_package(recipe_id, &data).unwrap(), vals);
        assert_eq!(r.to_packet(&vals).unwrap(), Packet::DataPackage { recipe_id, data });
    }

    #[test]
    fn wrong_lengths() {
        let r = recipe();
        let e = r.decode_values(&[0; 59]).unwrap_err();
        assert!(matches!(&e, RtdeError::BadField { field, .. } if field == "robot_mode"), "{e}");
        let e = r.decode_values(&[0; 61]).unwrap_err();
        assert!(matches!(e, RtdeError::TrailingData { extra: 1, expected: 60, .. }));
        assert!(matches!(r.decode_package(4, &[0; 60]), Err(RtdeError::RecipeMismatch { .. })));
        let mut out = Vec::new();
        assert!(matches!(r.encode_values(&[Value::Double(0.)], &mut out), Err(RtdeError::ValueCount { .. })));
        let bad = [Value::Double(0.), Value::Vector3D([0.; 3]), Value::Int32(0)];
        assert!(matches!(r.encode_values(&bad, &mut out), Err(RtdeError::ValueType { index: 1, .. })));
        assert!(out.is_empty());
    }
}

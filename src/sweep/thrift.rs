//! Apache Thrift's compact protocol, the writing half, as far as Parquet's metadata needs it
//! (structs of i32, i64, binary, lists and nested structs). Field ids are written as deltas
//! from the previous field of the same struct, so a struct's fields go in increasing id order.

/// Compact protocol type codes.
const I32: u8 = 5;
const I64: u8 = 6;
const BINARY: u8 = 8;
const LIST: u8 = 9;
pub const STRUCT: u8 = 12;
pub const ELEMENT_I32: u8 = I32;
pub const ELEMENT_BINARY: u8 = BINARY;

/// A Thrift value being written: the bytes so far and, per open struct, its last field id.
pub struct CompactWriter {
    bytes: Vec<u8>,
    last_field: Vec<i16>,
}

fn zigzag(value: i64) -> u64 {
    ((value << 1) ^ (value >> 63)) as u64
}

impl CompactWriter {
    /// A top-level struct, open.
    pub fn new() -> CompactWriter {
        CompactWriter {
            bytes: Vec::new(),
            last_field: vec![0],
        }
    }

    fn varint(&mut self, mut value: u64) {
        while value >= 0x80 {
            self.bytes.push((value as u8) | 0x80);
            value >>= 7;
        }
        self.bytes.push(value as u8);
    }

    fn field(&mut self, id: i16, kind: u8) {
        let last = self.last_field.last_mut().expect("a struct is open");
        let delta = id - *last;
        *last = id;
        if (1..=15).contains(&delta) {
            self.bytes.push(((delta as u8) << 4) | kind);
        } else {
            self.bytes.push(kind);
            self.varint(zigzag(i64::from(id)));
        }
    }

    pub fn i32(&mut self, id: i16, value: i32) {
        self.field(id, I32);
        self.varint(zigzag(i64::from(value)));
    }

    pub fn i64(&mut self, id: i16, value: i64) {
        self.field(id, I64);
        self.varint(zigzag(value));
    }

    pub fn binary(&mut self, id: i16, value: &[u8]) {
        self.field(id, BINARY);
        self.list_element_binary(value);
    }

    /// A struct field: its fields follow, then `end_struct`.
    pub fn begin_struct(&mut self, id: i16) {
        self.field(id, STRUCT);
        self.last_field.push(0);
    }

    pub fn end_struct(&mut self) {
        self.bytes.push(0);
        self.last_field.pop();
    }

    /// A list field of `len` elements of type `element`; the elements follow (`list_element_*`,
    /// or for structs `begin_list_struct` ... `end_struct` each).
    pub fn list(&mut self, id: i16, element: u8, len: usize) {
        self.field(id, LIST);
        if len < 15 {
            self.bytes.push(((len as u8) << 4) | element);
        } else {
            self.bytes.push(0xf0 | element);
            self.varint(len as u64);
        }
    }

    pub fn list_element_i32(&mut self, value: i32) {
        self.varint(zigzag(i64::from(value)));
    }

    pub fn list_element_binary(&mut self, value: &[u8]) {
        self.varint(value.len() as u64);
        self.bytes.extend_from_slice(value);
    }

    pub fn begin_list_struct(&mut self) {
        self.last_field.push(0);
    }

    /// The bytes of the top-level struct, closed.
    pub fn finish(mut self) -> Vec<u8> {
        self.end_struct();
        assert!(self.last_field.is_empty(), "every struct is closed");
        self.bytes
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bytes worked out by hand from the compact protocol's specification
    /// (thrift/doc/specs/thrift-compact-protocol.md): field headers as (delta << 4) | type,
    /// zigzag varints, long field-id jumps as a type byte and a zigzag varint id.
    #[test]
    fn fields_are_encoded_as_the_specification_says() {
        let mut w = CompactWriter::new();
        w.i32(1, -1); // 0x15, zigzag(-1) = 1
        w.i64(2, 300); // 0x16, zigzag(300) = 600 = 0xd8 0x04
        w.binary(4, b"ab"); // delta 2: 0x28, length 2
        w.begin_struct(20); // delta 16: 0x0c, zigzag(20) = 40
        w.i32(1, 0); // 0x15 0x00
        w.end_struct(); // 0x00
        w.list(21, ELEMENT_I32, 2); // delta 1: 0x19, 0x25
        w.list_element_i32(3);
        w.list_element_i32(-2);
        let bytes = w.finish();
        assert_eq!(
            bytes,
            [
                0x15, 0x01, 0x16, 0xd8, 0x04, 0x28, 0x02, b'a', b'b', 0x0c, 40, 0x15, 0x00, 0x00,
                0x19, 0x25, 0x06, 0x03, 0x00
            ]
        );
    }

    #[test]
    fn a_long_list_has_its_length_apart() {
        let mut w = CompactWriter::new();
        w.list(1, ELEMENT_BINARY, 20);
        for _ in 0..20 {
            w.list_element_binary(b"");
        }
        let bytes = w.finish();
        assert_eq!(&bytes[..3], [0x19, 0xf8, 20]);
        assert_eq!(bytes.len(), 3 + 20 + 1);
    }
}

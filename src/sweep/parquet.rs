//! `results.parquet`: the table as one row group, one column per table column. A column of
//! integers only is INT64, of numbers only DOUBLE, anything else UTF-8 text; every column is
//! OPTIONAL (an empty cell is a null), plain encoding, no compression, no statistics.
//!
//! Written here, after the Apache Parquet format specification (parquet-format's
//! `parquet.thrift`): `PAR1`, one version-1 data page per column (its `PageHeader`, the
//! definition levels as an RLE run list, the non-null values PLAIN), the `FileMetaData` in
//! the footer, its length and `PAR1`. The metadata is Thrift's compact protocol
//! (`thrift.rs`). A few hundred lines in place of the parquet crate, which with its
//! dependencies cost every clean build about 100 s of one core; pyarrow reads the files in
//! python/tests/test_sweep_parquet.py.

use super::table::{Cell, Table};
use super::thrift::{CompactWriter, ELEMENT_BINARY, ELEMENT_I32, STRUCT};
use crate::Error;

const MAGIC: &[u8] = b"PAR1";

/// parquet.thrift's enums, the values used here.
mod format {
    pub const TYPE_INT64: i32 = 2;
    pub const TYPE_DOUBLE: i32 = 5;
    pub const TYPE_BYTE_ARRAY: i32 = 6;
    pub const REPETITION_OPTIONAL: i32 = 1;
    pub const CONVERTED_UTF8: i32 = 0;
    pub const ENCODING_PLAIN: i32 = 0;
    pub const ENCODING_RLE: i32 = 3;
    pub const CODEC_UNCOMPRESSED: i32 = 0;
    pub const PAGE_DATA: i32 = 0;
}

#[derive(Clone, Copy, PartialEq)]
enum Kind {
    Int,
    Float,
    Text,
}

impl Kind {
    fn physical_type(self) -> i32 {
        match self {
            Kind::Int => format::TYPE_INT64,
            Kind::Float => format::TYPE_DOUBLE,
            Kind::Text => format::TYPE_BYTE_ARRAY,
        }
    }
}

fn kind(table: &Table, column: usize) -> Kind {
    let mut kind = Kind::Int;
    for row in &table.rows {
        match &row[column] {
            Cell::Int(_) | Cell::Empty => {}
            Cell::Float(_) => kind = Kind::Float,
            Cell::Text(_) => return Kind::Text,
        }
    }
    kind
}

/// A cell's PLAIN encoding in a column of `kind` (nothing for a null): little-endian 8 bytes
/// for INT64 and DOUBLE, a 4-byte little-endian length and the UTF-8 bytes for text.
fn plain(cell: &Cell, kind: Kind, out: &mut Vec<u8>) {
    let text = |s: &str, out: &mut Vec<u8>| {
        out.extend_from_slice(&(s.len() as u32).to_le_bytes());
        out.extend_from_slice(s.as_bytes());
    };
    match (cell, kind) {
        (Cell::Empty, _) => {}
        (Cell::Int(n), Kind::Int) => out.extend_from_slice(&n.to_le_bytes()),
        (Cell::Int(n), Kind::Float) => out.extend_from_slice(&(*n as f64).to_le_bytes()),
        (Cell::Float(x), Kind::Float) => out.extend_from_slice(&x.to_le_bytes()),
        (Cell::Int(n), Kind::Text) => text(&n.to_string(), out),
        (Cell::Float(x), Kind::Text) => text(&format!("{x:?}"), out),
        (Cell::Text(s), _) => text(s, out),
        (Cell::Float(_), Kind::Int) => unreachable!("a column holding a float is DOUBLE or text"),
    }
}

/// Definition levels (1 a value, 0 a null; bit width 1) as the RLE/bit-packed hybrid's RLE
/// runs: per run a varint of its length shifted left once, then the level in one byte; the
/// whole prefixed by its byte length (4 bytes, little-endian), as a version-1 data page has it.
fn definition_levels(present: impl Iterator<Item = bool>) -> Vec<u8> {
    let mut runs = Vec::new();
    let mut push_run = |level: bool, count: u64| {
        let mut header = count << 1;
        while header >= 0x80 {
            runs.push((header as u8) | 0x80);
            header >>= 7;
        }
        runs.push(header as u8);
        runs.push(u8::from(level));
    };
    let mut current: Option<(bool, u64)> = None;
    for level in present {
        current = match current {
            Some((value, count)) if value == level => Some((value, count + 1)),
            Some((value, count)) => {
                push_run(value, count);
                Some((level, 1))
            }
            None => Some((level, 1)),
        };
    }
    if let Some((value, count)) = current {
        push_run(value, count);
    }
    let mut bytes = (runs.len() as u32).to_le_bytes().to_vec();
    bytes.extend(runs);
    bytes
}

/// Where a column chunk landed in the file, for the footer.
struct Chunk {
    kind: Kind,
    offset: usize,
    size: usize,
}

fn page_header(rows: usize, data_size: usize) -> Vec<u8> {
    let size = i32::try_from(data_size).unwrap_or(i32::MAX);
    let mut header = CompactWriter::new();
    header.i32(1, format::PAGE_DATA);
    header.i32(2, size); // uncompressed_page_size
    header.i32(3, size); // compressed_page_size (no compression)
    header.begin_struct(5); // data_page_header
    header.i32(1, rows as i32); // num_values, nulls included
    header.i32(2, format::ENCODING_PLAIN);
    header.i32(3, format::ENCODING_RLE); // definition levels
    header.i32(4, format::ENCODING_RLE); // repetition levels (none: a flat schema)
    header.end_struct();
    header.finish()
}

fn footer(table: &Table, chunks: &[Chunk]) -> Vec<u8> {
    let rows = table.rows.len() as i64;
    let mut meta = CompactWriter::new();
    meta.i32(1, 1); // version
    meta.list(2, STRUCT, 1 + chunks.len()); // schema: the root, then a leaf per column
    meta.begin_list_struct();
    meta.binary(4, b"sweep");
    meta.i32(5, chunks.len() as i32); // num_children
    meta.end_struct();
    for (name, chunk) in table.columns.iter().zip(chunks) {
        meta.begin_list_struct();
        meta.i32(1, chunk.kind.physical_type());
        meta.i32(3, format::REPETITION_OPTIONAL);
        meta.binary(4, name.as_bytes());
        if chunk.kind == Kind::Text {
            meta.i32(6, format::CONVERTED_UTF8);
            meta.begin_struct(10); // logicalType: STRING
            meta.begin_struct(1);
            meta.end_struct();
            meta.end_struct();
        }
        meta.end_struct();
    }
    meta.i64(3, rows);
    meta.list(4, STRUCT, 1); // row_groups
    meta.begin_list_struct();
    meta.list(1, STRUCT, chunks.len()); // columns
    for (name, chunk) in table.columns.iter().zip(chunks) {
        meta.begin_list_struct();
        meta.i64(2, chunk.offset as i64); // file_offset
        meta.begin_struct(3); // meta_data
        meta.i32(1, chunk.kind.physical_type());
        meta.list(2, ELEMENT_I32, 2);
        meta.list_element_i32(format::ENCODING_PLAIN);
        meta.list_element_i32(format::ENCODING_RLE);
        meta.list(3, ELEMENT_BINARY, 1); // path_in_schema
        meta.list_element_binary(name.as_bytes());
        meta.i32(4, format::CODEC_UNCOMPRESSED);
        meta.i64(5, rows); // num_values
        meta.i64(6, chunk.size as i64); // total_uncompressed_size, header included
        meta.i64(7, chunk.size as i64); // total_compressed_size
        meta.i64(9, chunk.offset as i64); // data_page_offset
        meta.end_struct();
        meta.end_struct();
    }
    let total: usize = chunks.iter().map(|c| c.size).sum();
    meta.i64(2, total as i64); // total_byte_size
    meta.i64(3, rows);
    meta.end_struct();
    meta.binary(
        6,
        format!("millsim {}", env!("CARGO_PKG_VERSION")).as_bytes(),
    ); // created_by
    meta.finish()
}

/// The bytes of the Parquet file of `table`.
pub fn encode(table: &Table) -> Result<Vec<u8>, Error> {
    if i32::try_from(table.rows.len()).is_err() {
        return Err(Error::Usage(format!(
            "cannot encode results.parquet: {} rows are more than one page holds",
            table.rows.len()
        )));
    }
    let mut bytes = MAGIC.to_vec();
    let mut chunks = Vec::new();
    for column in 0..table.columns.len() {
        let kind = kind(table, column);
        let cells = table.rows.iter().map(|row| &row[column]);
        let mut data = definition_levels(cells.clone().map(|c| !matches!(c, Cell::Empty)));
        for cell in cells {
            plain(cell, kind, &mut data);
        }
        let offset = bytes.len();
        bytes.extend(page_header(table.rows.len(), data.len()));
        bytes.extend(data);
        chunks.push(Chunk {
            kind,
            offset,
            size: bytes.len() - offset,
        });
    }
    let footer = footer(table, &chunks);
    bytes.extend_from_slice(&footer);
    bytes.extend_from_slice(&(footer.len() as u32).to_le_bytes());
    bytes.extend_from_slice(MAGIC);
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn definition_levels_are_runs_of_presence() {
        // 3 present, 1 null, 1 present: runs (3, 1), (1, 0), (1, 1); headers 6, 2, 2.
        let levels = definition_levels([true, true, true, false, true].into_iter());
        assert_eq!(levels, [6, 0, 0, 0, 6, 1, 2, 0, 2, 1]);
        // A run of 100: its header 200 takes two varint bytes.
        let long = definition_levels(std::iter::repeat_n(true, 100));
        assert_eq!(long, [3, 0, 0, 0, 0xc8, 0x01, 1]);
    }

    #[test]
    fn values_are_plain_little_endian_and_length_prefixed() {
        let mut out = Vec::new();
        plain(&Cell::Int(-2), Kind::Int, &mut out);
        plain(&Cell::Int(1), Kind::Float, &mut out);
        plain(&Cell::Text("ab".into()), Kind::Text, &mut out);
        plain(&Cell::Empty, Kind::Text, &mut out);
        let mut expected = (-2i64).to_le_bytes().to_vec();
        expected.extend(1.0f64.to_le_bytes());
        expected.extend([2, 0, 0, 0, b'a', b'b']);
        assert_eq!(out, expected);
    }

    #[test]
    fn the_file_is_framed_by_its_magic_and_footer_length() {
        let mut table = Table::new(&["timing.control_period_steps".into()], 1);
        table
            .rows
            .push(vec![Cell::Text("a".into()), Cell::Int(3), Cell::Float(0.1)]);
        table.columns.truncate(3);
        let bytes = encode(&table).unwrap();
        assert_eq!(&bytes[..4], MAGIC);
        assert_eq!(&bytes[bytes.len() - 4..], MAGIC);
        let footer_len =
            u32::from_le_bytes(bytes[bytes.len() - 8..bytes.len() - 4].try_into().unwrap());
        let footer_start = bytes.len() - 8 - footer_len as usize;
        // The footer starts with FileMetaData's version field (id 1, i32 1) and holds the
        // column names.
        assert_eq!(&bytes[footer_start..footer_start + 2], [0x15, 0x02]);
        let footer = &bytes[footer_start..bytes.len() - 8];
        for name in &table.columns {
            assert!(
                footer.windows(name.len()).any(|w| w == name.as_bytes()),
                "{name}"
            );
        }
    }
}

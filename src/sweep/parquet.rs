//! `results.parquet`: the table as one row group, one column per table column. A column of
//! integers only is INT64, of numbers only DOUBLE, anything else UTF-8 text; every column is
//! OPTIONAL (an empty cell is a null), plain encoding, no compression.

use super::table::{Cell, Table};
use crate::Error;
use parquet::basic::{Repetition, Type as PhysicalType};
use parquet::data_type::{ByteArray, ByteArrayType, DoubleType, Int64Type};
use parquet::file::properties::WriterProperties;
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::Type;
use std::sync::Arc;

#[derive(Clone, Copy, PartialEq)]
enum Kind {
    Int,
    Float,
    Text,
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

fn parquet_error(e: parquet::errors::ParquetError) -> Error {
    Error::Usage(format!("cannot encode results.parquet: {e}"))
}

/// The bytes of the Parquet file of `table`.
pub fn encode(table: &Table) -> Result<Vec<u8>, Error> {
    let kinds: Vec<Kind> = (0..table.columns.len()).map(|c| kind(table, c)).collect();
    let mut fields = Vec::new();
    for (name, kind) in table.columns.iter().zip(&kinds) {
        let builder = match kind {
            Kind::Int => Type::primitive_type_builder(name, PhysicalType::INT64),
            Kind::Float => Type::primitive_type_builder(name, PhysicalType::DOUBLE),
            Kind::Text => Type::primitive_type_builder(name, PhysicalType::BYTE_ARRAY)
                .with_logical_type(Some(parquet::basic::LogicalType::String)),
        };
        let field = builder
            .with_repetition(Repetition::OPTIONAL)
            .build()
            .map_err(parquet_error)?;
        fields.push(Arc::new(field));
    }
    let schema = Type::group_type_builder("sweep")
        .with_fields(fields)
        .build()
        .map_err(parquet_error)?;
    let properties = WriterProperties::builder()
        .set_created_by(format!("millsim {}", env!("CARGO_PKG_VERSION")))
        .build();
    let mut bytes = Vec::new();
    let mut writer = SerializedFileWriter::new(&mut bytes, Arc::new(schema), Arc::new(properties))
        .map_err(parquet_error)?;
    let mut group = writer.next_row_group().map_err(parquet_error)?;
    let mut column = 0;
    while let Some(mut chunk) = group.next_column().map_err(parquet_error)? {
        let cells = table.rows.iter().map(|row| &row[column]);
        let levels: Vec<i16> = cells
            .clone()
            .map(|c| i16::from(!matches!(c, Cell::Empty)))
            .collect();
        match kinds[column] {
            Kind::Int => {
                let values: Vec<i64> = cells
                    .filter_map(|c| match c {
                        Cell::Int(n) => Some(*n),
                        _ => None,
                    })
                    .collect();
                chunk
                    .typed::<Int64Type>()
                    .write_batch(&values, Some(&levels), None)
                    .map_err(parquet_error)?;
            }
            Kind::Float => {
                let values: Vec<f64> = cells
                    .filter_map(|c| match c {
                        Cell::Int(n) => Some(*n as f64),
                        Cell::Float(x) => Some(*x),
                        _ => None,
                    })
                    .collect();
                chunk
                    .typed::<DoubleType>()
                    .write_batch(&values, Some(&levels), None)
                    .map_err(parquet_error)?;
            }
            Kind::Text => {
                let values: Vec<ByteArray> = cells
                    .filter_map(|c| match c {
                        Cell::Int(n) => Some(ByteArray::from(n.to_string().as_str())),
                        Cell::Float(x) => Some(ByteArray::from(format!("{x:?}").as_str())),
                        Cell::Text(s) => Some(ByteArray::from(s.as_str())),
                        Cell::Empty => None,
                    })
                    .collect();
                chunk
                    .typed::<ByteArrayType>()
                    .write_batch(&values, Some(&levels), None)
                    .map_err(parquet_error)?;
            }
        }
        chunk.close().map_err(parquet_error)?;
        column += 1;
    }
    group.close().map_err(parquet_error)?;
    writer.close().map_err(parquet_error)?;
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use parquet::file::reader::{FileReader, SerializedFileReader};
    use parquet::record::Field;

    #[test]
    fn the_parquet_file_reads_back_as_the_table() {
        let mut table = Table::new(&["timing.control_period_steps".into()], 1);
        table
            .rows
            .push(vec![Cell::Text("a".into()), Cell::Int(3), Cell::Float(0.1)]);
        table.rows.push(vec![
            Cell::Text("b,\"c\"".into()),
            Cell::Empty,
            Cell::Float(2.5e-300),
        ]);
        table.columns.truncate(3);
        let bytes = encode(&table).unwrap();
        let path =
            std::env::temp_dir().join(format!("millsim-parquet-{}.parquet", std::process::id()));
        std::fs::write(&path, bytes).unwrap();
        let reader = SerializedFileReader::new(std::fs::File::open(&path).unwrap()).unwrap();
        assert_eq!(reader.metadata().file_metadata().num_rows(), 2);
        let rows: Vec<Vec<Field>> = reader
            .get_row_iter(None)
            .unwrap()
            .map(|r| {
                r.unwrap()
                    .get_column_iter()
                    .map(|(_, f)| f.clone())
                    .collect()
            })
            .collect();
        assert_eq!(
            rows[0],
            [Field::Str("a".into()), Field::Long(3), Field::Double(0.1)]
        );
        assert_eq!(
            rows[1],
            [
                Field::Str("b,\"c\"".into()),
                Field::Null,
                Field::Double(2.5e-300)
            ]
        );
        let _ = std::fs::remove_file(&path);
    }
}

//! Tables of typed columns, written as Parquet or CSV, so that recordings and analysis results
//! reach pandas, MATLAB, DuckDB and Spark without a line of our code on their side.
//!
//! A [`TableWriter`] writes one part of one table of one recording into a Hive-partitioned
//! folder (CONTRACT §10): `ROOT/TABLE/recording=NAME/part-0.parquet` (or `.csv`; `part-1`, … for
//! the next stretches of a recording written in parallel), so that the exports
//! of a whole fleet read as one dataset with a `recording` column. Rows are appended one at a
//! time, buffered in column arrays, and handed to the Arrow writers in batches of
//! [`BATCH_ROWS`]: memory stays bounded by a batch and a Parquet row group, whatever the length
//! of the table.
//!
//! ```
//! use msas_table::{Column, Format, Kind, TableWriter, Value};
//! # let dir = tempfile::tempdir()?;
//! let columns = [Column::new("log_time_ns", Kind::I64), Column::new("x_ut", Kind::F64)];
//! let mut table = TableWriter::create(dir.path(), "magnetic", "drive", 0, Format::Csv, &columns)?;
//! table.append(&[Value::I64(1_565_000_000_000_000_000), Value::F64(21.5)])?;
//! let summary = table.finish()?;
//! assert_eq!(summary.rows, 1);
//! let text = std::fs::read_to_string(dir.path().join("magnetic/recording=drive/part-0.csv"))?;
//! assert_eq!(text, "log_time_ns,x_ut\n1565000000000000000,21.5\n");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! A [`TableReader`] reads a Parquet table back a batch at a time, each column cast to the
//! type its reader asks, whichever engine wrote it (DuckDB's `BIGINT` and `VARCHAR`,
//! DataFusion's string views, Spark's `FLOAT`).

#![deny(missing_docs)]

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::builder::{
    BooleanBuilder, Float64Builder, Int64Builder, StringBuilder, UInt16Builder, UInt32Builder,
    UInt64Builder, UInt8Builder,
};
pub use arrow_array::{Array, Float64Array, Int64Array, StringArray};
use arrow_array::{ArrayRef, RecordBatch};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;

/// Rows buffered before they are handed to the file writer as one record batch.
pub const BATCH_ROWS: usize = 65_536;

/// Rows in one Parquet row group: readers can skip groups by their statistics, and the writer
/// holds at most one group's encoded pages.
pub const ROW_GROUP_ROWS: usize = 262_144;

/// What can go wrong while writing a table.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file or folder could not be created or written.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The Arrow or Parquet writer refused a batch.
    #[error("{path}: {message}")]
    Writer {
        /// The file.
        path: PathBuf,
        /// The writer's message.
        message: String,
    },
    /// A row does not fit the table's columns (a bug in the caller).
    #[error("table {table}: {message}")]
    Row {
        /// The table.
        table: String,
        /// What did not fit.
        message: String,
    },
    /// A table file could not be read, or a column is missing or of a type that cannot be
    /// read as the one asked.
    #[error("{path}: {message}")]
    Read {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A recording or table name that cannot be a folder name.
    #[error("{0:?} cannot name a partition: it must be a file name without '/' or '='")]
    Name(String),
}

/// Result with [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

/// The file format of a table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Format {
    /// Apache Parquet, snappy-compressed (what MATLAB's `parquetread` reads too).
    Parquet,
    /// Comma-separated values with a header line; an empty field is a null.
    Csv,
}

impl Format {
    /// The file name extension, without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            Format::Parquet => "parquet",
            Format::Csv => "csv",
        }
    }

    /// The format with that name (`parquet`, `csv`).
    pub fn parse(name: &str) -> Option<Format> {
        match name {
            "parquet" => Some(Format::Parquet),
            "csv" => Some(Format::Csv),
            _ => None,
        }
    }
}

/// The type of a column.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kind {
    /// Unsigned 8-bit integer.
    U8,
    /// Unsigned 16-bit integer.
    U16,
    /// Unsigned 32-bit integer.
    U32,
    /// Unsigned 64-bit integer.
    U64,
    /// Signed 64-bit integer (times in nanoseconds).
    I64,
    /// 64-bit float, every value present.
    F64,
    /// 64-bit float that may be null.
    OptF64,
    /// Boolean.
    Bool,
    /// UTF-8 text.
    Str,
}

impl Kind {
    /// Whether its values repeat enough for a Parquet dictionary.
    fn dictionary(self) -> bool {
        matches!(self, Kind::U8 | Kind::U16 | Kind::Bool | Kind::Str)
    }

    fn data_type(self) -> DataType {
        match self {
            Kind::U8 => DataType::UInt8,
            Kind::U16 => DataType::UInt16,
            Kind::U32 => DataType::UInt32,
            Kind::U64 => DataType::UInt64,
            Kind::I64 => DataType::Int64,
            Kind::F64 | Kind::OptF64 => DataType::Float64,
            Kind::Bool => DataType::Boolean,
            Kind::Str => DataType::Utf8,
        }
    }
}

/// One column: its name and type.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Column {
    /// The name, with its unit (`x_ut`, `log_time_ns`).
    pub name: String,
    /// The type.
    pub kind: Kind,
}

impl Column {
    /// A column.
    pub fn new(name: impl Into<String>, kind: Kind) -> Self {
        Column {
            name: name.into(),
            kind,
        }
    }
}

/// One value of a row, matching its column's [`Kind`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value<'a> {
    /// For [`Kind::U8`].
    U8(u8),
    /// For [`Kind::U16`].
    U16(u16),
    /// For [`Kind::U32`].
    U32(u32),
    /// For [`Kind::U64`].
    U64(u64),
    /// For [`Kind::I64`].
    I64(i64),
    /// For [`Kind::F64`].
    F64(f64),
    /// For [`Kind::OptF64`].
    OptF64(Option<f64>),
    /// For [`Kind::Bool`].
    Bool(bool),
    /// For [`Kind::Str`].
    Str(&'a str),
}

/// A column's values not yet written.
#[derive(Debug)]
enum Builder {
    U8(UInt8Builder),
    U16(UInt16Builder),
    U32(UInt32Builder),
    U64(UInt64Builder),
    I64(Int64Builder),
    F64(Float64Builder),
    Bool(BooleanBuilder),
    Str(StringBuilder),
}

impl Builder {
    fn new(kind: Kind) -> Self {
        match kind {
            Kind::U8 => Builder::U8(UInt8Builder::with_capacity(BATCH_ROWS)),
            Kind::U16 => Builder::U16(UInt16Builder::with_capacity(BATCH_ROWS)),
            Kind::U32 => Builder::U32(UInt32Builder::with_capacity(BATCH_ROWS)),
            Kind::U64 => Builder::U64(UInt64Builder::with_capacity(BATCH_ROWS)),
            Kind::I64 => Builder::I64(Int64Builder::with_capacity(BATCH_ROWS)),
            Kind::F64 | Kind::OptF64 => Builder::F64(Float64Builder::with_capacity(BATCH_ROWS)),
            Kind::Bool => Builder::Bool(BooleanBuilder::with_capacity(BATCH_ROWS)),
            Kind::Str => Builder::Str(StringBuilder::with_capacity(BATCH_ROWS, 16 * BATCH_ROWS)),
        }
    }

    /// Appends `value`; false when it is of another type than the column.
    fn push(&mut self, value: &Value<'_>, nullable: bool) -> bool {
        match (self, value) {
            (Builder::U8(b), Value::U8(v)) => b.append_value(*v),
            (Builder::U16(b), Value::U16(v)) => b.append_value(*v),
            (Builder::U32(b), Value::U32(v)) => b.append_value(*v),
            (Builder::U64(b), Value::U64(v)) => b.append_value(*v),
            (Builder::I64(b), Value::I64(v)) => b.append_value(*v),
            (Builder::F64(b), Value::F64(v)) => b.append_value(*v),
            (Builder::F64(b), Value::OptF64(v)) if nullable => b.append_option(*v),
            (Builder::Bool(b), Value::Bool(v)) => b.append_value(*v),
            (Builder::Str(b), Value::Str(v)) => b.append_value(v),
            _ => return false,
        }
        true
    }

    fn finish(&mut self) -> ArrayRef {
        match self {
            Builder::U8(b) => Arc::new(b.finish()),
            Builder::U16(b) => Arc::new(b.finish()),
            Builder::U32(b) => Arc::new(b.finish()),
            Builder::U64(b) => Arc::new(b.finish()),
            Builder::I64(b) => Arc::new(b.finish()),
            Builder::F64(b) => Arc::new(b.finish()),
            Builder::Bool(b) => Arc::new(b.finish()),
            Builder::Str(b) => Arc::new(b.finish()),
        }
    }
}

enum Sink {
    Parquet(Box<ArrowWriter<BufWriter<File>>>),
    Csv(Box<arrow_csv::Writer<BufWriter<File>>>),
}

impl std::fmt::Debug for Sink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Sink::Parquet(_) => "Sink::Parquet",
            Sink::Csv(_) => "Sink::Csv",
        })
    }
}

/// What a finished table holds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TableSummary {
    /// The file written.
    pub path: PathBuf,
    /// Rows written.
    pub rows: u64,
}

/// Writes one table of one recording (see the crate doc).
#[derive(Debug)]
pub struct TableWriter {
    table: String,
    path: PathBuf,
    columns: Vec<Column>,
    schema: SchemaRef,
    builders: Vec<Builder>,
    buffered: usize,
    rows: u64,
    sink: Sink,
}

/// The folder of one table's partition: `root/table/recording=name`.
pub fn partition_dir(root: &Path, table: &str, recording: &str) -> Result<PathBuf> {
    check_name(table)?;
    check_name(recording)?;
    Ok(root.join(table).join(format!("recording={recording}")))
}

/// Whether `name` can name a table or a recording's partition: a file name without `/`, `\`,
/// `=` or control characters, not `.` or `..`.
pub fn check_name(name: &str) -> Result<()> {
    if name.is_empty()
        || name.contains(['/', '\\', '='])
        || name == "."
        || name == ".."
        || name.chars().any(char::is_control)
    {
        return Err(Error::Name(name.to_owned()));
    }
    Ok(())
}

impl TableWriter {
    /// Creates `root/table/recording=NAME/part-N.EXT` (and the folders). Parts are numbered
    /// in time order. (Replacing an earlier export's partition is the caller's: `msas-analyze`
    /// writes beside the dataset and swaps the partition whole.)
    pub fn create(
        root: &Path,
        table: &str,
        recording: &str,
        part: usize,
        format: Format,
        columns: &[Column],
    ) -> Result<Self> {
        let dir = partition_dir(root, table, recording)?;
        let io = |path: &Path| {
            let path = path.to_owned();
            move |source| Error::Io { path, source }
        };
        std::fs::create_dir_all(&dir).map_err(io(&dir))?;
        let path = dir.join(format!("part-{part}.{}", format.extension()));
        let schema: SchemaRef = Arc::new(Schema::new(
            columns
                .iter()
                .map(|c| Field::new(&c.name, c.kind.data_type(), c.kind == Kind::OptF64))
                .collect::<Vec<_>>(),
        ));
        let file = BufWriter::with_capacity(1 << 20, File::create(&path).map_err(io(&path))?);
        let writer_error = |e: &dyn std::fmt::Display| Error::Writer {
            path: path.clone(),
            message: e.to_string(),
        };
        let sink = match format {
            Format::Parquet => {
                let mut properties = WriterProperties::builder()
                    .set_compression(Compression::SNAPPY)
                    .set_max_row_group_row_count(Some(ROW_GROUP_ROWS));
                // A dictionary pays for text and small codes; measured values and times
                // hardly ever repeat, and building a dictionary of them until it overflows
                // costs a third of the writing.
                for column in columns {
                    if !column.kind.dictionary() {
                        properties = properties.set_column_dictionary_enabled(
                            parquet::schema::types::ColumnPath::from(column.name.as_str()),
                            false,
                        );
                    }
                }
                let properties = properties.build();
                let writer = ArrowWriter::try_new(file, schema.clone(), Some(properties))
                    .map_err(|e| writer_error(&e))?;
                Sink::Parquet(Box::new(writer))
            }
            Format::Csv => Sink::Csv(Box::new(
                arrow_csv::WriterBuilder::new()
                    .with_header(true)
                    .build(file),
            )),
        };
        Ok(TableWriter {
            table: table.to_owned(),
            path,
            columns: columns.to_vec(),
            schema,
            builders: columns.iter().map(|c| Builder::new(c.kind)).collect(),
            buffered: 0,
            rows: 0,
            sink,
        })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Rows appended so far.
    pub fn rows(&self) -> u64 {
        self.rows + self.buffered as u64
    }

    /// Appends one row, a value per column in the columns' order.
    pub fn append(&mut self, row: &[Value<'_>]) -> Result<()> {
        if row.len() != self.columns.len() {
            return Err(Error::Row {
                table: self.table.clone(),
                message: format!("{} values for {} columns", row.len(), self.columns.len()),
            });
        }
        for (i, value) in row.iter().enumerate() {
            let nullable = self.columns[i].kind == Kind::OptF64;
            if !self.builders[i].push(value, nullable) {
                // Keep the columns the same length: undo nothing, refuse the table.
                return Err(Error::Row {
                    table: self.table.clone(),
                    message: format!(
                        "{value:?} does not fit column {} ({:?})",
                        self.columns[i].name, self.columns[i].kind
                    ),
                });
            }
        }
        self.buffered += 1;
        if self.buffered >= BATCH_ROWS {
            self.flush()?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<()> {
        if self.buffered == 0 {
            return Ok(());
        }
        let arrays = self.builders.iter_mut().map(Builder::finish).collect();
        let error = |e: &dyn std::fmt::Display| Error::Writer {
            path: self.path.clone(),
            message: e.to_string(),
        };
        let batch = RecordBatch::try_new(self.schema.clone(), arrays).map_err(|e| error(&e))?;
        match &mut self.sink {
            Sink::Parquet(w) => w.write(&batch).map_err(|e| error(&e))?,
            Sink::Csv(w) => w.write(&batch).map_err(|e| error(&e))?,
        }
        self.rows += self.buffered as u64;
        self.buffered = 0;
        Ok(())
    }

    /// Writes what is buffered and closes the file (a Parquet file is readable only once its
    /// footer is written). A table with no rows is a file with the header or schema only.
    pub fn finish(mut self) -> Result<TableSummary> {
        self.flush()?;
        let path = self.path.clone();
        let error = |e: &dyn std::fmt::Display| Error::Writer {
            path: path.clone(),
            message: e.to_string(),
        };
        match self.sink {
            Sink::Parquet(w) => {
                w.close().map_err(|e| error(&e))?;
            }
            Sink::Csv(w) => {
                let mut file = w.into_inner();
                if self.rows == 0 {
                    // Arrow's CSV writer writes the header with the first batch only.
                    let header: Vec<&str> = self.columns.iter().map(|c| c.name.as_str()).collect();
                    writeln!(file, "{}", header.join(",")).map_err(|e| error(&e))?;
                }
                file.flush().map_err(|e| error(&e))?;
            }
        }
        Ok(TableSummary {
            path: self.path,
            rows: self.rows,
        })
    }
}

/// Reads one Parquet file a batch at a time (see the crate doc).
pub struct TableReader {
    path: PathBuf,
    reader: parquet::arrow::arrow_reader::ParquetRecordBatchReader,
}

impl std::fmt::Debug for TableReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TableReader")
            .field("path", &self.path)
            .finish()
    }
}

impl TableReader {
    /// Opens a Parquet file; its footer is read and checked here.
    pub fn open(path: &Path) -> Result<Self> {
        let file = File::open(path).map_err(|source| Error::Io {
            path: path.to_owned(),
            source,
        })?;
        let read_error = |e: &dyn std::fmt::Display| Error::Read {
            path: path.to_owned(),
            message: format!("not a readable Parquet file: {e}"),
        };
        let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
            .map_err(|e| read_error(&e))?
            .with_batch_size(BATCH_ROWS)
            .build()
            .map_err(|e| read_error(&e))?;
        Ok(TableReader {
            path: path.to_owned(),
            reader,
        })
    }
}

impl Iterator for TableReader {
    type Item = Result<Batch>;

    fn next(&mut self) -> Option<Self::Item> {
        let next = self.reader.next()?;
        Some(
            next.map(|batch| Batch {
                path: self.path.clone(),
                batch,
            })
            .map_err(|e| Error::Read {
                path: self.path.clone(),
                message: e.to_string(),
            }),
        )
    }
}

/// One batch of rows of a [`TableReader`]; its columns by name, cast to the type asked.
#[derive(Debug)]
pub struct Batch {
    path: PathBuf,
    batch: RecordBatch,
}

impl Batch {
    /// Rows in the batch.
    pub fn rows(&self) -> usize {
        self.batch.num_rows()
    }

    fn column(&self, name: &str, to: &DataType) -> Result<ArrayRef> {
        let column = self.batch.column_by_name(name).ok_or_else(|| Error::Read {
            path: self.path.clone(),
            message: format!("no column {name}"),
        })?;
        let from = column.data_type();
        let text =
            |t: &DataType| matches!(t, DataType::Utf8 | DataType::LargeUtf8 | DataType::Utf8View);
        let fits = match (from, to) {
            (DataType::Dictionary(_, values), _) => text(values) == text(to),
            _ => text(from) == text(to) && (text(from) || from.is_numeric()),
        };
        let options = arrow_cast::CastOptions {
            safe: false,
            ..Default::default()
        };
        (if fits {
            arrow_cast::cast_with_options(column, to, &options).map_err(|e| e.to_string())
        } else {
            Err("another kind of value".to_owned())
        })
        .map_err(|e| Error::Read {
            path: self.path.clone(),
            message: format!("column {name} ({from}) cannot be read as {to}: {e}"),
        })
    }

    /// Column `name` as 64-bit floats (from any numeric type).
    pub fn f64s(&self, name: &str) -> Result<Float64Array> {
        let column = self.column(name, &DataType::Float64)?;
        Ok(
            arrow_array::cast::AsArray::as_primitive::<arrow_array::types::Float64Type>(&column)
                .clone(),
        )
    }

    /// Column `name` as 64-bit signed integers (from any integer type).
    pub fn i64s(&self, name: &str) -> Result<Int64Array> {
        let column = self.column(name, &DataType::Int64)?;
        Ok(
            arrow_array::cast::AsArray::as_primitive::<arrow_array::types::Int64Type>(&column)
                .clone(),
        )
    }

    /// Column `name` as text (from any string type).
    pub fn strs(&self, name: &str) -> Result<StringArray> {
        let column = self.column(name, &DataType::Utf8)?;
        Ok(arrow_array::cast::AsArray::as_string::<i32>(&column).clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn columns() -> Vec<Column> {
        vec![
            Column::new("log_time_ns", Kind::I64),
            Column::new("element", Kind::U8),
            Column::new("family", Kind::Str),
            Column::new("x_ut", Kind::F64),
            Column::new("course_deg", Kind::OptF64),
        ]
    }

    fn write(format: Format, rows: usize) -> (tempfile::TempDir, TableSummary) {
        let dir = tempfile::tempdir().expect("temp dir");
        let mut t = TableWriter::create(dir.path(), "magnetic", "drive", 0, format, &columns())
            .expect("create");
        for i in 0..rows {
            t.append(&[
                Value::I64(1_565_000_000_000_000_000 + i as i64 * 5_000_000),
                Value::U8((i % 11 + 1) as u8),
                Value::Str(if i % 2 == 0 { "pni" } else { "kmx, \"b\"" }),
                Value::F64(0.1 * i as f64 - 3.0e-7),
                Value::OptF64((i % 3 != 0).then_some(i as f64)),
            ])
            .expect("append");
        }
        let summary = t.finish().expect("finish");
        (dir, summary)
    }

    #[test]
    fn csv_quotes_text_with_commas_and_leaves_nulls_empty_and_floats_exact() {
        let (_dir, summary) = write(Format::Csv, 4);
        assert!(summary
            .path
            .ends_with("magnetic/recording=drive/part-0.csv"));
        let text = std::fs::read_to_string(&summary.path).expect("read");
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "log_time_ns,element,family,x_ut,course_deg");
        assert_eq!(lines[1], "1565000000000000000,1,pni,-3e-7,");
        assert_eq!(
            lines[2],
            format!(
                "1565000000005000000,2,\"kmx, \"\"b\"\"\",{},1.0",
                0.1 - 3.0e-7
            )
        );
        // Every float reads back to the same bits.
        let x: f64 = lines[3]
            .split(',')
            .nth(3)
            .expect("x")
            .parse()
            .expect("float");
        assert_eq!(x, 0.1 * 2.0 - 3.0e-7);
    }

    #[test]
    fn parquet_holds_every_row_across_batches_and_row_groups() {
        let rows = ROW_GROUP_ROWS + BATCH_ROWS + 7;
        let (_dir, summary) = write(Format::Parquet, rows);
        assert_eq!(summary.rows, rows as u64);
        let file = File::open(&summary.path).expect("open");
        let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
            .expect("reader");
        assert_eq!(reader.metadata().num_row_groups(), 2);
        let mut seen = 0usize;
        for batch in reader.build().expect("build") {
            let batch = batch.expect("batch");
            let x = batch
                .column(3)
                .as_any()
                .downcast_ref::<arrow_array::Float64Array>()
                .expect("f64");
            for k in 0..batch.num_rows() {
                assert_eq!(x.value(k), 0.1 * (seen + k) as f64 - 3.0e-7);
            }
            assert_eq!(
                batch.column(4).null_count(),
                (seen..seen + batch.num_rows())
                    .filter(|i| i % 3 == 0)
                    .count()
            );
            seen += batch.num_rows();
        }
        assert_eq!(seen, rows);
    }

    #[test]
    fn a_table_reads_back_by_column_name_cast_to_the_type_asked() {
        let rows = BATCH_ROWS + 3;
        let (_dir, summary) = write(Format::Parquet, rows);
        let mut seen = 0usize;
        for batch in TableReader::open(&summary.path).expect("open") {
            let batch = batch.expect("batch");
            let time = batch.i64s("log_time_ns").expect("time");
            // A U8 column read as floats, text as text, nulls kept.
            let element = batch.f64s("element").expect("element");
            let family = batch.strs("family").expect("family");
            let course = batch.f64s("course_deg").expect("course");
            for k in 0..batch.rows() {
                let i = seen + k;
                assert_eq!(
                    time.value(k),
                    1_565_000_000_000_000_000 + i as i64 * 5_000_000
                );
                assert_eq!(element.value(k), (i % 11 + 1) as f64);
                assert_eq!(
                    family.value(k),
                    if i.is_multiple_of(2) {
                        "pni"
                    } else {
                        "kmx, \"b\""
                    }
                );
                assert_eq!(course.is_null(k), i.is_multiple_of(3));
            }
            seen += batch.rows();
            let err = batch.f64s("family").expect_err("text is no number");
            assert!(err.to_string().contains("column family"), "{err}");
            let err = batch.f64s("speed").expect_err("no such column");
            assert!(err.to_string().contains("no column speed"), "{err}");
        }
        assert_eq!(seen, rows);
    }

    #[test]
    fn a_file_that_is_not_parquet_is_an_error_naming_it() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("cells.parquet");
        std::fs::write(&path, "track_id,cell\n").expect("write");
        let err = TableReader::open(&path).expect_err("not parquet");
        assert!(err.to_string().contains("cells.parquet"), "{err}");
        assert!(
            err.to_string().contains("not a readable Parquet file"),
            "{err}"
        );
    }

    #[test]
    fn an_empty_table_is_a_readable_file_with_its_header() {
        let (_dir, csv) = write(Format::Csv, 0);
        assert_eq!(
            std::fs::read_to_string(&csv.path).expect("read"),
            "log_time_ns,element,family,x_ut,course_deg\n"
        );
        let (_dir, pq) = write(Format::Parquet, 0);
        let file = File::open(&pq.path).expect("open");
        let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
            .expect("reader");
        assert_eq!(reader.schema().fields().len(), 5);
    }

    #[test]
    fn a_row_that_does_not_fit_is_an_error_naming_the_column() {
        let dir = tempfile::tempdir().expect("temp dir");
        let mut t =
            TableWriter::create(dir.path(), "t", "r", 0, Format::Csv, &columns()).expect("create");
        let err = t
            .append(&[
                Value::F64(1.0),
                Value::U8(1),
                Value::Str("pni"),
                Value::F64(0.0),
                Value::OptF64(None),
            ])
            .expect_err("wrong type");
        assert!(err.to_string().contains("log_time_ns"), "{err}");
        let err = t.append(&[Value::U8(1)]).expect_err("too few");
        assert!(err.to_string().contains("1 values for 5 columns"), "{err}");
    }

    #[test]
    fn names_that_would_leave_the_partition_folder_are_refused() {
        let dir = tempfile::tempdir().expect("temp dir");
        for bad in ["", "..", "a/b", "x=y"] {
            assert!(matches!(
                TableWriter::create(dir.path(), "magnetic", bad, 0, Format::Csv, &columns()),
                Err(Error::Name(_))
            ));
        }
    }
}

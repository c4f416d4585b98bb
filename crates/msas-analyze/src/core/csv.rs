//! The analyses' CSV files, written and read through the `csv` crate: a field with a comma,
//! a quote or a line end (a track named `Loop, east`) is quoted as RFC 4180 says, and read
//! back as one field.

use crate::error::{Error, Result};

/// A CSV table built in memory: a header, then rows of fields as text.
#[derive(Debug)]
pub struct Table {
    writer: ::csv::Writer<Vec<u8>>,
}

impl Table {
    /// A table with the columns `header`.
    pub fn new<I, T>(header: I) -> Result<Self>
    where
        I: IntoIterator<Item = T>,
        T: AsRef<[u8]>,
    {
        let mut table = Table {
            writer: ::csv::WriterBuilder::new()
                .terminator(::csv::Terminator::Any(b'\n'))
                .from_writer(Vec::new()),
        };
        table.row(header)?;
        Ok(table)
    }

    /// Appends one row.
    pub fn row<I, T>(&mut self, fields: I) -> Result<()>
    where
        I: IntoIterator<Item = T>,
        T: AsRef<[u8]>,
    {
        self.writer
            .write_record(fields)
            .map_err(|e| Error::Data(format!("cannot write a CSV row: {e}")))
    }

    /// The table's text.
    pub fn finish(self) -> Result<String> {
        let bytes = self
            .writer
            .into_inner()
            .map_err(|e| Error::Data(format!("cannot finish a CSV table: {e}")))?;
        String::from_utf8(bytes).map_err(|e| Error::Data(format!("a CSV table is not UTF-8: {e}")))
    }
}

/// The rows of a CSV text with a header: the header's fields and each row's fields.
/// `what` names the text in errors. Rows of another length than the header are an error.
pub fn read(text: &str, what: &str) -> Result<(Vec<String>, Vec<Vec<String>>)> {
    let mut reader = ::csv::ReaderBuilder::new()
        .has_headers(true)
        .from_reader(text.as_bytes());
    let header = reader
        .headers()
        .map_err(|e| Error::Data(format!("{what}: {e}")))?
        .iter()
        .map(str::to_owned)
        .collect();
    let rows = reader
        .records()
        .map(|r| {
            r.map(|r| r.iter().map(str::to_owned).collect())
                .map_err(|e| Error::Data(format!("{what}: {e}")))
        })
        .collect::<Result<_>>()?;
    Ok((header, rows))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_field_with_a_comma_or_a_quote_is_one_rfc_4180_field_both_ways() {
        let ids = ["A", "Loop, east", "the \"old\" line", ""];
        let mut table = Table::new(["id", "n"]).unwrap();
        for id in ids {
            table.row([id, "1"]).unwrap();
        }
        let text = table.finish().unwrap();
        assert_eq!(
            text,
            "id,n\nA,1\n\"Loop, east\",1\n\"the \"\"old\"\" line\",1\n,1\n"
        );
        let (header, rows) = read(&text, "test").unwrap();
        assert_eq!(header, ["id", "n"]);
        let read_ids: Vec<&str> = rows.iter().map(|r| r[0].as_str()).collect();
        assert_eq!(read_ids, ids);
    }

    #[test]
    fn a_row_of_another_length_than_the_header_is_an_error() {
        let err = read("a,b\n1,2\n3\n", "track.csv").unwrap_err();
        assert!(err.to_string().starts_with("track.csv:"), "{err}");
    }
}

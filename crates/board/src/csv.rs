//! CSV tables with line numbers, read by the `csv` crate, so every complaint about a file can
//! name the line. Accepts a UTF-8 byte-order mark, CRLF line ends, blank lines (skipped) and
//! fields in double quotes (with `""` for a quote); a quoted field may not run over a line end.

/// A parsed table: the header row and the data rows with their 1-based line numbers.
#[derive(Clone, Debug, PartialEq)]
pub struct CsvTable {
    /// Header fields, trimmed.
    pub header: Vec<String>,
    /// Data rows: (line number, trimmed fields).
    pub rows: Vec<(usize, Vec<String>)>,
}

impl CsvTable {
    /// Index of a header column by exact (trimmed) name.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.header.iter().position(|h| h == name)
    }
}

/// Why a text is not a CSV table; [`CsvError::line`] says where (1-based).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum CsvError {
    /// No non-blank line at all.
    #[error("the file is empty (no header row)")]
    Empty,
    /// A quoted field that is not closed on its own line.
    #[error("unterminated quoted field")]
    UnterminatedQuote {
        /// Line where the field starts.
        line: usize,
    },
    /// Anything else the `csv` reader rejects.
    #[error("{message}")]
    Malformed {
        /// Line of the record.
        line: usize,
        /// What the reader said.
        message: String,
    },
}

impl CsvError {
    /// The 1-based line the problem is on (1 for an empty file).
    pub fn line(&self) -> usize {
        match self {
            CsvError::Empty => 1,
            CsvError::UnterminatedQuote { line } | CsvError::Malformed { line, .. } => *line,
        }
    }
}

/// A field that should hold a finite number does not.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("column {column:?}: {field:?} is not a finite number")]
pub struct NotANumber {
    /// The column's name.
    pub column: String,
    /// The field as written.
    pub field: String,
}

/// Parse a whole CSV text whose first non-blank line is the header.
pub fn parse_csv(text: &str) -> Result<CsvTable, CsvError> {
    // The reader skips empty lines without counting them into the next record's position, so
    // each empty line becomes one blank (a record of one empty field, skipped below): every
    // record then starts on the line the reader says.
    let text: String = text
        .split('\n')
        .map(|l| if l.trim_end_matches('\r').is_empty() { " " } else { l })
        .collect::<Vec<_>>()
        .join("\n");
    let mut reader = csv::ReaderBuilder::new().has_headers(false).flexible(true).from_reader(text.as_bytes());
    let mut header = None;
    let mut rows = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| CsvError::Malformed {
            line: e.position().map_or(1, |p| p.line() as usize),
            message: e.to_string(),
        })?;
        let line = record.position().map_or(1, |p| p.line() as usize);
        // A quoted field that holds a line end was not closed on its line.
        if record.iter().any(|f| f.contains(['\n', '\r'])) {
            return Err(CsvError::UnterminatedQuote { line });
        }
        // A line of blanks only is one empty field: skip it as a blank line.
        if record.len() == 1 && record[0].trim().is_empty() {
            continue;
        }
        let fields: Vec<String> = record.iter().map(|f| f.trim().to_string()).collect();
        if header.is_none() {
            header = Some(fields);
        } else {
            rows.push((line, fields));
        }
    }
    let header = header.ok_or(CsvError::Empty)?;
    Ok(CsvTable { header, rows })
}

/// Parse a field as a finite number or say which column held what.
pub fn parse_number(field: &str, column: &str) -> Result<f64, NotANumber> {
    match field.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(NotANumber { column: column.to_string(), field: field.to_string() }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_with_quotes_bom_and_blank_lines() {
        let t = parse_csv("\u{feff}a,\"b,c\",d\r\n\n1, 2 ,\"x\"\"y\"\n  \n4,5,6\n").unwrap();
        assert_eq!(t.header, vec!["a", "b,c", "d"]);
        assert_eq!(
            t.rows,
            vec![
                (3, vec!["1".to_string(), "2".into(), "x\"y".into()]),
                (5, vec!["4".to_string(), "5".into(), "6".into()])
            ]
        );
        assert_eq!(t.column("d"), Some(2));
        assert_eq!(t.column("a"), Some(0), "the byte-order mark is not part of the first name");
        assert_eq!(parse_csv("").unwrap_err().line(), 1);
        assert_eq!(parse_csv("\n \n").unwrap_err(), CsvError::Empty);
        let open = parse_csv("a\n\"open\n").unwrap_err();
        assert_eq!((open.line(), open.to_string()), (2, "unterminated quoted field".into()));
        assert_eq!(parse_csv("a\n1\n\"two\nlines\"\n").unwrap_err(), CsvError::UnterminatedQuote { line: 3 });
        assert_eq!(parse_number("nan", "x").unwrap_err().to_string(), "column \"x\": \"nan\" is not a finite number");
        assert_eq!(parse_number("1e3", "x").unwrap(), 1000.0);
    }
}

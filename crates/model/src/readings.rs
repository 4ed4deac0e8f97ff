//! Board readings as text: one reading of the whole board per line, what `ncasense infer`
//! reads.
//!
//! Format:
//! - each line holds `rows * cols` numbers, the cells in row-major order, separated by commas,
//!   whitespace, or both (`1,2,3`, `1 2 3` and `1, 2, 3` are the same); an empty field between
//!   two commas (`1,,2`) is an error, not a skipped cell;
//! - `#` starts a comment that runs to the end of the line; blank and comment-only lines are
//!   skipped (line numbers in errors still count them); a leading UTF-8 byte-order mark and
//!   Windows line ends are accepted;
//! - every number must be finite: `nan`, `inf`, and values beyond the `f32` range are refused.
//!
//! There is no header row: a line with a non-number is an error naming the line and field.
//!
//! Row order: SPEC §1 puts row 0 at the board's −y edge; the reference kit's `Calibrated` and
//! `Uncalibrated` models were trained on readings whose row 0 lies at +y (its camera frame; see
//! `tests/fixtures/kit/README.md`). [`flip_rows`] turns one order into the other.

use std::path::{Path, PathBuf};

/// One reading of the board and the line it came from.
#[derive(Clone, Debug, PartialEq)]
pub struct ReadingLine {
    /// 1-based line number in the text.
    pub line: usize,
    /// The cells' values, row-major.
    pub values: Vec<f32>,
}

/// Why a readings text could not be parsed; every variant names the 1-based line.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ReadingsError {
    /// The line holds another number of values than the board has cells.
    #[error("line {line}: {found} values, expected {expected} (one per cell, row-major)")]
    WrongCount {
        /// The line.
        line: usize,
        /// Cells on the board.
        expected: usize,
        /// Values on the line.
        found: usize,
    },
    /// A field is not a number.
    #[error("line {line}, field {field}: {text:?} is not a number")]
    NotANumber {
        /// The line.
        line: usize,
        /// 1-based field on the line.
        field: usize,
        /// The field's text.
        text: String,
    },
    /// A field is NaN, infinite, or beyond the `f32` range.
    #[error("line {line}, field {field}: {text:?} is not a finite number (NaN, infinity and values beyond ±3.4e38 are refused)")]
    NonFinite {
        /// The line.
        line: usize,
        /// 1-based field on the line.
        field: usize,
        /// The field's text.
        text: String,
    },
    /// Two separators with nothing between them.
    #[error("line {line}, field {field}: empty field (two commas in a row, or a trailing comma)")]
    EmptyField {
        /// The line.
        line: usize,
        /// 1-based field on the line.
        field: usize,
    },
    /// The text holds no reading at all.
    #[error("no readings: every line is blank or a comment")]
    NoReadings,
}

/// [`ReadingsError`] with the file it came from, or a failure to read that file.
#[derive(Debug, thiserror::Error)]
pub enum ReadingsFileError {
    /// The file could not be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The file is larger than [`ncasense_fsio::limits::READINGS_FILE`] or is not text.
    #[error(transparent)]
    Read(ncasense_fsio::ReadError),
    /// The file's text is not valid readings.
    #[error("{}: {source}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// What is wrong, with the line.
        source: ReadingsError,
    },
}

/// Parse readings for a board of `cells` cells (see the module docs for the format).
pub fn parse_readings(text: &str, cells: usize) -> Result<Vec<ReadingLine>, ReadingsError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut out = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let content = raw.split('#').next().unwrap_or("");
        if content.trim().is_empty() {
            continue;
        }
        let mut values = Vec::with_capacity(cells);
        let mut field = 0;
        for piece in content.split(',') {
            let mut any = false;
            for token in piece.split_whitespace() {
                any = true;
                field += 1;
                values.push(parse_number(token, line, field)?);
            }
            if !any {
                return Err(ReadingsError::EmptyField { line, field: field + 1 });
            }
        }
        if values.len() != cells {
            return Err(ReadingsError::WrongCount { line, expected: cells, found: values.len() });
        }
        out.push(ReadingLine { line, values });
    }
    if out.is_empty() {
        return Err(ReadingsError::NoReadings);
    }
    Ok(out)
}

/// Read and parse a readings file; `-` reads standard input.
pub fn read_readings(path: &Path, cells: usize) -> Result<Vec<ReadingLine>, ReadingsFileError> {
    let limit = ncasense_fsio::limits::READINGS_FILE;
    let text = if path == Path::new("-") {
        ncasense_fsio::read_stream_to_string_limited(std::io::stdin().lock(), path, limit)
    } else {
        limit.read_to_string(path)
    }
    .map_err(|e| match e {
        ncasense_fsio::ReadError::Io { path, source } => ReadingsFileError::Io { path, source },
        other => ReadingsFileError::Read(other),
    })?;
    parse_readings(&text, cells).map_err(|source| ReadingsFileError::Parse { path: path.to_path_buf(), source })
}

pub use ncasense_agent::flip_rows;

fn parse_number(token: &str, line: usize, field: usize) -> Result<f32, ReadingsError> {
    let v: f64 = token.parse().map_err(|_| ReadingsError::NotANumber { line, field, text: token.to_string() })?;
    if !v.is_finite() || v.abs() > f32::MAX as f64 {
        return Err(ReadingsError::NonFinite { line, field, text: token.to_string() });
    }
    Ok(v as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commas_spaces_comments_and_blank_lines() {
        let text = "\u{feff}# header comment\n1,2,3,4\n\n 5 6  7\t8 # trailing\r\n9, 10 ,11,  -1.5e2\n";
        let r = parse_readings(text, 4).unwrap();
        assert_eq!(r.len(), 3);
        assert_eq!(r[0], ReadingLine { line: 2, values: vec![1.0, 2.0, 3.0, 4.0] });
        assert_eq!(r[1].line, 4);
        assert_eq!(r[1].values, vec![5.0, 6.0, 7.0, 8.0]);
        assert_eq!(r[2].line, 5);
        assert_eq!(r[2].values, vec![9.0, 10.0, 11.0, -150.0]);
    }

    #[test]
    fn wrong_count_names_the_line() {
        let e = parse_readings("1,2,3,4\n# c\n1,2,3\n", 4).unwrap_err();
        assert_eq!(e, ReadingsError::WrongCount { line: 3, expected: 4, found: 3 });
        assert!(e.to_string().contains("line 3"), "{e}");
        let e = parse_readings("1 2 3 4 5\n", 4).unwrap_err();
        assert_eq!(e, ReadingsError::WrongCount { line: 1, expected: 4, found: 5 });
    }

    #[test]
    fn non_numbers_and_non_finite_values_are_refused() {
        let e = parse_readings("1,2,3,4\n1,x,3,4\n", 4).unwrap_err();
        assert_eq!(e, ReadingsError::NotANumber { line: 2, field: 2, text: "x".into() });
        assert!(e.to_string().contains("line 2, field 2"), "{e}");
        for bad in ["nan", "NaN", "inf", "-infinity", "1e39"] {
            let e = parse_readings(&format!("1 2 3 {bad}"), 4).unwrap_err();
            assert_eq!(e, ReadingsError::NonFinite { line: 1, field: 4, text: bad.into() }, "{bad}");
        }
    }

    #[test]
    fn empty_fields_and_empty_files() {
        assert_eq!(parse_readings("1,,2,3", 4).unwrap_err(), ReadingsError::EmptyField { line: 1, field: 2 });
        assert_eq!(parse_readings("1,2,3,4,", 4).unwrap_err(), ReadingsError::EmptyField { line: 1, field: 5 });
        assert_eq!(parse_readings("# nothing\n\n", 4).unwrap_err(), ReadingsError::NoReadings);
        assert_eq!(parse_readings("", 4).unwrap_err(), ReadingsError::NoReadings);
    }

    #[test]
    fn flipping_rows_reverses_them_and_twice_is_identity() {
        let mut v: Vec<u32> = (0..12).collect();
        assert!(flip_rows(&mut v, 4));
        assert_eq!(v, [8, 9, 10, 11, 4, 5, 6, 7, 0, 1, 2, 3]);
        assert!(flip_rows(&mut v, 4));
        assert_eq!(v, (0..12).collect::<Vec<_>>());
        let mut two = [1, 2, 3, 4];
        assert!(flip_rows(&mut two, 2));
        assert_eq!(two, [3, 4, 1, 2]);
        let mut odd = [1, 2, 3];
        assert!(!flip_rows(&mut odd, 2));
        assert!(!flip_rows(&mut odd, 0));
        assert_eq!(odd, [1, 2, 3]);
    }

    #[test]
    fn file_errors_name_the_file() {
        let e = read_readings(Path::new("/nonexistent/readings.csv"), 16).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/readings.csv"), "{e}");
        let e = read_readings(Path::new("/dev/zero"), 16).unwrap_err();
        assert!(matches!(e, ReadingsFileError::Read(_)), "{e:?}");
        assert!(e.to_string().contains("/dev/zero") && e.to_string().contains("256 MiB"), "{e}");
    }
}

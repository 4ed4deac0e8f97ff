//! A small CSV reader that keeps line numbers, so every complaint about a file can name the
//! line. Accepts a UTF-8 byte-order mark, CRLF line ends, blank lines (skipped) and fields in
//! double quotes (with `""` for a quote; no newlines inside quotes).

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

/// Split one line into fields; `Err(message)` on an unterminated quote.
pub fn split_line(line: &str) -> Result<Vec<String>, String> {
    let mut fields = Vec::new();
    let mut cur = String::new();
    let mut chars = line.chars().peekable();
    let mut quoted = false;
    while let Some(ch) = chars.next() {
        match (quoted, ch) {
            (true, '"') if chars.peek() == Some(&'"') => {
                chars.next();
                cur.push('"');
            }
            (true, '"') => quoted = false,
            (true, c) => cur.push(c),
            (false, '"') if cur.trim().is_empty() => {
                cur.clear();
                quoted = true;
            }
            (false, ',') => fields.push(std::mem::take(&mut cur).trim().to_string()),
            (false, c) => cur.push(c),
        }
    }
    if quoted {
        return Err("unterminated quoted field".into());
    }
    fields.push(cur.trim().to_string());
    Ok(fields)
}

/// Parse a whole CSV text whose first non-blank line is the header. `Err((line, message))`
/// for an empty file or a malformed line.
pub fn parse_csv(text: &str) -> Result<CsvTable, (usize, String)> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut header = None;
    let mut rows = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let l = raw.trim_end_matches('\r');
        if l.trim().is_empty() {
            continue;
        }
        let fields = split_line(l).map_err(|m| (line, m))?;
        if header.is_none() {
            header = Some(fields);
        } else {
            rows.push((line, fields));
        }
    }
    let header = header.ok_or((1, "the file is empty (no header row)".to_string()))?;
    Ok(CsvTable { header, rows })
}

/// Parse a field as a finite number or say which column held what.
pub fn parse_number(field: &str, column: &str) -> Result<f64, String> {
    match field.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(format!("column {column:?}: {field:?} is not a finite number")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_with_quotes_bom_and_blank_lines() {
        let t = parse_csv("\u{feff}a,\"b,c\",d\r\n\n1, 2 ,\"x\"\"y\"\n").unwrap();
        assert_eq!(t.header, vec!["a", "b,c", "d"]);
        assert_eq!(t.rows, vec![(3, vec!["1".to_string(), "2".into(), "x\"y".into()])]);
        assert_eq!(t.column("d"), Some(2));
        assert_eq!(parse_csv("").unwrap_err().0, 1);
        assert_eq!(parse_csv("a\n\"open\n").unwrap_err(), (2, "unterminated quoted field".into()));
        assert!(parse_number("nan", "x").is_err());
        assert_eq!(parse_number("1e3", "x").unwrap(), 1000.0);
    }
}

//! The text forms of cells, cell lists, faults and points, as command lines and configuration
//! files write them:
//!
//! - a cell: `ROW:COL` (`2:3`); a list of cells: `ROW:COL,ROW:COL,...`;
//! - a freeze: `ROW:COL@START+LENGTH` (seconds); a restart: `ROW:COL@TIME`;
//! - a fault event: `KIND:ROW:COL@TIME`, kind `kill`, `freeze`, `thaw` or `restart`;
//! - a point: `X,Y` (finite numbers).
//!
//! Every parser names the text it refused and the form it expected.

use crate::fault::FaultKind;
use crate::message::CellId;

/// Why a text is not the form asked for.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum NotationError {
    /// The text does not have the expected shape.
    #[error("{what} {text:?}; expected {form}")]
    Form {
        /// What was parsed (cell, freeze, ...).
        what: &'static str,
        /// The text.
        text: String,
        /// The expected form.
        form: &'static str,
    },
    /// A part of the text is not a number in the accepted range.
    #[error("{what} {text:?}: {part} {value:?} is not {accepted}")]
    Number {
        /// What was parsed.
        what: &'static str,
        /// The whole text.
        text: String,
        /// Which part (row, column, start, ...).
        part: &'static str,
        /// The part's text.
        value: String,
        /// What is accepted.
        accepted: &'static str,
    },
    /// An unknown fault kind.
    #[error("event kind {0:?}; accepted: kill, freeze, thaw, restart")]
    Kind(String),
}

fn form(what: &'static str, text: &str, form: &'static str) -> NotationError {
    NotationError::Form { what, text: text.to_string(), form }
}

fn number<T: std::str::FromStr>(
    what: &'static str,
    text: &str,
    part: &'static str,
    value: &str,
    accepted: &'static str,
) -> Result<T, NotationError> {
    value.trim().parse().map_err(|_| NotationError::Number {
        what,
        text: text.to_string(),
        part,
        value: value.to_string(),
        accepted,
    })
}

/// Parse `ROW:COL`.
pub fn parse_cell(s: &str) -> Result<CellId, NotationError> {
    let (r, c) = s.split_once(':').ok_or_else(|| form("cell", s, "ROW:COL, e.g. 2:3"))?;
    let row = number("cell", s, "row", r, "a number in 0..=65535")?;
    let col = number("cell", s, "column", c, "a number in 0..=65535")?;
    Ok(CellId::new(row, col))
}

/// A comma-separated list of cells, `ROW:COL,ROW:COL,...`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CellList(pub Vec<CellId>);

/// Parse a comma-separated list of `ROW:COL` (empty entries are skipped).
pub fn parse_cells(s: &str) -> Result<CellList, NotationError> {
    s.split(',').filter(|p| !p.trim().is_empty()).map(parse_cell).collect::<Result<_, _>>().map(CellList)
}

fn parse_time(what: &'static str, text: &str, part: &'static str, value: &str) -> Result<f64, NotationError> {
    let v: f64 = number(what, text, part, value, "a number of seconds >= 0")?;
    if !(v.is_finite() && v >= 0.0) {
        return Err(NotationError::Number {
            what,
            text: text.to_string(),
            part,
            value: value.to_string(),
            accepted: "a number of seconds >= 0",
        });
    }
    Ok(v)
}

/// Parse `ROW:COL@START+LENGTH` (seconds).
pub fn parse_freeze(s: &str) -> Result<(CellId, f64, f64), NotationError> {
    let expected = || form("freeze", s, "ROW:COL@START+LENGTH");
    let (cell, when) = s.split_once('@').ok_or_else(expected)?;
    let (start, len) = when.split_once('+').ok_or_else(expected)?;
    Ok((parse_cell(cell)?, parse_time("freeze", s, "start", start)?, parse_time("freeze", s, "length", len)?))
}

/// Parse `ROW:COL@TIME` (seconds).
pub fn parse_restart(s: &str) -> Result<(CellId, f64), NotationError> {
    let (cell, at) = s.split_once('@').ok_or_else(|| form("restart", s, "ROW:COL@TIME"))?;
    Ok((parse_cell(cell)?, parse_time("restart", s, "time", at)?))
}

/// Parse `KIND:ROW:COL@TIME` (kind: kill, freeze, thaw, restart).
pub fn parse_event(s: &str) -> Result<(FaultKind, CellId, f64), NotationError> {
    let (kind, rest) = s.split_once(':').ok_or_else(|| form("event", s, "KIND:ROW:COL@TIME"))?;
    let kind = match kind {
        "kill" => FaultKind::Kill,
        "freeze" => FaultKind::Freeze,
        "thaw" => FaultKind::Thaw,
        "restart" => FaultKind::Restart,
        other => return Err(NotationError::Kind(other.to_string())),
    };
    let (cell, at) = parse_restart(rest)?;
    Ok((kind, cell, at))
}

/// The name of a fault kind in [`parse_event`]'s form.
pub fn kind_name(kind: FaultKind) -> &'static str {
    match kind {
        FaultKind::Kill => "kill",
        FaultKind::Freeze => "freeze",
        FaultKind::Thaw => "thaw",
        FaultKind::Restart => "restart",
    }
}

/// Parse `X,Y` (finite numbers).
pub fn parse_point(s: &str) -> Result<[f32; 2], NotationError> {
    let (x, y) = s.split_once(',').ok_or_else(|| form("point", s, "X,Y"))?;
    let p = |part: &'static str, v: &str| -> Result<f32, NotationError> {
        let f: f32 = number("point", s, part, v, "a finite number")?;
        if f.is_finite() {
            Ok(f)
        } else {
            Err(NotationError::Number {
                what: "point",
                text: s.to_string(),
                part,
                value: v.to_string(),
                accepted: "a finite number",
            })
        }
    };
    Ok([p("x", x)?, p("y", y)?])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parsers_accept_and_name_errors() {
        assert_eq!(parse_cell("2:3"), Ok(CellId::new(2, 3)));
        assert!(parse_cell("2").unwrap_err().to_string().contains("ROW:COL"));
        assert!(parse_cell("a:3").unwrap_err().to_string().contains("row"));
        assert!(parse_cell("1:70000").unwrap_err().to_string().contains("0..=65535"));
        assert_eq!(parse_cells("0:0, 1:2").unwrap().0, vec![CellId::new(0, 0), CellId::new(1, 2)]);
        assert_eq!(parse_freeze("1:1@2+0.5"), Ok((CellId::new(1, 1), 2.0, 0.5)));
        assert!(parse_freeze("1:1@2").is_err());
        assert_eq!(parse_restart("0:3@1.5"), Ok((CellId::new(0, 3), 1.5)));
        assert!(parse_restart("0:3@-1").unwrap_err().to_string().contains(">= 0"));
        assert_eq!(parse_event("thaw:1:2@3"), Ok((FaultKind::Thaw, CellId::new(1, 2), 3.0)));
        assert!(parse_event("melt:1:2@3").unwrap_err().to_string().contains("accepted"));
        for kind in [FaultKind::Kill, FaultKind::Freeze, FaultKind::Thaw, FaultKind::Restart] {
            assert_eq!(parse_event(&format!("{}:0:0@1", kind_name(kind))).unwrap().0, kind);
        }
        assert_eq!(parse_point("-1.5, 2"), Ok([-1.5, 2.0]));
        assert!(parse_point("1").is_err());
        assert!(parse_point("1,inf").unwrap_err().to_string().contains("finite"));
    }
}

//! The text forms of a model's settings, as given on a command line for weight files without
//! metadata: variant (`absolute`, `relative`), neighbourhood (`chebyshev`, `manhattan`),
//! estimate order (`x-y`, `row-col`), state layout (`2/2/1/10`, see [`crate::io::parse_layout`])
//! and step range (`MIN..MAX`, by [`std::str::FromStr`] on [`StepRange`]). Every error quotes
//! the text and says what is accepted.

use std::str::FromStr;

use ncasense_agent::{EstimateOrder, Neighbourhood, StateLayout, Variant};

use crate::io::LayoutParseError;
use crate::StepRange;

/// Why a setting's text could not be read.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum NotationError {
    /// A name outside the accepted ones.
    #[error("{text:?}; accepted: {accepted}")]
    UnknownName {
        /// The text.
        text: String,
        /// The accepted names.
        accepted: &'static str,
    },
    /// A step range without `..`.
    #[error("{text:?}: expected MIN..MAX, e.g. 15..30")]
    StepRangeShape {
        /// The text.
        text: String,
    },
    /// A step range bound that is not a whole number.
    #[error("{text:?}: {bound} must be a whole number")]
    StepRangeBound {
        /// The text.
        text: String,
        /// `MIN` or `MAX`.
        bound: &'static str,
    },
    /// A state layout that is not four channel counts.
    #[error(transparent)]
    Layout(#[from] LayoutParseError),
}

fn unknown(text: &str, accepted: &'static str) -> NotationError {
    NotationError::UnknownName { text: text.to_string(), accepted }
}

/// `absolute` or `relative`.
pub fn parse_variant(text: &str) -> Result<Variant, NotationError> {
    match text {
        "absolute" => Ok(Variant::Absolute),
        "relative" => Ok(Variant::Relative),
        _ => Err(unknown(text, "absolute, relative")),
    }
}

/// `chebyshev` (or `moore`) or `manhattan` (or `von-neumann`).
pub fn parse_neighbourhood(text: &str) -> Result<Neighbourhood, NotationError> {
    Neighbourhood::from_name(text).ok_or_else(|| unknown(text, "chebyshev, manhattan"))
}

/// `x-y` or `row-col` (the order of a model's two estimate channels).
pub fn parse_estimate_order(text: &str) -> Result<EstimateOrder, NotationError> {
    EstimateOrder::from_name(text).ok_or_else(|| unknown(text, EstimateOrder::NAMES))
}

/// Four channel counts estimate/constants/sensor/hidden (e.g. `2/2/1/10`), or `absolute` /
/// `relative` for the paper's layouts.
pub fn parse_layout(text: &str) -> Result<StateLayout, NotationError> {
    Ok(crate::io::parse_layout(text)?)
}

impl FromStr for StepRange {
    type Err = NotationError;

    /// `MIN..MAX` (half-open), e.g. `15..30`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (a, b) = s.split_once("..").ok_or_else(|| NotationError::StepRangeShape { text: s.to_string() })?;
        let bound =
            |t: &str, bound| t.trim().parse().map_err(|_| NotationError::StepRangeBound { text: s.to_string(), bound });
        Ok(StepRange { min: bound(a, "MIN")?, max: bound(b, "MAX")? })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_and_unknown_ones_list_the_accepted() {
        assert_eq!(parse_variant("relative").unwrap(), Variant::Relative);
        assert_eq!(parse_variant("rel").unwrap_err().to_string(), "\"rel\"; accepted: absolute, relative");
        assert_eq!(parse_neighbourhood("manhattan").unwrap(), Neighbourhood::Manhattan);
        assert!(parse_neighbourhood("hex").unwrap_err().to_string().contains("chebyshev, manhattan"));
        assert_eq!(parse_estimate_order("row-col").unwrap(), EstimateOrder::RowCol);
        assert!(parse_estimate_order("yx").unwrap_err().to_string().contains(EstimateOrder::NAMES));
    }

    #[test]
    fn layouts_and_step_ranges() {
        assert_eq!(parse_layout("absolute").unwrap(), StateLayout::PAPER_ABSOLUTE);
        assert!(matches!(parse_layout("2/2/1"), Err(NotationError::Layout(_))));
        assert_eq!("15..30".parse::<StepRange>().unwrap(), StepRange::PAPER);
        assert_eq!(" 2 .. 4 ".parse::<StepRange>().unwrap(), StepRange { min: 2, max: 4 });
        assert_eq!("15-30".parse::<StepRange>().unwrap_err(), NotationError::StepRangeShape { text: "15-30".into() });
        let e = "a..30".parse::<StepRange>().unwrap_err();
        assert_eq!(e.to_string(), "\"a..30\": MIN must be a whole number");
        assert!("1..x".parse::<StepRange>().unwrap_err().to_string().contains("MAX"));
    }
}

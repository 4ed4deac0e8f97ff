//! The text forms of the camera tool's inputs: board or pixel point lists (`x,y;x,y;...` or
//! `kit-markers`), one point (`x,y`), a board region (`xmin,ymin,xmax,ymax`), a channel and a
//! polarity by name, a threshold (`otsu` or a level), and an object's name ([`footprint_by_name`]), each parsed by [`std::str::FromStr`] with an error that quotes the text
//! and says what is accepted.

use std::str::FromStr;

use crate::segment::{Channel, Polarity, Threshold};
use crate::shapes::Footprint;

/// The kit's fiducial marker centres (board mm, SPEC §1 frame), in the order
/// (-95,-95) (95,-95) (95,95) (-95,95): what `kit-markers` stands for.
pub const KIT_MARKER_POINTS: [[f64; 2]; 4] = [[-95.0, -95.0], [95.0, -95.0], [95.0, 95.0], [-95.0, 95.0]];

/// Why a point list, point, region or threshold could not be read.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum NotationError {
    /// An item of a point list is not two numbers.
    #[error("point {index} \"{item}\": expected \"x,y\"")]
    PointShape {
        /// 1-based position in the list.
        index: usize,
        /// The item.
        item: String,
    },
    /// An item of a point list has a coordinate that is not a finite number.
    #[error("point {index} \"{item}\": x and y must be finite numbers")]
    PointNumber {
        /// 1-based position in the list.
        index: usize,
        /// The item.
        item: String,
    },
    /// A point list has fewer than four points.
    #[error("{given} points given; need at least 4 (\"x,y;x,y;x,y;x,y\" or kit-markers)")]
    TooFewPoints {
        /// Points given.
        given: usize,
    },
    /// Pixel and board point lists of different lengths.
    #[error("{pixel} pixel points but {board} board points: they pair one to one")]
    Unpaired {
        /// Pixel points given.
        pixel: usize,
        /// Board points given.
        board: usize,
    },
    /// A single point is not two finite numbers.
    #[error("\"{text}\": expected \"x,y\" with finite numbers")]
    Point {
        /// The text.
        text: String,
    },
    /// A region is not four finite numbers with min < max.
    #[error("\"{text}\": expected \"xmin,ymin,xmax,ymax\" in mm with xmin < xmax, ymin < ymax")]
    Region {
        /// The text.
        text: String,
    },
    /// An object name is neither a kit object nor `ring`.
    #[error("object {name:?}: expected one of A B H J L S T Z X O I or ring")]
    Object {
        /// The name given.
        name: String,
    },
    /// A channel or polarity name outside the accepted ones.
    #[error("{text:?}; accepted: {accepted}")]
    Name {
        /// The text.
        text: String,
        /// The accepted names, comma-separated.
        accepted: String,
    },
    /// A threshold is neither `otsu` nor a level 0..=255.
    #[error("\"{text}\": expected otsu or a level 0..=255")]
    Threshold {
        /// The text.
        text: String,
    },
}

/// Four or more points "x,y", separated by ';' or spaces, or `kit-markers` for
/// [`KIT_MARKER_POINTS`].
#[derive(Clone, Debug, PartialEq)]
pub struct PointList(pub Vec<[f64; 2]>);

impl PointList {
    /// The points of `pixel` when given, checked to pair one to one with these (board) points.
    pub fn paired<'a>(&self, pixel: Option<&'a PointList>) -> Result<Option<&'a [[f64; 2]]>, NotationError> {
        match pixel {
            Some(p) if p.0.len() != self.0.len() => {
                Err(NotationError::Unpaired { pixel: p.0.len(), board: self.0.len() })
            }
            p => Ok(p.map(|p| p.0.as_slice())),
        }
    }
}

/// One point "x,y".
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point(pub [f64; 2]);

/// A board region "xmin,ymin,xmax,ymax" in mm, with xmin < xmax and ymin < ymax.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RegionMm(pub [f64; 4]);

/// The finite numbers of a comma-separated text (`None` for each item that is not one).
fn numbers(text: &str) -> Vec<Option<f64>> {
    text.split(',').map(|t| t.trim().parse::<f64>().ok().filter(|v| v.is_finite())).collect()
}

impl FromStr for PointList {
    type Err = NotationError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s.trim() == "kit-markers" {
            return Ok(PointList(KIT_MARKER_POINTS.to_vec()));
        }
        let mut points = Vec::new();
        for (i, item) in s.split([';', ' ']).filter(|t| !t.is_empty()).enumerate() {
            let (index, owned) = (i + 1, item.to_string());
            match (item.split(',').count(), numbers(item).as_slice()) {
                (2, [Some(x), Some(y)]) => points.push([*x, *y]),
                (2, _) => return Err(NotationError::PointNumber { index, item: owned }),
                _ => return Err(NotationError::PointShape { index, item: owned }),
            }
        }
        if points.len() < 4 {
            return Err(NotationError::TooFewPoints { given: points.len() });
        }
        Ok(PointList(points))
    }
}

impl FromStr for Point {
    type Err = NotationError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match numbers(s).as_slice() {
            [Some(x), Some(y)] => Ok(Point([*x, *y])),
            _ => Err(NotationError::Point { text: s.to_string() }),
        }
    }
}

impl FromStr for RegionMm {
    type Err = NotationError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match numbers(s).as_slice() {
            [Some(a), Some(b), Some(c), Some(d)] if a < c && b < d => Ok(RegionMm([*a, *b, *c, *d])),
            _ => Err(NotationError::Region { text: s.to_string() }),
        }
    }
}

impl FromStr for Threshold {
    type Err = NotationError;

    /// `otsu` (any case) or a fixed level 0..=255.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s.eq_ignore_ascii_case("otsu") {
            return Ok(Threshold::Otsu);
        }
        s.parse::<u8>().map(Threshold::Fixed).map_err(|_| NotationError::Threshold { text: s.to_string() })
    }
}

/// The value of `names` that `text` is (any case), or an error listing them.
fn named<T: Copy>(text: &str, names: &[&str], values: &[T]) -> Result<T, NotationError> {
    names
        .iter()
        .position(|n| n.eq_ignore_ascii_case(text.trim()))
        .map(|i| values[i])
        .ok_or_else(|| NotationError::Name { text: text.to_string(), accepted: names.join(", ") })
}

impl Channel {
    /// The channels' names, in the order of the enum.
    pub const NAMES: [&'static str; 5] = ["luma", "red", "green", "blue", "chroma"];
}

impl FromStr for Channel {
    type Err = NotationError;

    /// One of [`Channel::NAMES`] (any case).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        use Channel::*;
        named(s, &Channel::NAMES, &[Luma, Red, Green, Blue, Chroma])
    }
}

impl Polarity {
    /// The polarities' names, in the order of the enum.
    pub const NAMES: [&'static str; 2] = ["bright", "dark"];
}

impl FromStr for Polarity {
    type Err = NotationError;

    /// `bright` or `dark` (any case).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        named(s, &Polarity::NAMES, &[Polarity::Bright, Polarity::Dark])
    }
}

/// The footprint named `name`: a kit object (one letter of A B H J L S T Z X O I, any case) or
/// `ring` (outer radius 37.5 mm, hole radius 18.75 mm, the hole's centre `hole_offset_mm` along
/// its x axis).
pub fn footprint_by_name(name: &str, hole_offset_mm: f64) -> Result<Footprint, NotationError> {
    if name.eq_ignore_ascii_case("ring") {
        return Ok(Footprint::ring(37.5, 18.75, [hole_offset_mm, 0.0]));
    }
    let mut chars = name.chars();
    match (chars.next(), chars.next()) {
        (Some(c), None) => Footprint::kit_object(c),
        _ => None,
    }
    .ok_or_else(|| NotationError::Object { name: name.to_string() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn point_lists_parse_with_either_separator_or_as_the_kit_markers() {
        let p: PointList = "-95,-95;95,-95 95,95;-95,95;0,1.5".parse().unwrap();
        assert_eq!(p.0, vec![[-95.0, -95.0], [95.0, -95.0], [95.0, 95.0], [-95.0, 95.0], [0.0, 1.5]]);
        assert_eq!(" kit-markers ".parse::<PointList>().unwrap().0, KIT_MARKER_POINTS.to_vec());
    }

    #[test]
    fn bad_point_lists_name_the_item() {
        let e = "1,2;3,4;5".parse::<PointList>().unwrap_err();
        assert_eq!(e.to_string(), "point 3 \"5\": expected \"x,y\"");
        let e = "1,2;3,nan;5,6;7,8".parse::<PointList>().unwrap_err();
        assert_eq!(e, NotationError::PointNumber { index: 2, item: "3,nan".into() });
        let e = "1,2;3,4;5,6".parse::<PointList>().unwrap_err();
        assert_eq!(e, NotationError::TooFewPoints { given: 3 });
        assert!("1,2,3;3,4;5,6;7,8".parse::<PointList>().is_err());
        let board: PointList = "kit-markers".parse().unwrap();
        let five: PointList = "1,2;3,4;5,6;7,8;9,10".parse().unwrap();
        assert_eq!(board.paired(None).unwrap(), None);
        assert_eq!(board.paired(Some(&board)).unwrap(), Some(&KIT_MARKER_POINTS[..]));
        assert_eq!(board.paired(Some(&five)).unwrap_err(), NotationError::Unpaired { pixel: 5, board: 4 });
    }

    #[test]
    fn points_regions_and_thresholds() {
        assert_eq!("-12, 3.5".parse::<Point>().unwrap(), Point([-12.0, 3.5]));
        assert!("1".parse::<Point>().is_err() && "1,inf".parse::<Point>().is_err());
        assert_eq!("-10,-5,10,5".parse::<RegionMm>().unwrap(), RegionMm([-10.0, -5.0, 10.0, 5.0]));
        let e = "10,-5,-10,5".parse::<RegionMm>().unwrap_err();
        assert!(e.to_string().contains("xmin < xmax"), "{e}");
        assert_eq!("OTSU".parse::<Threshold>().unwrap(), Threshold::Otsu);
        assert_eq!("200".parse::<Threshold>().unwrap(), Threshold::Fixed(200));
        assert_eq!("Chroma".parse::<Channel>().unwrap(), Channel::Chroma);
        assert_eq!("dark".parse::<Polarity>().unwrap(), Polarity::Dark);
        let e = "alpha".parse::<Channel>().unwrap_err();
        assert_eq!(e.to_string(), "\"alpha\"; accepted: luma, red, green, blue, chroma");
        assert!(Polarity::NAMES.iter().all(|n| n.parse::<Polarity>().unwrap().name() == *n));
        assert!(footprint_by_name("t", 0.0).is_ok() && footprint_by_name("Ring", 5.0).is_ok());
        assert_eq!(footprint_by_name("TT", 0.0).unwrap_err(), NotationError::Object { name: "TT".into() });
        assert!(footprint_by_name("Q", 0.0).is_err());
        assert_eq!("256".parse::<Threshold>().unwrap_err().to_string(), "\"256\": expected otsu or a level 0..=255");
    }
}

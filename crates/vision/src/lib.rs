//! Camera ground truth: the contact face's centre from a photo, in board millimetres.
//!
//! The paper labels every placement with a camera: a bright, single-colour object on a dark board
//! is photographed from above and the centroid of its contact face, mapped into the board frame
//! (SPEC §1), is the target the agents learn. A lab collecting its own data set needs the same
//! tool; this module is it, in four steps:
//!
//! 1. **Registration** ([`homography`], [`markers`]): four or more known board points (fiducial
//!    markers at positions given in mm) are found in the photo, automatically for the supported
//!    marker (see [`markers`]) or given as pixel coordinates, and a normalised DLT homography maps
//!    image pixels to board millimetres, with its reprojection error.
//! 2. **Segmentation** ([`segment`]): a brightness or colour channel is thresholded (Otsu's method
//!    or a given level), connected regions are labelled, the largest one is kept and its holes are
//!    filled only when asked (a ring stays a ring).
//! 3. **Perspective-correct moments** ([`moments`]): every pixel of the region is mapped through
//!    the homography as a small quadrilateral and the area centroid is computed in the board
//!    frame; the image centroid mapped as a point would be biased under a tilted camera.
//! 4. **Location** ([`locate`](mod@locate)): centre (x, y mm), area (mm²) and confidence flags (touches the
//!    image border, several large regions, area far from the expected one); [`label`] walks a
//!    folder of placements and writes the kit's `center_of_mass_estimate.csv`; [`overlay`] draws
//!    the result on the photo for checking by eye.
//!
//! [`notation`] reads the text forms of points, regions and thresholds; [`reports`] holds what
//! the tool reports (located photo, labelled folder, rendered truth) as serializable records.
//!
//! [`render`](mod@render) draws the twin's objects under a known pinhole camera (tilt, lighting gradient,
//! blur, noise, anti-aliasing), so the whole chain is tested against exact truth.
#![forbid(unsafe_code)]
#![deny(missing_docs)]

pub mod homography;
pub mod label;
pub mod locate;
pub mod markers;
pub mod moments;
pub mod notation;
pub mod overlay;
pub mod render;
pub mod reports;
pub mod segment;
pub mod shapes;

pub use homography::{Homography, Registration};
pub use label::{
    label_folder, load_image, locate_photo, write_centre_csv, LabelOptions, LabelOutcome, LabelStatus, PhotoResult,
    CENTRE_CSV,
};
pub use locate::{locate, ConfidenceFlags, LocateOptions, Location};
pub use markers::{detect_markers, mark_markers_at_points, marker_candidates, DetectedMarker, MarkerOptions};
pub use moments::{board_moments, BoardMoments};
pub use notation::{footprint_by_name, NotationError, Point, PointList, RegionMm, KIT_MARKER_POINTS};
pub use overlay::{draw_overlay, save_image, BoardGrid};
pub use render::{render, PinholeCamera, Scene, SceneObject};
pub use reports::{render_kit_photo, KitPhoto, LabelSummary, LocateReport, PhotoTruth, RenderReport};
pub use segment::{Channel, Connectivity, Mask, OtsuSplit, Polarity, SegmentOptions, Threshold};
pub use shapes::Footprint;

use std::path::PathBuf;

/// Everything that can go wrong while registering, segmenting or labelling a photo.
#[derive(Debug, thiserror::Error)]
pub enum VisionError {
    /// The image file could not be opened or decoded.
    #[error("cannot read image {path}: {cause}")]
    ImageRead {
        /// The file.
        path: PathBuf,
        /// The decoder's reason.
        cause: image::ImageError,
    },
    /// The image file is larger than [`ncasense_fsio::limits::PHOTO`] (nothing past the limit
    /// was read).
    #[error(transparent)]
    TooLarge(ncasense_fsio::ReadError),
    /// An image could not be encoded or written.
    #[error("cannot write image {path}: {cause}")]
    ImageWrite {
        /// The file.
        path: PathBuf,
        /// The encoder's reason.
        cause: image::ImageError,
    },
    /// A file or folder could not be read or written.
    #[error("{action} {path}: {cause}")]
    Io {
        /// What was being done ("cannot write", "cannot list folder").
        action: &'static str,
        /// The file or folder.
        path: PathBuf,
        /// The operating system's reason.
        cause: std::io::Error,
    },
    /// Pixel and board point lists differ in length or have too few points.
    #[error(
        "point correspondences: {pixel} pixel points and {board} board points given; need the same number, at least 4"
    )]
    PointCount {
        /// Number of pixel points.
        pixel: usize,
        /// Number of board points.
        board: usize,
    },
    /// The points do not determine a homography (duplicates, three of four collinear, ...).
    #[error("degenerate {which} points: {reason}")]
    DegeneratePoints {
        /// "pixel" or "board".
        which: &'static str,
        /// What is wrong with them.
        reason: String,
    },
    /// A point or parameter is not a finite number in its accepted range.
    #[error("invalid {field} = {value}: accepted {accepted}")]
    InvalidParameter {
        /// The parameter's name.
        field: &'static str,
        /// The value given, as text.
        value: String,
        /// The accepted range, in words.
        accepted: &'static str,
    },
    /// Automatic marker detection found too few markers.
    #[error("found {found} fiducial markers, need {expected} (white square with a concentric black square of half its side, see vision::markers); give --pixel-points instead")]
    MarkersNotFound {
        /// Markers found.
        found: usize,
        /// Markers needed (the number of board points).
        expected: usize,
    },
    /// No foreground region passed the threshold.
    #[error(
        "no object found: no region of at least {min_pixels} pixels on the {polarity} side of threshold {threshold}"
    )]
    NoObject {
        /// The threshold used (0..=255).
        threshold: u8,
        /// "bright" or "dark".
        polarity: &'static str,
        /// The smallest region size accepted.
        min_pixels: usize,
    },
    /// Otsu's two classes are too close in value: the photo shows no object against the board.
    #[error("no object found: the threshold's two classes differ by only {contrast:.1} grey levels (at least {needed} needed): is the object in view and lit?")]
    NoContrast {
        /// Difference of the class means, grey levels.
        contrast: f64,
        /// The least accepted difference.
        needed: f64,
    },
    /// The object's region reaches the camera's horizon line, so it has no finite board area.
    #[error("the region crosses the homography's horizon: the board points do not match this photo")]
    BeyondHorizon,
    /// A label folder held no photo, or several where one was expected.
    #[error("{folder}: {reason}")]
    Placement {
        /// The placement folder.
        folder: PathBuf,
        /// What is wrong.
        reason: String,
    },
}

/// Checks that a value is finite, naming the field in the error.
pub(crate) fn finite(field: &'static str, value: f64) -> Result<f64, VisionError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(VisionError::InvalidParameter { field, value: value.to_string(), accepted: "a finite number" })
    }
}

#[cfg(test)]
mod tests;

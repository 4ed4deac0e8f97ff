//! The sensor board of SPEC §1 as a digital twin: coil geometry, objects as polygons,
//! the physics from a placed object to LDC1614 28-bit codes, calibration by simulated
//! indentation, and the characterization metrics the paper reports.
//!
//! The hardware is not on hand and the paper's recordings are not public, so the twin stands
//! in for both; everything downstream (data sets, training, experiments) treats its output
//! exactly like real recordings. Pieces:
//! - [`geometry`]: [`BoardGeometry`], [`CoilGeometry`] (board frame of SPEC §1);
//! - [`polygon`]: faces with holes, centroid, exact overlap with a coil's square;
//! - [`objects`]: the catalogue (A B H J L S T Z X, O, I, unseen shapes), user objects, placements;
//! - [`physics`]: [`TwinParameters`] and the step functions;
//! - [`ldc_codes`]: resonance frequency, 28-bit codes, error flags;
//! - [`twin`]: [`BoardTwin`], sampling with noise, drift and faults;
//! - [`paths`]: objects moving along lines, circles and walks, recorded frame by frame;
//! - [`motion`]: the JSON motion script (objects over time) that simulations and data sets share;
//! - [`polyfit`], [`calibration`]: indentation procedure, per-coil polynomial, apply to codes;
//! - [`characterize`]: sensitivity, range, crosstalk, RMSE, hysteresis, repeatability;
//! - [`report`]: one placement's mean readings as JSON or board-shaped tables, indentation runs
//!   and the characterization of a twin.
#![forbid(unsafe_code)]
#![deny(missing_docs)]

use std::path::PathBuf;

pub mod calibration;
pub mod characterize;
pub mod csv;
pub mod geometry;
pub mod ldc_codes;
pub mod motion;
pub mod objects;
pub mod paths;
pub mod physics;
pub mod polyfit;
pub mod polygon;
pub mod report;
#[doc(hidden)]
pub mod testdir;
pub mod twin;

pub use calibration::{Calibration, CoilCalibration, IndentationProtocol, IndentationRecord};
pub use characterize::{characterize, CharacterizationReport};
pub use geometry::{BoardGeometry, CoilGeometry, GeometryError};
pub use ldc_codes::LdcReading;
pub use objects::{ObjectShape, Placement};
pub use physics::{ParameterError, TwinParameters};
pub use polygon::{Polygon, PolygonError};
pub use twin::{BoardTwin, CoilFault, FaultSpec};

/// What can go wrong in the board module.
#[derive(Debug, thiserror::Error)]
pub enum BoardError {
    /// An object's face or mass is not acceptable.
    #[error("object {name:?} refused: {reason}")]
    InvalidObject {
        /// The object's name.
        name: String,
        /// Why.
        reason: String,
    },
    /// Geometry or twin parameters out of range.
    #[error("invalid board parameters: {0}")]
    InvalidParameters(String),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The system's error.
        source: std::io::Error,
    },
    /// A JSON file is malformed.
    #[error("{path}: {message}")]
    Json {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        message: String,
    },
    /// A CSV file is malformed.
    #[error("{path}:{line}: {message}")]
    Csv {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A calibration cannot be fitted or does not fit the board.
    #[error("calibration: {0}")]
    Calibration(String),
    /// A file is past its size limit or is not text.
    #[error(transparent)]
    Read(ncasense_fsio::ReadError),
}

impl From<ncasense_fsio::ReadError> for BoardError {
    fn from(e: ncasense_fsio::ReadError) -> Self {
        match e {
            ncasense_fsio::ReadError::Io { path, source } => BoardError::Io { path, source },
            other => BoardError::Read(other),
        }
    }
}

//! The settings a user gives for a live board, as `ncasense live`, `ncasense replay` and
//! `ncasense swarm ... --sensor port PATH` take them (clap groups under the `clap` feature):
//! the board's size and row order ([`BoardOptions`]) and how a port's frames become readings
//! ([`PortOptions`]). [`PortOptions::stream`] loads the calibration, checks it against the
//! board and checks every setting, naming the flag a refused value came from.

use std::path::PathBuf;

use ncasense_board::{BoardError, Calibration};

use super::readings::CoilCurve;
use super::stream::{StreamConfig, StreamError};
use crate::decoder::WireMode;

/// The board: its size and the row order the model expects.
#[derive(Clone, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct BoardOptions {
    /// Coil rows of the board (a port's frames carry rows * cols channels, at most 255).
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 4))]
    pub rows: usize,
    /// Coil columns of the board.
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 4))]
    pub cols: usize,
    /// Hand the agent at row r the reading of row rows-1-r: the reference kit's models were
    /// trained on recordings whose row 0 lies at +y (see the kit fixtures' README).
    #[cfg_attr(feature = "clap", arg(long))]
    pub flip_rows: bool,
}

impl Default for BoardOptions {
    /// The paper's 4 x 4 board, rows as recorded.
    fn default() -> Self {
        BoardOptions { rows: 4, cols: 4, flip_rows: false }
    }
}

/// How a port's frames become readings.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct PortOptions {
    /// Port: baud rate (ignored by USB serial and pseudo-terminals).
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 115_200))]
    pub baud: u32,
    /// Port: wire form of the stream.
    #[cfg_attr(feature = "clap", arg(long, value_enum, default_value_t = WireMode::Auto))]
    pub wire: WireMode,
    /// Port: per-coil calibration file (readings are then grams); without it readings are
    /// (baseline - code) / --codes-per-unit.
    #[cfg_attr(feature = "clap", arg(long))]
    pub calibration: Option<PathBuf>,
    /// Port: codes per unit of an uncalibrated reading (the data sets use 256).
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 256.0))]
    pub codes_per_unit: f64,
    /// Port: frames averaged for the baseline at the start (keep the board empty meanwhile),
    /// 1..=72000.
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 20))]
    pub baseline_frames: usize,
    /// Port: readings below this (a finite number) are set to 0 (the kit's thresholded data use
    /// 25 or 40 g).
    #[cfg_attr(feature = "clap", arg(long))]
    pub threshold: Option<f64>,
}

impl Default for PortOptions {
    /// The data sets' defaults, as [`StreamConfig::new`] has them (uncalibrated).
    fn default() -> Self {
        PortOptions {
            baud: 115_200,
            wire: WireMode::Auto,
            calibration: None,
            codes_per_unit: 256.0,
            baseline_frames: 20,
            threshold: None,
        }
    }
}

/// Why [`PortOptions::stream`] refuses the options.
#[derive(Debug, thiserror::Error)]
pub enum PortOptionsError {
    /// The calibration file cannot be read.
    #[error("--calibration {}", path.display())]
    Calibration {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: BoardError,
    },
    /// The calibration is for a board of another size.
    #[error(
        "--calibration {}: {cal_rows} x {cal_cols} coils ({curves} curves), but the board is --rows {rows} --cols \
         {cols}: calibrate a board of the same size (ncasense board calibrate --rows/--cols)",
        path.display()
    )]
    CalibrationSize {
        /// The file.
        path: PathBuf,
        /// The calibration's rows.
        cal_rows: usize,
        /// The calibration's columns.
        cal_cols: usize,
        /// Its coil curves.
        curves: usize,
        /// The board's rows.
        rows: usize,
        /// The board's columns.
        cols: usize,
    },
    /// A setting is out of range; `flag` names the flag and its value.
    #[error("{flag}")]
    Setting {
        /// The flag and the refused value, e.g. `--baud 0`.
        flag: String,
        /// The range it breaks.
        #[source]
        source: StreamError,
    },
}

impl PortOptions {
    /// The frame stream of the port at `path` for `board`, and a description of how its
    /// readings are made. Loads the calibration and checks that it fits the board.
    pub fn stream(&self, path: &str, board: &BoardOptions) -> Result<(StreamConfig, String), PortOptionsError> {
        let (rows, cols) = (board.rows, board.cols);
        let (curve, scale): (Option<Box<dyn CoilCurve + Send>>, String) = match &self.calibration {
            Some(p) => {
                let cal =
                    Calibration::load(p).map_err(|source| PortOptionsError::Calibration { path: p.clone(), source })?;
                if cal.rows != rows || cal.cols != cols || cal.coils.len() != rows * cols {
                    return Err(PortOptionsError::CalibrationSize {
                        path: p.clone(),
                        cal_rows: cal.rows,
                        cal_cols: cal.cols,
                        curves: cal.coils.len(),
                        rows,
                        cols,
                    });
                }
                (Some(Box::new(cal)), format!("calibrated (g) by {}", p.display()))
            }
            None => (None, format!("uncalibrated: (baseline - code) / {}", self.codes_per_unit)),
        };
        let mut stream = StreamConfig::new(path, rows, cols);
        stream.baud = self.baud;
        stream.wire = self.wire;
        stream.codes_per_unit = self.codes_per_unit;
        stream.curve = curve;
        stream.baseline_frames = self.baseline_frames;
        stream.threshold = self.threshold;
        if let Err(source) = stream.check() {
            // Name the flag the refused value came from.
            let flag = match &source {
                StreamError::Baud => format!("--baud {}", self.baud),
                StreamError::BaselineFrames(n) => format!("--baseline-frames {n}"),
                StreamError::Threshold(t) => format!("--threshold {t}"),
                StreamError::CodesPerUnit(c) => format!("--codes-per-unit {c}"),
                _ => format!("--rows {rows} --cols {cols}"),
            };
            return Err(PortOptionsError::Setting { flag, source });
        }
        Ok((stream, scale))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refused_settings_name_their_flag() {
        let board = BoardOptions::default();
        let flag = |o: PortOptions, b: &BoardOptions| o.stream("/dev/null", b).err().expect("refused").to_string();
        assert_eq!(flag(PortOptions { baud: 0, ..PortOptions::default() }, &board), "--baud 0");
        assert_eq!(flag(PortOptions { baseline_frames: 0, ..PortOptions::default() }, &board), "--baseline-frames 0");
        let nan = PortOptions { threshold: Some(f64::NAN), ..PortOptions::default() };
        assert_eq!(flag(nan, &board), "--threshold NaN");
        assert_eq!(flag(PortOptions { codes_per_unit: -1.0, ..PortOptions::default() }, &board), "--codes-per-unit -1");
        let wide = BoardOptions { rows: 16, cols: 16, flip_rows: false };
        assert_eq!(flag(PortOptions::default(), &wide), "--rows 16 --cols 16");
        let (stream, scale) = PortOptions::default().stream("/dev/null", &board).unwrap();
        assert_eq!((stream.rows, stream.cols, stream.baseline_frames), (4, 4, 20));
        assert_eq!(scale, "uncalibrated: (baseline - code) / 256");
    }

    #[test]
    fn a_calibration_of_another_board_is_refused_by_name() {
        let dir = ncasense_board::testdir::TestDir::new("port-options");
        let missing = dir.path().join("missing.json");
        let o = PortOptions { calibration: Some(missing), ..PortOptions::default() };
        let e = o.stream("/dev/null", &BoardOptions::default()).err().expect("refused");
        assert!(matches!(e, PortOptionsError::Calibration { .. }), "{e:?}");
        assert!(e.to_string().contains("missing.json"));
        let twin = ncasense_board::BoardTwin::new(
            ncasense_board::BoardGeometry::PAPER,
            ncasense_board::TwinParameters::default(),
            0,
        )
        .unwrap();
        let cal = ncasense_board::report::paper_calibration(&twin).unwrap();
        let path = dir.path().join("cal.json");
        cal.save(&path).unwrap();
        let o = PortOptions { calibration: Some(path), ..PortOptions::default() };
        let e = o.stream("/dev/null", &BoardOptions { rows: 2, cols: 8, flip_rows: false }).err().expect("refused");
        assert!(e.to_string().contains("4 x 4 coils (16 curves), but the board is --rows 2 --cols 8"), "{e}");
        let (_, scale) = o.stream("/dev/null", &BoardOptions::default()).unwrap();
        assert!(scale.starts_with("calibrated (g) by"));
    }
}

//! Option groups shared by `ncasense live` and `ncasense swarm ... --sensor port PATH`
//! (flattened into both with `#[command(flatten)]`): the board's size and row order, and how a
//! port's frames become readings.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;
use ncasense::device::session::{CoilCurve, StreamConfig, StreamError};

use ncasense::device::WireMode;

/// The board: its size and the row order the model expects.
#[derive(Args, Clone, Debug)]
pub struct BoardOptions {
    /// Coil rows of the board (a port's frames carry rows * cols channels, at most 255).
    #[arg(long, default_value_t = 4)]
    pub rows: usize,
    /// Coil columns of the board.
    #[arg(long, default_value_t = 4)]
    pub cols: usize,
    /// Hand the agent at row r the reading of row rows-1-r: the reference kit's models were
    /// trained on recordings whose row 0 lies at +y (see the kit fixtures' README).
    #[arg(long)]
    pub flip_rows: bool,
}

/// How a port's frames become readings.
#[derive(Args, Clone, Debug)]
pub struct PortOptions {
    /// Port: baud rate (ignored by USB serial and pseudo-terminals).
    #[arg(long, default_value_t = 115_200)]
    pub baud: u32,
    /// Port: wire form of the stream.
    #[arg(long, value_enum, default_value_t = WireMode::Auto)]
    pub wire: WireMode,
    /// Port: per-coil calibration file (readings are then grams); without it readings are
    /// (baseline - code) / --codes-per-unit.
    #[arg(long)]
    pub calibration: Option<PathBuf>,
    /// Port: codes per unit of an uncalibrated reading (the data sets use 256).
    #[arg(long, default_value_t = 256.0)]
    pub codes_per_unit: f64,
    /// Port: frames averaged for the baseline at the start (keep the board empty meanwhile),
    /// 1..=72000.
    #[arg(long, default_value_t = 20)]
    pub baseline_frames: usize,
    /// Port: readings below this (a finite number) are set to 0 (the kit's thresholded data use
    /// 25 or 40 g).
    #[arg(long)]
    pub threshold: Option<f64>,
}

impl PortOptions {
    /// The frame stream of the port at `path` for `board`, and a description of how its
    /// readings are made. Loads the calibration and checks that it fits the board.
    pub fn stream(&self, path: &str, board: &BoardOptions) -> Result<(StreamConfig, String)> {
        let (rows, cols) = (board.rows, board.cols);
        let (curve, scale): (Option<Box<dyn CoilCurve + Send>>, String) = match &self.calibration {
            Some(p) => {
                let cal =
                    ncasense::board::Calibration::load(p).with_context(|| format!("--calibration {}", p.display()))?;
                if cal.rows != rows || cal.cols != cols || cal.coils.len() != rows * cols {
                    bail!(
                        "--calibration {}: {} x {} coils ({} curves), but the board is --rows {rows} --cols {cols}: \
                         calibrate a board of the same size (ncasense board calibrate --rows/--cols)",
                        p.display(),
                        cal.rows,
                        cal.cols,
                        cal.coils.len()
                    );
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
        if let Err(e) = stream.check() {
            // Name the flag the refused value came from.
            let flag = match &e {
                StreamError::Baud => format!("--baud {}", self.baud),
                StreamError::BaselineFrames(n) => format!("--baseline-frames {n}"),
                StreamError::Threshold(t) => format!("--threshold {t}"),
                StreamError::CodesPerUnit(c) => format!("--codes-per-unit {c}"),
                _ => format!("--rows {rows} --cols {cols}"),
            };
            return Err(anyhow::Error::new(e).context(flag));
        }
        Ok((stream, scale))
    }
}

//! Which models can be exported how: the checks `ncasense export` and `ncasense int8-report`
//! make before they write code or compare precisions, and the int8 quantization from a data
//! set's readings that both run.
//!
//! An f32 model exports as it is (its weights are checked by [`crate::c_header`] and
//! [`crate::rust_module`]). An int8 model needs activation ranges, taken from calibration
//! readings of the board the model runs on: one reading per coil (one sensor channel), a board
//! with samples, and for the absolute variant the model's pitch (its estimates are positions in
//! mm; another pitch would put them elsewhere).

use ncasense_agent::Variant;
use ncasense_model::quantize::{calibrate, quantize, QuantizeError, QuantizedModel};
use ncasense_model::{NcaConfig, NcaModel};
use rand::seq::SliceRandom;
use rand::Rng;

/// The board a calibration data set was recorded on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CalibrationBoard {
    /// Coil rows.
    pub rows: usize,
    /// Coil columns.
    pub cols: usize,
    /// Coil pitch, mm.
    pub pitch_mm: f64,
    /// Samples the data set holds.
    pub samples: usize,
}

/// Why a model cannot be quantized or compared with calibration data.
#[derive(Debug, thiserror::Error)]
pub enum CompatError {
    /// Data sets hold one reading per coil; the model reads more channels per cell.
    #[error("data sets hold one reading per coil; the model has {sensor} sensor channels")]
    SensorChannels {
        /// The model's sensor channels.
        sensor: usize,
    },
    /// The data set has no samples.
    #[error("the data set has no samples")]
    NoSamples,
    /// The board's pitch is not the absolute model's.
    #[error("the board's pitch is {board} mm but the model's is {model} mm; the model's positions would not match")]
    Pitch {
        /// The board's pitch, mm.
        board: f64,
        /// The model's pitch, mm.
        model: f32,
    },
    /// Two data sets for one comparison are for different boards.
    #[error("board {found:?} (rows, cols) differs from the test set's {expected:?}")]
    BoardMismatch {
        /// The test set's board.
        expected: (usize, usize),
        /// This set's board.
        found: (usize, usize),
    },
    /// No calibration samples asked for, or none to draw from.
    #[error("int8 calibration needs at least 1 sample; {asked} asked for, {available} available")]
    NoCalibrationSamples {
        /// Samples asked for.
        asked: usize,
        /// Samples to draw from.
        available: usize,
    },
    /// Calibrating or quantizing failed.
    #[error("calibrating the int8 activation ranges: {0}")]
    Quantize(#[from] QuantizeError),
}

/// Check that `config`'s model can be calibrated with (and scored on) a data set of `board`:
/// one sensor channel, samples, and for the absolute variant the same pitch (within 1e-6 mm).
pub fn check_calibration_board(config: &NcaConfig, board: &CalibrationBoard) -> Result<(), CompatError> {
    if config.layout.sensor != 1 {
        return Err(CompatError::SensorChannels { sensor: config.layout.sensor });
    }
    if board.samples == 0 {
        return Err(CompatError::NoSamples);
    }
    if config.variant == Variant::Absolute && (board.pitch_mm - f64::from(config.pitch)).abs() > 1e-6 {
        return Err(CompatError::Pitch { board: board.pitch_mm, model: config.pitch });
    }
    Ok(())
}

/// Quantize `model` for a `rows x cols` board with activation ranges from `count` of
/// `readings` drawn at random (all of them when fewer).
pub fn quantize_from_readings<R: Rng>(
    model: &NcaModel,
    rows: usize,
    cols: usize,
    readings: &[&[f32]],
    count: usize,
    rng: &mut R,
) -> Result<QuantizedModel, CompatError> {
    if count == 0 || readings.is_empty() {
        return Err(CompatError::NoCalibrationSamples { asked: count, available: readings.len() });
    }
    let chosen: Vec<&[f32]> = readings.choose_multiple(rng, count.min(readings.len())).copied().collect();
    let ranges = calibrate(model, rows, cols, chosen, rng)?;
    Ok(quantize(model, &ranges)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    const PAPER_BOARD: CalibrationBoard = CalibrationBoard { rows: 4, cols: 4, pitch_mm: 37.5, samples: 10 };

    #[test]
    fn boards_that_fit_and_those_that_do_not() {
        let absolute = NcaConfig::paper_absolute();
        check_calibration_board(&absolute, &PAPER_BOARD).unwrap();
        let e = check_calibration_board(&absolute, &CalibrationBoard { pitch_mm: 30.0, ..PAPER_BOARD }).unwrap_err();
        assert!(e.to_string().contains("pitch is 30 mm but the model's is 37.5 mm"), "{e}");
        // The relative variant's estimate is in tiles: any pitch.
        check_calibration_board(&NcaConfig::paper_relative(), &CalibrationBoard { pitch_mm: 30.0, ..PAPER_BOARD })
            .unwrap();
        let e = check_calibration_board(&absolute, &CalibrationBoard { samples: 0, ..PAPER_BOARD }).unwrap_err();
        assert!(matches!(e, CompatError::NoSamples), "{e}");
        let mut two = absolute;
        two.layout.sensor = 2;
        let e = check_calibration_board(&two, &PAPER_BOARD).unwrap_err();
        assert!(matches!(e, CompatError::SensorChannels { sensor: 2 }), "{e}");
    }

    #[test]
    fn quantizes_from_drawn_readings() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let model = NcaModel::random(NcaConfig::paper_absolute(), 0.05, &mut rng);
        let readings: Vec<Vec<f32>> = (0..5).map(|i| (0..16).map(|k| ((i * 16 + k) % 7) as f32).collect()).collect();
        let refs: Vec<&[f32]> = readings.iter().map(Vec::as_slice).collect();
        let q = quantize_from_readings(&model, 4, 4, &refs, 3, &mut rng).unwrap();
        assert_eq!(q.w1.len(), model.w1.len());
        let e = quantize_from_readings(&model, 4, 4, &refs, 0, &mut rng).unwrap_err();
        assert!(matches!(e, CompatError::NoCalibrationSamples { asked: 0, available: 5 }), "{e}");
        let e = quantize_from_readings(&model, 4, 4, &[], 3, &mut rng).unwrap_err();
        assert!(matches!(e, CompatError::NoCalibrationSamples { asked: 3, available: 0 }), "{e}");
        let e = quantize_from_readings(&model, 3, 3, &refs, 3, &mut rng).unwrap_err();
        assert!(e.to_string().contains("calibration sample"), "{e}");
    }
}

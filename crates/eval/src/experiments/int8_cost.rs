//! What int8 costs on a data set: a model quantized with activation ranges drawn from a data
//! set's readings (`ncasense export --precision int8`), and the f32 model against its int8
//! quantization on the same test samples, same step counts and fire masks (`ncasense
//! int8-report`).

use std::path::{Path, PathBuf};

use ncasense_data::{Dataset, ReadingKind};
use ncasense_firmware::compat::{check_calibration_board, quantize_from_readings, CalibrationBoard, CompatError};
use ncasense_model::precision::{compare_precision, EvalSample, PrecisionComparison};
use ncasense_model::quantize::{QuantizeError, QuantizedModel};
use ncasense_model::NcaModel;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Which readings of a data set, and how many samples.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Int8Options {
    /// The readings the model sees.
    pub kind: ReadingKind,
    /// Readings below it are set to 0.
    pub threshold: Option<f32>,
    /// Readings drawn at random for the activation ranges (all when fewer).
    pub calibration_samples: usize,
    /// Seed of the draws and of the runs.
    pub seed: u64,
}

/// Why a model cannot be quantized with, or compared on, a data set.
#[derive(Debug, thiserror::Error)]
pub enum Int8CostError {
    /// The data set's board does not fit the model.
    #[error("{}: {source}", .path.display())]
    Board {
        /// The data set's folder.
        path: PathBuf,
        /// What does not fit.
        source: CompatError,
    },
    /// The activation data set is for another board than the test set.
    #[error("{}: board {}x{} differs from the test set's {}x{}", .path.display(), .found.0, .found.1, .expected.0, .expected.1)]
    BoardMismatch {
        /// The activation data set's folder.
        path: PathBuf,
        /// The test set's (rows, cols).
        expected: (usize, usize),
        /// The activation set's (rows, cols).
        found: (usize, usize),
    },
    /// Every test sample is evaluated: none is left for the activation ranges.
    #[error("every test sample is evaluated, none is left to calibrate on: pass --activation-data or fewer --samples")]
    NoneLeftToCalibrate,
    /// Calibrating or quantizing failed.
    #[error(transparent)]
    Compat(#[from] CompatError),
    /// Running the two models failed.
    #[error(transparent)]
    Quantize(#[from] QuantizeError),
}

/// The board `data` (read from `path`) was recorded on, checked against `model`.
fn board_of(model: &NcaModel, data: &Dataset, path: &Path) -> Result<(usize, usize), Int8CostError> {
    let g = &data.info.geometry;
    let board = CalibrationBoard { rows: g.rows, cols: g.cols, pitch_mm: g.pitch, samples: data.samples.len() };
    check_calibration_board(&model.config, &board)
        .map_err(|source| Int8CostError::Board { path: path.to_path_buf(), source })?;
    Ok((g.rows, g.cols))
}

/// Per-sample reading vectors of a data set.
fn sample_readings(data: &Dataset, options: &Int8Options) -> Vec<Vec<f32>> {
    let (flat, _) = data.readings_and_targets(options.kind, options.threshold);
    flat.chunks(data.coils().max(1)).map(<[f32]>::to_vec).collect()
}

/// `model` quantized for a `board` with activation ranges from `options.calibration_samples`
/// readings of `data`, drawn with `rng`.
fn quantize_on(
    model: &NcaModel,
    data: &Dataset,
    board: (usize, usize),
    options: &Int8Options,
    rng: &mut ChaCha8Rng,
) -> Result<QuantizedModel, Int8CostError> {
    let readings = sample_readings(data, options);
    let refs: Vec<&[f32]> = readings.iter().map(Vec::as_slice).collect();
    Ok(quantize_from_readings(model, board.0, board.1, &refs, options.calibration_samples, rng)?)
}

/// `model` quantized for export, with activation ranges from `data` (the training set, read
/// from `path`).
pub fn quantize_on_dataset(
    model: &NcaModel,
    data: &Dataset,
    path: &Path,
    options: &Int8Options,
) -> Result<QuantizedModel, Int8CostError> {
    let board = board_of(model, data, path)?;
    quantize_on(model, data, board, options, &mut ChaCha8Rng::seed_from_u64(options.seed))
}

/// The f32 `model` against its int8 quantization on `samples` test samples of `test` (drawn at
/// random; all when fewer). The activation ranges come from `activation` (a data set and its
/// folder; use the training set) or, without it, from the test samples that are not evaluated.
pub fn int8_cost(
    model: &NcaModel,
    (test, test_path): (&Dataset, &Path),
    activation: Option<(&Dataset, &Path)>,
    samples: usize,
    options: &Int8Options,
) -> Result<PrecisionComparison, Int8CostError> {
    let (rows, cols) = board_of(model, test, test_path)?;
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let readings = sample_readings(test, options);
    let mut order: Vec<usize> = (0..readings.len()).collect();
    order.shuffle(&mut rng);
    let (evaluated, rest) = order.split_at(samples.min(order.len()));
    let quantized = match activation {
        Some((data, path)) => {
            let board = board_of(model, data, path)?;
            if board != (rows, cols) {
                return Err(Int8CostError::BoardMismatch {
                    path: path.to_path_buf(),
                    expected: (rows, cols),
                    found: board,
                });
            }
            quantize_on(model, data, board, options, &mut rng)?
        }
        None if rest.is_empty() => return Err(Int8CostError::NoneLeftToCalibrate),
        None => {
            let refs: Vec<&[f32]> = rest.iter().map(|&i| readings[i].as_slice()).collect();
            quantize_from_readings(model, rows, cols, &refs, options.calibration_samples, &mut rng)?
        }
    };
    let samples: Vec<EvalSample> = (evaluated.iter())
        .map(|&i| EvalSample { readings: &readings[i], centre: Some(test.samples[i].centre) })
        .collect();
    Ok(compare_precision(model, &quantized, rows, cols, &samples, options.seed)?)
}

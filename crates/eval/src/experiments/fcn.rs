//! The size-independent centralized baseline (`ncasense_baseline::fcn`, a departure from the
//! paper) in the protocols: as a [`Predictor`] on a board of any size ([`FcnPredictor`]),
//! trained like the CNN into a file that records its settings ([`train_fcn_model`],
//! [`TrainedFcn::save`]), and its figures in a reproduction run ([`FcnResults`]: accuracy on
//! the 4x4 test split beside the NCA and the CNN, and the scalability protocol of
//! [`super::scalability::fcn_scalability`]).

use std::path::Path;
use std::time::Instant;

use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::predictor::Predictor;
use super::protocols::Accuracy;
use super::results::{DataKind, TrainingSummary};
use super::scalability::FcnScalePoint;
use ncasense_baseline::fcn::io::save_fcn;
use ncasense_baseline::{train_fcn, FcnConfig, FcnFileError, FcnModel, FcnTrainError, FcnTrainSettings};
use ncasense_train::{CurvePoint, LossCurve, TrainingData};

/// The FCN on a fixed `rows x cols` board (the protocols check a set against the board).
#[derive(Clone, Copy, Debug)]
pub struct FcnPredictor<'m> {
    /// The model (any board size).
    pub model: &'m FcnModel,
    /// Board rows.
    pub rows: usize,
    /// Board columns.
    pub cols: usize,
}

impl<'m> FcnPredictor<'m> {
    /// `model` on a `rows x cols` board.
    pub fn new(model: &'m FcnModel, rows: usize, cols: usize) -> Self {
        FcnPredictor { model, rows, cols }
    }
}

impl Predictor for FcnPredictor<'_> {
    fn board(&self) -> (usize, usize) {
        (self.rows, self.cols)
    }

    /// A dead agent's cell reads 0, as for the CNN (a model without agents).
    fn predict(&self, readings: &[f32], alive: Option<&[bool]>, _rng: &mut dyn RngCore) -> Vec<Option<[f32; 2]>> {
        match alive {
            None => self.model.predict_batch(self.rows, self.cols, readings),
            Some(alive) => {
                let masked: Vec<f32> = readings.iter().zip(alive).map(|(r, a)| if *a { *r } else { 0.0 }).collect();
                self.model.predict_batch(self.rows, self.cols, &masked)
            }
        }
    }
}

/// Why an FCN could not be trained or written.
#[derive(Debug, Error)]
pub enum FcnError {
    /// The trainer refused its data or settings.
    #[error(transparent)]
    Train(#[from] FcnTrainError),
    /// The file could not be written.
    #[error(transparent)]
    File(#[from] FcnFileError),
}

/// A trained FCN with the settings it was trained with and its loss curve.
#[derive(Clone, Debug)]
pub struct TrainedFcn {
    /// The network.
    pub model: FcnModel,
    /// How it was trained (recorded in its file).
    pub settings: FcnTrainSettings,
    /// The batch loss (MSE in pitches squared) of every step; `nca_steps` is 0.
    pub curve: LossCurve,
}

impl TrainedFcn {
    /// Write the model to `path` with its training settings in the metadata.
    pub fn save(&self, path: &Path) -> Result<(), FcnError> {
        Ok(save_fcn(&self.model, Some(&self.settings), path)?)
    }
}

/// The seed of the FCN's initial weights, derived from the settings' seed (the batch draws
/// use the seed itself), so the file's settings say how to train it again.
fn init_seed(seed: u64) -> u64 {
    seed ^ 0x00fc_4e11_5eed_0001
}

/// Train the default FCN ([`FcnConfig::for_readings`]: 16 channels, 3 layers, the input
/// scale of `set`'s readings) on `set` with cells `pitch` apart (mm for the twin's board, 1
/// for boards in tiles), calling `progress(step, loss)` after each 1-based step.
pub fn train_fcn_model(
    set: &TrainingData,
    pitch: f32,
    settings: FcnTrainSettings,
    mut progress: impl FnMut(usize, f32),
) -> Result<TrainedFcn, FcnError> {
    let config = FcnConfig::for_readings(pitch, &set.readings);
    config.check().map_err(FcnTrainError::from)?;
    let mut model = FcnModel::new(config, &mut ChaCha8Rng::seed_from_u64(init_seed(settings.seed)));
    let start = Instant::now();
    let mut points = Vec::with_capacity(settings.steps);
    train_fcn(&mut model, set.rows, set.cols, &set.readings, &set.targets, &settings, |step, loss| {
        points.push(CurvePoint { step: step + 1, loss, nca_steps: 0, elapsed_s: start.elapsed().as_secs_f64() });
        progress(step + 1, loss);
    })?;
    Ok(TrainedFcn { model, settings, curve: LossCurve { points } })
}

/// The FCN's accuracy on one data kind's test split (the same samples as the other models').
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FcnAccuracy {
    /// The data kind it was trained and tested on.
    pub data: DataKind,
    /// The accuracy protocol's figures (mm).
    pub accuracy: Accuracy,
}

/// Everything a reproduction run measured of the FCN.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FcnResults {
    /// Trainable numbers of the network (the same for every run).
    pub parameters: usize,
    /// Multiply-adds per cell of one forward pass.
    pub multiply_adds_per_cell: usize,
    /// The training runs: one per data kind, then the scalability one.
    pub training: Vec<TrainingSummary>,
    /// Accuracy per data kind on the test split.
    pub accuracy: Vec<FcnAccuracy>,
    /// The scalability protocol (trained on the 8x8 tetrominoes the scalability NCA trains
    /// on, errors in tiles).
    pub scalability: Vec<FcnScalePoint>,
}

/// Train an FCN as a reproduction stage trains a model: `steps` steps, seed `seed`, and the
/// run's summary (`name`, losses of the first and last 100 steps).
pub fn train_for_report(
    name: &str,
    set: &TrainingData,
    pitch: f32,
    steps: usize,
    seed: u64,
    mut progress: impl FnMut(usize, f32),
) -> Result<(FcnModel, TrainingSummary), FcnError> {
    let settings = FcnTrainSettings { steps, seed, ..FcnTrainSettings::default() };
    let trained = train_fcn_model(set, pitch, settings, &mut progress)?;
    let losses: Vec<f64> = trained.curve.points.iter().map(|p| p.loss as f64).collect();
    let mean = |xs: &[f64]| if xs.is_empty() { f64::NAN } else { xs.iter().sum::<f64>() / xs.len() as f64 };
    let summary = TrainingSummary {
        model: name.to_string(),
        steps,
        seconds: trained.curve.points.last().map_or(0.0, |p| p.elapsed_s),
        first_loss: mean(&losses[..losses.len().min(100)]),
        final_loss: mean(&losses[losses.len().saturating_sub(100)..]),
        validation_error: None,
        selected: true,
    };
    Ok((trained.model, summary))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiments::protocols::accuracy;
    use ncasense_baseline::fcn::io::load_fcn;
    use ncasense_board::testdir::TestDir;

    use crate::experiments::test_sets::ramp_set as set;

    #[test]
    fn a_trained_fcn_is_saved_with_its_settings_and_scores_as_a_predictor() {
        let t = TestDir::new("eval-fcn");
        let settings = FcnTrainSettings { steps: 30, seed: 4, ..FcnTrainSettings::default() };
        let mut seen = Vec::new();
        let trained = train_fcn_model(&set(6), 37.5, settings, |s, _| seen.push(s)).unwrap();
        assert_eq!(seen, (1..=30).collect::<Vec<_>>());
        assert_eq!(trained.model.config.input_scale, 12.0, "the 95th percentile of the readings");
        let again = train_fcn_model(&set(6), 37.5, settings, |_, _| {}).unwrap();
        assert_eq!(again.model, trained.model);
        let path = t.path().join("f.safetensors");
        trained.save(&path).unwrap();
        assert_eq!(load_fcn(&path).unwrap(), trained.model);
        // As a predictor: its own estimates, and a dead cell reads 0.
        let p = FcnPredictor::new(&trained.model, 4, 4);
        let data = set(3);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let a = accuracy(&p, &data, &[0, 1, 2], 37.5, &mut rng).unwrap();
        let own = trained.model.predict(4, 4, data.reading(1)).unwrap();
        let d = ((own[0] - data.targets[1][0]) as f64).hypot((own[1] - data.targets[1][1]) as f64);
        assert!((a.errors[1] - d).abs() < 1e-9);
        let mut dead = vec![true; 16];
        dead[5] = false;
        let mut zeroed = data.reading(0).to_vec();
        zeroed[5] = 0.0;
        assert_eq!(p.predict(data.reading(0), Some(&dead), &mut rng), vec![trained.model.predict(4, 4, &zeroed)]);
        // `ncasense eval` tells the file apart from the NCA's and the CNN's and scores it.
        let saved = crate::experiments::SavedModel::load(&path).unwrap();
        assert_eq!(saved.architecture(), "FCN");
        let options = crate::experiments::evaluate::EvaluateOptions { max_samples: 3, seed: 1 };
        let ev = crate::experiments::evaluate_saved(&saved, &data, None, 37.5, &options, None).unwrap();
        assert!((ev.accuracy.error.mean - a.summary.mean).abs() < 1e-9 && ev.architecture == "FCN");
        // A board the predictor is not for is refused by the protocols.
        assert!(accuracy(&FcnPredictor::new(&trained.model, 5, 5), &data, &[0], 37.5, &mut rng).is_err());
    }
}

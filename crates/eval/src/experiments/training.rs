//! Training a model of either kind outside `reproduce`, as `ncasense train --model nca|cnn`
//! does it: the samples to train or score on, read from a data-set folder or a training-arrays
//! JSON file with their objects and the board's pitch ([`ScoredSet`]); the centralized CNN
//! trained with the paper's settings (SPEC §4) into a file that records them
//! ([`train_cnn_model`], [`TrainedCnn::save`]); and the loss curve written beside the model
//! with the line the command ends with ([`finish_training`], [`TrainingDone`]), so that both
//! kinds leave the same files and report alike.

use std::fmt;
use std::path::{Path, PathBuf};
use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use thiserror::Error;

use ncasense_baseline::io::save_cnn_trained;
use ncasense_baseline::{train_cnn, CnnConfig, CnnFileError, CnnModel, CnnTrainError, CnnTrainSettings};
use ncasense_board::BoardGeometry;
use ncasense_data::load::load_training_arrays;
use ncasense_data::{Dataset, DatasetError, ReadingKind};
use ncasense_train::{CurvePoint, DataError, LossCurve, TrainingData};

/// Why a model could not be trained or its files written.
#[derive(Debug, Error)]
pub enum TrainingError {
    /// The data set or training-arrays file could not be read.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// The samples do not make a training set (sizes, non-finite numbers).
    #[error("{what}: {source}")]
    Samples {
        /// Which samples.
        what: String,
        /// What is wrong with them.
        source: DataError,
    },
    /// The CNN's training refused its data or settings.
    #[error(transparent)]
    Cnn(#[from] CnnTrainError),
    /// The board is too large for a CNN file the readers accept.
    #[error(
        "a CNN for a {rows} x {cols} board has {parameters} parameters, over the {max_bytes}-byte CNN file limit \
         (ncasense_fsio::limits::CNN_FILE); train the NCA on boards this large"
    )]
    CnnTooLarge {
        /// Rows of the board.
        rows: usize,
        /// Columns of the board.
        cols: usize,
        /// Parameters of the network.
        parameters: usize,
        /// The file limit, bytes.
        max_bytes: u64,
    },
    /// The CNN file could not be written.
    #[error(transparent)]
    CnnFile(#[from] CnnFileError),
    /// A loss-curve file could not be written.
    #[error("writing {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
}

/// The most reading values in one CNN training batch (`batch * rows * cols`, 2^20): the
/// network's buffers grow with it.
pub const MAX_CNN_BATCH_CELLS: usize = 1 << 20;

/// Samples to train or score on: the set, its objects (one name per sample, when it comes
/// from a data set), the board's pitch and a description for the printed figures.
#[derive(Clone, Debug)]
pub struct ScoredSet {
    /// The samples.
    pub set: TrainingData,
    /// One object name per sample, when known.
    pub objects: Option<Vec<String>>,
    /// The board's coil pitch, mm (the paper's when the samples come without a geometry).
    pub pitch_mm: f32,
    /// What the samples are, e.g. `samples of data/test`.
    pub what: String,
}

impl ScoredSet {
    /// The `kind` readings of a data set (below `threshold` set to 0 when given), with its
    /// objects and pitch.
    pub fn of_dataset(
        d: &Dataset,
        kind: ReadingKind,
        threshold: Option<f32>,
        what: impl Into<String>,
    ) -> Result<Self, TrainingError> {
        let what = what.into();
        let set = TrainingData::from(d.training_arrays(kind, threshold));
        set.validate().map_err(|source| TrainingError::Samples { what: what.clone(), source })?;
        let objects = Some(d.sample_objects().into_iter().map(String::from).collect());
        Ok(ScoredSet { set, objects, pitch_mm: d.info.geometry.pitch as f32, what })
    }

    /// Samples without objects or geometry (built-in data, a training-arrays file), checked.
    pub fn of_samples(set: TrainingData, what: impl Into<String>) -> Result<Self, TrainingError> {
        let what = what.into();
        set.validate().map_err(|source| TrainingError::Samples { what: what.clone(), source })?;
        Ok(ScoredSet { set, objects: None, pitch_mm: BoardGeometry::PAPER.pitch as f32, what })
    }

    /// A data-set folder, or a training-arrays JSON file (`{"rows", "cols", "readings",
    /// "targets"}`).
    pub fn read(path: &Path, kind: ReadingKind, threshold: Option<f32>) -> Result<Self, TrainingError> {
        let what = format!("samples of {}", path.display());
        if path.is_dir() {
            return Self::of_dataset(&Dataset::load(path)?, kind, threshold, what);
        }
        Self::of_samples(TrainingData::from(load_training_arrays(path, kind, threshold)?), what)
    }

    /// The object names as string slices, for the per-object means.
    pub fn object_names(&self) -> Option<Vec<&str>> {
        self.objects.as_ref().map(|o| o.iter().map(String::as_str).collect())
    }
}

/// A trained CNN with the settings it was trained with and its loss curve.
#[derive(Clone, Debug)]
pub struct TrainedCnn {
    /// The network.
    pub model: CnnModel,
    /// How it was trained (recorded in its file).
    pub settings: CnnTrainSettings,
    /// The batch loss of every step (`nca_steps` is 0: the CNN takes none).
    pub curve: LossCurve,
}

impl TrainedCnn {
    /// Write the model to `path` with its training settings in the metadata
    /// (`ncasense_baseline::io::cnn_training_settings` reads them back).
    pub fn save(&self, path: &Path) -> Result<(), TrainingError> {
        Ok(save_cnn_trained(&self.model, &self.settings, path)?)
    }
}

/// The seed of the CNN's initial weights, derived from the settings' seed so that the file's
/// settings say how to train it again (the batch draws use the seed itself).
fn init_seed(seed: u64) -> u64 {
    seed ^ 0x9e37_79b9_7f4a_7c15
}

/// Train the paper's centralized CNN (SPEC §4: MSE, Adam, batches drawn with replacement) for
/// `set`'s board on its samples, calling `progress(step, loss)` after each 1-based step.
pub fn train_cnn_model(
    set: &TrainingData,
    settings: CnnTrainSettings,
    mut progress: impl FnMut(usize, f32),
) -> Result<TrainedCnn, TrainingError> {
    let config = CnnConfig { rows: set.rows, cols: set.cols, ..CnnConfig::paper() };
    if settings.batch.saturating_mul(config.cells()) > MAX_CNN_BATCH_CELLS {
        return Err(TrainingError::Cnn(CnnTrainError::Setting {
            name: "batch",
            value: settings.batch.to_string(),
            accepted: "1 or more, with batch * rows * cols <= 1048576 (MAX_CNN_BATCH_CELLS)",
        }));
    }
    let max_bytes = ncasense_fsio::limits::CNN_FILE.max_bytes;
    let parameters = config.parameter_count();
    if parameters as u64 > max_bytes / 4 {
        return Err(TrainingError::CnnTooLarge { rows: set.rows, cols: set.cols, parameters, max_bytes });
    }
    let mut model = CnnModel::new(config, &mut ChaCha8Rng::seed_from_u64(init_seed(settings.seed)));
    let start = Instant::now();
    let mut points = Vec::with_capacity(settings.steps);
    train_cnn(&mut model, &set.readings, &set.targets, &settings, |step, loss| {
        points.push(CurvePoint { step: step + 1, loss, nca_steps: 0, elapsed_s: start.elapsed().as_secs_f64() });
        progress(step + 1, loss);
    })?;
    Ok(TrainedCnn { model, settings, curve: LossCurve { points } })
}

/// What a training run wrote, as the command's last line says it.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainingDone {
    /// "NCA" or "CNN".
    pub architecture: String,
    /// Steps trained.
    pub steps: usize,
    /// Seconds of training.
    pub seconds: f64,
    /// Mean batch loss of the last 100 steps.
    pub final_loss: f32,
    /// The model file.
    pub model: PathBuf,
    /// The loss curve as CSV.
    pub curve_csv: PathBuf,
    /// The loss curve as JSON.
    pub curve_json: PathBuf,
}

impl fmt::Display for TrainingDone {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "trained the {} {} steps in {:.2} s; final loss (mean of last 100) {:.4}; model {}; loss curve {} and {}",
            self.architecture,
            self.steps,
            self.seconds,
            self.final_loss,
            self.model.display(),
            self.curve_csv.display(),
            self.curve_json.display()
        )
    }
}

/// `path` with `suffix` appended to its file name (`m.safetensors` -> `m.safetensors.loss.csv`).
fn with_suffix(path: &Path, suffix: &str) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(suffix);
    PathBuf::from(s)
}

/// Write the loss curve of the model saved at `model` as CSV to `csv` (default
/// `<model>.loss.csv`) and as JSON beside it (`.json` in place of `.csv`), and say what was
/// done.
pub fn finish_training(
    architecture: &str,
    curve: &LossCurve,
    model: &Path,
    csv: Option<&Path>,
) -> Result<TrainingDone, TrainingError> {
    let csv = csv.map_or_else(|| with_suffix(model, ".loss.csv"), Path::to_path_buf);
    curve.write_csv(&csv).map_err(|source| TrainingError::Io { path: csv.clone(), source })?;
    let json = csv.with_extension("json");
    curve.write_json(&json).map_err(|source| TrainingError::Io { path: json.clone(), source })?;
    Ok(TrainingDone {
        architecture: architecture.into(),
        steps: curve.points.len(),
        seconds: curve.points.last().map_or(0.0, |p| p.elapsed_s),
        final_loss: curve.tail_mean(100),
        model: model.to_path_buf(),
        curve_csv: csv,
        curve_json: json,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ncasense_baseline::io::{cnn_training_settings, load_cnn};
    use ncasense_board::testdir::TestDir;

    use crate::experiments::test_sets::ramp_set as set;

    #[test]
    fn a_trained_cnn_is_saved_with_its_settings_and_its_curve_written_beside_it() {
        let t = TestDir::new("eval-training-cnn");
        let settings = CnnTrainSettings { steps: 40, seed: 7, ..CnnTrainSettings::default() };
        let mut seen = Vec::new();
        let trained = train_cnn_model(&set(6), settings, |step, _| seen.push(step)).unwrap();
        assert_eq!(seen, (1..=40).collect::<Vec<_>>());
        assert_eq!(trained.curve.points.len(), 40);
        assert!(trained.curve.points.iter().all(|p| p.loss.is_finite() && p.nca_steps == 0));
        // Seeded: the same settings give the same weights.
        let again = train_cnn_model(&set(6), settings, |_, _| {}).unwrap();
        assert_eq!(again.model, trained.model);
        let path = t.path().join("c.safetensors");
        trained.save(&path).unwrap();
        assert_eq!(load_cnn(&path).unwrap(), trained.model);
        assert_eq!(cnn_training_settings(&std::fs::read(&path).unwrap()).unwrap(), Some(settings));
        let done = finish_training("CNN", &trained.curve, &path, None).unwrap();
        assert_eq!(done.curve_csv, t.path().join("c.safetensors.loss.csv"));
        assert_eq!(done.curve_json, t.path().join("c.safetensors.loss.json"));
        assert_eq!(std::fs::read_to_string(&done.curve_csv).unwrap().lines().count(), 41);
        assert!(done.to_string().starts_with("trained the CNN 40 steps in "), "{done}");
        // A curve path that cannot be written names it.
        let bad = t.path().join("no-such-folder/curve.csv");
        let e = finish_training("CNN", &trained.curve, &path, Some(&bad)).unwrap_err();
        assert!(e.to_string().contains("no-such-folder"), "{e}");
    }

    #[test]
    fn scored_sets_name_their_samples_and_refuse_bad_ones() {
        let t = TestDir::new("eval-training-scored");
        let bad = TrainingData { rows: 4, cols: 4, readings: vec![f32::NAN; 16], targets: vec![[0.0, 0.0]] };
        let e = ScoredSet::of_samples(bad, "the built-in samples").unwrap_err();
        assert!(e.to_string().starts_with("the built-in samples: "), "{e}");
        let ok = ScoredSet::of_samples(set(3), "three").unwrap();
        assert_eq!((ok.pitch_mm, ok.object_names()), (37.5, None));
        let e = ScoredSet::read(&t.path().join("missing.json"), ReadingKind::Calibrated, None).unwrap_err();
        assert!(e.to_string().contains("missing.json"), "{e}");
    }

    #[test]
    fn a_board_too_large_for_a_cnn_file_is_refused_before_training() {
        let big = TrainingData { rows: 300, cols: 300, readings: vec![0.0; 90_000], targets: vec![[0.0, 0.0]] };
        let e = train_cnn_model(&big, CnnTrainSettings::default(), |_, _| {}).unwrap_err();
        assert!(matches!(e, TrainingError::CnnTooLarge { rows: 300, .. }) && e.to_string().contains("CNN_FILE"), "{e}");
        let wide = CnnTrainSettings { batch: 1 << 17, ..CnnTrainSettings::default() };
        let e = train_cnn_model(&set(2), wide, |_, _| {}).unwrap_err();
        assert!(e.to_string().contains("MAX_CNN_BATCH_CELLS"), "{e}");
    }
}

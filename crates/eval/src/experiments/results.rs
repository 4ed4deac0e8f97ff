//! All numbers of a reproduction run in one serialisable value (written as `results.json`;
//! a value that is not a number, such as the sd of a single value, is written as `null`),
//! the paper's published numbers they are set beside (SPEC §5), and the one test sample's run
//! that the report draws as a GIF. The `report` module reads these; nothing here knows it.

use serde::{Deserialize, Serialize};

use super::protocols::{Accuracy, ConvergencePoint, Curve};
use super::scalability::ScalePoint;
use super::stats::TestResult;

/// The paper's published numbers (SPEC §5, from the reference kit's saved results).
pub mod paper {
    /// NCA, calibrated data: mean error, mm (paper text).
    pub const NCA_CALIBRATED_MEAN_MM: f64 = 7.19;
    /// NCA, calibrated: the kit's saved mean, median, sd, mm.
    pub const NCA_CALIBRATED_KIT: [f64; 3] = [7.07, 6.33, 4.12];
    /// NCA, uncalibrated data: mean error, mm.
    pub const NCA_UNCALIBRATED_MEAN_MM: f64 = 6.79;
    /// NCA, uncalibrated: the kit's saved mean, median, sd, mm.
    pub const NCA_UNCALIBRATED_KIT: [f64; 3] = [6.77, 5.85, 4.09];
    /// P-value of calibrated vs uncalibrated NCA errors.
    pub const CALIBRATED_VS_UNCALIBRATED_P: f64 = 0.304;
    /// CNN, calibrated: mean and median, mm.
    pub const CNN_CALIBRATED: [f64; 2] = [6.23, 5.69];
    /// CNN, uncalibrated: mean, median, sd, mm.
    pub const CNN_UNCALIBRATED: [f64; 3] = [12.69, 9.23, 13.7];
    /// Fault curve, calibrated NCA: (faulty coils of 16, mean error mm).
    pub const FAULTS_CALIBRATED: [(usize, f64); 4] = [(0, 7.7), (3, 12.7), (8, 18.5), (16, 47.9)];
    /// Scalability: range of mean errors over all sizes, tiles.
    pub const SCALABILITY_TILES: [f64; 2] = [0.05, 0.12];
    /// Training time of the NCA, 5000 steps, on the authors' machine, s.
    pub const NCA_TRAIN_SECONDS: f64 = 267.0;
    /// Training time of the CNN, 5000 steps, s.
    pub const CNN_TRAIN_SECONDS: f64 = 16.0;
}

/// The project's targets for a full run (issue: NCA ≤ 0.2 pitch, scalability ≤ 0.1 tiles,
/// 3-of-16 faults no worse than the paper).
pub mod targets {
    /// Largest acceptable NCA mean error, mm (0.2 x 37.5 mm pitch), both variants.
    pub const NCA_MEAN_MM: f64 = 7.5;
    /// Largest acceptable scalability error at any size, tiles.
    pub const SCALABILITY_TILES: f64 = 0.1;
    /// Largest acceptable mean error with 3 of 16 readings zeroed, mm.
    pub const FAULTS_3_MM: f64 = 12.7;
}

/// Which data a model was trained and tested on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DataKind {
    /// Calibrated readings (grams).
    Calibrated,
    /// Uncalibrated (raw) readings.
    Uncalibrated,
}

impl DataKind {
    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            DataKind::Calibrated => "calibrated",
            DataKind::Uncalibrated => "uncalibrated",
        }
    }
}

/// Which architecture.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Architecture {
    /// The decentralized NCA.
    Nca,
    /// The centralized CNN baseline.
    Cnn,
}

/// One of the four models of the comparison.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ModelId {
    /// NCA or CNN.
    pub architecture: Architecture,
    /// Calibrated or uncalibrated data.
    pub data: DataKind,
}

impl ModelId {
    /// "NCA calibrated", "CNN uncalibrated", ...
    pub fn label(&self) -> String {
        let a = match self.architecture {
            Architecture::Nca => "NCA",
            Architecture::Cnn => "CNN",
        };
        format!("{a} {}", self.data.name())
    }

    /// "nca_calibrated", ... (file names).
    pub fn slug(&self) -> String {
        self.label().to_lowercase().replace(' ', "_")
    }

    /// The models of `kinds`, in the report's order (NCAs, then CNNs).
    pub fn of_kinds(kinds: &[DataKind]) -> Vec<ModelId> {
        [Architecture::Nca, Architecture::Cnn]
            .into_iter()
            .flat_map(|architecture| kinds.iter().map(move |&data| ModelId { architecture, data }))
            .collect()
    }

    /// The four models in the report's order.
    pub fn all() -> [ModelId; 4] {
        [
            ModelId { architecture: Architecture::Nca, data: DataKind::Calibrated },
            ModelId { architecture: Architecture::Nca, data: DataKind::Uncalibrated },
            ModelId { architecture: Architecture::Cnn, data: DataKind::Calibrated },
            ModelId { architecture: Architecture::Cnn, data: DataKind::Uncalibrated },
        ]
    }
}

/// Seconds one stage took.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StageTiming {
    /// Stage name.
    pub stage: String,
    /// Wall-clock seconds.
    pub seconds: f64,
}

/// What the data sets were.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DataSummary {
    /// Where the data came from, in words.
    pub source: String,
    /// Board rows.
    pub rows: usize,
    /// Board columns.
    pub cols: usize,
    /// Board pitch, mm.
    pub pitch_mm: f64,
    /// Training samples (without the validation placements).
    pub train_samples: usize,
    /// Validation samples (placements held out of the training split to choose among runs).
    pub validation_samples: usize,
    /// Validation placements.
    pub validation_placements: usize,
    /// Test samples.
    pub test_samples: usize,
    /// Training placements.
    pub train_placements: usize,
    /// Test placements.
    pub test_placements: usize,
    /// Placements in both sets (must be 0).
    pub shared_placements: usize,
    /// The 95th percentile of the non-zero readings per data kind (the scale the stuck,
    /// drift and additive-noise faults are expressed in).
    pub reading_scale: Vec<(DataKind, f64)>,
    /// Units of the readings per data kind.
    pub units: Vec<(DataKind, String)>,
    /// What the readings were divided by before any model saw them (1 = as recorded).
    pub input_divisor: Vec<(DataKind, f64)>,
    /// The user's data set, when the run was on one (`None`: the board twin).
    #[serde(default)]
    pub dataset: Option<DatasetDescription>,
}

/// A user's data set, as the report names it (instead of the twin's parameters).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetDescription {
    /// Where it came from: the folder(s) and how they were split.
    pub source: String,
    /// Its origin as the data set records it (kit import, recording, merge, ...).
    pub origin: String,
    /// Placements and samples per object (the whole set, before the split).
    pub per_object: Vec<ncasense_data::stats::ObjectCount>,
    /// The reading kinds recorded.
    pub reading_kinds: Vec<DataKind>,
    /// Which row order the readings are in.
    pub row_order: String,
    /// Placement centres per 25 mm bin over the board: (bins per row, rows of bins, counts
    /// row-major from the smallest y), as `ncasense data stats` maps them.
    pub coverage: (usize, usize, Vec<u32>),
    /// What was found and done about the real board's quirks, one line each.
    pub quirks: Vec<String>,
}

/// A protocol the data could not support, and why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SkippedProtocol {
    /// Which protocol.
    pub protocol: String,
    /// Why it was skipped.
    pub reason: String,
}

/// A saved model of the run, scored by `ncasense eval` on the test data
/// ([`crate::experiments::evaluate_saved`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SavedModelFigures {
    /// Which model.
    pub model: ModelId,
    /// Its file, relative to the report directory.
    pub file: String,
    /// The accuracy protocol's figures.
    pub evaluation: crate::experiments::evaluate::Evaluation,
}

/// One training run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainingSummary {
    /// Which model (or "NCA scalability").
    pub model: String,
    /// Optimiser steps.
    pub steps: usize,
    /// Wall-clock seconds.
    pub seconds: f64,
    /// Mean loss of the first 100 steps.
    pub first_loss: f64,
    /// Mean loss of the last 100 steps.
    pub final_loss: f64,
    /// Mean error on the validation placements (when several runs were compared).
    pub validation_error: Option<f64>,
    /// Whether this run is the model the experiments use.
    pub selected: bool,
}

/// A model's accuracy.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelAccuracy {
    /// Which model.
    pub model: ModelId,
    /// Its errors and summary.
    pub accuracy: Accuracy,
}

/// A model's robustness curve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelCurve {
    /// Which model.
    pub model: ModelId,
    /// The curve.
    pub curve: Curve,
}

/// A model's convergence over the NCA steps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelConvergence {
    /// Which model (NCA only).
    pub model: ModelId,
    /// Per step.
    pub points: Vec<ConvergencePoint>,
}

/// The significance tests between the calibrated and uncalibrated NCA errors.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Significance {
    /// Mann–Whitney U.
    pub mann_whitney: TestResult,
    /// Welch's t.
    pub welch: TestResult,
}

/// A target of the issue, checked.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TargetCheck {
    /// What is measured.
    pub name: String,
    /// The measured value.
    pub value: f64,
    /// The limit (value must be at most this).
    pub limit: f64,
    /// Whether it was met.
    pub met: bool,
}

impl TargetCheck {
    /// Check `value <= limit`.
    pub fn at_most(name: impl Into<String>, value: f64, limit: f64) -> Self {
        TargetCheck { name: name.into(), value, limit, met: value <= limit }
    }
}

/// The settings of a reproduction run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReproduceSettings {
    /// Master seed (every stage derives its own seed from it).
    pub seed: u64,
    /// Whether this is the small `--quick` run.
    pub quick: bool,
    /// NCA training steps (5000).
    pub nca_train_steps: usize,
    /// CNN training steps (5000).
    pub cnn_train_steps: usize,
    /// Scalability NCA training steps.
    pub scale_train_steps: usize,
    /// Test samples of the accuracy experiment (1000).
    pub accuracy_samples: usize,
    /// Trials per fault count / noise level (100).
    pub trials: usize,
    /// Multiplicative noise levels (0 to 1 in 0.1 steps).
    pub noise_levels: Vec<f32>,
    /// Additive noise levels as fractions of the reading scale.
    pub additive_noise_fractions: Vec<f32>,
    /// Stuck-coil value as a fraction of the reading scale.
    pub stuck_fraction: f32,
    /// Drift offset as a fraction of the reading scale.
    pub drift_fraction: f32,
    /// Scalability board sides.
    pub scale_sizes: Vec<usize>,
    /// Scalability samples per size (50).
    pub scale_samples: usize,
    /// Agreement threshold, tiles.
    pub agree_threshold: f32,
    /// Steps run for agreement and convergence.
    pub max_steps: usize,
    /// Samples of the convergence experiment.
    pub convergence_samples: usize,
    /// Data set generation: placements scale (1 = the paper's 50–150 per object).
    pub placements_scale: f64,
    /// Data set generation: samples per placement (50).
    pub samples_per_placement: usize,
    /// Rescale each data kind's readings so that its training split's reading scale (95th
    /// percentile of the non-zero readings) becomes this value, before training and testing:
    /// one constant per kind, a change of unit, not a per-coil calibration (`None`: the
    /// readings as recorded, as in the paper).
    pub reading_scale_target: Option<f32>,
    /// Training runs per model (different seeds); with more than one, a tenth of the training
    /// placements is held out and the run with the lowest validation error is kept.
    pub restarts: usize,
}

/// Every number of a reproduction run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReproduceResults {
    /// The settings.
    pub settings: ReproduceSettings,
    /// Seconds per stage.
    pub timings: Vec<StageTiming>,
    /// The data.
    pub data: DataSummary,
    /// The training runs.
    pub training: Vec<TrainingSummary>,
    /// Accuracy of the four models.
    pub accuracy: Vec<ModelAccuracy>,
    /// Calibrated vs uncalibrated NCA (`None` when the data hold one reading kind).
    pub significance: Option<Significance>,
    /// The NCAs' stated 90 % radius, calibrated on the training split and scored on the test
    /// split (a departure from the paper; empty in older results).
    #[serde(default)]
    pub uncertainty: Vec<super::uncertainty::ReportedUncertainty>,
    /// Fault curves (every model, every fault kind).
    pub faults: Vec<ModelCurve>,
    /// Noise curves (every model, both noise kinds).
    pub noise: Vec<ModelCurve>,
    /// Scalability points.
    pub scalability: Vec<ScalePoint>,
    /// Convergence of the two NCAs.
    pub convergence: Vec<ModelConvergence>,
    /// The targets.
    pub targets: Vec<TargetCheck>,
    /// CNN training step, median ms (paper setting, stand-in data).
    pub cnn_train_step_ms: f64,
    /// Protocols the data could not support, with why.
    #[serde(default)]
    pub skipped: Vec<SkippedProtocol>,
    /// The saved models scored on the test data as `ncasense eval` scores them (user data).
    #[serde(default)]
    pub saved_models: Vec<SavedModelFigures>,
    /// The size-independent centralized baseline (FCN, a departure from the paper): accuracy
    /// beside the NCA and the CNN, and the scalability protocol (`None` in older results).
    #[serde(default)]
    pub fcn: Option<super::fcn::FcnResults>,
    /// The calibrated NCA trained with faults (a departure from the paper) beside the one
    /// trained without (`None` in older results).
    #[serde(default)]
    pub fault_training: Option<super::fault_training::FaultTrainingResults>,
    /// Moving objects on the twin: error and lag against speed per run (`None` on a user's
    /// data set and in older results).
    #[serde(default)]
    pub moving_objects: Option<super::moving_objects::MovingObjects>,
    /// Several objects on 20x20 boards with the scalability NCA (`None` in older results).
    #[serde(default)]
    pub several_objects: Option<super::several::SeveralObjects>,
}

impl ReproduceResults {
    /// The accuracy of one model, if measured.
    pub fn accuracy_of(&self, model: ModelId) -> Option<&Accuracy> {
        self.accuracy.iter().find(|a| a.model == model).map(|a| &a.accuracy)
    }

    /// A model's curve of a kind, if measured.
    pub fn curve_of<'a>(&'a self, curves: &'a [ModelCurve], model: ModelId, kind: &str) -> Option<&'a Curve> {
        curves.iter().find(|c| c.model == model && c.curve.kind == kind).map(|c| &c.curve)
    }
}

/// Everything needed to draw one sample's run (`report::animation` draws it).
#[derive(Clone, Debug)]
pub struct SampleAnimation {
    /// Board rows.
    pub rows: usize,
    /// Board columns.
    pub cols: usize,
    /// Pitch in the estimates' units.
    pub pitch: f32,
    /// Coil side in the same units (30 mm on the paper's board).
    pub coil: f32,
    /// The reading map, row-major.
    pub reading: Vec<f32>,
    /// Agents' estimates per frame (`frames[t][cell]`; `NaN` for a dead agent).
    pub frames: Vec<Vec<[f32; 2]>>,
    /// The global estimate per frame (`None`: no agent counts, e.g. no contact).
    pub means: Vec<Option<[f32; 2]>>,
    /// The true centre.
    pub truth: [f32; 2],
    /// Title prefix.
    pub title: String,
}

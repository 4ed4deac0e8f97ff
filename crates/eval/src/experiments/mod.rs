//! The paper's experimental protocols (SPEC §5) and their statistics.
//!
//! Every protocol works on any model through a small `Predictor` trait, so the NCA and
//! the centralized CNN are measured by the same code: accuracy on test samples, fault and noise
//! tolerance, scalability across board sizes, and convergence over the NCA's steps.

pub mod bench;
pub mod engine_predictor;
pub mod evaluate;
pub mod fault_training;
pub mod faults;
pub mod fcn;
pub mod int8_cost;
pub mod moving_objects;
pub mod predictor;
pub mod protocols;
pub mod provenance;
pub mod reproduce;
pub mod results;
pub mod saved_model;
pub mod scalability;
pub mod several;
pub mod stats;
pub mod tracking;
pub mod training;
pub mod uncertainty;

pub use engine_predictor::EngineNca;
pub use faults::{FaultKind, NoiseKind};
pub use fcn::{train_fcn_model, FcnPredictor, FcnResults, TrainedFcn};
pub use predictor::{ConstantGuess, NcaPredictor, Predictor};
pub use protocols::{Accuracy, ConvergencePoint, Curve, CurvePoint, ExperimentError, SampleSet};
pub use saved_model::{evaluate_saved, FaultOptions, SavedEvaluation, SavedModel, SavedModelError};
pub use scalability::{ContactSample, ScaleMode, ScalePoint, ScaleSettings};
pub use training::{finish_training, train_cnn_model, ScoredSet, TrainedCnn, TrainingDone, TrainingError};

/// Small 4x4 sample sets the experiments' unit tests share.
#[cfg(test)]
pub(crate) mod test_sets {
    use ncasense_train::TrainingData;

    /// `n` samples of small integer readings (0..13) and targets on a line.
    pub(crate) fn ramp_set(n: usize) -> TrainingData {
        let readings: Vec<f32> = (0..n * 16).map(|i| ((i * 5) % 13) as f32).collect();
        let targets: Vec<[f32; 2]> = (0..n).map(|i| [i as f32 * 3.0 - 9.0, 8.0 - i as f32 * 2.0]).collect();
        TrainingData::new(4, 4, readings, targets).unwrap()
    }

    /// `n` samples of readings 0..80 and targets spread over the board.
    pub(crate) fn spread_set(n: usize) -> TrainingData {
        let readings: Vec<f32> = (0..n * 16).map(|i| ((i * 13) % 9) as f32 * 10.0).collect();
        let targets: Vec<[f32; 2]> = (0..n).map(|i| [i as f32 * 5.0 - 20.0, 30.0 - i as f32 * 4.0]).collect();
        TrainingData::new(4, 4, readings, targets).unwrap()
    }
}

//! Training: the pool trainer of the paper ([`PoolTrainer`]), Adam with per-tensor gradient
//! normalisation, the training protocols (the paper's and a measured improvement,
//! [`protocol`]) with their schedule and weight averaging ([`schedule`]), the loss curve, the trainer's input type ([`TrainingData`]) and two built-in
//! data sources: the scalability data of SPEC §3 ([`scalability`]) and a synthetic stand-in for
//! real sensor maps ([`synthetic`]) until the board twin provides physically modelled ones;
//! and the calibration of a trained model's stated 90 % radius on its training split
//! ([`uncertainty`]).
//!
//! Training is seeded (ChaCha): the same seed, settings and data give bit-identical weights on
//! the same machine and engine backend.
#![forbid(unsafe_code)]
#![deny(missing_docs)]

mod adam;
mod curve;
mod data;
pub mod faults;
pub mod motion;
mod pool;
pub mod protocol;
pub mod scalability;
pub mod schedule;
pub mod synthetic;
pub mod uncertainty;

#[cfg(test)]
mod tests;

pub use adam::{normalize_gradient, Adam, AdamConfig};
pub use curve::{CurvePoint, LossCurve};
pub use data::{DataError, TrainingData};
pub use faults::{FaultRates, FaultRatesError};
pub use pool::{
    check_sizes, PoolTrainer, StepReport, TrainConfig, TrainError, MAX_POOL, MAX_POOL_CELLS, MAX_RECORDED_CELL_STEPS,
    MAX_TRAIN_STEPS,
};
pub use protocol::{train_with_plan, TrainPlan, TrainProtocol, Trained};
pub use schedule::LrSchedule;

//! The stage of [`super::reproduce`] that trains the fault-aware NCA (a departure from the
//! paper, [`crate::experiments::fault_training`]): the calibrated NCA's training (the paper's
//! protocol, its restarts and validation, [`REPORT_FAULT_STEPS_FACTOR`] times its steps) with
//! [`REPORT_FAULT_RATES`] drawn per training sample, then the accuracy stage's test samples
//! and the fault stage's kinds and counts, so the report sets its curves beside those of the
//! NCA trained without faults.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::pipeline::{best_nca, fault_kinds, validation_draw, PreparedData};
use super::stages::{stage_seed, Stage};
use super::ReproduceError;
use crate::experiments::engine_predictor::EngineNca;
use crate::experiments::fault_training::{FaultTrainingResults, REPORT_FAULT_RATES, REPORT_FAULT_STEPS_FACTOR};
use crate::experiments::protocols::{self, all_fault_counts};
use crate::experiments::results::{DataKind, ReproduceSettings};

/// Train the fault-aware calibrated NCA and measure it (see the module docs).
pub(super) fn measure_fault_training(
    settings: &ReproduceSettings,
    data: &PreparedData,
    stage: &mut Stage<'_>,
) -> Result<FaultTrainingResults, ReproduceError> {
    let seed = settings.seed;
    // The calibrated data (the first kind when the data hold only the other).
    let i = data.kinds.iter().position(|k| k.0 == DataKind::Calibrated).unwrap_or(0);
    let set = &data.train_sets[i];
    let label = format!("NCA {} fault-aware (departure)", data.kinds[i].0.name());
    let mut training = Vec::new();
    let steps = settings.nca_train_steps * REPORT_FAULT_STEPS_FACTOR;
    let run = (label.as_str(), steps, REPORT_FAULT_RATES);
    let model = best_nca(settings, data, i, run, &mut validation_draw(settings, data), &mut training, stage)?;
    let p = EngineNca::new(&model, set.rows, set.cols)?;
    let test = &data.test_sets[i];
    // The accuracy stage's test samples: its generator's first draw.
    let indices = super::pipeline::accuracy_draw(settings, data).0;
    let mut rng = ChaCha8Rng::seed_from_u64(stage_seed(seed, 65));
    let accuracy = protocols::accuracy(&p, test, &indices, data.pitch, &mut rng)?;
    let ks = all_fault_counts(set.rows * set.cols);
    let kinds = fault_kinds(settings, data.scales[i]);
    stage.start("fault tolerance of the fault-aware NCA", kinds.len() as u64);
    let mut curves = Vec::new();
    for kind in kinds {
        curves.push(protocols::fault_curve(&p, test, kind, &ks, settings.trials, &mut rng)?);
        stage.progress.advance(1, kind.name());
    }
    let at3 = curves[0].points.iter().find(|q| q.level == 3.0).map_or(f64::NAN, |q| q.summary.mean);
    stage.done(&format!("{label}: {:.2} mm, {at3:.2} mm at 3 zeroed", accuracy.summary.mean));
    Ok(FaultTrainingResults { rates: REPORT_FAULT_RATES, training, accuracy, curves })
}

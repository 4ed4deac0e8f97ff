//! The "Uncertainty" stage of [`super::reproduce`] (issue 17, a departure from the paper): for
//! each data kind, an NCA trained as `ncasense train` trains one for its radius (the paper's
//! protocol here, on the training split less a quarter of its placements,
//! [`ncasense_train::uncertainty::holdout::for_calibration`]) and calibrated on the held-out
//! placements ([`ncasense_train::uncertainty`]: the three radius forms compared, the smallest
//! mean radius kept); its stated 90 % radius is scored on the accuracy table's test samples
//! ([`crate::experiments::uncertainty`]), the calibration curve included.
//!
//! Why a model of its own: the accuracy table's NCA was kept for the lowest error on the
//! validation placements, so a radius calibrated on those placements is too small (80–83 % on
//! a full run, on 44 placements), and every other placement it saw it trained on. A training
//! split with too few placements to hold a quarter out is calibrated on the table's NCA's own
//! training samples, and the report says so.

use super::pipeline::PreparedData;
use super::stages::{stage_seed, train_nca, Stage};
use super::ReproduceError;
use crate::experiments::evaluate::EvaluateError;
use crate::experiments::uncertainty::{evaluate_uncertainty, CalibrationSource, FittedForm, ReportedUncertainty};
use ncasense_model::{NcaConfig, NcaModel};
use ncasense_train::uncertainty::holdout::for_calibration;
use ncasense_train::uncertainty::{compare_methods, even_indices, spread_and_errors, CalibrationOptions};

/// Train (when the training split allows) and calibrate one NCA per data kind of `data`, and
/// score it on the accuracy stage's `settings.accuracy_samples` test samples; `ncas` (in the
/// order of `data.kinds`) are the table's NCAs, calibrated on their training samples when
/// no placements can be held out.
pub(super) fn measure_uncertainty(
    settings: &crate::experiments::results::ReproduceSettings,
    data: &PreparedData,
    ncas: &[NcaModel],
    stage: &mut Stage<'_>,
) -> Result<Vec<ReportedUncertainty>, ReproduceError> {
    let options = CalibrationOptions { seed: stage_seed(settings.seed, 93), ..Default::default() };
    // Train first (each training is a stage of its own), then score.
    let mut calibrations = Vec::new();
    for (k, ((kind, _), table_model)) in data.kinds.iter().zip(ncas).enumerate() {
        let train = &data.train_sets[data.index_of(*kind)];
        let seed = stage_seed(settings.seed, 95 + k as u64);
        let split = for_calibration(train, seed)?;
        calibrations.push(match split {
            Some(split) => {
                let mut config = NcaConfig::paper_absolute();
                config.pitch = data.pitch;
                let name = format!("NCA ({}) for the radius", kind.name());
                let (model, _) = train_nca(&name, config, &split.fit, settings.nca_train_steps, seed, stage)?;
                let source =
                    CalibrationSource::HeldOutPlacements { held_out: split.held_out_centres, of: split.centres };
                (*kind, model, split.calibration, source)
            }
            None => (*kind, table_model.clone(), train.clone(), CalibrationSource::TrainingSamples),
        });
    }
    stage.start("uncertainty", calibrations.len() as u64);
    // The accuracy stage's test samples (its generator's first draw; drawn from the whole
    // split: the first ones would be one object's).
    let indices = super::pipeline::accuracy_draw(settings, data).0;
    let mut out = Vec::new();
    for (kind, model, on, source) in calibrations {
        let pairs = spread_and_errors(&model, &on, &even_indices(on.targets.len(), options.max_samples), options.seed)
            .map_err(EvaluateError::from)?;
        let methods: Vec<FittedForm> = compare_methods(&pairs, options.coverage)
            .into_iter()
            .map(|(calibration, mean_radius)| FittedForm { calibration, mean_radius })
            .collect();
        let Some(calibration) = methods.first().map(|f| f.calibration) else { continue };
        let mut calibrated = model;
        calibrated.config.uncertainty = Some(calibration);
        let test = &data.test_sets[data.index_of(kind)];
        let on_test = evaluate_uncertainty(&calibrated, test, &indices, stage_seed(settings.seed, 94), true)
            .map_err(EvaluateError::from)?;
        stage.progress.advance(1, "");
        out.push(ReportedUncertainty { data: kind, source, calibration_samples: pairs.len(), methods, test: on_test });
    }
    let summary = out
        .iter()
        .map(|u| format!("{}: coverage90 {:.1} %", u.data.name(), 100.0 * u.test.coverage90.unwrap_or(f64::NAN)))
        .collect::<Vec<_>>()
        .join(", ");
    stage.done(&summary);
    Ok(out)
}

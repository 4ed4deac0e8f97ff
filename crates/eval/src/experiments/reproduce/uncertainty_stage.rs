//! The "Uncertainty" stage of [`super::reproduce`] (issue 17, a departure from the paper): each
//! of the run's NCAs calibrated on the validation placements held out of its training split
//! when the run has restarts (placements it never trained on, as `ncasense train` calibrates),
//! else on its training samples ([`ncasense_train::uncertainty`]: the three radius forms
//! compared, the smallest mean radius kept), and its stated 90 % radius scored on the test split
//! ([`crate::experiments::uncertainty`]), the calibration curve included.

use super::pipeline::PreparedData;
use super::stages::{stage_seed, Stage};
use super::ReproduceError;
use crate::experiments::evaluate::EvaluateError;
use crate::experiments::uncertainty::{evaluate_uncertainty, FittedForm, ReportedUncertainty};
use ncasense_model::NcaModel;
use ncasense_train::uncertainty::{compare_methods, even_indices, spread_and_errors, CalibrationOptions};

/// Calibrate every NCA of `ncas` (in the order of `data.kinds`) on its validation placements
/// (its training samples without restarts) and score it on the accuracy stage's
/// `settings.accuracy_samples` test samples.
pub(super) fn measure_uncertainty(
    settings: &crate::experiments::results::ReproduceSettings,
    data: &PreparedData,
    ncas: &[NcaModel],
    stage: &mut Stage<'_>,
) -> Result<Vec<ReportedUncertainty>, ReproduceError> {
    stage.start("uncertainty", ncas.len() as u64);
    let options = CalibrationOptions { seed: stage_seed(settings.seed, 93), ..Default::default() };
    let mut out = Vec::new();
    for ((kind, _), model) in data.kinds.iter().zip(ncas) {
        let i = data.index_of(*kind);
        let train = data.val_sets.get(i).unwrap_or(&data.train_sets[i]);
        let pairs =
            spread_and_errors(model, train, &even_indices(train.targets.len(), options.max_samples), options.seed)
                .map_err(EvaluateError::from)?;
        let methods: Vec<FittedForm> = compare_methods(&pairs, options.coverage)
            .into_iter()
            .map(|(calibration, mean_radius)| FittedForm { calibration, mean_radius })
            .collect();
        let Some(calibration) = methods.first().map(|f| f.calibration) else { continue };
        let mut calibrated = model.clone();
        calibrated.config.uncertainty = Some(calibration);
        let test = &data.test_sets[i];
        // The accuracy stage's test samples (its generator's first draw; drawn from the whole
        // split: the first ones would be one object's).
        let indices = super::pipeline::accuracy_draw(settings, data).0;
        let on_test = evaluate_uncertainty(&calibrated, test, &indices, stage_seed(settings.seed, 94), true)
            .map_err(EvaluateError::from)?;
        stage.progress.advance(1, "");
        out.push(ReportedUncertainty { data: *kind, methods, test: on_test });
    }
    let summary = out
        .iter()
        .map(|u| format!("{}: coverage90 {:.1} %", u.data.name(), 100.0 * u.test.coverage90.unwrap_or(f64::NAN)))
        .collect::<Vec<_>>()
        .join(", ");
    stage.done(&summary);
    Ok(out)
}

//! How well a saved NCA's stated 90 % radius holds on a sample set: the observed coverage at
//! nominal 50, 80, 90 and 95 % and the calibration curve (nominal against observed coverage),
//! the mean radius, and with faults the coverage when some readings are zeroed. What `ncasense
//! eval` reports beside the accuracy and the report's "Uncertainty" section shows.
//!
//! The run is the calibration's ([`ncasense_train::uncertainty::spread_and_errors`]: the step
//! range's mean step count at the model's fire rate) on the evaluation's samples (spread over
//! the set, [`super::evaluate::EvaluateOptions::max_samples`]); radii at coverages other than the
//! fitted 90 % follow [`ncasense_train::uncertainty::radius_at`]. A model without a calibration
//! (no `ncasense_uncertainty` metadata) states no radius: only the agents' mean spread is
//! reported, never a made-up radius.

use rand::seq::index::sample;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::protocols::SampleSet;
use ncasense_model::{CalibratedUncertainty, NcaModel};
use ncasense_train::uncertainty::{
    coverage_curve, coverage_of, spread_and_errors, CalibrationError, CoveragePoint, SpreadError,
};

/// The nominal coverages `eval` prints.
pub const REPORTED_LEVELS: [f64; 4] = [0.5, 0.8, 0.9, 0.95];
/// The nominal coverages of the calibration curve.
pub const CURVE_LEVELS: [f64; 12] = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.98, 0.99];
/// Numbers of zeroed readings scored with faults.
pub const ZEROED_COUNTS: [usize; 4] = [1, 2, 3, 4];

/// The 90 % radius's coverage when some readings are zeroed.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ZeroedCoverage {
    /// Readings set to 0 in each sample (drawn per sample).
    pub zeroed: usize,
    /// Share of samples whose error was within the stated 90 % radius.
    pub coverage90: f64,
    /// Mean stated 90 % radius.
    pub mean_radius90: f64,
    /// Mean error.
    pub mean_error: f64,
}

/// A model's stated uncertainty against the truth on one sample set.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UncertaintyEvaluation {
    /// The model's calibration (`None`: uncalibrated; the figures below that need a radius are
    /// then `null` or empty).
    pub calibration: Option<CalibratedUncertainty>,
    /// Samples scored.
    pub samples: usize,
    /// Mean spread of the agents' estimates around the board estimate.
    pub mean_spread: f64,
    /// Mean error of the board estimate (at the calibration's step count and fire rate).
    #[serde(default)]
    pub mean_error: f64,
    /// Share of samples within the stated 90 % radius.
    pub coverage90: Option<f64>,
    /// Mean stated 90 % radius.
    pub mean_radius90: Option<f64>,
    /// Nominal against observed coverage at [`CURVE_LEVELS`].
    pub curve: Vec<CoveragePoint>,
    /// With faults: coverage with [`ZEROED_COUNTS`] readings zeroed.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub zeroed: Vec<ZeroedCoverage>,
}

/// One radius form fitted on a training split.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FittedForm {
    /// The fit.
    pub calibration: CalibratedUncertainty,
    /// Its mean radius on the calibration samples.
    pub mean_radius: f64,
}

/// What a reproduction's radius was calibrated on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CalibrationSource {
    /// An NCA trained for the section as `ncasense train` trains one: on the training split less
    /// a share of its placements, calibrated on those held-out placements.
    HeldOutPlacements {
        /// Placements (distinct centres) held out.
        held_out: usize,
        /// Placements of the training split.
        of: usize,
    },
    /// The accuracy table's NCA on its training samples (too few placements to hold some out;
    /// a radius fitted on samples the model trained on tends to be too small).
    TrainingSamples,
}

/// One NCA of a reproduction: its calibration on the training split and its radius on the test
/// split (the report's "Uncertainty" section).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReportedUncertainty {
    /// Which readings the model was trained and tested on.
    pub data: super::results::DataKind,
    /// What the radius was calibrated on (and so which NCA the section scores).
    pub source: CalibrationSource,
    /// Samples the radius was calibrated on.
    pub calibration_samples: usize,
    /// Every radius form fitted on the training split, smallest mean radius first (the first is
    /// the one kept).
    pub methods: Vec<FittedForm>,
    /// The kept calibration's radius on the test split.
    pub test: UncertaintyEvaluation,
}

/// Score `model`'s stated radius on the samples `indices` of `set` (fire masks from `seed`);
/// with `faults`, also with [`ZEROED_COUNTS`] readings zeroed.
pub fn evaluate_uncertainty(
    model: &NcaModel,
    set: &SampleSet,
    indices: &[usize],
    seed: u64,
    faults: bool,
) -> Result<UncertaintyEvaluation, CalibrationError> {
    let pairs = spread_and_errors(model, set, indices, seed)?;
    let u = model.config.uncertainty;
    let mean = |f: &dyn Fn(&SpreadError) -> f64| pairs.iter().map(f).sum::<f64>() / pairs.len().max(1) as f64;
    let mut zeroed = Vec::new();
    if let (Some(u), true) = (u, faults) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x2e40);
        for k in ZEROED_COUNTS.into_iter().filter(|&k| k < set.cells()) {
            let broken = zero_readings(set, indices, k, &mut rng);
            let idx: Vec<usize> = (0..indices.len()).collect();
            let p = spread_and_errors(model, &broken, &idx, seed ^ k as u64)?;
            let n = p.len().max(1) as f64;
            zeroed.push(ZeroedCoverage {
                zeroed: k,
                coverage90: coverage_of(&p, |s| u.radius90(s)),
                mean_radius90: p.iter().map(|x| f64::from(u.radius90(x.spread))).sum::<f64>() / n,
                mean_error: p.iter().map(|x| f64::from(x.error)).sum::<f64>() / n,
            });
        }
    }
    Ok(UncertaintyEvaluation {
        calibration: u,
        samples: pairs.len(),
        mean_spread: mean(&|p| f64::from(p.spread)),
        mean_error: mean(&|p| f64::from(p.error)),
        coverage90: u.map(|u| coverage_of(&pairs, |s| u.radius90(s))),
        mean_radius90: u.map(|u| mean(&|p| f64::from(u.radius90(p.spread)))),
        curve: u.map_or(Vec::new(), |u| coverage_curve(&u, &pairs, &CURVE_LEVELS)),
        zeroed,
    })
}

/// The samples `indices` of `set` with `k` readings of each, drawn at random, set to 0.
fn zero_readings(set: &SampleSet, indices: &[usize], k: usize, rng: &mut ChaCha8Rng) -> SampleSet {
    let cells = set.cells();
    let mut readings = Vec::with_capacity(indices.len() * cells);
    for &i in indices {
        let start = readings.len();
        readings.extend_from_slice(&set.readings[i * cells..(i + 1) * cells]);
        for c in sample(rng, cells, k) {
            readings[start + c] = 0.0;
        }
    }
    let targets = indices.iter().map(|&i| set.targets[i]).collect();
    SampleSet { rows: set.rows, cols: set.cols, readings, targets }
}

impl UncertaintyEvaluation {
    /// The figures as text lines (`unit`: the errors' unit).
    pub fn to_text(&self, unit: &str) -> String {
        let Some(u) = &self.calibration else {
            return format!(
                "  uncertainty: uncalibrated (the model file has no ncasense_uncertainty; no radius is stated); \
                 mean spread of the agents {:.3} {unit}\n",
                self.mean_spread
            );
        };
        let at = |level: f64| {
            self.curve
                .iter()
                .find(|p| (p.nominal - level).abs() < 1e-9)
                .map_or("-".to_string(), |p| format!("{:.1} %", 100.0 * p.observed))
        };
        let levels: Vec<String> = REPORTED_LEVELS.iter().map(|&l| format!("{:.0} %: {}", 100.0 * l, at(l))).collect();
        let mut s = format!(
            "  uncertainty ({}: radius90 = {:.3} {unit} + {:.3} x spread, {:.1} % on its {} calibration samples): \
             observed coverage at nominal {}; mean radius90 {:.3} {unit}, mean spread {:.3} {unit}\n",
            u.method.name(),
            u.floor,
            u.scale,
            100.0 * u.training_coverage,
            u.samples,
            levels.join(", "),
            self.mean_radius90.unwrap_or(0.0),
            self.mean_spread
        );
        for z in &self.zeroed {
            s.push_str(&format!(
                "  uncertainty with {} readings zeroed: coverage90 {:.1} %, mean radius90 {:.3} {unit}, mean error {:.3} {unit}\n",
                z.zeroed,
                100.0 * z.coverage90,
                z.mean_radius90,
                z.mean_error
            ));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ncasense_model::NcaConfig;
    use ncasense_train::uncertainty::{calibrate, CalibrationOptions};

    use crate::experiments::test_sets::spread_set as set;

    #[test]
    fn uncalibrated_models_state_no_radius_and_calibrated_ones_their_coverage() {
        let mut model = NcaModel::random(NcaConfig::paper_absolute(), 0.05, &mut ChaCha8Rng::seed_from_u64(3));
        let data = set(40);
        let idx: Vec<usize> = (0..40).collect();
        let plain = evaluate_uncertainty(&model, &data, &idx, 1, true).unwrap();
        assert_eq!((plain.calibration, plain.coverage90, plain.curve.len()), (None, None, 0));
        assert!(plain.zeroed.is_empty() && plain.mean_spread > 0.0);
        assert!(plain.to_text("mm").contains("uncalibrated"), "{}", plain.to_text("mm"));
        let json = serde_json::to_value(&plain).unwrap();
        assert!(json["coverage90"].is_null() && json["calibration"].is_null(), "{json}");

        let options = CalibrationOptions { max_samples: 40, seed: 1, coverage: 0.9 };
        model.config.uncertainty = Some(calibrate(&model, &data, &options).unwrap());
        let e = evaluate_uncertainty(&model, &data, &idx, 1, true).unwrap();
        // Same samples, same seed as the calibration: the training coverage comes back.
        let training = f64::from(model.config.uncertainty.unwrap().training_coverage);
        assert!((e.coverage90.unwrap() - training).abs() < 1e-6, "{:?} vs {training}", e.coverage90);
        assert_eq!(e.curve.len(), CURVE_LEVELS.len());
        assert!(e.curve.windows(2).all(|w| w[0].observed <= w[1].observed), "coverage grows with the level");
        assert_eq!(e.zeroed.iter().map(|z| z.zeroed).collect::<Vec<_>>(), ZEROED_COUNTS);
        let text = e.to_text("mm");
        assert!(text.contains("nominal 50 %") && text.contains("95 %") && text.contains("4 readings zeroed"), "{text}");
    }
}

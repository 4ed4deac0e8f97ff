//! Calibrating a model's stated uncertainty on its training split: run the model as the
//! evaluation does, pair each sample's agents' spread with its error, and fit the radius that
//! holds the truth for 90 % of them.
//!
//! The radius is the agent crate's `floor + scale * spread`
//! ([`ncasense_agent::UncertaintyCalibration`]). [`fit`] compares three forms on the pairs
//! ([`CalibrationMethod`]): a constant radius (the 90th percentile of the errors), a radius
//! proportional to the spread (the 90th percentile of error / spread), and the affine form
//! (for floors on a grid from 0 to the constant radius, the smallest scale that covers 90 %);
//! it keeps the one with the smallest mean radius, every one covering at least 90 % of the
//! pairs by construction. The spread adds information only where it follows the error: the
//! fit then keeps a spread-dependent form.
//!
//! The run ([`spread_and_errors`]) is the evaluation's: every sample for the mean of the
//! model's step range at its fire rate, fire masks from a seeded ChaCha8, no dead agents.
//!
//! Other coverages: the radius is fitted at 90 %; [`radius_at`] states the radius for another
//! coverage `p` by the ratio of a two-dimensional isotropic Gaussian's (Rayleigh) quantiles,
//! `sqrt(ln(1 - p) / ln(1 - 0.9))`. That is an assumption about the errors' shape, which the
//! calibration curve ([`coverage_curve`]) measures on held-out data.
//!
//! Which samples: a radius is only as honest as its calibration samples are new to the model.
//! [`holdout`] holds a share of a training set's placements (distinct true centres) out of
//! the NCA's training, and `ncasense train` calibrates on them (split conformal calibration);
//! calibrated on its own training samples, a model states too small a radius for new
//! placements (see [`holdout`]'s docs for the measurement).
//!
//! [`file`] calibrates an existing model file ([`CalibrateArgs`], `ncasense eval
//! --calibrate-on`).

pub mod file;
pub mod holdout;

pub use file::{calibrate_file, CalibrateArgs, CalibrateFileError};
pub use holdout::{hold_out, CalibrationSplit, HoldoutError, CALIBRATION_SHARE};

use ncasense_agent::SpreadEstimate;
use ncasense_engine::{BoardShape, Engine, EngineError, ForwardOptions};
use ncasense_model::{CalibratedUncertainty, CalibrationMethod, NcaModel};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::TrainingData;

/// Samples per engine batch of a calibration run (bounds its memory).
const CHUNK: usize = 1000;
/// Floors the affine fit tries: `k / FLOOR_STEPS` of the constant radius, `k = 0..=FLOOR_STEPS`.
const FLOOR_STEPS: usize = 40;

/// One sample of a calibration run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SpreadError {
    /// RMS distance of the agents' estimates from the board estimate.
    pub spread: f32,
    /// Distance of the board estimate from the true centre.
    pub error: f32,
}

/// How a calibration run samples and fits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CalibrationOptions {
    /// Most samples run, taken evenly over the set (all when it has fewer); at least 1.
    pub max_samples: usize,
    /// Seed of the fire masks.
    pub seed: u64,
    /// Coverage the radius is fitted for, in `(0, 1)`.
    pub coverage: f32,
}

impl Default for CalibrationOptions {
    /// 5000 samples, seed 0, 90 %.
    fn default() -> Self {
        CalibrationOptions {
            max_samples: 5000,
            seed: 0,
            coverage: ncasense_agent::UncertaintyCalibration::NOMINAL_COVERAGE,
        }
    }
}

/// Why a model could not be calibrated.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    /// `max_samples` is 0 or the set is empty.
    #[error("calibration needs at least 1 sample; max_samples {max_samples}, the set has {samples}")]
    NoSamples {
        /// `max_samples` asked for.
        max_samples: usize,
        /// Samples in the set.
        samples: usize,
    },
    /// The coverage is outside `(0, 1)`.
    #[error("coverage {0}: accepted range is 0 < coverage < 1")]
    Coverage(f32),
    /// A sample without an estimate (relative variant without contact) or a non-finite one.
    #[error(
        "calibration sample {sample} has no finite estimate (no agent counts, or the state left the finite range)"
    )]
    NoEstimate {
        /// Its index in the set.
        sample: usize,
    },
    /// Every error is 0: no radius > 0 is needed, and a radius of 0 is refused.
    #[error("every one of the {0} calibration errors is 0; nothing to calibrate")]
    NoError(usize),
    /// The engine refused the model or the set.
    #[error("the model cannot run: {0}")]
    Engine(#[from] EngineError),
}

/// The samples a run of `max_samples` takes from `n`: all, or `max_samples` spread evenly.
pub fn even_indices(n: usize, max_samples: usize) -> Vec<usize> {
    if n <= max_samples {
        return (0..n).collect();
    }
    (0..max_samples).map(|i| i * n / max_samples).collect()
}

/// Run `model` on the samples `indices` of `data` as the evaluation does (the step range's mean
/// step count at the model's fire rate, masks from `seed`) and return each sample's spread and
/// error, in the order of `indices`.
pub fn spread_and_errors(
    model: &NcaModel,
    data: &TrainingData,
    indices: &[usize],
    seed: u64,
) -> Result<Vec<SpreadError>, CalibrationError> {
    let cells = data.rows * data.cols;
    let engine = Engine::new(model)?;
    let steps = (model.config.steps.min + model.config.steps.max) / 2;
    let options = ForwardOptions::rate(model.config.fire_rate);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(indices.len());
    for chunk in indices.chunks(CHUNK) {
        let readings: Vec<f32> =
            chunk.iter().flat_map(|&i| &data.readings[i * cells..(i + 1) * cells]).copied().collect();
        let shape = BoardShape::new(chunk.len(), data.rows, data.cols);
        let mut states = engine.initial_states(shape, &readings)?;
        engine.forward(shape, &mut states, steps, &options, &mut rng)?;
        for (&i, estimate) in chunk.iter().zip(engine.spread_estimates(shape, &states, None)?) {
            let pair = estimate.and_then(|e| pair(e, data.targets[i]));
            out.push(pair.ok_or(CalibrationError::NoEstimate { sample: i })?);
        }
    }
    Ok(out)
}

fn pair(e: SpreadEstimate, target: [f32; 2]) -> Option<SpreadError> {
    let error = (e.mean[0] - target[0]).hypot(e.mean[1] - target[1]);
    (error.is_finite() && e.spread.is_finite()).then_some(SpreadError { spread: e.spread, error })
}

/// Calibrate `model` on `data` (its training split): [`spread_and_errors`] on
/// [`even_indices`], then [`fit`].
pub fn calibrate(
    model: &NcaModel,
    data: &TrainingData,
    options: &CalibrationOptions,
) -> Result<CalibratedUncertainty, CalibrationError> {
    if options.max_samples == 0 || data.targets.is_empty() {
        return Err(CalibrationError::NoSamples { max_samples: options.max_samples, samples: data.targets.len() });
    }
    let pairs = spread_and_errors(model, data, &even_indices(data.targets.len(), options.max_samples), options.seed)?;
    fit(&pairs, options.coverage)
}

impl crate::Trained {
    /// Calibrate the trained model's radius on `data` (its training split, [`calibrate`] with
    /// the default options and fire masks from `seed`) and keep it in the model's
    /// configuration, which its file then stores (`ncasense_uncertainty`).
    pub fn calibrate(&mut self, data: &TrainingData, seed: u64) -> Result<(), CalibrationError> {
        let options = CalibrationOptions { seed, ..Default::default() };
        self.model.config.uncertainty = Some(calibrate(&self.model, data, &options)?);
        Ok(())
    }
}

/// The `coverage` quantile of `values` as the smallest value that at least `coverage` of them
/// do not exceed: the `ceil(coverage * n)`-th smallest. `values` must be non-empty.
fn covering_quantile(values: &mut [f32], coverage: f32) -> f32 {
    let n = values.len();
    let k = ((f64::from(coverage) * n as f64).ceil() as usize).clamp(1, n) - 1;
    let (_, v, _) = values.select_nth_unstable_by(k, f32::total_cmp);
    *v
}

/// The smallest scale with which `floor + scale * spread` covers `coverage` of `pairs`
/// (infinite when a pair of zero spread has an error above the floor and must be covered).
fn scale_for(pairs: &[SpreadError], floor: f32, coverage: f32) -> f32 {
    let mut ratios: Vec<f32> = pairs
        .iter()
        .map(|p| {
            let excess = p.error - floor;
            if excess <= 0.0 {
                0.0
            } else if p.spread > 0.0 {
                excess / p.spread
            } else {
                f32::INFINITY
            }
        })
        .collect();
    covering_quantile(&mut ratios, coverage)
}

/// The share of `pairs` whose error is within the radius `radius(spread)`.
pub fn coverage_of(pairs: &[SpreadError], radius: impl Fn(f32) -> f32) -> f64 {
    if pairs.is_empty() {
        return 0.0;
    }
    pairs.iter().filter(|p| p.error <= radius(p.spread)).count() as f64 / pairs.len() as f64
}

/// Each method's best parameters on `pairs` for `coverage`, with the mean radius and the
/// coverage they reach there, smallest mean radius first (the fit keeps the first).
pub fn compare_methods(pairs: &[SpreadError], coverage: f32) -> Vec<(CalibratedUncertainty, f64)> {
    if pairs.is_empty() {
        return Vec::new();
    }
    let mean_spread = pairs.iter().map(|p| f64::from(p.spread)).sum::<f64>() / pairs.len() as f64;
    let mut errors: Vec<f32> = pairs.iter().map(|p| p.error).collect();
    let constant = covering_quantile(&mut errors, coverage);
    let candidates = [
        (CalibrationMethod::Constant, 0.0, constant),
        (CalibrationMethod::Scaled, scale_for(pairs, 0.0, coverage), 0.0),
        (0..=FLOOR_STEPS)
            .map(|k| {
                let floor = constant * k as f32 / FLOOR_STEPS as f32;
                (CalibrationMethod::Affine, scale_for(pairs, floor, coverage), floor)
            })
            .min_by(|a, b| {
                let mean = |c: &(CalibrationMethod, f32, f32)| f64::from(c.2) + f64::from(c.1) * mean_spread;
                mean(a).total_cmp(&mean(b))
            })
            .unwrap_or((CalibrationMethod::Affine, f32::INFINITY, 0.0)),
    ];
    let mut out: Vec<(CalibratedUncertainty, f64)> = candidates
        .into_iter()
        .filter(|(_, scale, floor)| scale.is_finite() && floor.is_finite() && (*scale > 0.0 || *floor > 0.0))
        .map(|(method, scale, floor)| {
            let u = CalibratedUncertainty {
                method,
                scale,
                floor,
                nominal_coverage: coverage,
                training_coverage: coverage_of(pairs, |s| floor + scale * s) as f32,
                samples: pairs.len(),
            };
            (u, f64::from(floor) + f64::from(scale) * mean_spread)
        })
        .collect();
    out.sort_by(|a, b| a.1.total_cmp(&b.1));
    out
}

/// Fit the radius to `pairs` for `coverage` (see the module docs): the method with the smallest
/// mean radius among those covering at least `coverage` of the pairs.
pub fn fit(pairs: &[SpreadError], coverage: f32) -> Result<CalibratedUncertainty, CalibrationError> {
    if !(coverage > 0.0 && coverage < 1.0) {
        return Err(CalibrationError::Coverage(coverage));
    }
    if pairs.is_empty() {
        return Err(CalibrationError::NoSamples { max_samples: 0, samples: 0 });
    }
    compare_methods(pairs, coverage).first().map(|(u, _)| *u).ok_or(CalibrationError::NoError(pairs.len()))
}

/// The radius for `coverage` (in `(0, 1)`) of a board whose agents spread by `spread`: the
/// calibrated radius scaled by the Rayleigh quantile ratio (see the module docs).
pub fn radius_at(u: &CalibratedUncertainty, spread: f32, coverage: f64) -> f64 {
    let ratio = ((1.0 - coverage).ln() / (1.0 - f64::from(u.nominal_coverage)).ln()).sqrt();
    f64::from(u.radius90(spread)) * ratio
}

/// One point of a calibration curve.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CoveragePoint {
    /// The coverage the radius states.
    pub nominal: f64,
    /// The share of samples whose error was within it.
    pub observed: f64,
    /// The mean radius (the estimate's units).
    pub mean_radius: f64,
}

/// Observed against nominal coverage of `u` on `pairs`, at each of `levels` (each in `(0, 1)`).
pub fn coverage_curve(u: &CalibratedUncertainty, pairs: &[SpreadError], levels: &[f64]) -> Vec<CoveragePoint> {
    levels
        .iter()
        .map(|&nominal| {
            let mean_radius =
                pairs.iter().map(|p| radius_at(u, p.spread, nominal)).sum::<f64>() / pairs.len().max(1) as f64;
            CoveragePoint { nominal, observed: coverage_of(pairs, |s| radius_at(u, s, nominal) as f32), mean_radius }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use ncasense_model::NcaConfig;
    use rand::Rng;

    /// Pairs whose error is Rayleigh with scale `sigma = a + b * spread`: 2-d Gaussian errors
    /// of per-axis sd sigma. The 90 % radius is then `sigma * sqrt(2 ln 10)`.
    fn rayleigh_pairs(n: usize, a: f32, b: f32, seed: u64) -> Vec<SpreadError> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                let spread: f32 = rng.gen_range(0.5..5.0);
                let u: f32 = rng.gen_range(f32::EPSILON..1.0);
                let sigma = a + b * spread;
                SpreadError { spread, error: sigma * (-2.0 * u.ln()).sqrt() }
            })
            .collect()
    }

    #[test]
    fn the_fit_hits_its_coverage_on_held_out_samples_of_a_known_distribution() {
        let k90 = (2.0 * 10f32.ln()).sqrt();
        // Errors proportional to the spread: the scaled form, with scale near b * k90.
        let train = rayleigh_pairs(20_000, 0.0, 2.0, 1);
        let u = fit(&train, 0.9).unwrap();
        assert_ne!(u.method, CalibrationMethod::Constant, "the spread carries the error's size");
        assert!((u.radius90(3.0) - 3.0 * 2.0 * k90).abs() < 0.05 * 6.0 * k90, "{u:?}");
        assert!(u.training_coverage >= 0.9 && u.training_coverage < 0.905, "{u:?}");
        let test = rayleigh_pairs(20_000, 0.0, 2.0, 2);
        let observed = coverage_of(&test, |s| u.radius90(s));
        assert!((observed - 0.9).abs() < 0.01, "held-out coverage {observed}");
        // Every method covers its target on the training pairs; the fit's is the smallest mean.
        let all = compare_methods(&train, 0.9);
        assert_eq!(all.len(), 3);
        assert!(all.iter().all(|(c, _)| c.training_coverage >= 0.9), "{all:?}");
        assert!(all.windows(2).all(|w| w[0].1 <= w[1].1));
        // The Rayleigh ratio gives the other levels for Rayleigh errors.
        for p in coverage_curve(&u, &test, &[0.5, 0.8, 0.95]) {
            assert!((p.observed - p.nominal).abs() < 0.025, "{p:?}");
        }

        // Errors that ignore the spread: a constant radius near a * k90 is as good as any.
        let flat = rayleigh_pairs(20_000, 3.0, 0.0, 3);
        let u = fit(&flat, 0.9).unwrap();
        assert!((u.radius90(2.75) - 3.0 * k90).abs() < 0.05 * 3.0 * k90, "{u:?}");
        let observed = coverage_of(&rayleigh_pairs(20_000, 3.0, 0.0, 4), |s| u.radius90(s));
        assert!((observed - 0.9).abs() < 0.01, "held-out coverage {observed}");

        // Both: the affine form is the smallest.
        let both = rayleigh_pairs(20_000, 4.0, 2.0, 5);
        assert_eq!(fit(&both, 0.9).unwrap().method, CalibrationMethod::Affine);
    }

    #[test]
    fn quantiles_and_refusals() {
        let mut v = [5.0, 1.0, 4.0, 2.0, 3.0, 6.0, 7.0, 8.0, 9.0, 10.0];
        assert_eq!(covering_quantile(&mut v, 0.9), 9.0, "9 of 10 at most 9");
        assert_eq!(covering_quantile(&mut v, 0.91), 10.0);
        let zero = [SpreadError { spread: 0.0, error: 0.0 }; 4];
        assert!(matches!(fit(&zero, 0.9), Err(CalibrationError::NoError(4))));
        assert!(matches!(fit(&zero, 1.0), Err(CalibrationError::Coverage(_))));
        assert!(matches!(fit(&[], 0.9), Err(CalibrationError::NoSamples { .. })));
        // Zero spread with an error: only a floor can cover it.
        let pairs = [SpreadError { spread: 0.0, error: 2.0 }; 5];
        let u = fit(&pairs, 0.9).unwrap();
        assert_eq!((u.method, u.floor, u.training_coverage), (CalibrationMethod::Constant, 2.0, 1.0));
        assert_eq!(even_indices(5, 10), [0, 1, 2, 3, 4]);
        assert_eq!(even_indices(10, 4), [0, 2, 5, 7]);
    }

    #[test]
    fn a_model_is_calibrated_on_its_run() {
        let model = NcaModel::random(NcaConfig::paper_absolute(), 0.05, &mut ChaCha8Rng::seed_from_u64(3));
        let n = 30;
        let readings: Vec<f32> = (0..n * 16).map(|i| ((i * 13) % 9) as f32 * 10.0).collect();
        let targets: Vec<[f32; 2]> = (0..n).map(|i| [i as f32 * 3.0 - 40.0, 30.0 - i as f32 * 2.0]).collect();
        let data = TrainingData::new(4, 4, readings, targets).unwrap();
        let options = CalibrationOptions { max_samples: 20, seed: 7, coverage: 0.9 };
        let u = calibrate(&model, &data, &options).unwrap();
        assert_eq!(u.samples, 20);
        assert!(u.training_coverage >= 0.9, "{u:?}");
        assert_eq!(calibrate(&model, &data, &options).unwrap(), u, "seeded");
        let pairs = spread_and_errors(&model, &data, &even_indices(n, 20), 7).unwrap();
        assert_eq!(fit(&pairs, 0.9).unwrap(), u, "calibrate is the run and the fit");
        let e = calibrate(&model, &data, &CalibrationOptions { max_samples: 0, ..options }).unwrap_err();
        assert!(e.to_string().contains("max_samples 0"), "{e}");
    }
}

//! What int8 costs in accuracy: the f32 and the int8 model run on the same samples, with the
//! same step counts and the same fire masks, agent by agent through the agent crate (the code
//! a micro-controller runs), and their global estimates are scored against the true centres
//! and against each other.

use ncasense_agent::{step_board_with, CellRule};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::quantize::{check_readings, initial_board, QuantizeError, QuantizedModel};
use super::{NcaConfig, NcaModel};

/// One evaluation sample: a board's readings and, when known, the true centre.
#[derive(Clone, Copy, Debug)]
pub struct EvalSample<'a> {
    /// `rows * cols * sensor` readings, cells row-major.
    pub readings: &'a [f32],
    /// The true centre in the estimate's frame (mm for the absolute variant), if known.
    pub centre: Option<[f32; 2]>,
}

/// Summary of a set of distances.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DistanceStats {
    /// Mean.
    pub mean: f64,
    /// Median.
    pub median: f64,
    /// Sample standard deviation (0 for one value).
    pub sd: f64,
    /// Largest.
    pub max: f64,
}

impl DistanceStats {
    /// Statistics of `values` (`None` when empty).
    pub fn of(values: &[f64]) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let sd = if values.len() > 1 {
            (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
        } else {
            0.0
        };
        let mut sorted = values.to_vec();
        sorted.sort_by(f64::total_cmp);
        let mid = sorted.len() / 2;
        let median = if sorted.len() % 2 == 1 { sorted[mid] } else { (sorted[mid - 1] + sorted[mid]) / 2.0 };
        Some(DistanceStats { mean, median, sd, max: sorted[sorted.len() - 1] })
    }
}

/// The f32 model against its int8 twin on the same samples.
#[derive(Clone, Debug, PartialEq)]
pub struct PrecisionComparison {
    /// Samples evaluated.
    pub samples: usize,
    /// Samples with a known centre (the ones the errors below are taken over).
    pub scored: usize,
    /// Error of the f32 model's global estimate (distance to the true centre).
    pub f32_error: Option<DistanceStats>,
    /// Error of the int8 model's global estimate.
    pub int8_error: Option<DistanceStats>,
    /// Distance between the two global estimates, over every sample.
    pub estimate_gap: DistanceStats,
}

impl PrecisionComparison {
    /// How much worse the int8 model's mean error is (negative when it is better).
    pub fn mean_error_increase(&self) -> Option<f64> {
        Some(self.int8_error?.mean - self.f32_error?.mean)
    }
}

/// The global estimate of a board state (`[rows][cols][channels]`): the agent crate's
/// [`Readout::board_estimate`](ncasense_agent::Readout::board_estimate) for the model's
/// readout and pitch. For the absolute variant the mean of all agents' estimates; for the
/// relative variant the mean over contact cells of (cell position + offset), or `None`
/// without contact.
///
/// # Panics
/// If `state` is shorter than `rows * cols * channels`.
pub fn global_estimate(config: &NcaConfig, rows: usize, cols: usize, state: &[f32]) -> Option<[f32; 2]> {
    config.readout().board_estimate(&config.board(rows, cols), state, None)
}

/// Run a rule on a board for `masks.len()` steps; `masks[t][cell]` says who fires at step `t`.
fn run_board<R: CellRule>(rule: &R, rows: usize, cols: usize, mut state: Vec<f32>, masks: &[Vec<bool>]) -> Vec<f32> {
    let mut next = state.clone();
    for mask in masks {
        step_board_with(rule, rows, cols, &state, |r, c| mask[r * cols + c], &mut next);
        std::mem::swap(&mut state, &mut next);
    }
    state
}

fn distance(a: [f32; 2], b: [f32; 2]) -> f64 {
    (f64::from(a[0]) - f64::from(b[0])).hypot(f64::from(a[1]) - f64::from(b[1]))
}

/// Evaluate the f32 `model` and its int8 twin `quantized` on the same `samples`: each sample
/// draws its step count from the model's range and a fire mask per step (seeded by `seed`),
/// and both precisions run with exactly those. A sample whose relative-variant board has no
/// contact has no estimate and counts as a gap of 0 with no error.
pub fn compare_precision(
    model: &NcaModel,
    quantized: &QuantizedModel,
    rows: usize,
    cols: usize,
    samples: &[EvalSample<'_>],
    seed: u64,
) -> Result<PrecisionComparison, QuantizeError> {
    let config = &model.config;
    let f32_rule = model.rule()?;
    let int8_rule = quantized.rule()?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut f32_errors, mut int8_errors, mut gaps) = (Vec::new(), Vec::new(), Vec::with_capacity(samples.len()));
    for (index, sample) in samples.iter().enumerate() {
        check_readings(config, rows, cols, index, sample.readings)?;
        let steps = config.steps.sample(&mut rng);
        let masks: Vec<Vec<bool>> =
            (0..steps).map(|_| (0..rows * cols).map(|_| rng.gen::<f32>() < config.fire_rate).collect()).collect();
        let start = initial_board(config, rows, cols, sample.readings);
        let end_f32 = run_board(&f32_rule, rows, cols, start.clone(), &masks);
        let end_int8 = run_board(&int8_rule, rows, cols, start, &masks);
        let (ef, ei) = (global_estimate(config, rows, cols, &end_f32), global_estimate(config, rows, cols, &end_int8));
        match (ef, ei) {
            (Some(ef), Some(ei)) => {
                gaps.push(distance(ef, ei));
                if let Some(centre) = sample.centre {
                    f32_errors.push(distance(ef, centre));
                    int8_errors.push(distance(ei, centre));
                }
            }
            _ => gaps.push(0.0),
        }
    }
    let estimate_gap = DistanceStats::of(&gaps).ok_or(QuantizeError::NoCalibration)?;
    Ok(PrecisionComparison {
        samples: samples.len(),
        scored: f32_errors.len(),
        f32_error: DistanceStats::of(&f32_errors),
        int8_error: DistanceStats::of(&int8_errors),
        estimate_gap,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quantize::{calibrate, quantize};

    #[test]
    fn stats_of_a_small_set() {
        let s = DistanceStats::of(&[1.0, 3.0, 2.0, 10.0]).unwrap();
        assert_eq!((s.mean, s.median, s.max), (4.0, 2.5, 10.0));
        assert!((s.sd - (50.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!(DistanceStats::of(&[]).is_none());
    }

    #[test]
    fn global_estimate_of_both_variants() {
        let config = NcaConfig::paper_absolute();
        let mut state = initial_board(&config, 4, 4, &[1.0; 16]);
        assert_eq!(global_estimate(&config, 4, 4, &state), Some([0.0, 0.0]), "cell positions average to the centre");
        state[0] += 16.0;
        assert_eq!(global_estimate(&config, 4, 4, &state), Some([1.0, 0.0]));
        let config = NcaConfig::paper_relative();
        let mut readings = [0.0f32; 16];
        readings[5] = 1.0; // cell (1, 1) at (-0.5, -0.5) tiles
        let mut state = initial_board(&config, 4, 4, &readings);
        state[5 * 13] = 0.5;
        assert_eq!(global_estimate(&config, 4, 4, &state), Some([0.0, -0.5]));
        assert_eq!(global_estimate(&config, 4, 4, &initial_board(&config, 4, 4, &[0.0; 16])), None);
    }

    #[test]
    fn same_model_same_masks_and_a_quantized_twin_that_stays_close() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut config = NcaConfig::paper_absolute();
        config.hidden_units = 32;
        config.steps = super::super::StepRange { min: 4, max: 8 };
        let model = NcaModel::random(config, 0.05, &mut rng);
        let readings: Vec<Vec<f32>> = (0..6).map(|_| (0..16).map(|_| rng.gen_range(0.0..2.0)).collect()).collect();
        let ranges = calibrate(&model, 4, 4, readings.iter().map(|r| r.as_slice()), &mut rng).unwrap();
        let q = quantize(&model, &ranges).unwrap();
        let samples: Vec<EvalSample> =
            readings.iter().map(|r| EvalSample { readings: r, centre: Some([10.0, -5.0]) }).collect();
        let cmp = compare_precision(&model, &q, 4, 4, &samples, 7).unwrap();
        assert_eq!((cmp.samples, cmp.scored), (6, 6));
        let (ef, ei) = (cmp.f32_error.unwrap(), cmp.int8_error.unwrap());
        assert!(ef.mean > 0.0 && ei.mean > 0.0);
        assert!(cmp.estimate_gap.max < 0.05 * ef.mean, "{cmp:?}");
        assert!(cmp.mean_error_increase().unwrap().abs() <= cmp.estimate_gap.mean + 1e-9);
        // The same seed gives the same comparison.
        assert_eq!(compare_precision(&model, &q, 4, 4, &samples, 7).unwrap(), cmp);
    }
}

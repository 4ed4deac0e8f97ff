//! Post-training int8 quantization of an [`NcaModel`]: calibrate the activation ranges on
//! real runs, then quantize both layers with one symmetric scale per output channel.
//!
//! The arithmetic the result runs with is defined (and documented) once, in
//! [`ncasense_agent::quant`]; this module only chooses the numbers, which needs an allocator:
//!
//! - [`calibrate`] runs the f32 model over calibration readings exactly as inference does
//!   (same initial states, fire rate and step count) and records, for every neighbourhood it
//!   meets, the largest magnitude of each perception feature and the largest hidden activation
//!   ([`ActivationRanges`]);
//! - [`quantize`] turns the model and those ranges into a [`QuantizedModel`]: perception scale
//!   `s_i = range_i / 127`, first-layer rows `W1[j][i] · s_i` quantized with
//!   `w1_scale[j] = max_i |W1[j][i] · s_i| / 127`, hidden scale `range_h / 255`, second-layer rows
//!   with `max_j |W2[k][j]| / 127` times the hidden scale. Rounding is to nearest; biases stay
//!   `f32`, with *bias correction*: rounding a weight row shifts its output on average by
//!   `(W_q - W) · E[input]`, so the quantizer subtracts that shift (with the calibration means)
//!   from the bias (as in data-free quantization, Nagel et al. 2019). It costs nothing at run time
//!   and removed about a sixth of the f32-vs-int8 gap of the kit's models on twin data.
//!
//! A feature that never moved during calibration (range 0, or at most [`MIN_ACTIVATION_RANGE`]:
//! its inverse scale would not fit an `f32`) gets the range 1, so it still quantizes sensibly if
//! it moves later; an all-zero weight row gets the dequantization factor 0. A scale that does
//! not fit an `f32` (weights times ranges past `f32::MAX`) is [`QuantizeError::ScaleOutOfRange`],
//! never an infinite factor in the exported model.

use ncasense_agent::{
    gather_block, step_board, QuantRuleError, QuantizedRule, QuantizedWeights, RuleError, UpdateRule, BLOCK_CELLS,
};
use rand::Rng;

use super::{NcaConfig, NcaModel};

/// Why a model could not be calibrated or quantized.
#[derive(Debug, thiserror::Error)]
pub enum QuantizeError {
    /// The model's weights do not fit its configuration.
    #[error("model does not form a valid update rule: {0}")]
    Rule(RuleError),
    /// The quantized numbers do not form a valid int8 rule.
    #[error("quantized model is not a valid int8 rule: {0}")]
    QuantRule(QuantRuleError),
    /// A calibration reading vector has the wrong length for the board.
    #[error("calibration sample {index} has {found} readings; a {rows}x{cols} board with {sensor} sensor channel(s) needs {expected}")]
    ReadingCount {
        /// Index of the sample among the calibration readings.
        index: usize,
        /// Board rows.
        rows: usize,
        /// Board columns.
        cols: usize,
        /// Sensor channels per cell.
        sensor: usize,
        /// Readings expected (`rows * cols * sensor`).
        expected: usize,
        /// Readings given.
        found: usize,
    },
    /// No calibration data at all.
    #[error("no calibration readings were given; quantization needs at least one sample")]
    NoCalibration,
    /// The ranges were recorded for a different layout or hidden width.
    #[error("activation ranges have {found_features} features and were taken from {found_blocks} blocks; the model needs {expected_features} features (and one sum per feature and hidden unit) from at least 1 block")]
    RangeShape {
        /// Perception width of the model.
        expected_features: usize,
        /// Features in the ranges.
        found_features: usize,
        /// Blocks observed.
        found_blocks: usize,
    },
    /// A scale computed from the weights and ranges does not fit an `f32` (the weights or the
    /// activations are too large for int8 with `f32` scales).
    #[error("int8 scale {tensor}[{index}] would be {value:e}; accepted: a finite f32 (|v| <= {max:e}) — the model's weights or activation ranges are too large to quantize", max = f32::MAX)]
    ScaleOutOfRange {
        /// Which scale (`input_inv_scale`, `w1_scale`, `hidden_inv_scale`, `w2_scale`).
        tensor: &'static str,
        /// Index of the entry.
        index: usize,
        /// Its value, computed in `f64`.
        value: f64,
    },
    /// A weight or recorded range is not finite.
    #[error("{tensor}[{index}] is {value}; every weight and activation range must be finite")]
    NotFinite {
        /// Which tensor or range.
        tensor: &'static str,
        /// Index of the entry.
        index: usize,
        /// Its value.
        value: f32,
    },
}

// The agent crate's errors are `no_std` and do not implement `std::error::Error`, so they are
// carried as values (with their `Display`) rather than as `#[source]`.
impl From<RuleError> for QuantizeError {
    fn from(e: RuleError) -> Self {
        QuantizeError::Rule(e)
    }
}

impl From<QuantRuleError> for QuantizeError {
    fn from(e: QuantRuleError) -> Self {
        QuantizeError::QuantRule(e)
    }
}

/// The activations seen during calibration: their largest magnitudes (for the scales) and
/// their sums (for the bias correction).
#[derive(Clone, Debug, PartialEq)]
pub struct ActivationRanges {
    /// `[perception_width]`: largest `|x_i|` of each perception feature.
    pub features: Vec<f32>,
    /// Largest hidden activation (after the ReLU, so never negative).
    pub hidden: f32,
    /// `[perception_width]`: sum of each perception feature over the observed blocks.
    pub feature_sums: Vec<f64>,
    /// `[hidden_units]`: sum of each hidden unit's activation over the observed blocks.
    pub hidden_sums: Vec<f64>,
    /// Number of neighbourhoods observed.
    pub blocks: usize,
}

impl ActivationRanges {
    /// Empty ranges for a configuration.
    pub fn new(config: &NcaConfig) -> Self {
        let pw = config.layout.perception_width();
        ActivationRanges {
            features: vec![0.0; pw],
            hidden: 0.0,
            feature_sums: vec![0.0; pw],
            hidden_sums: vec![0.0; config.hidden_units],
            blocks: 0,
        }
    }

    /// Record the activations of one neighbourhood `block` (`9 * channels` numbers).
    pub fn observe(&mut self, rule: &UpdateRule<'_>, block: &[f32]) {
        let mut features = vec![0.0f32; rule.layout().perception_width()];
        let mut hidden = vec![0.0f32; rule.weights().hidden_units];
        rule.activations(block, &mut features, &mut hidden);
        for ((range, sum), x) in self.features.iter_mut().zip(&mut self.feature_sums).zip(&features) {
            *range = range.max(x.abs());
            *sum += f64::from(*x);
        }
        for (sum, h) in self.hidden_sums.iter_mut().zip(&hidden) {
            *sum += f64::from(*h);
        }
        self.hidden = hidden.iter().fold(self.hidden, |m, &h| m.max(h));
        self.blocks += 1;
    }

    /// Record every cell's neighbourhood of a `rows x cols` board state (the ones that would
    /// update: the relative variant's cells without contact are skipped).
    pub fn observe_board(&mut self, rule: &UpdateRule<'_>, rows: usize, cols: usize, state: &[f32]) {
        let c = rule.layout().channels();
        let mut block = vec![0.0f32; BLOCK_CELLS * c];
        for row in 0..rows {
            for col in 0..cols {
                let at = (row * cols + col) * c;
                if !rule.is_active(&state[at..at + c]) {
                    continue;
                }
                gather_block(state, rows, cols, c, row, col, &mut block);
                self.observe(rule, &block);
            }
        }
    }
}

/// The initial board state for one reading vector (`rows * cols * sensor` numbers, cells
/// row-major, each cell's sensor channels together), as inference builds it: the agent
/// crate's [`ncasense_agent::initial_board`] at the model's pitch, in a new vector.
///
/// # Panics
/// If `readings` is shorter than `rows * cols * sensor` (see [`calibrate`], which checks it).
pub fn initial_board(config: &NcaConfig, rows: usize, cols: usize, readings: &[f32]) -> Vec<f32> {
    let mut state = vec![0.0f32; rows * cols * config.layout.channels()];
    ncasense_agent::initial_board(&config.layout, config.variant, &config.board(rows, cols), readings, &mut state);
    state
}

/// Check that a reading vector fits the board.
pub(crate) fn check_readings(
    config: &NcaConfig,
    rows: usize,
    cols: usize,
    index: usize,
    readings: &[f32],
) -> Result<(), QuantizeError> {
    let expected = rows * cols * config.layout.sensor;
    if readings.len() != expected {
        return Err(QuantizeError::ReadingCount {
            index,
            rows,
            cols,
            sensor: config.layout.sensor,
            expected,
            found: readings.len(),
        });
    }
    Ok(())
}

/// Run the f32 model on every calibration reading vector as inference does (a step count drawn
/// from the model's range, each cell firing with the model's fire rate) and record the
/// activations of every neighbourhood before every step.
pub fn calibrate<'r, R: Rng + ?Sized>(
    model: &NcaModel,
    rows: usize,
    cols: usize,
    readings: impl IntoIterator<Item = &'r [f32]>,
    rng: &mut R,
) -> Result<ActivationRanges, QuantizeError> {
    let rule = model.rule()?;
    let config = &model.config;
    let mut ranges = ActivationRanges::new(config);
    let mut samples = 0;
    for (index, r) in readings.into_iter().enumerate() {
        check_readings(config, rows, cols, index, r)?;
        let mut state = initial_board(config, rows, cols, r);
        let mut next = state.clone();
        for _ in 0..config.steps.sample(rng) {
            ranges.observe_board(&rule, rows, cols, &state);
            step_board(&rule, rows, cols, &state, |_, _| rng.gen::<f32>() < config.fire_rate, &mut next);
            std::mem::swap(&mut state, &mut next);
        }
        samples += 1;
    }
    if samples == 0 {
        return Err(QuantizeError::NoCalibration);
    }
    Ok(ranges)
}

/// An int8 model: the configuration plus the quantized numbers the agent crate's
/// [`QuantizedRule`] runs on (see [`ncasense_agent::quant`] for their meaning).
#[derive(Clone, Debug, PartialEq)]
pub struct QuantizedModel {
    /// The configuration (unchanged from the f32 model).
    pub config: NcaConfig,
    /// `[perception_width]`: int8 units per perception feature unit.
    pub input_inv_scale: Vec<f32>,
    /// `[hidden_units][perception_width]`.
    pub w1: Vec<i8>,
    /// `[hidden_units]`.
    pub w1_scale: Vec<f32>,
    /// `[hidden_units]`.
    pub b1: Vec<f32>,
    /// uint8 units per hidden activation unit.
    pub hidden_inv_scale: f32,
    /// `[update_width][hidden_units]`.
    pub w2: Vec<i8>,
    /// `[update_width]` (hidden scale folded in).
    pub w2_scale: Vec<f32>,
    /// `[update_width]`.
    pub b2: Vec<f32>,
}

impl QuantizedModel {
    /// Borrow the numbers as the agent crate's int8 rule (checks every length and scale).
    pub fn rule(&self) -> Result<QuantizedRule<'_>, QuantRuleError> {
        QuantizedRule::new(self.config.layout, self.config.neighbourhood, self.config.variant, self.weights())
    }

    /// Borrow the numbers as [`QuantizedWeights`].
    pub fn weights(&self) -> QuantizedWeights<'_> {
        QuantizedWeights {
            hidden_units: self.config.hidden_units,
            input_inv_scale: &self.input_inv_scale,
            w1: &self.w1,
            w1_scale: &self.w1_scale,
            b1: &self.b1,
            hidden_inv_scale: self.hidden_inv_scale,
            w2: &self.w2,
            w2_scale: &self.w2_scale,
            b2: &self.b2,
        }
    }

    /// Bytes the numbers take in flash: one per int8 weight, four per `f32` scale and bias.
    pub fn flash_bytes(&self) -> usize {
        self.w1.len()
            + self.w2.len()
            + 4 * (self.input_inv_scale.len()
                + self.w1_scale.len()
                + self.b1.len()
                + 1
                + self.w2_scale.len()
                + self.b2.len())
    }
}

/// Activation ranges at or below this count as "never moved" (range 1): `127 / range` (and
/// `255 / range` for the hidden layer) would overflow an `f32`.
pub const MIN_ACTIVATION_RANGE: f32 = 1e-30;

/// The range a recorded maximum magnitude is quantized with: itself, or 1 for a value that
/// never moved (see [`MIN_ACTIVATION_RANGE`]).
fn effective_range(recorded: f32) -> f64 {
    if recorded > MIN_ACTIVATION_RANGE {
        f64::from(recorded)
    } else {
        1.0
    }
}

/// `value` as an `f32` scale, refused when it does not fit one.
fn scale_f32(tensor: &'static str, index: usize, value: f64) -> Result<f32, QuantizeError> {
    let v = value as f32;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(QuantizeError::ScaleOutOfRange { tensor, index, value })
    }
}

fn check_finite(tensor: &'static str, values: &[f32]) -> Result<(), QuantizeError> {
    match values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        Some((index, &value)) => Err(QuantizeError::NotFinite { tensor, index, value }),
        None => Ok(()),
    }
}

/// Quantize a row with a given real-unit factor per entry: returns the int8 row and its scale
/// (`max |v| / 127`, or 0 for an all-zero row).
fn quantize_row(values: impl Iterator<Item = f64> + Clone) -> (Vec<i8>, f64) {
    let max = values.clone().fold(0.0f64, |m, v| m.max(v.abs()));
    if max == 0.0 {
        return (values.map(|_| 0).collect(), 0.0);
    }
    let scale = max / 127.0;
    (values.map(|v| (v / scale).round().clamp(-127.0, 127.0) as i8).collect(), scale)
}

/// Quantize a model with calibrated activation ranges (see the [module docs](self)).
pub fn quantize(model: &NcaModel, ranges: &ActivationRanges) -> Result<QuantizedModel, QuantizeError> {
    model.rule()?;
    let config = model.config;
    let pw = config.layout.perception_width();
    let uw = config.layout.update_width();
    let hu = config.hidden_units;
    if ranges.features.len() != pw
        || ranges.feature_sums.len() != pw
        || ranges.hidden_sums.len() != hu
        || ranges.blocks == 0
    {
        return Err(QuantizeError::RangeShape {
            expected_features: pw,
            found_features: ranges.features.len(),
            found_blocks: ranges.blocks,
        });
    }
    for (tensor, values) in [("w1", &model.w1), ("b1", &model.b1), ("w2", &model.w2), ("b2", &model.b2)] {
        check_finite(tensor, values)?;
    }
    check_finite("feature range", &ranges.features)?;
    check_finite("hidden range", std::slice::from_ref(&ranges.hidden))?;
    let sums: Vec<f32> = ranges.feature_sums.iter().chain(&ranges.hidden_sums).map(|&v| v as f32).collect();
    check_finite("activation sums", &sums)?;

    let feature_range: Vec<f64> = ranges.features.iter().map(|&r| effective_range(r)).collect();
    let input_scale: Vec<f64> = feature_range.iter().map(|r| r / 127.0).collect();
    let input_inv_scale = (feature_range.iter().enumerate())
        .map(|(i, r)| scale_f32("input_inv_scale", i, 127.0 / r))
        .collect::<Result<Vec<f32>, _>>()?;

    let mut w1 = Vec::with_capacity(hu * pw);
    let mut w1_scale = Vec::with_capacity(hu);
    for (j, row) in model.w1.chunks(pw).enumerate() {
        let (q, scale) = quantize_row(row.iter().zip(&input_scale).map(|(&w, s)| f64::from(w) * s));
        w1.extend(q);
        w1_scale.push(scale_f32("w1_scale", j, scale)?);
    }

    let hidden_range = effective_range(ranges.hidden);
    let hidden_scale = hidden_range / 255.0;
    let mut w2 = Vec::with_capacity(uw * hu);
    let mut w2_scale = Vec::with_capacity(uw);
    for (k, row) in model.w2.chunks(hu).enumerate() {
        let (q, scale) = quantize_row(row.iter().map(|&w| f64::from(w)));
        w2.extend(q);
        w2_scale.push(scale_f32("w2_scale", k, scale * hidden_scale)?);
    }

    // Bias correction: the rounding of a weight row shifts the layer's output by
    // (W_q - W) · E[input]; the calibration means estimate E[input], so the bias absorbs it.
    let blocks = ranges.blocks as f64;
    let mut b1 = model.b1.clone();
    for (j, b) in b1.iter_mut().enumerate() {
        let shift: f64 = (0..pw)
            .map(|i| {
                let effective = f64::from(w1[j * pw + i]) * f64::from(w1_scale[j]) * (127.0 / feature_range[i]);
                (effective - f64::from(model.w1[j * pw + i])) * ranges.feature_sums[i] / blocks
            })
            .sum();
        *b = (f64::from(*b) - shift) as f32;
    }
    let hidden_inv_scale = scale_f32("hidden_inv_scale", 0, 255.0 / hidden_range)?;
    let mut b2 = model.b2.clone();
    for (k, b) in b2.iter_mut().enumerate() {
        let shift: f64 = (0..hu)
            .map(|j| {
                let effective = f64::from(w2[k * hu + j]) * f64::from(w2_scale[k]) * f64::from(hidden_inv_scale);
                (effective - f64::from(model.w2[k * hu + j])) * ranges.hidden_sums[j] / blocks
            })
            .sum();
        *b = (f64::from(*b) - shift) as f32;
    }
    check_finite("corrected b1", &b1)?;
    check_finite("corrected b2", &b2)?;

    let quantized = QuantizedModel { config, input_inv_scale, w1, w1_scale, b1, hidden_inv_scale, w2, w2_scale, b2 };
    quantized.rule()?;
    Ok(quantized)
}
#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn readings(rng: &mut ChaCha8Rng, n: usize) -> Vec<Vec<f32>> {
        (0..n).map(|_| (0..16).map(|_| rng.gen_range(0.0..3.0)).collect()).collect()
    }

    #[test]
    fn quantized_rule_tracks_the_f32_rule() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let model = NcaModel::random(NcaConfig::paper_absolute(), 0.1, &mut rng);
        let calib = readings(&mut rng, 4);
        let ranges = calibrate(&model, 4, 4, calib.iter().map(|r| r.as_slice()), &mut rng).unwrap();
        assert!(ranges.blocks >= 4 * 16 * 15, "every cell before every step: {}", ranges.blocks);
        assert!(ranges.features.iter().all(|&r| r > 0.0) && ranges.hidden > 0.0);
        let q = quantize(&model, &ranges).unwrap();
        assert!(q.w1.iter().any(|&w| w == 127 || w == -127), "rows use the full int8 range");
        assert_eq!(q.flash_bytes(), 45 * 128 + 12 * 128 + 4 * (45 + 128 + 128 + 1 + 12 + 12));
        let (f, i) = (model.rule().unwrap(), q.rule().unwrap());
        // One firing on calibration-like blocks: the residuals agree to a few per cent of their spread.
        let state = initial_board(&model.config, 4, 4, &calib[0]);
        let mut block = vec![0.0; 9 * 15];
        let (mut df, mut di) = ([0.0f32; 12], [0.0f32; 12]);
        let (mut worst, mut spread) = (0.0f32, 0.0f32);
        for cell in 0..16 {
            gather_block(&state, 4, 4, 15, cell / 4, cell % 4, &mut block);
            f.residual(&block, &mut df);
            i.residual(&block, &mut di);
            for (a, b) in df.iter().zip(&di) {
                worst = worst.max((a - b).abs());
                spread = spread.max(a.abs());
            }
        }
        assert!(worst < 0.03 * spread, "int8 residual off by {worst}, residuals up to {spread}");
    }

    /// Calibrated on one block, the bias correction cancels the weights' rounding on that block:
    /// each layer's integer output (features exactly representable, at ±127 or 0) plus the
    /// corrected bias equals the f32 layer's output, which it does not without the correction.
    #[test]
    fn bias_correction_cancels_the_weight_rounding_on_the_calibration_block() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let config = NcaConfig { hidden_units: 8, ..NcaConfig::paper_absolute() };
        let model = NcaModel::random(config, 0.3, &mut rng);
        let f = model.rule().unwrap();
        let state = initial_board(&config, 4, 4, &readings(&mut rng, 1)[0]);
        let mut block = vec![0.0f32; 9 * 15];
        gather_block(&state, 4, 4, 15, 1, 2, &mut block);
        let mut ranges = ActivationRanges::new(&config);
        ranges.observe(&f, &block);
        let q = quantize(&model, &ranges).unwrap();
        let (mut x, mut h) = (vec![0.0f32; 45], vec![0.0f32; 8]);
        f.activations(&block, &mut x, &mut h);
        let mut q_features = [0i8; 45];
        q.rule().unwrap().activations(&block, &mut q_features, &mut [0u8; 8]);
        let (mut worst_with, mut worst_without) = (0.0f64, 0.0f64);
        for j in 0..8 {
            let exact: f64 = f64::from(model.b1[j])
                + (0..45).map(|i| f64::from(model.w1[j * 45 + i]) * f64::from(x[i])).sum::<f64>();
            let sum: f64 = (0..45).map(|i| f64::from(q.w1[j * 45 + i]) * f64::from(q_features[i])).sum();
            let int = sum * f64::from(q.w1_scale[j]);
            worst_with = worst_with.max((int + f64::from(q.b1[j]) - exact).abs());
            worst_without = worst_without.max((int + f64::from(model.b1[j]) - exact).abs());
        }
        for k in 0..12 {
            let exact: f64 =
                f64::from(model.b2[k]) + (0..8).map(|j| f64::from(model.w2[k * 8 + j]) * f64::from(h[j])).sum::<f64>();
            let deq = |j: usize| f64::from(q.w2[k * 8 + j]) * f64::from(q.w2_scale[k]) * f64::from(q.hidden_inv_scale);
            let int: f64 = (0..8).map(|j| deq(j) * f64::from(h[j])).sum();
            worst_with = worst_with.max((int + f64::from(q.b2[k]) - exact).abs());
            worst_without = worst_without.max((int + f64::from(model.b2[k]) - exact).abs());
        }
        assert!(worst_with < 1e-4, "corrected: off by {worst_with}");
        assert!(worst_without > 100.0 * worst_with.max(1e-6), "uncorrected: off by {worst_without}");
    }

    #[test]
    fn bad_inputs_are_refused() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let model = NcaModel::random(NcaConfig::paper_absolute(), 0.1, &mut rng);
        let short = vec![0.0f32; 15];
        let err = calibrate(&model, 4, 4, [short.as_slice()], &mut rng).unwrap_err();
        assert!(err.to_string().contains("calibration sample 0 has 15 readings"), "{err}");
        let none: [&[f32]; 0] = [];
        assert!(matches!(calibrate(&model, 4, 4, none, &mut rng), Err(QuantizeError::NoCalibration)));
        let ranges = ActivationRanges::new(&model.config);
        assert!(matches!(quantize(&model, &ranges), Err(QuantizeError::RangeShape { .. })));
        let mut bad = model.clone();
        bad.w2[3] = f32::NAN;
        let mut ranges = ActivationRanges::new(&model.config);
        ranges.blocks = 1;
        let err = quantize(&bad, &ranges).unwrap_err();
        assert!(err.to_string().starts_with("w2[3] is NaN"), "{err}");
    }

    /// Hostile models: every scale is a finite `f32` or the model is refused with the scale
    /// named; nothing panics and no infinite factor reaches the int8 rule.
    #[test]
    fn hostile_weights_quantize_or_are_refused_by_name() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let calib = readings(&mut rng, 2);
        let base = NcaModel::random(NcaConfig::paper_absolute(), 0.1, &mut rng);
        let with = |f: &dyn Fn(&mut NcaModel)| {
            let mut m = base.clone();
            f(&mut m);
            m
        };
        let calibrated = |m: &NcaModel, rng: &mut ChaCha8Rng| {
            calibrate(m, 4, 4, calib.iter().map(|r| r.as_slice()), rng).and_then(|r| quantize(m, &r))
        };
        // All-zero weights and biases: every hidden activation is 0, every row all zeros.
        let zero = with(&|m| [&mut m.w1, &mut m.b1, &mut m.w2, &mut m.b2].into_iter().for_each(|t| t.fill(0.0)));
        let q = calibrated(&zero, &mut rng).unwrap();
        assert!(q.w1_scale.iter().chain(&q.w2_scale).all(|&s| s == 0.0) && q.hidden_inv_scale == 255.0);
        // Denormal weights: hidden activations of about 1e-41 (255 / range overflowed f32 and the
        // bias correction was NaN); such a range counts as never moved.
        let tiny = with(&|m| [&mut m.w1, &mut m.b1, &mut m.w2].into_iter().for_each(|t| t.fill(1e-45)));
        let q = calibrated(&tiny, &mut rng).unwrap();
        assert!(q.rule().is_ok() && q.hidden_inv_scale == 255.0, "{}", q.hidden_inv_scale);
        // Huge first-layer weights: the hidden range overflows during calibration.
        let huge = with(&|m| m.w1.iter_mut().enumerate().for_each(|(i, w)| *w = if i % 2 == 0 { 3e38 } else { -3e38 }));
        let err = calibrated(&huge, &mut rng).unwrap_err();
        assert!(matches!(err, QuantizeError::NotFinite { .. }), "{err}");
        // Finite ranges whose product with the weights does not fit an f32 scale.
        let mut ranges = ActivationRanges::new(&base.config);
        ranges.blocks = 1;
        ranges.features.fill(3e38);
        let big = with(&|m| m.w1.fill(3e38));
        let err = quantize(&big, &ranges).unwrap_err();
        assert!(matches!(err, QuantizeError::ScaleOutOfRange { tensor: "w1_scale", index: 0, .. }), "{err}");
        assert!(err.to_string().contains("w1_scale[0] would be"), "{err}");
        ranges.features.fill(1.0);
        ranges.hidden = 3e38;
        let err = quantize(&with(&|m| m.w2.fill(3e38)), &ranges).unwrap_err();
        assert!(matches!(err, QuantizeError::ScaleOutOfRange { tensor: "w2_scale", .. }), "{err}");
        // Ranges below the smallest quantizable one count as never moved.
        ranges.hidden = 1e-40;
        ranges.features.fill(1e-40);
        let q = quantize(&base, &ranges).unwrap();
        assert!(q.input_inv_scale.iter().all(|&s| s == 127.0) && q.hidden_inv_scale == 255.0);
        // Calibration readings of zero (a board with nothing on it) quantize.
        let still = [vec![0.0f32; 16]];
        let r = calibrate(&base, 4, 4, still.iter().map(|r| r.as_slice()), &mut rng).unwrap();
        assert!(quantize(&base, &r).unwrap().rule().is_ok());
        // Readings too large for f32 activations are refused, never quantized with NaN ranges.
        let flood = [vec![3.4e38f32; 16]];
        let err = calibrate(&base, 4, 4, flood.iter().map(|r| r.as_slice()), &mut rng)
            .and_then(|r| quantize(&base, &r))
            .unwrap_err();
        assert!(matches!(err, QuantizeError::NotFinite { .. }), "{err}");
    }

    #[test]
    fn fresh_model_with_zero_last_layer_quantizes() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let model = NcaModel::new(NcaConfig::paper_relative(), &mut rng);
        let calib = [vec![1.0f32; 64]];
        let ranges = calibrate(&model, 8, 8, calib.iter().map(|r| r.as_slice()), &mut rng).unwrap();
        let q = quantize(&model, &ranges).unwrap();
        assert!(q.w2.iter().all(|&w| w == 0) && q.w2_scale.iter().all(|&s| s == 0.0));
        let mut out = [0.0f32; 13];
        let block = vec![1.0f32; 9 * 13];
        q.rule().unwrap().step(&block, &mut out);
        for k in 0..12 {
            let target = model.config.layout.update_target(k);
            assert_eq!(out[target], 1.0 + model.b2[k], "only the bias moves channel {target}");
        }
    }
}

//! The int8 update rule: the same agent as [`UpdateRule`](crate::UpdateRule) with both MLP
//! layers quantized, for micro-controllers where flash is small and integer multiply-adds are
//! cheap (a Cortex-M7's `SMLAD` does two 16-bit multiply-adds per cycle).
//!
//! # The scheme (post-training, symmetric, per output channel)
//!
//! The state stays `f32` (15 numbers per agent) and so does the perception (a few hundred
//! multiply-adds); only the two dense layers, which are 95 % of the work and all of the
//! weights, run in integers:
//!
//! 1. **Perception features → int8, one static scale per feature.** The 45 features mix units
//!    (estimate and position in mm, the reading in grams or raw codes, hidden channels of order
//!    one), so one scale for the whole vector would round the small ones to zero. Each feature
//!    `i` gets its own scale `s_i` (its largest magnitude over calibration data / 127), and
//!    `q_i = round(x_i / s_i)` clamped to ±127. A per-feature scale cannot be pulled out of the
//!    dot product, so the quantizer folds it into the weights instead: it quantizes
//!    `W1[j][i] · s_i`, which makes the row scale below map the integer sum straight back to
//!    real units. Static (calibrated) rather than dynamic because a per-call scale would have
//!    to be per tensor, and would need 45 extra divisions per call.
//! 2. **Layer 1: int8 weights, one scale per hidden unit, i32 accumulation.**
//!    `h_j = relu(w1_scale[j] · Σ_i w1[j][i] q_i + b1[j])`; biases stay `f32`.
//! 3. **Hidden activations → uint8, one static scale for the layer.** After the ReLU they are
//!    never negative, so 0..=255 gives one more bit than int8 at no cost:
//!    `p_j = round(h_j · hidden_inv_scale)` clamped to 0..=255. The scale comes from the
//!    calibration data's largest activation (static, like TFLite's full-integer models: no
//!    per-call search for the maximum, and the output scale can be pre-multiplied).
//! 4. **Layer 2: int8 weights, one scale per output, i32 accumulation.**
//!    `delta_k = w2_scale[k] · Σ_j w2[k][j] p_j + b2[k]`, where the quantizer has folded the
//!    hidden scale into `w2_scale`. The residual is added to the `f32` state as in the f32 rule.
//!
//! The sums cannot overflow: at most `256 · 127 · 255 < 2^23`, which also converts to `f32`
//! exactly. Rounding is half away from zero after clamping (NaN goes to the lower bound), so
//! the generated C reference computes bit-identical results when compiled without FMA
//! contraction.

use crate::layout::StateLayout;
use crate::perception::perceive;
use crate::rule::{check_lengths, Rule, RuleError, RuleWeights};
use crate::{FILTERS_PER_CHANNEL, MAX_CHANNELS, MAX_HIDDEN_UNITS};

/// Largest magnitude of a symmetric int8 value (weights and perception features).
pub const INT8_LIMIT: f32 = 127.0;
/// Largest uint8 value (the hidden activations, which are never negative).
pub const UINT8_LIMIT: f32 = 255.0;

/// The quantized numbers of the MLP, borrowed so they can live in flash as a `static`.
///
/// Weight matrices are row-major `[out][in]` as in [`MlpWeights`](crate::MlpWeights). See the
/// [module documentation](self) for the arithmetic.
#[derive(Clone, Copy, Debug)]
pub struct QuantizedWeights<'a> {
    /// Width of the hidden layer.
    pub hidden_units: usize,
    /// `[perception_width]`: `1 / s_i`, the factor that takes perception feature `i` to int8
    /// units (`q_i = round(x_i · input_inv_scale[i])`).
    pub input_inv_scale: &'a [f32],
    /// `[hidden_units][perception_width]`: int8 first layer, with the feature scales folded in.
    pub w1: &'a [i8],
    /// `[hidden_units]`: dequantization factor of each hidden unit's integer sum.
    pub w1_scale: &'a [f32],
    /// `[hidden_units]`: first layer bias, in real units.
    pub b1: &'a [f32],
    /// The factor that takes a hidden activation to uint8 units (`1 / hidden scale`).
    pub hidden_inv_scale: f32,
    /// `[update_width][hidden_units]`: int8 second layer.
    pub w2: &'a [i8],
    /// `[update_width]`: dequantization factor of each output's integer sum (the row scale times
    /// the hidden activation scale).
    pub w2_scale: &'a [f32],
    /// `[update_width]`: second layer bias, in real units.
    pub b2: &'a [f32],
}

/// Why a [`QuantizedRule`] could not be built.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum QuantRuleError {
    /// The layout, hidden width or a tensor length is wrong (as for the f32 rule).
    Rule(RuleError),
    /// A scale is not a finite number in its accepted range (inverse scales `> 0`, dequantization
    /// factors `>= 0`).
    Scale {
        /// Which tensor (`input_inv_scale`, `w1_scale`, `hidden_inv_scale`, `w2_scale`).
        tensor: &'static str,
        /// Index of the offending entry.
        index: usize,
        /// Its value.
        value: f32,
    },
}

impl core::fmt::Display for QuantRuleError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            QuantRuleError::Rule(e) => e.fmt(f),
            QuantRuleError::Scale { tensor, index, value } => {
                let range = if tensor.ends_with("inv_scale") { "finite and > 0" } else { "finite and >= 0" };
                write!(f, "quantization scale {tensor}[{index}] is {value}; accepted: {range}")
            }
        }
    }
}

impl From<RuleError> for QuantRuleError {
    fn from(e: RuleError) -> Self {
        QuantRuleError::Rule(e)
    }
}

/// Clamp `v` to `lo..=hi` (NaN becomes `lo`) and round half away from zero.
///
/// Written with comparisons and a truncating cast only, so that C code doing the same
/// operations gets the same integer.
#[inline]
pub fn round_clamped(v: f32, lo: f32, hi: f32) -> i32 {
    let v = if v >= lo {
        if v > hi {
            hi
        } else {
            v
        }
    } else {
        lo
    };
    if v >= 0.0 {
        (v + 0.5) as i32
    } else {
        (v - 0.5) as i32
    }
}

/// One agent's int8 update rule: layout, neighbourhood, variant and quantized weights.
pub type QuantizedRule<'a> = Rule<QuantizedWeights<'a>>;

impl RuleWeights for QuantizedWeights<'_> {
    type Error = QuantRuleError;
    fn hidden_units(&self) -> usize {
        self.hidden_units
    }
    /// Every tensor length, and every scale: inverse scales must be > 0, factors >= 0.
    fn check(&self, layout: StateLayout) -> Result<(), QuantRuleError> {
        let (hu, pw, uw) = (self.hidden_units, layout.perception_width(), layout.update_width());
        check_lengths(&[
            ("input_inv_scale", pw, self.input_inv_scale.len()),
            ("w1", hu * pw, self.w1.len()),
            ("w1_scale", hu, self.w1_scale.len()),
            ("b1", hu, self.b1.len()),
            ("w2", uw * hu, self.w2.len()),
            ("w2_scale", uw, self.w2_scale.len()),
            ("b2", uw, self.b2.len()),
        ])?;
        // (tensor, values, whether 0 is allowed).
        let checks: [(&'static str, &[f32], bool); 4] = [
            ("input_inv_scale", self.input_inv_scale, false),
            ("w1_scale", self.w1_scale, true),
            ("hidden_inv_scale", core::slice::from_ref(&self.hidden_inv_scale), false),
            ("w2_scale", self.w2_scale, true),
        ];
        for (tensor, values, zero_ok) in checks {
            let ok = |v: f32| v.is_finite() && (v > 0.0 || (zero_ok && v == 0.0));
            if let Some((index, &value)) = values.iter().enumerate().find(|(_, &v)| !ok(v)) {
                return Err(QuantRuleError::Scale { tensor, index, value });
            }
        }
        Ok(())
    }
    /// The int8 MLP's residual: integer sums of both layers, dequantized per output.
    fn residual(rule: &Rule<Self>, block: &[f32], delta: &mut [f32]) {
        let uw = rule.layout().update_width();
        let w = rule.weights();
        let hu = w.hidden_units;
        let mut features = [0i8; FILTERS_PER_CHANNEL * MAX_CHANNELS];
        let mut hidden = [0u8; MAX_HIDDEN_UNITS];
        rule.activations(block, &mut features, &mut hidden);
        let hidden = &hidden[..hu];
        for (k, d) in delta[..uw].iter_mut().enumerate() {
            let row = &w.w2[k * hu..(k + 1) * hu];
            let mut acc: i32 = 0;
            for (&wt, &p) in row.iter().zip(hidden) {
                acc += wt as i32 * p as i32;
            }
            *d = acc as f32 * w.w2_scale[k] + w.b2[k];
        }
    }
}

impl QuantizedRule<'_> {
    /// The integer activations for a neighbourhood `block`: the int8 perception vector to
    /// `features[..perception_width]` and the uint8 hidden activations to
    /// `hidden[..hidden_units]`.
    ///
    /// # Panics
    /// If `block`, `features` or `hidden` is too short.
    pub fn activations(&self, block: &[f32], features: &mut [i8], hidden: &mut [u8]) {
        let c = self.layout().channels();
        let pw = self.layout().perception_width();
        let w = self.weights();
        let hu = w.hidden_units;
        let mut real = [0.0f32; FILTERS_PER_CHANNEL * MAX_CHANNELS];
        perceive(self.kernels(), c, block, &mut real);
        let features = &mut features[..pw];
        for ((q, &x), &inv) in features.iter_mut().zip(&real[..pw]).zip(w.input_inv_scale) {
            *q = round_clamped(x * inv, -INT8_LIMIT, INT8_LIMIT) as i8;
        }
        for (j, p) in hidden[..hu].iter_mut().enumerate() {
            let row = &w.w1[j * pw..(j + 1) * pw];
            let mut acc: i32 = 0;
            for (&wt, &q) in row.iter().zip(features.iter()) {
                acc += wt as i32 * q as i32;
            }
            let h = acc as f32 * w.w1_scale[j] + w.b1[j];
            let h = if h > 0.0 { h } else { 0.0 };
            *p = round_clamped(h * w.hidden_inv_scale, 0.0, UINT8_LIMIT) as u8;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Neighbourhood, Variant};

    #[test]
    fn rounding_is_half_away_from_zero_and_saturates() {
        assert_eq!(round_clamped(0.5, -127.0, 127.0), 1);
        assert_eq!(round_clamped(-0.5, -127.0, 127.0), -1);
        assert_eq!(round_clamped(0.49, -127.0, 127.0), 0);
        assert_eq!(round_clamped(-2.51, -127.0, 127.0), -3);
        assert_eq!(round_clamped(1e9, -127.0, 127.0), 127);
        assert_eq!(round_clamped(-1e9, -127.0, 127.0), -127);
        assert_eq!(round_clamped(f32::NAN, -127.0, 127.0), -127);
        assert_eq!(round_clamped(-3.0, 0.0, 255.0), 0);
        assert_eq!(round_clamped(254.6, 0.0, 255.0), 255);
    }

    /// The weights of the hand tests' rule (1 estimate, 1 sensor channel, 6 features, 1 hidden
    /// unit) with input scales `inv` and first layer `w1`.
    fn one_hidden_unit<'a>(inv: &'a [f32], w1: &'a [i8]) -> QuantizedWeights<'a> {
        QuantizedWeights {
            hidden_units: 1,
            input_inv_scale: inv,
            w1,
            w1_scale: &[0.01],
            b1: &[0.0],
            hidden_inv_scale: 10.0,
            w2: &[20],
            w2_scale: &[0.01],
            b2: &[0.5],
        }
    }

    /// 1 estimate, 1 sensor channel, 1 hidden unit reading Sobel-x of the sensor (as in the f32
    /// rule's hand test), with scales chosen so the integer path is exact.
    #[test]
    fn hand_computed_integer_rule() {
        let layout = StateLayout { estimate: 1, constants: 0, sensor: 1, hidden: 0 };
        let mut w1 = [0i8; 6];
        w1[3 + 1] = 100; // sensor sobel-x
        let weights = one_hidden_unit(&[1.0; 6], &w1);
        let rule = QuantizedRule::new(layout, Neighbourhood::Chebyshev, Variant::Absolute, weights).unwrap();
        // sensor 8 in the right-hand middle cell: sobel-x = 2 -> q = 2 -> acc 200 -> h = 2
        // -> p = 20 -> acc2 = 400 -> delta = 4 + 0.5.
        let mut block = [0.0f32; 18];
        block[(3 + 2) * 2 + 1] = 8.0;
        block[4 * 2] = 1.0;
        let mut out = [0.0f32; 2];
        rule.step(&block, &mut out);
        assert_eq!(out, [5.5, 0.0]);
        let mut q = [0i8; 6];
        let mut p = [0u8; 1];
        rule.activations(&block, &mut q, &mut p);
        assert_eq!((q, p), ([1, 0, 0, 0, 2, 0], [20])); // the centre estimate 1.0 is feature 0
                                                        // The ReLU cuts a negative pre-activation; the relative variant skips cells without contact.
        block[(3 + 2) * 2 + 1] = -8.0;
        rule.step(&block, &mut out);
        assert_eq!(out, [1.5, 0.0]);
        let rel = QuantizedRule::new(layout, Neighbourhood::Chebyshev, Variant::Relative, weights).unwrap();
        rel.step(&block, &mut out);
        assert_eq!(out, [1.0, 0.0]);
    }

    #[test]
    fn bad_scales_and_lengths_are_named() {
        let layout = StateLayout { estimate: 1, constants: 0, sensor: 1, hidden: 0 };
        let inv = [1.0f32, 1.0, 0.0, 1.0, 1.0, 1.0];
        let mut weights = one_hidden_unit(&inv, &[0; 6]);
        let err = QuantizedRule::new(layout, Neighbourhood::Chebyshev, Variant::Absolute, weights).unwrap_err();
        assert_eq!(err, QuantRuleError::Scale { tensor: "input_inv_scale", index: 2, value: 0.0 });
        weights.w1 = &[0; 5];
        let err = QuantizedRule::new(layout, Neighbourhood::Chebyshev, Variant::Absolute, weights).unwrap_err();
        assert_eq!(err, QuantRuleError::Rule(RuleError::WeightLength { tensor: "w1", expected: 6, found: 5 }));
    }
}

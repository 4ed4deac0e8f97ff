//! The learned update: a 1x1 MLP (perception → `hidden_units` with ReLU → residuals) whose
//! outputs are added to the estimate and hidden channels. Constants and sensor channels are
//! never changed.

use crate::layout::{LayoutError, StateLayout, Variant};
use crate::perception::{perceive, Neighbourhood, PerceptionKernels};
use crate::{FILTERS_PER_CHANNEL, MAX_CHANNELS, MAX_HIDDEN_UNITS};

/// The trained numbers of the MLP, borrowed so they can live in flash as a `static`.
///
/// Row-major, as PyTorch stores `Conv2d(in, out, 1)` weights `[out, in, 1, 1]`:
/// `w1[j * perception_width + i]` maps perception feature `i` to hidden unit `j`;
/// `w2[k * hidden_units + j]` maps hidden unit `j` to residual output `k`.
#[derive(Clone, Copy, Debug)]
pub struct MlpWeights<'a> {
    /// Width of the hidden layer (128 in the paper).
    pub hidden_units: usize,
    /// First layer weights, `[hidden_units][perception_width]`.
    pub w1: &'a [f32],
    /// First layer bias, `[hidden_units]`.
    pub b1: &'a [f32],
    /// Second layer weights, `[update_width][hidden_units]`.
    pub w2: &'a [f32],
    /// Second layer bias, `[update_width]`.
    pub b2: &'a [f32],
}

/// Why an [`UpdateRule`] could not be built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RuleError {
    /// The state layout itself is unusable.
    Layout(LayoutError),
    /// The hidden width is zero or larger than [`MAX_HIDDEN_UNITS`].
    HiddenUnits {
        /// The width asked for.
        hidden_units: usize,
        /// The largest supported width.
        max: usize,
    },
    /// A weight slice has the wrong length.
    WeightLength {
        /// Which tensor (`w1`, `b1`, `w2`, `b2`).
        tensor: &'static str,
        /// The length the layout implies.
        expected: usize,
        /// The length given.
        found: usize,
    },
}

impl core::fmt::Display for RuleError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            RuleError::Layout(e) => e.fmt(f),
            RuleError::HiddenUnits { hidden_units, max } => {
                write!(f, "MLP hidden width {hidden_units}; accepted range is 1..={max}")
            }
            RuleError::WeightLength { tensor, expected, found } => {
                write!(f, "weight tensor {tensor} has {found} numbers, expected {expected}")
            }
        }
    }
}

impl From<LayoutError> for RuleError {
    fn from(e: LayoutError) -> Self {
        RuleError::Layout(e)
    }
}

/// The numbers of one kind of MLP a [`Rule`] runs: the f32 [`MlpWeights`] or the int8
/// [`QuantizedWeights`](crate::QuantizedWeights). A rule's layout, neighbourhood, activity rule,
/// firing and multiply-add count are the same for both; only the checks of the weights and the
/// residual's arithmetic differ.
pub trait RuleWeights: Sized {
    /// Why the weights do not fit a layout.
    type Error: From<RuleError>;
    /// Width of the hidden layer.
    fn hidden_units(&self) -> usize;
    /// Check every tensor's length (and, where there are any, its scales) against `layout`;
    /// the hidden-unit count is checked before this is called.
    fn check(&self, layout: StateLayout) -> Result<(), Self::Error>;
    /// The MLP's residual outputs of `rule` for a neighbourhood `block` (see [`perceive`] for
    /// its layout), written to `delta[..update_width]`. Does not apply the activity rule.
    fn residual(rule: &Rule<Self>, block: &[f32], delta: &mut [f32]);
}

/// One agent's complete update rule: layout, neighbourhood, variant and MLP weights `W`
/// ([`UpdateRule`] for f32, [`QuantizedRule`](crate::QuantizedRule) for int8).
#[derive(Clone, Copy, Debug)]
pub struct Rule<W> {
    layout: StateLayout,
    neighbourhood: Neighbourhood,
    variant: Variant,
    kernels: PerceptionKernels,
    weights: W,
}

/// The f32 update rule, as trained.
pub type UpdateRule<'a> = Rule<MlpWeights<'a>>;

impl<W: RuleWeights> Rule<W> {
    /// Build a rule, checking the layout, the hidden-unit count and the weights.
    pub fn new(
        layout: StateLayout,
        neighbourhood: Neighbourhood,
        variant: Variant,
        weights: W,
    ) -> Result<Self, W::Error> {
        layout.check().map_err(RuleError::from)?;
        let hu = weights.hidden_units();
        if hu == 0 || hu > MAX_HIDDEN_UNITS {
            return Err(RuleError::HiddenUnits { hidden_units: hu, max: MAX_HIDDEN_UNITS }.into());
        }
        weights.check(layout)?;
        Ok(Rule { layout, neighbourhood, variant, kernels: neighbourhood.kernels(), weights })
    }

    /// The state layout.
    pub fn layout(&self) -> StateLayout {
        self.layout
    }
    /// The neighbourhood.
    pub fn neighbourhood(&self) -> Neighbourhood {
        self.neighbourhood
    }
    /// The variant.
    pub fn variant(&self) -> Variant {
        self.variant
    }
    /// The MLP weights.
    pub fn weights(&self) -> &W {
        &self.weights
    }
    /// The masked perception filters.
    pub fn kernels(&self) -> &PerceptionKernels {
        &self.kernels
    }

    /// Whether a cell with this state updates at all when it fires: always for the absolute
    /// variant; only at contact (first sensor channel `> 0`) for the relative one.
    pub fn is_active(&self, state: &[f32]) -> bool {
        crate::readout::is_active(&self.layout, self.variant, state)
    }

    /// The MLP's residual outputs for a neighbourhood `block` (see [`perceive`] for its
    /// layout), written to `delta[..update_width]`. Does not apply the activity rule.
    pub fn residual(&self, block: &[f32], delta: &mut [f32]) {
        W::residual(self, block, delta)
    }

    /// One firing of the agent: `out` becomes the centre state of `block` plus the residual
    /// on the estimate and hidden channels (or the unchanged centre state when the relative
    /// variant's cell is not in contact). `out` must be `channels` long.
    pub fn step(&self, block: &[f32], out: &mut [f32]) {
        crate::firing::fire(&self.layout, self.variant, block, out, |block, delta| self.residual(block, delta));
    }

    /// Number of multiply-adds of one firing (perception plus both layers; for int8, the f32
    /// perception and the two integer layers).
    pub fn multiply_adds(&self) -> usize {
        crate::MultiplyAdds::of(&self.layout, self.neighbourhood, self.weights.hidden_units()).total()
    }
}

/// Check each `(tensor, expected, found)` length.
pub(crate) fn check_lengths(lengths: &[(&'static str, usize, usize)]) -> Result<(), RuleError> {
    match lengths.iter().find(|(_, expected, found)| expected != found) {
        Some(&(tensor, expected, found)) => Err(RuleError::WeightLength { tensor, expected, found }),
        None => Ok(()),
    }
}

impl RuleWeights for MlpWeights<'_> {
    type Error = RuleError;
    fn hidden_units(&self) -> usize {
        self.hidden_units
    }
    fn check(&self, layout: StateLayout) -> Result<(), RuleError> {
        let (hu, pw, uw) = (self.hidden_units, layout.perception_width(), layout.update_width());
        check_lengths(&[
            ("w1", hu * pw, self.w1.len()),
            ("b1", hu, self.b1.len()),
            ("w2", uw * hu, self.w2.len()),
            ("b2", uw, self.b2.len()),
        ])
    }
    fn residual(rule: &Rule<Self>, block: &[f32], delta: &mut [f32]) {
        let uw = rule.layout.update_width();
        let hu = rule.weights.hidden_units;
        let mut features = [0.0f32; FILTERS_PER_CHANNEL * MAX_CHANNELS];
        let mut hidden = [0.0f32; MAX_HIDDEN_UNITS];
        rule.activations(block, &mut features, &mut hidden);
        let hidden = &hidden[..hu];
        for (k, d) in delta[..uw].iter_mut().enumerate() {
            let row = &rule.weights.w2[k * hu..(k + 1) * hu];
            let mut acc = rule.weights.b2[k];
            for (w, h) in row.iter().zip(hidden) {
                acc += w * h;
            }
            *d = acc;
        }
    }
}

impl UpdateRule<'_> {
    /// The first half of the MLP for a neighbourhood `block`: the perception vector goes to
    /// `features[..perception_width]` and the hidden layer's activations (after the ReLU) to
    /// `hidden[..hidden_units]`. Used by [`Rule::residual`] and by quantizers that need the
    /// activation ranges.
    ///
    /// # Panics
    /// If `block`, `features` or `hidden` is too short.
    pub fn activations(&self, block: &[f32], features: &mut [f32], hidden: &mut [f32]) {
        let c = self.layout.channels();
        let pw = self.layout.perception_width();
        let hu = self.weights.hidden_units;
        perceive(&self.kernels, c, block, features);
        let features = &features[..pw];
        for (j, h) in hidden[..hu].iter_mut().enumerate() {
            let row = &self.weights.w1[j * pw..(j + 1) * pw];
            let mut acc = self.weights.b1[j];
            for (w, x) in row.iter().zip(features) {
                acc += w * x;
            }
            *h = if acc > 0.0 { acc } else { 0.0 };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrong_lengths_are_named() {
        let w = [0.0f32; 10];
        let weights = MlpWeights { hidden_units: 128, w1: &w, b1: &w, w2: &w, b2: &w };
        let err = UpdateRule::new(StateLayout::PAPER_ABSOLUTE, Neighbourhood::Chebyshev, Variant::Absolute, weights)
            .unwrap_err();
        assert_eq!(err, RuleError::WeightLength { tensor: "w1", expected: 128 * 45, found: 10 });
    }

    #[test]
    fn hand_computed_single_unit_rule() {
        // 1 estimate, 0 constants, 1 sensor, 0 hidden; 1 hidden unit that reads the Sobel-x
        // feature of the sensor channel; the residual is twice that unit.
        let layout = StateLayout { estimate: 1, constants: 0, sensor: 1, hidden: 0 };
        let mut w1 = [0.0f32; 6];
        w1[3 + 1] = 1.0; // channel 1 (sensor), filter 1 (sobel-x)
        let weights = MlpWeights { hidden_units: 1, w1: &w1, b1: &[0.0], w2: &[2.0], b2: &[0.5] };
        let rule = UpdateRule::new(layout, Neighbourhood::Chebyshev, Variant::Absolute, weights).unwrap();
        // Sensor 8.0 in the right-hand column's middle: sobel-x = 8 * 2/8 = 2.
        let mut block = [0.0f32; 18];
        block[(3 + 2) * 2 + 1] = 8.0;
        block[4 * 2] = 1.0; // the centre's own estimate
        let mut out = [0.0f32; 2];
        rule.step(&block, &mut out);
        assert_eq!(out, [1.0 + 2.0 * 2.0 + 0.5, 0.0]);
        // Negative pre-activation is cut by the ReLU.
        block[(3 + 2) * 2 + 1] = -8.0;
        rule.step(&block, &mut out);
        assert_eq!(out, [1.5, 0.0]);
        // The relative variant does not update without contact.
        let rel = UpdateRule::new(layout, Neighbourhood::Chebyshev, Variant::Relative, weights).unwrap();
        rel.step(&block, &mut out);
        assert_eq!(out, [1.0, 0.0]);
    }
}

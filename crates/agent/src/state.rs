//! Fixed-size agent states and the [`Agent`]: the form in which one cell runs on a
//! micro-controller, with its state in a plain array and the weights borrowed from flash.
//!
//! The rules ([`UpdateRule`], [`QuantizedRule`]) work on slices so that one
//! code path serves every layout; an agent on a board knows its layout at compile time, so this
//! module wraps a rule with the channel count `C` as a const generic, checked once when the
//! agent is built. After that, [`Agent::update`] takes the 3x3 neighbourhood as arrays and returns
//! the new state with no length checks, no allocation and no panics.

use crate::layout::{StateLayout, Variant};
use crate::quant::QuantizedRule;
use crate::rule::UpdateRule;
use crate::BLOCK_CELLS;

/// Channels of the paper's real-data state (E 2, constants 2, sensor 1, hidden 10).
pub const PAPER_ABSOLUTE_CHANNELS: usize = StateLayout::PAPER_ABSOLUTE.channels();
/// Channels of the paper's scalability state (E 2, sensor 1, hidden 10).
pub const PAPER_RELATIVE_CHANNELS: usize = StateLayout::PAPER_RELATIVE.channels();

/// One agent's state: `C` channels in the [`StateLayout`] order.
pub type AgentState<const C: usize> = [f32; C];

/// A 3x3 neighbourhood of states, row-major over (`dy`, `dx`) in -1..=1: index 4 is the agent
/// itself, 1 the cell above (`dy = -1`), 3 the cell to the left. Absent neighbours are zeros.
pub type StateBlock<const C: usize> = [[f32; C]; BLOCK_CELLS];

/// What every per-cell update rule offers: its layout and one firing on a flat block.
/// Implemented by the f32 [`UpdateRule`] and the int8 [`QuantizedRule`], so board helpers and
/// agents work with either.
pub trait CellRule {
    /// The state layout the rule runs on.
    fn layout(&self) -> StateLayout;
    /// The variant (absolute or relative estimate).
    fn variant(&self) -> Variant;
    /// One firing: `out[..channels]` becomes the updated centre state of `block`
    /// (`9 * channels` numbers, see [`crate::perceive`]).
    fn step(&self, block: &[f32], out: &mut [f32]);
}

impl CellRule for UpdateRule<'_> {
    fn layout(&self) -> StateLayout {
        UpdateRule::layout(self)
    }
    fn variant(&self) -> Variant {
        UpdateRule::variant(self)
    }
    fn step(&self, block: &[f32], out: &mut [f32]) {
        UpdateRule::step(self, block, out)
    }
}

impl CellRule for QuantizedRule<'_> {
    fn layout(&self) -> StateLayout {
        QuantizedRule::layout(self)
    }
    fn variant(&self) -> Variant {
        QuantizedRule::variant(self)
    }
    fn step(&self, block: &[f32], out: &mut [f32]) {
        QuantizedRule::step(self, block, out)
    }
}

/// The array size `C` of an [`Agent`] does not match its rule's layout.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StateSizeError {
    /// Channels of the rule's layout.
    pub layout_channels: usize,
    /// The array size asked for.
    pub array_channels: usize,
}

impl core::fmt::Display for StateSizeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "agent state array has {} channels but the rule's layout has {}",
            self.array_channels, self.layout_channels
        )
    }
}

/// One agent with a fixed-size state: a rule (f32 or int8, weights borrowed) whose layout has
/// exactly `C` channels.
///
/// ```
/// use ncasense_agent::{assemble_block, Agent, MlpWeights, Neighbourhood, StateLayout, UpdateRule, Variant};
/// static W1: [f32; 45] = [0.0; 45];
/// static W2: [f32; 12] = [0.0; 12];
/// static B2: [f32; 12] = [0.5; 12];
/// let weights = MlpWeights { hidden_units: 1, w1: &W1, b1: &[0.0], w2: &W2, b2: &B2 };
/// let rule = UpdateRule::new(StateLayout::PAPER_ABSOLUTE, Neighbourhood::Chebyshev, Variant::Absolute, weights)?;
/// let agent = Agent::<_, 15>::new(rule).unwrap();
/// let own = agent.initial_state([18.75, -18.75], 120.0);
/// let next = agent.update(&assemble_block([None, None, None, None, Some(&own), None, None, None, None]));
/// assert_eq!(next[0], 18.75 + 0.5); // the bias of the residual moves E
/// assert_eq!(next[4], 120.0); // the reading is never changed
/// # Ok::<(), ncasense_agent::RuleError>(())
/// ```
#[derive(Clone, Copy, Debug)]
pub struct Agent<R, const C: usize> {
    rule: R,
}

impl<R: CellRule, const C: usize> Agent<R, C> {
    /// Wrap a rule, checking that its layout has `C` channels.
    pub fn new(rule: R) -> Result<Self, StateSizeError> {
        let layout_channels = rule.layout().channels();
        if layout_channels != C {
            return Err(StateSizeError { layout_channels, array_channels: C });
        }
        Ok(Agent { rule })
    }

    /// The wrapped rule.
    pub fn rule(&self) -> &R {
        &self.rule
    }

    /// The agent's initial state at board `position` with sensor `reading` (in every sensor
    /// channel), as [`crate::initial_state`] writes it for the rule's variant.
    pub fn initial_state(&self, position: [f32; 2], reading: f32) -> AgentState<C> {
        let layout = self.rule.layout();
        let mut out = [0.0; C];
        let readings = [reading; crate::MAX_CHANNELS];
        crate::initial_state(&layout, self.rule.variant(), position, &readings[..layout.sensor], &mut out);
        out
    }

    /// One firing: the agent's updated state from its neighbourhood (`block[4]` is its own).
    pub fn update(&self, block: &StateBlock<C>) -> AgentState<C> {
        let mut out = [0.0; C];
        self.rule.step(block.as_flattened(), &mut out);
        out
    }
}

/// Assemble a neighbourhood from the states an agent knows: `cells[4]` is its own, `None`
/// marks an absent neighbour (off the board, or silent), which the rule sees as zeros.
pub fn assemble_block<const C: usize>(cells: [Option<&AgentState<C>>; BLOCK_CELLS]) -> StateBlock<C> {
    let mut out = [[0.0; C]; BLOCK_CELLS];
    for (dst, src) in out.iter_mut().zip(cells) {
        if let Some(s) = src {
            *dst = *s;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{MlpWeights, Neighbourhood};

    #[test]
    fn agent_checks_the_array_size_and_matches_the_slice_rule() {
        let mut w1 = [0.0f32; 2 * 45];
        for (i, w) in w1.iter_mut().enumerate() {
            *w = ((i * 7 % 13) as f32 - 6.0) / 20.0;
        }
        let w2: [f32; 24] = core::array::from_fn(|i| ((i * 5 % 11) as f32 - 5.0) / 10.0);
        let weights = MlpWeights { hidden_units: 2, w1: &w1, b1: &[0.1, -0.2], w2: &w2, b2: &[0.01; 12] };
        let rule =
            UpdateRule::new(StateLayout::PAPER_ABSOLUTE, Neighbourhood::Manhattan, Variant::Absolute, weights).unwrap();
        assert_eq!(Agent::<_, 13>::new(rule).unwrap_err(), StateSizeError { layout_channels: 15, array_channels: 13 });
        let agent = Agent::<_, PAPER_ABSOLUTE_CHANNELS>::new(rule).unwrap();
        let block: StateBlock<15> =
            core::array::from_fn(|k| core::array::from_fn(|c| (k * 15 + c) as f32 * 0.03 - 2.0));
        let mut expected = [0.0f32; 15];
        rule.step(block.as_flattened(), &mut expected);
        assert_eq!(agent.update(&block), expected);
        let s = agent.initial_state([1.0, 2.0], 7.0);
        assert_eq!(&s[..5], &[1.0, 2.0, 1.0, 2.0, 7.0]);
    }
}

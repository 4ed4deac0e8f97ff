//! # ncasense-agent: one agent's update rule, `no_std`, no allocator
//!
//! This crate is the single definition of what one sensing cell (an *agent*) computes in the
//! Neural Cellular Automaton of the paper: its state layout ([`StateLayout`]), the fixed 3x3
//! perception of its neighbourhood ([`perception`]), the two-layer MLP and the residual update
//! ([`UpdateRule`]). It uses neither `std` nor an allocator, so the same code runs on a
//! micro-controller next to each coil, inside the batched training engine's tests, and in the
//! decentralized swarm runtime. Everything else in ncasense is checked against it.
//!
//! The rule is split the way cellular systems compose it: *perceive* (a fixed depthwise filter
//! bank, identity / Sobel-x / Sobel-y per channel, masked by the [`Neighbourhood`]) and *update*
//! (an MLP that maps the perception vector to residual changes of the estimate and hidden
//! channels). Whether a cell fires on a given step (the asynchrony of the paper) is the caller's
//! choice: an agent on its own clock simply calls [`UpdateRule::step`] when it ticks.
//!
//! On a micro-controller an agent is an [`Agent`]: a fixed-size state array ([`AgentState`]),
//! the 3x3 neighbourhood as arrays ([`StateBlock`]), and the weights borrowed from a `static`
//! (f32 [`MlpWeights`] or int8 [`QuantizedWeights`], see [`quant`] for the quantization).
//!
//! The facts every runner of a board shares are defined here once: the board frame and the
//! initial state ([`board`]: [`cell_position`], [`initial_state`], [`initial_board`]), the
//! readout of an agent's estimate and of the board's ([`readout`]: [`Readout`],
//! [`EstimateOrder`], the activity rule [`is_active`], the agents' spread), the stated uncertainty
//! of a board estimate ([`uncertainty`]: [`UncertaintyCalibration`]), and the work of one cell update
//! ([`MultiplyAdds`]).
#![forbid(unsafe_code)]
#![no_std]
#![deny(missing_docs)]

// clap's `ValueEnum` derive names `std` paths.
#[cfg(feature = "clap")]
extern crate std;

pub mod board;
mod firing;
pub mod geometry;
pub mod layout;
pub mod perception;
pub mod quant;
pub mod readout;
pub mod rule;
pub mod state;
pub mod uncertainty;

pub use board::{
    cell_position, flip_rows, gather_block, initial_board, initial_state, step_board, step_board_with, BoardGeometry,
};
pub use firing::MultiplyAdds;
pub use layout::{LayoutError, StateLayout, Variant};
pub use perception::{perceive, Neighbourhood, PerceptionKernels};
pub use quant::{QuantRuleError, QuantizedRule, QuantizedWeights};
pub use readout::{is_active, is_active_reading, EstimateMean, EstimateOrder, Readout, SpreadEstimate};
pub use rule::{MlpWeights, Rule, RuleError, RuleWeights, UpdateRule};
pub use state::{
    assemble_block, Agent, AgentState, CellRule, StateBlock, StateSizeError, PAPER_ABSOLUTE_CHANNELS,
    PAPER_RELATIVE_CHANNELS,
};
pub use uncertainty::{UncertaintyCalibration, UncertaintyError};

/// The largest number of state channels an agent may have (fixed-size buffers on the stack).
pub const MAX_CHANNELS: usize = 32;
/// The largest hidden width of the MLP (fixed-size buffers on the stack).
pub const MAX_HIDDEN_UNITS: usize = 256;
/// Number of perception filters per channel: identity, Sobel-x, Sobel-y.
pub const FILTERS_PER_CHANNEL: usize = 3;
/// Number of cells in a 3x3 neighbourhood block.
pub const BLOCK_CELLS: usize = 9;

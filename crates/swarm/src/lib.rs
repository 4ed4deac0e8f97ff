//! # ncasense-swarm: truly decentralized NCA runs
//!
//! The paper simulates asynchrony with a random update mask on one computer. Here every
//! cell's agent is an independent node ([`AgentNode`]) that knows only its own reading and what
//! its neighbours last sent: it ticks on its own drifting, jittered timer ([`clock`]), keeps the
//! latest state of each neighbour with its age ([`mailbox`]), applies the update rule of
//! [`ncasense_agent`] once per tick (the very rule, and so the very weights, the trainer
//! produces) and publishes its state in a compact versioned binary message ([`message`]).
//! A neighbour silent for longer than a timeout counts as absent: zeros, as at the board edge.
//!
//! Nodes are plain state machines. They are driven in groups ([`group`]) by a priority queue of
//! timed events, either in real time on OS threads over a [`Transport`] ([`runtime`]: in-process
//! channels, or zenoh with the cargo feature `zenoh`), or in virtual time ([`sim`]) for exact,
//! reproducible experiments on large boards. Faults ([`fault`]) — agents killed, frozen or
//! restarted, messages dropped or delayed — are the same plain data for both drivers.
//! Readings come from a [`SensorFeed`]: schedules of fixed frames ([`schedule`]: reading lines,
//! the board twin's placements), or a live board on a serial port ([`port`], through the
//! frame-stream reader of `ncasense-device`).
#![deny(missing_docs)]

pub mod board_run;
pub mod clock;
pub mod cpu;
pub mod fault;
pub mod fault_options;
pub mod group;
pub mod mailbox;
pub mod message;
pub mod node;
pub mod notation;
pub mod observe;
pub mod port;
pub mod processes;
pub mod runtime;
pub mod schedule;
pub mod sensor;
pub mod settings;
pub mod sim;
pub mod summary;
pub mod transport;
pub mod view;

pub use clock::{ClockError, ClockSpec, NodeClock};
pub use fault::{FaultError, FaultEvent, FaultKind, FaultPlan, LinkFaults, Liveness};
pub use group::{GroupConfig, GroupStats, NodeGroup};
pub use mailbox::{Mailbox, Receipt};
pub use message::{CellId, DecodeError, StateMessage, WIRE_VERSION};
pub use node::{AgentNode, BoardSpec, NodeStats};
pub use observe::{board_estimate, BoardEstimate, LeftFinite, NonFiniteEstimate, Observation};
pub use port::{PortError, PortFeed, PortSettings, PortStatus};
pub use runtime::{RunStats, Swarm};
pub use sensor::{FeedError, Frame, FrameSchedule, LatestFrame, SensorFeed};
pub use sim::{simulate, synchronous_reference, SimConfig, SimReport};
pub use transport::{Transport, TransportError, TransportGroup};
pub use view::BoardView;

use ncasense_model::{NcaConfig, NcaModel};

/// Why a swarm cannot run.
#[derive(Debug, thiserror::Error)]
pub enum SwarmError {
    /// The model's weights do not fit its layout.
    #[error("model: {0}")]
    Rule(ncasense_agent::RuleError),
    /// The board was described with another layout, variant or estimate order than the model's.
    #[error("the board is set up for {board} but the model is {model}")]
    ModelMismatch {
        /// The board's layout and variant.
        board: String,
        /// The model's layout and variant.
        model: String,
    },
    /// The board has no cells or more than 65,535 rows or columns.
    #[error("board of {rows}x{cols} cells; each side must be in 1..=65535")]
    BoardSize {
        /// Rows asked for.
        rows: usize,
        /// Columns asked for.
        cols: usize,
    },
    /// The board has more agents than one run starts (`board_run::MAX_SWARM_AGENTS`).
    #[error("board of {rows}x{cols} cells: {} agents; accepted: rows * cols <= {max} (MAX_SWARM_AGENTS)", *rows as u64 * *cols as u64)]
    TooManyAgents {
        /// Rows asked for.
        rows: usize,
        /// Columns asked for.
        cols: usize,
        /// The most agents accepted.
        max: usize,
    },
    /// A clock setting is out of range.
    #[error(transparent)]
    Clock(#[from] ClockError),
    /// A fault setting is out of range.
    #[error(transparent)]
    Fault(#[from] FaultError),
    /// A sensor feed is malformed.
    #[error(transparent)]
    Feed(#[from] FeedError),
    /// The transport failed.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// A worker thread panicked (a bug, reported rather than propagated).
    #[error("a swarm worker thread panicked")]
    WorkerPanicked,
}

impl From<ncasense_agent::RuleError> for SwarmError {
    fn from(e: ncasense_agent::RuleError) -> Self {
        SwarmError::Rule(e)
    }
}

impl BoardSpec {
    /// The board of `rows x cols` cells for `model` (its layout, variant and pitch), at most
    /// [`board_run::MAX_SWARM_AGENTS`] agents (checked before any per-cell plan is built).
    pub fn for_model(model: &NcaModel, rows: usize, cols: usize) -> Result<Self, SwarmError> {
        if rows == 0 || cols == 0 || rows > u16::MAX as usize || cols > u16::MAX as usize {
            return Err(SwarmError::BoardSize { rows, cols });
        }
        if rows * cols > board_run::MAX_SWARM_AGENTS {
            return Err(SwarmError::TooManyAgents { rows, cols, max: board_run::MAX_SWARM_AGENTS });
        }
        Ok(BoardSpec::for_config(&model.config, rows as u16, cols as u16))
    }

    /// The board of `rows x cols` cells for a model of configuration `config` (its layout,
    /// variant, pitch and estimate order), unchecked: [`BoardSpec::for_model`] also bounds the
    /// number of agents.
    pub fn for_config(config: &NcaConfig, rows: u16, cols: u16) -> Self {
        BoardSpec {
            rows,
            cols,
            pitch: config.pitch,
            layout: config.layout,
            variant: config.variant,
            estimate_order: config.estimate_order,
            uncertainty: config.uncertainty.map(|u| u.calibration()),
        }
    }
}

/// Check that a run's pieces fit together.
pub(crate) fn check_run(
    model: &NcaModel,
    board: &BoardSpec,
    clock: &ClockSpec,
    faults: &FaultPlan,
) -> Result<(), SwarmError> {
    if board.layout != model.config.layout
        || board.variant != model.config.variant
        || board.estimate_order != model.config.estimate_order
    {
        return Err(SwarmError::ModelMismatch {
            board: format!("{:?} {} {}", board.layout, board.variant.name(), board.estimate_order.name()),
            model: format!(
                "{:?} {} {}",
                model.config.layout,
                model.config.variant.name(),
                model.config.estimate_order.name()
            ),
        });
    }
    if board.rows == 0 || board.cols == 0 {
        return Err(SwarmError::BoardSize { rows: board.rows as usize, cols: board.cols as usize });
    }
    clock.check()?;
    faults.check(board)?;
    Ok(())
}

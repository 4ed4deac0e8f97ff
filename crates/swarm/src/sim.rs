//! Virtual-time runs: the same nodes, clocks, mailboxes, wire encoding and faults as the
//! real-time runtime, driven by one event queue on a simulated clock, so a run is exact,
//! reproducible from its seed and as fast as the arithmetic allows (a 1,024-agent board for a
//! simulated minute takes seconds). Messages are encoded and decoded on every publication, as on
//! a real network; delivery is instantaneous unless the fault plan adds delay.
//!
//! [`synchronous_reference`] is the paper's simulation of asynchrony (one board-wide step with a
//! random fire mask, [`ncasense_agent::step_board`]) that a decentralized run is compared with.

use std::time::Duration;

use ncasense_agent::{initial_board, step_board};
use ncasense_model::NcaModel;
use rand::Rng;

use crate::fault::Liveness;
use crate::group::{GroupConfig, GroupStats, NodeGroup};
use crate::message::{CellId, StateMessage};
use crate::observe::Observation;
use crate::sensor::SensorFeed;
use crate::view::BoardView;
use crate::SwarmError;

/// A simulated run.
#[derive(Clone, Debug)]
pub struct SimConfig {
    /// Board, clocks, timeout, faults and seed.
    pub group: GroupConfig,
    /// Simulated length of the run.
    pub duration: Duration,
    /// Interval between observations (zero: only the final one).
    pub report_every: Duration,
}

/// What a simulated run produced.
#[derive(Clone, Debug)]
pub struct SimReport {
    /// Observations at every `report_every` and at the end.
    pub observations: Vec<Observation>,
    /// Counters.
    pub stats: GroupStats,
    /// Every node's final state and liveness, row-major.
    pub nodes: FinalNodes,
}

impl SimReport {
    /// The last observation.
    pub fn last(&self) -> &Observation {
        self.observations.last().expect("a simulation always ends with an observation")
    }
}

/// Run a whole board in virtual time, keeping every observation (see [`simulate_observing`]
/// to hand them on as they are made instead).
pub fn simulate(model: &NcaModel, feed: &dyn SensorFeed, config: &SimConfig) -> Result<SimReport, SwarmError> {
    let mut observations = Vec::new();
    let (stats, nodes) = simulate_observing(model, feed, config, |o| observations.push(o))?;
    Ok(SimReport { observations, stats, nodes })
}

/// Every node's final state and liveness, row-major.
pub type FinalNodes = Vec<(CellId, Vec<f32>, Liveness)>;

/// Run a whole board in virtual time, giving each observation (at every `report_every` and at
/// the end) to `on` as it is made, so a long run holds none of them; returns the counters and
/// the nodes' final states.
pub fn simulate_observing(
    model: &NcaModel,
    feed: &dyn SensorFeed,
    config: &SimConfig,
    mut on: impl FnMut(Observation),
) -> Result<(GroupStats, FinalNodes), SwarmError> {
    let g = &config.group;
    crate::check_run(model, &g.board, &g.clock, &g.faults)?;
    let rule = model.rule()?;
    let cells: Vec<CellId> = g.board.all_cells().collect();
    let mut group = NodeGroup::new(g, &cells, feed, Duration::ZERO);
    let view = BoardView::new(g.board);
    let mut next_report = if config.report_every.is_zero() { config.duration } else { config.report_every };
    let mut out: Vec<Vec<u8>> = Vec::new();
    let mut buf = [0u8; crate::message::MAX_FRAME_BYTES];
    loop {
        let next_event = group.next_event_at().unwrap_or(Duration::MAX);
        if next_report <= next_event || next_event > config.duration {
            let at = next_report.min(config.duration);
            on(view.observe(at, g.timeout, feed.truth(at)));
            if at >= config.duration {
                break;
            }
            next_report = (next_report + config.report_every).min(config.duration);
            continue;
        }
        let t = next_event;
        group.run_due(t, &rule, feed, &mut |m: &StateMessage| {
            let n = m.encode_into(&mut buf);
            out.push(buf[..n].to_vec());
            view.record(m, t);
            true
        });
        for f in out.drain(..) {
            group.on_frame(&f, t);
        }
    }
    let nodes = group.nodes().map(|(c, s, l)| (c, s.to_vec(), l)).collect();
    Ok((group.stats(), nodes))
}

/// The paper's synchronous simulation: from the initial states with the readings of `feed`
/// at time zero, `steps` board-wide steps, each cell firing with probability `fire_rate`
/// (a fresh mask every step). Returns the final states, row-major `[rows][cols][channels]`.
pub fn synchronous_reference<R: Rng + ?Sized>(
    model: &NcaModel,
    board: &crate::node::BoardSpec,
    feed: &dyn SensorFeed,
    steps: usize,
    fire_rate: f64,
    rng: &mut R,
) -> Result<Vec<f32>, SwarmError> {
    let rule = model.rule()?;
    let c = board.layout.channels();
    let (rows, cols) = (board.rows as usize, board.cols as usize);
    let s = board.layout.sensor;
    let mut readings = vec![0.0f32; rows * cols * s];
    for cell in board.all_cells() {
        let at = board.index(cell) * s;
        feed.reading(cell, Duration::ZERO, &mut readings[at..at + s]);
    }
    let mut state = vec![0.0f32; rows * cols * c];
    initial_board(&board.layout, board.variant, &board.geometry(), &readings, &mut state);
    let mut next = state.clone();
    for _ in 0..steps {
        step_board(&rule, rows, cols, &state, |_, _| rng.gen::<f64>() < fire_rate, &mut next);
        std::mem::swap(&mut state, &mut next);
    }
    Ok(state)
}

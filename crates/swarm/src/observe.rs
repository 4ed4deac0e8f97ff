//! What an onlooker sees of a swarm: the agents' mean estimate, how far the agents disagree
//! (spread), how many speak, and the error against a known centre, over time.
//!
//! The estimate is the agent crate's ([`ncasense_agent::Readout`]), as in the engine and
//! inference: absolute variant, the mean of every counted agent's `E`; relative variant, the
//! mean over counted contact agents (first sensor channel `> 0`) of the cell's position in the
//! board frame plus `E`.

use std::time::Duration;

use ncasense_agent::EstimateMean;
use ncasense_device::estimates::HeardEstimates;

use crate::message::CellId;
use crate::node::BoardSpec;

/// The board-level estimate of the agents counted.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoardEstimate {
    /// Mean of the agents' estimates (board frame, the model's units).
    pub mean: [f32; 2],
    /// Root-mean-square distance of the agents' estimates from the mean.
    pub spread: f32,
    /// Agents counted.
    pub agents: usize,
    /// The radius around `mean` that holds the true centre for 90 % of estimates: the board's
    /// calibration ([`BoardSpec::uncertainty`]) of `spread`; `None` when uncalibrated.
    pub radius90: Option<f32>,
}

/// One agent's own estimate of the centre in the board frame
/// ([`Readout::agent_estimate`](ncasense_agent::Readout::agent_estimate)), or `None` when it
/// does not count (a relative-variant agent without contact, [`ncasense_agent::is_active`]).
pub fn agent_estimate(board: &BoardSpec, cell: CellId, state: &[f32]) -> Option<[f32; 2]> {
    let readout = board.readout();
    readout.counts(state).then(|| readout.agent_estimate(board.position(cell), state))
}

/// The estimate of the agents in `states` (each its cell and state); `None` when none counts.
/// Mean and spread are the agent crate's ([`EstimateMean`]), over the agents' reported states;
/// the radius is the board's calibration of that spread.
pub fn board_estimate<'a>(
    board: &BoardSpec,
    states: impl IntoIterator<Item = (CellId, &'a [f32])>,
) -> Option<BoardEstimate> {
    let mut mean = EstimateMean::new();
    states.into_iter().filter_map(|(c, s)| agent_estimate(board, c, s)).for_each(|p| mean.add(p));
    let e = mean.with_spread()?;
    let radius90 = board.uncertainty.map(|u| u.radius(e.spread));
    Some(BoardEstimate { mean: e.mean, spread: e.spread, agents: e.agents, radius90 })
}

/// Euclidean distance between two points.
pub fn distance(a: [f32; 2], b: [f32; 2]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// The first published state an onlooker heard that held NaN or an infinity: which agent, at
/// which of its ticks (the message's sequence number counts the ticks of its life) and when.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LeftFinite {
    /// The agent's cell.
    pub cell: CellId,
    /// The agent's life ([`crate::StateMessage::incarnation`]).
    pub incarnation: u32,
    /// The tick of that life after which its state was no longer finite
    /// ([`crate::StateMessage::sequence`]).
    pub tick: u32,
    /// When the onlooker heard it (since the start of the run).
    pub heard_at: Duration,
    /// The first channel that is not finite.
    pub channel: usize,
}

impl std::fmt::Display for LeftFinite {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "agent {}'s state left the finite range at its tick {} (channel {}, life {}, heard at t = {:.3} s)",
            self.cell,
            self.tick,
            self.channel,
            self.incarnation,
            self.heard_at.as_secs_f64()
        )
    }
}

/// An observation whose numbers are not all finite: a report never prints it (JSON has no NaN
/// or infinity); the run is an error instead.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error("{}", non_finite_message(*.at, .left_finite))]
pub struct NonFiniteEstimate {
    /// Time of the observation since the start of the run.
    pub at: Duration,
    /// The first agent state heard outside the finite range, when the onlooker heard one.
    pub left_finite: Option<LeftFinite>,
}

fn non_finite_message(at: Duration, left: &Option<LeftFinite>) -> String {
    let when = format!("the agents' estimate at t = {:.3} s is not a finite number", at.as_secs_f64());
    match left {
        Some(l) => format!("{when}: {l}"),
        None => format!("{when} (their readings or the model's weights are too large for f32)"),
    }
}

/// One row of a run's report.
#[derive(Clone, Debug, PartialEq)]
pub struct Observation {
    /// Time since the start of the run.
    pub at: Duration,
    /// The estimate of the agents that are alive and have spoken recently (`None`: none).
    pub estimate: Option<BoardEstimate>,
    /// Distance of the mean estimate from the true centre, when the centre is known.
    pub error: Option<f32>,
    /// Agents publishing (alive, not frozen).
    pub publishing: usize,
    /// The first agent state the onlooker heard outside the finite range, if any (it names the
    /// agent and the tick in the error of a non-finite estimate).
    pub left_finite: Option<LeftFinite>,
    /// The true centre, when known.
    pub truth: Option<[f32; 2]>,
    /// Each agent's own estimate, row-major (`None`: not heard within the timeout, or not
    /// counting); empty when the observer did not look at the agents one by one.
    pub agents: Vec<Option<[f32; 2]>>,
}

impl Observation {
    /// Build from an estimate and an optional true centre.
    pub fn new(at: Duration, estimate: Option<BoardEstimate>, truth: Option<[f32; 2]>, publishing: usize) -> Self {
        let error = match (estimate, truth) {
            (Some(e), Some(t)) => Some(distance(e.mean, t)),
            _ => None,
        };
        Observation { at, estimate, error, publishing, left_finite: None, truth, agents: Vec::new() }
    }

    /// The same observation with every agent's own estimate (row-major, see
    /// [`Observation::agents`]).
    pub fn with_agents(self, agents: Vec<Option<[f32; 2]>>) -> Self {
        Observation { agents, ..self }
    }

    /// The observation in mm on the board frame, as the ROS 2 bridge and the dashboard take it
    /// ([`BoardSpec::mm_per_unit`] converts the model's units).
    pub fn heard_estimates(&self, board: &BoardSpec) -> HeardEstimates {
        let k = board.mm_per_unit();
        let mm = |p: [f32; 2]| [p[0] * k, p[1] * k];
        let mut agents: Vec<Option<[f32; 2]>> = self.agents.iter().map(|a| a.map(mm)).collect();
        agents.resize(board.cells(), None);
        HeardEstimates {
            at: self.at,
            rows: board.rows as usize,
            cols: board.cols as usize,
            agents,
            mean: self.estimate.map(|e| mm(e.mean)),
            spread: self.estimate.map(|e| e.spread * k),
            radius90: self.estimate.and_then(|e| e.radius90).map(|r| r * k),
            heard: self.publishing,
            truth: self.truth.map(mm),
        }
    }

    /// The same observation, naming `left_finite` as the first agent state heard outside the
    /// finite range.
    pub fn with_left_finite(self, left_finite: Option<LeftFinite>) -> Self {
        Observation { left_finite, ..self }
    }

    /// Whether every number of the observation is finite; otherwise the error names the time
    /// and, when known, the agent and tick at which a state left the finite range.
    pub fn check_finite(&self) -> Result<(), NonFiniteEstimate> {
        let estimate_finite = self.estimate.is_none_or(|e| {
            e.mean.iter().all(|v| v.is_finite()) && e.spread.is_finite() && e.radius90.is_none_or(f32::is_finite)
        });
        if estimate_finite && self.error.is_none_or(f32::is_finite) {
            Ok(())
        } else {
            Err(NonFiniteEstimate { at: self.at, left_finite: self.left_finite })
        }
    }

    /// One JSON object on one line (`null` where unknown); an observation that is not finite
    /// ([`Observation::check_finite`]) is an error, never a bare `NaN`.
    pub fn to_json_line(&self) -> Result<String, NonFiniteEstimate> {
        self.check_finite()?;
        let num = |v: Option<f32>| v.map_or("null".to_string(), |v| format!("{v:.4}"));
        let (mx, my, sp, r, n) = match self.estimate {
            Some(e) => (Some(e.mean[0]), Some(e.mean[1]), Some(e.spread), e.radius90, e.agents),
            None => (None, None, None, None, 0),
        };
        Ok(format!(
            "{{\"t\":{:.3},\"mean_x\":{},\"mean_y\":{},\"spread\":{},\"radius90\":{},\"agents\":{},\"publishing\":{},\"error\":{}}}",
            self.at.as_secs_f64(),
            num(mx),
            num(my),
            num(sp),
            num(r),
            n,
            self.publishing,
            num(self.error)
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ncasense_agent::{StateLayout, Variant};

    #[test]
    fn absolute_and_relative_estimates() {
        let abs = BoardSpec {
            rows: 2,
            cols: 2,
            pitch: 10.0,
            layout: StateLayout::PAPER_ABSOLUTE,
            variant: Variant::Absolute,
            estimate_order: Default::default(),
            uncertainty: None,
        };
        let mut s1 = [0.0f32; 15];
        let mut s2 = [0.0f32; 15];
        s1[..2].copy_from_slice(&[1.0, 2.0]);
        s2[..2].copy_from_slice(&[3.0, 2.0]);
        let e = board_estimate(&abs, [(CellId::new(0, 0), &s1[..]), (CellId::new(1, 1), &s2[..])]).unwrap();
        assert_eq!(e.mean, [2.0, 2.0]);
        assert!((e.spread - 1.0).abs() < 1e-6);
        assert_eq!((e.agents, e.radius90), (2, None), "uncalibrated: no radius");
        let calibrated =
            BoardSpec { uncertainty: Some(ncasense_agent::UncertaintyCalibration { scale: 2.0, floor: 0.5 }), ..abs };
        let c = board_estimate(&calibrated, [(CellId::new(0, 0), &s1[..]), (CellId::new(1, 1), &s2[..])]).unwrap();
        assert_eq!(c.radius90, Some(0.5 + 2.0 * c.spread), "the spread of the reported estimates, calibrated");
        let line = Observation::new(Duration::ZERO, Some(c), None, 2).to_json_line().unwrap();
        assert!(line.contains("\"radius90\":2.5000"), "{line}");
        let rel = BoardSpec { variant: Variant::Relative, layout: StateLayout::PAPER_RELATIVE, pitch: 1.0, ..abs };
        let mut touching = [0.0f32; 13];
        touching[..3].copy_from_slice(&[0.25, -0.5, 1.0]);
        let free = [0.0f32; 13];
        // Cell (1, 0) of a 2x2 board sits at x = -0.5, y = 0.5.
        let e = board_estimate(&rel, [(CellId::new(1, 0), &touching[..]), (CellId::new(0, 0), &free[..])]).unwrap();
        assert_eq!(e.mean, [-0.25, 0.0]);
        assert_eq!(e.agents, 1);
        assert!(board_estimate(&rel, [(CellId::new(0, 0), &free[..])]).is_none());
        // The reference kit's relative model writes (Δrow, Δcol): the same state then reads
        // as x = -0.5 + (-0.5), y = 0.5 + 0.25.
        let kit = BoardSpec { estimate_order: ncasense_model::EstimateOrder::RowCol, ..rel };
        let k = board_estimate(&kit, [(CellId::new(1, 0), &touching[..])]).unwrap();
        assert_eq!(k.mean, [-1.0, 0.75]);
        // The same numbers as the agent crate's board estimate of the whole board.
        let mut board = [0.0f32; 4 * 13];
        board[2 * 13..3 * 13].copy_from_slice(&touching);
        for spec in [rel, kit] {
            let whole = spec.readout().board_estimate(&spec.geometry(), &board, None);
            let cells = (0..4).map(|i| (CellId::new(i / 2, i % 2), &board[i as usize * 13..(i as usize + 1) * 13]));
            assert_eq!(board_estimate(&spec, cells).map(|e| e.mean), whole);
        }
        let o = Observation::new(Duration::from_millis(1500), Some(e), Some([0.75, 0.0]), 3);
        assert_eq!(o.error, Some(1.0));
        let line = o.to_json_line().unwrap();
        assert!(line.starts_with("{\"t\":1.500,\"mean_x\":-0.2500"), "{line}");
        assert!(line.ends_with("\"publishing\":3,\"error\":1.0000}"), "{line}");
    }

    #[test]
    fn heard_estimates_are_in_mm_with_every_agent_in_its_place() {
        let rel = BoardSpec {
            rows: 1,
            cols: 2,
            pitch: 1.0,
            layout: StateLayout::PAPER_RELATIVE,
            variant: Variant::Relative,
            estimate_order: Default::default(),
            uncertainty: None,
        };
        let e = BoardEstimate { mean: [0.5, -1.0], spread: 0.25, agents: 1, radius90: Some(1.0) };
        let o = Observation::new(Duration::from_secs(2), Some(e), Some([1.0, 0.0]), 2)
            .with_agents(vec![None, Some([0.5, -1.0])]);
        let h = o.heard_estimates(&rel);
        assert_eq!((h.rows, h.cols, h.heard), (1, 2, 2));
        assert_eq!(h.agents, vec![None, Some([18.75, -37.5])], "tiles of 37.5 mm");
        assert_eq!((h.mean, h.spread, h.truth), (Some([18.75, -37.5]), Some(9.375), Some([37.5, 0.0])));
        assert_eq!(h.radius90, Some(37.5), "the radius in mm too");
        let abs = BoardSpec { pitch: 37.5, layout: StateLayout::PAPER_ABSOLUTE, variant: Variant::Absolute, ..rel };
        let h = Observation::new(Duration::ZERO, Some(e), None, 0).heard_estimates(&abs);
        assert_eq!((h.mean, h.agents.len()), (Some([0.5, -1.0]), 2), "already mm; unlooked agents are None");
        assert_eq!(h.agents, vec![None, None]);
    }
}

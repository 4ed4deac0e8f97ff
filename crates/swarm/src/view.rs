//! An onlooker's picture of the board: the latest state each agent published and when. The
//! runtime's workers, the simulator, or a zenoh subscriber in another process fill it; the
//! report reads the estimate of the agents heard from within the timeout (so dead and frozen
//! agents drop out by themselves, as they would for any listener).

use std::sync::Mutex;
use std::time::Duration;

use crate::message::{CellId, StateMessage};
use crate::node::BoardSpec;
use crate::observe::{agent_estimate, board_estimate, BoardEstimate, LeftFinite, Observation};

/// Latest published state of every cell of a board.
#[derive(Debug)]
pub struct BoardView {
    board: BoardSpec,
    latest: Mutex<Vec<Option<(StateMessage, Duration)>>>,
    left_finite: Mutex<Option<LeftFinite>>,
}

impl BoardView {
    /// An empty view of `board`.
    pub fn new(board: BoardSpec) -> Self {
        BoardView { board, latest: Mutex::new(vec![None; board.cells()]), left_finite: Mutex::new(None) }
    }

    /// The board.
    pub fn board(&self) -> &BoardSpec {
        &self.board
    }

    /// Record `msg` as heard at `at`; messages from cells off the board or with another
    /// channel count are ignored (returns false).
    pub fn record(&self, msg: &StateMessage, at: Duration) -> bool {
        if !self.board.contains(msg.cell) || msg.state().len() != self.board.layout.channels() {
            return false;
        }
        if let Some(channel) = msg.state().iter().position(|v| !v.is_finite()) {
            let mut first = self.left_finite.lock().unwrap_or_else(|e| e.into_inner());
            first.get_or_insert(LeftFinite {
                cell: msg.cell,
                incarnation: msg.incarnation,
                tick: msg.sequence,
                heard_at: at,
                channel,
            });
        }
        let i = self.board.index(msg.cell);
        let mut l = self.latest.lock().unwrap_or_else(|e| e.into_inner());
        l[i] = Some((*msg, at));
        true
    }

    /// The cells heard from within `timeout` of `now`, with their latest states.
    pub fn fresh(&self, now: Duration, timeout: Duration) -> Vec<(CellId, Vec<f32>)> {
        let l = self.latest.lock().unwrap_or_else(|e| e.into_inner());
        l.iter()
            .flatten()
            .filter(|(_, t)| now.saturating_sub(*t) <= timeout)
            .map(|(m, _)| (m.cell, m.state().to_vec()))
            .collect()
    }

    /// The estimate of the agents heard from within `timeout`, and how many those are.
    pub fn estimate(&self, now: Duration, timeout: Duration) -> (Option<BoardEstimate>, usize) {
        let fresh = self.fresh(now, timeout);
        let est = board_estimate(&self.board, fresh.iter().map(|(c, s)| (*c, &s[..])));
        (est, fresh.len())
    }

    /// The first state recorded that held NaN or an infinity (`None`: every state was finite).
    pub fn left_finite(&self) -> Option<LeftFinite> {
        *self.left_finite.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The observation at `now`: the [estimate](BoardView::estimate) of the agents heard from
    /// within `timeout`, its error against `truth`, and the first state that left the finite
    /// range.
    pub fn observe(&self, now: Duration, timeout: Duration, truth: Option<[f32; 2]>) -> Observation {
        let fresh = self.fresh(now, timeout);
        let est = board_estimate(&self.board, fresh.iter().map(|(c, s)| (*c, &s[..])));
        let mut agents = vec![None; self.board.cells()];
        for (cell, state) in &fresh {
            agents[self.board.index(*cell)] = agent_estimate(&self.board, *cell, state);
        }
        Observation::new(now, est, truth, fresh.len()).with_left_finite(self.left_finite()).with_agents(agents)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ncasense_agent::{StateLayout, Variant};

    #[test]
    fn silent_agents_drop_out() {
        let board = BoardSpec {
            rows: 1,
            cols: 2,
            pitch: 1.0,
            layout: StateLayout::PAPER_ABSOLUTE,
            variant: Variant::Absolute,
            estimate_order: Default::default(),
            uncertainty: None,
        };
        let v = BoardView::new(board);
        let mut s = [0.0f32; 15];
        s[0] = 4.0;
        assert!(v.record(&StateMessage::new(CellId::new(0, 0), 1, 0, 0, &s), Duration::from_millis(0)));
        s[0] = 8.0;
        assert!(v.record(&StateMessage::new(CellId::new(0, 1), 1, 0, 0, &s), Duration::from_millis(90)));
        assert!(!v.record(&StateMessage::new(CellId::new(1, 1), 1, 0, 0, &s), Duration::ZERO));
        let (e, n) = v.estimate(Duration::from_millis(100), Duration::from_millis(200));
        assert_eq!((e.unwrap().mean[0], n), (6.0, 2));
        let (e, n) = v.estimate(Duration::from_millis(150), Duration::from_millis(100));
        assert_eq!((e.unwrap().mean[0], n), (8.0, 1));
        assert_eq!(v.left_finite(), None);
        let o = v.observe(Duration::from_millis(150), Duration::from_millis(100), None);
        assert!(o.check_finite().is_ok());
        assert_eq!(o.agents, vec![None, Some([8.0, 0.0])], "the silent agent has no estimate");
    }

    #[test]
    fn the_first_state_outside_the_finite_range_is_named() {
        let board = BoardSpec::for_config(&ncasense_model::NcaConfig::paper_absolute(), 1, 2);
        let v = BoardView::new(board);
        let mut s = [1.0f32; 15];
        assert!(v.record(&StateMessage::new(CellId::new(0, 0), 7, 3, 0, &s), Duration::from_millis(10)));
        s[1] = f32::INFINITY;
        assert!(v.record(&StateMessage::new(CellId::new(0, 1), 9, 41, 0, &s), Duration::from_millis(20)));
        s[0] = f32::NAN;
        assert!(v.record(&StateMessage::new(CellId::new(0, 0), 7, 44, 0, &s), Duration::from_millis(30)));
        let first = v.left_finite().unwrap();
        assert_eq!((first.cell, first.incarnation, first.tick, first.channel), (CellId::new(0, 1), 9, 41, 1));
        let o = v.observe(Duration::from_millis(40), Duration::from_secs(1), Some([0.0, 0.0]));
        let e = o.check_finite().unwrap_err();
        assert_eq!(e.left_finite, Some(first));
        let msg = e.to_string();
        assert!(msg.contains("t = 0.040 s") && msg.contains("agent (0, 1)") && msg.contains("tick 41"), "{msg}");
        assert!(o.to_json_line().is_err(), "no bare NaN in a JSON line");
    }
}

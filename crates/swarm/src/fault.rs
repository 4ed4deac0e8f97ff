//! Faults to inject into a run: agents that die, freeze (stop publishing and updating for a
//! while) or restart (rejoin from their initial state), and links that lose or delay messages.
//! A [`FaultPlan`] is plain data, the same for the real-time runtime and the simulator.

use std::time::Duration;

use rand::seq::SliceRandom;
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::message::CellId;
use crate::node::BoardSpec;

/// What happens to an agent.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// The agent stops for good: no more ticks, messages or receptions.
    Kill,
    /// The agent stops ticking and publishing (it keeps its state) until a [`FaultKind::Thaw`].
    Freeze,
    /// A frozen agent resumes from the state it froze in.
    Thaw,
    /// The agent restarts from its initial state as a new incarnation (a killed agent comes
    /// back to life).
    Restart,
}

/// One scheduled fault.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FaultEvent {
    /// Time since the start of the run.
    pub at: Duration,
    /// The agent it hits.
    pub cell: CellId,
    /// What happens.
    pub kind: FaultKind,
}

/// Faults of every link (applied independently to each delivery of each message).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LinkFaults {
    /// Probability that a delivery is lost, in `[0, 1]`.
    pub drop: f64,
    /// Fixed delay added to every delivery.
    pub delay: Duration,
    /// Extra delay, uniform in `[0, jitter]`, drawn per delivery (so messages may reorder).
    pub jitter: Duration,
}

impl Default for LinkFaults {
    fn default() -> Self {
        LinkFaults { drop: 0.0, delay: Duration::ZERO, jitter: Duration::ZERO }
    }
}

impl LinkFaults {
    /// Whether the link delivers at all.
    pub fn is_perfect(&self) -> bool {
        self.drop == 0.0 && self.delay.is_zero() && self.jitter.is_zero()
    }

    /// Decide one delivery: `None` when dropped, else the delay to apply.
    pub fn deliver<R: Rng + ?Sized>(&self, rng: &mut R) -> Option<Duration> {
        if self.drop > 0.0 && rng.gen::<f64>() < self.drop {
            return None;
        }
        let extra = if self.jitter.is_zero() { Duration::ZERO } else { self.jitter.mul_f64(rng.gen::<f64>()) };
        Some(self.delay + extra)
    }
}

/// A fault plan that cannot be run.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum FaultError {
    /// A drop probability outside `[0, 1]`.
    #[error("message drop probability {0}; accepted range is [0, 1]")]
    Drop(f64),
    /// A fault names a cell that is not on the board.
    #[error("fault at {at:?} names cell {cell}, outside the {rows}x{cols} board")]
    Cell {
        /// The fault's time.
        at: Duration,
        /// The cell named.
        cell: CellId,
        /// Board rows.
        rows: u16,
        /// Board columns.
        cols: u16,
    },
    /// More agents to kill than the board has.
    #[error("cannot kill {asked} agents of a board of {cells}")]
    TooMany {
        /// Agents asked for.
        asked: usize,
        /// Agents on the board.
        cells: usize,
    },
}

/// Everything that goes wrong during a run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FaultPlan {
    /// Agent faults, in any order.
    pub events: Vec<FaultEvent>,
    /// Link faults.
    pub link: LinkFaults,
}

impl FaultPlan {
    /// No faults.
    pub fn none() -> Self {
        Self::default()
    }

    /// Add one event.
    pub fn with(mut self, at: Duration, cell: CellId, kind: FaultKind) -> Self {
        self.events.push(FaultEvent { at, cell, kind });
        self
    }

    /// Kill `k` distinct agents chosen at random at time `at`; returns the chosen cells.
    pub fn kill_random<R: Rng + ?Sized>(
        &mut self,
        board: &BoardSpec,
        k: usize,
        at: Duration,
        rng: &mut R,
    ) -> Result<Vec<CellId>, FaultError> {
        if k > board.cells() {
            return Err(FaultError::TooMany { asked: k, cells: board.cells() });
        }
        let mut cells: Vec<CellId> = board.all_cells().collect();
        cells.shuffle(rng);
        cells.truncate(k);
        for &cell in &cells {
            self.events.push(FaultEvent { at, cell, kind: FaultKind::Kill });
        }
        Ok(cells)
    }

    /// Freeze `cell` from `from` for `length`.
    pub fn freeze(&mut self, cell: CellId, from: Duration, length: Duration) {
        self.events.push(FaultEvent { at: from, cell, kind: FaultKind::Freeze });
        self.events.push(FaultEvent { at: from + length, cell, kind: FaultKind::Thaw });
    }

    /// Check the plan against a board.
    pub fn check(&self, board: &BoardSpec) -> Result<(), FaultError> {
        if !(0.0..=1.0).contains(&self.link.drop) {
            return Err(FaultError::Drop(self.link.drop));
        }
        for e in &self.events {
            if !board.contains(e.cell) {
                return Err(FaultError::Cell { at: e.at, cell: e.cell, rows: board.rows, cols: board.cols });
            }
        }
        Ok(())
    }

    /// The cells killed (and not restarted afterwards) by the end of the plan.
    pub fn dead_at_end(&self) -> Vec<CellId> {
        let mut events = self.events.clone();
        events.sort_by_key(|e| e.at);
        let mut dead: Vec<CellId> = Vec::new();
        for e in events {
            match e.kind {
                FaultKind::Kill if !dead.contains(&e.cell) => dead.push(e.cell),
                FaultKind::Restart => dead.retain(|c| *c != e.cell),
                _ => {}
            }
        }
        dead
    }
}

/// What an agent is doing, as its driver tracks it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Liveness {
    /// Ticking and publishing.
    Running,
    /// Frozen: neither ticking nor publishing.
    Frozen,
    /// Dead.
    Dead,
}

#[cfg(test)]
mod tests {
    use super::*;
    use ncasense_model::NcaConfig;
    use rand::SeedableRng;

    /// A 4x4 board of the paper's absolute model.
    fn board() -> BoardSpec {
        BoardSpec::for_config(&NcaConfig::paper_absolute(), 4, 4)
    }

    #[test]
    fn kills_are_distinct_and_checked() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut plan = FaultPlan::none();
        let cells = plan.kill_random(&board(), 4, Duration::from_secs(1), &mut rng).unwrap();
        let mut sorted = cells.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), 4);
        assert_eq!(plan.dead_at_end().len(), 4);
        let plan = plan.with(Duration::from_secs(2), cells[0], FaultKind::Restart);
        assert_eq!(plan.dead_at_end().len(), 3);
        assert!(plan.check(&board()).is_ok());
        assert!(matches!(
            FaultPlan::none().kill_random(&board(), 17, Duration::ZERO, &mut rng),
            Err(FaultError::TooMany { asked: 17, cells: 16 })
        ));
        let bad = FaultPlan::none().with(Duration::ZERO, CellId::new(4, 0), FaultKind::Kill);
        assert!(matches!(bad.check(&board()), Err(FaultError::Cell { .. })));
        let bad = FaultPlan { link: LinkFaults { drop: 1.5, ..LinkFaults::default() }, ..FaultPlan::none() };
        assert_eq!(bad.check(&board()), Err(FaultError::Drop(1.5)));
    }

    #[test]
    fn link_drops_and_delays() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let link = LinkFaults { drop: 0.25, delay: Duration::from_millis(10), jitter: Duration::from_millis(5) };
        let mut lost = 0;
        for _ in 0..4000 {
            match link.deliver(&mut rng) {
                None => lost += 1,
                Some(d) => assert!(d >= Duration::from_millis(10) && d <= Duration::from_millis(15)),
            }
        }
        assert!((850..1150).contains(&lost), "lost {lost} of 4000 at 25 %");
        assert_eq!(LinkFaults::default().deliver(&mut rng), Some(Duration::ZERO));
    }
}

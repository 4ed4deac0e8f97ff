//! The faults a run is asked for, as a command line or a configuration file gives them
//! (random kills, named kills, freezes, restarts, link faults), and the [`FaultPlan`] they make.

use std::time::Duration;

use rand::SeedableRng;

use crate::fault::{FaultError, FaultEvent, FaultKind, FaultPlan, LinkFaults};
use crate::message::CellId;
use crate::node::BoardSpec;

/// Faults asked for; [`FaultOptions::plan`] turns them into a plan for one board and one run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FaultOptions {
    /// Agents to kill, chosen at random (seeded), at `kill_at`.
    pub kill: usize,
    /// Agents to kill at `kill_at` (besides the random ones; a cell drawn twice dies once).
    pub kill_cells: Vec<CellId>,
    /// When the kills happen (`None`: half-way through the run).
    pub kill_at: Option<Duration>,
    /// Faults of every link.
    pub link: LinkFaults,
    /// Agents to freeze: cell, start, length.
    pub freezes: Vec<(CellId, Duration, Duration)>,
    /// Agents to restart from their initial state: cell, time.
    pub restarts: Vec<(CellId, Duration)>,
}

/// A plan and the agents it kills.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannedFaults {
    /// The plan, checked against the board.
    pub plan: FaultPlan,
    /// The cells killed at the kill time: the random ones first, then the named ones.
    pub killed: Vec<CellId>,
}

impl FaultOptions {
    /// The plan for `board` and a run of `duration`. The random kills are drawn from a
    /// generator seeded with `seed` (the run's seed: the same seed kills the same agents).
    pub fn plan(&self, board: &BoardSpec, duration: Duration, seed: u64) -> Result<PlannedFaults, FaultError> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_fa17);
        let mut plan = FaultPlan { link: self.link, ..FaultPlan::none() };
        let kill_at = self.kill_at.unwrap_or(duration / 2);
        let mut killed = plan.kill_random(board, self.kill, kill_at, &mut rng)?;
        for &cell in &self.kill_cells {
            if !killed.contains(&cell) {
                plan.events.push(FaultEvent { at: kill_at, cell, kind: FaultKind::Kill });
                killed.push(cell);
            }
        }
        for &(cell, from, length) in &self.freezes {
            plan.freeze(cell, from, length);
        }
        for &(cell, at) in &self.restarts {
            plan.events.push(FaultEvent { at, cell, kind: FaultKind::Restart });
        }
        plan.check(board)?;
        Ok(PlannedFaults { plan, killed })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ncasense_model::NcaConfig;

    /// A 4x4 board of the paper's absolute model.
    fn board() -> BoardSpec {
        BoardSpec::for_config(&NcaConfig::paper_absolute(), 4, 4)
    }

    #[test]
    fn kills_freezes_and_restarts_make_one_plan() {
        let s = Duration::from_secs;
        let options = FaultOptions {
            kill: 2,
            kill_cells: vec![CellId::new(0, 3)],
            freezes: vec![(CellId::new(1, 1), s(1), s(2))],
            restarts: vec![(CellId::new(0, 3), s(3))],
            ..FaultOptions::default()
        };
        let p = options.plan(&board(), s(4), 7).unwrap();
        let drawn_twice = p.killed[..2].contains(&CellId::new(0, 3));
        assert_eq!(p.killed.len(), if drawn_twice { 2 } else { 3 });
        assert!(p.killed.contains(&CellId::new(0, 3)));
        let kills: Vec<&FaultEvent> = p.plan.events.iter().filter(|e| e.kind == FaultKind::Kill).collect();
        assert_eq!(kills.len(), p.killed.len());
        assert!(kills.iter().all(|e| e.at == s(2)), "half-way by default");
        let thaw = FaultEvent { at: s(3), cell: CellId::new(1, 1), kind: FaultKind::Thaw };
        assert!(p.plan.events.contains(&thaw));
        assert_eq!(p.plan.dead_at_end().len(), p.killed.len() - 1, "0:3 comes back");
        // The same seed kills the same agents; another seed may not.
        assert_eq!(options.plan(&board(), s(4), 7).unwrap(), p);
        let differ = (0..20).any(|seed| options.plan(&board(), s(4), seed).unwrap().killed != p.killed);
        assert!(differ);
    }

    #[test]
    fn impossible_faults_are_refused() {
        let too_many = FaultOptions { kill: 17, ..FaultOptions::default() };
        assert_eq!(
            too_many.plan(&board(), Duration::ZERO, 0).unwrap_err(),
            FaultError::TooMany { asked: 17, cells: 16 }
        );
        let off = FaultOptions { restarts: vec![(CellId::new(9, 9), Duration::ZERO)], ..FaultOptions::default() };
        assert!(off.plan(&board(), Duration::ZERO, 0).unwrap_err().to_string().contains("outside the 4x4 board"));
        let drop = FaultOptions { link: LinkFaults { drop: 1.5, ..LinkFaults::default() }, ..FaultOptions::default() };
        assert_eq!(drop.plan(&board(), Duration::ZERO, 0).unwrap_err(), FaultError::Drop(1.5));
    }
}

//! The faults a run is asked for, as a command line or a configuration file gives them
//! (random kills, named kills, freezes, restarts, link faults), and the [`FaultPlan`] they make.

use std::time::Duration;

use rand::SeedableRng;

use crate::fault::{FaultError, FaultEvent, FaultKind, FaultPlan, LinkFaults};
use crate::message::CellId;
use crate::node::BoardSpec;

/// Faults asked for, in seconds and milliseconds as a command line gives them (a clap group
/// under the `clap` feature); [`FaultOptions::plan`] checks them and turns them into a plan for
/// one board and one run.
#[derive(Clone, Debug, Default, PartialEq)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct FaultOptions {
    /// Kill this many agents, chosen at random (seeded), at `--kill-at`.
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 0))]
    pub kill: usize,
    /// Kill this agent (`ROW:COL`) at `--kill-at`; repeatable (besides the random ones; a cell
    /// drawn twice dies once).
    #[cfg_attr(feature = "clap", arg(long = "kill-cell", value_parser = crate::notation::parse_cell))]
    pub kill_cells: Vec<CellId>,
    /// Seconds into the run at which the kills happen (default: half the duration).
    #[cfg_attr(feature = "clap", arg(long))]
    pub kill_at: Option<f64>,
    /// Probability that a message is lost on a link, in [0, 1].
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 0.0))]
    pub drop: f64,
    /// Milliseconds of delay added to every delivery.
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 0.0))]
    pub delay: f64,
    /// Extra delay per delivery, uniform in [0, this many milliseconds].
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 0.0))]
    pub delay_jitter: f64,
    /// Freeze an agent: `ROW:COL@START+LENGTH` in seconds (it stops ticking and publishing,
    /// then resumes); repeatable.
    #[cfg_attr(feature = "clap", arg(long = "freeze", value_parser = crate::notation::parse_freeze))]
    pub freezes: Vec<(CellId, f64, f64)>,
    /// Restart an agent from its initial state: `ROW:COL@TIME` in seconds (brings a killed
    /// agent back); repeatable.
    #[cfg_attr(feature = "clap", arg(long = "restart", value_parser = crate::notation::parse_restart))]
    pub restarts: Vec<(CellId, f64)>,
}

/// Why [`FaultOptions`] cannot make a plan.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum FaultOptionsError {
    /// A time out of range.
    #[error(transparent)]
    Duration(#[from] DurationError),
    /// A drop probability outside [0, 1].
    #[error("--drop {0}; accepted range is [0, 1]")]
    Drop(f64),
    /// The faults do not fit the board.
    #[error(transparent)]
    Plan(#[from] FaultError),
}

/// A time flag out of range.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DurationError {
    /// Seconds outside `0..1e9`.
    #[error("{flag} {value}; accepted range is 0..1e9 seconds")]
    Seconds {
        /// The flag, e.g. `--duration`.
        flag: &'static str,
        /// The value given.
        value: f64,
    },
    /// Milliseconds outside `0..1e12`.
    #[error("{flag} {value}; accepted range is 0..1e12 milliseconds")]
    Milliseconds {
        /// The flag, e.g. `--delay`.
        flag: &'static str,
        /// The value given.
        value: f64,
    },
}

/// `s` seconds of the flag `flag`, checked (`0..1e9`).
pub fn seconds(flag: &'static str, s: f64) -> Result<Duration, DurationError> {
    if !(0.0..1e9).contains(&s) {
        return Err(DurationError::Seconds { flag, value: s });
    }
    Ok(Duration::from_secs_f64(s))
}

/// `ms` milliseconds of the flag `flag`, checked (`0..1e12`).
pub fn milliseconds(flag: &'static str, ms: f64) -> Result<Duration, DurationError> {
    if !(0.0..1e12).contains(&ms) {
        return Err(DurationError::Milliseconds { flag, value: ms });
    }
    Ok(Duration::from_secs_f64(ms / 1000.0))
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
    /// The link faults alone (`--drop`, `--delay`, `--delay-jitter`), checked.
    pub fn link(&self) -> Result<LinkFaults, FaultOptionsError> {
        if !(0.0..=1.0).contains(&self.drop) {
            return Err(FaultOptionsError::Drop(self.drop));
        }
        let delay = milliseconds("--delay", self.delay)?;
        Ok(LinkFaults { drop: self.drop, delay, jitter: milliseconds("--delay-jitter", self.delay_jitter)? })
    }

    /// The plan for `board` and a run of `duration`. The random kills are drawn from a
    /// generator seeded with `seed` (the run's seed: the same seed kills the same agents).
    pub fn plan(&self, board: &BoardSpec, duration: Duration, seed: u64) -> Result<PlannedFaults, FaultOptionsError> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_fa17);
        let mut plan = FaultPlan { link: self.link()?, ..FaultPlan::none() };
        let kill_at = self.kill_at.map(|s| seconds("--kill-at", s)).transpose()?.unwrap_or(duration / 2);
        let mut killed = plan.kill_random(board, self.kill, kill_at, &mut rng)?;
        for &cell in &self.kill_cells {
            if !killed.contains(&cell) {
                plan.events.push(FaultEvent { at: kill_at, cell, kind: FaultKind::Kill });
                killed.push(cell);
            }
        }
        for &(cell, from, length) in &self.freezes {
            plan.freeze(cell, seconds("--freeze start", from)?, seconds("--freeze length", length)?);
        }
        for &(cell, at) in &self.restarts {
            plan.events.push(FaultEvent { at: seconds("--restart time", at)?, cell, kind: FaultKind::Restart });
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
            freezes: vec![(CellId::new(1, 1), 1.0, 2.0)],
            restarts: vec![(CellId::new(0, 3), 3.0)],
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
            FaultOptionsError::Plan(FaultError::TooMany { asked: 17, cells: 16 })
        );
        let off = FaultOptions { restarts: vec![(CellId::new(9, 9), 0.0)], ..FaultOptions::default() };
        assert!(off.plan(&board(), Duration::ZERO, 0).unwrap_err().to_string().contains("outside the 4x4 board"));
        let refused = |o: FaultOptions| o.plan(&board(), Duration::ZERO, 0).unwrap_err().to_string();
        assert_eq!(
            refused(FaultOptions { drop: 1.5, ..FaultOptions::default() }),
            "--drop 1.5; accepted range is [0, 1]"
        );
        let late = FaultOptions { kill_at: Some(1e10), ..FaultOptions::default() };
        assert_eq!(refused(late), "--kill-at 10000000000; accepted range is 0..1e9 seconds");
        let back = FaultOptions { freezes: vec![(CellId::new(0, 0), -1.0, 1.0)], ..FaultOptions::default() };
        assert_eq!(refused(back), "--freeze start -1; accepted range is 0..1e9 seconds");
        let slow = FaultOptions { delay: f64::NAN, ..FaultOptions::default() };
        assert_eq!(refused(slow), "--delay NaN; accepted range is 0..1e12 milliseconds");
        let link = FaultOptions { delay: 5.0, delay_jitter: 2.0, ..FaultOptions::default() }.link().unwrap();
        assert_eq!((link.delay, link.jitter), (Duration::from_millis(5), Duration::from_millis(2)));
    }
}

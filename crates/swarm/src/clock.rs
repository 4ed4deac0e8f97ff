//! Each agent's own timer: a nominal rate, a per-node drift (no two clocks run at the same
//! speed), a per-tick jitter and a random phase. There is no shared clock: nodes never agree on
//! when to tick, which is the asynchrony the paper simulates with a random fire mask. On top of
//! that a node may skip the update of a tick with probability `1 - fire_rate`, as in training.

use std::time::Duration;

use rand::Rng;
use serde::{Deserialize, Serialize};

/// Parameters of every node's timer, validated.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClockSpec {
    /// Nominal ticks per second.
    pub rate_hz: f64,
    /// Each interval is the node's period times `1 + U(-jitter, jitter)`; in `[0, 1)`.
    pub jitter: f64,
    /// Each node's period is the nominal one times `1 + U(-drift, drift)`, drawn once; in `[0, 1)`.
    pub drift: f64,
    /// Probability that a tick applies the update (the paper's 0.8); in `(0, 1]`.
    pub fire_rate: f64,
}

/// A clock parameter out of its accepted range.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum ClockError {
    /// The rate is not a positive finite number of hertz (at most 100 kHz).
    #[error("tick rate {0} Hz; accepted range is (0, 100000]")]
    Rate(f64),
    /// The jitter is outside `[0, 1)`.
    #[error("tick jitter {0}; accepted range is [0, 1) (a fraction of the period)")]
    Jitter(f64),
    /// The drift is outside `[0, 1)`.
    #[error("clock drift {0}; accepted range is [0, 1) (a fraction of the period)")]
    Drift(f64),
    /// The fire rate is outside `(0, 1]`.
    #[error("fire rate {0}; accepted range is (0, 1]")]
    FireRate(f64),
}

impl ClockSpec {
    /// A clock at `rate_hz` with 20 % jitter, 5 % drift and the paper's fire rate 0.8.
    pub fn new(rate_hz: f64) -> Self {
        ClockSpec { rate_hz, jitter: 0.2, drift: 0.05, fire_rate: 0.8 }
    }

    /// Check every field's range.
    pub fn check(&self) -> Result<(), ClockError> {
        if !(self.rate_hz > 0.0 && self.rate_hz <= 100_000.0) {
            return Err(ClockError::Rate(self.rate_hz));
        }
        if !(0.0..1.0).contains(&self.jitter) {
            return Err(ClockError::Jitter(self.jitter));
        }
        if !(0.0..1.0).contains(&self.drift) {
            return Err(ClockError::Drift(self.drift));
        }
        if !(self.fire_rate > 0.0 && self.fire_rate <= 1.0) {
            return Err(ClockError::FireRate(self.fire_rate));
        }
        Ok(())
    }

    /// The nominal period.
    pub fn period(&self) -> Duration {
        Duration::from_secs_f64(1.0 / self.rate_hz)
    }

    /// A fresh node clock with its own drift, drawn from `rng`.
    pub fn node_clock<R: Rng + ?Sized>(&self, rng: &mut R) -> NodeClock {
        let skew = if self.drift > 0.0 { rng.gen_range(-self.drift..self.drift) } else { 0.0 };
        NodeClock { period_s: (1.0 + skew) / self.rate_hz, jitter: self.jitter, fire_rate: self.fire_rate }
    }
}

/// One node's timer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NodeClock {
    period_s: f64,
    jitter: f64,
    fire_rate: f64,
}

impl NodeClock {
    /// This node's own period (the nominal one with its drift).
    pub fn period(&self) -> Duration {
        Duration::from_secs_f64(self.period_s)
    }

    /// Delay before the first tick: a random phase within one period.
    pub fn phase<R: Rng + ?Sized>(&self, rng: &mut R) -> Duration {
        Duration::from_secs_f64(self.period_s * rng.gen::<f64>())
    }

    /// Interval to the next tick, with jitter.
    pub fn next_interval<R: Rng + ?Sized>(&self, rng: &mut R) -> Duration {
        let j = if self.jitter > 0.0 { rng.gen_range(-self.jitter..self.jitter) } else { 0.0 };
        Duration::from_secs_f64(self.period_s * (1.0 + j))
    }

    /// Whether this tick applies the update (probability `fire_rate`).
    pub fn fires<R: Rng + ?Sized>(&self, rng: &mut R) -> bool {
        self.fire_rate >= 1.0 || rng.gen::<f64>() < self.fire_rate
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn ranges_are_checked() {
        assert!(ClockSpec::new(20.0).check().is_ok());
        assert_eq!(ClockSpec { rate_hz: 0.0, ..ClockSpec::new(1.0) }.check(), Err(ClockError::Rate(0.0)));
        assert!(ClockSpec { rate_hz: f64::NAN, ..ClockSpec::new(1.0) }.check().is_err());
        assert_eq!(ClockSpec { jitter: 1.0, ..ClockSpec::new(1.0) }.check(), Err(ClockError::Jitter(1.0)));
        assert_eq!(ClockSpec { drift: -0.1, ..ClockSpec::new(1.0) }.check(), Err(ClockError::Drift(-0.1)));
        assert_eq!(ClockSpec { fire_rate: 0.0, ..ClockSpec::new(1.0) }.check(), Err(ClockError::FireRate(0.0)));
    }

    #[test]
    fn intervals_stay_within_drift_and_jitter() {
        let spec = ClockSpec { rate_hz: 100.0, jitter: 0.2, drift: 0.05, fire_rate: 0.8 };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut periods = Vec::new();
        for _ in 0..50 {
            let c = spec.node_clock(&mut rng);
            let p = c.period().as_secs_f64();
            assert!((0.0095..=0.0105).contains(&p), "period {p}");
            periods.push(p);
            for _ in 0..20 {
                let i = c.next_interval(&mut rng).as_secs_f64();
                assert!(i >= p * 0.8 - 1e-12 && i <= p * 1.2 + 1e-12);
            }
            assert!(c.phase(&mut rng) <= c.period());
        }
        periods.sort_by(f64::total_cmp);
        assert!(periods[49] - periods[0] > 0.0005, "nodes do not share a clock");
        let c = spec.node_clock(&mut rng);
        let fired = (0..10_000).filter(|_| c.fires(&mut rng)).count();
        assert!((7_600..8_400).contains(&fired), "fired {fired} of 10000 at rate 0.8");
    }
}

//! Fault-aware training (a departure from the paper, which trains on intact boards only): each
//! training sample of a batch gets its own random faults, drawn afresh every time the pool hands
//! it out, so the rule learns to agree on the centre when some agents are dead, some coils read
//! wrong and some neighbour messages are lost.
//!
//! Per sample and cell, independently:
//!
//! - *dead* with probability [`FaultRates::dead`]: the agent neither updates nor passes on a
//!   state and does not count in the loss (the engine's alive mask, as a killed node in the
//!   decentralized runtime);
//! - one sensor fault at most, *zeroed* / *stuck* / *drift* with probabilities
//!   [`FaultRates::zeroed`], [`FaultRates::stuck`], [`FaultRates::drift`] (their sum at most 1):
//!   the reading replaced by 0 (the paper's fault), by a constant uniform in `0..=max` (`max`
//!   the largest reading of the training data), or shifted by an offset uniform in
//!   `±max / 2`, the evaluation's three sensor faults ([`FaultRates`] docs);
//! - per NCA step, *silent* with probability [`FaultRates::drop`]: its neighbours see its state
//!   as zeros on that step (the engine's silent mask, a dropped message).
//!
//! The faults live with the batch, not the pool entry: a pool state comes back with fresh
//! readings and fresh faults on every draw. An agent dead in one draw restarts from its initial
//! state before its pool entry is written back (as `--restart` brings a killed swarm agent back),
//! so a later draw in which it is alive does not inherit a zeroed state. The draws come from
//! their own random stream (the run's seed, stream 2), so a fault-free run is exactly the
//! trainer without faults, and the same seed gives the same faults.

use std::fmt;
use std::str::FromStr;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The key of the model file's metadata that records the fault rates a model was trained with
/// (JSON of [`FaultRates`]; absent for a fault-free training).
pub const FAULTS_METADATA_KEY: &str = "ncasense_faults";

/// How often each fault hits a training sample (all 0: the paper's fault-free training).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FaultRates {
    /// Probability that an agent is dead, per sample and cell.
    pub dead: f32,
    /// Probability that a coil reads 0, per sample and cell.
    pub zeroed: f32,
    /// Probability that a coil is stuck at a constant, per sample and cell.
    pub stuck: f32,
    /// Probability that a coil's reading is offset, per sample and cell.
    pub drift: f32,
    /// Probability that an agent's message to its neighbours is lost, per sample, cell and step.
    pub drop: f32,
}

/// Fault rates that cannot be used.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum FaultRatesError {
    /// A key that is not a fault.
    #[error("fault {key:?}; accepted keys are dead, zeroed, stuck, drift, drop")]
    UnknownKey {
        /// The key given.
        key: String,
    },
    /// A `key=value` pair without the `=`.
    #[error("fault {pair:?}: expected KEY=RATE (e.g. dead=0.1)")]
    NotAPair {
        /// The text given.
        pair: String,
    },
    /// A rate that is not a number, or outside `0..=1`.
    #[error("fault {key}={value}; accepted range is a number in 0..=1")]
    Rate {
        /// The fault.
        key: &'static str,
        /// The value given.
        value: String,
    },
    /// The sensor faults of one coil exclude each other, so their rates may sum to 1 at most.
    #[error("faults zeroed + stuck + drift = {sum}; accepted range is a sum of at most 1 (one sensor fault per coil)")]
    SensorSum {
        /// The sum.
        sum: f32,
    },
    /// JSON that does not parse as fault rates.
    #[error("faults JSON: {0}")]
    Json(String),
}

impl FaultRates {
    /// The keys, in the order of [`FaultRates::rates`].
    pub const KEYS: [&'static str; 5] = ["dead", "zeroed", "stuck", "drift", "drop"];

    /// No faults.
    pub fn none() -> Self {
        Self::default()
    }

    /// Whether no fault is ever drawn.
    pub fn is_none(&self) -> bool {
        self.rates().iter().all(|&r| r == 0.0)
    }

    /// The rates in the order of [`FaultRates::KEYS`].
    pub fn rates(&self) -> [f32; 5] {
        [self.dead, self.zeroed, self.stuck, self.drift, self.drop]
    }

    /// Check every rate (a number in `0..=1`) and the sensor faults' sum (at most 1).
    pub fn check(&self) -> Result<(), FaultRatesError> {
        for (key, r) in Self::KEYS.into_iter().zip(self.rates()) {
            if !(0.0..=1.0).contains(&r) {
                return Err(FaultRatesError::Rate { key, value: r.to_string() });
            }
        }
        let sum = self.zeroed + self.stuck + self.drift;
        if sum > 1.0 + 1e-6 {
            return Err(FaultRatesError::SensorSum { sum });
        }
        Ok(())
    }

    /// The rates as the model file's metadata records them (JSON).
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }
}

impl FromStr for FaultRates {
    type Err = FaultRatesError;

    /// `dead=0.1,zeroed=0.1,stuck=0.05,drift=0.05,drop=0.05` (any subset, the rest 0), or the
    /// same as a JSON object (`{"dead": 0.1, ...}`); checked by [`FaultRates::check`].
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let s = s.trim();
        let rates = if s.starts_with('{') {
            serde_json::from_str(s).map_err(|e| FaultRatesError::Json(e.to_string()))?
        } else {
            let mut rates = FaultRates::none();
            for pair in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
                let (k, v) =
                    pair.split_once('=').ok_or_else(|| FaultRatesError::NotAPair { pair: pair.to_string() })?;
                let k = k.trim();
                let slot = match k {
                    "dead" => &mut rates.dead,
                    "zeroed" => &mut rates.zeroed,
                    "stuck" => &mut rates.stuck,
                    "drift" => &mut rates.drift,
                    "drop" => &mut rates.drop,
                    _ => return Err(FaultRatesError::UnknownKey { key: k.to_string() }),
                };
                let key = Self::KEYS.into_iter().find(|&x| x == k).unwrap_or("fault");
                *slot = v.trim().parse().map_err(|_| FaultRatesError::Rate { key, value: v.trim().to_string() })?;
            }
            rates
        };
        rates.check()?;
        Ok(rates)
    }
}

impl fmt::Display for FaultRates {
    /// `dead=R,zeroed=R,stuck=R,drift=R,drop=R`, which [`FaultRates::from_str`] reads back.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, (k, r)) in Self::KEYS.into_iter().zip(self.rates()).enumerate() {
            write!(f, "{}{k}={r}", if i == 0 { "" } else { "," })?;
        }
        Ok(())
    }
}

/// The faults of one batch: masks for the engine, and which cells' states must restart.
#[derive(Clone, Debug, Default)]
pub(crate) struct BatchFaults {
    /// `batch * cells` flags, `false` = dead (empty when no agent is dead).
    pub alive: Vec<bool>,
    /// `steps * batch * cells` flags, `true` = silent on that step (empty when none is).
    pub silent: Vec<bool>,
}

/// Draws the faults of each batch from its own random stream.
#[derive(Clone, Debug)]
pub(crate) struct FaultSampler {
    rates: FaultRates,
    /// The largest reading of the training data (the stuck and drift levels' scale).
    max_reading: f32,
    rng: ChaCha8Rng,
    pub faults: BatchFaults,
}

impl FaultSampler {
    /// A sampler for `rates` (checked by the caller), seeded by the run's `seed`.
    pub fn new(rates: FaultRates, seed: u64, readings: &[f32]) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(2);
        let max_reading = readings.iter().copied().filter(|v| v.is_finite()).fold(0.0f32, f32::max);
        FaultSampler { rates, max_reading, rng, faults: BatchFaults::default() }
    }

    /// Draw a batch's faults: the sensor faults are written into the sensor channel `v` of
    /// `states` (`batch * cells` cells of `c` channels), the masks into [`FaultSampler::faults`].
    pub fn draw(&mut self, states: &mut [f32], c: usize, v: usize, steps: usize) {
        let r = self.rates;
        let n = states.len() / c;
        let scale = self.max_reading;
        self.faults.alive.clear();
        if r.dead > 0.0 {
            self.faults.alive.extend((0..n).map(|_| !self.rng.gen_bool(r.dead as f64)));
            if self.faults.alive.iter().all(|&a| a) {
                self.faults.alive.clear();
            }
        }
        let (z, s, d) = (r.zeroed, r.zeroed + r.stuck, r.zeroed + r.stuck + r.drift);
        if d > 0.0 {
            for cell in states.chunks_exact_mut(c) {
                let u: f32 = self.rng.gen();
                if u < z {
                    cell[v] = 0.0;
                } else if u < s {
                    cell[v] = self.rng.gen_range(0.0..=scale);
                } else if u < d {
                    cell[v] += self.rng.gen_range(-0.5..=0.5) * scale;
                }
            }
        }
        self.faults.silent.clear();
        if r.drop > 0.0 {
            self.faults.silent.extend((0..steps * n).map(|_| self.rng.gen_bool(r.drop as f64)));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_parse_as_pairs_or_json_and_errors_name_key_value_and_range() {
        let r: FaultRates = "dead=0.1, zeroed=0.1,stuck=0.05,drift=0.05,drop=0.05".parse().unwrap();
        assert_eq!(r, FaultRates { dead: 0.1, zeroed: 0.1, stuck: 0.05, drift: 0.05, drop: 0.05 });
        assert_eq!(r.to_string().parse::<FaultRates>().unwrap(), r);
        assert_eq!(r.to_json().parse::<FaultRates>().unwrap(), r);
        let j: FaultRates = r#"{"dead": 0.25}"#.parse().unwrap();
        assert_eq!(j, FaultRates { dead: 0.25, ..FaultRates::none() });
        assert!("".parse::<FaultRates>().unwrap().is_none());
        let e = |s: &str| s.parse::<FaultRates>().unwrap_err().to_string();
        assert_eq!(e("dead=1.5"), "fault dead=1.5; accepted range is a number in 0..=1");
        assert_eq!(e("drop=x"), "fault drop=x; accepted range is a number in 0..=1");
        assert_eq!(e("drift=-0.1"), "fault drift=-0.1; accepted range is a number in 0..=1");
        assert!(e("melted=0.1").contains("\"melted\"; accepted keys are dead, zeroed, stuck, drift, drop"));
        assert!(e("dead").contains("expected KEY=RATE"));
        assert!(e("zeroed=0.5,stuck=0.4,drift=0.3").contains("sum of at most 1"));
        assert!(e(r#"{"deadd": 0.1}"#).starts_with("faults JSON"));
        assert!(e("dead=NaN").contains("dead=NaN"));
    }

    fn states(batch: usize) -> Vec<f32> {
        // 16 cells of 3 channels, the sensor channel (1) holding 1.0.
        (0..batch * 16).flat_map(|_| [0.5, 1.0, -0.5]).collect()
    }

    #[test]
    fn each_fault_is_drawn_at_its_rate_and_only_where_asked() {
        let readings = vec![2.0f32; 16];
        let batches = 400;
        let mut s =
            FaultSampler::new(FaultRates { dead: 0.2, zeroed: 0.1, stuck: 0.1, drift: 0.1, drop: 0.3 }, 1, &readings);
        let (mut dead, mut zeroed, mut changed, mut silent) = (0usize, 0usize, 0usize, 0usize);
        for _ in 0..batches {
            let mut st = states(2);
            s.draw(&mut st, 3, 1, 5);
            dead += s.faults.alive.iter().filter(|&&a| !a).count();
            assert!(st.chunks_exact(3).all(|c| c[0] == 0.5 && c[2] == -0.5), "only the sensor channel changes");
            for c in st.chunks_exact(3) {
                assert!((-1.0..=3.0).contains(&c[1]), "stuck within 0..=max, drift within ±max/2: {}", c[1]);
                zeroed += usize::from(c[1] == 0.0);
                changed += usize::from(c[1] != 1.0);
            }
            assert_eq!(s.faults.silent.len(), 5 * 32);
            silent += s.faults.silent.iter().filter(|&&q| q).count();
        }
        let n = (batches * 32) as f64;
        let near = |count: usize, total: f64, p: f64| (count as f64 / total - p).abs() < 0.02;
        assert!(near(dead, n, 0.2), "{dead}");
        assert!(near(zeroed, n, 0.1), "{zeroed}");
        assert!(near(changed, n, 0.3), "{changed}");
        assert!(near(silent, 5.0 * n, 0.3), "{silent}");
    }

    #[test]
    fn no_faults_draw_nothing_and_a_seed_gives_the_same_faults() {
        let mut s = FaultSampler::new(FaultRates::none(), 3, &[1.0]);
        let mut st = states(3);
        s.draw(&mut st, 3, 1, 4);
        assert_eq!(st, states(3));
        assert!(s.faults.alive.is_empty() && s.faults.silent.is_empty());
        let rates = FaultRates { dead: 0.3, zeroed: 0.2, drop: 0.2, ..FaultRates::none() };
        let draw = |seed| {
            let mut s = FaultSampler::new(rates, seed, &[1.0]);
            let mut st = states(3);
            s.draw(&mut st, 3, 1, 4);
            (st, s.faults.alive.clone(), s.faults.silent.clone())
        };
        assert_eq!(draw(5), draw(5));
        assert_ne!(draw(5), draw(6));
    }
}

#[cfg(test)]
mod training_tests {
    use super::*;
    use crate::synthetic::{disc_press, DiscPressConfig};
    use crate::{train_with_plan, PoolTrainer, TrainConfig, TrainPlan, TrainProtocol};
    use ncasense_engine::{BoardShape, Engine};
    use ncasense_model::{NcaConfig, StepRange};

    fn small(faults: FaultRates) -> TrainConfig {
        TrainConfig {
            pool_size: 30,
            batch_size: 4,
            steps: 15,
            nca_steps: Some(StepRange { min: 3, max: 6 }),
            seed: 4,
            faults,
            ..TrainConfig::default()
        }
    }

    fn run(config: TrainConfig) -> PoolTrainer<'static> {
        let data = Box::leak(Box::new(disc_press(&DiscPressConfig { samples: 40, ..Default::default() })));
        let mut t = PoolTrainer::new(NcaConfig::paper_absolute(), config, data).unwrap();
        t.run(|_| {}).unwrap();
        t
    }

    /// Faults come from their own stream: the batches and step counts are those of the
    /// fault-free run, while the weights differ; without faults the settings' JSON is as before.
    #[test]
    fn faults_change_the_training_but_not_its_other_draws() {
        let clean = run(small(FaultRates::none()));
        let rates = FaultRates { dead: 0.2, zeroed: 0.1, stuck: 0.05, drift: 0.05, drop: 0.1 };
        let faulty = run(small(rates));
        let steps = |t: &PoolTrainer<'_>| t.curve().points.iter().map(|p| p.nca_steps).collect::<Vec<_>>();
        assert_eq!(steps(&clean), steps(&faulty));
        assert_ne!(clean.model().w1, faulty.model().w1);
        assert_eq!(run(small(FaultRates::none())).model(), clean.model(), "reproducible");
        assert_eq!(run(small(rates)).model(), faulty.model(), "reproducible by seed");
        let json = serde_json::to_string(&small(FaultRates::none())).unwrap();
        assert!(!json.contains("faults"), "{json}");
        let back: TrainConfig = serde_json::from_str(&serde_json::to_string(&small(rates)).unwrap()).unwrap();
        assert_eq!(back.faults, rates);
    }

    /// An agent dead in one draw restarts from its initial state, so every pool state keeps
    /// the constants (cell positions) its initial state gave it.
    #[test]
    fn dead_agents_restart_before_their_state_goes_back_to_the_pool() {
        let t = run(small(FaultRates { dead: 0.5, ..FaultRates::none() }));
        let engine = Engine::new(t.model()).unwrap();
        let layout = t.model().config.layout;
        let c = layout.channels();
        let init = engine.initial_states(BoardShape::new(1, 4, 4), &[0.0; 16]).unwrap();
        for (g, cell) in t.pool_states().chunks_exact(c).enumerate() {
            let want = &init[(g % 16) * c..(g % 16 + 1) * c];
            assert_eq!(&cell[layout.constants_range()], &want[layout.constants_range()], "cell {g}");
        }
    }

    #[test]
    fn the_model_file_records_the_faults_and_bad_rates_are_refused() {
        let data = disc_press(&DiscPressConfig { samples: 40, ..Default::default() });
        let rates: FaultRates = "dead=0.25,drop=0.1".parse().unwrap();
        let mut plan = TrainProtocol::Improved.plan(1);
        plan.config = TrainConfig { faults: rates, ..small(rates) };
        let trained = train_with_plan(NcaConfig::paper_absolute(), &plan, &data, |_| {}).unwrap();
        let meta = trained.metadata();
        assert_eq!(meta[FAULTS_METADATA_KEY].parse::<FaultRates>().unwrap(), rates);
        let clean = TrainPlan { config: small(FaultRates::none()), ..plan };
        let trained = train_with_plan(NcaConfig::paper_absolute(), &clean, &data, |_| {}).unwrap();
        assert!(!trained.metadata().contains_key(FAULTS_METADATA_KEY));
        let bad = TrainConfig { faults: FaultRates { zeroed: 0.7, stuck: 0.6, ..FaultRates::none() }, ..small(rates) };
        let e = PoolTrainer::new(NcaConfig::paper_absolute(), bad, &data).err().unwrap().to_string();
        assert!(e.contains("training setting faults = dead=0,zeroed=0.7,stuck=0.6"), "{e}");
    }
}

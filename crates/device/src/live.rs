//! Live sensing: turning frames into the readings a model was trained on, and running the
//! agents continuously, their state carried from frame to frame.
//!
//! [`ReadingPipeline`] follows the data-set conventions of [`ncasense_board`]: a reading starts
//! as the baseline-relative code `baseline - code` (positive under load; the baseline is the
//! mean of the first frames, taken with the board empty), then is either divided by a fixed
//! number of codes per unit (*uncalibrated*) or mapped through each coil's fitted curve to
//! grams (*calibrated*). A channel whose frame carries error flags reads 0, the paper's model of
//! a faulty sensor, and is counted.
//!
//! [`AgentSwarm`] holds the board of agents on the batched [`Engine`]: each frame writes the
//! readings into the sensor channel and runs a settable number of asynchronous steps of the
//! update rule; estimates and hidden state carry over.

use ldc1614::ChannelReading;
use ncasense_agent::{RuleError, Variant};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use ncasense_engine::{BoardShape, Engine, EngineError, ForwardOptions};
use ncasense_model::NcaModel;

/// Maps one coil's baseline-relative code to grams.
pub trait CoilCurve {
    /// Grams on coil `coil` for a baseline-relative code `delta`.
    fn grams(&self, coil: usize, delta: f64) -> f64;
    /// Coils the curve covers.
    fn coils(&self) -> usize;
}

impl CoilCurve for ncasense_board::Calibration {
    fn grams(&self, coil: usize, delta: f64) -> f64 {
        ncasense_board::Calibration::grams(self, coil, delta)
    }
    fn coils(&self) -> usize {
        self.coils.len()
    }
}

/// From frames to model readings; see the module docs.
pub struct ReadingPipeline {
    channels: usize,
    codes_per_unit: f64,
    curve: Option<Box<dyn CoilCurve + Send>>,
    threshold: Option<f64>,
    baseline_frames: usize,
    sum: Vec<f64>,
    counted: Vec<usize>,
    seen: usize,
    baseline: Option<Vec<f64>>,
    flagged: u64,
}

/// One frame's readings, in both of the data sets' kinds.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameReadings {
    /// What the agents get: calibrated when a curve is set, else uncalibrated; below the
    /// threshold set to 0.
    pub agents: Vec<f32>,
    /// `(baseline - code) / codes_per_unit` (0 for flagged channels).
    pub uncalibrated: Vec<f32>,
    /// Grams through the curve (0 for flagged channels), when a curve is set.
    pub calibrated: Option<Vec<f32>>,
    /// Which channels carried error flags.
    pub flagged: Vec<bool>,
}

/// The outcome of one frame through the pipeline.
#[derive(Clone, Debug, PartialEq)]
pub enum Processed {
    /// Still averaging the baseline: `seen` of `needed` frames.
    Baseline {
        /// Frames averaged so far.
        seen: usize,
        /// Frames needed.
        needed: usize,
    },
    /// Readings for the agents.
    Readings(FrameReadings),
}

impl ReadingPipeline {
    /// A pipeline for `channels` channels that averages `baseline_frames` frames (at least 1)
    /// before producing readings. Uncalibrated readings divide by `codes_per_unit`; with a
    /// `curve` the agents get grams. Agent readings below `threshold` are set to 0.
    pub fn new(
        channels: usize,
        codes_per_unit: f64,
        curve: Option<Box<dyn CoilCurve + Send>>,
        baseline_frames: usize,
        threshold: Option<f64>,
    ) -> Self {
        ReadingPipeline {
            channels,
            codes_per_unit,
            curve,
            threshold,
            baseline_frames: baseline_frames.max(1),
            sum: vec![0.0; channels],
            counted: vec![0; channels],
            seen: 0,
            baseline: None,
            flagged: 0,
        }
    }

    /// Whether the agents get calibrated readings.
    pub fn is_calibrated(&self) -> bool {
        self.curve.is_some()
    }

    /// Start a new baseline (the board must be empty for the next frames).
    pub fn rezero(&mut self) {
        self.sum.iter_mut().for_each(|s| *s = 0.0);
        self.counted.iter_mut().for_each(|c| *c = 0);
        self.seen = 0;
        self.baseline = None;
    }

    /// The baseline in use, once taken.
    pub fn baseline(&self) -> Option<&[f64]> {
        self.baseline.as_deref()
    }

    /// Channel readings with error flags so far.
    pub fn flagged(&self) -> u64 {
        self.flagged
    }

    /// Process one frame's channels (`channels` long; the caller checks the count).
    pub fn process(&mut self, readings: &[ChannelReading]) -> Processed {
        let flagged: Vec<bool> = readings.iter().map(|r| !r.flags.is_empty()).collect();
        self.flagged += flagged.iter().filter(|&&f| f).count() as u64;
        let Some(baseline) = &self.baseline else {
            // Flagged channels do not enter the baseline; a coil flagged throughout keeps 0.
            for (k, r) in readings.iter().enumerate().take(self.channels) {
                if !flagged[k] {
                    self.sum[k] += r.code as f64;
                    self.counted[k] += 1;
                }
            }
            self.seen += 1;
            if self.seen >= self.baseline_frames {
                self.baseline = Some(self.sum.iter().zip(&self.counted).map(|(s, &c)| s / c.max(1) as f64).collect());
            }
            return Processed::Baseline { seen: self.seen, needed: self.baseline_frames };
        };
        let delta = |k: usize| baseline[k] - readings[k].code as f64;
        let uncalibrated: Vec<f32> = (0..self.channels)
            .map(|k| if flagged[k] { 0.0 } else { (delta(k) / self.codes_per_unit) as f32 })
            .collect();
        let calibrated: Option<Vec<f32>> = self.curve.as_ref().map(|curve| {
            (0..self.channels).map(|k| if flagged[k] { 0.0 } else { curve.grams(k, delta(k)) as f32 }).collect()
        });
        let agents = calibrated
            .as_ref()
            .unwrap_or(&uncalibrated)
            .iter()
            .map(|&v| match self.threshold {
                Some(t) if (v as f64) < t => 0.0,
                _ => v,
            })
            .collect();
        Processed::Readings(FrameReadings { agents, uncalibrated, calibrated, flagged })
    }
}

/// A board of agents running one model on the batched [`Engine`], stepped a few times per
/// frame; the state lives between frames.
pub struct AgentSwarm {
    model: NcaModel,
    engine: Engine,
    shape: BoardShape,
    state: Vec<f32>,
    rng: ChaCha8Rng,
    steps: u64,
}

/// Why a swarm cannot be built or run.
#[derive(Debug, thiserror::Error)]
pub enum SwarmError {
    /// The model's weights do not fit its configuration.
    #[error("model does not fit its configuration: {0:?}")]
    Rule(RuleError),
    /// The engine refused the model or the board.
    #[error("engine: {0}")]
    Engine(#[from] EngineError),
    /// Live sensing places agents in board millimetres.
    #[error("live sensing needs an absolute-variant model (estimate in board mm); this one is relative")]
    RelativeModel,
    /// The model reads more than one sensor channel per cell.
    #[error("the model has {0} sensor channels per cell; live sensing feeds 1")]
    SensorChannels(usize),
}

impl AgentSwarm {
    /// A `rows x cols` board running `model`, agents at their initial state; `seed` drives the
    /// asynchronous fire mask.
    pub fn new(model: NcaModel, rows: usize, cols: usize, seed: u64) -> Result<Self, SwarmError> {
        model.rule().map_err(SwarmError::Rule)?;
        if model.config.variant != Variant::Absolute {
            return Err(SwarmError::RelativeModel);
        }
        if model.config.layout.sensor != 1 {
            return Err(SwarmError::SensorChannels(model.config.layout.sensor));
        }
        let engine = Engine::new(&model)?;
        let shape = BoardShape::new(1, rows, cols);
        let state = engine.initial_states(shape, &vec![0.0; rows * cols])?;
        Ok(AgentSwarm { model, engine, shape, state, rng: ChaCha8Rng::seed_from_u64(seed), steps: 0 })
    }

    /// Every agent back to its initial state with these readings (missing ones read 0).
    pub fn reset(&mut self, readings: &[f32]) {
        let n = self.shape.board_cells();
        let r: Vec<f32> = (0..n).map(|k| readings.get(k).copied().filter(|v| v.is_finite()).unwrap_or(0.0)).collect();
        self.state = self.engine.initial_states(self.shape, &r).expect("shape and readings checked");
    }

    /// Write the readings into each agent's sensor channel (row-major; missing or non-finite
    /// ones read 0).
    pub fn set_readings(&mut self, readings: &[f32]) {
        let c = self.model.config.layout.channels();
        let v = self.model.config.layout.sensor_range().start;
        for k in 0..self.shape.board_cells() {
            self.state[k * c + v] = readings.get(k).copied().filter(|x| x.is_finite()).unwrap_or(0.0);
        }
    }

    /// Run `k` asynchronous steps (each cell fires with the model's fire rate).
    pub fn step(&mut self, k: usize) {
        let opts = ForwardOptions::rate(self.model.config.fire_rate.clamp(0.0, 1.0));
        self.engine
            .forward(self.shape, &mut self.state, k, &opts, &mut self.rng)
            .expect("shape, state and fire rate checked at construction");
        self.steps += k as u64;
    }

    /// Each agent's estimate (x, y), row-major.
    pub fn estimates(&self) -> Vec<[f32; 2]> {
        self.engine.agent_estimates(self.shape, &self.state).expect("shape checked")
    }

    /// The mean of all agents' estimates: the board's answer.
    pub fn mean_estimate(&self) -> [f32; 2] {
        self.engine.mean_estimates(self.shape, &self.state, None).expect("shape checked")[0]
    }

    /// The agents' full state, `[rows][cols][channels]`.
    pub fn state(&self) -> &[f32] {
        &self.state
    }

    /// Steps run so far.
    pub fn steps_done(&self) -> u64 {
        self.steps
    }

    /// The model.
    pub fn model(&self) -> &NcaModel {
        &self.model
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ldc1614::ErrorFlags;
    use ncasense_model::NcaConfig;

    fn reading(code: u32) -> ChannelReading {
        ChannelReading { code, flags: ErrorFlags::NONE }
    }

    struct Doubling;
    impl CoilCurve for Doubling {
        fn grams(&self, coil: usize, delta: f64) -> f64 {
            2.0 * delta + coil as f64
        }
        fn coils(&self) -> usize {
            2
        }
    }

    #[test]
    fn baseline_then_scaled_readings_with_flags_zeroed() {
        let agents = |p: Processed| match p {
            Processed::Readings(r) => r,
            other => panic!("{other:?}"),
        };
        let mut p = ReadingPipeline::new(2, 10.0, None, 2, None);
        assert_eq!(p.process(&[reading(1000), reading(2000)]), Processed::Baseline { seen: 1, needed: 2 });
        p.process(&[reading(1010), reading(2010)]);
        assert_eq!(p.baseline(), Some(&[1005.0, 2005.0][..]));
        let r = agents(p.process(&[reading(905), reading(2005)]));
        assert_eq!((r.agents, r.uncalibrated, r.calibrated), (vec![10.0, 0.0], vec![10.0, 0.0], None));
        let flagged = ChannelReading { code: 5, flags: ErrorFlags::WATCHDOG };
        let r = agents(p.process(&[flagged, reading(1905)]));
        assert_eq!((r.agents, r.flagged), (vec![0.0, 10.0], vec![true, false]));
        assert_eq!(p.flagged(), 1);
        p.rezero();
        assert!(p.baseline().is_none());

        let mut p = ReadingPipeline::new(2, 10.0, Some(Box::new(Doubling)), 1, Some(25.0));
        assert!(p.is_calibrated());
        p.process(&[reading(100), reading(100)]);
        let r = agents(p.process(&[reading(90), reading(80)]));
        assert_eq!(r.agents, vec![0.0, 41.0]);
        assert_eq!(r.uncalibrated, vec![1.0, 2.0]);
        assert_eq!(r.calibrated, Some(vec![20.0, 41.0]));
    }

    fn model_with_rate(rate: f32) -> NcaModel {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let mut m = NcaModel::random(NcaConfig::paper_absolute(), 0.1, &mut rng);
        m.config.fire_rate = rate;
        m
    }

    #[test]
    fn swarm_carries_state_and_matches_the_reference_rule() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let model = NcaModel::random(NcaConfig::paper_absolute(), 0.1, &mut rng);
        let mut swarm = AgentSwarm::new(model.clone(), 4, 4, 1).unwrap();
        assert_eq!(swarm.estimates()[0], [-56.25, -56.25]);
        assert_eq!(swarm.mean_estimate(), [0.0, 0.0]);
        let readings: Vec<f32> = (0..16).map(|k| k as f32).collect();
        swarm.set_readings(&readings);
        swarm.step(3);
        let after3 = swarm.estimates();
        assert_ne!(after3[5], [-18.75, -18.75]);
        assert_eq!(swarm.steps_done(), 3);
        // The same model and seed stepped 3 times in one go equal 1 + 2 steps: state carries.
        let mut other = AgentSwarm::new(model, 4, 4, 1).unwrap();
        other.set_readings(&readings);
        other.step(1);
        other.step(2);
        assert_eq!(other.estimates(), after3);
        // With every cell firing the engine must match the agent crate's reference rule.
        let sure = model_with_rate(1.0);
        let mut swarm = AgentSwarm::new(sure.clone(), 4, 4, 1).unwrap();
        swarm.set_readings(&readings);
        swarm.step(4);
        let rule = sure.rule().unwrap();
        let c = sure.config.layout.channels();
        let mut state = vec![0.0; 16 * c];
        for k in 0..16 {
            let pos = ncasense_agent::cell_position(4, 4, 37.5, k / 4, k % 4);
            ncasense_agent::initial_state(
                &sure.config.layout,
                Variant::Absolute,
                pos,
                &[readings[k]],
                &mut state[k * c..(k + 1) * c],
            );
        }
        let mut next = state.clone();
        for _ in 0..4 {
            ncasense_agent::step_board(&rule, 4, 4, &state, |_, _| true, &mut next);
            std::mem::swap(&mut state, &mut next);
        }
        for (a, b) in swarm.state().iter().zip(&state) {
            assert!((a - b).abs() <= 1e-4 * (1.0 + b.abs()), "{a} vs {b}");
        }
        let relative = NcaModel::new(NcaConfig::paper_relative(), &mut rng);
        assert!(matches!(AgentSwarm::new(relative, 4, 4, 1), Err(SwarmError::RelativeModel)));
    }
}

//! The board of agents of a live session, run on the batched [`Engine`]: each frame writes the
//! readings into the sensor channel and runs a settable number of asynchronous steps of the
//! update rule; estimates and hidden state carry over from frame to frame.
//!
//! A model can diverge in a long session (its state grows without bound until it is no longer
//! a finite number). [`BatchedAgents::step`] checks the state after every call and reports
//! that as [`AgentsError::Diverged`]; nothing here panics.

use ncasense_agent::{RuleError, Variant};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use ncasense_engine::{BoardShape, Engine, EngineError, ForwardOptions};
use ncasense_model::NcaModel;

/// A board of agents running one model on the batched [`Engine`], stepped a few times per
/// frame; the state lives between frames.
pub struct BatchedAgents {
    model: NcaModel,
    engine: Engine,
    shape: BoardShape,
    state: Vec<f32>,
    rng: ChaCha8Rng,
    steps: u64,
}

/// Why the agents cannot be built or run.
#[derive(Debug, thiserror::Error)]
pub enum AgentsError {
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
    /// The agents' state is no longer finite: the model diverged.
    #[error(
        "the model diverged after {steps} steps: agent (row {row}, col {col}) holds a non-finite state \
         (restart the agents, or use a model trained for longer runs)"
    )]
    Diverged {
        /// Steps run when the state was found non-finite.
        steps: u64,
        /// Row of the first agent with a non-finite state.
        row: usize,
        /// Column of that agent.
        col: usize,
    },
}

impl BatchedAgents {
    /// A `rows x cols` board running `model`, agents at their initial state; `seed` drives the
    /// asynchronous fire mask.
    pub fn new(model: NcaModel, rows: usize, cols: usize, seed: u64) -> Result<Self, AgentsError> {
        model.rule().map_err(AgentsError::Rule)?;
        if model.config.variant != Variant::Absolute {
            return Err(AgentsError::RelativeModel);
        }
        if model.config.layout.sensor != 1 {
            return Err(AgentsError::SensorChannels(model.config.layout.sensor));
        }
        let engine = Engine::new(&model)?;
        let shape = BoardShape::new(1, rows, cols);
        let state = engine.initial_states(shape, &vec![0.0; rows * cols])?;
        Ok(BatchedAgents { model, engine, shape, state, rng: ChaCha8Rng::seed_from_u64(seed), steps: 0 })
    }

    /// The board's rows and columns.
    pub fn board(&self) -> (usize, usize) {
        (self.shape.rows, self.shape.cols)
    }

    /// Every agent back to its initial state with these readings (missing or non-finite ones
    /// read 0).
    pub fn reset(&mut self, readings: &[f32]) -> Result<(), AgentsError> {
        let n = self.shape.board_cells();
        let r: Vec<f32> = (0..n).map(|k| readings.get(k).copied().filter(|v| v.is_finite()).unwrap_or(0.0)).collect();
        self.state = self.engine.initial_states(self.shape, &r)?;
        Ok(())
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

    /// Run `k` asynchronous steps (each cell fires with the model's fire rate). Fails with
    /// [`AgentsError::Diverged`] when the state is no longer finite afterwards.
    pub fn step(&mut self, k: usize) -> Result<(), AgentsError> {
        let opts = ForwardOptions::rate(self.model.config.fire_rate.clamp(0.0, 1.0));
        self.engine.forward(self.shape, &mut self.state, k, &opts, &mut self.rng)?;
        self.steps += k as u64;
        let c = self.model.config.layout.channels();
        if let Some(bad) = self.state.iter().position(|v| !v.is_finite()) {
            let cell = bad / c.max(1);
            return Err(AgentsError::Diverged {
                steps: self.steps,
                row: cell / self.shape.cols,
                col: cell % self.shape.cols,
            });
        }
        Ok(())
    }

    /// Each agent's estimate (x, y), row-major.
    pub fn estimates(&self) -> Result<Vec<[f32; 2]>, AgentsError> {
        Ok(self.engine.agent_estimates(self.shape, &self.state)?)
    }

    /// The mean of all agents' estimates: the board's answer.
    pub fn mean_estimate(&self) -> Result<[f32; 2], AgentsError> {
        let means = self.engine.mean_estimates(self.shape, &self.state, None)?;
        // The session runs the absolute variant with every agent alive, so every agent counts
        // and the board estimate is always there (the fallback is unreachable).
        Ok(means.first().copied().flatten().unwrap_or([0.0, 0.0]))
    }

    /// The board estimate with the agents' spread around it
    /// ([`ncasense_engine::Engine::spread_estimates`], the agent crate's definition) and the
    /// 90 % radius by the model's calibration (`None`: uncalibrated).
    pub fn estimate_with_spread(&self) -> Result<([f32; 2], f32, Option<f32>), AgentsError> {
        let e = self.engine.spread_estimates(self.shape, &self.state, None)?;
        // Every agent of the session's absolute model counts (see `mean_estimate`).
        let (mean, spread) = e.first().copied().flatten().map_or(([0.0, 0.0], 0.0), |e| (e.mean, e.spread));
        Ok((mean, spread, self.model.config.uncertainty.map(|u| u.radius90(spread))))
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
pub(crate) mod tests {
    use super::*;
    use ncasense_model::NcaConfig;

    fn model_with_rate(rate: f32) -> NcaModel {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let mut m = NcaModel::random(NcaConfig::paper_absolute(), 0.1, &mut rng);
        m.config.fire_rate = rate;
        m
    }

    #[test]
    fn agents_carry_state_and_match_the_reference_rule() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let model = NcaModel::random(NcaConfig::paper_absolute(), 0.1, &mut rng);
        let mut agents = BatchedAgents::new(model.clone(), 4, 4, 1).unwrap();
        assert_eq!(agents.estimates().unwrap()[0], [-56.25, -56.25]);
        assert_eq!(agents.mean_estimate().unwrap(), [0.0, 0.0]);
        let readings: Vec<f32> = (0..16).map(|k| k as f32).collect();
        agents.set_readings(&readings);
        agents.step(3).unwrap();
        let after3 = agents.estimates().unwrap();
        assert_ne!(after3[5], [-18.75, -18.75]);
        assert_eq!(agents.steps_done(), 3);
        // The same model and seed stepped 3 times in one go equal 1 + 2 steps: state carries.
        let mut other = BatchedAgents::new(model, 4, 4, 1).unwrap();
        other.set_readings(&readings);
        other.step(1).unwrap();
        other.step(2).unwrap();
        assert_eq!(other.estimates().unwrap(), after3);
        // With every cell firing the engine must match the agent crate's reference rule.
        let sure = model_with_rate(1.0);
        let mut agents = BatchedAgents::new(sure.clone(), 4, 4, 1).unwrap();
        agents.set_readings(&readings);
        agents.step(4).unwrap();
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
        for (a, b) in agents.state().iter().zip(&state) {
            assert!((a - b).abs() <= 1e-4 * (1.0 + b.abs()), "{a} vs {b}");
        }
        let relative = NcaModel::new(NcaConfig::paper_relative(), &mut rng);
        assert!(matches!(BatchedAgents::new(relative, 4, 4, 1), Err(AgentsError::RelativeModel)));
    }

    /// A model whose weights blow the state up: stepping reports the divergence, and the
    /// agents can be restarted afterwards.
    pub(crate) fn diverging_model() -> NcaModel {
        let mut m = model_with_rate(1.0);
        for part in m.parameters_mut() {
            part.iter_mut().for_each(|w| *w *= 1e12);
        }
        m
    }

    #[test]
    fn a_diverging_model_is_an_error_not_a_panic() {
        let mut agents = BatchedAgents::new(diverging_model(), 4, 4, 1).unwrap();
        agents.set_readings(&[50.0; 16]);
        let mut outcome = Ok(());
        for _ in 0..50 {
            outcome = agents.step(2);
            if outcome.is_err() {
                break;
            }
        }
        match outcome {
            Err(AgentsError::Diverged { steps, row, col }) => {
                assert!(steps >= 2 && row < 4 && col < 4, "{steps} {row} {col}");
            }
            other => panic!("expected a divergence, got {other:?}"),
        }
        agents.reset(&[0.0; 16]).unwrap();
        assert!(agents.state().iter().all(|v| v.is_finite()), "a restart clears the state");
    }
}

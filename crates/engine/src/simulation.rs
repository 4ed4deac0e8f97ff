//! Step-by-step runs: the state lives between calls, so a caller can write new sensor values
//! into `V`, run a few steps and read the agents' estimates, as the live sensing loop does.

use rand::Rng;

use super::driver::{FireStep, Scratch};
use super::grad::zero_dead;
use super::{check_finite, check_len, BoardShape, Engine, EngineError, Fire};

/// A batch of boards being run by an [`Engine`], one call at a time.
#[derive(Clone, Debug)]
pub struct Simulation<'e> {
    engine: &'e Engine,
    shape: BoardShape,
    cur: Vec<f32>,
    next: Vec<f32>,
    alive: Option<Vec<bool>>,
    fired: Vec<u32>,
    scratch: Scratch<f32>,
    steps_done: usize,
}

impl<'e> Simulation<'e> {
    /// Start from `states` (`batch * rows * cols * channels`, checked).
    pub fn new(engine: &'e Engine, shape: BoardShape, states: Vec<f32>) -> Result<Self, EngineError> {
        engine.check_shape(shape)?;
        check_len("states", shape.cells() * engine.core().dims.c, states.len())?;
        check_finite("states", &states)?;
        let next = vec![0.0; states.len()];
        Ok(Simulation {
            engine,
            shape,
            cur: states,
            next,
            alive: None,
            fired: Vec::new(),
            scratch: Scratch::default(),
            steps_done: 0,
        })
    }

    /// The batch's shape.
    pub fn shape(&self) -> BoardShape {
        self.shape
    }

    /// The current states, `[batch][rows][cols][channels]`.
    pub fn states(&self) -> &[f32] {
        &self.cur
    }

    /// The current states, mutable (e.g. to reset a sample).
    pub fn states_mut(&mut self) -> &mut [f32] {
        &mut self.cur
    }

    /// Steps run so far.
    pub fn steps_done(&self) -> usize {
        self.steps_done
    }

    /// Write new sensor values into channel group `V` of one sample: `readings` is
    /// `rows * cols * sensor` numbers, row-major. Estimates and hidden channels carry over.
    pub fn set_readings(&mut self, sample: usize, readings: &[f32]) -> Result<(), EngineError> {
        if sample >= self.shape.batch {
            return Err(EngineError::Length {
                what: "sample index (batch)",
                expected: self.shape.batch,
                found: sample,
            });
        }
        let layout = self.engine.config().layout;
        let s = layout.sensor;
        let cells = self.shape.board_cells();
        check_len("readings", cells * s, readings.len())?;
        check_finite("readings", readings)?;
        let c = layout.channels();
        let first = layout.sensor_range().start;
        for (rc, r) in readings.chunks_exact(s).enumerate() {
            let at = (sample * cells + rc) * c + first;
            self.cur[at..at + s].copy_from_slice(r);
        }
        if let Some(a) = &self.alive {
            zero_dead(&mut self.cur, a, c);
        }
        Ok(())
    }

    /// Set which agents are alive (`batch * rows * cols` flags; `None`: all). Dead cells'
    /// states are zeroed at once and held at zero.
    pub fn set_alive(&mut self, alive: Option<Vec<bool>>) -> Result<(), EngineError> {
        if let Some(a) = &alive {
            check_len("alive mask", self.shape.cells(), a.len())?;
            zero_dead(&mut self.cur, a, self.engine.core().dims.c);
        }
        self.alive = alive;
        Ok(())
    }

    /// Run one step. With [`Fire::Masks`] the slice is this step's `batch * rows * cols` flags.
    pub fn step<R: Rng + ?Sized>(&mut self, fire: Fire<'_>, rng: &mut R) -> Result<(), EngineError> {
        let core = self.engine.core();
        let fire = match fire {
            Fire::Rate(r) if !(0.0..=1.0).contains(&r) => return Err(EngineError::FireRate(r)),
            Fire::Rate(r) => FireStep::Rate(r),
            Fire::Masks(m) => {
                check_len("fire mask", self.shape.cells(), m.len())?;
                FireStep::Mask(m)
            }
        };
        core.fired_cells(&self.cur, fire, self.alive.as_deref(), rng, &mut self.fired);
        let geo = core.geo(self.shape.rows, self.shape.cols);
        core.step(&geo, &self.cur, &mut self.next, &self.fired, &mut self.scratch);
        std::mem::swap(&mut self.cur, &mut self.next);
        self.steps_done += 1;
        Ok(())
    }

    /// Run `k` steps, each cell firing with probability `fire_rate`.
    pub fn run<R: Rng + ?Sized>(&mut self, k: usize, fire_rate: f32, rng: &mut R) -> Result<(), EngineError> {
        for _ in 0..k {
            self.step(Fire::Rate(fire_rate), rng)?;
        }
        Ok(())
    }

    /// The mean estimate of each sample now, `None` where no agent counts (see
    /// [`Engine::mean_estimates`]).
    pub fn mean_estimates(&self) -> Vec<Option<[f32; 2]>> {
        let core = self.engine.core();
        let mut out = Vec::with_capacity(self.shape.batch);
        core.mean_estimates(&core.geo(self.shape.rows, self.shape.cols), &self.cur, self.alive.as_deref(), &mut out);
        out
    }

    /// Every agent's estimate now, `[batch][rows][cols]` (see [`Engine::agent_estimates`]).
    pub fn agent_estimates(&self) -> Vec<[f32; 2]> {
        self.engine.agent_estimates(self.shape, &self.cur).unwrap_or_default()
    }

    /// Take the states out.
    pub fn into_states(self) -> Vec<f32> {
        self.cur
    }
}

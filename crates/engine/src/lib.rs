//! The batched NCA engine: the forward pass over whole batches of boards, step by step or in
//! one call, and the backward pass through time with analytic gradients of the two trained
//! layers. This is what training, evaluation, the experiments and live sensing run.
//!
//! States are `f32`, row-major `[batch][rows][cols][channels]`, channels innermost in the order
//! of the model's [`StateLayout`](ncasense_agent::StateLayout). Any board size runs with the same
//! weights. Each step is exactly [`ncasense_agent::UpdateRule::step`] applied to every firing
//! cell (tested against [`ncasense_agent::step_board`]), computed in tiles of cells by fused
//! perception + MLP kernels: AVX-512 where the CPU has it ([`Backend::detect`]), else AVX2 +
//! FMA where it has those, portable scalar code otherwise. Only cells that fire run the MLP; the rest copy their state.
//!
//! - [`Engine::forward`]: run `k` steps on a batch, optionally keeping every frame and the
//!   per-step mean estimates.
//! - [`Simulation`]: the same, one call at a time, with the state carried between calls (write
//!   new sensor values, run a few steps, read the estimates): live sensing.
//! - [`Engine::loss_and_gradients_into`]: the training pass: forward with records, the loss over all
//!   frames ([`LossKind`]), and the gradient of `w1, b1, w2, b2` (PyTorch order, as in
//!   [`NcaModel`]).
//!
//! An *alive* mask (one flag per cell) models dead agents: a dead cell never updates and its
//! state is held at zero, so its neighbours see zeros, as off-board cells.
#![deny(missing_docs)]
#![deny(unsafe_op_in_unsafe_fn)]

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;
mod driver;
mod grad;
pub mod inference;
mod ops;
mod packed;
mod portable;
mod real;
mod simulation;
pub mod speed;

#[cfg(test)]
mod tests_forward;
#[cfg(test)]
mod tests_grad;
#[cfg(test)]
mod tests_problem;
#[cfg(test)]
mod tests_readout;
#[cfg(test)]
mod tests_sequence;
#[cfg(test)]
mod tests_silent;
#[cfg(test)]
mod tests_speed;

use ncasense_agent::RuleError;
use rand::Rng;
use serde::{Deserialize, Serialize};

use self::driver::{Core, FireStep};
use self::grad::Workspace;
use ncasense_model::{NcaConfig, NcaModel};

pub use self::driver::PARALLEL_MIN_CELLS;
pub use self::simulation::Simulation;

/// Which kernels the engine runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// Scalar Rust, any CPU.
    Portable,
    /// Hand-written AVX-512F kernels (x86-64 CPUs that have AVX-512F; checked at run time).
    Avx512,
    /// AVX2 + FMA kernels (x86-64 CPUs without AVX-512 that have both; checked at run time):
    /// a hand-written GEMM micro-kernel for the MLP, the portable stencil compiled for AVX2.
    Avx2,
}

impl Backend {
    /// The fastest backend this CPU runs.
    pub fn detect() -> Backend {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f") {
            return Backend::Avx512;
        }
        #[cfg(target_arch = "x86_64")]
        if avx2::has_avx2_fma() {
            return Backend::Avx2;
        }
        Backend::Portable
    }

    /// Whether this CPU can run the backend.
    pub fn is_available(self) -> bool {
        match self {
            Backend::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Backend::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(target_arch = "x86_64")]
            Backend::Avx2 => avx2::has_avx2_fma(),
            #[cfg(not(target_arch = "x86_64"))]
            Backend::Avx512 | Backend::Avx2 => false,
        }
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Backend::Portable => "portable",
            Backend::Avx512 => "avx512",
            Backend::Avx2 => "avx2",
        }
    }
}

/// The shape of a batch of boards.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct BoardShape {
    /// Boards in the batch.
    pub batch: usize,
    /// Rows of each board.
    pub rows: usize,
    /// Columns of each board.
    pub cols: usize,
}

impl BoardShape {
    /// A batch of `batch` boards of `rows x cols` cells.
    pub fn new(batch: usize, rows: usize, cols: usize) -> Self {
        BoardShape { batch, rows, cols }
    }
    /// Cells of one board.
    pub fn board_cells(&self) -> usize {
        self.rows * self.cols
    }
    /// Cells of the whole batch.
    pub fn cells(&self) -> usize {
        self.batch * self.rows * self.cols
    }
}

/// Which cells fire on each step.
#[derive(Clone, Copy, Debug)]
pub enum Fire<'a> {
    /// Each cell fires with this probability (0..=1), a fresh draw per cell and step from the
    /// run's RNG (the mask is per sample). `Rate(1.0)` draws nothing and is deterministic.
    Rate(f32),
    /// Given masks, `steps * batch * rows * cols` flags, step-major (for `Simulation::step`:
    /// one step's `batch * rows * cols`).
    Masks(&'a [bool]),
}

/// The training loss (SPEC §3). Both are averaged over every frame of a run and the counted
/// cells (all cells for the absolute variant; contact cells for the relative one), per
/// sample, then over the batch.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum LossKind {
    /// Mean squared error over both coordinates (the reference implementation's loss).
    #[default]
    Mse,
    /// Mean Euclidean distance (the loss the paper's text names).
    #[cfg_attr(feature = "clap", value(name = "distance"))]
    MeanDistance,
}

/// What [`Engine::forward`] should keep besides the final state.
#[derive(Clone, Copy, Debug)]
pub struct ForwardOptions<'a> {
    /// Which cells fire.
    pub fire: Fire<'a>,
    /// `batch * rows * cols` flags, `false` = dead agent; `None` = all alive.
    pub alive: Option<&'a [bool]>,
    /// Keep every frame (the state after each step): memory grows with the steps.
    pub record_frames: bool,
    /// Keep the mean estimate of each sample after each step.
    pub record_means: bool,
}

impl ForwardOptions<'static> {
    /// Fire at `rate`, all alive, record nothing.
    pub fn rate(rate: f32) -> Self {
        ForwardOptions { fire: Fire::Rate(rate), alive: None, record_frames: false, record_means: false }
    }
}

/// What [`Engine::forward`] kept.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ForwardOutput {
    /// Every frame, `[steps][batch][rows][cols][channels]` (empty unless asked for).
    pub frames: Vec<f32>,
    /// The mean estimate of each sample after each step, `[steps][batch]` (empty unless asked
    /// for; `None` where no agent counts, e.g. no contact in the relative variant).
    pub means: Vec<Option<[f32; 2]>>,
}

/// What a training pass scores ([`Engine::training_pass_into`]).
#[derive(Clone, Copy, Debug)]
pub enum Targets<'a> {
    /// A still object: `steps` steps on the states as given, every step scored against the
    /// sample's centre (`batch` centres). The paper's training.
    Still {
        /// One centre per sample.
        centres: &'a [[f32; 2]],
        /// Steps of the run.
        steps: usize,
    },
    /// A moving object: frames of new readings, each run for a few steps with the state
    /// carried over (truncated backpropagation through time over the frames of one call).
    Sequence(FrameSequence<'a>),
}

/// Frames of a moving object for a training pass: `frames = centres.len() / batch`, and the
/// pass runs `frames * steps_per_frame` steps.
#[derive(Clone, Copy, Debug)]
pub struct FrameSequence<'a> {
    /// NCA steps per frame (at least 1).
    pub steps_per_frame: usize,
    /// Every frame's readings, `[frames][batch][rows][cols][sensor]`, written into the sensor
    /// channels before the frame's first step.
    pub readings: &'a [f32],
    /// Every frame's true centre, `[frames][batch]` (units as in [`Targets::Still`]).
    pub centres: &'a [[f32; 2]],
}

/// How a training pass runs ([`Engine::training_pass_into`]).
#[derive(Clone, Copy, Debug)]
pub struct PassOptions<'a> {
    /// Which cells fire (masks: `steps * batch * rows * cols` flags).
    pub fire: Fire<'a>,
    /// `batch * rows * cols` flags, `false` = dead agent; `None` = all alive.
    pub alive: Option<&'a [bool]>,
    /// Dropped neighbour messages: `steps * batch * rows * cols` flags, step-major, `true` =
    /// the cell's neighbours see its state as zeros on that step (its own update still sees
    /// it); `None` = every message arrives. The decentralized runtime
    /// (`ncasense-swarm`) keeps a neighbour's last received state when one delivery is lost
    /// and reads zeros only once the neighbour has been silent longer than its timeout: the
    /// zeros here are that lost neighbour, the harsher of the two.
    pub silent: Option<&'a [bool]>,
    /// The loss.
    pub loss: LossKind,
}

/// Gradients of the batch loss, shaped and ordered as [`NcaModel`]'s tensors (PyTorch order).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Gradients {
    /// `[hidden_units][3C]`.
    pub w1: Vec<f32>,
    /// `[hidden_units]`.
    pub b1: Vec<f32>,
    /// `[update_width][hidden_units]`.
    pub w2: Vec<f32>,
    /// `[update_width]`.
    pub b2: Vec<f32>,
}

impl Gradients {
    /// The four tensors in the order w1, b1, w2, b2.
    pub fn tensors(&self) -> [&[f32]; 4] {
        [&self.w1, &self.b1, &self.w2, &self.b2]
    }
    /// The four tensors, mutable.
    pub fn tensors_mut(&mut self) -> [&mut Vec<f32>; 4] {
        [&mut self.w1, &mut self.b1, &mut self.w2, &mut self.b2]
    }
}

/// The result of a training pass.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LossAndGradients {
    /// The batch loss: the mean of `per_sample`.
    pub loss: f32,
    /// Each sample's loss over all frames.
    pub per_sample: Vec<f32>,
    /// Gradient of `loss`.
    pub gradients: Gradients,
}

/// Input the engine cannot run.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum EngineError {
    /// The model's weights do not fit its configuration.
    #[error("model: {0}")]
    Rule(RuleError),
    /// The estimate needs two channels (x, y).
    #[error("state layout has {found} estimate channels; the engine needs at least 2 (x, y)")]
    EstimateChannels {
        /// Estimate channels of the layout.
        found: usize,
    },
    /// A board needs at least one cell and a batch at least one board.
    #[error("board shape {batch} x {rows} x {cols}: every dimension must be at least 1")]
    EmptyShape {
        /// Batch.
        batch: usize,
        /// Rows.
        rows: usize,
        /// Columns.
        cols: usize,
    },
    /// A board shape whose numbers (`batch * rows * cols` cells of `channels` numbers) do
    /// not fit the engine's indices: more than `u32::MAX` cells, or overflowing `usize`.
    #[error(
        "board shape {batch} x {rows} x {cols} with {channels} channels is too large: at most 4294967295 \
         cells, and batch x rows x cols x channels must fit usize"
    )]
    ShapeTooLarge {
        /// Batch.
        batch: usize,
        /// Rows.
        rows: usize,
        /// Columns.
        cols: usize,
        /// State channels of the model.
        channels: usize,
    },
    /// A buffer has the wrong length.
    #[error("{what} has {found} numbers; the shape needs {expected}")]
    Length {
        /// Which buffer.
        what: &'static str,
        /// What the shape implies.
        expected: usize,
        /// What was given.
        found: usize,
    },
    /// A fire rate outside 0..=1.
    #[error("fire rate {0}; accepted range is 0..=1")]
    FireRate(f32),
    /// A sequence's frames need at least one step each.
    #[error("steps per frame {0}; accepted range is 1 or more")]
    StepsPerFrame(usize),
    /// A NaN or infinite number in an input.
    #[error("{what} holds a non-finite value ({value}) at index {index}")]
    NotFinite {
        /// Which input.
        what: &'static str,
        /// Flat index of the value.
        index: usize,
        /// The value.
        value: f32,
    },
}

/// Check a buffer's length.
fn check_len(what: &'static str, expected: usize, found: usize) -> Result<(), EngineError> {
    if expected == found {
        Ok(())
    } else {
        Err(EngineError::Length { what, expected, found })
    }
}

/// Check that every value is finite.
fn check_finite(what: &'static str, v: &[f32]) -> Result<(), EngineError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(EngineError::NotFinite { what, index, value: v[index] }),
        None => Ok(()),
    }
}

/// The batched engine for one model. Cheap to build; holds the weights in the kernels'
/// layouts (rebuild or call [`Engine::set_weights`] after changing the model).
#[derive(Clone, Debug)]
pub struct Engine {
    core: Core<f32>,
}

/// Reusable buffers of [`Engine::loss_and_gradients_into`] (keep one across training steps).
#[derive(Clone, Debug)]
pub struct TrainWorkspace {
    inner: Workspace<f32>,
}

impl Engine {
    /// An engine on the fastest backend of this CPU.
    pub fn new(model: &NcaModel) -> Result<Self, EngineError> {
        Self::with_backend(model, Backend::detect())
    }

    /// An engine on a given backend (falls back to [`Backend::Portable`] when the CPU lacks
    /// the one asked for, or the model's sizes do not suit it: AVX-512 needs at most 16
    /// channels and 16 residual outputs and a hidden width that is a multiple of 16; AVX2
    /// takes any sizes).
    pub fn with_backend(model: &NcaModel, backend: Backend) -> Result<Self, EngineError> {
        model.rule().map_err(EngineError::Rule)?;
        let layout = model.config.layout;
        if layout.estimate < 2 {
            return Err(EngineError::EstimateChannels { found: layout.estimate });
        }
        let fits =
            layout.channels() <= 16 && layout.update_width() <= 16 && model.config.hidden_units.is_multiple_of(16);
        let backend = match backend {
            Backend::Avx512 if backend.is_available() && fits => Backend::Avx512,
            // Any sizes: a GEMM whose width is not a multiple of 8 runs the portable kernel.
            Backend::Avx2 if backend.is_available() => Backend::Avx2,
            _ => Backend::Portable,
        };
        Ok(Engine { core: Core::new(model, backend) })
    }

    /// Run forward steps of at least [`PARALLEL_MIN_CELLS`] firing cells on rayon's threads
    /// (bands of whole cells; bit-identical results for any thread count). Off by default: on
    /// the 2-vCPU development machine two threads were measured no faster than one (the two
    /// vCPUs share the FMA throughput of about one core); turn it on where cores are real.
    /// The training pass always runs on one thread (its batches are tiny).
    pub fn set_parallel(&mut self, on: bool) {
        self.core.parallel = on;
    }

    /// Whether large forward steps run on several threads (see [`Engine::set_parallel`]).
    pub fn parallel(&self) -> bool {
        self.core.parallel
    }

    /// The backend in use.
    pub fn backend(&self) -> Backend {
        self.core.backend
    }

    /// The model configuration.
    pub fn config(&self) -> &NcaConfig {
        &self.core.config
    }

    /// Take new weights of a model with the same configuration.
    pub fn set_weights(&mut self, model: &NcaModel) -> Result<(), EngineError> {
        model.rule().map_err(EngineError::Rule)?;
        if model.config.layout != self.core.config.layout || model.config.hidden_units != self.core.config.hidden_units
        {
            return Err(EngineError::Length {
                what: "model weights (layout or hidden width changed)",
                expected: self.core.config.parameter_count(),
                found: model.config.parameter_count(),
            });
        }
        self.core.set_weights(model);
        Ok(())
    }

    /// Multiply-adds of one cell update in the MLP (`3C * hidden + hidden * update_width`:
    /// 7,296 for the paper): the agent crate's [`ncasense_agent::MultiplyAdds::dense`]. The
    /// fixed perception adds [`ncasense_agent::MultiplyAdds::perception`] more (405 for
    /// Chebyshev), which [`ncasense_agent::UpdateRule::multiply_adds`] includes.
    pub fn mlp_multiply_adds(&self) -> usize {
        let cfg = &self.core.config;
        ncasense_agent::MultiplyAdds::of(&cfg.layout, cfg.neighbourhood, cfg.hidden_units).dense
    }

    /// Initial states of a batch (SPEC §3), each sample's board as the agent crate's
    /// [`ncasense_agent::initial_board`] writes it: the estimate and constants get the cell's
    /// position (absolute variant) or zero (relative), the sensor channel the reading, hidden
    /// zero. `readings` is `batch * rows * cols * sensor` numbers, row-major per sample.
    pub fn initial_states(&self, shape: BoardShape, readings: &[f32]) -> Result<Vec<f32>, EngineError> {
        self.check_shape(shape)?;
        let cfg = &self.core.config;
        let (s, c) = (cfg.layout.sensor, cfg.layout.channels());
        check_len("readings", shape.cells() * s, readings.len())?;
        check_finite("readings", readings)?;
        let mut out = vec![0.0f32; shape.cells() * c];
        let cells = shape.board_cells();
        let board = cfg.board(shape.rows, shape.cols);
        for (reading, state) in readings.chunks_exact(cells * s).zip(out.chunks_exact_mut(cells * c)) {
            ncasense_agent::initial_board(&cfg.layout, cfg.variant, &board, reading, state);
        }
        Ok(out)
    }

    /// Start a step-by-step run from `states` (see [`Simulation`]).
    pub fn simulation(&self, shape: BoardShape, states: Vec<f32>) -> Result<Simulation<'_>, EngineError> {
        Simulation::new(self, shape, states)
    }

    /// Run `steps` steps on `states` (overwritten with the final states).
    pub fn forward<R: Rng + ?Sized>(
        &self,
        shape: BoardShape,
        states: &mut [f32],
        steps: usize,
        options: &ForwardOptions<'_>,
        rng: &mut R,
    ) -> Result<ForwardOutput, EngineError> {
        self.check_run(shape, states, steps, options.fire, options.alive)?;
        let core = &self.core;
        let geo = core.geo(shape.rows, shape.cols);
        let n = shape.cells();
        if let Some(a) = options.alive {
            grad::zero_dead(states, a, core.dims.c);
        }
        // The caller's buffer and one more, used in turn: memory is two states, not more.
        let mut other = vec![0.0f32; states.len()];
        let mut scratch = driver::Scratch::default();
        let mut fired = Vec::new();
        let mut out = ForwardOutput::default();
        let mut in_other = false;
        for t in 0..steps {
            let fire = match options.fire {
                Fire::Rate(r) => FireStep::Rate(r),
                Fire::Masks(m) => FireStep::Mask(&m[t * n..(t + 1) * n]),
            };
            let (cur, next): (&[f32], &mut [f32]) =
                if in_other { (&other, &mut *states) } else { (&*states, &mut other) };
            core.fired_cells(cur, fire, options.alive, rng, &mut fired);
            core.step(&geo, cur, next, &fired, &mut scratch);
            in_other = !in_other;
            let now: &[f32] = if in_other { &other } else { states };
            if options.record_frames {
                out.frames.extend_from_slice(now);
            }
            if options.record_means {
                let mut means = Vec::new();
                core.mean_estimates(&geo, now, options.alive, &mut means);
                out.means.extend(means);
            }
        }
        if in_other {
            states.copy_from_slice(&other);
        }
        Ok(out)
    }

    /// The board estimate of each sample of a batch of states, by the agent crate's
    /// [`Readout::board_estimate`](ncasense_agent::Readout::board_estimate) (absolute: the
    /// mean of `E` over the alive cells; relative: the mean over alive contact cells of cell
    /// position + `E`, in the estimate's units). `None` where no cell counts (the agent
    /// crate's `None`: no contact in the relative variant, or every agent dead).
    pub fn mean_estimates(
        &self,
        shape: BoardShape,
        states: &[f32],
        alive: Option<&[bool]>,
    ) -> Result<Vec<Option<[f32; 2]>>, EngineError> {
        self.check_shape(shape)?;
        check_len("states", shape.cells() * self.core.dims.c, states.len())?;
        if let Some(a) = alive {
            check_len("alive mask", shape.cells(), a.len())?;
        }
        let mut out = Vec::new();
        self.core.mean_estimates(&self.core.geo(shape.rows, shape.cols), states, alive, &mut out);
        Ok(out)
    }

    /// [`Engine::mean_estimates`] with the spread of the counted agents' estimates around each
    /// sample's board estimate (RMS distance, the estimate's units), by the agent crate's
    /// [`Readout::board_estimate_with_spread`](ncasense_agent::Readout::board_estimate_with_spread):
    /// the input of the stated uncertainty ([`ncasense_agent::uncertainty`]).
    pub fn spread_estimates(
        &self,
        shape: BoardShape,
        states: &[f32],
        alive: Option<&[bool]>,
    ) -> Result<Vec<Option<ncasense_agent::SpreadEstimate>>, EngineError> {
        self.check_shape(shape)?;
        check_len("states", shape.cells() * self.core.dims.c, states.len())?;
        if let Some(a) = alive {
            check_len("alive mask", shape.cells(), a.len())?;
        }
        Ok(self.core.spread_estimates(&self.core.geo(shape.rows, shape.cols), states, alive))
    }

    /// Every agent's estimate of the centre in the board frame, `[batch][rows][cols]`, by the
    /// agent crate's [`Readout::agent_estimate`](ncasense_agent::Readout::agent_estimate)
    /// (absolute: `E`; relative: cell position + `E`), whether or not the agent counts.
    pub fn agent_estimates(&self, shape: BoardShape, states: &[f32]) -> Result<Vec<[f32; 2]>, EngineError> {
        self.check_shape(shape)?;
        check_len("states", shape.cells() * self.core.dims.c, states.len())?;
        let geo = self.core.geo(shape.rows, shape.cols);
        Ok((0..shape.cells()).map(|g| self.core.agent_estimate(&geo, states, g)).collect())
    }

    /// A workspace for [`Engine::loss_and_gradients_into`].
    pub fn workspace(&self) -> TrainWorkspace {
        TrainWorkspace { inner: Workspace::new(&self.core) }
    }

    /// The training pass: run `steps` steps from `states` (overwritten with the final states),
    /// take the loss of every frame against each sample's `centres` (absolute: the centre in
    /// board units for every cell; relative: centre in tiles, board frame, so a contact cell's
    /// target is centre − its position), and write into `out` (its buffers are reused) the
    /// per-sample losses and the gradient of their mean with respect to `w1, b1, w2, b2`.
    /// [`Engine::training_pass_into`] with [`Targets::Still`], all agents alive.
    #[allow(clippy::too_many_arguments)]
    pub fn loss_and_gradients_into<R: Rng + ?Sized>(
        &self,
        shape: BoardShape,
        states: &mut [f32],
        centres: &[[f32; 2]],
        steps: usize,
        fire: Fire<'_>,
        loss: LossKind,
        rng: &mut R,
        workspace: &mut TrainWorkspace,
        out: &mut LossAndGradients,
    ) -> Result<(), EngineError> {
        let options = PassOptions { fire, alive: None, silent: None, loss };
        self.training_pass_into(shape, states, Targets::Still { centres, steps }, &options, rng, workspace, out)
    }

    /// The training pass, general form: run the `targets`' steps from `states` (overwritten
    /// with the final states; for a [`Targets::Sequence`] each frame's readings are written
    /// into the sensor channels before its first step, the rest of the state carries over, as
    /// [`Simulation::set_readings`] does live), take the loss of every step against the
    /// centres of its frame, and write into `out` the per-sample losses and the gradient of
    /// their mean with respect to `w1, b1, w2, b2`. Dead agents (`options.alive`) neither
    /// update nor pass on a state, and do not count in the loss; silent cells
    /// (`options.silent`) pass on zeros for a step.
    #[allow(clippy::too_many_arguments)]
    pub fn training_pass_into<R: Rng + ?Sized>(
        &self,
        shape: BoardShape,
        states: &mut [f32],
        targets: Targets<'_>,
        options: &PassOptions<'_>,
        rng: &mut R,
        workspace: &mut TrainWorkspace,
        out: &mut LossAndGradients,
    ) -> Result<(), EngineError> {
        self.check_shape(shape)?;
        let frames = match targets {
            Targets::Still { centres, steps } => {
                check_len("centres", shape.batch, centres.len())?;
                grad::PassFrames::still(centres, steps)
            }
            Targets::Sequence(seq) => {
                if seq.steps_per_frame == 0 {
                    return Err(EngineError::StepsPerFrame(0));
                }
                if seq.centres.is_empty() || !seq.centres.len().is_multiple_of(shape.batch) {
                    return Err(EngineError::Length {
                        what: "sequence centres (frames x batch)",
                        expected: shape.batch * (seq.centres.len() / shape.batch).max(1),
                        found: seq.centres.len(),
                    });
                }
                let frames = seq.centres.len() / shape.batch;
                let sensor = self.core.config.layout.sensor;
                check_len(
                    "sequence readings (frames x cells x sensor)",
                    frames * shape.cells() * sensor,
                    seq.readings.len(),
                )?;
                check_finite("sequence readings", seq.readings)?;
                grad::PassFrames {
                    frames,
                    steps_per_frame: seq.steps_per_frame,
                    centres: seq.centres,
                    readings: Some(seq.readings),
                }
            }
        };
        let steps = frames.steps();
        self.check_run(shape, states, steps, options.fire, options.alive)?;
        if let Some(q) = options.silent {
            check_len("silent mask (steps x cells)", steps * shape.cells(), q.len())?;
        }
        check_finite("centres", frames.centres.as_flattened())?;
        let ws = &mut workspace.inner;
        let per = self.core.loss_and_grad(
            shape.rows,
            shape.cols,
            states,
            frames,
            options.fire,
            options.alive,
            options.silent,
            options.loss,
            rng,
            ws,
        );
        out.per_sample.clear();
        out.per_sample.extend(per.iter().map(|&v| v as f32));
        out.loss = (per.iter().sum::<f64>() / per.len() as f64) as f32;
        let [w1, b1, w2, b2] = ws.grads.to_model_order(&self.core.dims);
        out.gradients = Gradients { w1, b1, w2, b2 };
        Ok(())
    }

    fn check_shape(&self, shape: BoardShape) -> Result<(), EngineError> {
        if shape.batch == 0 || shape.rows == 0 || shape.cols == 0 {
            return Err(EngineError::EmptyShape { batch: shape.batch, rows: shape.rows, cols: shape.cols });
        }
        // Overflow-safe: the kernels index cells with `u32` and numbers with `usize`.
        let channels = self.core.dims.c;
        let cells = shape.batch.checked_mul(shape.rows).and_then(|n| n.checked_mul(shape.cols));
        match cells {
            Some(cells) if cells <= u32::MAX as usize && cells.checked_mul(channels).is_some() => Ok(()),
            _ => Err(EngineError::ShapeTooLarge { batch: shape.batch, rows: shape.rows, cols: shape.cols, channels }),
        }
    }

    fn check_run(
        &self,
        shape: BoardShape,
        states: &[f32],
        steps: usize,
        fire: Fire<'_>,
        alive: Option<&[bool]>,
    ) -> Result<(), EngineError> {
        self.check_shape(shape)?;
        check_len("states", shape.cells() * self.core.dims.c, states.len())?;
        check_finite("states", states)?;
        match fire {
            Fire::Rate(r) if !(0.0..=1.0).contains(&r) => return Err(EngineError::FireRate(r)),
            Fire::Masks(m) => check_len("fire masks", steps * shape.cells(), m.len())?,
            _ => {}
        }
        if let Some(a) = alive {
            check_len("alive mask", shape.cells(), a.len())?;
        }
        Ok(())
    }

    pub(crate) fn core(&self) -> &Core<f32> {
        &self.core
    }
}

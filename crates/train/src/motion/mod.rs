//! Training for moving objects: truncated backpropagation through time over windows of frames,
//! the state carried from window to window through a pool (issue 18, part 3).
//!
//! The paper trains on objects lying still, and a model so trained already tracks a moving
//! object when its state is carried from frame to frame (`experiments::tracking`); but it
//! was never asked to follow, so at few steps per frame its agents lag. The
//! [`MotionTrainer`] asks for exactly that. Its pool holds entries that are either a place in
//! a run of consecutive frames of a moving object ([`MotionData`], from a data set of format
//! version 2) or an object lying still (a sample of the static [`TrainingData`], drawn afresh
//! for every window as the paper's pool does). Each training step draws a batch of entries
//! and runs a window of `window` frames with `steps_per_frame` NCA steps per frame through
//! [`Engine::training_pass_into`]: each frame's readings are written into the sensor channel
//! before its first step, every step is scored against its own frame's centre, and the
//! gradient flows back through the whole window. Adam (per-tensor normalised gradients, as
//! the pool trainer) updates the weights, optionally averaged ([`MotionConfig::ema_decay`]).
//! The final states go back to the pool with the entry's frame advanced by one window; a run
//! with no whole window left restarts as a fresh entry from a fresh initial state, and the
//! `reset_fraction` of the batch with the highest loss is reset too (as the static pool
//! does), so the model also learns to start from scratch anywhere in a sequence.
//!
//! The result is a normal model file ([`MotionMetadata`] says in its metadata that it was
//! trained for motion and with how many steps per frame). Training is seeded: the same seed,
//! settings and data give the same weights.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use rand::seq::index::sample as sample_indices;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::adam::{Adam, AdamConfig};
use super::curve::{CurvePoint, LossCurve};
use super::data::{DataError, TrainingData};
use super::pool::{
    check_optimizer, check_sizes, Optimizer, StepReport, TrainConfig, TrainError, MAX_RECORDED_CELL_STEPS,
};
use super::schedule::{Ema, LrSchedule};
use ncasense_engine::{
    BoardShape, Engine, Fire, FrameSequence, LossAndGradients, LossKind, PassOptions, Targets, TrainWorkspace,
};
use ncasense_model::{NcaConfig, NcaModel, StepRange};

mod args;
mod data;
mod pool;
#[cfg(test)]
mod tests;

pub use args::{train_motion, MotionArgs, MotionTrained};
pub use data::{FrameRun, MotionData};
pub use pool::{Entry, EntryDraw};

/// The most NCA steps per frame (1000, as the tracking experiment accepts).
pub const MAX_STEPS_PER_FRAME: usize = 1000;

/// The most frames per window (1000).
pub const MAX_WINDOW: usize = 1000;

/// The metadata key of a model trained for motion (JSON of [`MotionMetadata`]).
pub const MOTION_METADATA_KEY: &str = "ncasense_motion";

/// Everything the motion trainer does, settable.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MotionConfig {
    /// NCA steps per frame (2; `1..=MAX_STEPS_PER_FRAME`).
    pub steps_per_frame: usize,
    /// Frames per window, the span of the backpropagation (8; `1..=MAX_WINDOW`).
    pub window: usize,
    /// Probability that a fresh pool entry is an object lying still rather than a moving one
    /// (0.5; `0..=1`; above 0 it needs static samples).
    pub still_share: f32,
    /// Entries kept in the pool (1000).
    pub pool_size: usize,
    /// Entries drawn per step (10).
    pub batch_size: usize,
    /// Optimisation steps (5000).
    pub steps: usize,
    /// Share of the batch with the highest loss reset to fresh entries after each step (0.15).
    pub reset_fraction: f32,
    /// The loss.
    pub loss: LossKind,
    /// Divide each tensor's gradient by its L2 norm + 1e-8 (true).
    pub normalize_gradients: bool,
    /// Adam's settings.
    pub adam: AdamConfig,
    /// Fire rate; `None`: the model's.
    pub fire_rate: Option<f32>,
    /// Seed of every random choice (pool, batches, fire masks; a fresh model's init).
    pub seed: u64,
    /// Learning-rate schedule.
    pub schedule: LrSchedule,
    /// Decay of an exponential moving average of the weights; `None`: the last weights.
    pub ema_decay: Option<f32>,
}

impl Default for MotionConfig {
    fn default() -> Self {
        MotionConfig::with_training(&TrainConfig::default(), 2, 8, 0.5)
    }
}

impl MotionConfig {
    /// The pool trainer's settings (pool, batch, steps, resets, loss, Adam, fire rate, seed,
    /// schedule, weight average) with the motion settings; not its fault rates (the improved
    /// protocol's dead agents included): the motion trainer draws no faults.
    pub fn with_training(train: &TrainConfig, steps_per_frame: usize, window: usize, still_share: f32) -> Self {
        MotionConfig {
            steps_per_frame,
            window,
            still_share,
            pool_size: train.pool_size,
            batch_size: train.batch_size,
            steps: train.steps,
            reset_fraction: train.reset_fraction,
            loss: train.loss,
            normalize_gradients: train.normalize_gradients,
            adam: train.adam,
            fire_rate: train.fire_rate,
            seed: train.seed,
            schedule: train.schedule,
            ema_decay: train.ema_decay,
        }
    }

    /// NCA steps of one window.
    pub fn window_steps(&self) -> usize {
        self.window.saturating_mul(self.steps_per_frame)
    }

    /// Check every setting for a board of `rows x cols` (see [`check_sizes`] for the pool's
    /// limits); `with_still`: whether static samples are given.
    pub fn validate(&self, rows: usize, cols: usize, with_still: bool) -> Result<(), TrainError> {
        let setting = |name, value: String, range| Err(TrainError::Setting { name, value, range });
        if !(1..=MAX_STEPS_PER_FRAME).contains(&self.steps_per_frame) {
            return setting("steps_per_frame", self.steps_per_frame.to_string(), "1..=1000 (MAX_STEPS_PER_FRAME)");
        }
        if !(1..=MAX_WINDOW).contains(&self.window) {
            return setting("window", self.window.to_string(), "1..=1000 (MAX_WINDOW)");
        }
        if !(0.0..=1.0).contains(&self.still_share) {
            return setting("still_share", self.still_share.to_string(), "0..=1");
        }
        if self.still_share > 0.0 && !with_still {
            return setting("still_share", self.still_share.to_string(), "0 without static samples");
        }
        let steps = self.window_steps();
        let recorded = self.batch_size.checked_mul(rows.saturating_mul(cols)).and_then(|n| n.checked_mul(steps));
        if steps > ncasense_model::io::metadata::MAX_STEPS || recorded.is_none_or(|n| n > MAX_RECORDED_CELL_STEPS) {
            return setting(
                "window",
                format!(
                    "{} x {} steps per frame (batch {} of {rows} x {cols})",
                    self.window, self.steps_per_frame, self.batch_size
                ),
                "window * steps_per_frame <= 100000 and batch * rows * cols * window * steps_per_frame <= 1048576",
            );
        }
        let as_pool = TrainConfig {
            pool_size: self.pool_size,
            batch_size: self.batch_size,
            steps: self.steps,
            nca_steps: Some(StepRange { min: steps, max: steps + 1 }),
            ..TrainConfig::default()
        };
        check_sizes(&as_pool, StepRange { min: steps, max: steps + 1 }, rows, cols)?;
        check_optimizer(self.reset_fraction, self.fire_rate, self.adam, self.schedule, self.ema_decay)?;
        Ok(())
    }
}

/// Why motion training could not start or go on.
#[derive(Debug, thiserror::Error)]
pub enum MotionError {
    /// The trainer refused a setting, the data or the engine's run.
    #[error(transparent)]
    Train(#[from] TrainError),
    /// The motion data were refused.
    #[error(transparent)]
    Data(#[from] DataError),
    /// The data set has no sequence with a stored frame.
    #[error("the motion data set has no sequences (generate one with `ncasense data generate --motion ...`)")]
    NoSequences,
    /// No run of consecutive frames is as long as a window.
    #[error("--window {window}: no sequence has {window} consecutive frames (the longest has {longest}); accepted range is 1..={longest}")]
    WindowTooLong {
        /// Frames per window.
        window: usize,
        /// The longest run.
        longest: usize,
    },
    /// A run's readings do not fit its frames.
    #[error("motion data run {run}: {frames} frames of {cells} cells need {} readings, found {found}", frames * cells)]
    RunLength {
        /// The run.
        run: usize,
        /// Its frames.
        frames: usize,
        /// Cells per board.
        cells: usize,
        /// Readings found.
        found: usize,
    },
    /// A reading or centre is NaN or infinite.
    #[error("motion data sequence {sequence}: a reading or centre is not finite")]
    NotFinite {
        /// The sequence.
        sequence: u32,
    },
    /// The static samples are for another board than the motion data.
    #[error("the static samples are for {still_rows} x {still_cols} boards, the motion data for {rows} x {cols}")]
    BoardMismatch {
        /// Rows of the motion data.
        rows: usize,
        /// Columns of the motion data.
        cols: usize,
        /// Rows of the static samples.
        still_rows: usize,
        /// Columns of the static samples.
        still_cols: usize,
    },
    /// A file could not be read.
    #[error("{what} {}: {message}", path.display())]
    Read {
        /// What the file is (e.g. `--motion`).
        what: &'static str,
        /// The path.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// The uncertainty radius could not be calibrated.
    #[error(transparent)]
    Calibration(#[from] crate::uncertainty::CalibrationError),
    /// The static samples could not be divided for the radius's calibration.
    #[error(transparent)]
    Holdout(#[from] crate::uncertainty::holdout::HoldoutError),
    /// Motion training from a data set is for the absolute variant.
    #[error("--motion trains the absolute variant (the sequences' centres are in mm); use --variant absolute")]
    Variant,
    /// The `ncasense_motion` metadata is not valid JSON of [`MotionMetadata`].
    #[error("metadata key ncasense_motion: {0}")]
    BadMetadata(String),
}

/// What a model file says about its motion training (metadata key
/// [`MOTION_METADATA_KEY`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionMetadata {
    /// Always `"motion"`: the model was trained on moving objects.
    pub trained_for: String,
    /// NCA steps per frame it was trained with (run it with as many: `live --steps-per-frame`).
    pub steps_per_frame: usize,
    /// Frames per training window.
    pub window: usize,
    /// Runs of consecutive frames trained on.
    pub runs: usize,
    /// Frames in those runs.
    pub frames: usize,
    /// The model it was fine-tuned from, when not trained from a fresh initialisation.
    pub fine_tuned_from: Option<String>,
    /// The trainer's settings.
    pub training: MotionConfig,
}

impl MotionMetadata {
    /// The metadata entries to save beside the weights.
    pub fn to_metadata(&self) -> BTreeMap<String, String> {
        let json = serde_json::to_string(self).unwrap_or_default();
        [(MOTION_METADATA_KEY.to_string(), json)].into()
    }

    /// The motion metadata of a loaded file's metadata; `Ok(None)` when it has none.
    pub fn from_metadata(metadata: &BTreeMap<String, String>) -> Result<Option<Self>, MotionError> {
        match metadata.get(MOTION_METADATA_KEY) {
            None => Ok(None),
            Some(json) => serde_json::from_str(json).map(Some).map_err(|e| MotionError::BadMetadata(e.to_string())),
        }
    }
}

/// The motion trainer (see the module docs).
pub struct MotionTrainer<'d> {
    config: MotionConfig,
    model: NcaModel,
    engine: Engine,
    data: &'d MotionData,
    still: Option<&'d TrainingData>,
    draw: EntryDraw,
    entries: Vec<Entry>,
    states: Vec<f32>,
    rng: ChaCha8Rng,
    adam: Adam,
    ema: Option<Ema>,
    workspace: TrainWorkspace,
    pass: LossAndGradients,
    batch: Vec<f32>,
    readings: Vec<f32>,
    centres: Vec<[f32; 2]>,
    curve: LossCurve,
    step: usize,
    started: Instant,
}

impl<'d> MotionTrainer<'d> {
    /// A trainer for a fresh model (paper initialisation, seeded by `config.seed`).
    pub fn new(
        model_config: NcaConfig,
        config: MotionConfig,
        data: &'d MotionData,
        still: Option<&'d TrainingData>,
    ) -> Result<Self, MotionError> {
        let mut init_rng = ChaCha8Rng::seed_from_u64(config.seed);
        Self::with_model(NcaModel::new(model_config, &mut init_rng), config, data, still)
    }

    /// A trainer that goes on from `model` (e.g. fine-tuning a model trained on objects lying
    /// still).
    pub fn with_model(
        model: NcaModel,
        config: MotionConfig,
        data: &'d MotionData,
        still: Option<&'d TrainingData>,
    ) -> Result<Self, MotionError> {
        data.validate()?;
        if let Some(s) = still {
            s.validate()?;
            if (s.rows, s.cols) != (data.rows, data.cols) {
                let (rows, cols, still_rows, still_cols) = (data.rows, data.cols, s.rows, s.cols);
                return Err(MotionError::BoardMismatch { rows, cols, still_rows, still_cols });
            }
        }
        let sensor = model.config.layout.sensor;
        if sensor != 1 {
            return Err(DataError::SensorChannels { rows: data.rows, cols: data.cols, sensor }.into());
        }
        config.validate(data.rows, data.cols, still.is_some())?;
        let draw =
            EntryDraw::new(data, config.window, config.still_share).ok_or_else(|| MotionError::WindowTooLong {
                window: config.window,
                longest: data.runs.iter().map(FrameRun::frames).max().unwrap_or(0),
            })?;
        let engine = Engine::new(&model).map_err(TrainError::from)?;
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        rng.set_stream(1);
        let lengths: Vec<usize> = model.parameters().iter().map(|t| t.len()).collect();
        let ema = config.ema_decay.map(|d| Ema::new(d, &model.parameters()));
        let mut trainer = MotionTrainer {
            config,
            adam: Adam::new(config.adam, &lengths),
            ema,
            workspace: engine.workspace(),
            model,
            engine,
            data,
            still,
            draw,
            entries: Vec::with_capacity(config.pool_size),
            states: Vec::new(),
            rng,
            pass: LossAndGradients::default(),
            batch: Vec::new(),
            readings: Vec::new(),
            centres: Vec::new(),
            curve: LossCurve::default(),
            step: 0,
            started: Instant::now(),
        };
        let per = trainer.per_state();
        trainer.states.try_reserve_exact(config.pool_size * per).map_err(|_| TrainError::Setting {
            name: "pool_size",
            value: config.pool_size.to_string(),
            range: "a pool that fits in memory",
        })?;
        for _ in 0..config.pool_size {
            let (entry, state) = trainer.fresh_entry()?;
            trainer.entries.push(entry);
            trainer.states.extend_from_slice(&state);
        }
        Ok(trainer)
    }

    fn per_state(&self) -> usize {
        self.data.cells() * self.model.config.layout.channels()
    }

    /// A fresh entry and its initial state (from its first frame's readings; for a still
    /// entry, from a random static sample's).
    fn fresh_entry(&mut self) -> Result<(Entry, Vec<f32>), TrainError> {
        let entry = self.draw.fresh(self.data, &mut self.rng);
        let reading = match (entry, self.still) {
            (Entry::Moving { run, next_frame }, _) => self.data.reading(run, next_frame),
            (Entry::Still, Some(still)) => still.reading(self.rng.gen_range(0..still.len())),
            (Entry::Still, None) => unreachable!("still entries are drawn only with static samples"),
        };
        let state = self.engine.initial_states(BoardShape::new(1, self.data.rows, self.data.cols), reading)?;
        Ok((entry, state))
    }

    /// The settings.
    pub fn config(&self) -> &MotionConfig {
        &self.config
    }

    /// The model as trained so far (the last weights).
    pub fn model(&self) -> &NcaModel {
        &self.model
    }

    /// The pool's entries (where each stands).
    pub fn entries(&self) -> &[Entry] {
        &self.entries
    }

    /// The model to keep: the moving average of the weights when [`MotionConfig::ema_decay`]
    /// is set, otherwise the last weights.
    pub fn averaged_model(&self) -> NcaModel {
        let mut m = self.model.clone();
        if let Some(ema) = &self.ema {
            for (dst, src) in m.parameters_mut().into_iter().zip(ema.tensors()) {
                dst.copy_from_slice(src);
            }
        }
        m
    }

    /// The loss of every step so far.
    pub fn curve(&self) -> &LossCurve {
        &self.curve
    }

    /// Steps done.
    pub fn steps_done(&self) -> usize {
        self.step
    }

    /// What the saved model's metadata says about this training.
    pub fn metadata(&self, fine_tuned_from: Option<String>) -> MotionMetadata {
        MotionMetadata {
            trained_for: "motion".into(),
            steps_per_frame: self.config.steps_per_frame,
            window: self.config.window,
            runs: self.data.runs.len(),
            frames: self.data.frames(),
            fine_tuned_from,
            training: self.config,
        }
    }

    /// One training step: a batch of entries, one window each, backward through the window,
    /// Adam, the entries advanced (finished runs and the worst entries restarted).
    pub fn step(&mut self) -> Result<StepReport, TrainError> {
        if self.step == 0 {
            self.started = Instant::now();
        }
        let cfg = self.config;
        let (batch, window, cells, per) = (cfg.batch_size, cfg.window, self.data.cells(), self.per_state());
        let idx = sample_indices(&mut self.rng, cfg.pool_size, batch).into_vec();
        self.batch.clear();
        self.readings.clear();
        self.readings.resize(window * batch * cells, 0.0);
        self.centres.clear();
        self.centres.resize(window * batch, [0.0; 2]);
        for (b, &p) in idx.iter().enumerate() {
            self.batch.extend_from_slice(&self.states[p * per..(p + 1) * per]);
            let still_sample = match (self.entries[p], self.still) {
                (Entry::Still, Some(still)) => Some(self.rng.gen_range(0..still.len())),
                _ => None,
            };
            for f in 0..window {
                let (reading, centre) = match (self.entries[p], self.still, still_sample) {
                    (Entry::Moving { run, next_frame }, _, _) => {
                        (self.data.reading(run, next_frame + f), self.data.runs[run].centres[next_frame + f])
                    }
                    (Entry::Still, Some(still), Some(s)) => (still.reading(s), still.targets[s]),
                    _ => unreachable!("still entries are drawn only with static samples"),
                };
                let at = (f * batch + b) * cells;
                self.readings[at..at + cells].copy_from_slice(reading);
                self.centres[f * batch + b] = centre;
            }
        }
        let shape = BoardShape::new(batch, self.data.rows, self.data.cols);
        let frames =
            FrameSequence { steps_per_frame: cfg.steps_per_frame, readings: &self.readings, centres: &self.centres };
        let fire = Fire::Rate(cfg.fire_rate.unwrap_or(self.model.config.fire_rate));
        let options = PassOptions { fire, alive: None, silent: None, loss: cfg.loss };
        self.engine.training_pass_into(
            shape,
            &mut self.batch,
            Targets::Sequence(frames),
            &options,
            &mut self.rng,
            &mut self.workspace,
            &mut self.pass,
        )?;
        self.step += 1;
        let loss = self.pass.loss;
        let optimizer = Optimizer { adam: &mut self.adam, ema: self.ema.as_mut() };
        let (norm, schedule) = (cfg.normalize_gradients, cfg.schedule);
        optimizer.update((self.step, cfg.steps), norm, schedule, &mut self.pass, &mut self.model, &mut self.engine)?;

        // The worst entries restart; the others move on by one window (a finished run
        // restarts too); then the states go back to the pool.
        let n_reset = ((cfg.reset_fraction as f64) * batch as f64 + 1e-9).floor() as usize;
        let mut order: Vec<usize> = (0..batch).collect();
        order.sort_by(|&a, &b| self.pass.per_sample[b].total_cmp(&self.pass.per_sample[a]));
        let mut reset = vec![false; batch];
        for &b in &order[..n_reset] {
            reset[b] = true;
        }
        for (b, &p) in idx.iter().enumerate() {
            let next = if reset[b] { None } else { self.draw.advanced(self.data, self.entries[p]) };
            match next {
                Some(entry) => {
                    self.entries[p] = entry;
                    self.states[p * per..(p + 1) * per].copy_from_slice(&self.batch[b * per..(b + 1) * per]);
                }
                None => {
                    let (entry, state) = self.fresh_entry()?;
                    self.entries[p] = entry;
                    self.states[p * per..(p + 1) * per].copy_from_slice(&state);
                }
            }
        }
        let nca_steps = cfg.window_steps();
        let report = StepReport {
            step: self.step,
            total: cfg.steps,
            loss,
            per_sample: self.pass.per_sample.clone(),
            nca_steps,
            elapsed_s: self.started.elapsed().as_secs_f64(),
        };
        self.curve.points.push(CurvePoint { step: self.step, loss, nca_steps, elapsed_s: report.elapsed_s });
        Ok(report)
    }

    /// Run the remaining steps up to `config.steps`, calling `progress` after each.
    pub fn run(&mut self, mut progress: impl FnMut(&StepReport)) -> Result<(), TrainError> {
        while self.step < self.config.steps {
            let r = self.step()?;
            progress(&r);
        }
        Ok(())
    }
}

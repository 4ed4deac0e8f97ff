//! The pool trainer of the paper (SPEC §3): a pool of persistent states, a random batch per
//! step with fresh sensor values written into `V`, backward through all frames, per-tensor
//! gradient normalisation, Adam, the worst samples reset, the batch written back.

use std::time::Instant;

use rand::seq::index::sample as sample_indices;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::adam::{normalize_gradient, Adam, AdamConfig};
use super::curve::{CurvePoint, LossCurve};
use super::data::{DataError, TrainingData};
use super::faults::{FaultRates, FaultSampler};
use super::schedule::{Ema, LrSchedule};
use ncasense_engine::{
    BoardShape, Engine, EngineError, Fire, LossAndGradients, LossKind, PassOptions, Targets, TrainWorkspace,
};
use ncasense_model::{NcaConfig, NcaModel, StepRange};

/// The most states a pool may keep (`pool_size`, 1,000,000).
pub const MAX_POOL: usize = 1_000_000;

/// The most cells the pool's states may hold together (`pool_size * rows * cols`, 2^24 =
/// 16,777,216: about 1 GB of `f32` for the paper's 15 channels; the paper's pool holds 16,000).
pub const MAX_POOL_CELLS: usize = 1 << 24;

/// The most cell-steps one training step records for the backward pass (`batch_size * rows *
/// cols * (most NCA steps)`, 2^20 = 1,048,576: about 750 MB of perception vectors and hidden
/// activations; the paper's settings record 4,640).
pub const MAX_RECORDED_CELL_STEPS: usize = 1 << 20;

/// The most optimisation steps of one run (`steps`, 10,000,000; the loss curve keeps a point
/// per step).
pub const MAX_TRAIN_STEPS: usize = 10_000_000;

/// Everything the trainer does, settable (the defaults are the reference's settings).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TrainConfig {
    /// States kept in the pool (1000).
    pub pool_size: usize,
    /// States drawn per step (10).
    pub batch_size: usize,
    /// Optimisation steps (5000).
    pub steps: usize,
    /// Share of the batch with the highest loss reset to fresh states after each step (0.15;
    /// `floor(share * batch)` samples).
    pub reset_fraction: f32,
    /// The loss.
    pub loss: LossKind,
    /// Divide each tensor's gradient by its L2 norm + 1e-8 (true).
    pub normalize_gradients: bool,
    /// Adam's settings.
    pub adam: AdamConfig,
    /// NCA steps per run; `None`: the model's step range.
    pub nca_steps: Option<StepRange>,
    /// Fire rate; `None`: the model's.
    pub fire_rate: Option<f32>,
    /// Seed of every random choice (model init, pool, batches, fire masks).
    pub seed: u64,
    /// Learning-rate schedule (constant, as in the paper).
    pub schedule: LrSchedule,
    /// Decay of an exponential moving average of the weights, in `0..1`
    /// ([`PoolTrainer::averaged_model`]); `None` (the paper): no average.
    pub ema_decay: Option<f32>,
    /// Faults drawn for every training sample ([`crate::faults`]); none (the paper) by default,
    /// and then left out of the settings' JSON.
    #[serde(skip_serializing_if = "FaultRates::is_none")]
    pub faults: FaultRates,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            pool_size: 1000,
            batch_size: 10,
            steps: 5000,
            reset_fraction: 0.15,
            loss: LossKind::Mse,
            normalize_gradients: true,
            adam: AdamConfig::default(),
            nca_steps: None,
            fire_rate: None,
            seed: 0,
            schedule: LrSchedule::Constant,
            ema_decay: None,
            faults: FaultRates::none(),
        }
    }
}

/// Why training could not start or go on.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The data were refused.
    #[error(transparent)]
    Data(#[from] DataError),
    /// The engine refused the run.
    #[error(transparent)]
    Engine(#[from] EngineError),
    /// A setting outside its range.
    #[error("training setting {name} = {value}; accepted range is {range}")]
    Setting {
        /// The setting.
        name: &'static str,
        /// Its value.
        value: String,
        /// What is accepted.
        range: &'static str,
    },
    /// The loss became NaN or infinite.
    #[error("training diverged at step {step}: the loss is {loss}")]
    Diverged {
        /// The step.
        step: usize,
        /// The loss.
        loss: f32,
    },
}

/// Check the sizes of a run against [`MAX_POOL`], [`MAX_POOL_CELLS`], [`MAX_TRAIN_STEPS`],
/// [`MAX_RECORDED_CELL_STEPS`] and the model's step limit
/// ([`MAX_STEPS`](ncasense_model::io::metadata::MAX_STEPS)), without overflow, for a board of
/// `rows x cols` (its own limit checked by [`TrainingData::validate`]); `model_steps` is the
/// model's step range, used when `train.nca_steps` is `None`. [`PoolTrainer::new`] calls it
/// before anything is allocated.
pub fn check_sizes(train: &TrainConfig, model_steps: StepRange, rows: usize, cols: usize) -> Result<(), TrainError> {
    let setting = |name, value: String, range| Err(TrainError::Setting { name, value, range });
    let cells = rows.saturating_mul(cols);
    if train.pool_size == 0 || train.pool_size > MAX_POOL {
        return setting("pool_size", train.pool_size.to_string(), "1..=1000000 (MAX_POOL)");
    }
    if train.pool_size.checked_mul(cells).is_none_or(|n| n > MAX_POOL_CELLS) {
        return setting(
            "pool_size",
            format!("{} (x {rows} x {cols} cells)", train.pool_size),
            "pool_size * rows * cols <= 16777216 (MAX_POOL_CELLS)",
        );
    }
    if train.batch_size == 0 || train.batch_size > train.pool_size {
        return setting("batch_size", train.batch_size.to_string(), "1..=pool_size");
    }
    if train.steps > MAX_TRAIN_STEPS {
        return setting("steps", train.steps.to_string(), "0..=10000000 (MAX_TRAIN_STEPS)");
    }
    let steps = train.nca_steps.unwrap_or(model_steps);
    let max_steps = ncasense_model::io::metadata::MAX_STEPS;
    if steps.min == 0 || steps.max < steps.min || steps.max > max_steps + 1 {
        return setting(
            "nca_steps",
            format!("{}..{}", steps.min, steps.max),
            "1 <= min <= max <= 100001 (half-open; MAX_STEPS = 100000)",
        );
    }
    // The most steps a run draws: `max - 1` for a range, `min` for an empty or single one.
    let most = (steps.max.saturating_sub(1)).max(steps.min);
    let recorded = train.batch_size.checked_mul(cells).and_then(|n| n.checked_mul(most));
    if recorded.is_none_or(|n| n > MAX_RECORDED_CELL_STEPS) {
        return setting(
            "nca_steps",
            format!("{}..{} (batch {} of {rows} x {cols})", steps.min, steps.max, train.batch_size),
            "batch_size * rows * cols * (most NCA steps) <= 1048576 (MAX_RECORDED_CELL_STEPS)",
        );
    }
    Ok(())
}

/// What one training step did (for progress displays and curves).
#[derive(Clone, Debug, PartialEq)]
pub struct StepReport {
    /// 1-based step number.
    pub step: usize,
    /// Of how many.
    pub total: usize,
    /// Batch loss (mean of `per_sample`).
    pub loss: f32,
    /// Each batch sample's loss over all frames.
    pub per_sample: Vec<f32>,
    /// NCA steps of this run.
    pub nca_steps: usize,
    /// Seconds since training started.
    pub elapsed_s: f64,
}

/// The pool trainer.
pub struct PoolTrainer<'d> {
    config: TrainConfig,
    model: NcaModel,
    engine: Engine,
    data: &'d TrainingData,
    shape: BoardShape,
    pool: Vec<f32>,
    pool_targets: Vec<[f32; 2]>,
    rng: ChaCha8Rng,
    adam: Adam,
    ema: Option<Ema>,
    faults: Option<FaultSampler>,
    workspace: TrainWorkspace,
    pass: LossAndGradients,
    batch: Vec<f32>,
    batch_targets: Vec<[f32; 2]>,
    curve: LossCurve,
    step: usize,
    started: Instant,
}

impl<'d> PoolTrainer<'d> {
    /// A trainer for a fresh model (paper initialisation, seeded by `train.seed`).
    pub fn new(model_config: NcaConfig, train: TrainConfig, data: &'d TrainingData) -> Result<Self, TrainError> {
        let mut init_rng = ChaCha8Rng::seed_from_u64(train.seed);
        let model = NcaModel::new(model_config, &mut init_rng);
        Self::with_model(model, train, data)
    }

    /// A trainer that goes on from a given model.
    pub fn with_model(model: NcaModel, train: TrainConfig, data: &'d TrainingData) -> Result<Self, TrainError> {
        data.validate()?;
        let layout = model.config.layout;
        if layout.sensor != 1 {
            return Err(DataError::SensorChannels { rows: data.rows, cols: data.cols, sensor: layout.sensor }.into());
        }
        check_sizes(&train, model.config.steps, data.rows, data.cols)?;
        let setting = |name, value: String, range| Err(TrainError::Setting { name, value, range });
        check_optimizer(train.reset_fraction, train.fire_rate, train.adam, train.schedule, train.ema_decay)?;
        if let Err(e) = train.faults.check() {
            return setting(
                "faults",
                format!("{} ({e})", train.faults),
                "each rate in 0..=1, zeroed + stuck + drift <= 1",
            );
        }
        let faults = (!train.faults.is_none()).then(|| FaultSampler::new(train.faults, train.seed, &data.readings));
        let engine = Engine::new(&model)?;
        let mut rng = ChaCha8Rng::seed_from_u64(train.seed);
        rng.set_stream(1);
        let pool_shape = BoardShape::new(train.pool_size, data.rows, data.cols);
        let mut readings = Vec::new();
        readings.try_reserve_exact(pool_shape.cells()).map_err(|_| TrainError::Setting {
            name: "pool_size",
            value: train.pool_size.to_string(),
            range: "a pool that fits in memory",
        })?;
        let mut pool_targets = Vec::with_capacity(train.pool_size);
        for _ in 0..train.pool_size {
            let i = rng.gen_range(0..data.len());
            readings.extend_from_slice(data.reading(i));
            pool_targets.push(data.targets[i]);
        }
        let pool = engine.initial_states(pool_shape, &readings)?;
        let lengths: Vec<usize> = model.parameters().iter().map(|t| t.len()).collect();
        let workspace = engine.workspace();
        let ema = train.ema_decay.map(|d| Ema::new(d, &model.parameters()));
        Ok(PoolTrainer {
            config: train,
            adam: Adam::new(train.adam, &lengths),
            ema,
            faults,
            shape: BoardShape::new(train.batch_size, data.rows, data.cols),
            model,
            engine,
            data,
            pool,
            pool_targets,
            rng,
            workspace,
            pass: LossAndGradients::default(),
            batch: Vec::new(),
            batch_targets: Vec::new(),
            curve: LossCurve::default(),
            step: 0,
            started: Instant::now(),
        })
    }

    /// The settings.
    pub fn config(&self) -> &TrainConfig {
        &self.config
    }

    /// The model as trained so far.
    pub fn model(&self) -> &NcaModel {
        &self.model
    }

    /// Take the trained model (the last weights, as the paper keeps them).
    pub fn into_model(self) -> NcaModel {
        self.model
    }

    /// The model to keep: the moving average of the weights when
    /// [`TrainConfig::ema_decay`] is set, otherwise the last weights.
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

    /// The pool's states (`pool_size` boards), for tests.
    #[cfg(test)]
    pub(crate) fn pool_states(&self) -> &[f32] {
        &self.pool
    }

    /// One training step.
    pub fn step(&mut self) -> Result<StepReport, TrainError> {
        if self.step == 0 {
            self.started = Instant::now();
        }
        let cfg = self.config;
        let c = self.model.config.layout.channels();
        let cells = self.data.cells();
        let per = cells * c;
        let v = self.model.config.layout.sensor_range().start;
        let batch = cfg.batch_size;

        // Draw the batch from the pool and write fresh samples' readings into V.
        let idx = sample_indices(&mut self.rng, cfg.pool_size, batch).into_vec();
        self.batch.clear();
        self.batch_targets.clear();
        for &p in &idx {
            let s = self.rng.gen_range(0..self.data.len());
            let start = self.batch.len();
            self.batch.extend_from_slice(&self.pool[p * per..(p + 1) * per]);
            for (cell, &r) in self.data.reading(s).iter().enumerate() {
                self.batch[start + cell * c + v] = r;
            }
            self.batch_targets.push(self.data.targets[s]);
        }

        let nca_steps = cfg.nca_steps.unwrap_or(self.model.config.steps).sample(&mut self.rng);
        let fire = Fire::Rate(cfg.fire_rate.unwrap_or(self.model.config.fire_rate));
        // This batch's faults (none drawn, and no mask, when the run has none).
        if let Some(f) = &mut self.faults {
            f.draw(&mut self.batch, c, v, nca_steps);
        }
        let masks = self.faults.as_ref().map(|f| &f.faults);
        let options = PassOptions {
            fire,
            alive: masks.map(|m| &m.alive[..]).filter(|a| !a.is_empty()),
            silent: masks.map(|m| &m.silent[..]).filter(|q| !q.is_empty()),
            loss: cfg.loss,
        };
        self.engine.training_pass_into(
            self.shape,
            &mut self.batch,
            Targets::Still { centres: &self.batch_targets, steps: nca_steps },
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

        // Agents dead in this draw restart from their initial state (see `crate::faults`).
        if let Some(alive) = masks.map(|m| &m.alive).filter(|a| !a.is_empty()) {
            let one = BoardShape::new(1, self.data.rows, self.data.cols);
            for b in 0..batch {
                let dead = &alive[b * cells..(b + 1) * cells];
                if dead.iter().all(|&a| a) {
                    continue;
                }
                let sample = &mut self.batch[b * per..(b + 1) * per];
                let readings: Vec<f32> = sample.chunks_exact(c).map(|s| s[v]).collect();
                let fresh = self.engine.initial_states(one, &readings)?;
                for (cell, &a) in dead.iter().enumerate() {
                    if !a {
                        sample[cell * c..(cell + 1) * c].copy_from_slice(&fresh[cell * c..(cell + 1) * c]);
                    }
                }
            }
        }

        // Reset the worst samples to fresh initial states, then write the batch back.
        let n_reset = ((cfg.reset_fraction as f64) * batch as f64 + 1e-9).floor() as usize;
        if n_reset > 0 {
            let mut order: Vec<usize> = (0..batch).collect();
            let per_sample = &self.pass.per_sample;
            order.sort_by(|&a, &b| per_sample[b].total_cmp(&per_sample[a]));
            for &b in &order[..n_reset] {
                let s = self.rng.gen_range(0..self.data.len());
                let fresh = self
                    .engine
                    .initial_states(BoardShape::new(1, self.data.rows, self.data.cols), self.data.reading(s))?;
                self.batch[b * per..(b + 1) * per].copy_from_slice(&fresh);
                self.batch_targets[b] = self.data.targets[s];
            }
        }
        for (b, &p) in idx.iter().enumerate() {
            self.pool[p * per..(p + 1) * per].copy_from_slice(&self.batch[b * per..(b + 1) * per]);
            self.pool_targets[p] = self.batch_targets[b];
        }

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
/// Check the settings the pool and motion trainers share: the reset share (`0..=1`), the fire
/// rate (`0 < rate <= 1`: 0 would never update a cell, and `infer` refuses it), Adam's
/// parameters, the learning-rate schedule and the weight average's decay (`0 <= decay < 1`).
pub(crate) fn check_optimizer(
    reset_fraction: f32,
    fire_rate: Option<f32>,
    adam: AdamConfig,
    schedule: LrSchedule,
    ema_decay: Option<f32>,
) -> Result<(), TrainError> {
    let setting = |name, value: String, range| Err(TrainError::Setting { name, value, range });
    if !(0.0..=1.0).contains(&reset_fraction) {
        return setting("reset_fraction", reset_fraction.to_string(), "0..=1");
    }
    if let Some(r) = fire_rate {
        if !(r > 0.0 && r <= 1.0) {
            return setting("fire_rate", r.to_string(), "0 < rate <= 1");
        }
    }
    let a = adam;
    let adam_ok = a.learning_rate.is_finite()
        && a.learning_rate > 0.0
        && (0.0..1.0).contains(&a.beta1)
        && (0.0..1.0).contains(&a.beta2)
        && a.eps.is_finite()
        && a.eps > 0.0;
    if !adam_ok {
        return setting("adam", format!("{a:?}"), "finite learning_rate > 0, betas in 0..1, finite eps > 0");
    }
    if !schedule.is_valid() {
        return setting("schedule", format!("{schedule:?}"), "final_fraction in 0..=1");
    }
    if let Some(d) = ema_decay {
        if !(0.0..1.0).contains(&d) {
            return setting("ema_decay", d.to_string(), "0 <= decay < 1");
        }
    }
    Ok(())
}

/// The optimizer state the pool and motion trainers share: Adam and the weight average.
pub(crate) struct Optimizer<'a> {
    /// Adam's moments.
    pub(crate) adam: &'a mut Adam,
    /// The moving average of the weights, when kept.
    pub(crate) ema: Option<&'a mut Ema>,
}

impl Optimizer<'_> {
    /// Update `model` from the pass of training step `step` (from 1) of `steps`: the loss
    /// checked (a non-finite one is [`TrainError::Diverged`]), the gradients normalised per
    /// tensor when `normalize`, Adam's step scaled by `schedule`, the engine given the new
    /// weights and the average moved towards them.
    pub(crate) fn update(
        self,
        (step, steps): (usize, usize),
        normalize: bool,
        schedule: LrSchedule,
        pass: &mut LossAndGradients,
        model: &mut NcaModel,
        engine: &mut Engine,
    ) -> Result<(), TrainError> {
        if !pass.loss.is_finite() {
            return Err(TrainError::Diverged { step, loss: pass.loss });
        }
        if normalize {
            for g in pass.gradients.tensors_mut() {
                normalize_gradient(g);
            }
        }
        let factor = schedule.factor(step - 1, steps);
        self.adam.update_scaled(&mut model.parameters_mut(), &pass.gradients.tensors(), factor);
        engine.set_weights(model)?;
        if let Some(ema) = self.ema {
            ema.update(&model.parameters());
        }
        Ok(())
    }
}

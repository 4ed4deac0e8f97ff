//! Training of the centralized CNN (SPEC §4): MSE against the centre, Adam (PyTorch's
//! formulation, lr 1e-3, no weight decay), batches of 10 drawn at random with replacement,
//! 5000 steps. Seeded: the same seed and data give the same weights bit for bit.

use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::net::{self, BackwardScratch, Workspace};
use super::{CnnConfig, CnnModel, TENSOR_COUNT};

/// Settings of a CNN training run (the paper's by default).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CnnTrainSettings {
    /// Optimiser steps (5000).
    pub steps: usize,
    /// Samples per step (10).
    pub batch: usize,
    /// Adam learning rate (1e-3).
    pub learning_rate: f32,
    /// Seed of the batch draws.
    pub seed: u64,
}

impl Default for CnnTrainSettings {
    fn default() -> Self {
        CnnTrainSettings { steps: 5000, batch: 10, learning_rate: 1e-3, seed: 0 }
    }
}

/// What a training run did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CnnTrainReport {
    /// The batch loss (MSE, squared estimate units) of every step.
    pub losses: Vec<f32>,
    /// Wall-clock seconds of the whole run.
    pub seconds: f64,
}

/// Why training could not start.
#[derive(Debug, Error, PartialEq)]
pub enum CnnTrainError {
    /// No samples.
    #[error("CNN training data is empty; at least 1 sample is needed")]
    Empty,
    /// Readings and targets disagree in count, or a reading map has the wrong size.
    #[error("CNN training data: {readings} reading values for {targets} targets; expected {cells} values per target")]
    Mismatch {
        /// Number of reading values given.
        readings: usize,
        /// Number of targets given.
        targets: usize,
        /// Cells per reading map the network expects.
        cells: usize,
    },
    /// A setting out of range.
    #[error("CNN training setting {name} = {value}; accepted range is {accepted}")]
    Setting {
        /// The setting.
        name: &'static str,
        /// Its value.
        value: String,
        /// What is accepted.
        accepted: &'static str,
    },
    /// A reading or target is NaN or infinite.
    #[error("CNN training data: {what} {index} is not finite")]
    NotFinite {
        /// "reading value" or "target".
        what: &'static str,
        /// Its index.
        index: usize,
    },
}

/// Adam with PyTorch's update (`p -= lr/bc1 * m / (sqrt(v)/sqrt(bc2) + eps)`), over any
/// list of tensors (the CNN's and the FCN's trainers share it).
#[derive(Clone, Debug)]
pub(crate) struct Adam {
    lr: f32,
    beta1: f32,
    beta2: f32,
    eps: f32,
    t: i32,
    m: Vec<Vec<f32>>,
    v: Vec<Vec<f32>>,
}

impl Adam {
    /// Zero moments for `tensors`, learning rate `lr`, PyTorch's betas and eps.
    pub(crate) fn new(tensors: &[Vec<f32>], lr: f32) -> Self {
        Adam {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            t: 0,
            m: tensors.iter().map(|t| vec![0.0; t.len()]).collect(),
            v: tensors.iter().map(|t| vec![0.0; t.len()]).collect(),
        }
    }

    /// One update of `params` by `grads` (the same tensors as at [`Adam::new`]).
    pub(crate) fn step(&mut self, params: &mut [Vec<f32>], grads: &[Vec<f32>]) {
        self.t += 1;
        let bc1 = 1.0 - self.beta1.powi(self.t);
        let bc2 = 1.0 - self.beta2.powi(self.t);
        let step_size = self.lr / bc1;
        let bc2_sqrt = bc2.sqrt();
        let (b1, b2, eps) = (self.beta1, self.beta2, self.eps);
        for i in 0..params.len() {
            for (((p, g), m), v) in params[i].iter_mut().zip(&grads[i]).zip(&mut self.m[i]).zip(&mut self.v[i]) {
                *m = b1 * *m + (1.0 - b1) * g;
                *v = b2 * *v + (1.0 - b2) * g * g;
                *p -= step_size * *m / (v.sqrt() / bc2_sqrt + eps);
            }
        }
    }
}

/// A training session's state (optimiser and buffers), so steps can be run one at a time.
#[derive(Clone, Debug)]
pub struct CnnTrainer {
    config: CnnConfig,
    batch: usize,
    adam: Adam,
    ws: Workspace<f32>,
    scratch: BackwardScratch<f32>,
    grads: [Vec<f32>; TENSOR_COUNT],
    dy: Vec<f32>,
    x: Vec<f32>,
    t: Vec<f32>,
}

impl CnnTrainer {
    /// A trainer for `model` with the given batch size and learning rate.
    pub fn new(model: &CnnModel, batch: usize, learning_rate: f32) -> Self {
        let c = model.config;
        CnnTrainer {
            config: c,
            batch,
            adam: Adam::new(&model.tensors, learning_rate),
            ws: Workspace::new(&c, batch),
            scratch: BackwardScratch::new(&c),
            grads: std::array::from_fn(|i| vec![0.0; model.tensors[i].len()]),
            dy: vec![0.0; batch * 2],
            x: vec![0.0; batch * c.cells()],
            t: vec![0.0; batch * 2],
        }
    }

    /// One optimiser step on a batch drawn with replacement from `readings` / `targets`;
    /// returns the batch loss before the update. The data must already be checked
    /// (see [`train_cnn`]).
    pub fn step<R: Rng + ?Sized>(
        &mut self,
        model: &mut CnnModel,
        readings: &[f32],
        targets: &[[f32; 2]],
        rng: &mut R,
    ) -> f32 {
        let cells = self.config.cells();
        for b in 0..self.batch {
            let i = rng.gen_range(0..targets.len());
            self.x[b * cells..(b + 1) * cells].copy_from_slice(&readings[i * cells..(i + 1) * cells]);
            self.t[b * 2..b * 2 + 2].copy_from_slice(&targets[i]);
        }
        net::forward(&self.config, &model.tensors, &self.x, &mut self.ws);
        let loss = net::mse_loss(&self.ws, &self.t, &mut self.dy);
        for g in self.grads.iter_mut() {
            g.fill(0.0);
        }
        net::backward(&self.config, &model.tensors, &self.ws, &self.dy, &mut self.scratch, &mut self.grads);
        self.adam.step(&mut model.tensors, &self.grads);
        loss
    }
}

fn check_data(config: &CnnConfig, readings: &[f32], targets: &[[f32; 2]]) -> Result<(), CnnTrainError> {
    if targets.is_empty() {
        return Err(CnnTrainError::Empty);
    }
    let cells = config.cells();
    if readings.len() != targets.len() * cells {
        return Err(CnnTrainError::Mismatch { readings: readings.len(), targets: targets.len(), cells });
    }
    if let Some(index) = readings.iter().position(|v| !v.is_finite()) {
        return Err(CnnTrainError::NotFinite { what: "reading value", index });
    }
    if let Some(index) = targets.iter().position(|t| !t[0].is_finite() || !t[1].is_finite()) {
        return Err(CnnTrainError::NotFinite { what: "target", index });
    }
    Ok(())
}

/// Train `model` on `readings` (`[n][rows*cols]`, row-major maps) and `targets` (`[n]`
/// centres), calling `progress(step, loss)` after each step.
pub fn train_cnn(
    model: &mut CnnModel,
    readings: &[f32],
    targets: &[[f32; 2]],
    settings: &CnnTrainSettings,
    mut progress: impl FnMut(usize, f32),
) -> Result<CnnTrainReport, CnnTrainError> {
    check_data(&model.config, readings, targets)?;
    if settings.batch == 0 {
        return Err(CnnTrainError::Setting { name: "batch", value: "0".into(), accepted: "1 or more" });
    }
    if !(settings.learning_rate.is_finite() && settings.learning_rate > 0.0) {
        return Err(CnnTrainError::Setting {
            name: "learning_rate",
            value: settings.learning_rate.to_string(),
            accepted: "a finite number > 0",
        });
    }
    let start = Instant::now();
    let mut rng = ChaCha8Rng::seed_from_u64(settings.seed);
    let mut trainer = CnnTrainer::new(model, settings.batch, settings.learning_rate);
    let mut losses = Vec::with_capacity(settings.steps);
    for step in 0..settings.steps {
        let loss = trainer.step(model, readings, targets, &mut rng);
        losses.push(loss);
        progress(step, loss);
    }
    Ok(CnnTrainReport { losses, seconds: start.elapsed().as_secs_f64() })
}

/// Timing of CNN training steps (milliseconds per step).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CnnStepTiming {
    /// Steps timed (after warm-up).
    pub steps: usize,
    /// Median milliseconds per step.
    pub median_ms: f64,
    /// 10th percentile.
    pub p10_ms: f64,
    /// 90th percentile.
    pub p90_ms: f64,
}

/// Time `timed_steps` training steps of the paper's CNN (batch 10, 4x4) on random stand-in
/// data (1000 samples, readings in `[0.1, 1)`, centres within the board), after a warm-up of
/// 50 steps, the same protocol as the PyTorch timing script in `shared/bench/`.
pub fn time_cnn_train_steps(timed_steps: usize, seed: u64) -> CnnStepTiming {
    let config = CnnConfig::paper();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = 1000;
    let readings: Vec<f32> = (0..n * config.cells()).map(|_| rng.gen_range(0.1..1.0)).collect();
    let half = 1.5 * 37.5;
    let targets: Vec<[f32; 2]> = (0..n).map(|_| [rng.gen_range(-half..half), rng.gen_range(-half..half)]).collect();
    let mut model = CnnModel::new(config, &mut rng);
    let mut trainer = CnnTrainer::new(&model, 10, 1e-3);
    for _ in 0..50 {
        trainer.step(&mut model, &readings, &targets, &mut rng);
    }
    let mut times: Vec<f64> = (0..timed_steps.max(1))
        .map(|_| {
            let t0 = Instant::now();
            std::hint::black_box(trainer.step(&mut model, &readings, &targets, &mut rng));
            t0.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    times.sort_by(f64::total_cmp);
    let q = |p: f64| times[((p * (times.len() - 1) as f64).round() as usize).min(times.len() - 1)];
    CnnStepTiming { steps: times.len(), median_ms: q(0.5), p10_ms: q(0.1), p90_ms: q(0.9) }
}

/// Median milliseconds of one CNN training step (paper setting), over `timed_steps` steps:
/// the figure `ncasense bench` reports as `cnn_train_step_ms`.
pub fn cnn_train_step_ms(timed_steps: usize) -> f64 {
    time_cnn_train_steps(timed_steps, 0).median_ms
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Targets that are a simple function of the readings: the weighted centroid of the map.
    fn centroid_data(n: usize, rng: &mut ChaCha8Rng) -> (Vec<f32>, Vec<[f32; 2]>) {
        let mut readings = Vec::new();
        let mut targets = Vec::new();
        for _ in 0..n {
            let map: Vec<f32> = (0..16).map(|_| rng.gen_range(0.0f32..1.0).powi(3)).collect();
            let total: f32 = map.iter().sum::<f32>() + 1e-3;
            let mut c = [0.0f32; 2];
            for (i, v) in map.iter().enumerate() {
                c[0] += v * ((i % 4) as f32 - 1.5);
                c[1] += v * ((i / 4) as f32 - 1.5);
            }
            targets.push([c[0] / total, c[1] / total]);
            readings.extend(map);
        }
        (readings, targets)
    }

    #[test]
    fn training_reduces_the_loss_and_is_reproducible() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (readings, targets) = centroid_data(200, &mut rng);
        let settings = CnnTrainSettings { steps: 300, ..Default::default() };
        let init = CnnModel::new(CnnConfig::paper(), &mut ChaCha8Rng::seed_from_u64(1));
        let mut a = init.clone();
        let report = train_cnn(&mut a, &readings, &targets, &settings, |_, _| {}).unwrap();
        let first: f32 = report.losses[..30].iter().sum::<f32>() / 30.0;
        let last: f32 = report.losses[270..].iter().sum::<f32>() / 30.0;
        assert!(last < 0.3 * first, "loss {first} -> {last}");
        let mut b = init;
        train_cnn(&mut b, &readings, &targets, &settings, |_, _| {}).unwrap();
        assert_eq!(a, b, "same seed, same weights");
    }

    #[test]
    fn adam_first_step_moves_each_weight_by_lr() {
        // With bias correction, Adam's first step is lr * g/|g| per element.
        let mut m = CnnModel::new(CnnConfig::paper(), &mut ChaCha8Rng::seed_from_u64(2));
        let before = m.tensors.clone();
        let mut adam = Adam::new(&m.tensors, 1e-3);
        let grads: [Vec<f32>; TENSOR_COUNT] = std::array::from_fn(|i| vec![0.5; m.tensors[i].len()]);
        adam.step(&mut m.tensors, &grads);
        for (a, b) in m.tensors[4].iter().zip(&before[4]) {
            assert!((b - a - 1e-3).abs() < 1e-6);
        }
    }

    #[test]
    fn bad_data_is_refused() {
        let mut m = CnnModel::new(CnnConfig::paper(), &mut ChaCha8Rng::seed_from_u64(2));
        let s = CnnTrainSettings::default();
        assert_eq!(train_cnn(&mut m, &[], &[], &s, |_, _| {}), Err(CnnTrainError::Empty));
        let err = train_cnn(&mut m, &[0.0; 15], &[[0.0; 2]], &s, |_, _| {}).unwrap_err();
        assert!(err.to_string().contains("expected 16 values"));
        let mut r = vec![0.0; 16];
        r[3] = f32::NAN;
        assert_eq!(
            train_cnn(&mut m, &r, &[[0.0; 2]], &s, |_, _| {}),
            Err(CnnTrainError::NotFinite { what: "reading value", index: 3 })
        );
    }
}

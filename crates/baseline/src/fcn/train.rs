//! Training of the FCN as the CNN is trained (SPEC §4's protocol): MSE against the centre
//! (in pitches, so the loss means the same in mm and in tiles), Adam (PyTorch's, lr 1e-3),
//! batches of 10 drawn with replacement, 5000 steps. Seeded: the same seed and data give the
//! same weights bit for bit. Every sample of one run is a board of the same size; the
//! trained weights run on any size.

use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::kernels::{self, BackwardScratch, Workspace};
use super::FcnModel;
use crate::train::Adam;

/// Settings of an FCN training run (the CNN's by default).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FcnTrainSettings {
    /// Optimiser steps (5000).
    pub steps: usize,
    /// Samples per step (10).
    pub batch: usize,
    /// Adam learning rate (1e-3).
    pub learning_rate: f32,
    /// Seed of the batch draws.
    pub seed: u64,
}

impl Default for FcnTrainSettings {
    fn default() -> Self {
        FcnTrainSettings { steps: 5000, batch: 10, learning_rate: 1e-3, seed: 0 }
    }
}

/// The most reading values in one training batch (`batch * rows * cols`, 2^20): the
/// activations kept for the backward pass grow with it.
pub const MAX_FCN_BATCH_CELLS: usize = 1 << 20;

/// What a training run did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FcnTrainReport {
    /// The batch loss (MSE in pitches squared) of every step.
    pub losses: Vec<f32>,
    /// Wall-clock seconds of the whole run.
    pub seconds: f64,
}

/// Why FCN training could not start.
#[derive(Debug, Error, PartialEq)]
pub enum FcnTrainError {
    /// No samples.
    #[error("FCN training data is empty; at least 1 sample is needed")]
    Empty,
    /// Readings and targets disagree in count.
    #[error("FCN training data: {readings} reading values for {targets} targets; expected {cells} values per target")]
    Mismatch {
        /// Number of reading values given.
        readings: usize,
        /// Number of targets given.
        targets: usize,
        /// Cells per reading map (`rows * cols`).
        cells: usize,
    },
    /// A setting out of range.
    #[error("FCN training setting {name} = {value}; accepted range is {accepted}")]
    Setting {
        /// The setting.
        name: &'static str,
        /// Its value.
        value: String,
        /// What is accepted.
        accepted: &'static str,
    },
    /// A reading or target is NaN or infinite.
    #[error("FCN training data: {what} {index} is not finite")]
    NotFinite {
        /// "reading value" or "target".
        what: &'static str,
        /// Its index.
        index: usize,
    },
    /// The model's configuration is not valid.
    #[error(transparent)]
    Config(#[from] super::FcnConfigError),
}

/// A training session's state (optimiser and buffers), so steps can be run one at a time.
#[derive(Clone, Debug)]
pub struct FcnTrainer {
    rows: usize,
    cols: usize,
    batch: usize,
    adam: Adam,
    ws: Workspace<f32>,
    scratch: BackwardScratch<f32>,
    grads: Vec<Vec<f32>>,
    d_est: Vec<f32>,
    x: Vec<f32>,
    t: Vec<f32>,
}

impl FcnTrainer {
    /// A trainer for `model` on `rows x cols` boards with the given batch and learning rate.
    pub fn new(model: &FcnModel, rows: usize, cols: usize, batch: usize, learning_rate: f32) -> Self {
        let c = model.config;
        FcnTrainer {
            rows,
            cols,
            batch,
            adam: Adam::new(&model.tensors, learning_rate),
            ws: Workspace::new(&c, batch, rows, cols),
            scratch: BackwardScratch::new(&c, rows, cols),
            grads: model.tensors.iter().map(|t| vec![0.0; t.len()]).collect(),
            d_est: vec![0.0; batch * 2],
            x: vec![0.0; batch * rows * cols],
            t: vec![0.0; batch * 2],
        }
    }

    /// One optimiser step on a batch drawn with replacement; returns the batch loss before
    /// the update. The data must already be checked (see [`train_fcn`]).
    pub fn step<R: Rng + ?Sized>(
        &mut self,
        model: &mut FcnModel,
        readings: &[f32],
        targets: &[[f32; 2]],
        rng: &mut R,
    ) -> f32 {
        let cells = self.rows * self.cols;
        for b in 0..self.batch {
            let i = rng.gen_range(0..targets.len());
            self.x[b * cells..(b + 1) * cells].copy_from_slice(&readings[i * cells..(i + 1) * cells]);
            self.t[b * 2..b * 2 + 2].copy_from_slice(&targets[i]);
        }
        let c = model.config;
        kernels::forward(&c, &model.tensors, &self.x, &mut self.ws);
        let loss = kernels::mse_loss(&c, &self.ws, &self.t, &mut self.d_est);
        for g in self.grads.iter_mut() {
            g.fill(0.0);
        }
        kernels::backward(&c, &model.tensors, &self.ws, &self.d_est, &mut self.scratch, &mut self.grads);
        self.adam.step(&mut model.tensors, &self.grads);
        loss
    }
}

fn check(
    rows: usize,
    cols: usize,
    readings: &[f32],
    targets: &[[f32; 2]],
    settings: &FcnTrainSettings,
) -> Result<(), FcnTrainError> {
    if targets.is_empty() {
        return Err(FcnTrainError::Empty);
    }
    let cells = rows * cols;
    if cells == 0 || readings.len() != targets.len() * cells {
        return Err(FcnTrainError::Mismatch { readings: readings.len(), targets: targets.len(), cells });
    }
    if let Some(index) = readings.iter().position(|v| !v.is_finite()) {
        return Err(FcnTrainError::NotFinite { what: "reading value", index });
    }
    if let Some(index) = targets.iter().position(|t| !t[0].is_finite() || !t[1].is_finite()) {
        return Err(FcnTrainError::NotFinite { what: "target", index });
    }
    if settings.batch == 0 || settings.batch.saturating_mul(cells) > MAX_FCN_BATCH_CELLS {
        return Err(FcnTrainError::Setting {
            name: "batch",
            value: settings.batch.to_string(),
            accepted: "1 or more, with batch * rows * cols <= 1048576 (MAX_FCN_BATCH_CELLS)",
        });
    }
    if !(settings.learning_rate.is_finite() && settings.learning_rate > 0.0) {
        return Err(FcnTrainError::Setting {
            name: "learning_rate",
            value: settings.learning_rate.to_string(),
            accepted: "a finite number > 0",
        });
    }
    Ok(())
}

/// Train `model` on `rows x cols` reading maps (`[n][rows*cols]`, row-major) and their
/// centres (`[n]`, in the unit of the model's pitch), calling `progress(step, loss)` after
/// each 0-based step.
pub fn train_fcn(
    model: &mut FcnModel,
    rows: usize,
    cols: usize,
    readings: &[f32],
    targets: &[[f32; 2]],
    settings: &FcnTrainSettings,
    mut progress: impl FnMut(usize, f32),
) -> Result<FcnTrainReport, FcnTrainError> {
    model.config.check()?;
    check(rows, cols, readings, targets, settings)?;
    let start = Instant::now();
    let mut rng = ChaCha8Rng::seed_from_u64(settings.seed);
    let mut trainer = FcnTrainer::new(model, rows, cols, settings.batch, settings.learning_rate);
    let mut losses = Vec::with_capacity(settings.steps);
    for step in 0..settings.steps {
        let loss = trainer.step(model, readings, targets, &mut rng);
        losses.push(loss);
        progress(step, loss);
    }
    Ok(FcnTrainReport { losses, seconds: start.elapsed().as_secs_f64() })
}

#[cfg(test)]
mod tests {
    use super::super::FcnConfig;
    use super::*;

    /// Contact masks of 2x2 squares on 6x6 boards, target their centre in tiles.
    fn squares(n: usize, rng: &mut ChaCha8Rng) -> (Vec<f32>, Vec<[f32; 2]>) {
        let (mut readings, mut targets) = (Vec::new(), Vec::new());
        for _ in 0..n {
            let (r, c) = (rng.gen_range(0..5), rng.gen_range(0..5));
            let mut m = vec![0.0f32; 36];
            for (a, b) in [(r, c), (r + 1, c), (r, c + 1), (r + 1, c + 1)] {
                m[a * 6 + b] = 1.0;
            }
            readings.extend(m);
            targets.push([c as f32 + 1.0 - 3.0, r as f32 + 1.0 - 3.0]);
        }
        (readings, targets)
    }

    #[test]
    fn training_reduces_the_loss_and_is_reproducible() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (readings, targets) = squares(100, &mut rng);
        // Targets moved off the contact cells' mean, so the offsets have something to learn.
        let targets: Vec<[f32; 2]> = targets.iter().map(|t| [t[0] + 0.7, t[1] - 0.4]).collect();
        let config = FcnConfig { channels: 6, conv_layers: 2, pitch: 1.0, input_scale: 1.0 };
        let init = FcnModel::new(config, &mut ChaCha8Rng::seed_from_u64(1));
        let settings = FcnTrainSettings { steps: 300, learning_rate: 3e-3, ..Default::default() };
        let mut a = init.clone();
        let report = train_fcn(&mut a, 6, 6, &readings, &targets, &settings, |_, _| {}).unwrap();
        let first: f32 = report.losses[..30].iter().sum::<f32>() / 30.0;
        let last: f32 = report.losses[270..].iter().sum::<f32>() / 30.0;
        assert!(last < 0.2 * first, "loss {first} -> {last}");
        let mut b = init;
        train_fcn(&mut b, 6, 6, &readings, &targets, &settings, |_, _| {}).unwrap();
        assert_eq!(a, b, "same seed, same weights");
    }

    #[test]
    fn bad_data_and_settings_are_refused() {
        let mut m = FcnModel::new(FcnConfig::new(1.0, 1.0), &mut ChaCha8Rng::seed_from_u64(2));
        let s = FcnTrainSettings::default();
        assert_eq!(train_fcn(&mut m, 4, 4, &[], &[], &s, |_, _| {}), Err(FcnTrainError::Empty));
        let e = train_fcn(&mut m, 4, 4, &[0.0; 15], &[[0.0; 2]], &s, |_, _| {}).unwrap_err();
        assert!(e.to_string().contains("expected 16 values"), "{e}");
        let mut r = vec![0.0; 16];
        r[3] = f32::INFINITY;
        let e = train_fcn(&mut m, 4, 4, &r, &[[0.0; 2]], &s, |_, _| {}).unwrap_err();
        assert_eq!(e, FcnTrainError::NotFinite { what: "reading value", index: 3 });
        let wide = FcnTrainSettings { batch: 1 << 17, ..s };
        let e = train_fcn(&mut m, 4, 4, &[0.0; 16], &[[0.0; 2]], &wide, |_, _| {}).unwrap_err();
        assert!(e.to_string().contains("MAX_FCN_BATCH_CELLS"), "{e}");
    }
}

//! The stages' plumbing of [`super::reproduce`]: progress reporting and stage timing, the
//! seeds, the training of one model, and the small helpers the protocols share.

use std::time::Instant;

use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::ReproduceError;
use crate::experiments::protocols::SampleSet;
use crate::experiments::results::{StageTiming, TrainingSummary};
use crate::experiments::scalability::ContactSample;
use crate::experiments::stats;
use ncasense_baseline::{train_cnn, CnnConfig, CnnModel, CnnTrainSettings};
use ncasense_data::{Dataset, ReadingKind};
use ncasense_model::{NcaConfig, NcaModel};
use ncasense_train::scalability::{place, rasterize, TETROMINOES};
use ncasense_train::{FaultRates, PoolTrainer, TrainConfig, TrainProtocol, TrainingData};

/// Receives the progress of a run: one stage at a time, each with a known amount of work.
pub trait Progress {
    /// A stage starts, with `total` units of work.
    fn start(&mut self, stage: &str, total: u64);
    /// `n` more units are done; `message` says what (e.g. the loss); an empty message keeps
    /// the previous one.
    fn advance(&mut self, n: u64, message: &str);
    /// The current stage is done.
    fn finish(&mut self, summary: &str);
}

/// A [`Progress`] that shows nothing.
pub struct Silent;

impl Progress for Silent {
    fn start(&mut self, _: &str, _: u64) {}
    fn advance(&mut self, _: u64, _: &str) {}
    fn finish(&mut self, _: &str) {}
}

/// Seed of stage `k`, derived from the master seed (splitmix64).
pub fn stage_seed(seed: u64, k: u64) -> u64 {
    let mut z = seed ^ k.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

pub(super) fn sample_set(d: &Dataset, kind: ReadingKind) -> SampleSet {
    let (readings, targets) = d.readings_and_targets(kind, None);
    SampleSet { rows: d.info.geometry.rows, cols: d.info.geometry.cols, readings, targets }
}

/// The 95th percentile of the non-zero readings (the scale of the stuck, drift and
/// additive-noise faults).
pub fn reading_scale(set: &SampleSet) -> f64 {
    let nz: Vec<f64> = set.readings.iter().filter(|v| **v > 0.0).map(|&v| v as f64).collect();
    if nz.is_empty() {
        1.0
    } else {
        stats::quantile(&nz, 0.95)
    }
}

pub(super) fn mean_of(xs: &[f32]) -> f64 {
    if xs.is_empty() {
        f64::NAN
    } else {
        xs.iter().map(|&v| v as f64).sum::<f64>() / xs.len() as f64
    }
}

pub(super) struct Stage<'p> {
    pub(super) progress: &'p mut dyn Progress,
    pub(super) timings: Vec<StageTiming>,
    pub(super) started: Option<(String, Instant)>,
}

impl<'p> Stage<'p> {
    pub(super) fn start(&mut self, name: &str, total: u64) {
        self.progress.start(name, total);
        self.started = Some((name.to_string(), Instant::now()));
    }
    pub(super) fn done(&mut self, summary: &str) {
        if let Some((name, t0)) = self.started.take() {
            self.timings.push(StageTiming { stage: name, seconds: t0.elapsed().as_secs_f64() });
        }
        self.progress.finish(summary);
    }
}

/// One run of the paper's protocol (`reproduce` reproduces the paper: never the improved
/// one), fault-free.
pub(super) fn train_nca(
    name: &str,
    config: NcaConfig,
    data: &TrainingData,
    steps: usize,
    seed: u64,
    stage: &mut Stage<'_>,
) -> Result<(NcaModel, TrainingSummary), ReproduceError> {
    train_nca_with_faults(name, config, data, steps, seed, FaultRates::none(), stage)
}

/// [`train_nca`] with fault-aware training at `faults` (a departure from the paper).
pub(super) fn train_nca_with_faults(
    name: &str,
    config: NcaConfig,
    data: &TrainingData,
    steps: usize,
    seed: u64,
    faults: FaultRates,
    stage: &mut Stage<'_>,
) -> Result<(NcaModel, TrainingSummary), ReproduceError> {
    stage.start(&format!("train {name}"), steps as u64);
    let t0 = Instant::now();
    let cfg = TrainConfig { steps, faults, ..TrainProtocol::Paper.plan(seed).config };
    let mut trainer = PoolTrainer::new(config, cfg, data)?;
    let mut losses = Vec::with_capacity(steps);
    let progress = &mut *stage.progress;
    trainer.run(|r| {
        losses.push(r.loss);
        let message = if r.step % 25 == 0 { format!("loss {:.3}", r.loss) } else { String::new() };
        progress.advance(1, &message);
    })?;
    let head = &losses[..losses.len().min(100)];
    let tail = &losses[losses.len().saturating_sub(100)..];
    let summary = TrainingSummary {
        model: name.to_string(),
        steps,
        seconds: t0.elapsed().as_secs_f64(),
        first_loss: mean_of(head),
        final_loss: mean_of(tail),
        validation_error: None,
        selected: false,
    };
    stage.done(&format!("{name}: final loss {:.3} in {:.1} s", summary.final_loss, summary.seconds));
    Ok((trainer.into_model(), summary))
}

pub(super) fn train_baseline(
    name: &str,
    set: &SampleSet,
    steps: usize,
    seed: u64,
    stage: &mut Stage<'_>,
) -> Result<(CnnModel, TrainingSummary), ReproduceError> {
    stage.start(&format!("train {name}"), steps as u64);
    let config = CnnConfig { rows: set.rows, cols: set.cols, ..CnnConfig::paper() };
    let mut model = CnnModel::new(config, &mut ChaCha8Rng::seed_from_u64(seed));
    let settings = CnnTrainSettings { steps, seed: stage_seed(seed, 1), ..CnnTrainSettings::default() };
    let progress = &mut *stage.progress;
    let report = train_cnn(&mut model, &set.readings, &set.targets, &settings, |step, loss| {
        if step % 100 == 0 {
            progress.advance(100.min(steps - step) as u64, &format!("loss {loss:.3}"));
        }
    })?;
    let head = &report.losses[..report.losses.len().min(100)];
    let tail = &report.losses[report.losses.len().saturating_sub(100)..];
    let summary = TrainingSummary {
        model: name.to_string(),
        steps,
        seconds: report.seconds,
        first_loss: mean_of(head),
        final_loss: mean_of(tail),
        validation_error: None,
        selected: false,
    };
    stage.done(&format!("{name}: final loss {:.3} in {:.1} s", summary.final_loss, summary.seconds));
    Ok((model, summary))
}

/// A random grid-placed tetromino on an N x N board, from the trainer's own generator, as a
/// [`ContactSample`].
pub fn tetromino_on_board(size: usize, rng: &mut dyn RngCore) -> ContactSample {
    loop {
        let shape = &TETROMINOES[(rng.next_u32() as usize) % TETROMINOES.len()];
        let v = place(shape, size, size, ncasense_train::scalability::Placement::Grid, rng);
        let mask = rasterize(&v, size, size);
        let cells: Vec<(usize, usize)> =
            mask.iter().enumerate().filter(|(_, m)| **m > 0.0).map(|(i, _)| (i / size, i % size)).collect();
        if cells.is_empty() {
            continue;
        }
        let centre = ncasense_train::scalability::polygon_centroid(&v);
        return ContactSample { size, cells, centre };
    }
}

/// The name of training run `r` (0-based) of `restarts`: `label`, with ` (run k)` when there
/// are several (`label` may end in `)`: the run goes inside it).
pub(super) fn run_name(label: &str, restarts: usize, r: usize) -> String {
    if restarts <= 1 {
        return label.to_string();
    }
    match label.strip_suffix(')') {
        Some(open) if open.contains('(') => format!("{open}, run {})", r + 1),
        _ => format!("{label} (run {})", r + 1),
    }
}

/// Train `restarts` runs with `run(r)`, append every run's summary to `training`, mark the
/// kept one `selected` and return its model: the lowest validation error, the first run on a
/// tie or when no run was validated.
pub(super) fn best_of_restarts<M>(
    restarts: usize,
    training: &mut Vec<TrainingSummary>,
    mut run: impl FnMut(usize) -> Result<(M, TrainingSummary), ReproduceError>,
) -> Result<M, ReproduceError> {
    let mut best: Option<(M, f64, usize)> = None;
    for r in 0..restarts {
        let (m, s) = run(r)?;
        let score = s.validation_error.unwrap_or(0.0);
        training.push(s);
        if best.as_ref().is_none_or(|b| score < b.1) {
            best = Some((m, score, training.len() - 1));
        }
    }
    let (m, _, at) = best.ok_or_else(|| ReproduceError::Setting("restarts = 0; accepted: 1 or more".into()))?;
    training[at].selected = true;
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_names_and_the_kept_restart() {
        assert_eq!(run_name("NCA calibrated", 1, 0), "NCA calibrated");
        assert_eq!(run_name("NCA calibrated", 3, 1), "NCA calibrated (run 2)");
        assert_eq!(run_name("NCA scalability (8x8 tetrominoes)", 2, 0), "NCA scalability (8x8 tetrominoes, run 1)");
        let summary = |e: f64| TrainingSummary {
            model: "m".into(),
            steps: 1,
            seconds: 0.0,
            first_loss: 1.0,
            final_loss: 1.0,
            validation_error: Some(e),
            selected: false,
        };
        let mut training = vec![summary(9.0)];
        let errors = [7.0, 5.0, 6.0];
        let kept = best_of_restarts(3, &mut training, |r| Ok((r, summary(errors[r])))).unwrap();
        assert_eq!(kept, 1);
        let selected: Vec<bool> = training.iter().map(|s| s.selected).collect();
        assert_eq!(selected, [false, false, true, false]);
        assert!(matches!(
            best_of_restarts::<usize>(0, &mut training, |r| Ok((r, summary(1.0)))),
            Err(ReproduceError::Setting(_))
        ));
    }
}

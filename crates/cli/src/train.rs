//! `ncasense train`: train an NCA with the pool trainer, or the centralized CNN baseline with
//! the paper's settings (`--model cnn`), and save the model and its loss curve.

use std::path::PathBuf;

use crate::args::{ReadingsArgs, Seed};
use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use ncasense::baseline::{CnnTrainSettings, FcnTrainSettings};
use ncasense::dataset::load::quick_twin_split;
use ncasense::engine::LossKind;
use ncasense::experiments::evaluate::EvaluateOptions;
use ncasense::experiments::{evaluate_saved, finish_training, train_cnn_model, train_fcn_model, SavedModel, ScoredSet};
use ncasense::model::{NcaConfig, StepRange};
use ncasense::train::motion::train_motion;
use ncasense::train::scalability::{scalability_data, ScalabilityConfig};
use ncasense::train::synthetic::{disc_press, DiscPressConfig};
use ncasense::train::{train_with_plan, LossCurve, TrainConfig, TrainError, TrainProtocol};
use ncasense_agent::{Neighbourhood, Variant};

/// Built-in absolute training data.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum BuiltinArg {
    /// The board twin's quick data set (all 9 objects of the paper), split by placement.
    Twin,
    /// A disc pressed at random centres, reading = overlap area x pressure.
    Disc,
}

/// Which model `train` trains.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum ModelArg {
    /// The decentralized NCA (the pool trainer).
    Nca,
    /// The centralized CNN baseline (SPEC §4; absolute, MSE; `--steps`, `--batch`, `--lr`, `--seed`).
    Cnn,
    /// The size-independent FCN baseline (a departure from the paper; MSE, trained as the CNN).
    Fcn,
}

/// Arguments of `ncasense train`.
#[derive(Args, Debug)]
pub struct TrainArgs {
    /// The model to train; its file records the settings it was trained with.
    #[arg(long, value_enum, default_value = "nca")]
    pub model: ModelArg,
    /// Training data: a data-set folder (`ncasense data generate|import|split`: dataset.json +
    /// samples.csv), or a JSON file `{"rows", "cols", "readings": [...], "targets": [[x, y],
    /// ...]}` (readings row-major per sample; targets in mm for absolute, tiles for relative).
    /// Without it: built-in data (absolute: the board twin's quick data set, split 50/50 by
    /// placement, evaluated on the test half; relative: random tetrominoes on 8 x 8).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// A data-set folder to evaluate on after training (default: the training data, or the
    /// test half of the built-in twin data).
    #[arg(long)]
    pub test: Option<PathBuf>,
    /// Built-in absolute data when `--data` is not given: the board twin (default) or the
    /// simple disc-press stand-in.
    #[arg(long, value_enum, default_value = "twin")]
    pub builtin: BuiltinArg,
    #[command(flatten)]
    pub readings: ReadingsArgs,
    /// Model variant.
    #[arg(long, value_enum, default_value = "absolute")]
    pub variant: Variant,
    /// Training steps (1..=10000000, MAX_TRAIN_STEPS); default: the NCA protocol's (5000 for
    /// both), 5000 for the CNN.
    #[arg(long, value_parser = train_steps)]
    pub steps: Option<usize>,
    #[command(flatten)]
    pub seed: Seed,
    /// NCA training protocol: `improved` (the paper's with a weight average, the mean-distance loss,
    /// lr 2e-3, 30 % resets and 10 % of agents dead; README "Training protocols") or `paper` (the
    /// paper's exactly, as `reproduce` trains); the other flags apply to both.
    #[arg(long, value_enum, default_value = "improved")]
    pub protocol: TrainProtocol,
    /// Where to write the model: safetensors with the PyTorch names and self-describing
    /// metadata (SPEC §6).
    #[arg(long, default_value = "model.safetensors")]
    pub out: PathBuf,
    /// Where to write the loss curve as CSV (a JSON copy is written beside it); default:
    /// `<out>.loss.csv`.
    #[arg(long)]
    pub loss_curve: Option<PathBuf>,
    /// Pool size (1..=1000000, MAX_POOL, and pool * rows * cols <= 16777216, MAX_POOL_CELLS).
    #[arg(long, default_value_t = 1000, value_parser = pool_states)]
    pub pool: usize,
    /// Batch size (1..=--pool; batch * cells * steps is bounded by MAX_RECORDED_CELL_STEPS).
    #[arg(long, default_value_t = 10, value_parser = pool_states)]
    pub batch: usize,
    /// Adam learning rate (a finite number > 0; default: the NCA protocol's, 2e-3 improved and
    /// 1e-3 paper; 1e-3 for the CNN and FCN).
    #[arg(long, value_parser = crate::args::positive_f32)]
    pub lr: Option<f32>,
    /// The NCA's loss (default: the protocol's, mean-distance improved and mse paper; the CNN
    /// and FCN train with mse only).
    #[arg(long, value_enum)]
    pub loss: Option<LossKind>,
    /// The neighbourhood.
    #[arg(long, value_enum, default_value = "chebyshev")]
    pub neighbourhood: Neighbourhood,
    /// Fire rate, 0 < rate <= 1 (default: the model's, 0.8).
    #[arg(long, value_parser = crate::args::fire_rate)]
    pub fire_rate: Option<f32>,
    /// Fewest NCA steps per run (default 15), 1..=100000.
    #[arg(long, default_value_t = 15, value_parser = crate::args::nca_steps)]
    pub min_steps: usize,
    /// Most NCA steps per run, exclusive (default 30), at most 100001; batch * cells * steps is
    /// bounded by MAX_RECORDED_CELL_STEPS.
    #[arg(long, default_value_t = 30, value_parser = max_nca_steps)]
    pub max_steps: usize,
    /// Samples of the built-in data (1..=1000000, MAX_BUILTIN_SAMPLES).
    #[arg(long, default_value_t = 1000, value_parser = builtin_samples)]
    pub samples: usize,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    #[command(flatten)]
    pub motion: ncasense::train::motion::MotionArgs,
    /// Fault-aware NCA training (a departure): rates per training sample and cell, e.g. `dead=0.3,zeroed=0.2,drop=0.05`
    /// or as JSON, in place of the protocol's (improved: dead=0.1; README "Fault-aware training").
    #[arg(long)]
    pub faults: Option<ncasense::train::FaultRates>,
}

impl TrainArgs {
    /// `--steps`, or the default of the model and protocol.
    fn steps(&self) -> usize {
        match (self.steps, self.model) {
            (Some(n), _) => n,
            (None, ModelArg::Nca) => self.protocol.plan(0).config.steps,
            (None, ModelArg::Cnn | ModelArg::Fcn) => CnnTrainSettings::default().steps,
        }
    }
}

/// The most samples of the built-in disc-press or scalability data (`--samples`).
const MAX_BUILTIN_SAMPLES: usize = 1_000_000;

fn builtin_samples(s: &str) -> Result<usize, String> {
    crate::args::bounded_usize(s, 1, MAX_BUILTIN_SAMPLES, "MAX_BUILTIN_SAMPLES")
}

fn train_steps(s: &str) -> Result<usize, String> {
    crate::args::bounded_usize(s, 1, ncasense::train::MAX_TRAIN_STEPS, "MAX_TRAIN_STEPS")
}

/// Pool states or a batch of them: `1..=MAX_POOL`.
fn pool_states(s: &str) -> Result<usize, String> {
    crate::args::bounded_usize(s, 1, ncasense::train::MAX_POOL, "MAX_POOL")
}

fn max_nca_steps(s: &str) -> Result<usize, String> {
    let max = ncasense::model::io::metadata::MAX_STEPS;
    crate::args::bounded_usize(s, 1, max + 1, "half-open, MAX_STEPS + 1")
}

/// The flag of a trainer setting, for refusals that name what the user typed.
fn flag_of(setting: &str) -> &'static str {
    match setting {
        "pool_size" => "--pool",
        "batch_size" => "--batch",
        "steps" => "--steps",
        "nca_steps" => "--min-steps/--max-steps",
        "fire_rate" => "--fire-rate",
        "faults" => "--faults",
        "adam" => "--lr",
        "reading_scale_target" | "schedule" | "ema_decay" => "--protocol",
        _ => "a setting",
    }
}

/// Run `ncasense train`.
pub fn run(args: TrainArgs) -> Result<()> {
    if args.out.extension().is_some_and(|e| e != "safetensors") {
        bail!(
            "--out {}: models are written as safetensors (the format every command reads); use a path ending in .safetensors",
            args.out.display()
        );
    }
    let nca_only = matches!(args.variant, Variant::Relative) || args.loss.is_some_and(|l| l != LossKind::Mse);
    if matches!(args.model, ModelArg::Cnn) && nca_only {
        bail!("--model cnn trains the paper's centralized CNN: the absolute variant with the MSE loss only");
    }
    if args.faults.is_some() && !matches!(args.model, ModelArg::Nca) {
        bail!("--faults is fault-aware training of the NCA (--model nca)");
    }
    let still_only = "--faults is for training on objects lying still; the motion trainer (--motion) draws no faults";
    anyhow::ensure!(args.faults.is_none() || args.motion.motion_data.is_none(), still_only);
    let mut config = match args.variant {
        Variant::Absolute => NcaConfig::paper_absolute(),
        Variant::Relative => NcaConfig::paper_relative(),
    };
    config.neighbourhood = args.neighbourhood;
    if args.min_steps == 0 || args.max_steps < args.min_steps {
        bail!("--min-steps {} --max-steps {}: need 1 <= min <= max", args.min_steps, args.max_steps);
    }
    config.steps = StepRange { min: args.min_steps, max: args.max_steps };
    let (seed, kind, threshold) = (args.seed.seed, args.readings.kind(), args.readings.threshold);
    let mut held_out: Option<ScoredSet> = None;
    let data = match &args.data {
        Some(path) => ScoredSet::read(path, kind, threshold)?,
        None => match args.variant {
            Variant::Absolute if matches!(args.builtin, BuiltinArg::Twin) => {
                let (train, test) = quick_twin_split(seed)?;
                let what = "test samples of the twin's quick data set (placements unseen in training)";
                held_out = Some(ScoredSet::of_dataset(&test, kind, threshold, what)?);
                ScoredSet::of_dataset(&train, kind, threshold, "training samples")?
            }
            Variant::Absolute => ScoredSet::of_samples(
                disc_press(&DiscPressConfig { samples: args.samples, seed, ..Default::default() }),
                "training samples",
            )?,
            Variant::Relative => ScoredSet::of_samples(
                scalability_data(&ScalabilityConfig { samples: args.samples, seed, ..Default::default() }),
                "training samples",
            )?,
        },
    };
    let bar = if args.quiet { ProgressBar::hidden() } else { ProgressBar::new(args.steps() as u64) };
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} [{elapsed_precise}<{eta_precise}] {msg}")
            .expect("valid template"),
    );
    let (model, curve) = match args.model {
        ModelArg::Nca => train_nca(&args, config, &data, &bar)?,
        ModelArg::Cnn => {
            let lr = args.lr.unwrap_or(CnnTrainSettings::default().learning_rate);
            let settings = CnnTrainSettings { steps: args.steps(), batch: args.batch, learning_rate: lr, seed };
            let trained = train_cnn_model(&data.set, settings, |step, loss| {
                bar.set_position(step as u64);
                if step % 10 == 0 {
                    bar.set_message(format!("loss {loss:.4}"));
                }
            })?;
            trained.save(&args.out)?;
            (SavedModel::Cnn(trained.model), trained.curve)
        }
        ModelArg::Fcn => {
            let pitch = if matches!(args.variant, Variant::Relative) { 1.0 } else { data.pitch_mm };
            let lr = args.lr.unwrap_or(FcnTrainSettings::default().learning_rate);
            let s = FcnTrainSettings { steps: args.steps(), batch: args.batch, learning_rate: lr, seed };
            let t = train_fcn_model(&data.set, pitch, s, |step, _| bar.set_position(step as u64))?;
            t.save(&args.out)?;
            (SavedModel::Fcn(t.model), t.curve)
        }
    };
    bar.finish();
    if let Some(path) = &args.test {
        held_out = Some(ScoredSet::read(path, kind, threshold)?);
    }
    let scored = held_out.as_ref().unwrap_or(&data);
    let options = EvaluateOptions { max_samples: 1000, seed };
    let ev = evaluate_saved(&model, &scored.set, scored.object_names().as_deref(), scored.pitch_mm, &options, None)?;
    eprint!("{}: {}", scored.what, ev.to_text());
    eprintln!("{}", finish_training(model.architecture(), &curve, &args.out, args.loss_curve.as_deref())?);
    Ok(())
}

/// Train the NCA of `config` on `data` with the pool trainer and save it to `--out`.
fn train_nca(
    args: &TrainArgs,
    config: NcaConfig,
    data: &ScoredSet,
    bar: &ProgressBar,
) -> Result<(SavedModel, LossCurve)> {
    let mut plan = args.protocol.plan(args.seed.seed);
    let lr = args.lr.unwrap_or(plan.config.adam.learning_rate);
    plan.config = TrainConfig {
        pool_size: args.pool,
        batch_size: args.batch,
        steps: args.steps(),
        loss: args.loss.unwrap_or(plan.config.loss),
        adam: ncasense::train::AdamConfig { learning_rate: lr, ..plan.config.adam },
        fire_rate: args.fire_rate,
        faults: args.faults.unwrap_or(plan.config.faults),
        ..plan.config
    };
    if args.motion.motion_data.is_some() {
        let readings = (args.readings.kind(), args.readings.threshold);
        let t =
            train_motion(&args.motion, config, &plan.config, &data.set, readings, |r| bar.set_position(r.step as u64))?;
        t.save(&args.out)?;
        return Ok((SavedModel::Nca(t.model), t.curve));
    }
    let split = ncasense::train::uncertainty::holdout::for_calibration(&data.set, args.seed.seed)?; // for the radius
    let mut trained = train_with_plan(config, &plan, split.as_ref().map_or(&data.set, |s| &s.fit), |r| {
        bar.set_position(r.step as u64);
        if r.step % 10 == 0 || r.step == r.total {
            let rate = r.step as f64 / r.elapsed_s.max(1e-9);
            bar.set_message(format!("loss {:.4} | {:.0} steps/s", r.loss, rate));
        }
    })
    .map_err(|e| match &e {
        TrainError::Setting { name, .. } => anyhow::anyhow!("{}: {e}", flag_of(name)),
        _ => e.into(),
    })?;
    trained.calibrate(split.as_ref().map_or(&data.set, |s| &s.calibration), args.seed.seed)?; // held out of training
    ncasense::model::io::save_with_metadata(&trained.model, &args.out, &trained.metadata())
        .with_context(|| format!("writing {}", args.out.display()))?;
    Ok((SavedModel::Nca(trained.model), trained.curve))
}

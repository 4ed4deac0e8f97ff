//! `ncasense train`: train an NCA with the pool trainer and save the model and its loss curve.

use std::path::{Path, PathBuf};

use crate::args::{ReadingsArgs, Seed};
use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use ncasense::dataset::load::{load_training_arrays, quick_twin_split};
use ncasense::dataset::Dataset;
use ncasense::engine::LossKind;
use ncasense::experiments::evaluate::{evaluate, EvaluateOptions};
use ncasense::model::{NcaConfig, StepRange};
use ncasense::train::scalability::{scalability_data, ScalabilityConfig};
use ncasense::train::synthetic::{disc_press, DiscPressConfig};
use ncasense::train::{PoolTrainer, TrainConfig, TrainError, TrainingData};
use ncasense_agent::{Neighbourhood, Variant};

/// Built-in absolute training data.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum BuiltinArg {
    /// The board twin's quick data set (all 9 objects of the paper), split by placement.
    Twin,
    /// A disc pressed at random centres, reading = overlap area x pressure.
    Disc,
}

/// Arguments of `ncasense train`.
#[derive(Args, Debug)]
pub struct TrainArgs {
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
    /// Training steps (1..=10000000, MAX_TRAIN_STEPS).
    #[arg(long, default_value_t = 5000, value_parser = train_steps)]
    pub steps: usize,
    #[command(flatten)]
    pub seed: Seed,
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
    /// Adam learning rate (a finite number > 0).
    #[arg(long, default_value_t = 1e-3, value_parser = crate::args::positive_f32)]
    pub lr: f32,
    /// The loss.
    #[arg(long, value_enum, default_value = "mse")]
    pub loss: LossKind,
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
        "adam" => "--lr",
        _ => "a setting",
    }
}

/// Samples to evaluate on, with their objects when they come from a data-set folder.
struct Scored {
    set: TrainingData,
    objects: Option<Vec<String>>,
    what: String,
}

impl Scored {
    fn of_dataset(d: &Dataset, readings: &ReadingsArgs, what: String) -> Result<Self> {
        let set = TrainingData::from(d.training_arrays(readings.kind(), readings.threshold));
        set.validate().with_context(|| what.clone())?;
        Ok(Scored { set, objects: Some(d.sample_objects().into_iter().map(String::from).collect()), what })
    }

    /// A data-set folder or a training data JSON file.
    fn read(path: &Path, readings: &ReadingsArgs) -> Result<Self> {
        let what = format!("samples of {}", path.display());
        if path.is_dir() {
            return Self::of_dataset(&Dataset::load(path)?, readings, what);
        }
        let set = TrainingData::from(load_training_arrays(path, readings.kind(), readings.threshold)?);
        set.validate().with_context(|| format!("{}", path.display()))?;
        Ok(Scored { set, objects: None, what })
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
    let mut config = match args.variant {
        Variant::Absolute => NcaConfig::paper_absolute(),
        Variant::Relative => NcaConfig::paper_relative(),
    };
    config.neighbourhood = args.neighbourhood;
    if args.min_steps == 0 || args.max_steps < args.min_steps {
        bail!("--min-steps {} --max-steps {}: need 1 <= min <= max", args.min_steps, args.max_steps);
    }
    config.steps = StepRange { min: args.min_steps, max: args.max_steps };
    let seed = args.seed.seed;
    let mut held_out: Option<Scored> = None;
    let data = match &args.data {
        Some(path) => Scored::read(path, &args.readings)?,
        None => match args.variant {
            Variant::Absolute if matches!(args.builtin, BuiltinArg::Twin) => {
                let (train, test) = quick_twin_split(seed)?;
                let what = "test samples of the twin's quick data set (placements unseen in training)";
                held_out = Some(Scored::of_dataset(&test, &args.readings, what.into())?);
                Scored::of_dataset(&train, &args.readings, "training samples".into())?
            }
            Variant::Absolute => Scored {
                set: disc_press(&DiscPressConfig { samples: args.samples, seed, ..Default::default() }),
                objects: None,
                what: "training samples".into(),
            },
            Variant::Relative => Scored {
                set: scalability_data(&ScalabilityConfig { samples: args.samples, seed, ..Default::default() }),
                objects: None,
                what: "training samples".into(),
            },
        },
    };
    let train = TrainConfig {
        pool_size: args.pool,
        batch_size: args.batch,
        steps: args.steps,
        loss: args.loss,
        adam: ncasense::train::AdamConfig { learning_rate: args.lr, ..Default::default() },
        fire_rate: args.fire_rate,
        seed,
        ..Default::default()
    };
    let mut trainer = PoolTrainer::new(config, train, &data.set).map_err(|e| match &e {
        TrainError::Setting { name, .. } => anyhow::anyhow!("{}: {e}", flag_of(name)),
        _ => e.into(),
    })?;
    let bar = if args.quiet { ProgressBar::hidden() } else { ProgressBar::new(args.steps as u64) };
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} [{elapsed_precise}<{eta_precise}] {msg}")
            .expect("valid template"),
    );
    trainer.run(|r| {
        bar.set_position(r.step as u64);
        if r.step % 10 == 0 || r.step == r.total {
            let rate = r.step as f64 / r.elapsed_s.max(1e-9);
            bar.set_message(format!("loss {:.4} | {:.0} steps/s", r.loss, rate));
        }
    })?;
    bar.finish();
    let curve = trainer.curve().clone();
    let mut extra = std::collections::BTreeMap::new();
    extra.insert("ncasense_training".to_string(), serde_json::to_string(trainer.config())?);
    let secs = curve.points.last().map_or(0.0, |p| p.elapsed_s);
    let model = trainer.into_model();
    ncasense::model::io::save_with_metadata(&model, &args.out, &extra)
        .with_context(|| format!("writing {}", args.out.display()))?;
    if let Some(path) = &args.test {
        held_out = Some(Scored::read(path, &args.readings)?);
    }
    let scored = held_out.as_ref().unwrap_or(&data);
    let objects: Option<Vec<&str>> = scored.objects.as_ref().map(|o| o.iter().map(String::as_str).collect());
    let ev = evaluate(&model, &scored.set, objects.as_deref(), &EvaluateOptions { max_samples: 1000, seed })?;
    eprint!("{}: {}", scored.what, ev.to_text());
    let csv = args.loss_curve.clone().unwrap_or_else(|| with_suffix(&args.out, ".loss.csv"));
    curve.write_csv(&csv).with_context(|| format!("writing {}", csv.display()))?;
    let json = csv.with_extension("json");
    curve.write_json(&json).with_context(|| format!("writing {}", json.display()))?;
    eprintln!(
        "trained {} steps in {secs:.2} s; final loss (mean of last 100) {:.4}; model {}; loss curve {} and {}",
        curve.points.len(),
        curve.tail_mean(100),
        args.out.display(),
        csv.display(),
        json.display()
    );
    Ok(())
}

fn with_suffix(path: &Path, suffix: &str) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(suffix);
    PathBuf::from(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Wrap {
        #[command(flatten)]
        args: TrainArgs,
    }

    fn quick(out: &Path, steps: &str) -> TrainArgs {
        let small = ["--pool", "20", "--samples", "20", "--min-steps", "2", "--max-steps", "4", "--quiet"];
        let mut argv = vec!["x", "--builtin", "disc", "--steps", steps];
        argv.extend(small);
        argv.extend(["--out", out.to_str().unwrap()]);
        Wrap::parse_from(argv).args
    }

    #[test]
    fn train_writes_model_and_curves_and_refuses_json_models() {
        let dir = std::env::temp_dir().join(format!("ncasense-train-cli-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let st = dir.join("m.safetensors");
        run(quick(&st, "3")).unwrap();
        let back = ncasense::model::io::load(&st, &Default::default()).unwrap().model;
        assert_eq!(back.w1.len(), 128 * 45);
        let csv = std::fs::read_to_string(dir.join("m.safetensors.loss.csv")).unwrap();
        assert_eq!(csv.lines().count(), 4);
        assert!(dir.join("m.safetensors.loss.json").exists());
        let e = run(quick(&dir.join("m.json"), "1")).unwrap_err();
        assert!(format!("{e:#}").contains("use a path ending in .safetensors"), "{e:#}");
        assert!(!dir.join("m.json").exists());
        let bad =
            Wrap::parse_from(["x", "--steps", "1", "--data", dir.join("missing.json").to_str().unwrap(), "--quiet"]);
        let e = run(bad.args).unwrap_err();
        assert!(format!("{e:#}").contains("missing.json"), "{e:#}");
        std::fs::remove_dir_all(&dir).ok();
    }
}

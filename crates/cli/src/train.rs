//! `ncasense train`: train an NCA with the pool trainer and save the model and its loss curve.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use ncasense::engine::LossKind;
use ncasense::model::{NcaConfig, NcaModel, StepRange};
use ncasense::train::scalability::{scalability_data, ScalabilityConfig};
use ncasense::train::synthetic::{disc_press, DiscPressConfig};
use ncasense::train::{PoolTrainer, TrainConfig, TrainingData};
use ncasense_agent::Neighbourhood;

/// Which model variant to train.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum VariantArg {
    /// Real-data model: estimate in board mm.
    Absolute,
    /// Scalability model: relative estimate in tiles, updates at contact cells only.
    Relative,
}

/// The loss.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum LossArg {
    /// Mean squared error (the reference's).
    Mse,
    /// Mean Euclidean distance (the paper's text).
    Distance,
}

/// Built-in absolute training data.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum BuiltinArg {
    /// The board twin's quick data set (all 9 objects of the paper), split by placement.
    Twin,
    /// A disc pressed at random centres, reading = overlap area x pressure.
    Disc,
}

/// The neighbourhood.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum NeighbourhoodArg {
    /// All 8 neighbours (Moore).
    Chebyshev,
    /// The 4 edge neighbours (von Neumann).
    Manhattan,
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
    /// Which readings of a data-set folder to train on: calibrated or uncalibrated.
    #[arg(long, default_value = "calibrated")]
    pub readings: String,
    /// Set readings of a data-set folder below this value to 0 (the kit's 25 g / 40 g copies).
    #[arg(long)]
    pub threshold: Option<f32>,
    /// Model variant.
    #[arg(long, value_enum, default_value = "absolute")]
    pub variant: VariantArg,
    /// Training steps.
    #[arg(long, default_value_t = 5000)]
    pub steps: usize,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Where to write the model: safetensors with the PyTorch names and self-describing
    /// metadata (SPEC §6); a path ending in `.json` gets JSON (configuration and weights).
    #[arg(long, default_value = "model.safetensors")]
    pub out: PathBuf,
    /// Where to write the loss curve as CSV (a JSON copy is written beside it); default:
    /// `<out>.loss.csv`.
    #[arg(long)]
    pub loss_curve: Option<PathBuf>,
    /// Pool size.
    #[arg(long, default_value_t = 1000)]
    pub pool: usize,
    /// Batch size.
    #[arg(long, default_value_t = 10)]
    pub batch: usize,
    /// Adam learning rate.
    #[arg(long, default_value_t = 1e-3)]
    pub lr: f32,
    /// The loss.
    #[arg(long, value_enum, default_value = "mse")]
    pub loss: LossArg,
    /// The neighbourhood.
    #[arg(long, value_enum, default_value = "chebyshev")]
    pub neighbourhood: NeighbourhoodArg,
    /// Fire rate (default: the model's, 0.8).
    #[arg(long)]
    pub fire_rate: Option<f32>,
    /// Fewest NCA steps per run (default 15).
    #[arg(long, default_value_t = 15)]
    pub min_steps: usize,
    /// Most NCA steps per run, exclusive (default 30).
    #[arg(long, default_value_t = 30)]
    pub max_steps: usize,
    /// Samples of the built-in data.
    #[arg(long, default_value_t = 1000)]
    pub samples: usize,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Run `ncasense train`.
pub fn run(args: TrainArgs) -> Result<()> {
    let mut config = match args.variant {
        VariantArg::Absolute => NcaConfig::paper_absolute(),
        VariantArg::Relative => NcaConfig::paper_relative(),
    };
    config.neighbourhood = match args.neighbourhood {
        NeighbourhoodArg::Chebyshev => Neighbourhood::Chebyshev,
        NeighbourhoodArg::Manhattan => Neighbourhood::Manhattan,
    };
    if args.min_steps == 0 || args.max_steps < args.min_steps {
        bail!("--min-steps {} --max-steps {}: need 1 <= min <= max", args.min_steps, args.max_steps);
    }
    config.steps = StepRange { min: args.min_steps, max: args.max_steps };
    let mut held_out: Option<(TrainingData, String)> = None;
    let data = match &args.data {
        Some(path) => read_data(path, &args.readings, args.threshold)?,
        None => match args.variant {
            VariantArg::Absolute if matches!(args.builtin, BuiltinArg::Twin) => {
                let (train, test) = twin_split(&args.readings, args.threshold, args.seed)?;
                held_out =
                    Some((test, "test samples of the twin's quick data set (placements unseen in training)".into()));
                train
            }
            VariantArg::Absolute => {
                disc_press(&DiscPressConfig { samples: args.samples, seed: args.seed, ..Default::default() })
            }
            VariantArg::Relative => {
                scalability_data(&ScalabilityConfig { samples: args.samples, seed: args.seed, ..Default::default() })
            }
        },
    };
    let train = TrainConfig {
        pool_size: args.pool,
        batch_size: args.batch,
        steps: args.steps,
        loss: match args.loss {
            LossArg::Mse => LossKind::Mse,
            LossArg::Distance => LossKind::MeanDistance,
        },
        adam: ncasense::train::AdamConfig { learning_rate: args.lr, ..Default::default() },
        fire_rate: args.fire_rate,
        seed: args.seed,
        ..Default::default()
    };
    let mut trainer = PoolTrainer::new(config, train, &data)?;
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
    let trainer_config = &trainer.config().clone();
    let secs = curve.points.last().map_or(0.0, |p| p.elapsed_s);
    let model = trainer.into_model();
    if args.out.extension().is_some_and(|e| e == "json") {
        write_model_json(&model, &args.out)?;
    } else {
        let mut extra = std::collections::BTreeMap::new();
        extra.insert("ncasense_training".to_string(), serde_json::to_string(trainer_config)?);
        ncasense::model::io::save_with_metadata(&model, &args.out, &extra)
            .with_context(|| format!("writing {}", args.out.display()))?;
    }
    if let Some(path) = &args.test {
        held_out = Some((read_data(path, &args.readings, args.threshold)?, format!("samples of {}", path.display())));
    }
    let (eval_data, what) = match &held_out {
        Some((d, what)) => (d, what.as_str()),
        None => (&data, "training samples"),
    };
    let (err, centre_err) = evaluate(&model, eval_data, args.seed)?;
    eprintln!(
        "mean distance of the agents' mean estimate from the true centre on {} {what}: {err:.3} (guessing the board centre: {centre_err:.3}) {}",
        eval_data.len().min(1000),
        if model.config.variant == ncasense_agent::Variant::Absolute { "mm" } else { "tiles" }
    );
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

/// Mean distance between the agents' mean estimate and the target over (at most 1000 of) the
/// samples, after a run of the model's mean step count at its fire rate (the library's accuracy
/// protocol, all samples in one engine batch); and the same for the constant guess "board
/// centre".
fn evaluate(model: &NcaModel, data: &TrainingData, seed: u64) -> Result<(f64, f64)> {
    use ncasense::experiments::{protocols::accuracy, ConstantGuess, EngineNca};
    use rand::SeedableRng;
    let n = data.len().min(1000);
    let indices: Vec<usize> = (0..n).collect();
    let mut nca = EngineNca::new(model, data.rows, data.cols)?;
    nca.steps = Some((model.config.steps.min + model.config.steps.max) / 2);
    nca.chunk = n;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    let pitch = model.config.pitch;
    let err = accuracy(&nca, data, &indices, pitch, &mut rng)?.summary.mean;
    let centre = accuracy(&ConstantGuess::board_centre(data.rows, data.cols), data, &indices, pitch, &mut rng)?;
    Ok((err, centre.summary.mean))
}

/// The board twin's quick data set (`ncasense data generate --quick`), split 50/50 by placement:
/// (train, test).
fn twin_split(readings: &str, threshold: Option<f32>, seed: u64) -> Result<(TrainingData, TrainingData)> {
    let kind: ncasense::dataset::ReadingKind =
        readings.parse().map_err(|e: String| anyhow::anyhow!("--readings {readings:?}: {e}"))?;
    let generated = ncasense::dataset::generate(&ncasense::dataset::GenerateOptions::quick(seed))?;
    let (train, test) = generated.dataset.split_by_placement(0.5, seed)?;
    let train = TrainingData::from(train.training_arrays(kind, threshold));
    let test = TrainingData::from(test.training_arrays(kind, threshold));
    train.validate()?;
    test.validate()?;
    Ok((train, test))
}

fn with_suffix(path: &Path, suffix: &str) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(suffix);
    PathBuf::from(s)
}

/// Read training data: a data-set folder or a JSON file.
fn read_data(path: &Path, readings: &str, threshold: Option<f32>) -> Result<TrainingData> {
    if path.is_dir() {
        let kind: ncasense::dataset::ReadingKind =
            readings.parse().map_err(|e: String| anyhow::anyhow!("--readings {readings:?}: {e}"))?;
        let set = ncasense::dataset::Dataset::load(path)?;
        let data = TrainingData::from(set.training_arrays(kind, threshold));
        data.validate().with_context(|| format!("{}", path.display()))?;
        return Ok(data);
    }
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let data: TrainingData =
        serde_json::from_str(&text).with_context(|| format!("{}: not a training data JSON file", path.display()))?;
    data.validate().with_context(|| format!("{}", path.display()))?;
    Ok(data)
}

/// Save a model as JSON (`{"config": ..., "w1": [...], "b1", "w2", "b2"}`, PyTorch order).
pub fn write_model_json(model: &NcaModel, path: &Path) -> Result<()> {
    let value = serde_json::json!({
        "config": model.config,
        "w1": model.w1,
        "b1": model.b1,
        "w2": model.w2,
        "b2": model.b2,
    });
    std::fs::write(path, serde_json::to_string(&value)?).with_context(|| format!("writing {}", path.display()))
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

    #[test]
    fn train_writes_model_and_curves() {
        let dir = std::env::temp_dir().join(format!("ncasense-train-cli-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("m.json");
        let st = dir.join("m.safetensors");
        let w = Wrap::parse_from([
            "x",
            "--steps",
            "3",
            "--pool",
            "20",
            "--samples",
            "20",
            "--min-steps",
            "2",
            "--max-steps",
            "4",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ]);
        run(w.args).unwrap();
        let model: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
        assert_eq!(model["w1"].as_array().unwrap().len(), 128 * 45);
        let w = Wrap::parse_from([
            "x",
            "--steps",
            "2",
            "--pool",
            "20",
            "--samples",
            "20",
            "--min-steps",
            "2",
            "--max-steps",
            "4",
            "--quiet",
            "--out",
            st.to_str().unwrap(),
        ]);
        run(w.args).unwrap();
        let back = ncasense::model::io::load(&st, &Default::default()).unwrap().model;
        assert_eq!(back.w1.len(), 128 * 45);
        let csv = std::fs::read_to_string(dir.join("m.json.loss.csv")).unwrap();
        assert_eq!(csv.lines().count(), 4);
        assert!(dir.join("m.json.loss.json").exists());
        let bad =
            Wrap::parse_from(["x", "--steps", "1", "--data", dir.join("missing.json").to_str().unwrap(), "--quiet"]);
        let e = run(bad.args).unwrap_err();
        assert!(format!("{e:#}").contains("missing.json"), "{e:#}");
        std::fs::remove_dir_all(&dir).ok();
    }
}

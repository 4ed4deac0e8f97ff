//! `ncasense eval`: the accuracy protocol's figures for a saved model of either kind (NCA or
//! CNN, told apart by the file's metadata) on a data-set folder
//! (`ncasense::experiments::evaluate_saved`): mean, median, sd, quartiles, per-object means,
//! the board-centre guess for scale, with `--faults` every fault curve, and for a data set of
//! moving objects the tracking error and lag (`experiments::tracking::track_dataset`); for an
//! NCA how its file says it was trained (`experiments::provenance`: protocol, faults, motion).

use std::path::PathBuf;

use crate::args::{write_output, ReadingsArgs, Seed};
use anyhow::{Context, Result};
use clap::Args;
use ncasense::dataset::Dataset;
use ncasense::experiments::evaluate::EvaluateOptions;
use ncasense::experiments::provenance::Provenance;
use ncasense::experiments::tracking::{markdown_table, track_dataset};
use ncasense::experiments::{evaluate_saved, FaultOptions, SavedModel};
use ncasense::train::TrainingData;

/// Arguments of `ncasense eval`.
#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Model weight file (safetensors): an NCA or a CNN.
    #[arg(long)]
    pub model: PathBuf,
    /// Data-set folder (dataset.json + samples.csv).
    #[arg(long)]
    pub data: PathBuf,
    #[command(flatten)]
    pub readings: ReadingsArgs,
    /// Most samples scored (spread evenly over the data set, so every object is scored).
    #[arg(long, default_value_t = 1000)]
    pub samples: usize,
    #[command(flatten)]
    pub seed: Seed,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// Also run the fault protocols (zeroed, stuck, drift, dead agent; every count).
    #[arg(long)]
    pub faults: bool,
    /// Trials per fault count (with `--faults`).
    #[arg(long, default_value_t = 100)]
    pub trials: usize,
    #[command(flatten)]
    pub calibrate: ncasense::train::uncertainty::CalibrateArgs,
}

/// Run `ncasense eval`.
pub fn run(args: EvalArgs) -> Result<()> {
    let (kind, threshold, seed) = (args.readings.kind(), args.readings.threshold, args.seed.seed);
    let calibrated = args.calibrate.apply(&args.model, kind, threshold, seed)?.map(SavedModel::Nca);
    let model = calibrated.map_or_else(|| SavedModel::load(&args.model), Ok)?;
    let data = Dataset::load(&args.data).with_context(|| format!("loading data set {}", args.data.display()))?;
    let options = EvaluateOptions { max_samples: args.samples, seed: args.seed.seed };
    let set = TrainingData::from(data.training_arrays(args.readings.kind(), args.readings.threshold));
    let faults = args.faults.then_some(FaultOptions { trials: args.trials });
    let pitch = data.info.geometry.pitch as f32;
    let ev = evaluate_saved(&model, &set, Some(&data.sample_objects()), pitch, &options, faults)
        .with_context(|| format!("evaluating {} on {}", args.model.display(), args.data.display()))?;
    // How an NCA was trained (its file's metadata); the centralized models say nothing.
    let provenance = matches!(model, SavedModel::Nca(_)).then(|| Provenance::of_file(&args.model)).transpose()?;
    let tracking = if let SavedModel::Nca(m) = &model { track_dataset(m, &data, kind, threshold, seed)? } else { None };
    let text = if args.json {
        let mut v = serde_json::to_value(&ev)?;
        if let Some(p) = &provenance {
            v["trained"] = serde_json::to_value(p)?;
        }
        if let Some(points) = &tracking {
            v["tracking"] = serde_json::to_value(points)?;
        }
        serde_json::to_string_pretty(&v)? + "\n"
    } else {
        let track = tracking
            .map_or(String::new(), |p| format!("tracking its sequences (error / lag):\n{}", markdown_table(&p)));
        let trained = provenance.map_or(String::new(), |p| p.to_text());
        format!("{} on {}: {trained}{}{track}", args.model.display(), args.data.display(), ev.to_text())
    };
    write_output(None, &text)
}

//! `ncasense eval`: the accuracy protocol's figures for a saved NCA model on a data-set folder
//! (`ncasense::experiments::evaluate`): mean, median, sd, quartiles, per-object means, and the
//! board-centre guess for scale.

use std::path::PathBuf;

use crate::args::{write_output, ReadingsArgs, Seed};
use anyhow::{Context, Result};
use clap::Args;
use ncasense::dataset::Dataset;
use ncasense::experiments::evaluate::{evaluate_dataset, EvaluateOptions};
use ncasense::model::NcaModel;

/// Arguments of `ncasense eval`.
#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Model weight file (safetensors).
    #[arg(long)]
    pub model: PathBuf,
    /// Data-set folder (dataset.json + samples.csv).
    #[arg(long)]
    pub data: PathBuf,
    #[command(flatten)]
    pub readings: ReadingsArgs,
    /// Most samples scored (the data set's first ones).
    #[arg(long, default_value_t = 1000)]
    pub samples: usize,
    #[command(flatten)]
    pub seed: Seed,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Run `ncasense eval`.
pub fn run(args: EvalArgs) -> Result<()> {
    let model = NcaModel::load(&args.model).with_context(|| format!("loading model {}", args.model.display()))?;
    let data = Dataset::load(&args.data).with_context(|| format!("loading data set {}", args.data.display()))?;
    let options = EvaluateOptions { max_samples: args.samples, seed: args.seed.seed };
    let ev = evaluate_dataset(&model, &data, args.readings.kind(), args.readings.threshold, &options)
        .with_context(|| format!("evaluating {} on {}", args.model.display(), args.data.display()))?;
    let text = if args.json {
        serde_json::to_string_pretty(&ev)? + "\n"
    } else {
        format!("{} on {}: {}", args.model.display(), args.data.display(), ev.to_text())
    };
    write_output(None, &text)
}

//! `ncasense infer`: run a weight file on board readings and print the agents' estimates as
//! JSON. Input and output forms, step draws, estimate and row order: README, "Running a model".

use std::path::PathBuf;

use anyhow::{anyhow, Context, Result};
use clap::Args;
use ncasense::agent::{Neighbourhood, Variant};
use ncasense::engine::inference::regions::object_estimates;
use ncasense::engine::inference::{Inference, InferenceError, RunOptions};
use ncasense::model::io::{self, LoadOptions, SettingSource};
use ncasense::model::readings::{flip_rows, read_readings, ReadingsError, ReadingsFileError};
use ncasense::model::{notation, EstimateOrder, StepRange};

/// Arguments of `ncasense infer`.
#[derive(Args, Debug)]
pub struct InferArgs {
    /// Weight file (safetensors, PyTorch names; see `ncasense::model::io`).
    #[arg(long)]
    pub model: PathBuf,
    /// Readings file: one board reading per line, rows*cols numbers, row-major; `-` for stdin.
    #[arg(long)]
    pub readings: PathBuf,
    /// Steps per reading, 1..=100000 (default: drawn from the model's step range with the seed).
    #[arg(long, value_parser = crate::args::nca_steps)]
    pub steps: Option<usize>,
    /// Probability that a cell fires on a step, in (0, 1] (default: the model's).
    #[arg(long, value_parser = crate::args::fire_rate)]
    pub fire_rate: Option<f32>,
    /// Seed for the step counts and fire masks.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Board rows (rows * cols at most 4194304, MAX_BOARD_CELLS).
    #[arg(long, default_value_t = 4, requires = "cols", value_parser = crate::args::board_side)]
    pub rows: usize,
    /// Board columns.
    #[arg(long, default_value_t = 4, requires = "rows", value_parser = crate::args::board_side)]
    pub cols: usize,
    /// Print a JSON array even for a single reading.
    #[arg(long)]
    pub array: bool,
    /// Pretty-print the JSON.
    #[arg(long)]
    pub pretty: bool,
    /// State layout estimate/constants/sensor/hidden (e.g. 2/2/1/10), for files without
    /// metadata; overrides the file's.
    #[arg(long, value_parser = notation::parse_layout)]
    pub layout: Option<ncasense::agent::StateLayout>,
    /// Variant (absolute or relative), for files without metadata; overrides the file's.
    #[arg(long, value_parser = notation::parse_variant)]
    pub variant: Option<Variant>,
    /// Neighbourhood (chebyshev or manhattan), for files without metadata; overrides the file's.
    #[arg(long, value_parser = notation::parse_neighbourhood)]
    pub neighbourhood: Option<Neighbourhood>,
    /// Board pitch in the estimate's units (37.5 mm, 1 tile), for files without metadata; > 0.
    #[arg(long, value_parser = crate::args::positive_f32)]
    pub pitch: Option<f32>,
    /// Step range MIN..MAX (half-open) for the draw, for files without metadata.
    #[arg(long)]
    pub step_range: Option<StepRange>,
    /// Order of the model's estimate channels: x-y (SPEC) or row-col (the reference kit's
    /// relative models, detected from their metadata); overrides the file's.
    #[arg(long, value_parser = notation::parse_estimate_order)]
    pub estimate_order: Option<EstimateOrder>,
    /// Reverse the row order of every reading before the model sees it: SPEC-order readings
    /// (row 0 at -y: the twin, `data import --flip-rows`) for the reference kit's
    /// Calibrated/Uncalibrated models, which were trained with row 0 at +y. Agents are printed
    /// in the input's order.
    #[arg(long)]
    pub flip_rows: bool,
}

/// Run `ncasense infer`.
pub fn run(args: InferArgs) -> Result<()> {
    let options = LoadOptions {
        layout: args.layout,
        variant: args.variant,
        neighbourhood: args.neighbourhood,
        fire_rate: None,
        steps: args.step_range,
        pitch: args.pitch,
        estimate_order: args.estimate_order,
    };
    let loaded = io::load(&args.model, &options)?;
    if !loaded.info.defaulted.is_empty() {
        eprintln!(
            "note: {} does not state {}; using the paper's defaults (pass --layout/--variant/--neighbourhood/--pitch/--step-range to set them)",
            args.model.display(),
            loaded.info.defaulted.join(", ")
        );
    }
    if loaded.info.estimate_order_from == SettingSource::KitConvention {
        eprintln!(
            "note: {} is the reference kit's relative model, whose estimate is (row, col): read as {} and printed as \
             (x, y) (--estimate-order x-y reads it as stored)",
            args.model.display(),
            loaded.model.config.estimate_order.name()
        );
    }
    let model = &loaded.model;
    let inference = Inference::new(model, args.rows, args.cols).with_context(|| {
        format!("--rows {} --cols {}: {} cannot run on this board", args.rows, args.cols, args.model.display())
    })?;
    // Checked against MAX_BOARD_CELLS by `Inference::new`: no overflow.
    let cells = args.rows * args.cols;
    let readings = read_readings(&args.readings, cells).map_err(|e| match e {
        ReadingsFileError::Parse { source: ReadingsError::WrongCount { .. }, .. } => {
            anyhow!("{e} [board {}x{}; set --rows and --cols for another size]", args.rows, args.cols)
        }
        other => other.into(),
    })?;
    let lines: Vec<usize> = readings.iter().map(|r| r.line).collect();
    let mut values: Vec<Vec<f32>> = readings.into_iter().map(|r| r.values).collect();
    if args.flip_rows {
        for v in &mut values {
            flip_rows(v, args.cols);
        }
    }
    let run_options = RunOptions { steps: args.steps, fire_rate: args.fire_rate, seed: args.seed };
    let mut estimates = inference.run(&values, &run_options).map_err(|e| match e {
        InferenceError::NonFiniteState { reading, .. } | InferenceError::NonFiniteEstimate { reading } => {
            anyhow!("{}: line {}: {e}", args.readings.display(), lines[reading])
        }
        other => other.into(),
    })?;
    // A relative model: one estimate per connected contact region (the model's order of cells).
    let relative = model.config.variant == Variant::Relative;
    let objects: Vec<_> = (if relative { &estimates[..] } else { &[] })
        .iter()
        .zip(&values)
        .map(|(e, v)| object_estimates(model, v, &e.agents, args.rows, args.cols))
        .collect();
    if args.flip_rows {
        // Agent k of the output is cell k of the input.
        for e in &mut estimates {
            flip_rows(&mut e.agents, args.cols);
        }
    }
    let mut each = estimates.iter().map(serde_json::to_value).collect::<Result<Vec<_>, _>>()?;
    if relative {
        each.iter_mut().zip(objects).for_each(|(v, o)| v["objects"] = serde_json::json!(o));
    }
    let json = if each.len() == 1 && !args.array { each.swap_remove(0) } else { serde_json::Value::Array(each) };
    let text = if args.pretty { serde_json::to_string_pretty(&json)? } else { serde_json::to_string(&json)? };
    println!("{text}");
    Ok(())
}

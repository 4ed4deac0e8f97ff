//! `ncasense infer`: run a weight file on board readings and print the agents' estimates as
//! JSON.
//!
//! Input: one reading of the whole board per line, `rows * cols` numbers in row-major order,
//! separated by commas and/or whitespace; `#` starts a comment, blank lines are skipped (see
//! `ncasense::model::readings`). `-` reads standard input.
//!
//! Output (standard output): for one reading a single object
//! `{"agents": [[x, y], ...], "mean": [x, y]}` (agents row-major); for two or more readings a
//! JSON array of such objects in input order (`--array` gives an array for one reading too).
//! `mean` is `null` only for the relative variant on a reading with no contact cell.
//!
//! Steps: `--steps N` fixes them; otherwise each reading draws its count from the model's step
//! range (15..30 for the paper), the same draw as training, from the generator seeded by
//! `--seed` (default 0). `--fire-rate` (default: the model's, 0.8 for the paper) sets the
//! asynchrony; with `--fire-rate 1 --steps N` the output does not depend on the seed.
//!
//! Estimate order: every estimate is printed as `(x, y)`. A model's two estimate channels are
//! read in its order (`ncasense::model::EstimateOrder`): `x-y` (SPEC §3), or `row-col` for the
//! reference kit's relative `Scalability` model, which outputs `(Δrow, Δcol)`; the loader takes
//! that from the kit's metadata (and says so on stderr), `--estimate-order` overrides it.
//!
//! Row order: readings are in SPEC §1's order, row 0 at the board's −y edge. The reference
//! kit's `Calibrated`/`Uncalibrated` models were trained with row 0 at +y: `--flip-rows`
//! reverses the rows of every reading before the model sees it (and lists the agents back in
//! the input's order), so those models run on SPEC-order readings (the twin's, `ncasense data
//! import --flip-rows`). Kit-order readings (`ncasense data import` without it) need no flag.

use std::path::PathBuf;

use anyhow::{anyhow, Context, Result};
use clap::Args;
use ncasense::agent::{Neighbourhood, Variant};
use ncasense::engine::inference::{Inference, RunOptions};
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
    /// Steps per reading (default: drawn from the model's step range with the seed).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Probability that a cell fires on a step, in (0, 1] (default: the model's).
    #[arg(long)]
    pub fire_rate: Option<f32>,
    /// Seed for the step counts and fire masks.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Board rows.
    #[arg(long, default_value_t = 4, requires = "cols")]
    pub rows: usize,
    /// Board columns.
    #[arg(long, default_value_t = 4, requires = "rows")]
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
    /// Board pitch in the estimate's units (37.5 mm, 1 tile), for files without metadata.
    #[arg(long)]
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
    let inference = Inference::new(model, args.rows, args.cols)
        .with_context(|| format!("{} cannot run on a {}x{} board", args.model.display(), args.rows, args.cols))?;
    let cells = args.rows * args.cols;
    let readings = read_readings(&args.readings, cells).map_err(|e| match e {
        ReadingsFileError::Parse { source: ReadingsError::WrongCount { .. }, .. } => {
            anyhow!("{e} [board {}x{}; set --rows and --cols for another size]", args.rows, args.cols)
        }
        other => other.into(),
    })?;
    let mut values: Vec<Vec<f32>> = readings.into_iter().map(|r| r.values).collect();
    if args.flip_rows {
        for v in &mut values {
            flip_rows(v, args.cols);
        }
    }
    let run_options = RunOptions { steps: args.steps, fire_rate: args.fire_rate, seed: args.seed };
    let mut estimates = inference.run(&values, &run_options)?;
    if args.flip_rows {
        // Agent k of the output is cell k of the input.
        for e in &mut estimates {
            flip_rows(&mut e.agents, args.cols);
        }
    }
    let json = if estimates.len() == 1 && !args.array {
        serde_json::to_value(&estimates[0])?
    } else {
        serde_json::to_value(&estimates)?
    };
    let text = if args.pretty { serde_json::to_string_pretty(&json)? } else { serde_json::to_string(&json)? };
    println!("{text}");
    Ok(())
}

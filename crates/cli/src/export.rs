//! `ncasense export` (firmware code and footprint) and `ncasense int8-report` (what int8
//! costs in accuracy): argument parsing and wiring over `ncasense::firmware` and
//! `ncasense::model::{quantize, precision}`.

use std::path::{Path, PathBuf};

use crate::args::{write_output, ReadingsArgs, Seed};
use anyhow::{bail, Context, Result};
use clap::Args;
use ncasense::dataset::Dataset;
use ncasense::experiments::int8_cost::{int8_cost, quantize_on_dataset, Int8Options};
use ncasense::firmware::{footprint_report, ExportFormat, FirmwareWeights, Precision};
use ncasense::model::precision_report::distance_unit;
use ncasense::model::{NcaConfig, NcaModel};

/// The most samples `--samples` and `--calibration-samples` draw (the paper's data set holds
/// 90,000).
const MAX_SAMPLES: u64 = 1_000_000;

/// Where calibration readings come from (shared by both commands).
#[derive(Args, Debug, Clone)]
pub struct CalibrationArgs {
    #[command(flatten)]
    pub readings: ReadingsArgs,
    /// How many calibration samples (drawn at random) the int8 activation ranges are taken from
    /// (1..=1000000; all when the data set holds fewer).
    #[arg(long, default_value_t = 200, value_parser = crate::args::count(1, MAX_SAMPLES))]
    pub calibration_samples: usize,
    #[command(flatten)]
    pub seed: Seed,
}

/// `ncasense export`: the model as firmware code, or its footprint on a micro-controller.
#[derive(Args, Debug)]
pub struct ExportArgs {
    /// Model weight file (safetensors). Optional with --footprint (the paper's configuration).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// What to write.
    #[arg(long, value_enum, required_unless_present = "footprint")]
    pub format: Option<ExportFormat>,
    /// Precision of the exported weights.
    #[arg(long, value_enum, default_value = "f32")]
    pub precision: Precision,
    /// Output file (default: standard output).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print flash, RAM per agent, multiply-adds and the estimated time per step on a 600 MHz
    /// Cortex-M7, for f32 and int8, instead of exporting.
    #[arg(long)]
    pub footprint: bool,
    /// Data set (folder) whose readings calibrate the int8 activation ranges; required for
    /// --precision int8 (use the training set). `--calibration` is an old name for it.
    #[arg(long, alias = "calibration")]
    pub activation_data: Option<PathBuf>,
    #[command(flatten)]
    pub calib: CalibrationArgs,
}

/// `ncasense int8-report`: mean error of the f32 model and of its int8 quantization on the
/// same test samples (same step counts, same fire masks).
#[derive(Args, Debug)]
pub struct Int8ReportArgs {
    /// Model weight file (safetensors).
    #[arg(long)]
    pub model: PathBuf,
    /// Test data set (folder).
    #[arg(long)]
    pub data: PathBuf,
    /// Data set (folder; use the training set) whose readings calibrate the int8 activation
    /// ranges. Without it, they are drawn from the test set's samples that are not evaluated.
    /// `--calibration` is an old name for it.
    #[arg(long, alias = "calibration")]
    pub activation_data: Option<PathBuf>,
    /// Test samples to evaluate (drawn at random; all when fewer), 1..=1000000.
    #[arg(long, default_value_t = 1000, value_parser = crate::args::count(1, MAX_SAMPLES))]
    pub samples: usize,
    #[command(flatten)]
    pub calib: CalibrationArgs,
}

fn load_model(path: &Path) -> Result<NcaModel> {
    NcaModel::load(path).with_context(|| format!("loading model {}", path.display()))
}

fn load_dataset(path: &Path) -> Result<Dataset> {
    Dataset::load(path).with_context(|| format!("loading data set {}", path.display()))
}

impl CalibrationArgs {
    /// The readings and draws of the int8 calibration.
    fn options(&self) -> Int8Options {
        let (kind, threshold) = (self.readings.kind(), self.readings.threshold);
        Int8Options { kind, threshold, calibration_samples: self.calibration_samples, seed: self.seed.seed }
    }
}

/// Run `ncasense export`.
pub fn run_export(args: ExportArgs) -> Result<()> {
    let model = args.model.as_deref().map(load_model).transpose()?;
    if args.footprint {
        let config = model.as_ref().map(|m| m.config).unwrap_or_else(NcaConfig::paper_absolute);
        let what = args.model.as_ref().map_or("the paper's configuration".to_string(), |p| p.display().to_string());
        let text = footprint_report(&config, &what);
        return write_output(args.out.as_deref(), &text);
    }
    let Some(model) = model else { bail!("--model is required to export (only --footprint works without one)") };
    let format = args.format.context("--format is required (c-header or rust)")?;
    let source =
        args.model.as_ref().and_then(|p| p.file_name()).map_or("a model".into(), |n| n.to_string_lossy().into_owned());
    let quantized = match args.precision {
        Precision::F32 => None,
        Precision::Int8 => {
            let path = args.activation_data.as_deref().context(
                "--precision int8 needs --activation-data DATASET (the training set) to calibrate the activation ranges",
            )?;
            Some(quantize_on_dataset(&model, &load_dataset(path)?, path, &args.calib.options())?)
        }
    };
    let weights = match &quantized {
        Some(q) => FirmwareWeights::Int8(q),
        None => FirmwareWeights::F32(&model),
    };
    write_output(args.out.as_deref(), &format.write(&weights, &source)?)
}

/// Run `ncasense int8-report`.
pub fn run_int8_report(args: Int8ReportArgs) -> Result<()> {
    let model = load_model(&args.model)?;
    let test = load_dataset(&args.data)?;
    let activation = match &args.activation_data {
        Some(path) => Some((load_dataset(path)?, path.as_path())),
        None => None,
    };
    let options = args.calib.options();
    let activation = activation.as_ref().map(|(data, path)| (data, *path));
    let cmp = int8_cost(&model, (&test, &args.data), activation, args.samples, &options)?;
    let mut s = format!(
        "int8 accuracy cost: {} on {} ({} samples, {} calibration samples, seed {})\n",
        args.model.display(),
        args.data.display(),
        cmp.samples,
        args.calib.calibration_samples,
        options.seed
    );
    s.push_str(&cmp.to_text(distance_unit(model.config.variant)));
    write_output(None, &s)
}

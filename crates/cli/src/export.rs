//! `ncasense export` (firmware code and footprint) and `ncasense int8-report` (what int8
//! costs in accuracy): argument parsing and wiring over `ncasense::firmware` and
//! `ncasense::model::{quantize, precision}`.

use std::path::{Path, PathBuf};

use crate::args::{write_output, ReadingsArgs, Seed};
use anyhow::{bail, Context, Result};
use clap::Args;
use ncasense::dataset::Dataset;
use ncasense::firmware::compat::{check_calibration_board, quantize_from_readings, CalibrationBoard};
use ncasense::firmware::{footprint_report, ExportFormat, FirmwareWeights, Precision};
use ncasense::model::precision::{compare_precision, EvalSample};
use ncasense::model::precision_report::distance_unit;
use ncasense::model::quantize::QuantizedModel;
use ncasense::model::{NcaConfig, NcaModel};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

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

/// The board a data set was recorded on, checked against the model.
fn board_of(data: &Dataset, config: &NcaConfig, path: &Path) -> Result<(usize, usize)> {
    let g = &data.info.geometry;
    let board = CalibrationBoard { rows: g.rows, cols: g.cols, pitch_mm: g.pitch, samples: data.samples.len() };
    check_calibration_board(config, &board).with_context(|| format!("{}", path.display()))?;
    Ok((g.rows, g.cols))
}

/// Per-sample reading vectors of a data set (thresholded when asked).
fn sample_readings(data: &Dataset, calib: &CalibrationArgs) -> Vec<Vec<f32>> {
    let (flat, _) = data.readings_and_targets(calib.readings.kind(), calib.readings.threshold);
    flat.chunks(data.coils()).map(<[f32]>::to_vec).collect()
}

/// Quantize `model` with activation ranges from a random `--calibration-samples` of `readings`.
fn quantize_with(
    model: &NcaModel,
    board: (usize, usize),
    readings: &[&[f32]],
    calib: &CalibrationArgs,
    rng: &mut ChaCha8Rng,
) -> Result<QuantizedModel> {
    Ok(quantize_from_readings(model, board.0, board.1, readings, calib.calibration_samples, rng)?)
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
            let data = load_dataset(path)?;
            let board = board_of(&data, &model.config, path)?;
            let readings = sample_readings(&data, &args.calib);
            let refs: Vec<&[f32]> = readings.iter().map(Vec::as_slice).collect();
            let mut rng = ChaCha8Rng::seed_from_u64(args.calib.seed.seed);
            Some(quantize_with(&model, board, &refs, &args.calib, &mut rng)?)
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
    let (rows, cols) = board_of(&test, &model.config, &args.data)?;
    let seed = args.calib.seed.seed;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let readings = sample_readings(&test, &args.calib);
    let mut order: Vec<usize> = (0..readings.len()).collect();
    order.shuffle(&mut rng);
    let (eval_idx, rest) = order.split_at(args.samples.min(order.len()));
    let quantized = match &args.activation_data {
        Some(path) => {
            let data = load_dataset(path)?;
            let board = board_of(&data, &model.config, path)?;
            if board != (rows, cols) {
                bail!("{}: board {}x{} differs from the test set's {rows}x{cols}", path.display(), board.0, board.1);
            }
            let calib = sample_readings(&data, &args.calib);
            let refs: Vec<&[f32]> = calib.iter().map(Vec::as_slice).collect();
            quantize_with(&model, board, &refs, &args.calib, &mut rng)?
        }
        None => {
            if rest.is_empty() {
                bail!("every test sample is evaluated, none is left to calibrate on: pass --activation-data or fewer --samples");
            }
            let refs: Vec<&[f32]> = rest.iter().map(|&i| readings[i].as_slice()).collect();
            quantize_with(&model, (rows, cols), &refs, &args.calib, &mut rng)?
        }
    };
    let samples: Vec<EvalSample> =
        eval_idx.iter().map(|&i| EvalSample { readings: &readings[i], centre: Some(test.samples[i].centre) }).collect();
    let cmp = compare_precision(&model, &quantized, rows, cols, &samples, seed)?;
    let unit = distance_unit(model.config.variant);
    let mut s = format!(
        "int8 accuracy cost: {} on {} ({} samples, {} calibration samples, seed {})\n",
        args.model.display(),
        args.data.display(),
        cmp.samples,
        args.calib.calibration_samples,
        seed
    );
    s.push_str(&cmp.to_text(unit));
    write_output(None, &s)
}

//! `ncasense export` (firmware code and footprint) and `ncasense int8-report` (what int8
//! costs in accuracy): argument parsing and wiring over `ncasense::firmware` and
//! `ncasense::model::{quantize, precision}`.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use ncasense::dataset::{Dataset, ReadingKind};
use ncasense::firmware::{c_header, footprint, rust_module, CortexM7Timing, FirmwareWeights, Footprint, Precision};
use ncasense::model::precision::{compare_precision, DistanceStats, EvalSample};
use ncasense::model::quantize::{calibrate, quantize, QuantizedModel};
use ncasense::model::{NcaConfig, NcaModel};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Output format of `ncasense export`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ExportFormat {
    /// A self-contained C header: weights, layout macros and a reference `nca_step`.
    CHeader,
    /// A Rust module with `static` weights for the `no_std` agent crate.
    Rust,
}

/// Numeric precision on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum PrecisionArg {
    /// 32-bit floats, as trained.
    F32,
    /// int8 weights and activations (post-training quantization; needs calibration data).
    Int8,
}

/// Readings to use from a data set.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ReadingArg {
    /// Grams through each coil's fitted curve.
    Calibrated,
    /// Raw baseline-relative readings.
    Uncalibrated,
}

impl From<ReadingArg> for ReadingKind {
    fn from(r: ReadingArg) -> Self {
        match r {
            ReadingArg::Calibrated => ReadingKind::Calibrated,
            ReadingArg::Uncalibrated => ReadingKind::Uncalibrated,
        }
    }
}

/// Where calibration readings come from (shared by both commands).
#[derive(Args, Debug, Clone)]
pub struct CalibrationArgs {
    /// Which readings of the data sets feed the model.
    #[arg(long, value_enum, default_value = "calibrated")]
    pub reading: ReadingArg,
    /// Readings below this value are set to 0 (as for a model trained on thresholded data).
    #[arg(long)]
    pub threshold: Option<f32>,
    /// How many calibration samples (drawn at random) the int8 activation ranges are taken from.
    #[arg(long, default_value_t = 200)]
    pub calibration_samples: usize,
    /// Seed for sample selection, step counts and fire masks.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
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
    pub precision: PrecisionArg,
    /// Output file (default: standard output).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print flash, RAM per agent, multiply-adds and the estimated time per step on a 600 MHz
    /// Cortex-M7, for f32 and int8, instead of exporting.
    #[arg(long)]
    pub footprint: bool,
    /// Data set (folder) whose readings calibrate the int8 activation ranges; required for
    /// --precision int8 (use the training set).
    #[arg(long)]
    pub calibration: Option<PathBuf>,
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
    /// Calibration data set (folder; use the training set). Without it, the calibration samples
    /// are drawn from the test set's samples that are not evaluated.
    #[arg(long)]
    pub calibration: Option<PathBuf>,
    /// Test samples to evaluate (drawn at random; all when fewer).
    #[arg(long, default_value_t = 1000)]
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
    let (rows, cols) = (data.info.geometry.rows, data.info.geometry.cols);
    if config.layout.sensor != 1 {
        bail!(
            "{}: data sets hold one reading per coil; the model has {} sensor channels",
            path.display(),
            config.layout.sensor
        );
    }
    if data.samples.is_empty() {
        bail!("{}: the data set has no samples", path.display());
    }
    let pitch = data.info.geometry.pitch;
    if config.variant == ncasense::agent::Variant::Absolute && (pitch - f64::from(config.pitch)).abs() > 1e-6 {
        bail!(
            "{}: the board's pitch is {pitch} mm but the model's is {} mm; the model's positions would not match",
            path.display(),
            config.pitch
        );
    }
    Ok((rows, cols))
}

/// Per-sample reading vectors of a data set (thresholded when asked).
fn sample_readings(data: &Dataset, calib: &CalibrationArgs) -> Vec<Vec<f32>> {
    let (flat, _) = data.readings_and_targets(calib.reading.into(), calib.threshold);
    flat.chunks(data.coils()).map(<[f32]>::to_vec).collect()
}

/// Quantize `model` with activation ranges from `readings` (a random `count` of them).
fn quantize_with(
    model: &NcaModel,
    rows: usize,
    cols: usize,
    readings: &[&[f32]],
    count: usize,
    rng: &mut ChaCha8Rng,
) -> Result<QuantizedModel> {
    if count == 0 {
        bail!("--calibration-samples must be at least 1");
    }
    let chosen: Vec<&[f32]> = readings.choose_multiple(rng, count.min(readings.len())).copied().collect();
    let ranges = calibrate(model, rows, cols, chosen, rng).context("calibrating the int8 activation ranges")?;
    Ok(quantize(model, &ranges)?)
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
        PrecisionArg::F32 => None,
        PrecisionArg::Int8 => {
            let path = args.calibration.as_deref().context(
                "--precision int8 needs --calibration DATASET (the training set) to calibrate the activation ranges",
            )?;
            let data = load_dataset(path)?;
            let (rows, cols) = board_of(&data, &model.config, path)?;
            let readings = sample_readings(&data, &args.calib);
            let refs: Vec<&[f32]> = readings.iter().map(Vec::as_slice).collect();
            let mut rng = ChaCha8Rng::seed_from_u64(args.calib.seed);
            Some(quantize_with(&model, rows, cols, &refs, args.calib.calibration_samples, &mut rng)?)
        }
    };
    let weights = match &quantized {
        Some(q) => FirmwareWeights::Int8(q),
        None => FirmwareWeights::F32(&model),
    };
    let text = match format {
        ExportFormat::CHeader => c_header(&weights, &source)?,
        ExportFormat::Rust => rust_module(&weights, &source)?,
    };
    write_output(args.out.as_deref(), &text)
}

fn write_output(out: Option<&Path>, text: &str) -> Result<()> {
    match out {
        Some(path) => std::fs::write(path, text).with_context(|| format!("writing {}", path.display())),
        None => print_stdout(text),
    }
}

/// Write to standard output; a closed pipe (`| head`) ends quietly.
fn print_stdout(text: &str) -> Result<()> {
    use std::io::Write;
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => Ok(other.context("writing to standard output")?),
    }
}

fn bytes(n: usize) -> String {
    format!("{n} B")
}

/// The footprint table for f32 and int8 with the cycle model's assumptions.
pub fn footprint_report(config: &NcaConfig, what: &str) -> String {
    let t = CortexM7Timing::M7_600MHZ;
    let f = footprint(config, Precision::F32, &t);
    let q = footprint(config, Precision::Int8, &t);
    let l = config.layout;
    let mut s = format!(
        "Footprint of one agent: {what}\n  layout E{} / constants {} / sensor {} / hidden {} ({} channels), {} hidden units, {}, {}\n\n",
        l.estimate,
        l.constants,
        l.sensor,
        l.hidden,
        l.channels(),
        config.hidden_units,
        config.neighbourhood.name(),
        config.variant.name()
    );
    type Row = (&'static str, fn(&Footprint) -> String);
    let rows: [Row; 11] = [
        ("flash: weights, biases, scales", |x| bytes(x.flash_bytes)),
        ("RAM per agent (C reference)", |x| bytes(x.ram_bytes())),
        ("  own state", |x| bytes(x.state_bytes)),
        ("  3x3 neighbourhood block", |x| bytes(x.block_bytes)),
        ("  scratch of one step", |x| bytes(x.scratch_bytes)),
        ("  (Rust agent crate stack scratch)", |x| bytes(x.rust_scratch_bytes)),
        ("multiply-adds per step", |x| x.multiply_adds().to_string()),
        ("  perception (f32)", |x| x.perception_macs.to_string()),
        ("  dense layers", |x| x.dense_macs.to_string()),
        ("est. cycles per step", |x| format!("{:.0}", x.cycles)),
        ("est. time per step, 600 MHz M7", |x| format!("{:.1} us", x.micros_per_step)),
    ];
    s.push_str(&format!("  {:<38} {:>10} {:>10}\n", "", "f32", "int8"));
    for (name, value) in rows {
        s.push_str(&format!("  {:<38} {:>10} {:>10}\n", name, value(&f), value(&q)));
    }
    let steps = config.steps.max.saturating_sub(1).max(config.steps.min);
    s.push_str(&format!(
        "  {:<38} {:>10} {:>10}\n",
        format!("est. time per estimate ({steps} steps)"),
        format!("{:.2} ms", f.micros_per_step * steps as f64 / 1e3),
        format!("{:.2} ms", q.micros_per_step * steps as f64 / 1e3)
    ));
    s.push_str(&format!(
        "\nCycle model (an estimate, not a measurement): Cortex-M7 at {:.0} MHz, weights in TCM or cache (1-cycle loads).\n\
         f32: one VFMA.F32 per cycle plus the weight load, {} cycles per multiply-add (dense loops interleaved over\n\
         several rows to hide the FMA latency; a naive single-accumulator loop is about 2x slower).\n\
         int8: SMLAD does two 16-bit multiply-adds per cycle; unpacking int8 weights with SXTB16 and the loads bring it\n\
         to {} cycle per multiply-add; perception stays f32; {} cycles to quantize each feature, {} to finish each\n\
         hidden unit, {} per output.\n",
        t.clock_hz / 1e6,
        t.f32_cycles_per_mac,
        t.int8_cycles_per_mac,
        t.quantize_feature_cycles,
        t.int8_hidden_cycles,
        t.output_cycles
    ));
    s
}

fn stats_line(name: &str, s: &DistanceStats, unit: &str) -> String {
    format!(
        "  {name:<26} mean {:>8.3} {unit}  median {:>8.3}  sd {:>8.3}  max {:>8.3}\n",
        s.mean, s.median, s.sd, s.max
    )
}

/// Run `ncasense int8-report`.
pub fn run_int8_report(args: Int8ReportArgs) -> Result<()> {
    let model = load_model(&args.model)?;
    let test = load_dataset(&args.data)?;
    let (rows, cols) = board_of(&test, &model.config, &args.data)?;
    if args.samples == 0 {
        bail!("--samples must be at least 1");
    }
    let mut rng = ChaCha8Rng::seed_from_u64(args.calib.seed);
    let readings = sample_readings(&test, &args.calib);
    let mut order: Vec<usize> = (0..readings.len()).collect();
    order.shuffle(&mut rng);
    let (eval_idx, rest) = order.split_at(args.samples.min(order.len()));
    let quantized = match &args.calibration {
        Some(path) => {
            let data = load_dataset(path)?;
            let board = board_of(&data, &model.config, path)?;
            if board != (rows, cols) {
                bail!("{}: board {}x{} differs from the test set's {rows}x{cols}", path.display(), board.0, board.1);
            }
            let calib = sample_readings(&data, &args.calib);
            let refs: Vec<&[f32]> = calib.iter().map(Vec::as_slice).collect();
            quantize_with(&model, rows, cols, &refs, args.calib.calibration_samples, &mut rng)?
        }
        None => {
            if rest.is_empty() {
                bail!("every test sample is evaluated, none is left to calibrate on: pass --calibration or fewer --samples");
            }
            let refs: Vec<&[f32]> = rest.iter().map(|&i| readings[i].as_slice()).collect();
            quantize_with(&model, rows, cols, &refs, args.calib.calibration_samples, &mut rng)?
        }
    };
    let samples: Vec<EvalSample> =
        eval_idx.iter().map(|&i| EvalSample { readings: &readings[i], centre: Some(test.samples[i].centre) }).collect();
    let cmp = compare_precision(&model, &quantized, rows, cols, &samples, args.calib.seed)?;
    let unit = if model.config.variant == ncasense::agent::Variant::Absolute { "mm" } else { "tiles" };
    let mut s = format!(
        "int8 accuracy cost: {} on {} ({} samples, {} calibration samples, seed {})\n",
        args.model.display(),
        args.data.display(),
        cmp.samples,
        args.calib.calibration_samples,
        args.calib.seed
    );
    if let (Some(ef), Some(ei)) = (&cmp.f32_error, &cmp.int8_error) {
        s.push_str(&stats_line("f32 error", ef, unit));
        s.push_str(&stats_line("int8 error", ei, unit));
    }
    s.push_str(&stats_line("f32 vs int8 estimate gap", &cmp.estimate_gap, unit));
    if let Some(d) = cmp.mean_error_increase() {
        let verdict = if unit == "mm" {
            if d < 0.5 {
                " (target: under 0.5 mm worse: met)"
            } else {
                " (target: under 0.5 mm worse: NOT met)"
            }
        } else {
            ""
        };
        s.push_str(&format!("  int8 mean error - f32 mean error: {d:+.3} {unit}{verdict}\n"));
    }
    print_stdout(&s)
}

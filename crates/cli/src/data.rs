//! `ncasense data ...`: data sets from the command line: generate from the twin, import the
//! reference kit (or a moving object's recording), split, threshold, merge, statistics, coverage.

use crate::args::{Seed, TwinBuild};
use anyhow::{bail, Result};
use clap::{Args, Subcommand};
use ncasense::board::ObjectShape;
use ncasense::dataset::folders::{import_folder, merge_folders, split_folder, threshold_folder};
use ncasense::dataset::format::check_output;
use ncasense::dataset::heatmap::write_coverage_png;
use ncasense::dataset::load::choose_objects;
use ncasense::dataset::{
    generate, generate_motion, Dataset, GenerateOptions, ImportPolicy, KitImportOptions, MotionSettings, ReadingKind,
};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// `ncasense data` subcommands.
#[derive(Subcommand, Debug)]
pub enum DataCommand {
    /// Generate the paper's data set (or a smaller one) from the board twin.
    Generate(Box<GenerateArgs>),
    /// Import the reference kit's folder layout into the project's format.
    Import(ImportArgs),
    /// Split a data set 50/50 (or --test-fraction) by placement into train and test folders.
    Split(SplitArgs),
    /// Set readings under a threshold to 0 (the kit's 25 g / 40 g copies).
    Threshold(ThresholdArgs),
    /// Counts per object, value ranges, and a PNG coverage map of the placements.
    Stats(StatsArgs),
    /// Merge data sets of one board into one: placements renumbered, each one's source
    /// recorded; geometry, units, threshold and reading kinds must be equal.
    Merge(MergeArgs),
}

/// `data merge`.
#[derive(Args, Debug)]
pub struct MergeArgs {
    /// The data set folders, in the order their placements go in.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Output folder (never one of the inputs).
    #[arg(long)]
    out: PathBuf,
    /// Replace an existing data set at the output (never an input, never a folder that is not a data set).
    #[arg(long)]
    force: bool,
}

/// `data generate`.
#[derive(Args, Debug)]
pub struct GenerateArgs {
    /// Output folder (dataset.json + samples.csv).
    #[arg(long)]
    out: PathBuf,
    /// Seed of the twin, the calibration run and the placements.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[command(flatten)]
    twin: TwinBuild,
    /// Small and fast (CI): a tenth of the placements, 10 samples each.
    #[arg(long)]
    quick: bool,
    /// Multiplier on the paper's 50–150 placements per object (0 < scale <= 1000).
    #[arg(long, value_parser = crate::args::positive::<f64>(1000.0))]
    placements_scale: Option<f64>,
    /// Exactly this many placements per object instead (1..=1000000; the samples in all are
    /// bounded by MAX_GENERATED_SAMPLES).
    #[arg(long, value_parser = crate::args::count(1, 1_000_000))]
    placements: Option<usize>,
    /// Samples per placement (default 50, 10 with --quick), at least 1; the samples in all are
    /// bounded by MAX_GENERATED_SAMPLES.
    #[arg(long, value_parser = crate::args::count(1, u64::MAX))]
    samples: Option<usize>,
    /// Objects, comma-separated catalogue names (default: the paper's A,B,H,J,L,S,T,Z,X).
    #[arg(long, value_delimiter = ',')]
    objects: Option<Vec<String>>,
    /// JSON file of extra user objects (usable in --objects; all placed when --objects is not given).
    #[arg(long)]
    objects_file: Option<PathBuf>,
    /// Calibration polynomial degree (1..=6).
    #[arg(long, default_value_t = 2, value_parser = crate::args::count(1, 6))]
    degree: usize,
    /// Also save the calibration used for the calibrated readings.
    #[arg(long)]
    calibration_out: Option<PathBuf>,
    /// Moving objects (sequences of frames, format version 2) instead of placements.
    #[command(flatten)]
    motion: MotionSettings,
    /// Replace an existing data set at the output (never an input, never a folder that is not a data set).
    #[arg(long)]
    force: bool,
}

/// `data import`.
#[derive(Args, Debug)]
pub struct ImportArgs {
    /// The kit folder (e.g. Dataset/Threshold0g).
    #[arg(long, required_unless_present = "recording")]
    kit: Option<PathBuf>,
    #[command(flatten)]
    recording: ncasense::device::import::RecordingImport,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Skip placement folders with a missing or malformed CSV (each is reported) instead of refusing.
    #[arg(long)]
    skip_bad: bool,
    /// Reverse the coil rows of every reading: the kit's readings put row 0 at +y, SPEC §1 (the
    /// twin, models trained here) at -y. Use it to run SPEC-order models on kit data; leave it
    /// off for the kit's own Calibrated/Uncalibrated models.
    #[arg(long)]
    flip_rows: bool,
    /// Replace an existing data set at the output (never an input, never a folder that is not a data set).
    #[arg(long)]
    force: bool,
}

/// `data split`.
#[derive(Args, Debug)]
pub struct SplitArgs {
    /// The data set folder.
    #[arg(long)]
    data: PathBuf,
    /// Train output folder.
    #[arg(long)]
    train_out: PathBuf,
    /// Test output folder.
    #[arg(long)]
    test_out: PathBuf,
    /// Fraction of placements for the test side (0 < fraction < 1).
    #[arg(long, default_value_t = 0.5, value_parser = crate::args::open_fraction)]
    test_fraction: f64,
    #[command(flatten)]
    seed: Seed,
    /// Replace an existing data set at an output (never an input, never a folder that is not a data set).
    #[arg(long)]
    force: bool,
}

/// `data threshold`.
#[derive(Args, Debug)]
pub struct ThresholdArgs {
    /// The data set folder.
    #[arg(long)]
    data: PathBuf,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// The threshold, in the readings' unit (g for calibrated); a finite number.
    #[arg(long, allow_hyphen_values = true, value_parser = crate::args::finite_f32)]
    value: f32,
    /// Which readings: calibrated or uncalibrated.
    #[arg(long, default_value = "calibrated")]
    kind: ReadingKind,
    /// Replace an existing data set at the output (never an input, never a folder that is not a data set).
    #[arg(long)]
    force: bool,
}

/// `data stats`.
#[derive(Args, Debug)]
pub struct StatsArgs {
    /// The data set folder.
    #[arg(long)]
    data: PathBuf,
    /// Write the coverage heat map PNG here.
    #[arg(long)]
    png: Option<PathBuf>,
    /// Bin size of the heat map, mm (0 < size <= 10000).
    #[arg(long, default_value_t = 7.5, value_parser = crate::args::positive::<f64>(10_000.0))]
    bin_mm: f64,
    /// Print JSON instead of Markdown.
    #[arg(long)]
    json: bool,
}

fn generate_cmd(a: GenerateArgs) -> Result<()> {
    let inputs: Vec<&Path> = a.twin.params.iter().chain(&a.objects_file).map(PathBuf::as_path).collect();
    check_output(&a.out, &inputs, a.force)?;
    let base = if a.quick { GenerateOptions::quick(a.seed) } else { GenerateOptions::paper(a.seed) };
    let user = a.objects_file.as_deref().map(ObjectShape::from_json_file).transpose()?.unwrap_or_default();
    let opts = GenerateOptions {
        geometry: a.twin.board.geometry(),
        params: a.twin.parameters()?,
        objects: choose_objects(a.objects.as_deref(), user)?,
        placements_scale: a.placements_scale.unwrap_or(base.placements_scale),
        placements_per_object: a.placements,
        samples_per_placement: a.samples.unwrap_or(base.samples_per_placement),
        calibration_degree: a.degree,
        faults: a.twin.fault_specs()?,
        ..base
    };
    let t0 = Instant::now();
    let g = if a.motion.kind.is_some() { generate_motion(&opts, &a.motion)? } else { generate(&opts)? };
    let t_gen = t0.elapsed();
    g.dataset.save_new(&a.out, &inputs, a.force)?;
    let t_all = t0.elapsed();
    if let Some(p) = &a.calibration_out {
        g.calibration.save(p)?;
    }
    println!(
        "generated {} samples in {} placements of {} objects in {:.2} s (calibration included), written to {} in {:.2} s total",
        g.dataset.samples.len(),
        g.dataset.info.placements.len(),
        opts.objects.len(),
        t_gen.as_secs_f64(),
        a.out.display(),
        t_all.as_secs_f64()
    );
    Ok(())
}

fn import_cmd(a: ImportArgs) -> Result<()> {
    let Some(kit) = &a.kit else {
        return crate::args::write_output(None, &(a.recording.import_to(&a.out, a.force)? + "\n"));
    };
    let policy = if a.skip_bad { ImportPolicy::Skip } else { ImportPolicy::Refuse };
    let s = import_folder(kit, &a.out, KitImportOptions { policy, flip_rows: a.flip_rows }, a.force)?;
    s.report.skipped.iter().for_each(|p| eprintln!("skipped {p}"));
    println!("{s}");
    Ok(())
}

fn split_cmd(a: SplitArgs) -> Result<()> {
    if a.train_out == a.test_out {
        bail!("--train-out and --test-out must differ");
    }
    println!("{}", split_folder(&a.data, &a.train_out, &a.test_out, a.test_fraction, a.seed.seed, a.force)?);
    Ok(())
}

fn threshold_cmd(a: ThresholdArgs) -> Result<()> {
    println!("{}", threshold_folder(&a.data, &a.out, a.kind, a.value, a.force)?);
    Ok(())
}

fn merge_cmd(a: MergeArgs) -> Result<()> {
    let inputs: Vec<&Path> = a.inputs.iter().map(PathBuf::as_path).collect();
    println!("{}", merge_folders(&inputs, &a.out, a.force)?);
    Ok(())
}

fn stats_cmd(a: StatsArgs) -> Result<()> {
    let d = Dataset::load(&a.data)?;
    let st = d.stats();
    if a.json {
        println!("{}", serde_json::to_string_pretty(&st)?);
    } else {
        print!("{}", st.to_markdown());
    }
    if let Some(p) = &a.png {
        write_coverage_png(&d, p, a.bin_mm)?;
        eprintln!("wrote coverage map {}", p.display());
    }
    Ok(())
}

/// Run a `data` subcommand.
pub fn run(cmd: DataCommand) -> Result<()> {
    match cmd {
        DataCommand::Generate(a) => generate_cmd(*a),
        DataCommand::Import(a) => import_cmd(a),
        DataCommand::Split(a) => split_cmd(a),
        DataCommand::Threshold(a) => threshold_cmd(a),
        DataCommand::Stats(a) => stats_cmd(a),
        DataCommand::Merge(a) => merge_cmd(a),
    }
}

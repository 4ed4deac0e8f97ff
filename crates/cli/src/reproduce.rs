//! `ncasense reproduce`: run the paper's whole evaluation on the board twin's data (or on a
//! user's data set: `--data DIR`, or `--train DIR --test DIR`) and write
//! the report directory (report.md, results.json, PNG and SVG figures, the GIF), with a
//! progress bar per stage.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use ncasense::dataset::Dataset;
use ncasense::experiments::reproduce::{reproduce_on, DataSource, Progress};
use ncasense::report::{write_run, ReproduceSettings};

/// Arguments of `ncasense reproduce`.
#[derive(Args, Debug)]
pub struct ReproduceArgs {
    /// A small run (a tenth of the data, short training): seconds in a release build, to check
    /// the pipeline; the numbers are not the paper's protocol.
    #[arg(long)]
    pub quick: bool,
    /// Where to write the report.
    #[arg(long, default_value = "report")]
    pub out: PathBuf,
    /// Master seed (every stage derives its own).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Override the NCA training steps (both variants and the scalability model), 1..=10000000
    /// (MAX_TRAIN_STEPS).
    #[arg(long, value_parser = crate::args::count(1, ncasense::train::MAX_TRAIN_STEPS as u64))]
    pub nca_steps: Option<usize>,
    /// Override the CNN training steps, 1..=10000000.
    #[arg(long, value_parser = crate::args::count(1, ncasense::train::MAX_TRAIN_STEPS as u64))]
    pub cnn_steps: Option<usize>,
    /// Rescale each data kind's readings so that the 95th percentile of its training split's
    /// non-zero readings becomes this value before the models see them (one constant per kind:
    /// a change of unit, not a calibration). Default: the readings as recorded.
    #[arg(long)]
    pub reading_scale: Option<f32>,
    /// Print the results as JSON on standard output when done.
    #[arg(long)]
    pub json: bool,
    /// Run on this data-set folder instead of the twin, split by placement (`--seed`,
    /// `--test-fraction`).
    #[arg(long, conflicts_with_all = ["train", "test"])]
    pub data: Option<PathBuf>,
    /// Share of `--data`'s placements in the test set, in (0, 1).
    #[arg(long, default_value_t = 0.5, requires = "data")]
    pub test_fraction: f64,
    /// Run on this training data-set folder (with `--test`).
    #[arg(long, requires = "test")]
    pub train: Option<PathBuf>,
    /// The test data-set folder (with `--train`).
    #[arg(long, requires = "train")]
    pub test: Option<PathBuf>,
}

fn load(p: &Path) -> Result<Dataset> {
    Dataset::load(p).with_context(|| format!("loading data set {}", p.display()))
}

/// One indicatif bar per stage.
struct Bars {
    bar: Option<ProgressBar>,
    hidden: bool,
}

impl Progress for Bars {
    fn start(&mut self, stage: &str, total: u64) {
        let bar = if self.hidden { ProgressBar::hidden() } else { ProgressBar::new(total) };
        bar.set_style(
            ProgressStyle::with_template("{prefix:>32} [{bar:30}] {pos}/{len} {elapsed:>4} {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        bar.set_prefix(stage.to_string());
        bar.enable_steady_tick(Duration::from_millis(200));
        self.bar = Some(bar);
    }

    fn advance(&mut self, n: u64, message: &str) {
        if let Some(b) = &self.bar {
            b.inc(n);
            if !message.is_empty() {
                b.set_message(message.to_string());
            }
        }
    }

    fn finish(&mut self, summary: &str) {
        if let Some(b) = self.bar.take() {
            b.finish_with_message(summary.to_string());
        }
    }
}

/// Run the command.
pub fn run(args: ReproduceArgs) -> Result<()> {
    let mut settings =
        if args.quick { ReproduceSettings::quick(args.seed) } else { ReproduceSettings::full(args.seed) };
    if let Some(n) = args.nca_steps {
        settings.nca_train_steps = n;
        settings.scale_train_steps = n;
    }
    if let Some(target) = args.reading_scale {
        anyhow::ensure!(target.is_finite() && target > 0.0, "--reading-scale {target}; accepted: a number > 0");
        settings.reading_scale_target = Some(target);
    }
    if let Some(n) = args.cnn_steps {
        settings.cnn_train_steps = n;
    }
    let mut bars = Bars { bar: None, hidden: args.json };
    let t0 = std::time::Instant::now();
    let source = match (&args.data, &args.train, &args.test) {
        (Some(d), _, _) => DataSource::Split {
            data: Box::new(load(d)?),
            name: d.display().to_string(),
            test_fraction: args.test_fraction,
        },
        (None, Some(tr), Some(te)) => DataSource::TrainTest {
            train: Box::new(load(tr)?),
            train_name: tr.display().to_string(),
            test: Box::new(load(te)?),
            test_name: te.display().to_string(),
        },
        _ => DataSource::Twin,
    };
    let run = reproduce_on(&settings, &source, &mut bars)?;
    let results = &run.results;
    write_run(&run, &args.out).with_context(|| format!("writing the report to {}", args.out.display()))?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(results)?);
    } else {
        eprintln!("report written to {} in {:.1} s", args.out.join("report.md").display(), t0.elapsed().as_secs_f64());
        for t in &results.targets {
            eprintln!(
                "  {:<52} {:>8.3} (limit {:.2}) {}",
                t.name,
                t.value,
                t.limit,
                if t.met { "met" } else { "MISSED" }
            );
        }
    }
    Ok(())
}

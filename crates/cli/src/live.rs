//! `ncasense live`: read frames from a board (or the simulator), turn them into readings, run the
//! agents continuously and show them: a terminal view (the `ncasense-tui` crate) or one JSON line per
//! frame (`--json`), optionally recording every frame to disk; with `--web [ADDR]` the browser
//! dashboard of `ncasense-web` instead of the terminal view (beside `--json`). The session itself is the
//! library's [`LiveSession`]; this module parses the options and wires them up.
//!
//! Board size: `--rows/--cols` (default 4 x 4, the paper's board). A frame must carry
//! `rows * cols` channels (coils row-major, docs/wire-protocol.md), at most 255; a frame with
//! another count is counted as malformed and skipped, and when a few such frames arrive in a row
//! the session stops with an error naming both sizes. A calibration must have the same rows and
//! columns.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;
use ncasense::device::append::{append_recording, check_append_target};
use ncasense::device::record::PlacementLabel;
use ncasense::device::session::{
    DatasetConfig, LiveSession, RecordingConfig, SessionConfig, SessionError, StreamError,
};
use ncasense::model::{NcaConfig, NcaModel};
use rand::SeedableRng;

use ncasense::device::session::{BoardOptions, PortOptions};
use ncasense_tui::Labels;

/// The board, its readings, the agents run on them, how long, and the dashboard and ROS 2
/// bridge beside: the flags `live` and `replay` share.
#[derive(Args)]
pub struct SessionArgs {
    #[command(flatten)]
    pub board: BoardOptions,
    #[command(flatten)]
    pub readings: PortOptions,
    /// Trained model (safetensors); without it an untrained model with the paper's
    /// initialisation runs, which shows the pipeline but not a meaningful estimate.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// NCA steps run per frame (state carries over between frames).
    #[arg(long, default_value_t = 2)]
    pub steps_per_frame: usize,
    /// Seed of the agents' asynchronous fire mask (and of the untrained model).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Stop after this many frames (default: run until stopped).
    #[arg(long)]
    pub frames: Option<u64>,
    #[command(flatten)]
    pub web: ncasense_web::WebOptions,
    #[cfg(feature = "ros2")]
    #[command(flatten)]
    pub ros: ncasense_ros2::RosOptions,
}

/// Options of `ncasense live`.
#[derive(Args)]
pub struct LiveArgs {
    /// Serial port of the board (e.g. /dev/ttyACM0), the path `device simulate` printed, or a
    /// file holding a captured stream (replayed once). A port that does not exist yet or is
    /// unplugged is waited for; a path that can never be one (a directory, /dev/null, no
    /// permission) is an error.
    #[arg(long)]
    pub port: String,
    #[command(flatten)]
    pub session: SessionArgs,
    /// One JSON line per frame on stdout instead of the terminal view.
    #[arg(long)]
    pub json: bool,
    /// Record every frame into this folder (flushed per frame): `frames.csv` and
    /// `recording.json`; with --label also a data set in `dataset/`.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// What lies on the board, `OBJECT@X,Y[,DEG]` (mm, board frame; e.g. from `ncasense vision
    /// locate`): the recording is then also written as a one-placement data set (needs
    /// --record and --calibration).
    #[arg(long)]
    pub label: Option<String>,
    /// Add the labelled placement to this existing data set when the recording ends well (needs
    /// --label; written atomically: a recording that fails, or stops before --frames, leaves
    /// the set as it was).
    #[arg(long)]
    pub append_to: Option<PathBuf>,
    /// Frames after the baseline left out of the data set (time to put the object down).
    #[arg(long, default_value_t = 0)]
    pub settle_frames: u64,
}

/// The session's settings from the options, and the view's labels.
fn session_config(args: &LiveArgs) -> Result<(SessionConfig, Labels)> {
    if args.label.is_some() && (args.record.is_none() || args.session.readings.calibration.is_none()) {
        bail!("--label needs --record DIR and --calibration FILE (a data set holds both reading kinds)");
    }
    if let Some(ds) = &args.append_to {
        if args.label.is_none() {
            bail!("--append-to needs --label OBJECT@X,Y (only a labelled recording is a placement)");
        }
        check_append_target(ds, args.session.board.rows, args.session.board.cols).context("--append-to")?;
    }
    let (mut config, labels) = args.session.config(&args.port)?;
    config.recording = match &args.record {
        None => None,
        Some(dir) => {
            let dataset = match &args.label {
                None => None,
                Some(text) => Some(DatasetConfig {
                    label: PlacementLabel::parse(text).map_err(anyhow::Error::msg).context("--label")?,
                    settle_frames: args.settle_frames,
                    note: format!("recorded live from {} by ncasense live", args.port),
                }),
            };
            let reading_scale = labels.readings.clone();
            Some(RecordingConfig { dir: dir.clone(), source: args.port.clone(), reading_scale, dataset })
        }
    };
    Ok((config, labels))
}

impl SessionArgs {
    /// The session's settings for the stream named `port` (without a recording), and the
    /// view's labels (the model's name, the readings' scale).
    pub fn config(&self, port: &str) -> Result<(SessionConfig, Labels)> {
        let (stream, scale) = self.readings.stream(port, &self.board)?;
        let (model, model_name) = load_model(self.model.as_deref(), self.seed)?;
        let config = SessionConfig {
            stream,
            model,
            steps_per_frame: self.steps_per_frame,
            seed: self.seed,
            flip_rows: self.board.flip_rows,
            recording: None,
        };
        Ok((config, Labels { model: model_name, readings: scale }))
    }
}

/// The model of `--model`, or an untrained one with the paper's initialisation from `seed`.
pub fn load_model(path: Option<&std::path::Path>, seed: u64) -> Result<(NcaModel, String)> {
    match path {
        Some(path) => {
            let loaded = ncasense::model::io::load(path, &ncasense::model::io::LoadOptions::default())?;
            if !loaded.info.defaulted.is_empty() {
                eprintln!(
                    "{}: the file does not state {}; using the paper's values",
                    path.display(),
                    loaded.info.defaulted.join(", ")
                );
            }
            Ok((loaded.model, path.display().to_string()))
        }
        None => {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            Ok((NcaModel::new(NcaConfig::paper_absolute(), &mut rng), "untrained (paper init)".into()))
        }
    }
}

/// The session's error in the command's terms: a sender of another size names the flags.
fn explain(e: anyhow::Error, board: &BoardOptions, port: &str) -> anyhow::Error {
    match e.downcast_ref::<SessionError>() {
        Some(SessionError::Stream(no_readings @ StreamError::NoReadings { .. })) => {
            anyhow::anyhow!("{port}: {no_readings}")
        }
        Some(SessionError::Stream(StreamError::WrongSize { found, expected, run, .. })) => anyhow::anyhow!(
            "the board sends frames of {found} channels, but --rows {} --cols {} expects {expected} (one per coil, \
             row-major): set --rows/--cols to the board's size ({run} frames in a row refused)",
            board.rows,
            board.cols
        ),
        Some(SessionError::StepsPerFrame(n)) => anyhow::anyhow!("--steps-per-frame {n}: accepted range is 0..=1000"),
        _ => e,
    }
}

/// Run `ncasense live`.
pub fn run(args: LiveArgs) -> Result<()> {
    let (config, labels) = session_config(&args)?;
    let mut session = LiveSession::open(config).map_err(|e| explain(e.into(), &args.session.board, &args.port))?;
    #[cfg(feature = "ros2")]
    let bridge = args.session.ros.attach(
        &mut session,
        args.record.as_deref(),
        &args.port,
        args.session.readings.codes_per_unit,
    )?;
    let result = if let Some(addr) = args.session.web.web {
        let source = crate::web::Source {
            name: args.port.clone(),
            model: labels.model.clone(),
            reading_scale: labels.readings.clone(),
            truth: None,
            replay: None,
        };
        crate::web::serve(
            &mut session,
            addr,
            &args.session.web,
            source,
            args.json,
            args.session.frames,
            args.settle_frames,
        )
    } else if args.json {
        run_json(&mut session, args.session.frames)
    } else {
        ncasense_tui::run_view(&mut session, &labels, &args.port, args.session.frames).map_err(Into::into)
    };
    #[cfg(feature = "ros2")]
    crate::ros::report(bridge);
    let recorded = session.stats().recording.map_or(0, |r| r.frames);
    drop(session);
    append(result.map_err(|e| explain(e, &args.session.board, &args.port)), recorded, &args)
}

/// With --append-to: the recording's placement added to the set, once it ended well.
fn append(result: Result<()>, recorded: u64, args: &LiveArgs) -> Result<()> {
    let (Some(ds), Some(rec)) = (&args.append_to, &args.record) else { return result };
    let not_appended = || format!("{}: the placement was not appended to {}", rec.display(), ds.display());
    match args.session.frames.filter(|&n| recorded < n) {
        Some(n) => Err(anyhow::anyhow!("the recording stopped after {recorded} of --frames {n}")),
        None => result,
    }
    .with_context(not_appended)?;
    eprintln!("{}", append_recording(rec, ds).with_context(not_appended)?);
    Ok(())
}

/// One JSON line per frame until the stream ends, `frames` or Ctrl-C/SIGTERM (a clean end:
/// the session's sinks close), then the counters on stderr.
pub fn run_json(session: &mut LiveSession, frames: Option<u64>) -> Result<()> {
    use ncasense::device::session::run::{catch_interrupts, json_lines, stats_line, RunError};
    let stop = catch_interrupts()?;
    let result = json_lines(session, &mut std::io::stdout().lock(), frames, &stop, &mut |n| eprintln!("{n}"));
    eprintln!("{}", stats_line(&session.stats().stream));
    result.map(|_| ()).map_err(|e| match e {
        RunError::Session(e) => e.into(),
        e => e.into(),
    })
}

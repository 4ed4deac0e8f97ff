//! `ncasense live`: read frames from a board (or the simulator), turn them into readings, run the
//! agents continuously and show them: a terminal view (`live_view.rs`) or one JSON line per
//! frame (`--json`), optionally recording every frame to disk.
//!
//! Board size: `--rows/--cols` (default 4 x 4, the paper's board). A frame must carry
//! `rows * cols` channels (coils row-major, docs/wire-protocol.md), at most 255 (the frame's
//! channel count is one byte); a frame with another count is counted as malformed and skipped,
//! and when [`WRONG_SIZE_FRAMES`] such frames arrive in a row the session stops with an error
//! naming both sizes (the sender is built for another board). A calibration must have the same
//! rows and columns.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{bail, Context, Result};
use clap::Args;
use ncasense::device::link::{spawn_reader, LinkEvent};
use ncasense::device::live::{AgentSwarm, CoilCurve, Processed, ReadingPipeline};
use ncasense::device::protocol::MAX_CHANNELS;
use ncasense::device::record::{DatasetRecorder, PlacementLabel, Recorder, RecordingInfo};
use ncasense::device::{DecoderStats, Frame, FrameDecoder};
use ncasense::model::{NcaConfig, NcaModel};
use rand::SeedableRng;

use crate::device::WireArg;

/// Frames in a row with another channel count than `rows * cols` after which `live` stops.
pub const WRONG_SIZE_FRAMES: u64 = 3;

/// Options of `ncasense live`.
#[derive(Args)]
pub struct LiveArgs {
    /// Serial port of the board (e.g. /dev/ttyACM0), the path `device simulate` printed, or a
    /// file holding a captured stream (replayed once).
    #[arg(long)]
    pub port: String,
    /// Baud rate (ignored by USB serial and pseudo-terminals).
    #[arg(long, default_value_t = 115_200)]
    pub baud: u32,
    /// Coil rows of the board (frames carry rows * cols channels, at most 255).
    #[arg(long, default_value_t = 4)]
    pub rows: usize,
    /// Coil columns of the board.
    #[arg(long, default_value_t = 4)]
    pub cols: usize,
    /// Trained model (safetensors); without it an untrained model with the paper's
    /// initialisation runs, which shows the pipeline but not a meaningful estimate.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Per-coil calibration file; readings are then grams. Without it readings are
    /// uncalibrated: (baseline - code) / --codes-per-unit.
    #[arg(long)]
    pub calibration: Option<PathBuf>,
    /// Codes per unit of an uncalibrated reading (the data sets use 256).
    #[arg(long, default_value_t = 256.0)]
    pub codes_per_unit: f64,
    /// Readings below this are set to 0 (the kit's thresholded data use 25 or 40 g).
    #[arg(long)]
    pub threshold: Option<f64>,
    /// NCA steps run per frame (state carries over between frames).
    #[arg(long, default_value_t = 2)]
    pub steps_per_frame: usize,
    /// Frames averaged for the baseline at the start (keep the board empty meanwhile).
    #[arg(long, default_value_t = 20)]
    pub baseline_frames: usize,
    /// Wire form.
    #[arg(long, value_enum, default_value_t = WireArg::Auto)]
    pub wire: WireArg,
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
    /// Frames after the baseline left out of the data set (time to put the object down).
    #[arg(long, default_value_t = 0)]
    pub settle_frames: u64,
    /// Stop after this many frames (default: run until stopped).
    #[arg(long)]
    pub frames: Option<u64>,
    /// Seed of the agents' asynchronous fire mask (and of the untrained model).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// One processed frame, as the views show it and `--json` prints it.
#[derive(Clone, Debug, serde::Serialize)]
pub struct FrameReport {
    /// Sender's sequence number.
    pub seq: u32,
    /// Sender's time stamp, us.
    pub timestamp_us: u32,
    /// `baseline` while the baseline is averaged, then `live`.
    pub phase: &'static str,
    /// 28-bit codes, row-major.
    pub codes: Vec<u32>,
    /// Error flags per channel (UR=8, OR=4, WD=2, AE=1).
    pub flags: Vec<u8>,
    /// What the agents were given (absent during the baseline).
    pub readings: Option<Vec<f32>>,
    /// Each agent's estimate (x, y) mm, row-major.
    pub estimates: Vec<[f32; 2]>,
    /// The mean of the agents' estimates, mm.
    pub mean: [f32; 2],
    /// Frames per second over the last two seconds.
    pub fps: f64,
    /// Frames lost according to the sequence numbers.
    pub dropped: u64,
    /// Decoder counters.
    pub stats: DecoderStats,
}

/// Everything between the bytes and the views.
pub struct LiveSession {
    pub(crate) decoder: FrameDecoder,
    pub(crate) pipeline: ReadingPipeline,
    pub(crate) swarm: AgentSwarm,
    rows: usize,
    cols: usize,
    steps_per_frame: usize,
    recorder: Option<Recorder>,
    dataset: Option<DatasetRecorder>,
    settle_frames: u64,
    live_frames: u64,
    baseline_recorded: bool,
    arrivals: VecDeque<Instant>,
    started: Instant,
    /// The latest link status line.
    pub status: String,
    /// A description of the model in use.
    pub model_name: String,
    /// How readings are made.
    pub scale_name: String,
}

impl LiveSession {
    /// Build the session from the options (loads the model and calibration, opens the
    /// recording).
    pub fn new(args: &LiveArgs) -> Result<Self> {
        if args.steps_per_frame > 1000 {
            bail!("--steps-per-frame {}: accepted range is 0..=1000", args.steps_per_frame);
        }
        if !(args.codes_per_unit.is_finite() && args.codes_per_unit > 0.0) {
            bail!("--codes-per-unit {}: must be a finite number > 0", args.codes_per_unit);
        }
        let (rows, cols) = (args.rows, args.cols);
        let channels = rows.saturating_mul(cols);
        if rows == 0 || cols == 0 || channels > MAX_CHANNELS {
            bail!(
                "--rows {rows} --cols {cols}: {channels} coils; accepted: rows, cols >= 1 and rows * cols <= \
                 {MAX_CHANNELS} (a frame's channel count is one byte, docs/wire-protocol.md)"
            );
        }
        let (model, model_name) = load_model(args)?;
        let (curve, scale_name) = load_curve(args)?;
        let swarm = AgentSwarm::new(model, rows, cols, args.seed)?;
        let pipeline = ReadingPipeline::new(channels, args.codes_per_unit, curve, args.baseline_frames, args.threshold);
        let dataset = match &args.label {
            None => None,
            Some(text) => {
                let label = PlacementLabel::parse(text).map_err(anyhow::Error::msg)?;
                let (Some(dir), true) = (&args.record, pipeline.is_calibrated()) else {
                    bail!("--label needs --record DIR and --calibration FILE (a data set holds both reading kinds)");
                };
                let object = match ncasense::board::objects::catalogue_object(&label.object) {
                    Some(o) => {
                        ncasense::dataset::ObjectInfo { name: o.name, mass_g: Some(o.mass_g), face: Some(o.face) }
                    }
                    None => ncasense::dataset::ObjectInfo { name: label.object.clone(), mass_g: None, face: None },
                };
                let note = format!("recorded live from {} by ncasense live", args.port);
                let unit = format!(
                    "LDC1614 codes relative to the baseline at the start (baseline - code), divided by {}",
                    args.codes_per_unit
                );
                Some(DatasetRecorder::create(
                    &dir.join("dataset"),
                    ncasense::board::BoardGeometry { rows, cols, ..ncasense::board::BoardGeometry::PAPER },
                    &label,
                    object,
                    note,
                    unit,
                )?)
            }
        };
        let recorder = match &args.record {
            None => None,
            Some(dir) => {
                let info = RecordingInfo {
                    version: 1,
                    source: args.port.clone(),
                    channels,
                    reading_scale: scale_name.clone(),
                    started_unix_s: SystemTime::now()
                        .duration_since(UNIX_EPOCH)
                        .map(|d| d.as_secs_f64())
                        .unwrap_or(0.0),
                    baseline: None,
                };
                Some(Recorder::create(dir, info)?)
            }
        };
        Ok(LiveSession {
            decoder: FrameDecoder::new(args.wire.mode()).expect_channels(channels),
            pipeline,
            swarm,
            rows,
            cols,
            steps_per_frame: args.steps_per_frame,
            recorder,
            dataset,
            settle_frames: args.settle_frames,
            live_frames: 0,
            baseline_recorded: false,
            arrivals: VecDeque::new(),
            started: Instant::now(),
            status: format!("opening {}", args.port),
            model_name,
            scale_name,
        })
    }

    /// The board's rows and columns.
    pub fn board(&self) -> (usize, usize) {
        (self.rows, self.cols)
    }

    /// Feed bytes from the link; returns a report per good frame. Fails when
    /// [`WRONG_SIZE_FRAMES`] frames in a row carry another channel count than the board has.
    pub fn on_bytes(&mut self, bytes: &[u8]) -> Result<Vec<FrameReport>> {
        self.decoder.push(bytes);
        let mut out = Vec::new();
        while let Some(frame) = self.decoder.next_frame() {
            out.push(self.on_frame(&frame)?);
        }
        if let Some((run, found)) = self.decoder.wrong_channel_count_run() {
            if run >= WRONG_SIZE_FRAMES {
                bail!(
                    "the board sends frames of {found} channels, but --rows {} --cols {} expects {} (one per coil, \
                     row-major): set --rows/--cols to the board's size ({run} frames in a row refused)",
                    self.rows,
                    self.cols,
                    self.rows * self.cols
                );
            }
        }
        Ok(out)
    }

    fn on_frame(&mut self, frame: &Frame) -> Result<FrameReport> {
        let now = Instant::now();
        self.arrivals.push_back(now);
        while self.arrivals.front().is_some_and(|t| now.duration_since(*t) > Duration::from_secs(2)) {
            self.arrivals.pop_front();
        }
        let fps = if self.arrivals.len() >= 2 {
            let span = now.duration_since(self.arrivals[0]).as_secs_f64();
            if span > 0.0 {
                (self.arrivals.len() - 1) as f64 / span
            } else {
                0.0
            }
        } else {
            0.0
        };
        let (phase, readings) = match self.pipeline.process(&frame.channels) {
            Processed::Baseline { .. } => ("baseline", None),
            Processed::Readings(r) => {
                self.swarm.set_readings(&r.agents);
                self.swarm.step(self.steps_per_frame);
                self.live_frames += 1;
                if let (Some(ds), Some(cal)) = (&mut self.dataset, &r.calibrated) {
                    if self.live_frames > self.settle_frames {
                        ds.write(frame, &r.uncalibrated, cal)?;
                    }
                }
                ("live", Some(r.agents))
            }
        };
        let mean = self.swarm.mean_estimate();
        if let Some(rec) = &mut self.recorder {
            if !self.baseline_recorded {
                if let Some(b) = self.pipeline.baseline() {
                    rec.set_baseline(b)?;
                    self.baseline_recorded = true;
                }
            }
            let host_ms = now.duration_since(self.started).as_millis() as u64;
            rec.write(frame, host_ms, readings.as_deref(), readings.as_ref().map(|_| mean))?;
        }
        let stats = self.decoder.stats();
        Ok(FrameReport {
            seq: frame.sequence,
            timestamp_us: frame.timestamp_us,
            phase,
            codes: frame.channels.iter().map(|r| r.code).collect(),
            flags: frame.channels.iter().map(|r| r.flags.bits()).collect(),
            readings,
            estimates: self.swarm.estimates(),
            mean,
            fps,
            dropped: stats.frames_missed,
            stats,
        })
    }

    /// Take a new baseline (the board must be empty) and restart the agents.
    pub fn rezero(&mut self) {
        self.pipeline.rezero();
        self.baseline_recorded = false;
        self.live_frames = 0;
        self.swarm.reset(&vec![0.0; self.rows * self.cols]);
    }

    /// Where frames are recorded, how many so far, and how many data-set samples.
    pub fn recording(&self) -> Option<(String, u64, Option<u32>)> {
        let samples = self.dataset.as_ref().map(|d| d.samples_written());
        self.recorder.as_ref().map(|r| (r.dir().display().to_string(), r.frames_written(), samples))
    }

    /// Restart the agents from their initial state.
    pub fn reset_agents(&mut self) {
        self.swarm.reset(&vec![0.0; self.rows * self.cols]);
    }
}

fn load_model(args: &LiveArgs) -> Result<(NcaModel, String)> {
    match &args.model {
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
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(args.seed);
            Ok((NcaModel::new(NcaConfig::paper_absolute(), &mut rng), "untrained (paper init)".into()))
        }
    }
}

fn load_curve(args: &LiveArgs) -> Result<(Option<Box<dyn CoilCurve + Send>>, String)> {
    match &args.calibration {
        Some(path) => {
            let cal = ncasense::board::Calibration::load(path)?;
            if cal.rows != args.rows || cal.cols != args.cols || cal.coils.len() != args.rows * args.cols {
                bail!(
                    "--calibration {}: {} x {} coils ({} curves), but the board is --rows {} --cols {}: calibrate a \
                     board of the same size (ncasense board calibrate --rows/--cols)",
                    path.display(),
                    cal.rows,
                    cal.cols,
                    cal.coils.len(),
                    args.rows,
                    args.cols
                );
            }
            Ok((Some(Box::new(cal)), format!("calibrated (g) by {}", path.display())))
        }
        None => Ok((None, format!("uncalibrated: (baseline - code) / {}", args.codes_per_unit))),
    }
}

/// What the main loop learns from the link, from the keyboard or a timer.
pub(crate) enum Input {
    Link(LinkEvent),
    Tick,
}

/// Start the reader thread; events come from the returned receiver.
pub(crate) fn start_link(args: &LiveArgs) -> (mpsc::Receiver<LinkEvent>, Arc<AtomicBool>) {
    let (tx, rx) = mpsc::channel();
    let stop = Arc::new(AtomicBool::new(false));
    spawn_reader(args.port.clone(), args.baud, tx, stop.clone());
    (rx, stop)
}

/// Wait up to `timeout` for the next link event.
pub(crate) fn next_input(rx: &mpsc::Receiver<LinkEvent>, timeout: Duration) -> Option<Input> {
    match rx.recv_timeout(timeout) {
        Ok(e) => Some(Input::Link(e)),
        Err(mpsc::RecvTimeoutError::Timeout) => Some(Input::Tick),
        Err(mpsc::RecvTimeoutError::Disconnected) => None,
    }
}

/// Run `ncasense live`.
pub fn run(args: LiveArgs) -> Result<()> {
    let mut session = LiveSession::new(&args)?;
    if args.json {
        run_json(&args, &mut session)
    } else {
        crate::live_view::run_view(&args, &mut session)
    }
}

fn run_json(args: &LiveArgs, session: &mut LiveSession) -> Result<()> {
    use std::io::Write;
    let (rx, stop) = start_link(args);
    let stdout = std::io::stdout();
    let mut done = 0u64;
    let result = (|| -> Result<()> {
        while let Some(input) = next_input(&rx, Duration::from_millis(200)) {
            match input {
                Input::Tick => {}
                Input::Link(LinkEvent::Data(bytes)) => {
                    for report in session.on_bytes(&bytes)? {
                        let mut out = stdout.lock();
                        serde_json::to_writer(&mut out, &report)?;
                        writeln!(out)?;
                        out.flush().context("writing to stdout")?;
                        done += 1;
                        if args.frames.is_some_and(|n| done >= n) {
                            return Ok(());
                        }
                    }
                }
                Input::Link(LinkEvent::Connected(p)) => {
                    eprintln!("connected to {p}");
                    session.decoder.reset_stream();
                }
                Input::Link(LinkEvent::Lost(why)) => eprintln!("{why}"),
                Input::Link(LinkEvent::EndOfFile) => return Ok(()),
            }
        }
        Ok(())
    })();
    stop.store(true, Ordering::Relaxed);
    let s = session.decoder.stats();
    eprintln!(
        "{} frames; dropped {}, CRC errors {}, malformed {}, resyncs {}, flagged readings {}",
        s.frames,
        s.frames_missed,
        s.crc_errors,
        s.malformed,
        s.resyncs,
        session.pipeline.flagged()
    );
    result
}

//! The live session: a board's frames turned into readings, the agents run continuously on
//! them (their state carried from frame to frame), and optionally every frame recorded.
//!
//! - [`stream`]: the one frame-stream reader, link -> decoder -> readings pipeline, with its
//!   counters; used alone by consumers that only want the readings (the swarm's port feed);
//! - [`readings`]: how a frame becomes readings (baseline, calibration, threshold, flags);
//! - [`agents`]: the board of agents on the batched engine;
//! - [`recording`]: the recorder hook (frames to disk, a labelled data set);
//! - [`run`]: a session run to its end as JSON lines, stopped cleanly by SIGINT or SIGTERM.
//!
//! [`LiveSession`] puts them together for the consumers that show or forward the agents'
//! estimates (`ncasense live`'s terminal view and JSON lines, a ROS 2 bridge, a dashboard):
//!
//! ```no_run
//! # use ncasense_device::session::{LiveSession, SessionConfig, StreamConfig, Update};
//! # fn demo(model: ncasense_model::NcaModel) -> Result<(), Box<dyn std::error::Error>> {
//! let mut session = LiveSession::open(SessionConfig::new(StreamConfig::new("/dev/ttyACM0", 4, 4), model))?;
//! loop {
//!     match session.next_update(std::time::Duration::from_millis(100))? {
//!         Some(Update::Frame(f)) => println!("mean estimate {:?}", f.mean),
//!         Some(Update::Ended) => break,
//!         _ => {}
//!     }
//! }
//! # Ok(()) }
//! ```

pub mod agents;
pub mod options;
pub mod readings;
pub mod recording;
pub mod run;
pub mod sink;
pub mod stream;
#[cfg(test)]
mod tests;

use std::collections::VecDeque;
use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};

use ncasense_model::NcaModel;

pub use agents::{AgentsError, BatchedAgents};
pub use options::{BoardOptions, PortOptions, PortOptionsError};
pub use readings::{CoilCurve, FrameReadings, Processed, ReadingPipeline};
pub use recording::{DatasetConfig, RecordingConfig, RecordingProgress};
pub use sink::{SinkError, UpdateSink};
pub use stream::{FrameStream, StreamConfig, StreamError, StreamEvent, StreamFrame, StreamStats, WRONG_SIZE_FRAMES};

use crate::decoder::DecoderStats;
use crate::link::LinkEvent;
use crate::protocol::FrameError;
use crate::record::RecordError;
use recording::SessionRecorder;

/// The most NCA steps a session runs per frame.
pub const MAX_STEPS_PER_FRAME: usize = 1000;

/// Everything a live session needs.
pub struct SessionConfig {
    /// Where the frames come from and how they become readings.
    pub stream: StreamConfig,
    /// The model the agents run (absolute variant, one sensor channel).
    pub model: NcaModel,
    /// NCA steps per frame, `0..=MAX_STEPS_PER_FRAME`.
    pub steps_per_frame: usize,
    /// Seed of the agents' asynchronous fire mask.
    pub seed: u64,
    /// Hand the agent at row r the reading of row rows-1-r (models trained with row 0 at +y).
    pub flip_rows: bool,
    /// Record the frames (and a labelled data set).
    pub recording: Option<RecordingConfig>,
}

impl SessionConfig {
    /// A session on `stream` running `model`: 2 steps per frame, seed 1, rows as they come,
    /// no recording.
    pub fn new(stream: StreamConfig, model: NcaModel) -> Self {
        SessionConfig { stream, model, steps_per_frame: 2, seed: 1, flip_rows: false, recording: None }
    }
}

/// Why a live session cannot start or go on.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// The stream's settings are out of range, or the sender sends another board size.
    #[error(transparent)]
    Stream(#[from] StreamError),
    /// The agents cannot run the model, or the model diverged.
    #[error(transparent)]
    Agents(#[from] AgentsError),
    /// The recording could not be written.
    #[error("recording: {0}")]
    Record(#[from] RecordError),
    /// `steps_per_frame` is out of range.
    #[error("steps per frame {0}: accepted range is 0..={MAX_STEPS_PER_FRAME}")]
    StepsPerFrame(usize),
    /// A consumer added with [`LiveSession::add_sink`] could not take a frame.
    #[error(transparent)]
    Sink(SinkError),
    /// A labelled data set holds both reading kinds, so it needs a calibration.
    #[error("a labelled recording (data set) needs calibrated readings: give the stream a coil curve")]
    DatasetNeedsCalibration,
}

/// Whether the session is still taking its baseline.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Phase {
    /// Averaging the baseline (the board must be empty).
    Baseline,
    /// Readings reach the agents.
    Live,
}

/// One processed frame, as views show it (and `ncasense live --json` prints it).
#[derive(Clone, Debug, serde::Serialize)]
pub struct FrameUpdate {
    /// Sender's sequence number.
    pub seq: u32,
    /// Sender's time stamp, us.
    pub timestamp_us: u32,
    /// Baseline or live.
    pub phase: Phase,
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
    /// RMS distance of the agents' estimates from `mean`, mm.
    pub spread: f32,
    /// The radius around `mean` (mm) that holds the true centre for 90 % of estimates, from
    /// `spread` by the model's calibration; `None` (JSON `null`) for an uncalibrated model.
    pub radius90: Option<f32>,
    /// Frames per second over the last two seconds.
    pub fps: f64,
    /// Frames lost according to the sequence numbers.
    pub dropped: u64,
    /// Decoder counters.
    pub stats: DecoderStats,
}

/// What [`LiveSession::next_update`] reports.
#[derive(Clone, Debug)]
pub enum Update {
    /// A frame went through the readings and the agents.
    Frame(Box<FrameUpdate>),
    /// The port is open (the text names it).
    Connected(String),
    /// The port could not be opened or was lost; the reader retries.
    Lost(String),
    /// The stream ended (a replayed file was read to its end).
    Ended,
}

/// Counters of a session.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct SessionStats {
    /// The stream's counters.
    pub stream: StreamStats,
    /// NCA steps run since the start.
    pub agent_steps: u64,
    /// The recording, when there is one.
    pub recording: Option<RecordingProgress>,
}

/// A live session; see the module docs.
pub struct LiveSession {
    stream: FrameStream,
    agents: BatchedAgents,
    steps_per_frame: usize,
    flip_rows: bool,
    recorder: Option<SessionRecorder>,
    sinks: Vec<Box<dyn UpdateSink>>,
    codes_per_unit: f64,
    arrivals: VecDeque<Instant>,
    started: Instant,
}

impl LiveSession {
    /// Check the settings, build the agents, open the recording and start reading the port.
    pub fn open(config: SessionConfig) -> Result<Self, SessionError> {
        Self::build(config, FrameStream::open)
    }

    /// A session over link events from elsewhere (a socket, a test); see
    /// [`FrameStream::from_events`].
    pub fn from_events(events: Receiver<LinkEvent>, config: SessionConfig) -> Result<Self, SessionError> {
        Self::build(config, |stream| FrameStream::from_events(events, stream))
    }

    fn build(
        config: SessionConfig,
        start: impl FnOnce(StreamConfig) -> Result<FrameStream, StreamError>,
    ) -> Result<Self, SessionError> {
        if config.steps_per_frame > MAX_STEPS_PER_FRAME {
            return Err(SessionError::StepsPerFrame(config.steps_per_frame));
        }
        config.stream.check()?;
        let (rows, cols) = (config.stream.rows, config.stream.cols);
        let wants_dataset = config.recording.as_ref().is_some_and(|r| r.dataset.is_some());
        if wants_dataset && config.stream.curve.is_none() {
            return Err(SessionError::DatasetNeedsCalibration);
        }
        let agents = BatchedAgents::new(config.model, rows, cols, config.seed)?;
        let codes_per_unit = config.stream.codes_per_unit;
        let recorder = match &config.recording {
            Some(r) => Some(SessionRecorder::create(r, rows, cols, codes_per_unit)?),
            None => None,
        };
        let stream = start(config.stream)?;
        Ok(LiveSession {
            stream,
            agents,
            steps_per_frame: config.steps_per_frame,
            flip_rows: config.flip_rows,
            recorder,
            sinks: Vec::new(),
            codes_per_unit,
            arrivals: VecDeque::new(),
            started: Instant::now(),
        })
    }

    /// The board's rows and columns.
    pub fn board(&self) -> (usize, usize) {
        self.stream.board()
    }

    /// Hand every processed frame to `sink` from now on (after the ones added before it); the
    /// sinks are dropped with the session.
    pub fn add_sink(&mut self, sink: Box<dyn UpdateSink>) {
        self.sinks.push(sink);
    }

    /// Whether the agents get calibrated readings (grams).
    pub fn is_calibrated(&self) -> bool {
        self.stream.is_calibrated()
    }

    /// The next update, waiting up to `timeout` for the link: `Ok(None)` when nothing came in
    /// time. Each good frame is one [`Update::Frame`]: its readings written into the agents,
    /// `steps_per_frame` steps run, the frame recorded. Fails when the sender sends another
    /// board size ([`StreamError::WrongSize`]), when the model diverges
    /// ([`AgentsError::Diverged`]; [`LiveSession::restart_agents`] starts them afresh), when
    /// the recording cannot be written, or when the stream ends before any frame's readings
    /// reached the agents ([`StreamError::NoReadings`]).
    pub fn next_update(&mut self, timeout: Duration) -> Result<Option<Update>, SessionError> {
        let event = match self.stream.next(timeout)? {
            None => return Ok(None),
            Some(e) => e,
        };
        Ok(Some(match event {
            StreamEvent::Frame(f) => {
                let update = self.on_frame(f)?;
                let stream = self.stream.stats();
                for sink in &mut self.sinks {
                    sink.frame(&update, &stream).map_err(SessionError::Sink)?;
                }
                Update::Frame(Box::new(update))
            }
            StreamEvent::Connected(name) => Update::Connected(name),
            StreamEvent::Lost(why) => Update::Lost(why),
            StreamEvent::Ended => {
                // A replayed file without a frame past the baseline estimated nothing.
                self.stream.readings_reached()?;
                Update::Ended
            }
        }))
    }

    fn frame_rate(&mut self, now: Instant) -> f64 {
        self.arrivals.push_back(now);
        while self.arrivals.front().is_some_and(|t| now.duration_since(*t) > Duration::from_secs(2)) {
            self.arrivals.pop_front();
        }
        let span = now.duration_since(self.arrivals[0]).as_secs_f64();
        if self.arrivals.len() >= 2 && span > 0.0 {
            (self.arrivals.len() - 1) as f64 / span
        } else {
            0.0
        }
    }

    fn on_frame(&mut self, streamed: StreamFrame) -> Result<FrameUpdate, SessionError> {
        let now = Instant::now();
        let fps = self.frame_rate(now);
        let StreamFrame { frame, processed } = streamed;
        let (phase, readings) = match processed {
            Processed::Baseline { .. } => (Phase::Baseline, None),
            Processed::Readings(r) => {
                let mut agents = r.agents;
                if self.flip_rows {
                    ncasense_model::readings::flip_rows(&mut agents, self.board().1);
                }
                self.agents.set_readings(&agents);
                self.agents.step(self.steps_per_frame)?;
                (Phase::Live, Some((agents, r.uncalibrated, r.calibrated)))
            }
        };
        let (mean, spread, radius90) = self.agents.estimate_with_spread()?;
        if let Some(rec) = &mut self.recorder {
            let host_ms = now.duration_since(self.started).as_millis() as u64;
            let (agents, unc, cal) = match &readings {
                Some((a, u, c)) => (Some(a.as_slice()), Some(u.as_slice()), c.as_deref()),
                None => (None, None, None),
            };
            rec.write(&frame, host_ms, self.stream.baseline(), agents, unc, cal, mean)?;
        }
        let stats = self.stream.decoder_stats();
        Ok(FrameUpdate {
            seq: frame.sequence,
            timestamp_us: frame.timestamp_us,
            phase,
            codes: frame.channels.iter().map(|r| r.code).collect(),
            flags: frame.channels.iter().map(|r| r.flags.bits()).collect(),
            readings: readings.map(|(a, _, _)| a),
            estimates: self.agents.estimates()?,
            mean,
            spread,
            radius90,
            fps,
            dropped: stats.frames_missed,
            stats,
        })
    }

    /// Take a new baseline with the next frames (the board must be empty) and restart the
    /// agents.
    pub fn rebaseline(&mut self) -> Result<(), SessionError> {
        self.stream.rebaseline();
        if let Some(rec) = &mut self.recorder {
            rec.rebaseline();
        }
        self.restart_agents()
    }

    /// Restart the agents from their initial state (after a divergence, or to start over).
    pub fn restart_agents(&mut self) -> Result<(), SessionError> {
        let (rows, cols) = self.board();
        self.agents.reset(&vec![0.0; rows * cols])?;
        Ok(())
    }

    /// Start recording every frame from the next one on (a dashboard's button), in place of
    /// any recording already open; a labelled one needs calibrated readings, as at
    /// [`LiveSession::open`].
    pub fn start_recording(&mut self, config: &RecordingConfig) -> Result<(), SessionError> {
        if config.dataset.is_some() && !self.is_calibrated() {
            return Err(SessionError::DatasetNeedsCalibration);
        }
        let (rows, cols) = self.board();
        self.recorder = Some(SessionRecorder::create(config, rows, cols, self.codes_per_unit)?);
        Ok(())
    }

    /// Close the recording, if one is open, and say how far it got (every frame is already
    /// flushed).
    pub fn stop_recording(&mut self) -> Option<RecordingProgress> {
        self.recorder.take().map(|r| r.progress())
    }

    /// The counters so far.
    pub fn stats(&self) -> SessionStats {
        SessionStats {
            stream: self.stream.stats(),
            agent_steps: self.agents.steps_done(),
            recording: self.recorder.as_ref().map(|r| r.progress()),
        }
    }

    /// The decoder's own counters.
    pub fn decoder_stats(&self) -> DecoderStats {
        self.stream.decoder_stats()
    }

    /// The most recent reason a block was rejected, for diagnostics.
    pub fn last_bad_block(&self) -> Option<&FrameError> {
        self.stream.last_bad_block()
    }

    /// On a board bigger than 4x4 (more than 16 coils), one estimate (mm) per connected
    /// contact region of `frame`'s readings (> 0 is contact; the regions of
    /// [`ncasense_engine::inference::regions`], as `infer` and `eval` find them): the mean of
    /// the region's agents. `None` on the paper's board and during the baseline.
    pub fn objects(&self, frame: &FrameUpdate) -> Option<Vec<[f32; 2]>> {
        let (rows, cols) = self.board();
        let readings = frame.readings.as_ref().filter(|_| rows * cols > 16)?;
        Some(ncasense_engine::inference::regions::object_estimates(
            self.agents.model(),
            readings,
            &frame.estimates,
            rows,
            cols,
        ))
    }

    /// The agents.
    pub fn agents(&self) -> &BatchedAgents {
        &self.agents
    }
}

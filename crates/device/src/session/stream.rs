//! The one reader of a board's frame stream: link events (bytes from a serial port, a
//! pseudo-terminal or a replayed capture) through the [`FrameDecoder`] and the
//! [`ReadingPipeline`] to processed frames, one at a time, with the counters of
//! [`StreamStats`].
//!
//! A frame must carry `rows * cols` channels (coils row-major, docs/wire-protocol.md); a frame
//! with another count is counted as malformed and as a wrong-size frame, and skipped. When
//! [`StreamConfig::wrong_size_limit`] such frames arrive in a row the stream fails with
//! [`StreamError::WrongSize`], naming both sizes (the sender is built for another board).
//!
//! A port that does not exist yet or vanishes is waited for ([`StreamEvent::Lost`] says so);
//! a path that can never be a port (a directory, `/dev/null`, no permission) fails the stream
//! with [`StreamError::Link`]. The link's queue and the decoder's buffers are bounded
//! (docs/limits.md, "Links and decoders"), so a sender that never forms a frame costs no memory.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use crate::decoder::{DecoderStats, FrameDecoder, WireMode};
use crate::link::{link_channel, spawn_reader, LinkError, LinkEvent};
use crate::protocol::{Frame, FrameError, MAX_CHANNELS};

use super::readings::{CoilCurve, Processed, ReadingPipeline};

/// Frames in a row with another channel count than `rows * cols` after which a stream fails by
/// default.
pub const WRONG_SIZE_FRAMES: u64 = 3;
/// The most frames a baseline may average (an hour at the board's 20 Hz).
pub const MAX_BASELINE_FRAMES: usize = 72_000;

/// Where the frames come from and how they become readings.
pub struct StreamConfig {
    /// Serial port, pseudo-terminal, or a file holding a captured stream (replayed once).
    pub path: String,
    /// Baud rate (ignored by USB serial and pseudo-terminals).
    pub baud: u32,
    /// Wire form of the stream.
    pub wire: WireMode,
    /// Coil rows of the board.
    pub rows: usize,
    /// Coil columns of the board.
    pub cols: usize,
    /// Codes per unit of an uncalibrated reading (the data sets use 256).
    pub codes_per_unit: f64,
    /// Per-coil curve to grams; without it readings are uncalibrated.
    pub curve: Option<Box<dyn CoilCurve + Send>>,
    /// Frames averaged for the baseline at the start (board empty meanwhile),
    /// `1..=MAX_BASELINE_FRAMES`.
    pub baseline_frames: usize,
    /// Agent readings below this (a finite number) are set to 0.
    pub threshold: Option<f64>,
    /// Wrong-size frames in a row after which the stream fails (`None`: only count them).
    pub wrong_size_limit: Option<u64>,
}

impl StreamConfig {
    /// A stream from `path` for a `rows x cols` board with the data sets' defaults: 115,200
    /// baud, wire form detected, 256 codes per unit, uncalibrated, a baseline of 20 frames, no
    /// threshold, failing after [`WRONG_SIZE_FRAMES`] wrong-size frames in a row.
    pub fn new(path: impl Into<String>, rows: usize, cols: usize) -> Self {
        StreamConfig {
            path: path.into(),
            baud: 115_200,
            wire: WireMode::Auto,
            rows,
            cols,
            codes_per_unit: 256.0,
            curve: None,
            baseline_frames: 20,
            threshold: None,
            wrong_size_limit: Some(WRONG_SIZE_FRAMES),
        }
    }

    /// Check the settings (the board size, baud rate, codes per unit, baseline frames,
    /// threshold, the curve's coils).
    pub fn check(&self) -> Result<(), StreamError> {
        let (rows, cols) = (self.rows, self.cols);
        let coils = rows.saturating_mul(cols);
        if rows == 0 || cols == 0 || coils > MAX_CHANNELS {
            return Err(StreamError::BoardSize { rows, cols });
        }
        if !(self.codes_per_unit.is_finite() && self.codes_per_unit > 0.0) {
            return Err(StreamError::CodesPerUnit(self.codes_per_unit));
        }
        if self.baud == 0 {
            return Err(StreamError::Baud);
        }
        if !(1..=MAX_BASELINE_FRAMES).contains(&self.baseline_frames) {
            return Err(StreamError::BaselineFrames(self.baseline_frames));
        }
        if let Some(t) = self.threshold.filter(|t| !t.is_finite()) {
            return Err(StreamError::Threshold(t));
        }
        if let Some(curve) = &self.curve {
            if curve.coils() != coils {
                return Err(StreamError::CalibrationSize { curves: curve.coils(), coils });
            }
        }
        Ok(())
    }
}

/// Why a stream cannot be opened or read on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StreamError {
    /// The board size is out of range.
    #[error(
        "board of {rows} x {cols} coils; accepted: rows, cols >= 1 and rows * cols <= {MAX_CHANNELS} (a frame's \
         channel count is one byte, docs/wire-protocol.md)"
    )]
    BoardSize {
        /// Rows asked for.
        rows: usize,
        /// Columns asked for.
        cols: usize,
    },
    /// `codes_per_unit` is not a finite number > 0.
    #[error("codes per unit {0}: accepted range is a finite number > 0")]
    CodesPerUnit(f64),
    /// A baud rate of 0.
    #[error("baud rate 0: accepted range is 1..=4294967295 (USB serial and pseudo-terminals ignore it)")]
    Baud,
    /// `baseline_frames` is out of range.
    #[error("baseline of {0} frames: accepted range is 1..={MAX_BASELINE_FRAMES}")]
    BaselineFrames(usize),
    /// The threshold is not a finite number.
    #[error("threshold {0}: accepted range is a finite number")]
    Threshold(f64),
    /// The path can never be read as a board's port (a directory, a device that is not a
    /// terminal, no permission).
    #[error(transparent)]
    Link(#[from] LinkError),
    /// The calibration covers another number of coils than the board has.
    #[error("the calibration has {curves} coil curves, but the board has {coils} coils")]
    CalibrationSize {
        /// Curves of the calibration.
        curves: usize,
        /// Coils of the board.
        coils: usize,
    },
    /// The stream ended (a replayed file was read to its end) before any frame's readings
    /// reached the agents: whatever they estimate is an empty board's, not the board's.
    #[error(
        "no frame's readings reached the agents ({frames} good frames of the {baseline} the baseline needs, {bytes} \
         bytes, {bad_blocks} bad blocks) before the stream ended: nothing was estimated from the board"
    )]
    NoReadings {
        /// Good frames decoded.
        frames: u64,
        /// Frames the baseline averages before readings flow.
        baseline: usize,
        /// Bytes received.
        bytes: u64,
        /// Damaged or malformed blocks (CRC errors and malformed blocks).
        bad_blocks: u64,
    },
    /// The sender sends frames for another board size.
    #[error(
        "the board sends frames of {found} channels, but a {rows} x {cols} board expects {expected} (one per coil, \
         row-major; {run} frames in a row refused)"
    )]
    WrongSize {
        /// Channels the frames carry.
        found: usize,
        /// Rows of this stream's board.
        rows: usize,
        /// Columns of this stream's board.
        cols: usize,
        /// Channels expected, `rows * cols`.
        expected: usize,
        /// Frames in a row refused.
        run: u64,
    },
}

/// Counters of a stream so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct StreamStats {
    /// Bytes received.
    pub bytes: u64,
    /// Good frames decoded.
    pub frames: u64,
    /// Frames lost according to the sequence numbers.
    pub dropped: u64,
    /// Binary frames whose CRC did not match.
    pub crc_errors: u64,
    /// Blocks or lines that were not frames (wrong-size frames included).
    pub malformed: u64,
    /// Times a good frame arrived after bad blocks.
    pub resyncs: u64,
    /// Times the sender restarted its sequence numbers.
    pub sequence_restarts: u64,
    /// Well-formed frames with another channel count than the board's coils (refused).
    pub wrong_size: u64,
    /// Channel readings with error flags (read as 0).
    pub flagged: u64,
    /// Frames that went into the baseline.
    pub baseline_frames: u64,
    /// Frames that produced readings.
    pub reading_frames: u64,
    /// Times the port was (re)connected.
    pub connects: u64,
}

/// One good frame and what the pipeline made of it.
#[derive(Clone, Debug, PartialEq)]
pub struct StreamFrame {
    /// The frame as decoded.
    pub frame: Frame,
    /// Baseline progress, or the readings.
    pub processed: Processed,
}

/// What a stream yields.
#[derive(Clone, Debug, PartialEq)]
pub enum StreamEvent {
    /// A good frame, processed.
    Frame(StreamFrame),
    /// The port is open (the text names it); the decoder starts a fresh stream.
    Connected(String),
    /// The port does not exist (yet), could not be opened or was lost; the reader waits and
    /// retries.
    Lost(String),
    /// A replayed file ended, or the reader stopped: no more frames will come.
    Ended,
}

/// The frame-stream reader; see the module docs.
pub struct FrameStream {
    events: Receiver<LinkEvent>,
    stop: Arc<AtomicBool>,
    reader: Option<JoinHandle<()>>,
    decoder: FrameDecoder,
    pipeline: ReadingPipeline,
    rows: usize,
    cols: usize,
    wrong_size_limit: Option<u64>,
    ready: VecDeque<Frame>,
    failure: Option<StreamError>,
    ended: bool,
    ended_reported: bool,
    wrong_run: u64,
    stats: StreamStats,
}

impl FrameStream {
    /// Check `config` and start reading its port on a reader thread (which waits for a port
    /// that does not exist yet or vanishes, until the stream is dropped).
    pub fn open(config: StreamConfig) -> Result<Self, StreamError> {
        config.check()?;
        let (tx, rx) = link_channel();
        let stop = Arc::new(AtomicBool::new(false));
        let reader = spawn_reader(config.path.clone(), config.baud, tx, stop.clone());
        let mut stream = Self::from_events(rx, config)?;
        stream.stop = stop;
        stream.reader = Some(reader);
        Ok(stream)
    }

    /// A stream over link events from elsewhere (a socket, a test); `config.path` and
    /// `config.baud` are not used. The stream ends when the sender is dropped.
    pub fn from_events(events: Receiver<LinkEvent>, config: StreamConfig) -> Result<Self, StreamError> {
        config.check()?;
        let coils = config.rows * config.cols;
        Ok(FrameStream {
            events,
            stop: Arc::new(AtomicBool::new(false)),
            reader: None,
            decoder: FrameDecoder::new(config.wire).expect_channels(coils),
            pipeline: ReadingPipeline::new(
                coils,
                config.codes_per_unit,
                config.curve,
                config.baseline_frames,
                config.threshold,
            ),
            rows: config.rows,
            cols: config.cols,
            wrong_size_limit: config.wrong_size_limit,
            ready: VecDeque::new(),
            failure: None,
            ended: false,
            ended_reported: false,
            wrong_run: 0,
            stats: StreamStats::default(),
        })
    }

    /// The board's rows and columns.
    pub fn board(&self) -> (usize, usize) {
        (self.rows, self.cols)
    }

    /// Whether the agents get calibrated readings.
    pub fn is_calibrated(&self) -> bool {
        self.pipeline.is_calibrated()
    }

    /// The baseline in use, once taken.
    pub fn baseline(&self) -> Option<&[f64]> {
        self.pipeline.baseline()
    }

    /// Start a new baseline with the next frames (the board must be empty meanwhile).
    pub fn rebaseline(&mut self) {
        self.pipeline.rezero();
    }

    /// The counters so far.
    pub fn stats(&self) -> StreamStats {
        let d = self.decoder.stats();
        StreamStats {
            bytes: d.bytes,
            frames: d.frames,
            dropped: d.frames_missed,
            crc_errors: d.crc_errors,
            malformed: d.malformed,
            resyncs: d.resyncs,
            sequence_restarts: d.sequence_restarts,
            flagged: self.pipeline.flagged(),
            ..self.stats
        }
    }

    /// The decoder's own counters (the form `ncasense live --json` prints).
    pub fn decoder_stats(&self) -> DecoderStats {
        self.decoder.stats()
    }

    /// The most recent reason a block was rejected, for diagnostics.
    pub fn last_bad_block(&self) -> Option<&FrameError> {
        self.decoder.last_error()
    }

    /// Whether any frame's readings reached the agents (past the baseline): `Err`
    /// ([`StreamError::NoReadings`], with the counters) when none did. Called when the stream
    /// ends, it tells a result from the estimate of an empty board.
    pub fn readings_reached(&self) -> Result<(), StreamError> {
        let s = self.stats();
        if s.reading_frames > 0 {
            return Ok(());
        }
        Err(StreamError::NoReadings {
            frames: s.frames,
            baseline: self.pipeline.baseline_needed(),
            bytes: s.bytes,
            bad_blocks: s.crc_errors + s.malformed,
        })
    }

    /// Whether the link has ended (a replayed file was read to its end).
    pub fn is_ended(&self) -> bool {
        self.ended && self.ready.is_empty()
    }

    /// The next event, waiting up to `timeout` for the link: `Ok(None)` when nothing came in
    /// time (or, after [`StreamEvent::Ended`] was returned, after waiting `timeout`). Frames
    /// already decoded are returned before the link is read again; a run of wrong-size frames
    /// fails after the frames before it were returned.
    pub fn next(&mut self, timeout: Duration) -> Result<Option<StreamEvent>, StreamError> {
        loop {
            if let Some(frame) = self.ready.pop_front() {
                return Ok(Some(StreamEvent::Frame(self.process(frame))));
            }
            if let Some(e) = &self.failure {
                return Err(e.clone());
            }
            if self.ended {
                if self.ended_reported {
                    std::thread::sleep(timeout);
                    return Ok(None);
                }
                self.ended_reported = true;
                return Ok(Some(StreamEvent::Ended));
            }
            let event = match self.events.recv_timeout(timeout) {
                Ok(e) => e,
                Err(mpsc::RecvTimeoutError::Timeout) => return Ok(None),
                Err(mpsc::RecvTimeoutError::Disconnected) => LinkEvent::EndOfFile,
            };
            match event {
                LinkEvent::Data(bytes) => self.push(&bytes),
                LinkEvent::Connected(name) => {
                    self.stats.connects += 1;
                    self.decoder.reset_stream();
                    return Ok(Some(StreamEvent::Connected(name)));
                }
                LinkEvent::Lost(why) => return Ok(Some(StreamEvent::Lost(why))),
                LinkEvent::Failed(e) => self.failure = Some(StreamError::Link(e)),
                LinkEvent::EndOfFile => self.ended = true,
            }
        }
    }

    /// Decode `bytes`, counting wrong-size frames exactly: the bytes go in pieces that end at a
    /// delimiter, so each piece completes at most one block.
    fn push(&mut self, bytes: &[u8]) {
        for piece in bytes.split_inclusive(|&b| b == 0 || b == b'\n') {
            self.decoder.push(piece);
            while let Some(frame) = self.decoder.next_frame() {
                self.ready.push_back(frame);
            }
            let run = self.decoder.wrong_channel_count_run();
            let now = run.map_or(0, |(n, _)| n);
            if now > self.wrong_run {
                self.stats.wrong_size += 1;
            }
            self.wrong_run = now;
            if let (Some(limit), Some((run, found))) = (self.wrong_size_limit, run) {
                if run >= limit && self.failure.is_none() {
                    let (rows, cols) = (self.rows, self.cols);
                    self.failure = Some(StreamError::WrongSize { found, rows, cols, expected: rows * cols, run });
                }
            }
        }
    }

    fn process(&mut self, frame: Frame) -> StreamFrame {
        let processed = self.pipeline.process(&frame.channels);
        match processed {
            Processed::Baseline { .. } => self.stats.baseline_frames += 1,
            Processed::Readings(_) => self.stats.reading_frames += 1,
        }
        StreamFrame { frame, processed }
    }
}

impl Drop for FrameStream {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(reader) = self.reader.take() {
            let _ = reader.join();
        }
    }
}

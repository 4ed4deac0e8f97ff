//! A live board as the agents' sensor: frames read from a serial port (the board's
//! micro-controller, `ncasense device simulate`'s pseudo-terminal, or a captured stream replayed
//! from a file) by the frame-stream reader of [`ncasense_device::session::stream`], the same one
//! `ncasense live` reads (baseline, optional per-coil calibration, threshold, flagged channels
//! read 0).
//!
//! [`PortFeed`] runs that reader on one thread. Each good frame replaces the [`LatestFrame`]
//! every node reads its own cell from, so a node always sees the newest reading of its coil,
//! however fast it ticks. Until the baseline has been averaged every cell reads 0 (an empty
//! board). Frames with another channel count than the board's cells are refused and counted,
//! never applied.
//!
//! The port must exist when the feed opens ([`PortError::Link`] otherwise: a run cannot wait
//! for a board that is not there), and a path that can never be a port (a directory,
//! `/dev/null`) is refused at once. [`PortFeed::finish`] tells a run whether its readings came
//! from the board at all: a run in which no frame's readings reached the agents, or whose port
//! failed, is an error, never a result.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use ncasense_device::link::{probe_port, LinkError, PortPath};
use ncasense_device::session::{FrameStream, Processed, StreamConfig, StreamError, StreamEvent, StreamStats};

use crate::message::CellId;
use crate::node::BoardSpec;
use crate::sensor::{FeedError, Frame, LatestFrame, SensorFeed};

/// How a port's frames become readings.
pub struct PortSettings {
    /// The port and its readings; its rows and columns must be the board's.
    pub stream: StreamConfig,
    /// Hand the agent at row r the reading of row rows-1-r (models trained with row 0 at +y).
    pub flip_rows: bool,
    /// The true centre, when the user knows it (for the error over time).
    pub truth: Option<[f32; 2]>,
}

/// Why a port feed cannot be set up.
#[derive(Debug, thiserror::Error)]
pub enum PortError {
    /// The model reads more than one number per cell; the board gives one per coil.
    #[error("the board gives one reading per coil, but the model has {0} sensor channels")]
    SensorChannels(usize),
    /// The stream is set up for another board size than the agents'.
    #[error(
        "the port's stream is set up for {stream_rows} x {stream_cols} coils, but the board has {rows} x {cols} cells"
    )]
    BoardMismatch {
        /// Rows of the stream.
        stream_rows: usize,
        /// Columns of the stream.
        stream_cols: usize,
        /// Rows of the board.
        rows: u16,
        /// Columns of the board.
        cols: u16,
    },
    /// The port does not exist, or can never be one (a directory, a device that is not a
    /// terminal, no permission).
    #[error(transparent)]
    Link(LinkError),
    /// The stream's settings are out of range, or the stream failed while the run went on.
    #[error(transparent)]
    Stream(#[from] StreamError),
    /// No frame's readings reached the agents: their estimates are those of an empty board.
    #[error(
        "{path}: no frame's readings reached the agents ({frames} good frames of the {baseline} the baseline needs, \
         {bytes} bytes, {bad_blocks} bad blocks); the estimates are those of an empty board, not of the board's \
         readings"
    )]
    NoReadings {
        /// The port.
        path: String,
        /// Good frames decoded.
        frames: u64,
        /// Frames the baseline averages before readings flow.
        baseline: usize,
        /// Bytes received.
        bytes: u64,
        /// Damaged or malformed blocks.
        bad_blocks: u64,
    },
    /// The empty first frame was refused.
    #[error(transparent)]
    Feed(#[from] FeedError),
    /// The reader thread could not be started.
    #[error("cannot start the port reader thread: {0}")]
    Thread(String),
}

/// Counters of a port feed, readable while it runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PortStatus {
    /// The frame stream's counters.
    pub stream: StreamStats,
    /// Frames whose readings reached the agents.
    pub applied: u64,
    /// Whether the reader has stopped (a replayed file ended).
    pub finished: bool,
}

impl PortStatus {
    /// Damaged or malformed blocks (CRC errors, bad lengths, another channel count).
    pub fn bad_blocks(&self) -> u64 {
        self.stream.crc_errors + self.stream.malformed
    }
}

#[derive(Default)]
struct Shared {
    stream: Mutex<StreamStats>,
    applied: AtomicU64,
    finished: AtomicBool,
    failure: Mutex<Option<StreamError>>,
}

/// The latest frame of a serial port as a [`SensorFeed`]; see the module docs.
pub struct PortFeed {
    path: String,
    baseline_frames: usize,
    latest: LatestFrame,
    shared: Arc<Shared>,
    stop: Arc<AtomicBool>,
    worker: Option<JoinHandle<()>>,
}

impl PortFeed {
    /// Start reading `settings.stream.path` for the cells of `board`; the path must exist and
    /// be a terminal, a serial port or a capture file.
    pub fn open(board: &BoardSpec, mut settings: PortSettings) -> Result<Self, PortError> {
        if board.layout.sensor != 1 {
            return Err(PortError::SensorChannels(board.layout.sensor));
        }
        let s = &settings.stream;
        if (s.rows, s.cols) != (board.rows as usize, board.cols as usize) {
            return Err(PortError::BoardMismatch {
                stream_rows: s.rows,
                stream_cols: s.cols,
                rows: board.rows,
                cols: board.cols,
            });
        }
        settings.stream.check()?;
        let path = settings.stream.path.clone();
        match probe_port(&path) {
            Ok(PortPath::Missing) => return Err(PortError::Link(LinkError::Missing { path })),
            Err(e) => return Err(PortError::Link(e)),
            Ok(PortPath::Device | PortPath::File) => {}
        }
        let baseline_frames = settings.stream.baseline_frames;
        // A sender of another size is counted, never applied, and does not end the run.
        settings.stream.wrong_size_limit = None;
        let empty = Frame { readings: vec![0.0; board.cells()], truth: settings.truth };
        let latest = LatestFrame::new(board.rows, board.cols, 1, empty)?;
        let stream = FrameStream::open(settings.stream)?;
        let shared = Arc::new(Shared::default());
        let stop = Arc::new(AtomicBool::new(false));
        let worker = {
            let (latest, shared, stop) = (latest.clone(), shared.clone(), stop.clone());
            let (cols, flip_rows, truth) = (board.cols as usize, settings.flip_rows, settings.truth);
            std::thread::Builder::new()
                .name("port-feed".into())
                .spawn(move || pump(stream, cols, flip_rows, truth, &latest, &shared, &stop))
                .map_err(|e| PortError::Thread(e.to_string()))?
        };
        Ok(PortFeed { path, baseline_frames, latest, shared, stop, worker: Some(worker) })
    }

    /// Why the stream stopped early, if it failed (the port turned out not to be one).
    pub fn failure(&self) -> Option<StreamError> {
        self.shared.failure.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }

    /// The counters at the end of a run, or why the run's estimates do not come from the
    /// board: the stream failed ([`PortError::Stream`]), or no frame's readings reached the
    /// agents ([`PortError::NoReadings`]).
    pub fn finish(&self) -> Result<PortStatus, PortError> {
        let status = self.status();
        if let Some(e) = self.failure() {
            return Err(PortError::Stream(e));
        }
        if status.applied == 0 {
            return Err(PortError::NoReadings {
                path: self.path.clone(),
                frames: status.stream.frames,
                baseline: self.baseline_frames,
                bytes: status.stream.bytes,
                bad_blocks: status.bad_blocks(),
            });
        }
        Ok(status)
    }

    /// The counters so far.
    pub fn status(&self) -> PortStatus {
        PortStatus {
            stream: *self.shared.stream.lock().unwrap_or_else(|e| e.into_inner()),
            applied: self.shared.applied.load(Ordering::Relaxed),
            finished: self.shared.finished.load(Ordering::Relaxed),
        }
    }
}

impl Drop for PortFeed {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}

impl SensorFeed for PortFeed {
    fn reading(&self, cell: CellId, at: Duration, out: &mut [f32]) {
        self.latest.reading(cell, at, out);
    }

    fn truth(&self, at: Duration) -> Option<[f32; 2]> {
        self.latest.truth(at)
    }
}

/// The worker: the stream's frames into the latest frame, until told to stop or the link ends.
fn pump(
    mut stream: FrameStream,
    cols: usize,
    flip_rows: bool,
    truth: Option<[f32; 2]>,
    latest: &LatestFrame,
    shared: &Shared,
    stop: &AtomicBool,
) {
    while !stop.load(Ordering::Relaxed) {
        let event = stream.next(Duration::from_millis(100));
        if let Ok(Some(StreamEvent::Frame(f))) = &event {
            if let Processed::Readings(r) = &f.processed {
                let mut readings = r.agents.clone();
                if flip_rows {
                    ncasense_model::readings::flip_rows(&mut readings, cols);
                }
                if latest.set(Frame { readings, truth }) {
                    shared.applied.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
        *shared.stream.lock().unwrap_or_else(|e| e.into_inner()) = stream.stats();
        // Without a wrong-size limit the stream fails only when its path is no port; it ends
        // with the link.
        match event {
            Ok(Some(StreamEvent::Ended)) => break,
            Err(e) => {
                *shared.failure.lock().unwrap_or_else(|e| e.into_inner()) = Some(e);
                break;
            }
            _ => {}
        }
    }
    stop.store(true, Ordering::Relaxed);
    drop(stream);
    shared.finished.store(true, Ordering::Relaxed);
}

#[cfg(test)]
mod tests {
    use super::*;
    use ldc1614::{ChannelReading, ErrorFlags};
    use ncasense_device::session::CoilCurve;
    use ncasense_device::{encode_frame, Frame as WireFrame};
    use ncasense_model::NcaConfig;

    /// A 2x2 board of the paper's absolute model.
    fn board() -> BoardSpec {
        BoardSpec::for_config(&NcaConfig::paper_absolute(), 2, 2)
    }

    fn capture(codes: &[[u32; 4]]) -> std::path::PathBuf {
        let mut bytes = Vec::new();
        for (k, c) in codes.iter().enumerate() {
            let channels = c.iter().map(|&code| ChannelReading { code, flags: ErrorFlags::NONE }).collect();
            let f = WireFrame { sequence: k as u32, timestamp_us: k as u32 * 1000, channels };
            encode_frame(&f, &mut bytes).unwrap();
        }
        let path = std::env::temp_dir().join(format!("ncasense-port-feed-{}-{}.bin", std::process::id(), codes.len()));
        std::fs::write(&path, bytes).unwrap();
        path
    }

    fn settings(path: &std::path::Path, flip_rows: bool) -> PortSettings {
        let mut stream = StreamConfig::new(path.display().to_string(), 2, 2);
        stream.baseline_frames = 2;
        PortSettings { stream, flip_rows, truth: Some([1.0, 2.0]) }
    }

    fn wait(feed: &PortFeed) -> PortStatus {
        let deadline = std::time::Instant::now() + Duration::from_secs(10);
        while !feed.status().finished {
            assert!(std::time::Instant::now() < deadline, "the replay did not end: {:?}", feed.status());
            std::thread::sleep(Duration::from_millis(10));
        }
        feed.status()
    }

    #[test]
    fn a_replayed_stream_becomes_baseline_relative_readings() {
        let base = 1_000_000;
        // Two baseline frames, then coil 1 (row 0, col 1) pressed by 512 codes, coil 2 by 256.
        let path = capture(&[[base; 4], [base; 4], [base, base - 512, base - 256, base]]);
        for flip in [false, true] {
            let feed = PortFeed::open(&board(), settings(&path, flip)).unwrap();
            let s = wait(&feed);
            let counts = (s.stream.frames, s.stream.baseline_frames, s.applied, s.bad_blocks());
            assert_eq!(counts, (3, 2, 1, 0), "{s:?}");
            assert_eq!(feed.finish().unwrap().applied, 1);
            let read = |r, c| {
                let mut out = [f32::NAN];
                feed.reading(CellId::new(r, c), Duration::ZERO, &mut out);
                out[0]
            };
            let got = [read(0, 0), read(0, 1), read(1, 0), read(1, 1)];
            let want = if flip { [1.0, 0.0, 0.0, 2.0] } else { [0.0, 2.0, 1.0, 0.0] };
            assert_eq!(got, want, "flip_rows {flip}");
            assert_eq!(feed.truth(Duration::ZERO), Some([1.0, 2.0]));
        }
        let _ = std::fs::remove_file(path);
    }

    #[test]
    fn frames_of_another_size_are_refused_and_counted() {
        // A 2x2 board fed 3-channel frames: every frame is malformed, readings stay 0.
        let mut bytes = Vec::new();
        for k in 0..3u32 {
            let channels = (0..3).map(|_| ChannelReading { code: 5, flags: ErrorFlags::NONE }).collect();
            encode_frame(&WireFrame { sequence: k, timestamp_us: k, channels }, &mut bytes).unwrap();
        }
        let path = std::env::temp_dir().join(format!("ncasense-port-feed-size-{}.bin", std::process::id()));
        std::fs::write(&path, bytes).unwrap();
        let feed = PortFeed::open(&board(), settings(&path, false)).unwrap();
        let s = wait(&feed);
        assert_eq!((s.stream.frames, s.applied, s.bad_blocks(), s.stream.wrong_size), (0, 0, 3, 3), "{s:?}");
        let mut out = [f32::NAN];
        feed.reading(CellId::new(1, 1), Duration::ZERO, &mut out);
        assert_eq!(out, [0.0]);
        // A run on such a stream has no readings from the board: an error, not a result.
        match feed.finish() {
            Err(e @ PortError::NoReadings { frames: 0, baseline: 2, bad_blocks: 3, .. }) => {
                assert!(e.to_string().contains("no frame's readings reached the agents"), "{e}")
            }
            other => panic!("{other:?}"),
        }
        let _ = std::fs::remove_file(path);
    }

    #[test]
    fn bad_settings_are_refused() {
        let path = std::path::Path::new("/nonexistent/port");
        let mut s = settings(path, false);
        s.stream.codes_per_unit = 0.0;
        assert!(matches!(PortFeed::open(&board(), s), Err(PortError::Stream(StreamError::CodesPerUnit(_)))));
        let mut s = settings(path, false);
        s.stream.cols = 3;
        assert!(matches!(PortFeed::open(&board(), s), Err(PortError::BoardMismatch { stream_cols: 3, .. })));
        struct NineCoils;
        impl CoilCurve for NineCoils {
            fn grams(&self, _: usize, delta: f64) -> f64 {
                delta
            }
            fn coils(&self) -> usize {
                9
            }
        }
        let mut s = settings(path, false);
        s.stream.curve = Some(Box::new(NineCoils));
        let e = PortFeed::open(&board(), s).err();
        assert!(matches!(e, Some(PortError::Stream(StreamError::CalibrationSize { curves: 9, coils: 4 }))), "{e:?}");
    }

    #[test]
    fn a_port_that_is_missing_or_no_port_is_refused_at_once() {
        let missing = std::path::Path::new("/nonexistent/port");
        match PortFeed::open(&board(), settings(missing, false)) {
            Err(e @ PortError::Link(LinkError::Missing { .. })) => {
                assert!(e.to_string().starts_with("/nonexistent/port does not exist"), "{e}")
            }
            other => panic!("{:?}", other.err()),
        }
        let e = PortFeed::open(&board(), settings(std::path::Path::new("/dev/null"), false)).err();
        assert!(matches!(e, Some(PortError::Link(LinkError::NotAPort { .. }))), "{e:?}");
        let e = PortFeed::open(&board(), settings(&std::env::temp_dir(), false)).err();
        assert!(matches!(e, Some(PortError::Link(LinkError::NotAPort { what: "a directory", .. }))), "{e:?}");
    }
}

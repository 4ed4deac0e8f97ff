//! A live board as the agents' sensor: frames read from a serial port (the board's
//! micro-controller, `ncasense device simulate`'s pseudo-terminal, or a captured stream replayed
//! from a file), decoded with the wire protocol of [`ncasense_device`] and turned into readings
//! the way `ncasense live` does (baseline, optional per-coil calibration, threshold, flagged
//! channels read 0).
//!
//! [`PortFeed`] owns one reader thread. Each good frame replaces the [`LatestFrame`] every node
//! reads its own cell from, so a node always sees the newest reading of its coil, however fast
//! it ticks. Until the baseline has been averaged every cell reads 0 (an empty board). Frames
//! with another channel count than the board's cells are refused and counted, never applied.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use ncasense_device::link::{spawn_reader, LinkEvent};
use ncasense_device::live::{CoilCurve, Processed, ReadingPipeline};
use ncasense_device::{FrameDecoder, WireMode};

use crate::message::CellId;
use crate::node::BoardSpec;
use crate::sensor::{FeedError, Frame, LatestFrame, SensorFeed};

/// How a port's frames become readings.
pub struct PortSettings {
    /// Serial port path, pseudo-terminal, or a file holding a captured stream.
    pub path: String,
    /// Baud rate (ignored by USB serial and pseudo-terminals).
    pub baud: u32,
    /// Wire form of the stream.
    pub wire: WireMode,
    /// Codes per unit of an uncalibrated reading (the data sets use 256).
    pub codes_per_unit: f64,
    /// Per-coil curve to grams; without it readings are uncalibrated.
    pub curve: Option<Box<dyn CoilCurve + Send>>,
    /// Frames averaged for the baseline at the start (board empty meanwhile).
    pub baseline_frames: usize,
    /// Readings below this are set to 0.
    pub threshold: Option<f64>,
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
    /// The calibration covers another number of coils than the board has cells.
    #[error("the calibration covers {coils} coils, but the board has {cells} cells")]
    CalibrationSize {
        /// Coils of the calibration.
        coils: usize,
        /// Cells of the board.
        cells: usize,
    },
    /// `codes_per_unit` is not a finite number > 0.
    #[error("codes per unit {0}: accepted range is a finite number > 0")]
    CodesPerUnit(f64),
    /// The empty first frame was refused.
    #[error(transparent)]
    Feed(#[from] FeedError),
}

/// Counters of a port feed, readable while it runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PortStatus {
    /// Good frames decoded.
    pub frames: u64,
    /// Frames that went into the baseline.
    pub baseline_frames: u64,
    /// Frames whose readings reached the agents.
    pub applied: u64,
    /// Damaged or malformed blocks (CRC errors, bad lengths, another channel count).
    pub bad_blocks: u64,
    /// Readings of flagged channels (set to 0).
    pub flagged: u64,
    /// Times the port was (re)connected.
    pub connects: u64,
    /// Whether the reader has stopped (a replayed file ended).
    pub finished: bool,
}

#[derive(Default)]
struct Counters {
    frames: AtomicU64,
    baseline: AtomicU64,
    applied: AtomicU64,
    bad: AtomicU64,
    flagged: AtomicU64,
    connects: AtomicU64,
    finished: AtomicBool,
}

/// The latest frame of a serial port as a [`SensorFeed`]; see the module docs.
pub struct PortFeed {
    latest: LatestFrame,
    counters: Arc<Counters>,
    stop: Arc<AtomicBool>,
    worker: Option<JoinHandle<()>>,
}

impl PortFeed {
    /// Start reading `settings.path` for the cells of `board`.
    pub fn open(board: &BoardSpec, settings: PortSettings) -> Result<Self, PortError> {
        if board.layout.sensor != 1 {
            return Err(PortError::SensorChannels(board.layout.sensor));
        }
        let cells = board.cells();
        if let Some(curve) = &settings.curve {
            if curve.coils() != cells {
                return Err(PortError::CalibrationSize { coils: curve.coils(), cells });
            }
        }
        if !(settings.codes_per_unit.is_finite() && settings.codes_per_unit > 0.0) {
            return Err(PortError::CodesPerUnit(settings.codes_per_unit));
        }
        let empty = Frame { readings: vec![0.0; cells], truth: settings.truth };
        let latest = LatestFrame::new(board.rows, board.cols, 1, empty)?;
        let counters = Arc::new(Counters::default());
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = mpsc::channel();
        let reader = spawn_reader(settings.path.clone(), settings.baud, tx, stop.clone());
        let worker = {
            let (latest, counters, stop) = (latest.clone(), counters.clone(), stop.clone());
            let (rows, cols) = (board.rows as usize, board.cols as usize);
            std::thread::Builder::new()
                .name("port-feed".into())
                .spawn(move || pump(rx, reader, settings, rows, cols, &latest, &counters, &stop))
                .expect("spawning the port reader thread")
        };
        Ok(PortFeed { latest, counters, stop, worker: Some(worker) })
    }

    /// The counters so far.
    pub fn status(&self) -> PortStatus {
        let c = &self.counters;
        PortStatus {
            frames: c.frames.load(Ordering::Relaxed),
            baseline_frames: c.baseline.load(Ordering::Relaxed),
            applied: c.applied.load(Ordering::Relaxed),
            bad_blocks: c.bad.load(Ordering::Relaxed),
            flagged: c.flagged.load(Ordering::Relaxed),
            connects: c.connects.load(Ordering::Relaxed),
            finished: c.finished.load(Ordering::Relaxed),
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

/// The worker: link events in, readings out, until told to stop or the link ends.
#[allow(clippy::too_many_arguments)]
fn pump(
    rx: mpsc::Receiver<LinkEvent>,
    reader: JoinHandle<()>,
    settings: PortSettings,
    rows: usize,
    cols: usize,
    latest: &LatestFrame,
    counters: &Counters,
    stop: &AtomicBool,
) {
    let cells = rows * cols;
    let mut decoder = FrameDecoder::new(settings.wire).expect_channels(cells);
    let mut pipeline = ReadingPipeline::new(
        cells,
        settings.codes_per_unit,
        settings.curve,
        settings.baseline_frames,
        settings.threshold,
    );
    while !stop.load(Ordering::Relaxed) {
        let event = match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(e) => e,
            Err(mpsc::RecvTimeoutError::Timeout) => continue,
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        };
        match event {
            LinkEvent::Connected(_) => {
                counters.connects.fetch_add(1, Ordering::Relaxed);
                decoder.reset_stream();
            }
            LinkEvent::Lost(_) => {}
            LinkEvent::EndOfFile => break,
            LinkEvent::Data(bytes) => {
                decoder.push(&bytes);
                while let Some(frame) = decoder.next_frame() {
                    counters.frames.fetch_add(1, Ordering::Relaxed);
                    match pipeline.process(&frame.channels) {
                        Processed::Baseline { .. } => {
                            counters.baseline.fetch_add(1, Ordering::Relaxed);
                        }
                        Processed::Readings(r) => {
                            let mut readings = r.agents;
                            if settings.flip_rows {
                                ncasense_model::readings::flip_rows(&mut readings, cols);
                            }
                            if latest.set(Frame { readings, truth: settings.truth }) {
                                counters.applied.fetch_add(1, Ordering::Relaxed);
                            }
                        }
                    }
                }
                let s = decoder.stats();
                counters.bad.store(s.crc_errors + s.malformed, Ordering::Relaxed);
                counters.flagged.store(pipeline.flagged(), Ordering::Relaxed);
            }
        }
    }
    stop.store(true, Ordering::Relaxed);
    let _ = reader.join();
    counters.finished.store(true, Ordering::Relaxed);
}

#[cfg(test)]
mod tests {
    use super::*;
    use ldc1614::{ChannelReading, ErrorFlags};
    use ncasense_agent::{StateLayout, Variant};
    use ncasense_device::{encode_frame, Frame as WireFrame};

    fn board() -> BoardSpec {
        BoardSpec {
            rows: 2,
            cols: 2,
            pitch: 37.5,
            layout: StateLayout::PAPER_ABSOLUTE,
            variant: Variant::Absolute,
            estimate_order: Default::default(),
        }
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
        PortSettings {
            path: path.display().to_string(),
            baud: 115_200,
            wire: WireMode::Auto,
            codes_per_unit: 256.0,
            curve: None,
            baseline_frames: 2,
            threshold: None,
            flip_rows,
            truth: Some([1.0, 2.0]),
        }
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
            assert_eq!((s.frames, s.baseline_frames, s.applied, s.bad_blocks), (3, 2, 1, 0), "{s:?}");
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
        assert_eq!((s.frames, s.applied, s.bad_blocks), (0, 0, 3), "{s:?}");
        let mut out = [f32::NAN];
        feed.reading(CellId::new(1, 1), Duration::ZERO, &mut out);
        assert_eq!(out, [0.0]);
        let _ = std::fs::remove_file(path);
    }

    #[test]
    fn bad_settings_are_refused() {
        let path = std::path::Path::new("/nonexistent/port");
        let mut s = settings(path, false);
        s.codes_per_unit = 0.0;
        assert!(matches!(PortFeed::open(&board(), s), Err(PortError::CodesPerUnit(_))));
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
        s.curve = Some(Box::new(NineCoils));
        assert!(matches!(PortFeed::open(&board(), s), Err(PortError::CalibrationSize { coils: 9, cells: 4 })));
    }
}

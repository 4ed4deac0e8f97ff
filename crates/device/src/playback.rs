//! Playing a simulated board out: the motion it follows, its frames written to a capture file
//! as fast as possible or sent to a pseudo-terminal at the board's frame rate, and the true
//! placement of every frame as one JSON line (what `ncasense device simulate` does).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::decoder::WireMode;
use crate::link::PtySender;
use crate::motion::{Motion, MotionScript, RandomWalk, ScriptError, WalkError};
use crate::protocol::MAX_CHANNELS;
use crate::simulator::{Simulator, Tick, WireForm};
use crate::source::{PlacedObject, ReadingSource};

/// Half the side of the square the random walk stays in, mm.
pub const WALK_EXTENT_MM: f64 = 45.0;

/// How long a stream waits after its last frame so that a reader drains it before the
/// pseudo-terminal disappears.
pub const DRAIN_PAUSE: Duration = Duration::from_millis(200);

/// The fastest frame rate a simulated board sends, frames per second.
pub const MAX_RATE_HZ: f64 = 1000.0;

/// Why a simulated board could not be played out.
#[derive(Debug, thiserror::Error)]
pub enum PlaybackError {
    /// The frame rate is not in `0 < rate <= MAX_RATE_HZ`.
    #[error("frame rate {rate}: accepted range is 0 < rate <= {MAX_RATE_HZ} frames per second")]
    Rate {
        /// The rate given.
        rate: f64,
    },
    /// The sample noise is negative or not finite.
    #[error("noise {noise}: must be a finite number of codes >= 0")]
    Noise {
        /// The standard deviation given, codes.
        noise: f64,
    },
    /// The board has no coils or more than a frame can carry.
    #[error(
        "{rows} x {cols} board: {channels} coils; accepted: rows, cols >= 1 and rows * cols <= {MAX_CHANNELS} \
         (a frame's channel count is one byte, docs/wire-protocol.md)"
    )]
    BoardSize {
        /// Coil rows.
        rows: usize,
        /// Coil columns.
        cols: usize,
        /// `rows * cols` (saturating).
        channels: usize,
    },
    /// A receiver-only wire mode was asked of a sender.
    #[error("wire mode auto is for receivers; a sender writes binary or csv")]
    SenderWire,
    /// The random walk names an object the source cannot simulate.
    #[error(
        "random walk object {object:?}: unknown object; accepted: the catalogue (A B H J L S T Z X O I ...) or an \
         extra object of the source"
    )]
    UnknownWalkObject {
        /// The name given.
        object: String,
    },
    /// The motion script is unreadable or names unknown objects.
    #[error(transparent)]
    Script(#[from] ScriptError),
    /// The random walk's speed or extent is out of range.
    #[error(transparent)]
    Walk(#[from] WalkError),
    /// The capture file could not be created.
    #[error("cannot create {path}: {source}")]
    CreateCapture {
        /// The file.
        path: PathBuf,
        /// The system's error.
        source: std::io::Error,
    },
    /// Writing the capture file failed.
    #[error("writing {path}: {source}")]
    WriteCapture {
        /// The file.
        path: PathBuf,
        /// The system's error.
        source: std::io::Error,
    },
    /// Writing to the frame sink (the pseudo-terminal) failed.
    #[error("writing to the pseudo-terminal {sink}: {source}")]
    Send {
        /// The sink's name (the terminal's path).
        sink: String,
        /// The system's error.
        source: std::io::Error,
    },
    /// Writing a truth line or a note failed.
    #[error("writing the truth lines: {0}")]
    Truth(std::io::Error),
}

/// Check a simulated board's settings: the frame rate (`0 < rate_hz <= MAX_RATE_HZ`), the
/// sample noise when given (finite, `>= 0`) and the board size (`1..=MAX_CHANNELS` coils).
pub fn check_settings(rate_hz: f64, noise_codes: Option<f64>, rows: usize, cols: usize) -> Result<(), PlaybackError> {
    if !(rate_hz > 0.0 && rate_hz <= MAX_RATE_HZ) {
        return Err(PlaybackError::Rate { rate: rate_hz });
    }
    if let Some(noise) = noise_codes.filter(|n| !(*n >= 0.0 && n.is_finite())) {
        return Err(PlaybackError::Noise { noise });
    }
    let channels = rows.saturating_mul(cols);
    if rows == 0 || cols == 0 || channels > MAX_CHANNELS {
        return Err(PlaybackError::BoardSize { rows, cols, channels });
    }
    Ok(())
}

/// The form a sender writes for the wire `mode`: binary or CSV (auto is for receivers).
pub fn sender_form(mode: WireMode) -> Result<WireForm, PlaybackError> {
    match mode {
        WireMode::Binary => Ok(WireForm::Binary),
        WireMode::Csv => Ok(WireForm::Csv),
        WireMode::Auto => Err(PlaybackError::SenderWire),
    }
}

/// Where a paced stream's frames go.
pub trait FrameSink {
    /// A name for messages (the terminal's path).
    fn name(&self) -> &str;
    /// Send one frame's bytes; `Ok(false)` when nobody is reading and the frame was discarded.
    fn send_frame(&mut self, bytes: &[u8]) -> std::io::Result<bool>;
}

impl FrameSink for PtySender {
    fn name(&self) -> &str {
        self.path()
    }

    fn send_frame(&mut self, bytes: &[u8]) -> std::io::Result<bool> {
        self.send(bytes)
    }
}

/// The motion of a simulated board: the script at `script` (started over after its end when
/// `looped`), or else a random walk of the object `walk` at about `walk_speed_mm_s` within
/// [`WALK_EXTENT_MM`] of the centre; both object names must be known to `source`.
pub fn motion_for<S: ReadingSource>(
    source: &S,
    script: Option<&Path>,
    looped: bool,
    walk: &str,
    walk_speed_mm_s: f64,
    seed: u64,
) -> Result<Motion, PlaybackError> {
    match script {
        Some(path) => Ok(Motion::Script(MotionScript::load(path, |n| source.knows_object(n))?.looped(looped))),
        None if !source.knows_object(walk) => Err(PlaybackError::UnknownWalkObject { object: walk.to_string() }),
        None => Ok(Motion::Walk(Box::new(RandomWalk::new(walk, walk_speed_mm_s, WALK_EXTENT_MM, seed)?))),
    }
}

/// One frame's truth line: what lay on the board when it was scanned.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TruthLine<'a> {
    /// The frame's sequence number.
    pub seq: u32,
    /// The frame's time stamp, microseconds.
    pub timestamp_us: u32,
    /// Whether the frame went out (false: dropped on purpose).
    pub sent: bool,
    /// Whether its bytes were damaged on purpose.
    pub damaged: bool,
    /// The object and its pose (`null`: the board was empty).
    pub object: &'a Option<PlacedObject>,
}

impl<'a> From<&'a Tick> for TruthLine<'a> {
    fn from(tick: &'a Tick) -> Self {
        TruthLine {
            seq: tick.frame.sequence,
            timestamp_us: tick.frame.timestamp_us,
            sent: !tick.bytes.is_empty(),
            damaged: tick.damaged,
            object: &tick.truth,
        }
    }
}

/// Write `tick`'s truth line as one JSON object (keys sorted) and flush.
pub fn write_truth_line(out: &mut dyn Write, tick: &Tick) -> Result<(), PlaybackError> {
    let line = serde_json::to_value(TruthLine::from(tick)).map_err(|e| PlaybackError::Truth(e.into()))?;
    writeln!(out, "{line}").and_then(|()| out.flush()).map_err(PlaybackError::Truth)
}

/// Write `frames` frames of `sim` to the file at `path` as fast as possible, with a truth line
/// per frame to `truth` when given.
pub fn write_capture<S: ReadingSource>(
    sim: &mut Simulator<S>,
    path: &Path,
    frames: u64,
    mut truth: Option<&mut dyn Write>,
) -> Result<(), PlaybackError> {
    let file = std::fs::File::create(path)
        .map_err(|source| PlaybackError::CreateCapture { path: path.to_path_buf(), source })?;
    let mut file = std::io::BufWriter::new(file);
    let failed = |source| PlaybackError::WriteCapture { path: path.to_path_buf(), source };
    for _ in 0..frames {
        let tick = sim.tick();
        file.write_all(&tick.bytes).map_err(failed)?;
        if let Some(out) = truth.as_deref_mut() {
            write_truth_line(out, &tick)?;
        }
    }
    file.flush().map_err(failed)
}

/// Send frames of `sim` to `sink` at the simulator's frame rate until `frames` have gone out
/// (forever when `None`), with a truth line per frame to `truth` when given. Frames nobody
/// reads are discarded; `notes` hears of them after 1, 10, 100, ... such frames. Pacing is
/// against the start time, so a slow write does not shift later frames. Waits
/// [`DRAIN_PAUSE`] after the last frame. Returns the number of frames discarded.
pub fn stream_paced<S: ReadingSource, K: FrameSink>(
    sim: &mut Simulator<S>,
    sink: &mut K,
    frames: Option<u64>,
    mut truth: Option<&mut dyn Write>,
    notes: &mut dyn Write,
) -> Result<u64, PlaybackError> {
    let period = Duration::from_secs_f64(1.0 / sim.rate_hz());
    let start = Instant::now();
    let (mut unread, mut next_note, mut sent) = (0u64, 1u64, 0u64);
    let limit = frames.unwrap_or(u64::MAX);
    while sent < limit {
        let tick = sim.tick();
        let delivered = sink
            .send_frame(&tick.bytes)
            .map_err(|source| PlaybackError::Send { sink: sink.name().to_string(), source })?;
        if !delivered {
            unread += 1;
            if unread >= next_note {
                next_note = next_note.saturating_mul(10);
                writeln!(notes, "nobody is reading {} ({unread} frames discarded so far)", sink.name())
                    .map_err(PlaybackError::Truth)?;
            }
        }
        if let Some(out) = truth.as_deref_mut() {
            write_truth_line(out, &tick)?;
        }
        sent += 1;
        let due = start + period.mul_f64(sent as f64);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
    }
    std::thread::sleep(DRAIN_PAUSE);
    Ok(unread)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulator::Impairments;
    use crate::source::OverlapModel;
    use crate::FrameDecoder;

    fn simulator(rate: f64, impairments: Impairments) -> Simulator<OverlapModel> {
        let source = OverlapModel::paper(1, 30.0);
        let motion = motion_for(&source, None, false, "A", 30.0, 1).unwrap();
        Simulator::new(source, motion, rate, WireForm::Binary, impairments, 1)
    }

    /// A sink that keeps what it is sent, or refuses every frame (nobody reading).
    struct Collect {
        bytes: Vec<u8>,
        reading: bool,
    }

    impl FrameSink for Collect {
        fn name(&self) -> &str {
            "collect"
        }
        fn send_frame(&mut self, bytes: &[u8]) -> std::io::Result<bool> {
            if self.reading {
                self.bytes.extend_from_slice(bytes);
            }
            Ok(self.reading)
        }
    }

    #[test]
    fn settings_are_checked_against_their_ranges() {
        assert!(check_settings(20.0, None, 4, 4).is_ok() && check_settings(MAX_RATE_HZ, Some(0.0), 1, 255).is_ok());
        assert!(matches!(check_settings(0.0, None, 4, 4), Err(PlaybackError::Rate { .. })));
        assert!(matches!(check_settings(1001.0, None, 4, 4), Err(PlaybackError::Rate { .. })));
        assert!(matches!(check_settings(20.0, Some(f64::NAN), 4, 4), Err(PlaybackError::Noise { .. })));
        assert!(matches!(check_settings(20.0, Some(-1.0), 4, 4), Err(PlaybackError::Noise { .. })));
        let e = check_settings(20.0, None, 16, 16).unwrap_err();
        assert!(e.to_string().contains("256 coils") && e.to_string().contains("rows * cols <= 255"), "{e}");
        assert!(check_settings(20.0, None, 0, 4).is_err());
        assert_eq!(sender_form(WireMode::Csv).unwrap(), WireForm::Csv);
        assert!(matches!(sender_form(WireMode::Auto), Err(PlaybackError::SenderWire)));
    }

    #[test]
    fn unknown_walk_objects_are_refused_by_name() {
        let e = motion_for(&OverlapModel::paper(1, 0.0), None, false, "Q", 30.0, 1).unwrap_err();
        assert!(matches!(&e, PlaybackError::UnknownWalkObject { object } if object == "Q"));
        assert!(e.to_string().contains("unknown object"), "{e}");
        let missing = std::env::temp_dir().join(format!("ncasense-playback-missing-{}.json", std::process::id()));
        let e = motion_for(&OverlapModel::paper(1, 0.0), Some(&missing), false, "A", 30.0, 1).unwrap_err();
        assert!(matches!(e, PlaybackError::Script(_)), "{e}");
    }

    #[test]
    fn capture_files_decode_to_the_truth_lines_frames() {
        let path = std::env::temp_dir().join(format!("ncasense-playback-{}.bin", std::process::id()));
        let mut truth = Vec::new();
        write_capture(&mut simulator(20.0, Impairments::default()), &path, 7, Some(&mut truth)).unwrap();
        let frames = FrameDecoder::new(WireMode::Binary).decode(&std::fs::read(&path).unwrap());
        std::fs::remove_file(&path).ok();
        let lines: Vec<serde_json::Value> =
            std::str::from_utf8(&truth).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        assert_eq!(frames.len(), 7);
        assert_eq!(lines.len(), 7);
        for (f, l) in frames.iter().zip(&lines) {
            assert_eq!(l["seq"], f.sequence);
            assert_eq!(l["timestamp_us"], f.timestamp_us);
            assert_eq!((l["sent"].as_bool(), l["damaged"].as_bool()), (Some(true), Some(false)));
            assert_eq!(l["object"]["object"], "A");
        }
        let e = write_capture(&mut simulator(20.0, Impairments::default()), Path::new("/nonexistent/x.bin"), 1, None)
            .unwrap_err();
        assert!(e.to_string().contains("cannot create /nonexistent/x.bin"), "{e}");
    }

    #[test]
    fn dropped_frames_are_marked_unsent() {
        let mut truth = Vec::new();
        let drop_all = Impairments { drop_rate: 1.0, ..Impairments::default() };
        let path = std::env::temp_dir().join(format!("ncasense-playback-drop-{}.bin", std::process::id()));
        write_capture(&mut simulator(20.0, drop_all), &path, 3, Some(&mut truth)).unwrap();
        assert_eq!(std::fs::metadata(&path).unwrap().len(), 0);
        std::fs::remove_file(&path).ok();
        assert_eq!(std::str::from_utf8(&truth).unwrap().matches("\"sent\":false").count(), 3);
    }

    #[test]
    fn paced_streams_keep_the_rate_and_note_unread_frames() {
        let mut sink = Collect { bytes: Vec::new(), reading: true };
        let (mut truth, mut notes) = (Vec::new(), Vec::new());
        let t0 = Instant::now();
        let unread = stream_paced(
            &mut simulator(200.0, Impairments::default()),
            &mut sink,
            Some(10),
            Some(&mut truth),
            &mut notes,
        )
        .unwrap();
        // 10 frames at 200 Hz take 50 ms, plus the drain pause.
        assert!(t0.elapsed() >= Duration::from_millis(50) + DRAIN_PAUSE, "{:?}", t0.elapsed());
        assert_eq!(unread, 0);
        assert!(notes.is_empty());
        assert_eq!(FrameDecoder::new(WireMode::Binary).decode(&sink.bytes).len(), 10);
        assert_eq!(std::str::from_utf8(&truth).unwrap().lines().count(), 10);

        let mut deaf = Collect { bytes: Vec::new(), reading: false };
        let unread =
            stream_paced(&mut simulator(1000.0, Impairments::default()), &mut deaf, Some(12), None, &mut notes)
                .unwrap();
        assert_eq!(unread, 12);
        let notes = String::from_utf8(notes).unwrap();
        assert_eq!(notes.lines().count(), 2, "{notes}");
        assert!(notes.contains("nobody is reading collect (1 frames") && notes.contains("(10 frames"), "{notes}");
    }
}

//! A recording of `ncasense live --record` played back as a board would send it: the frames of
//! `frames.csv` encoded on the wire again and handed to a [`LiveSession`] as link events, at
//! the pace they were recorded (times a speed, with pause), so the agents run on them as they
//! did live. A labelled recording's placement (`dataset/dataset.json`) is its truth.
//!
//! [`LiveSession`]: ncasense_device::session::LiveSession

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::SyncSender;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use ncasense_device::link::LinkEvent;
use ncasense_device::protocol::{encode_frame, Frame};
use ncasense_device::record::{parse_frame_row as parse_row, RecordingInfo, FRAMES_FILE, INFO_FILE};

use crate::message::ReplayState;

/// Why a recording cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// A file could not be read.
    #[error("{path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The system's reason.
        source: std::io::Error,
    },
    /// `recording.json` does not parse.
    #[error("{path}: {reason}")]
    Info {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A row of `frames.csv` does not parse.
    #[error("{path}:{line}: field {field}: {reason}")]
    Row {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// 0-based field (0 seq, 1 timestamp_us, 2 host_ms, 3.. raw codes, the last the flags).
        field: usize,
        /// What is wrong.
        reason: String,
    },
    /// No frame in the recording.
    #[error("{0}: no frames to replay")]
    Empty(PathBuf),
}

/// A recording read from its folder.
#[derive(Clone, Debug)]
pub struct Recording {
    /// The folder.
    pub dir: PathBuf,
    /// Its side-car.
    pub info: RecordingInfo,
    /// Each frame with the host's clock when it was recorded, ms.
    pub frames: Vec<(u64, Frame)>,
    /// The labelled placement's centre, mm, when the recording has a data set.
    pub truth: Option<[f32; 2]>,
}

impl Recording {
    /// Read `dir`'s `recording.json`, `frames.csv` and, if there, `dataset/dataset.json`.
    pub fn read(dir: &Path) -> Result<Self, ReplayError> {
        let read = |path: PathBuf| {
            std::fs::read_to_string(&path).map_err(|source| ReplayError::Read { path: path.clone(), source })
        };
        let info_path = dir.join(INFO_FILE);
        let info: RecordingInfo = serde_json::from_str(&read(info_path.clone())?)
            .map_err(|e| ReplayError::Info { path: info_path.clone(), reason: e.to_string() })?;
        if info.channels == 0 || info.channels > ncasense_device::protocol::MAX_CHANNELS {
            let reason = format!(
                "channels {}: accepted range is 1..={}",
                info.channels,
                ncasense_device::protocol::MAX_CHANNELS
            );
            return Err(ReplayError::Info { path: info_path, reason });
        }
        let frames_path = dir.join(FRAMES_FILE);
        let text = read(frames_path.clone())?;
        let mut frames = Vec::new();
        for (i, line) in text.lines().enumerate().skip(1) {
            if line.trim().is_empty() {
                continue;
            }
            frames.push(parse_row(line, info.channels).map_err(|(field, reason)| ReplayError::Row {
                path: frames_path.clone(),
                line: i + 1,
                field,
                reason,
            })?);
        }
        if frames.is_empty() {
            return Err(ReplayError::Empty(frames_path));
        }
        let truth = std::fs::read_to_string(dir.join("dataset").join(ncasense_data_info_file()))
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|v| {
                let p = v.get("placements")?.get(0)?;
                Some([p.get("x_mm")?.as_f64()? as f32, p.get("y_mm")?.as_f64()? as f32])
            });
        Ok(Recording { dir: dir.to_path_buf(), info, frames, truth })
    }
}

/// The data set's side-car name (`ncasense-data`'s format; read here as plain JSON).
fn ncasense_data_info_file() -> &'static str {
    "dataset.json"
}

/// The pause and speed of a replay, shared by the player and the page's buttons.
#[derive(Clone, Debug)]
pub struct ReplayControl {
    paused: Arc<AtomicBool>,
    /// The speed's f64 bits.
    speed: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
    repeat: bool,
}

impl ReplayControl {
    /// Playing, at `speed` times real time, once.
    pub fn new(speed: f64) -> Self {
        ReplayControl {
            paused: Arc::new(AtomicBool::new(false)),
            speed: Arc::new(AtomicU64::new(speed.to_bits())),
            stop: Arc::new(AtomicBool::new(false)),
            repeat: false,
        }
    }

    /// Play the recording again from its start each time it ends (with `repeat`).
    pub fn with_loop(self, repeat: bool) -> Self {
        ReplayControl { repeat, ..self }
    }

    /// Pause or go on.
    pub fn set_paused(&self, paused: bool) {
        self.paused.store(paused, Ordering::SeqCst);
    }

    /// Times real time (checked by the caller: [`crate::message::SPEED_RANGE`]).
    pub fn set_speed(&self, speed: f64) {
        self.speed.store(speed.to_bits(), Ordering::SeqCst);
    }

    /// Pause and speed now.
    pub fn state(&self) -> ReplayState {
        ReplayState {
            paused: self.paused.load(Ordering::SeqCst),
            speed: f64::from_bits(self.speed.load(Ordering::SeqCst)),
        }
    }

    /// Stop the player (it ends without sending the rest).
    pub fn stop(&self) {
        self.stop.store(true, Ordering::SeqCst);
    }

    /// Wait `owed` ms of the recording's time (scaled by the speed, held while paused);
    /// false when stopped meanwhile.
    fn wait(&self, mut owed: f64) -> bool {
        let tick = Duration::from_millis(5);
        let mut last = Instant::now();
        loop {
            if self.stop.load(Ordering::SeqCst) {
                return false;
            }
            let state = self.state();
            let now = Instant::now();
            if !state.paused {
                owed -= now.duration_since(last).as_secs_f64() * 1000.0 * state.speed;
            }
            last = now;
            if owed <= 0.0 {
                return true;
            }
            std::thread::sleep(tick.min(Duration::from_secs_f64(owed / 1000.0 / state.speed.max(0.1))));
        }
    }
}

/// How a looped recording's laps follow each other: lap `k` is the recording with its sequence
/// numbers and board time stamps moved on by `k` spans (so the session sees one stream going
/// on, no loss and no clock restart), one frame period after the last frame of lap `k - 1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Laps {
    /// Host time between the last frame and the next lap's first, ms.
    gap_ms: u64,
    /// Sequence numbers one lap spans.
    sequences: u32,
    /// Board time one lap spans, us.
    board_us: u32,
}

impl Laps {
    fn of(frames: &[(u64, Frame)]) -> Self {
        let (first, last) = (&frames[0], &frames[frames.len() - 1]);
        let gap_ms = frames.get(1).map_or(50, |f| f.0.saturating_sub(first.0)).max(1);
        let board_gap_us = frames.get(1).map_or(50_000, |f| f.1.timestamp_us.wrapping_sub(first.1.timestamp_us));
        Laps {
            gap_ms,
            sequences: last.1.sequence.wrapping_sub(first.1.sequence).wrapping_add(1),
            board_us: last.1.timestamp_us.wrapping_sub(first.1.timestamp_us).wrapping_add(board_gap_us),
        }
    }

    /// `frame` as it is sent in lap `lap`.
    fn moved(&self, frame: &Frame, lap: u32) -> Frame {
        Frame {
            sequence: frame.sequence.wrapping_add(lap.wrapping_mul(self.sequences)),
            timestamp_us: frame.timestamp_us.wrapping_add(lap.wrapping_mul(self.board_us)),
            channels: frame.channels.clone(),
        }
    }
}

/// Play `recording` into `events` (a [`ncasense_device::link::link_channel`] whose receiver a
/// [`LiveSession::from_events`] reads): "connected", each frame as a binary wire frame when
/// its recorded time comes (scaled by the speed, held while paused), then the end of the
/// file; with [`ReplayControl::with_loop`] the recording again and again instead of the end.
/// The thread ends there, when the receiver is gone, or on [`ReplayControl::stop`].
///
/// [`LiveSession::from_events`]: ncasense_device::session::LiveSession::from_events
pub fn spawn_player(recording: Recording, control: ReplayControl, events: SyncSender<LinkEvent>) -> JoinHandle<()> {
    std::thread::spawn(move || {
        if events.send(LinkEvent::Connected(format!("recording {}", recording.dir.display()))).is_err() {
            return;
        }
        let laps = Laps::of(&recording.frames);
        let mut bytes = Vec::new();
        let mut lap = 0u32;
        loop {
            let mut previous_ms = None;
            for (host_ms, frame) in &recording.frames {
                // Recorded time still to wait, ms of the recording.
                let owed = match previous_ms {
                    Some(p) => host_ms.saturating_sub(p),
                    None if lap == 0 => 0,
                    None => laps.gap_ms,
                };
                previous_ms = Some(*host_ms);
                if !control.wait(owed as f64) {
                    return;
                }
                bytes.clear();
                if encode_frame(&laps.moved(frame, lap), &mut bytes).is_err()
                    || events.send(LinkEvent::Data(bytes.clone())).is_err()
                {
                    return;
                }
            }
            if !control.repeat {
                break;
            }
            lap = lap.wrapping_add(1);
        }
        let _ = events.send(LinkEvent::EndOfFile);
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ldc1614::ErrorFlags;

    #[test]
    fn rows_parse_with_their_flags_and_refuse_bad_fields() {
        let (ms, f) = parse_row("7,1000,50,10,20,,,,,1:1", 2).unwrap();
        assert_eq!(ms, 50);
        assert_eq!((f.sequence, f.timestamp_us), (7, 1000));
        assert_eq!(f.channels.iter().map(|c| c.code).collect::<Vec<_>>(), vec![10, 20]);
        assert!(parse_row("7,1000,50,10,20,,,,,1:8", 2).unwrap().1.channels[1].flags.contains(ErrorFlags::UNDER_RANGE));
        assert_eq!(parse_row("7,1000,50,10,x,,,,,", 2).unwrap_err().0, 4);
        assert_eq!(parse_row("7,1000,50,10,20,,,,,5:1", 2).unwrap_err().0, 9);
        assert_eq!(parse_row("7,1000,50,10,268435456,,,,,", 2).unwrap_err().0, 4);
        assert!(parse_row("7,1000", 2).is_err());
    }

    #[test]
    fn a_looped_lap_goes_on_with_the_sequence_and_the_board_clock() {
        let frame = |sequence, timestamp_us| Frame { sequence, timestamp_us, channels: vec![] };
        let frames = vec![(1000, frame(10, 500_000)), (1050, frame(11, 550_000)), (1100, frame(12, 600_000))];
        let laps = Laps::of(&frames);
        assert_eq!(laps, Laps { gap_ms: 50, sequences: 3, board_us: 150_000 });
        let again = laps.moved(&frames[0].1, 1);
        assert_eq!((again.sequence, again.timestamp_us), (13, 650_000), "one period after the last frame");
        let wrapped = laps.moved(&frame(u32::MAX, u32::MAX), 1);
        assert_eq!((wrapped.sequence, wrapped.timestamp_us), (2, 149_999));
    }
}

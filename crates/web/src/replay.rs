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

use ldc1614::{ChannelReading, ErrorFlags, MAX_CODE};
use ncasense_device::link::LinkEvent;
use ncasense_device::protocol::{encode_frame, Frame};
use ncasense_device::record::{RecordingInfo, FRAMES_FILE, INFO_FILE};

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

/// One row of `frames.csv`: `seq,timestamp_us,host_ms,raw_0..,reading_0..,mean_x,mean_y,flags`.
fn parse_row(line: &str, channels: usize) -> Result<(u64, Frame), (usize, String)> {
    let fields: Vec<&str> = line.split(',').collect();
    let expected = 3 + 2 * channels + 3;
    if fields.len() != expected {
        return Err((fields.len().min(expected), format!("{} fields; expected {expected}", fields.len())));
    }
    let num = |k: usize| -> Result<u64, (usize, String)> {
        fields[k].trim().parse::<u64>().map_err(|e| (k, format!("{:?}: {e}", fields[k])))
    };
    let sequence = u32::try_from(num(0)?).map_err(|_| (0, "past 2^32".to_string()))?;
    let timestamp_us = u32::try_from(num(1)?).map_err(|_| (1, "past 2^32".to_string()))?;
    let host_ms = num(2)?;
    let mut readings = Vec::with_capacity(channels);
    for k in 0..channels {
        let code = num(3 + k)?;
        if code > u64::from(MAX_CODE) {
            return Err((3 + k, format!("code {code}: accepted range is 0..={MAX_CODE}")));
        }
        readings.push(ChannelReading { code: code as u32, flags: ErrorFlags::NONE });
    }
    let flags_field = expected - 1;
    for pair in fields[flags_field].split(';').filter(|p| !p.is_empty()) {
        let bad = || (flags_field, format!("{pair:?}: expected COIL:HEX with COIL < {channels} and HEX <= f"));
        let (coil, hex) = pair.split_once(':').ok_or_else(bad)?;
        let coil: usize = coil.parse().map_err(|_| bad())?;
        let bits = u8::from_str_radix(hex, 16).map_err(|_| bad())?;
        if coil >= channels || bits > 0xf {
            return Err(bad());
        }
        readings[coil].flags = ErrorFlags::from_bits(bits);
    }
    Ok((host_ms, Frame { sequence, timestamp_us, channels: readings }))
}

/// The pause and speed of a replay, shared by the player and the page's buttons.
#[derive(Clone, Debug)]
pub struct ReplayControl {
    paused: Arc<AtomicBool>,
    /// The speed's f64 bits.
    speed: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
}

impl ReplayControl {
    /// Playing, at `speed` times real time.
    pub fn new(speed: f64) -> Self {
        ReplayControl {
            paused: Arc::new(AtomicBool::new(false)),
            speed: Arc::new(AtomicU64::new(speed.to_bits())),
            stop: Arc::new(AtomicBool::new(false)),
        }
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
}

/// Play `recording` into `events` (a [`ncasense_device::link::link_channel`] whose receiver a
/// [`LiveSession::from_events`] reads): "connected", each frame as a binary wire frame when
/// its recorded time comes (scaled by the speed, held while paused), then the end of the
/// file. The thread ends there, when the receiver is gone, or on [`ReplayControl::stop`].
///
/// [`LiveSession::from_events`]: ncasense_device::session::LiveSession::from_events
pub fn spawn_player(recording: Recording, control: ReplayControl, events: SyncSender<LinkEvent>) -> JoinHandle<()> {
    std::thread::spawn(move || {
        let tick = Duration::from_millis(5);
        if events.send(LinkEvent::Connected(format!("recording {}", recording.dir.display()))).is_err() {
            return;
        }
        let mut previous_ms = recording.frames[0].0;
        let mut bytes = Vec::new();
        for (host_ms, frame) in &recording.frames {
            // Recorded time still to wait, ms of the recording.
            let mut owed = host_ms.saturating_sub(previous_ms) as f64;
            previous_ms = *host_ms;
            let mut last = Instant::now();
            loop {
                if control.stop.load(Ordering::SeqCst) {
                    return;
                }
                let state = control.state();
                let now = Instant::now();
                if !state.paused {
                    owed -= now.duration_since(last).as_secs_f64() * 1000.0 * state.speed;
                }
                last = now;
                if owed <= 0.0 {
                    break;
                }
                std::thread::sleep(tick.min(Duration::from_secs_f64(owed / 1000.0 / state.speed.max(0.1))));
            }
            bytes.clear();
            if encode_frame(frame, &mut bytes).is_err() || events.send(LinkEvent::Data(bytes.clone())).is_err() {
                return;
            }
        }
        let _ = events.send(LinkEvent::EndOfFile);
    })
}

#[cfg(test)]
mod tests {
    use super::*;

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
}

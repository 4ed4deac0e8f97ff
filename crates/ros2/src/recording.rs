//! A live session's frames as an MCAP file (`recording.mcap` beside `frames.csv`), in the form
//! `ros2 bag` writes: the same topics as the bridge, `ros2msg` schemas, CDR messages, so
//! Foxglove Studio and `ros2 bag play` open it. Each frame is written as its own chunk and
//! flushed, so a killed process loses at most the frame being written (a reader that does not
//! need the closing index, such as Python `mcap`'s non-seeking reader, still reads the rest).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use ncasense_device::session::{FrameUpdate, SinkError, StreamStats, UpdateSink};
use serde::Serialize;

use crate::config::BridgeConfig;
use crate::convert::{diagnostics, frame_messages, unix_nanos_now, BoardClock, LinkHealth};
use crate::msg::{self, cdr_bytes, MessageType, Time};

/// Name of the MCAP file in a recording's folder.
pub const MCAP_FILE: &str = "recording.mcap";

/// Why the MCAP file could not be written.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct McapError {
    /// The file.
    pub path: PathBuf,
    /// What went wrong.
    pub message: String,
}

struct Channels {
    contact: u16,
    agents: u16,
    readings: u16,
    contact_present: u16,
    diagnostics: u16,
}

/// An open MCAP recording; an [`UpdateSink`] for the session. Dropping it writes the closing
/// index ([`McapRecording::finish`] does it with the error reported).
pub struct McapRecording {
    path: PathBuf,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    channels: Channels,
    config: BridgeConfig,
    board: (usize, usize),
    clock: BoardClock,
    sequence: u32,
    last_diagnostics_ns: Option<u64>,
    previous: Option<LinkHealth>,
    frames: u64,
}

impl McapRecording {
    /// Create `path` (refusing an existing file) for the frames of a `rows x cols` board,
    /// with the topic names, frame and units of `config`.
    pub fn create(path: &Path, config: &BridgeConfig, board: (usize, usize)) -> Result<Self, McapError> {
        let err = |message: String| McapError { path: path.to_path_buf(), message };
        config.check().map_err(|e| err(e.to_string()))?;
        let file =
            std::fs::OpenOptions::new().write(true).create_new(true).open(path).map_err(|e| err(e.to_string()))?;
        let mut writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("ncasense-ros2 ", env!("CARGO_PKG_VERSION")))
            .compression(None)
            .create(BufWriter::new(file))
            .map_err(|e| err(e.to_string()))?;
        let mut channel = |topic: String, ty: MessageType| -> Result<u16, McapError> {
            let schema =
                writer.add_schema(&ty.ros_name(), "ros2msg", ty.schema.as_bytes()).map_err(|e| err(e.to_string()))?;
            writer.add_channel(schema, &topic, "cdr", &BTreeMap::new()).map_err(|e| err(e.to_string()))
        };
        let channels = Channels {
            contact: channel(config.topic("contact"), msg::POINT_STAMPED)?,
            agents: channel(config.topic("agents"), msg::POSE_ARRAY)?,
            readings: channel(config.topic("readings"), msg::FLOAT32_MULTI_ARRAY)?,
            contact_present: channel(config.topic("contact_present"), msg::BOOL)?,
            diagnostics: channel("/diagnostics".into(), msg::DIAGNOSTIC_ARRAY)?,
        };
        Ok(McapRecording {
            path: path.to_path_buf(),
            writer: Some(writer),
            channels,
            config: config.clone(),
            board,
            clock: BoardClock::new(),
            sequence: 0,
            last_diagnostics_ns: None,
            previous: None,
            frames: 0,
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Frames written (baseline frames have no messages and do not count).
    pub fn frames_written(&self) -> u64 {
        self.frames
    }

    fn err(&self, e: impl std::fmt::Display) -> McapError {
        McapError { path: self.path.clone(), message: e.to_string() }
    }

    fn write<T: Serialize>(&mut self, channel: u16, at_ns: u64, message: &T) -> Result<(), McapError> {
        let data = cdr_bytes(message);
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: at_ns,
            publish_time: at_ns,
        };
        self.sequence = self.sequence.wrapping_add(1);
        let writer = self
            .writer
            .as_mut()
            .ok_or_else(|| McapError { path: self.path.clone(), message: "already finished".into() })?;
        writer
            .write_to_known_channel(&header, &data)
            .map_err(|e| McapError { path: self.path.clone(), message: e.to_string() })
    }

    /// Write one frame (and `/diagnostics` once a second of board time) and flush it.
    pub fn write_frame(&mut self, update: &FrameUpdate, stream: &StreamStats) -> Result<(), McapError> {
        let stamp = Time::from_unix_nanos(self.clock.host_nanos(update.timestamp_us, unix_nanos_now()));
        let at = stamp.unix_nanos();
        if let Some(m) = frame_messages(update, self.board, stamp, &self.config) {
            let c = &self.channels;
            let (contact, agents, readings, present) = (c.contact, c.agents, c.readings, c.contact_present);
            self.write(contact, at, &m.contact)?;
            self.write(agents, at, &m.agents)?;
            if let Some(r) = &m.readings {
                self.write(readings, at, r)?;
            }
            self.write(present, at, &m.contact_present)?;
            self.frames += 1;
        }
        let health = LinkHealth::of(update, stream);
        if self.last_diagnostics_ns.is_none_or(|t| at >= t + 1_000_000_000) {
            let d = diagnostics(Some(&health), self.previous.as_ref(), 0.0, 0, &self.config.hardware_id, stamp);
            let channel = self.channels.diagnostics;
            self.write(channel, at, &d)?;
            self.last_diagnostics_ns = Some(at);
            self.previous = Some(health);
        }
        let e = match self.writer.as_mut().map(|w| w.flush()) {
            Some(Err(e)) => e,
            _ => return Ok(()),
        };
        Err(self.err(e))
    }

    /// Write the closing index; later frames are refused.
    pub fn finish(&mut self) -> Result<(), McapError> {
        match self.writer.take() {
            None => Ok(()),
            Some(mut w) => {
                w.finish().map_err(|e| self.err(e))?;
                Ok(())
            }
        }
    }
}

impl Drop for McapRecording {
    fn drop(&mut self) {
        let _ = self.finish();
    }
}

impl UpdateSink for McapRecording {
    fn frame(&mut self, update: &FrameUpdate, stream: &StreamStats) -> Result<(), SinkError> {
        self.write_frame(update, stream).map_err(Into::into)
    }
}

//! Captured byte streams read back: a file of wire bytes decoded in one go, its frames as
//! JSON lines and a summary line with the detected wire form and the decoder's counts (what
//! `ncasense device decode` prints).

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::decoder::{DecoderStats, FrameDecoder, WireMode};
use crate::protocol::{Frame, FrameError};

/// Why a capture could not be decoded or printed.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    /// The capture file could not be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The system's error.
        source: std::io::Error,
    },
    /// The capture file is larger than [`ncasense_fsio::limits::CAPTURE`] (nothing past the
    /// limit was read) or could not be read whole.
    #[error(transparent)]
    TooLarge(ncasense_fsio::ReadError),
    /// The output could not be written.
    #[error("writing the decoded frames: {0}")]
    Write(#[from] std::io::Error),
}

/// A capture file decoded.
#[derive(Clone, Debug, PartialEq)]
pub struct DecodedCapture {
    /// The file.
    pub path: PathBuf,
    /// Its good frames, in order.
    pub frames: Vec<Frame>,
    /// The wire form the decoder read (`None`: auto-detection found no good frame).
    pub wire: Option<WireMode>,
    /// The decoder's counts.
    pub stats: DecoderStats,
    /// Why the last rejected block was rejected.
    pub last_error: Option<FrameError>,
}

/// One decoded frame as a JSON line.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct FrameLine {
    /// The 28-bit conversion result per channel.
    pub codes: Vec<u32>,
    /// The error flag bits per channel.
    pub flags: Vec<u8>,
    /// The sequence number.
    pub seq: u32,
    /// The sender's time stamp, microseconds.
    pub timestamp_us: u32,
}

impl From<&Frame> for FrameLine {
    fn from(f: &Frame) -> Self {
        FrameLine {
            codes: f.channels.iter().map(|r| r.code).collect(),
            flags: f.channels.iter().map(|r| r.flags.bits()).collect(),
            seq: f.sequence,
            timestamp_us: f.timestamp_us,
        }
    }
}

/// The summary line of a decoded capture.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct CaptureSummary {
    /// The file, as displayed.
    pub file: String,
    /// The decoder's counts.
    pub stats: DecoderStats,
    /// The wire form read (`auto`/`binary`/`csv`), or `undetected`.
    pub wire: &'static str,
}

impl DecodedCapture {
    /// Read and decode the file at `path` in `mode`; a file past
    /// [`ncasense_fsio::limits::CAPTURE`] is refused (reading stops at the limit).
    pub fn read(path: &Path, mode: WireMode) -> Result<Self, CaptureError> {
        let bytes = ncasense_fsio::limits::CAPTURE.read(path).map_err(|e| match e {
            ncasense_fsio::ReadError::Io { path, source } => CaptureError::Read { path, source },
            other => CaptureError::TooLarge(other),
        })?;
        Ok(Self::decode(path, &bytes, mode))
    }

    /// Decode captured `bytes` (named `path` in the summary) in `mode`.
    pub fn decode(path: &Path, bytes: &[u8], mode: WireMode) -> Self {
        let mut decoder = FrameDecoder::new(mode);
        let frames = decoder.decode(bytes);
        DecodedCapture {
            path: path.to_path_buf(),
            frames,
            wire: decoder.detected_mode(),
            stats: decoder.stats(),
            last_error: decoder.last_error().cloned(),
        }
    }

    /// The summary line's content.
    pub fn summary(&self) -> CaptureSummary {
        CaptureSummary {
            file: self.path.display().to_string(),
            stats: self.stats,
            wire: self.wire.map_or("undetected", WireMode::name),
        }
    }

    /// Write one JSON line per frame when `with_frames`, then the summary line (keys sorted).
    pub fn write_json_lines(&self, out: &mut dyn Write, with_frames: bool) -> Result<(), CaptureError> {
        if with_frames {
            for f in &self.frames {
                writeln!(out, "{}", json_value(&FrameLine::from(f))?)?;
            }
        }
        writeln!(out, "{}", json_value(&self.summary())?)?;
        Ok(())
    }
}

/// `value` as a JSON value, whose objects print with their keys sorted.
fn json_value<T: serde::Serialize>(value: &T) -> Result<serde_json::Value, CaptureError> {
    serde_json::to_value(value).map_err(|e| CaptureError::Write(e.into()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::encode_frame;
    use ldc1614::{ChannelReading, ErrorFlags};

    fn frame(sequence: u32) -> Frame {
        let channels = (0..16)
            .map(|k| ChannelReading {
                code: 1000 + k,
                flags: if k == 2 { ErrorFlags::WATCHDOG } else { ErrorFlags::NONE },
            })
            .collect();
        Frame { sequence, timestamp_us: sequence * 50_000, channels }
    }

    /// A capture past [`ncasense_fsio::limits::CAPTURE`] is refused from its size (a sparse
    /// file: nothing is read), one byte under it is read; a missing file is a read error.
    #[test]
    fn captures_past_the_limit_are_refused() {
        let dir = std::env::temp_dir().join(format!("ncasense-capture-limit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let big = dir.join("big.bin");
        std::fs::File::create(&big).unwrap().set_len(ncasense_fsio::limits::CAPTURE.max_bytes + 1).unwrap();
        let e = DecodedCapture::read(&big, WireMode::Auto).unwrap_err();
        assert!(matches!(e, CaptureError::TooLarge(_)), "{e:?}");
        assert!(e.to_string().contains("big.bin: larger than the 256 MiB limit for capture file"), "{e}");
        let e = DecodedCapture::read(&dir.join("missing.bin"), WireMode::Auto).unwrap_err();
        assert!(matches!(e, CaptureError::Read { .. }), "{e:?}");
        let small = dir.join("small.bin");
        let mut bytes = Vec::new();
        encode_frame(&frame(0), &mut bytes).unwrap();
        std::fs::write(&small, bytes).unwrap();
        assert_eq!(DecodedCapture::read(&small, WireMode::Auto).unwrap().frames.len(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn frames_and_counts_are_printed_as_json_lines() {
        let mut bytes = Vec::new();
        for s in [0, 1, 3] {
            encode_frame(&frame(s), &mut bytes).unwrap();
        }
        bytes.extend([7, 1, 2, 3, 0]);
        let capture = DecodedCapture::decode(Path::new("cap.bin"), &bytes, WireMode::Auto);
        assert_eq!(capture.frames.len(), 3);
        assert_eq!(capture.wire, Some(WireMode::Binary));
        assert!(capture.last_error.is_some());
        let mut out = Vec::new();
        capture.write_json_lines(&mut out, true).unwrap();
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        assert_eq!(lines.len(), 4);
        assert_eq!(lines[2]["seq"], 3);
        assert_eq!(lines[2]["codes"][15], 1015);
        assert_eq!(lines[2]["flags"][2], ErrorFlags::WATCHDOG.bits());
        assert_eq!(lines[3]["wire"], "binary");
        assert_eq!(lines[3]["file"], "cap.bin");
        assert_eq!(lines[3]["stats"]["frames"], 3);
        assert_eq!(lines[3]["stats"]["frames_missed"], 1);
        assert!(text.lines().next().unwrap().starts_with("{\"codes\":"), "{text}");

        let mut summary_only = Vec::new();
        capture.write_json_lines(&mut summary_only, false).unwrap();
        assert_eq!(String::from_utf8(summary_only).unwrap().lines().count(), 1);
    }

    #[test]
    fn undetected_streams_and_missing_files_are_reported() {
        let capture = DecodedCapture::decode(Path::new("noise"), &[1, 2, 3], WireMode::Auto);
        assert_eq!(capture.summary().wire, "undetected");
        let e = DecodedCapture::read(Path::new("/nonexistent/cap.bin"), WireMode::Auto).unwrap_err();
        assert!(e.to_string().starts_with("cannot read /nonexistent/cap.bin"), "{e}");
    }
}

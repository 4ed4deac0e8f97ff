//! Recording live frames to disk as they arrive, flushed after every frame so that killing the
//! process loses at most the frame being written.
//!
//! A recording is a folder holding `recording.json` (what was recorded: port, channel count,
//! reading scale, baseline once taken, start time) and `frames.csv`, one row per frame:
//!
//! `seq,timestamp_us,host_ms,raw_0..raw_{n-1},reading_0..reading_{n-1},mean_x_mm,mean_y_mm,flags`
//!
//! `raw_k` are the 28-bit codes, `reading_k` what the agents were given (empty while the
//! baseline is being taken), `mean_*` the agents' mean estimate (empty likewise), and `flags`
//! the LDC1614 error flags as `coil:hex` pairs joined by `;` (empty when every coil is clean),
//! the convention of the project's data-set format.
//!
//! A recording labelled with what lies on the board ([`PlacementLabel`]) can also be written
//! as a data set in the project's format ([`DatasetRecorder`]), ready for training.

use std::fmt::Write as _;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use super::protocol::Frame;

/// Name of the side-car file.
pub const INFO_FILE: &str = "recording.json";
/// Name of the frames file.
pub const FRAMES_FILE: &str = "frames.csv";

/// Why a recording could not be written.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {source}")]
pub struct RecordError {
    /// The file.
    pub path: PathBuf,
    /// The system's error.
    pub source: std::io::Error,
}

/// What the side-car says about a recording.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RecordingInfo {
    /// Format version (1).
    pub version: u32,
    /// Where the frames came from.
    pub source: String,
    /// Channels per frame.
    pub channels: usize,
    /// How readings were made from codes (human-readable).
    pub reading_scale: String,
    /// Seconds since the Unix epoch at the start.
    pub started_unix_s: f64,
    /// The baseline (mean idle code per coil), once taken.
    pub baseline: Option<Vec<f64>>,
}

/// An open recording.
pub struct Recorder {
    dir: PathBuf,
    info: RecordingInfo,
    frames: BufWriter<File>,
    written: u64,
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> RecordError + '_ {
    move |source| RecordError { path: path.to_path_buf(), source }
}

impl Recorder {
    /// Create `dir` (and parents) and start a recording there. An existing `frames.csv` is
    /// refused rather than overwritten.
    pub fn create(dir: &Path, info: RecordingInfo) -> Result<Self, RecordError> {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        let path = dir.join(FRAMES_FILE);
        let file = std::fs::OpenOptions::new().write(true).create_new(true).open(&path).map_err(io_err(&path))?;
        let mut frames = BufWriter::new(file);
        let mut header = String::from("seq,timestamp_us,host_ms");
        for prefix in ["raw", "reading"] {
            for k in 0..info.channels {
                let _ = write!(header, ",{prefix}_{k}");
            }
        }
        header.push_str(",mean_x_mm,mean_y_mm,flags\n");
        frames.write_all(header.as_bytes()).and_then(|_| frames.flush()).map_err(io_err(&path))?;
        let rec = Recorder { dir: dir.to_path_buf(), info, frames, written: 0 };
        rec.write_info()?;
        Ok(rec)
    }

    fn write_info(&self) -> Result<(), RecordError> {
        let path = self.dir.join(INFO_FILE);
        let text = serde_json::to_string_pretty(&self.info).expect("plain data serialises");
        std::fs::write(&path, text + "\n").map_err(io_err(&path))
    }

    /// Record the baseline in the side-car.
    pub fn set_baseline(&mut self, baseline: &[f64]) -> Result<(), RecordError> {
        self.info.baseline = Some(baseline.to_vec());
        self.write_info()
    }

    /// Append one frame and flush it to the file.
    pub fn write(
        &mut self,
        frame: &Frame,
        host_ms: u64,
        readings: Option<&[f32]>,
        mean: Option<[f32; 2]>,
    ) -> Result<(), RecordError> {
        let n = self.info.channels;
        let mut line = format!("{},{},{}", frame.sequence, frame.timestamp_us, host_ms);
        for k in 0..n {
            let _ = write!(line, ",{}", frame.channels.get(k).map(|r| r.code).unwrap_or(0));
        }
        for k in 0..n {
            line.push(',');
            if let Some(v) = readings.and_then(|r| r.get(k)) {
                let _ = write!(line, "{v}");
            }
        }
        match mean {
            Some([x, y]) => {
                let _ = write!(line, ",{x},{y},");
            }
            None => line.push_str(",,,"),
        }
        let flags: Vec<String> = frame
            .channels
            .iter()
            .enumerate()
            .filter(|(_, r)| !r.flags.is_empty())
            .map(|(k, r)| format!("{k}:{:x}", r.flags.bits()))
            .collect();
        line.push_str(&flags.join(";"));
        line.push('\n');
        let path = self.dir.join(FRAMES_FILE);
        self.frames.write_all(line.as_bytes()).and_then(|_| self.frames.flush()).map_err(io_err(&path))?;
        self.written += 1;
        Ok(())
    }

    /// Frames written.
    pub fn frames_written(&self) -> u64 {
        self.written
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

/// One row of `frames.csv` (`seq,timestamp_us,host_ms,raw_0..,reading_0..,mean_x,mean_y,flags`) of
/// `channels` coils: the host time (ms) and the frame; a refused row gives the 0-based field
/// and why (`ncasense replay`, the recording import).
pub fn parse_frame_row(line: &str, channels: usize) -> Result<(u64, Frame), (usize, String)> {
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
        if code > u64::from(ldc1614::MAX_CODE) {
            return Err((3 + k, format!("code {code}: accepted range is 0..={}", ldc1614::MAX_CODE)));
        }
        readings.push(ldc1614::ChannelReading { code: code as u32, flags: ldc1614::ErrorFlags::NONE });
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
        readings[coil].flags = ldc1614::ErrorFlags::from_bits(bits);
    }
    Ok((host_ms, Frame { sequence, timestamp_us, channels: readings }))
}

/// What lies on the board during a labelled recording: one placement of the data set.
#[derive(Clone, Debug, PartialEq)]
pub struct PlacementLabel {
    /// Object name.
    pub object: String,
    /// True centre x, mm (board frame), e.g. from `ncasense vision locate`.
    pub x_mm: f32,
    /// True centre y, mm.
    pub y_mm: f32,
    /// Rotation, degrees, when known.
    pub rotation_deg: Option<f32>,
}

/// Why a text is not a [`PlacementLabel`].
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum LabelError {
    /// Not `OBJECT@X,Y` or `OBJECT@X,Y,DEG`.
    #[error("label {text:?}: expected OBJECT@X,Y[,DEG]")]
    Shape {
        /// The label as given.
        text: String,
    },
    /// A number that is not a position (or rotation) in range.
    #[error("label {text:?}: {field:?} is not a position in -10000..=10000 mm (or a rotation in degrees)")]
    Number {
        /// The label as given.
        text: String,
        /// The field that is not a number in range.
        field: String,
    },
}

impl PlacementLabel {
    /// Parse `OBJECT@X,Y` or `OBJECT@X,Y,DEG`.
    pub fn parse(text: &str) -> Result<Self, LabelError> {
        let shape = || LabelError::Shape { text: text.to_string() };
        let (object, at) = text.split_once('@').ok_or_else(shape)?;
        let nums: Vec<&str> = at.split(',').collect();
        let num = |s: &str| -> Result<f32, LabelError> {
            s.trim()
                .parse::<f32>()
                .ok()
                .filter(|v| v.is_finite() && v.abs() <= 1e4)
                .ok_or_else(|| LabelError::Number { text: text.to_string(), field: s.to_string() })
        };
        if object.is_empty() || !(2..=3).contains(&nums.len()) {
            return Err(shape());
        }
        Ok(PlacementLabel {
            object: object.to_string(),
            x_mm: num(nums[0])?,
            y_mm: num(nums[1])?,
            rotation_deg: nums.get(2).map(|s| num(s)).transpose()?,
        })
    }
}

/// A labelled recording written in the project's data-set format (`ncasense_data`, see
/// `docs/dataset-format.md`): one placement, one sample row per frame, appended and flushed
/// as the frames arrive, so `Dataset::load` reads whatever was recorded up to a kill.
pub struct DatasetRecorder {
    dir: PathBuf,
    samples: BufWriter<File>,
    object: String,
    centre: [f32; 2],
    channels: usize,
    written: u32,
}

impl DatasetRecorder {
    /// Create the data set folder `dir` (refusing an existing one) with its side-car.
    /// `object` describes the labelled object (mass and face when known), `note` where the
    /// frames came from, `uncalibrated_unit` what the uncalibrated readings are.
    pub fn create(
        dir: &Path,
        geometry: ncasense_board::BoardGeometry,
        label: &PlacementLabel,
        object: ncasense_data::ObjectInfo,
        note: String,
        uncalibrated_unit: String,
    ) -> Result<Self, RecordError> {
        use ncasense_data::format::{FORMAT_VERSION, INFO_FILE, SAMPLES_FILE};
        use ncasense_data::{DatasetInfo, DatasetSource, PlacementInfo};
        let info = DatasetInfo {
            format_version: FORMAT_VERSION,
            geometry,
            source: DatasetSource::Derived { note: note.clone() },
            objects: vec![object],
            placements: vec![PlacementInfo {
                id: 0,
                object: label.object.clone(),
                x_mm: label.x_mm,
                y_mm: label.y_mm,
                rotation_deg: label.rotation_deg,
                source: Some(note),
                parent_id: None,
            }],
            calibrated_unit: "g".into(),
            uncalibrated_unit,
            threshold: None,
            notes: vec!["recorded live; placement centre as labelled by the operator".into()],
            sequences: Vec::new(),
        };
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        let info_path = dir.join(INFO_FILE);
        let text = serde_json::to_string_pretty(&info).expect("plain data serialises");
        let path = dir.join(SAMPLES_FILE);
        let file = std::fs::OpenOptions::new().write(true).create_new(true).open(&path).map_err(io_err(&path))?;
        std::fs::write(&info_path, text).map_err(io_err(&info_path))?;
        let n = geometry.coils();
        let mut header = String::from("object,placement,sample,x_mm,y_mm");
        for prefix in ["raw", "unc", "cal"] {
            for k in 0..n {
                let _ = write!(header, ",{prefix}_{k}");
            }
        }
        header.push_str(",flags\n");
        let mut samples = BufWriter::new(file);
        samples.write_all(header.as_bytes()).and_then(|_| samples.flush()).map_err(io_err(&path))?;
        Ok(DatasetRecorder {
            dir: dir.to_path_buf(),
            samples,
            object: label.object.clone(),
            centre: [label.x_mm, label.y_mm],
            channels: n,
            written: 0,
        })
    }

    /// Append one sample and flush it.
    pub fn write(&mut self, frame: &Frame, uncalibrated: &[f32], calibrated: &[f32]) -> Result<(), RecordError> {
        let n = self.channels;
        let mut line = format!("{},0,{},{},{}", self.object, self.written, self.centre[0], self.centre[1]);
        for k in 0..n {
            let _ = write!(line, ",{}", frame.channels.get(k).map(|r| r.code).unwrap_or(0));
        }
        for v in uncalibrated.iter().chain(calibrated).take(2 * n) {
            let _ = write!(line, ",{v}");
        }
        line.push(',');
        let flags: Vec<u8> = (0..n).map(|k| frame.channels.get(k).map(|r| r.flags.bits()).unwrap_or(0)).collect();
        line.push_str(&ncasense_data::format::encode_flags(&flags));
        line.push('\n');
        let path = self.dir.join(ncasense_data::format::SAMPLES_FILE);
        self.samples.write_all(line.as_bytes()).and_then(|_| self.samples.flush()).map_err(io_err(&path))?;
        self.written += 1;
        Ok(())
    }

    /// Samples written.
    pub fn samples_written(&self) -> u32 {
        self.written
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ldc1614::{ChannelReading, ErrorFlags};

    #[test]
    fn labelled_recording_loads_as_a_data_set() {
        let dir = std::env::temp_dir().join(format!("ncasense-dsrec-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let geometry = ncasense_board::BoardGeometry { rows: 1, cols: 2, ..ncasense_board::BoardGeometry::PAPER };
        let label = PlacementLabel::parse("T@12.5,-3,90").unwrap();
        assert_eq!(label.rotation_deg, Some(90.0));
        let object = ncasense_data::ObjectInfo { name: "T".into(), mass_g: Some(72.0), face: None };
        let mut rec =
            DatasetRecorder::create(&dir, geometry, &label, object.clone(), "test".into(), "codes/256".into()).unwrap();
        let frame = Frame {
            sequence: 9,
            timestamp_us: 0,
            channels: vec![
                ChannelReading { code: 25_000_000, flags: ErrorFlags::NONE },
                ChannelReading { code: 0, flags: ErrorFlags::WATCHDOG },
            ],
        };
        rec.write(&frame, &[1.5, 0.0], &[30.25, 0.0]).unwrap();
        rec.write(&frame, &[1.5, 0.0], &[30.25, 0.0]).unwrap();
        let d = ncasense_data::Dataset::load(&dir).unwrap();
        assert_eq!(d.samples.len(), 2);
        assert_eq!(d.samples[1].index, 1);
        assert_eq!(d.samples[0].centre, [12.5, -3.0]);
        assert_eq!(d.samples[0].raw, Some(vec![25_000_000, 0]));
        assert_eq!(d.samples[0].calibrated, vec![30.25, 0.0]);
        assert_eq!(d.samples[0].flags, vec![0, 2]);
        assert!(DatasetRecorder::create(&dir, geometry, &label, object, "t".into(), "u".into()).is_err());
        for bad in ["T", "T@1", "@1,2", "T@1,x", "T@1,2,3,4", "T@1e9,0"] {
            assert!(PlacementLabel::parse(bad).is_err(), "{bad}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn frames_are_on_disk_after_each_write() {
        let dir = std::env::temp_dir().join(format!("ncasense-record-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let info = RecordingInfo {
            version: 1,
            source: "test".into(),
            channels: 2,
            reading_scale: "uncalibrated".into(),
            started_unix_s: 0.0,
            baseline: None,
        };
        let mut rec = Recorder::create(&dir, info.clone()).unwrap();
        let frame = |seq| Frame {
            sequence: seq,
            timestamp_us: seq * 50_000,
            channels: vec![
                ChannelReading { code: 100, flags: ErrorFlags::NONE },
                ChannelReading { code: 7, flags: ErrorFlags::WATCHDOG },
            ],
        };
        rec.write(&frame(0), 12, None, None).unwrap();
        rec.set_baseline(&[100.0, 0.0]).unwrap();
        rec.write(&frame(1), 62, Some(&[1.5, 0.0]), Some([2.0, -3.0])).unwrap();
        // Read back while the recorder is still open: nothing is held in a buffer.
        let text = std::fs::read_to_string(dir.join(FRAMES_FILE)).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "seq,timestamp_us,host_ms,raw_0,raw_1,reading_0,reading_1,mean_x_mm,mean_y_mm,flags");
        assert_eq!(lines[1], "0,0,12,100,7,,,,,1:2");
        assert_eq!(lines[2], "1,50000,62,100,7,1.5,0,2,-3,1:2");
        let side: RecordingInfo = serde_json::from_str(&std::fs::read_to_string(dir.join(INFO_FILE)).unwrap()).unwrap();
        assert_eq!(side.baseline, Some(vec![100.0, 0.0]));
        assert!(Recorder::create(&dir, info).is_err(), "an existing recording is not overwritten");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

//! A recording of a moving object made into a data set of format version 2 (`ncasense data
//! import --recording DIR`): the frames `live --record` wrote, each with the true centre at its
//! time, as one sequence (see `docs/dataset-format.md`).
//!
//! The truth comes from one of two places:
//!
//! - the JSON motion script the object followed ([`ncasense_board::motion::MotionScript`], the
//!   file `device simulate --script` plays): each frame's time is its sender time stamp less
//!   the script's start ([`RecordingImport::script_start_us`]; by default the first recorded
//!   frame's), and the script says what lies where at that time;
//! - camera labels of key frames (`vision label` writes `center_of_mass_estimate.csv` in each
//!   folder): a folder per labelled frame, named by the frame's sequence number, under
//!   [`RecordingImport::labels`]; the centre of every frame between two key frames is
//!   interpolated linearly by sequence number, and frames outside the labelled span are left
//!   out. Label every frame for a frame-by-frame truth.
//!
//! The readings are made again from the raw codes and the side-car's baseline, as the live
//! session makes them: uncalibrated `(baseline - code) / codes_per_unit`, calibrated through
//! the coil curves of the calibration (a data set holds both kinds, so one is needed); flagged
//! coils read 0. Frames of the baseline (no readings recorded) and frames with nothing on the
//! board are not stored; the sample's `frame` is its sequence number less the first stored
//! one's, so lost frames leave gaps.

use std::path::{Path, PathBuf};

use ldc1614::ErrorFlags;
use ncasense_board::motion::MotionScript;
use ncasense_board::{BoardGeometry, Calibration};
use ncasense_data::{
    Dataset, DatasetError, DatasetInfo, DatasetSource, ObjectInfo, PlacementInfo, Sample, SequenceFrame, SequenceInfo,
    SequenceMotion,
};

use crate::protocol::Frame;
use crate::record::{parse_frame_row, RecordingInfo, FRAMES_FILE, INFO_FILE};

/// The most frames one recording may hold when imported (an hour at 100 Hz).
pub const MAX_IMPORT_FRAMES: usize = 360_000;

/// How a recording is imported (clap flags of `data import` under the `clap` feature).
#[derive(Clone, Debug, Default, PartialEq)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct RecordingImport {
    /// Recording: a folder `live --record` wrote (recording.json, frames.csv), imported as a
    /// moving-object data set (one sequence) in place of --kit.
    #[cfg_attr(feature = "clap", arg(long, conflicts_with = "kit"))]
    pub recording: Option<PathBuf>,
    /// Recording: the JSON motion script the object followed (as `device simulate --script`
    /// takes), giving each frame's true centre.
    #[cfg_attr(feature = "clap", arg(long, requires = "recording", conflicts_with = "labels"))]
    pub script: Option<PathBuf>,
    /// Recording: the sender's time stamp (us) at the script's t = 0 (default: the first
    /// recorded frame's; 0 for `device simulate`, whose clock is the script's).
    #[cfg_attr(feature = "clap", arg(long, requires = "script"))]
    pub script_start_us: Option<u64>,
    /// Recording: a folder of camera labels, one sub-folder per labelled frame named by its
    /// sequence number, holding `vision label`'s center_of_mass_estimate.csv; frames between
    /// key frames are interpolated.
    #[cfg_attr(feature = "clap", arg(long, requires = "recording"))]
    pub labels: Option<PathBuf>,
    /// Recording: the object on the board (with --labels).
    #[cfg_attr(feature = "clap", arg(long, requires = "labels"))]
    pub object: Option<String>,
    /// Recording: the calibration the readings go through (the board's rows and columns too).
    #[cfg_attr(feature = "clap", arg(long = "recording-calibration", requires = "recording"))]
    pub calibration: Option<PathBuf>,
    /// Recording: codes per unit of an uncalibrated reading (as live's --codes-per-unit).
    #[cfg_attr(feature = "clap", arg(long = "recording-codes-per-unit", default_value_t = 256.0))]
    pub codes_per_unit: f64,
}

/// Why a recording cannot be imported.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    /// A file cannot be read.
    #[error("{}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The system's error.
        source: std::io::Error,
    },
    /// `recording.json` does not parse.
    #[error("{}: {message}", path.display())]
    Info {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        message: String,
    },
    /// A row of `frames.csv` does not parse.
    #[error("{}:{line}: field {field}: {reason}", path.display())]
    Row {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// 0-based field.
        field: usize,
        /// What is wrong.
        reason: String,
    },
    /// A setting is missing, out of range or does not fit the recording; the text names the flag.
    #[error("{0}")]
    Setting(String),
    /// The script does not load.
    #[error(transparent)]
    Script(#[from] ncasense_board::motion::ScriptError),
    /// A label does not load.
    #[error("--labels: {0}")]
    Label(ncasense_data::ImportProblem),
    /// The calibration does not load.
    #[error("--recording-calibration {}: {source}", path.display())]
    Calibration {
        /// The file.
        path: PathBuf,
        /// Why.
        source: ncasense_board::BoardError,
    },
    /// The data set cannot be written (or would not be valid).
    #[error(transparent)]
    Dataset(#[from] DatasetError),
}

/// Where each frame's true centre comes from.
#[derive(Clone, Debug)]
pub enum Truth {
    /// A motion script; `start_us` the sender's time stamp at its t = 0 (`None`: the first
    /// recorded frame's).
    Script {
        /// The script.
        script: MotionScript,
        /// Its file, for the side-car.
        file: String,
        /// The sender's time stamp at t = 0, us.
        start_us: Option<u64>,
    },
    /// Labelled key frames of one object: (sequence number, centre mm), sorted, distinct.
    Keys {
        /// The object's name.
        object: String,
        /// The key frames.
        keys: Vec<(u64, [f32; 2])>,
        /// Where they came from, for the side-car.
        note: String,
    },
}

impl Truth {
    /// What lies where at the frame of sequence number `seq` and time `t_us` (us since the
    /// first recorded frame, unwrapped): the object's name, centre and rotation.
    fn at(&self, seq: u64, t_us: u64, first_us: u64) -> Option<(String, [f32; 2], Option<f32>)> {
        match self {
            Truth::Script { script, start_us, .. } => {
                let t = (first_us + t_us) as f64 - start_us.unwrap_or(first_us) as f64;
                script.at(t / 1e6).map(|o| (o.object, [o.x as f32, o.y as f32], Some(o.angle_deg as f32)))
            }
            Truth::Keys { object, keys, .. } => {
                let after = keys.partition_point(|k| k.0 < seq);
                let hit = keys.get(after).filter(|k| k.0 == seq).map(|k| k.1);
                let between = || {
                    let (a, b) = (keys.get(after.checked_sub(1)?)?, keys.get(after)?);
                    let w = (seq - a.0) as f32 / (b.0 - a.0) as f32;
                    Some([a.1[0] + w * (b.1[0] - a.1[0]), a.1[1] + w * (b.1[1] - a.1[1])])
                };
                hit.or_else(between).map(|c| (object.clone(), c, None))
            }
        }
    }

    fn motion(&self) -> SequenceMotion {
        match self {
            Truth::Script { file, .. } => SequenceMotion::Script { file: file.clone() },
            Truth::Keys { note, .. } => SequenceMotion::Recorded { note: note.clone() },
        }
    }
}

/// The camera labels under `dir`: every sub-folder named by a whole number (a frame's sequence
/// number) holding `center_of_mass_estimate.csv`; other entries are ignored.
pub fn read_key_frames(dir: &Path) -> Result<Vec<(u64, [f32; 2])>, ImportError> {
    let read_err = |source| ImportError::Read { path: dir.to_path_buf(), source };
    let mut keys = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(read_err)? {
        let path = entry.map_err(read_err)?.path();
        let Some(seq) = path.file_name().and_then(|n| n.to_str()).and_then(|n| n.parse::<u64>().ok()) else {
            continue;
        };
        let file = path.join(ncasense_data::kit_import::CENTRE_FILE);
        if file.is_file() {
            keys.push((seq, ncasense_data::kit_import::read_centre(&file).map_err(ImportError::Label)?));
        }
    }
    keys.sort_by_key(|k| k.0);
    if keys.is_empty() {
        return Err(ImportError::Setting(format!(
            "--labels {}: no sub-folder named by a frame's sequence number holds {}",
            dir.display(),
            ncasense_data::kit_import::CENTRE_FILE
        )));
    }
    Ok(keys)
}

/// One recorded frame: the frame, and whether readings reached the agents (past the baseline).
struct RecordedFrame {
    frame: Frame,
    live: bool,
}

fn read_recording(dir: &Path) -> Result<(RecordingInfo, Vec<RecordedFrame>), ImportError> {
    let info_path = dir.join(INFO_FILE);
    let text =
        std::fs::read_to_string(&info_path).map_err(|source| ImportError::Read { path: info_path.clone(), source })?;
    let info: RecordingInfo = serde_json::from_str(&text)
        .map_err(|e| ImportError::Info { path: info_path.clone(), message: e.to_string() })?;
    let path = dir.join(FRAMES_FILE);
    let text = std::fs::read_to_string(&path).map_err(|source| ImportError::Read { path: path.clone(), source })?;
    let mut frames = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1).filter(|(_, l)| !l.trim().is_empty()) {
        if frames.len() >= MAX_IMPORT_FRAMES {
            return Err(ImportError::Setting(format!(
                "{}: more than {MAX_IMPORT_FRAMES} frames; import a shorter recording",
                path.display()
            )));
        }
        let row = |(field, reason)| ImportError::Row { path: path.clone(), line: i + 1, field, reason };
        let (_, frame) = parse_frame_row(line, info.channels).map_err(row)?;
        let live = line.split(',').nth(3 + info.channels).is_some_and(|f| !f.trim().is_empty());
        frames.push(RecordedFrame { frame, live });
    }
    Ok((info, frames))
}

/// Sender time stamps unwrapped past 2^32 us (71 minutes), relative to the first: each step
/// is the difference mod 2^32.
fn unwrapped_times(frames: &[RecordedFrame]) -> Vec<u64> {
    let mut t = 0u64;
    let mut out = Vec::with_capacity(frames.len());
    for (k, f) in frames.iter().enumerate() {
        if k > 0 {
            t += u64::from(f.frame.timestamp_us.wrapping_sub(frames[k - 1].frame.timestamp_us));
        }
        out.push(t);
    }
    out
}

impl RecordingImport {
    /// The truth source these settings name (the script or the key frames, loaded).
    pub fn truth(&self) -> Result<Truth, ImportError> {
        match (&self.script, &self.labels) {
            (Some(file), None) => Ok(Truth::Script {
                script: MotionScript::load(file, |_| true)?,
                file: file.display().to_string(),
                start_us: self.script_start_us,
            }),
            (None, Some(dir)) => {
                let object = self
                    .object
                    .clone()
                    .ok_or_else(|| ImportError::Setting("--labels needs --object NAME (what moved)".into()))?;
                let note = format!("camera labels of key frames in {}, interpolated by frame", dir.display());
                Ok(Truth::Keys { object, keys: read_key_frames(dir)?, note })
            }
            _ => Err(ImportError::Setting("--recording needs --script FILE or --labels DIR (not both)".into())),
        }
    }

    /// Import the recording these settings name (see the module docs).
    pub fn dataset(&self) -> Result<Dataset, ImportError> {
        let dir = self.recording.as_ref().ok_or_else(|| ImportError::Setting("no --recording DIR given".into()))?;
        let cal_path = self.calibration.as_ref().ok_or_else(|| {
            ImportError::Setting(
                "--recording needs --recording-calibration FILE (a data set holds both reading kinds)".into(),
            )
        })?;
        let calibration = Calibration::load(cal_path)
            .map_err(|source| ImportError::Calibration { path: cal_path.clone(), source })?;
        import_recording(dir, &self.truth()?, &calibration, self.codes_per_unit)
    }

    /// Import and write the data set to the new folder `out` ([`Dataset::save_new`]: an
    /// existing data set replaced only with `force`); returns a line saying what was written.
    pub fn import_to(&self, out: &Path, force: bool) -> Result<String, ImportError> {
        let d = self.dataset()?;
        let inputs: Vec<&Path> = self.recording.iter().map(PathBuf::as_path).collect();
        d.save_new(out, &inputs, force)?;
        let s = &d.info.sequences[0];
        Ok(format!(
            "wrote {}: {} samples of {} frames at {:.1} Hz ({} placements), true centre per frame from {}",
            out.display(),
            d.samples.len(),
            s.frames,
            s.frame_rate_hz,
            d.info.placements.len(),
            match &s.motion {
                SequenceMotion::Script { file } => format!("the script {file}"),
                SequenceMotion::Recorded { note } => note.clone(),
                SequenceMotion::Path { .. } => "a path".into(),
            }
        ))
    }
}

/// The recording in `dir` as a one-sequence data set (see the module docs): the truth from
/// `truth`, calibrated readings through `calibration` (whose rows and columns are the board's),
/// uncalibrated ones `(baseline - code) / codes_per_unit`.
pub fn import_recording(
    dir: &Path,
    truth: &Truth,
    calibration: &Calibration,
    codes_per_unit: f64,
) -> Result<Dataset, ImportError> {
    if !(codes_per_unit.is_finite() && codes_per_unit > 0.0) {
        return Err(ImportError::Setting(format!(
            "--recording-codes-per-unit {codes_per_unit}: accepted range is a finite number > 0"
        )));
    }
    let (info, frames) = read_recording(dir)?;
    let n = info.channels;
    if calibration.rows * calibration.cols != n || calibration.coils.len() != n {
        return Err(ImportError::Setting(format!(
            "--recording-calibration: {} x {} coils ({} curves), but the recording has {n} channels",
            calibration.rows,
            calibration.cols,
            calibration.coils.len()
        )));
    }
    let baseline = info.baseline.clone().filter(|b| b.len() == n).ok_or_else(|| {
        ImportError::Setting(format!(
            "{}: no baseline of {n} coils: the recording ended before it was taken",
            dir.display()
        ))
    })?;
    let times = unwrapped_times(&frames);
    let first_us = frames.first().map_or(0, |f| u64::from(f.frame.timestamp_us));
    // Sequence numbers unwrapped likewise.
    let mut seqs = Vec::with_capacity(frames.len());
    let mut s = 0u64;
    for (k, f) in frames.iter().enumerate() {
        if k > 0 {
            s += u64::from(f.frame.sequence.wrapping_sub(frames[k - 1].frame.sequence));
        }
        seqs.push(frames.first().map_or(0, |f| u64::from(f.frame.sequence)) + s);
    }
    let live: Vec<usize> = (0..frames.len()).filter(|&k| frames[k].live).collect();
    let (Some(&first), Some(&last)) = (live.first(), live.last()) else {
        return Err(ImportError::Setting(format!("{}: no frame past the baseline", dir.display())));
    };
    let rate = if last > first {
        let span_s = (times[last] - times[first]) as f64 / 1e6;
        let steps = (seqs[last] - seqs[first]) as f64;
        if span_s > 0.0 {
            steps / span_s
        } else {
            20.0
        }
    } else {
        20.0
    };
    let geometry = BoardGeometry { rows: calibration.rows, cols: calibration.cols, ..BoardGeometry::PAPER };
    let mut placements: Vec<PlacementInfo> = Vec::new();
    let mut objects: Vec<ObjectInfo> = Vec::new();
    let mut samples = Vec::new();
    let mut current: Option<String> = None;
    let mut index = 0u32;
    for &k in &live {
        let f = &frames[k].frame;
        let Some((object, centre, rotation)) = truth.at(seqs[k], times[k], first_us) else {
            current = None;
            continue;
        };
        if current.as_deref() != Some(object.as_str()) {
            placements.push(PlacementInfo {
                id: placements.len() as u32,
                object: object.clone(),
                x_mm: centre[0],
                y_mm: centre[1],
                rotation_deg: rotation,
                source: Some(format!("{}, from frame {}", dir.display(), seqs[k] - seqs[first])),
                parent_id: None,
            });
            if !objects.iter().any(|o| o.name == object) {
                objects.push(match ncasense_board::objects::catalogue_object(&object) {
                    Some(o) => ObjectInfo { name: o.name, mass_g: Some(o.mass_g), face: Some(o.face) },
                    None => ObjectInfo { name: object.clone(), mass_g: None, face: None },
                });
            }
            current = Some(object);
            index = 0;
        }
        let flags: Vec<u8> = f.channels.iter().map(|r| r.flags.bits()).collect();
        let clean = |c: usize| f.channels[c].flags == ErrorFlags::NONE;
        let delta = |c: usize| baseline[c] - f.channels[c].code as f64;
        samples.push(Sample {
            placement: placements.len() as u32 - 1,
            index,
            centre,
            raw: Some(f.channels.iter().map(|r| r.code).collect()),
            uncalibrated: (0..n).map(|c| if clean(c) { (delta(c) / codes_per_unit) as f32 } else { 0.0 }).collect(),
            calibrated: (0..n).map(|c| if clean(c) { calibration.grams(c, delta(c)) as f32 } else { 0.0 }).collect(),
            flags,
            frame: Some(SequenceFrame { sequence: 0, frame: (seqs[k] - seqs[first]) as u32 }),
        });
        index += 1;
    }
    if samples.is_empty() {
        return Err(ImportError::Setting(format!(
            "{}: the truth leaves the board empty at every recorded frame past the baseline (check --script-start-us, or the labels' frame numbers)",
            dir.display()
        )));
    }
    let note = format!("recorded by ncasense live from {}, imported from {}", info.source, dir.display());
    let info = DatasetInfo {
        format_version: ncasense_data::format::FORMAT_VERSION,
        geometry,
        source: DatasetSource::Derived { note: note.clone() },
        objects,
        placements,
        calibrated_unit: "g".into(),
        uncalibrated_unit: format!(
            "LDC1614 codes relative to the recording's baseline (baseline - code), divided by {codes_per_unit}"
        ),
        threshold: None,
        notes: vec![note, "one sequence; true centre per frame from the truth named in its motion".into()],
        sequences: vec![SequenceInfo {
            id: 0,
            frame_rate_hz: rate,
            frames: (seqs[last] - seqs[first] + 1) as u32,
            motion: truth.motion(),
            parent_id: None,
        }],
    };
    let dataset = Dataset { info, samples };
    dataset.validate().map_err(|e| DatasetError::Invalid(e.to_string()))?;
    Ok(dataset)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::Recorder;
    use ldc1614::ChannelReading;
    use ncasense_board::calibration::CoilCalibration;
    use ncasense_board::polyfit::Polynomial;

    /// grams = delta / 100 on every coil of a 2x2 board.
    fn calibration() -> Calibration {
        let coil = CoilCalibration {
            polynomial: Polynomial { x_scale: 1.0, coeffs: vec![0.0, 0.01] },
            rmse_g: 0.0,
            points: 2,
        };
        Calibration { rows: 2, cols: 2, degree: 1, coils: vec![coil; 4] }
    }

    /// A 2x2 recording at 20 Hz starting at sender time 1 s: 3 baseline frames, then 10 live
    /// frames (seq 5 lost), coil 0 pressed by 2560 codes and flagged in seq 8.
    fn recording(dir: &Path) {
        let _ = std::fs::remove_dir_all(dir);
        let info = RecordingInfo {
            version: 1,
            source: "test".into(),
            channels: 4,
            reading_scale: "uncalibrated".into(),
            started_unix_s: 0.0,
            baseline: None,
        };
        let mut rec = Recorder::create(dir, info).unwrap();
        rec.set_baseline(&[1_000_000.0; 4]).unwrap();
        for seq in (0..14u32).filter(|&s| s != 5) {
            let mut channels = vec![ChannelReading::from_word(1_000_000); 4];
            if seq >= 3 {
                channels[0] = ChannelReading::from_word(1_000_000 - 2560);
            }
            if seq == 8 {
                channels[1].flags = ErrorFlags::from_bits(2);
            }
            let frame = Frame { sequence: seq, timestamp_us: 1_000_000 + seq * 50_000, channels };
            let readings = (seq >= 3).then_some(&[10.0f32, 0.0, 0.0, 0.0][..]);
            rec.write(&frame, 0, readings, None).unwrap();
        }
    }

    #[test]
    fn a_script_gives_each_frame_its_centre_and_the_readings_are_made_again() {
        let dir = std::env::temp_dir().join(format!("ncasense-import-{}", std::process::id()));
        recording(&dir);
        // Empty until 0.2 s after the first frame, then A moving at 100 mm/s in x (entries
        // every 0.1 s, the script interpolating or holding between them), then B from 0.5 s.
        let text = r#"[{"t": 0, "object": null}, {"t": 0.2, "object": "A", "x": 0, "y": 5},
                       {"t": 0.3, "object": "A", "x": 10, "y": 5}, {"t": 0.5, "object": "B", "x": -20, "y": 0}]"#;
        let script = MotionScript::from_json_str(text, "test", |_| true).unwrap();
        let truth = Truth::Script { script: script.clone(), file: "s.json".into(), start_us: None };
        let d = import_recording(&dir, &truth, &calibration(), 256.0).unwrap();
        // Stored: live frames (seq >= 3) with something on the board (t >= 0.2 s, seq >= 4).
        let frames: Vec<u32> = d.samples.iter().map(|s| s.frame.unwrap().frame).collect();
        assert_eq!(frames, [1, 3, 4, 5, 6, 7, 8, 9, 10], "seq 4.. less seq 3, the first live one; seq 5 lost");
        for (s, &f) in d.samples.iter().zip(&frames) {
            let t = (f as f64 + 3.0) * 0.05;
            let o = script.at(t).unwrap();
            assert_eq!(s.centre, [o.x as f32, o.y as f32], "frame {f}");
            assert_eq!(d.object_of(s), o.object);
        }
        assert_eq!(d.info.placements.iter().map(|p| p.object.as_str()).collect::<Vec<_>>(), ["A", "B"]);
        let s = &d.samples[0];
        assert_eq!((s.uncalibrated[0], s.calibrated[0], s.uncalibrated[1]), (10.0, 25.6, 0.0));
        let flagged = d.samples.iter().find(|s| s.frame.unwrap().frame == 5).unwrap();
        assert_eq!((flagged.flags[1], flagged.uncalibrated[1]), (2, 0.0));
        let seq = &d.info.sequences[0];
        assert_eq!(seq.frames, 11);
        assert!((seq.frame_rate_hz - 20.0).abs() < 1e-9, "{}", seq.frame_rate_hz);
        // The sender's clock as the script's: t = 1 s at the first frame, past the script's end (B).
        let late = Truth::Script { script, file: "s.json".into(), start_us: Some(0) };
        let d = import_recording(&dir, &late, &calibration(), 256.0).unwrap();
        assert!(d.samples.iter().all(|s| d.object_of(s) == "B"));
        // Saved and loaded back as a motion set.
        let out = dir.join("set");
        d.save_new(&out, &[&dir], false).unwrap();
        assert_eq!(Dataset::load(&out).unwrap().sequences().len(), 1);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn key_frames_are_interpolated_and_settings_are_refused_by_flag() {
        let dir = std::env::temp_dir().join(format!("ncasense-import-keys-{}", std::process::id()));
        recording(&dir);
        let labels = dir.join("labels");
        for (seq, x) in [(6u32, 0.0f32), (10, 40.0)] {
            std::fs::create_dir_all(labels.join(seq.to_string())).unwrap();
            std::fs::write(
                labels.join(format!("{seq}/center_of_mass_estimate.csv")),
                format!(",CAMERA\n0,{x}\n1,-5\n"),
            )
            .unwrap();
        }
        std::fs::create_dir_all(labels.join("notes")).unwrap();
        let settings = RecordingImport {
            recording: Some(dir.clone()),
            labels: Some(labels.clone()),
            object: Some("T".into()),
            calibration: None,
            codes_per_unit: 256.0,
            ..RecordingImport::default()
        };
        let e = settings.dataset().unwrap_err().to_string();
        assert!(e.contains("--recording-calibration"), "{e}");
        let truth = settings.truth().unwrap();
        let d = import_recording(&dir, &truth, &calibration(), 256.0).unwrap();
        let got: Vec<(u32, [f32; 2])> = d.samples.iter().map(|s| (s.frame.unwrap().frame, s.centre)).collect();
        // Live frames start at seq 3: seq 6..=10 are frames 3..=7.
        assert_eq!(got, [(3, [0.0, -5.0]), (4, [10.0, -5.0]), (5, [20.0, -5.0]), (6, [30.0, -5.0]), (7, [40.0, -5.0])]);
        let e = import_recording(&dir, &truth, &calibration(), 0.0).unwrap_err().to_string();
        assert!(e.contains("--recording-codes-per-unit 0"), "{e}");
        let no_object = RecordingImport { object: None, ..settings.clone() };
        assert!(no_object.truth().unwrap_err().to_string().contains("--object"));
        let neither = RecordingImport { labels: None, ..settings };
        assert!(neither.truth().unwrap_err().to_string().contains("--script FILE or --labels DIR"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}

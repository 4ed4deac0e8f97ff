//! The recorder hook of a live session: every frame written to disk as it arrives (the
//! [`Recorder`] of [`crate::record`]) and, for a labelled placement with calibrated readings,
//! the live frames after a settling time written as a one-placement data set.

use std::path::PathBuf;
use std::time::{SystemTime, UNIX_EPOCH};

use crate::protocol::Frame;
use crate::record::{DatasetRecorder, PlacementLabel, RecordError, Recorder, RecordingInfo};

/// What a live session records.
#[derive(Clone, Debug)]
pub struct RecordingConfig {
    /// Folder of `frames.csv` and `recording.json` (and `dataset/` with a label).
    pub dir: PathBuf,
    /// Where the frames come from, as the side-car states it.
    pub source: String,
    /// How readings are made, as the side-car states it.
    pub reading_scale: String,
    /// With a label: the placement on the board, written as a data set (needs calibrated
    /// readings).
    pub dataset: Option<DatasetConfig>,
}

/// The data set written from a labelled recording.
#[derive(Clone, Debug)]
pub struct DatasetConfig {
    /// What lies where on the board.
    pub label: PlacementLabel,
    /// Live frames (after the baseline) left out while the object is put down.
    pub settle_frames: u64,
    /// Where the frames came from, for the data set's side-car.
    pub note: String,
}

/// The open recording of a session.
pub(crate) struct SessionRecorder {
    frames: Recorder,
    dataset: Option<(DatasetRecorder, u64)>,
    baseline_written: bool,
    live_frames: u64,
}

impl SessionRecorder {
    /// Create the recording for `channels` coils of a `rows x cols` board; uncalibrated
    /// readings divide by `codes_per_unit` (for the data set's unit text).
    pub(crate) fn create(
        config: &RecordingConfig,
        rows: usize,
        cols: usize,
        codes_per_unit: f64,
    ) -> Result<Self, RecordError> {
        let dataset = match &config.dataset {
            None => None,
            Some(d) => {
                let object = match ncasense_board::objects::catalogue_object(&d.label.object) {
                    Some(o) => ncasense_data::ObjectInfo { name: o.name, mass_g: Some(o.mass_g), face: Some(o.face) },
                    None => ncasense_data::ObjectInfo { name: d.label.object.clone(), mass_g: None, face: None },
                };
                let unit = format!(
                    "LDC1614 codes relative to the baseline at the start (baseline - code), divided by {codes_per_unit}"
                );
                let recorder = DatasetRecorder::create(
                    &config.dir.join("dataset"),
                    ncasense_board::BoardGeometry { rows, cols, ..ncasense_board::BoardGeometry::PAPER },
                    &d.label,
                    object,
                    d.note.clone(),
                    unit,
                )?;
                Some((recorder, d.settle_frames))
            }
        };
        let info = RecordingInfo {
            version: 1,
            source: config.source.clone(),
            channels: rows * cols,
            reading_scale: config.reading_scale.clone(),
            started_unix_s: SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0),
            baseline: None,
        };
        let frames = Recorder::create(&config.dir, info)?;
        Ok(SessionRecorder { frames, dataset, baseline_written: false, live_frames: 0 })
    }

    /// Write one frame: `readings` (what the agents got) and `calibrated`/`uncalibrated`
    /// once the baseline is taken, the board's `mean` estimate with them.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn write(
        &mut self,
        frame: &Frame,
        host_ms: u64,
        baseline: Option<&[f64]>,
        readings: Option<&[f32]>,
        uncalibrated: Option<&[f32]>,
        calibrated: Option<&[f32]>,
        mean: [f32; 2],
    ) -> Result<(), RecordError> {
        if readings.is_some() {
            self.live_frames += 1;
            if let (Some((ds, settle)), Some(unc), Some(cal)) = (&mut self.dataset, uncalibrated, calibrated) {
                if self.live_frames > *settle {
                    ds.write(frame, unc, cal)?;
                }
            }
        }
        if !self.baseline_written {
            if let Some(b) = baseline {
                self.frames.set_baseline(b)?;
                self.baseline_written = true;
            }
        }
        self.frames.write(frame, host_ms, readings, readings.map(|_| mean))
    }

    /// A new baseline is being taken: write it when it is, and count the settling time anew.
    pub(crate) fn rebaseline(&mut self) {
        self.baseline_written = false;
        self.live_frames = 0;
    }

    /// Where the frames go, how many so far, and the data set's samples.
    pub(crate) fn progress(&self) -> RecordingProgress {
        RecordingProgress {
            dir: self.frames.dir().to_path_buf(),
            frames: self.frames.frames_written(),
            dataset_samples: self.dataset.as_ref().map(|(d, _)| d.samples_written()),
        }
    }
}

/// How far a recording has got.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct RecordingProgress {
    /// The recording's folder.
    pub dir: PathBuf,
    /// Frames written.
    pub frames: u64,
    /// Data-set samples written, when a label was given.
    pub dataset_samples: Option<u32>,
}

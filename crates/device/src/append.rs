//! Adding a labelled recording's placement to an existing data set (`ncasense live --record
//! --label ... --append-to DS`), so that a lab recording placement after placement grows one
//! set instead of keeping a set per recording.
//!
//! The set is checked before anything is recorded ([`check_append_target`]: it loads, it is of
//! the board being recorded, it holds both reading kinds as a labelled recording does) and is
//! only written once the recording has ended well ([`append_recording`], through
//! `ncasense_data::append_placements`: the new set is written beside the old one and renamed
//! into place). A recording that fails, or a process killed while recording, leaves the set as
//! it was: the recording's own data set (`<recording>/dataset`) is all that was written.

use std::fmt;
use std::path::{Path, PathBuf};

use ncasense_data::{append_placements, Dataset, DatasetError, MergeError, ReadingKind};

/// The folder of a labelled recording that holds its one-placement data set.
pub const RECORDING_DATASET_DIR: &str = "dataset";

/// Why a recording cannot be appended to a data set.
#[derive(Debug, thiserror::Error)]
pub enum AppendError {
    /// The data set to append to does not load.
    #[error("data set {}: {source}", dir.display())]
    Target {
        /// The data set's folder.
        dir: PathBuf,
        /// Why it does not load.
        source: Box<DatasetError>,
    },
    /// The data set is of another board than the one recorded.
    #[error(
        "data set {} is of a {set_rows} x {set_cols} board, the recording of a {rows} x {cols} board; only \
         placements of the same board are appended",
        dir.display()
    )]
    Board {
        /// The data set's folder.
        dir: PathBuf,
        /// Rows of the board recorded.
        rows: usize,
        /// Columns of the board recorded.
        cols: usize,
        /// Rows of the data set's board.
        set_rows: usize,
        /// Columns of the data set's board.
        set_cols: usize,
    },
    /// The data set lacks a reading kind that a labelled recording holds.
    #[error(
        "data set {} holds only {kinds:?} readings; a labelled recording holds calibrated and uncalibrated \
         readings, so it can only be appended to a set that holds both",
        dir.display()
    )]
    ReadingKinds {
        /// The data set's folder.
        dir: PathBuf,
        /// The kinds it holds.
        kinds: Vec<ReadingKind>,
    },
    /// The recording's own data set does not load.
    #[error("the recording's data set {}: {source}", dir.display())]
    Recording {
        /// The recording's data-set folder.
        dir: PathBuf,
        /// Why it does not load.
        source: Box<DatasetError>,
    },
    /// The recording holds no samples (it ended within the settling frames).
    #[error(
        "the recording's data set {} holds no samples (the recording ended before the baseline and the settling \
         frames were over); nothing to append",
        dir.display()
    )]
    NoSamples {
        /// The recording's data-set folder.
        dir: PathBuf,
    },
    /// The two sets do not combine, or the combined set could not be written.
    #[error("appending to {}: {source}", dir.display())]
    Merge {
        /// The data set's folder.
        dir: PathBuf,
        /// What the merge said.
        source: Box<MergeError>,
    },
}

/// Check, before recording, that the data set folder `dir` can take the placement of a
/// labelled recording of a `rows x cols` board.
pub fn check_append_target(dir: &Path, rows: usize, cols: usize) -> Result<(), AppendError> {
    let d = Dataset::load(dir).map_err(|e| AppendError::Target { dir: dir.to_path_buf(), source: Box::new(e) })?;
    let g = d.info.geometry;
    if (g.rows, g.cols) != (rows, cols) {
        return Err(AppendError::Board { dir: dir.to_path_buf(), rows, cols, set_rows: g.rows, set_cols: g.cols });
    }
    let kinds = d.reading_kinds();
    if !(kinds.contains(&ReadingKind::Calibrated) && kinds.contains(&ReadingKind::Uncalibrated)) {
        return Err(AppendError::ReadingKinds { dir: dir.to_path_buf(), kinds });
    }
    Ok(())
}

/// What [`append_recording`] did.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct AppendSummary {
    /// The recording whose placement was added.
    pub recording: PathBuf,
    /// The data set appended to.
    pub dir: PathBuf,
    /// Samples added.
    pub samples_added: usize,
    /// Placements in the set now.
    pub placements: usize,
    /// Samples in the set now.
    pub samples: usize,
}

impl fmt::Display for AppendSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "appended the placement of {} ({} samples) to {}: now {} placements, {} samples",
            self.recording.display(),
            self.samples_added,
            self.dir.display(),
            self.placements,
            self.samples
        )
    }
}

/// Append the placement of the labelled recording in the folder `recording` (its data set in
/// `recording/dataset`) to the data set folder `dir`, atomically; the placement's source
/// names the recording.
pub fn append_recording(recording: &Path, dir: &Path) -> Result<AppendSummary, AppendError> {
    let rec_dir = recording.join(RECORDING_DATASET_DIR);
    let new =
        Dataset::load(&rec_dir).map_err(|e| AppendError::Recording { dir: rec_dir.clone(), source: Box::new(e) })?;
    if new.samples.is_empty() {
        return Err(AppendError::NoSamples { dir: rec_dir });
    }
    let merged = append_placements(dir, &new, &recording.display().to_string())
        .map_err(|e| AppendError::Merge { dir: dir.to_path_buf(), source: Box::new(e) })?;
    Ok(AppendSummary {
        recording: recording.to_path_buf(),
        dir: dir.to_path_buf(),
        samples_added: new.samples.len(),
        placements: merged.info.placements.len(),
        samples: merged.samples.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::Frame;
    use crate::record::{DatasetRecorder, PlacementLabel};
    use ldc1614::{ChannelReading, ErrorFlags};
    use ncasense_board::testdir::TestDir;
    use ncasense_board::BoardGeometry;

    /// A labelled recording of `samples` frames at `label` in `dir/dataset`.
    fn record(dir: &Path, label: &str, samples: usize) {
        let label = PlacementLabel::parse(label).unwrap();
        let object = ncasense_data::ObjectInfo { name: label.object.clone(), mass_g: None, face: None };
        let mut rec = DatasetRecorder::create(
            &dir.join(RECORDING_DATASET_DIR),
            BoardGeometry::PAPER,
            &label,
            object,
            "test".into(),
            "codes/256".into(),
        )
        .unwrap();
        let frame = Frame {
            sequence: 0,
            timestamp_us: 0,
            channels: vec![ChannelReading { code: 1000, flags: ErrorFlags::NONE }; 16],
        };
        for i in 0..samples {
            rec.write(&frame, &[i as f32; 16], &[2.0 * i as f32; 16]).unwrap();
        }
    }

    fn files(dir: &Path) -> (Vec<u8>, Vec<u8>) {
        (std::fs::read(dir.join("dataset.json")).unwrap(), std::fs::read(dir.join("samples.csv")).unwrap())
    }

    #[test]
    fn a_recording_is_appended_and_a_bad_target_or_recording_changes_nothing() {
        let t = TestDir::new("device-append");
        let (r1, r2, empty) = (t.path().join("r1"), t.path().join("r2"), t.path().join("empty"));
        record(&r1, "B@10,-5", 3);
        record(&r2, "T@12,-4", 4);
        record(&empty, "T@0,0", 0);
        // The first recording's data set is the set grown.
        let ds = r1.join(RECORDING_DATASET_DIR);
        check_append_target(&ds, 4, 4).unwrap();
        let s = append_recording(&r2, &ds).unwrap();
        assert_eq!((s.samples_added, s.placements, s.samples), (4, 2, 7));
        assert!(s.to_string().starts_with(&format!("appended the placement of {}", r2.display())), "{s}");
        let back = Dataset::load(&ds).unwrap();
        assert_eq!(back.info.placements[1].x_mm, 12.0);
        assert!(back.info.placements[1].source.as_deref().unwrap().starts_with(&r2.display().to_string()));

        // Nothing recorded: refused, the set unchanged.
        let before = files(&ds);
        let e = append_recording(&empty, &ds).unwrap_err();
        assert!(matches!(e, AppendError::NoSamples { .. }) && e.to_string().contains("no samples"), "{e}");
        assert_eq!(files(&ds), before);
        // No recording there at all.
        let e = append_recording(&t.path().join("nothing"), &ds).unwrap_err();
        assert!(matches!(e, AppendError::Recording { .. }), "{e}");
        assert_eq!(files(&ds), before);

        // Targets: missing, of another board.
        let e = check_append_target(&t.path().join("none"), 4, 4).unwrap_err();
        assert!(matches!(e, AppendError::Target { .. }) && e.to_string().contains("none"), "{e}");
        let e = check_append_target(&ds, 8, 8).unwrap_err();
        assert!(e.to_string().contains("4 x 4 board") && e.to_string().contains("8 x 8"), "{e}");
    }
}

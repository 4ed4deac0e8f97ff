//! The motion trainer's input: runs of consecutive frames of moving objects, each frame's
//! readings with the true centre at that frame, taken from a data set of format version 2.

use ncasense_data::{Dataset, ReadingKind};

use super::MotionError;

/// One run of consecutive frames of one sequence.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameRun {
    /// The sequence id in the data set it came from.
    pub sequence: u32,
    /// The frame index of its first frame.
    pub first_frame: u32,
    /// Readings, `[frames][rows][cols]`.
    pub readings: Vec<f32>,
    /// True centre of each frame (board units, as [`TrainingData::targets`](crate::TrainingData)).
    pub centres: Vec<[f32; 2]>,
}

impl FrameRun {
    /// Frames in the run.
    pub fn frames(&self) -> usize {
        self.centres.len()
    }
}

/// Moving-object training data: runs of consecutive frames for one board size (a sequence is
/// cut where frames are missing, so every run steps one frame at a time).
#[derive(Clone, Debug, PartialEq)]
pub struct MotionData {
    /// Rows of the board.
    pub rows: usize,
    /// Columns of the board.
    pub cols: usize,
    /// The runs.
    pub runs: Vec<FrameRun>,
}

impl MotionData {
    /// Each sequence of `data` as runs of consecutive frames, the readings of `kind` (below
    /// `threshold` set to 0); refused when the set has no sequence or a number is not finite.
    pub fn from_dataset(data: &Dataset, kind: ReadingKind, threshold: Option<f32>) -> Result<Self, MotionError> {
        let (rows, cols) = (data.info.geometry.rows, data.info.geometry.cols);
        let mut runs: Vec<FrameRun> = Vec::new();
        for q in data.sequences() {
            let mut previous: Option<u32> = None;
            for &i in &q.samples {
                let s = &data.samples[i];
                let frame = s.frame.map_or(0, |f| f.frame);
                if previous.is_none_or(|p| frame != p + 1) {
                    runs.push(FrameRun {
                        sequence: q.id,
                        first_frame: frame,
                        readings: Vec::new(),
                        centres: Vec::new(),
                    });
                }
                previous = Some(frame);
                let run = runs.last_mut().expect("a run was just pushed");
                run.readings.extend(s.readings(kind).iter().map(|&v| {
                    if threshold.is_some_and(|t| v < t) {
                        0.0
                    } else {
                        v
                    }
                }));
                run.centres.push(s.centre);
            }
        }
        if runs.is_empty() {
            return Err(MotionError::NoSequences);
        }
        let d = MotionData { rows, cols, runs };
        d.validate()?;
        Ok(d)
    }

    /// Check sizes and that every number is finite.
    pub fn validate(&self) -> Result<(), MotionError> {
        let cells = ncasense_model::board_cells(self.rows, self.cols)
            .map_err(|e| MotionError::Data(crate::DataError::BoardTooLarge(e)))?;
        if self.runs.is_empty() {
            return Err(MotionError::NoSequences);
        }
        for (r, run) in self.runs.iter().enumerate() {
            if run.centres.is_empty() || run.readings.len() != run.frames() * cells {
                return Err(MotionError::RunLength { run: r, frames: run.frames(), cells, found: run.readings.len() });
            }
            let bad_reading = run.readings.iter().any(|v| !v.is_finite());
            if bad_reading || run.centres.iter().flatten().any(|v| !v.is_finite()) {
                return Err(MotionError::NotFinite { sequence: run.sequence });
            }
        }
        Ok(())
    }

    /// Cells of one board.
    pub fn cells(&self) -> usize {
        self.rows * self.cols
    }

    /// Frames in all runs.
    pub fn frames(&self) -> usize {
        self.runs.iter().map(FrameRun::frames).sum()
    }

    /// The readings of frame `frame` of run `run`, row-major.
    pub fn reading(&self, run: usize, frame: usize) -> &[f32] {
        let cells = self.cells();
        &self.runs[run].readings[frame * cells..(frame + 1) * cells]
    }
}

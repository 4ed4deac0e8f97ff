//! The trainer's input: sensor maps with their true centres, validated.

use serde::{Deserialize, Serialize};

/// Why a training data set was refused.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum DataError {
    /// The board has no cells.
    #[error("training data board is {rows} x {cols}; both must be at least 1")]
    EmptyBoard {
        /// Rows.
        rows: usize,
        /// Columns.
        cols: usize,
    },
    /// The board is past [`ncasense_model::MAX_BOARD_CELLS`] (or `rows * cols` overflows).
    #[error("training data: {0}")]
    BoardTooLarge(ncasense_model::BoardSizeError),
    /// No samples.
    #[error("training data has no samples")]
    NoSamples,
    /// `readings` does not hold `rows * cols` numbers per target.
    #[error("training data readings hold {found} numbers; {samples} samples of {rows} x {cols} need {expected}")]
    ReadingsLength {
        /// Samples (targets).
        samples: usize,
        /// Rows.
        rows: usize,
        /// Columns.
        cols: usize,
        /// `samples * rows * cols`.
        expected: usize,
        /// Given.
        found: usize,
    },
    /// A reading is NaN or infinite.
    #[error("training data sample {sample}, cell {cell} (row-major): reading {value} is not finite")]
    ReadingNotFinite {
        /// Sample index.
        sample: usize,
        /// Cell index within the sample, row-major.
        cell: usize,
        /// The value.
        value: f32,
    },
    /// A target is NaN or infinite.
    #[error("training data sample {sample}: target {value:?} is not finite")]
    TargetNotFinite {
        /// Sample index.
        sample: usize,
        /// The target.
        value: [f32; 2],
    },
    /// The data's board does not match what the model is trained on.
    #[error("training data is for {rows} x {cols} boards and one sensor channel; the model's layout has {sensor} sensor channels")]
    SensorChannels {
        /// Rows.
        rows: usize,
        /// Columns.
        cols: usize,
        /// Sensor channels of the model.
        sensor: usize,
    },
}

/// Sensor maps and their centres, for one board size.
///
/// `readings` holds `n * rows * cols` numbers, row-major per sample (one sensor channel);
/// `targets[i]` is sample `i`'s centre in board units: millimetres for the absolute variant,
/// tiles for the relative one, in the board frame of SPEC §1 (origin at the board centre,
/// `ncasense_agent::cell_position` with the model's pitch: 37.5 mm or 1 tile).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainingData {
    /// Rows of the board.
    pub rows: usize,
    /// Columns of the board.
    pub cols: usize,
    /// Readings, `[n][rows][cols]`.
    pub readings: Vec<f32>,
    /// Centres, `[n]`.
    pub targets: Vec<[f32; 2]>,
}

impl TrainingData {
    /// Build and validate.
    pub fn new(rows: usize, cols: usize, readings: Vec<f32>, targets: Vec<[f32; 2]>) -> Result<Self, DataError> {
        let d = TrainingData { rows, cols, readings, targets };
        d.validate()?;
        Ok(d)
    }

    /// Check sizes and that every number is finite.
    pub fn validate(&self) -> Result<(), DataError> {
        let (rows, cols) = (self.rows, self.cols);
        if rows == 0 || cols == 0 {
            return Err(DataError::EmptyBoard { rows, cols });
        }
        let cells = ncasense_model::board_cells(rows, cols).map_err(DataError::BoardTooLarge)?;
        let samples = self.targets.len();
        if samples == 0 {
            return Err(DataError::NoSamples);
        }
        // Overflow-safe: `samples * cells` past usize cannot match any length.
        let found = self.readings.len();
        match samples.checked_mul(cells) {
            Some(expected) if expected == found => {}
            expected => {
                let expected = expected.unwrap_or(usize::MAX);
                return Err(DataError::ReadingsLength { samples, rows, cols, expected, found });
            }
        }
        if let Some(i) = self.readings.iter().position(|v| !v.is_finite()) {
            return Err(DataError::ReadingNotFinite { sample: i / cells, cell: i % cells, value: self.readings[i] });
        }
        if let Some(i) = self.targets.iter().position(|t| !t[0].is_finite() || !t[1].is_finite()) {
            return Err(DataError::TargetNotFinite { sample: i, value: self.targets[i] });
        }
        Ok(())
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.targets.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.targets.is_empty()
    }

    /// Cells of one board.
    pub fn cells(&self) -> usize {
        self.rows * self.cols
    }

    /// Sample `i`'s readings, row-major.
    pub fn reading(&self, i: usize) -> &[f32] {
        &self.readings[i * self.cells()..(i + 1) * self.cells()]
    }
}

impl From<ncasense_data::TrainingArrays> for TrainingData {
    /// The data set module's arrays (readings in the kit's units, centres in mm), field for
    /// field; call [`TrainingData::validate`] before use.
    fn from(a: ncasense_data::TrainingArrays) -> Self {
        TrainingData { rows: a.rows, cols: a.cols, readings: a.readings, targets: a.targets }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_data_is_named() {
        let e = TrainingData::new(2, 2, vec![0.0; 7], vec![[0.0, 0.0]; 2]).unwrap_err();
        assert!(e.to_string().contains("7 numbers"), "{e}");
        let mut r = vec![0.0; 8];
        r[6] = f32::NAN;
        let e = TrainingData::new(2, 2, r, vec![[0.0, 0.0]; 2]).unwrap_err();
        assert!(matches!(e, DataError::ReadingNotFinite { sample: 1, cell: 2, .. }), "{e}");
        let e = TrainingData::new(2, 2, vec![0.0; 8], vec![[0.0, f32::INFINITY], [0.0, 0.0]]).unwrap_err();
        assert!(matches!(e, DataError::TargetNotFinite { sample: 0, .. }));
        assert!(TrainingData::new(2, 2, vec![], vec![]).is_err());
        assert!(TrainingData::new(0, 2, vec![], vec![[0.0; 2]]).is_err());
        // 2^60 + 1 rows of 16 wraps to 16 cells in release arithmetic: refused, not indexed.
        let e = TrainingData::new(1_152_921_504_606_846_977, 16, vec![1.0; 16], vec![[0.0; 2]]).unwrap_err();
        assert!(matches!(e, DataError::BoardTooLarge(_)), "{e}");
        assert!(e.to_string().contains("1152921504606846977 x 16") && e.to_string().contains("4194304"), "{e}");

        assert_eq!(TrainingData::new(2, 2, vec![1.0; 8], vec![[0.0; 2]; 2]).unwrap().reading(1), &[1.0; 4]);
    }
}

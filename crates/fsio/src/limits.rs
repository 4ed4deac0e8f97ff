//! The largest file each loader reads, by kind. A limit is a guard against a runaway input (a
//! wrong path, a FIFO, `/dev/zero`, a file that is not what it says), not a quota: each is
//! chosen one to three orders of magnitude above the largest real file of its kind, and
//! small enough that the loader's memory (the bytes plus what it parses them into) stays well
//! inside a laptop's.

use std::path::Path;

use crate::read::{read_limited_as, read_to_string_limited_as, ReadError};

/// The largest size of one kind of file, with the kind's name for messages.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FileLimit {
    /// The kind of file, in words ("model file", "data set samples file").
    pub what: &'static str,
    /// The largest size accepted, bytes.
    pub max_bytes: u64,
}

impl FileLimit {
    /// Read the file whole, refusing it past [`FileLimit::max_bytes`].
    pub fn read(&self, path: &Path) -> Result<Vec<u8>, ReadError> {
        read_limited_as(path, self.max_bytes, Some(self.what))
    }

    /// Read the file whole as UTF-8 text, refusing it past [`FileLimit::max_bytes`].
    pub fn read_to_string(&self, path: &Path) -> Result<String, ReadError> {
        read_to_string_limited_as(path, self.max_bytes, Some(self.what))
    }
}

const MIB: u64 = 1 << 20;
const GIB: u64 = 1 << 30;

/// An NCA weight file (safetensors). The paper's models hold a few thousand weights (tens of
/// KiB); the largest configuration the trainer accepts is well under 10 MiB.
pub const MODEL_FILE: FileLimit = FileLimit { what: "model file", max_bytes: 256 * MIB };

/// A baseline CNN weight file (safetensors). The paper's CNN is about 1 MiB of f32 weights.
pub const CNN_FILE: FileLimit = FileLimit { what: "CNN model file", max_bytes: 256 * MIB };

/// A readings file for inference (text, one frame of coil readings per line, or standard
/// input). A frame of 16 coils is about 200 bytes: 256 MiB holds more than 15 hours at 20 Hz.
pub const READINGS_FILE: FileLimit = FileLimit { what: "readings file", max_bytes: 256 * MIB };

/// A data set's `samples.csv`. The paper's data set (9 objects, about 900 placements of 50
/// samples) is about 30 MiB; 1 GiB holds thirty times that, and parsing it stays under about
/// 10 GiB of memory.
pub const DATASET_SAMPLES: FileLimit = FileLimit { what: "data set samples file", max_bytes: GIB };

/// A data set's `dataset.json` side-car: one entry per placement (about 250 bytes each), so
/// the paper's is about 250 KiB.
pub const DATASET_INFO: FileLimit = FileLimit { what: "data set side-car", max_bytes: 64 * MIB };

/// A training-arrays JSON file (`{"rows", "cols", "readings", "targets"}`): the same readings
/// as a data set's samples, so the same limit.
pub const TRAINING_ARRAYS: FileLimit = FileLimit { what: "training arrays file", max_bytes: GIB };

/// One CSV of a reference-kit placement folder (centre, calibrated or uncalibrated readings
/// of one placement: the kit's are a few hundred KiB).
pub const KIT_CSV: FileLimit = FileLimit { what: "kit CSV file", max_bytes: 256 * MIB };

/// Twin parameters JSON (`--params`): a few dozen numbers, under 2 KiB.
pub const TWIN_PARAMETERS: FileLimit = FileLimit { what: "twin parameters file", max_bytes: 16 * MIB };

/// A calibration JSON: one polynomial per coil, a few KiB.
pub const CALIBRATION: FileLimit = FileLimit { what: "calibration file", max_bytes: 16 * MIB };

/// An indentation-records CSV (a calibration run: one row per load step and coil; the paper's
/// run is under 1 MiB).
pub const CALIBRATION_RECORDS: FileLimit = FileLimit { what: "calibration records file", max_bytes: 256 * MIB };

/// A user objects JSON (`--objects-file`): a few faces of a few dozen vertices.
pub const OBJECTS: FileLimit = FileLimit { what: "objects file", max_bytes: 16 * MIB };

/// A capture of a board's byte stream (`device decode`). The board sends about 2 KiB a second
/// at 20 Hz, so 256 MiB is more than a day and a half of capture.
pub const CAPTURE: FileLimit = FileLimit { what: "capture file", max_bytes: 256 * MIB };

/// A motion script (`device simulate --script`): a JSON list of placements, a few KiB.
pub const MOTION_SCRIPT: FileLimit = FileLimit { what: "motion script", max_bytes: 16 * MIB };

/// A photo of a placement (`vision`, PNG or JPEG). A camera's photo is a few MiB; the decoder's
/// own limits (pixels and allocation) are `ncasense_vision::label::photo_limits`.
pub const PHOTO: FileLimit = FileLimit { what: "photo", max_bytes: 256 * MIB };

/// Every limit, for documentation and tests.
pub const ALL: &[FileLimit] = &[
    MODEL_FILE,
    CNN_FILE,
    READINGS_FILE,
    DATASET_SAMPLES,
    DATASET_INFO,
    TRAINING_ARRAYS,
    KIT_CSV,
    TWIN_PARAMETERS,
    CALIBRATION,
    CALIBRATION_RECORDS,
    OBJECTS,
    CAPTURE,
    MOTION_SCRIPT,
    PHOTO,
];

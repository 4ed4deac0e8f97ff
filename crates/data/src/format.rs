//! The on-disk format: a folder holding `dataset.json` (the [`DatasetInfo`] side-car) and
//! `samples.csv`, one row per sample:
//!
//! `object,placement,sample,x_mm,y_mm,raw_0..raw_{n-1},unc_0..unc_{n-1},cal_0..cal_{n-1},flags`
//!
//! with the coils row-major; `raw_k` empty when no codes were recorded (imported kit data);
//! `flags` empty when every coil is clean, else `coil:hex` pairs joined by `;` (LDC1614 error
//! bits, `board::ldc_codes::FLAG_*`). Full description: `docs/dataset-format.md`.
//!
//! Version 2 adds sequences of a moving object: when `dataset.json` lists `sequences`, each
//! row ends with two more columns, `...,flags,sequence,frame` (both empty for a sample that
//! belongs to no sequence), and `x_mm,y_mm` are the true centre at that frame. A data set
//! without sequences is written exactly as in version 1 but for the version number, and files
//! of version 1 still load.

use super::{Dataset, DatasetError, DatasetInfo, Sample, SequenceFrame};
use ncasense_board::csv::{parse_csv, parse_number};
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;

/// Name of the side-car file.
pub const INFO_FILE: &str = "dataset.json";
/// Name of the samples file.
pub const SAMPLES_FILE: &str = "samples.csv";
/// The format version this code writes (it reads this one and every earlier one).
pub const FORMAT_VERSION: u32 = 2;
/// The oldest format version this code reads.
pub const OLDEST_FORMAT_VERSION: u32 = 1;

/// What a value that is finite as f64 but not as f32 is told.
pub(crate) const F32_RANGE_MESSAGE: &str =
    "is outside the range a data set stores (f32: magnitude at most 3.4e38); it would read back as infinity";

/// `v` as f32 when it stays finite.
pub(crate) fn finite_f32(v: f64) -> Option<f32> {
    let x = v as f32;
    x.is_finite().then_some(x)
}

/// The header of `samples.csv` for `n` coils, with the `sequence,frame` columns of version 2
/// when `sequences`.
pub fn header(n: usize, sequences: bool) -> String {
    let mut h = String::from("object,placement,sample,x_mm,y_mm");
    for prefix in ["raw", "unc", "cal"] {
        for k in 0..n {
            let _ = write!(h, ",{prefix}_{k}");
        }
    }
    h.push_str(",flags");
    if sequences {
        h.push_str(",sequence,frame");
    }
    h
}

/// Encode per-coil flags as `coil:hex;...` ("" when all clean).
pub fn encode_flags(flags: &[u8]) -> String {
    flags.iter().enumerate().filter(|(_, f)| **f != 0).map(|(k, f)| format!("{k}:{f:x}")).collect::<Vec<_>>().join(";")
}

/// Why a `flags` field is not [`encode_flags`]'s `coil:hex;...`.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum FlagsError {
    /// An entry without the `:` between coil and flags.
    #[error("flags entry {0:?} is not coil:hex")]
    NotCoilHex(String),
    /// The coil is not a whole number.
    #[error("flags entry {0:?}: bad coil index")]
    BadCoil(String),
    /// The flags are not a hexadecimal byte.
    #[error("flags entry {0:?}: bad hex flags")]
    BadHex(String),
    /// The coil is past the board's coils.
    #[error("flags entry {entry:?}: coil {coil} not in 0..{coils}")]
    CoilOutOfRange {
        /// The entry as written.
        entry: String,
        /// The coil it names.
        coil: usize,
        /// Coils of the board.
        coils: usize,
    },
}

/// Decode [`encode_flags`] for `n` coils.
pub fn decode_flags(s: &str, n: usize) -> Result<Vec<u8>, FlagsError> {
    let mut out = vec![0u8; n];
    if s.is_empty() {
        return Ok(out);
    }
    for part in s.split(';') {
        let (c, f) = part.split_once(':').ok_or_else(|| FlagsError::NotCoilHex(part.into()))?;
        let c: usize = c.trim().parse().map_err(|_| FlagsError::BadCoil(part.into()))?;
        let f = u8::from_str_radix(f.trim(), 16).map_err(|_| FlagsError::BadHex(part.into()))?;
        if c >= n {
            return Err(FlagsError::CoilOutOfRange { entry: part.into(), coil: c, coils: n });
        }
        out[c] = f;
    }
    Ok(out)
}

/// Check, before any work, that a data set may be written to `dir`: `dir` is none of `inputs`
/// nor a folder holding one (canonical paths), and nothing but an empty folder lies there
/// unless `force`; even with `force` only a data set folder (one holding `dataset.json`) is
/// replaced, never another folder or a file.
pub fn check_output(dir: &Path, inputs: &[&Path], force: bool) -> Result<(), DatasetError> {
    ncasense_fsio::check_output(dir, inputs, force)?;
    let occupied = match std::fs::symlink_metadata(dir) {
        Err(_) => false,
        Ok(m) if m.is_dir() => std::fs::read_dir(dir).map_or(true, |mut d| d.next().is_some()),
        Ok(_) => true,
    };
    if occupied && !dir.join(INFO_FILE).is_file() {
        return Err(DatasetError::Invalid(format!(
            "{} is not a data set folder (it holds no {INFO_FILE}): not replaced, even with --force",
            dir.display()
        )));
    }
    Ok(())
}

impl Dataset {
    /// Write the data set as the new folder `dir`, safely: [`check_output`] first (never onto
    /// one of `inputs`; an existing data set replaced only with `force`), then written into a
    /// temporary sibling folder, loaded back there with [`Dataset::load`] (what is written is
    /// what every later command can read), synced and renamed into place. An interrupted or
    /// refused write leaves what was at `dir` as it was.
    pub fn save_new(&self, dir: &Path, inputs: &[&Path], force: bool) -> Result<(), DatasetError> {
        check_output(dir, inputs, force)?;
        let temp = ncasense_fsio::AtomicDir::create(dir, inputs, force)?;
        self.save(temp.path())?;
        Dataset::load(temp.path()).map_err(|e| {
            DatasetError::Invalid(format!("refusing to write {}: the data set would not load back: {e}", dir.display()))
        })?;
        temp.commit()?;
        Ok(())
    }

    /// Write the data set into folder `dir` (created if needed), in place: files of the same
    /// names are overwritten. Commands writing a user's output use [`Dataset::save_new`].
    pub fn save(&self, dir: &Path) -> Result<(), DatasetError> {
        self.validate()?;
        std::fs::create_dir_all(dir).map_err(|e| DatasetError::Io { path: dir.into(), source: e })?;
        let info_path = dir.join(INFO_FILE);
        let json = serde_json::to_string_pretty(&self.info)
            .map_err(|e| DatasetError::Json { path: info_path.clone(), message: e.to_string() })?;
        std::fs::write(&info_path, json).map_err(|e| DatasetError::Io { path: info_path, source: e })?;
        let path = dir.join(SAMPLES_FILE);
        let io = |e| DatasetError::Io { path: path.clone(), source: e };
        let file = std::fs::File::create(&path).map_err(io)?;
        let mut w = std::io::BufWriter::new(file);
        let n = self.coils();
        let sequences = !self.info.sequences.is_empty();
        writeln!(w, "{}", header(n, sequences)).map_err(io)?;
        let mut line = String::with_capacity(512);
        for s in &self.samples {
            line.clear();
            let _ = write!(line, "{},{},{},{},{}", self.object_of(s), s.placement, s.index, s.centre[0], s.centre[1]);
            match &s.raw {
                Some(raw) => raw.iter().for_each(|c| {
                    let _ = write!(line, ",{c}");
                }),
                None => (0..n).for_each(|_| line.push(',')),
            }
            for v in s.uncalibrated.iter().chain(&s.calibrated) {
                let _ = write!(line, ",{v}");
            }
            line.push(',');
            line.push_str(&encode_flags(&s.flags));
            match (sequences, s.frame) {
                (false, _) => {}
                (true, None) => line.push_str(",,"),
                (true, Some(f)) => {
                    let _ = write!(line, ",{},{}", f.sequence, f.frame);
                }
            }
            writeln!(w, "{line}").map_err(io)?;
        }
        w.flush().map_err(io)
    }

    /// Read a data set folder written by [`Dataset::save`]; names the file, line and column
    /// of anything malformed.
    pub fn load(dir: &Path) -> Result<Dataset, DatasetError> {
        let info_path = dir.join(INFO_FILE);
        let text = ncasense_fsio::limits::DATASET_INFO.read_to_string(&info_path)?;
        let info: DatasetInfo = serde_json::from_str(&text)
            .map_err(|e| DatasetError::Json { path: info_path.clone(), message: e.to_string() })?;
        if !(OLDEST_FORMAT_VERSION..=FORMAT_VERSION).contains(&info.format_version) {
            return Err(DatasetError::Json {
                path: info_path,
                message: format!(
                    "format_version {} is not one this build reads ({OLDEST_FORMAT_VERSION}..={FORMAT_VERSION})",
                    info.format_version
                ),
            });
        }
        if info.format_version < 2 && !info.sequences.is_empty() {
            return Err(DatasetError::Json {
                path: info_path,
                message: format!("format_version {} has no sequences; they came with version 2", info.format_version),
            });
        }
        let sequences = !info.sequences.is_empty();
        // Before anything is sized from it: at most `MAX_COILS` coils, counted without overflow.
        info.geometry
            .validate()
            .map_err(|e| DatasetError::Json { path: info_path.clone(), message: format!("geometry: {e}") })?;
        let n = info.geometry.coils();
        let path = dir.join(SAMPLES_FILE);
        let text = ncasense_fsio::limits::DATASET_SAMPLES.read_to_string(&path)?;
        let err = |line: usize, message: String| DatasetError::Csv { path: path.clone(), line, message };
        let table = parse_csv(&text).map_err(|e| err(e.line(), e.to_string()))?;
        let expected: Vec<String> = header(n, sequences).split(',').map(str::to_string).collect();
        if table.header != expected {
            return Err(err(
                1,
                format!("header does not match a {n}-coil data set: expected {}", header(n, sequences)),
            ));
        }
        let cols = expected.len();
        let mut samples = Vec::with_capacity(table.rows.len());
        for (line, f) in &table.rows {
            if f.len() != cols {
                return Err(err(*line, format!("{} fields, expected {cols}", f.len())));
            }
            // Stored as f32: a finite f64 past f32's range would load as infinity.
            let num = |i: usize| {
                let v = parse_number(&f[i], &expected[i]).map_err(|e| err(*line, e.to_string()))?;
                finite_f32(v).ok_or_else(|| err(*line, format!("column {:?}: {}", expected[i], F32_RANGE_MESSAGE)))
            };
            let whole = |i: usize| -> Result<u32, DatasetError> {
                f[i].parse::<u32>()
                    .map_err(|_| err(*line, format!("column {:?}: {:?} is not a whole number", expected[i], f[i])))
            };
            let placement = whole(1)?;
            let p = info.placements.get(placement as usize).ok_or_else(|| {
                err(*line, format!("placement {placement} is not among the {} in {INFO_FILE}", info.placements.len()))
            })?;
            if p.object != f[0] {
                return Err(err(*line, format!("object {:?} but placement {placement} holds {:?}", f[0], p.object)));
            }
            let raw_empty = f[5..5 + n].iter().all(|v| v.is_empty());
            let raw = if raw_empty { None } else { Some((0..n).map(|k| whole(5 + k)).collect::<Result<Vec<_>, _>>()?) };
            let unc = (0..n).map(|k| num(5 + n + k)).collect::<Result<Vec<_>, _>>()?;
            let cal = (0..n).map(|k| num(5 + 2 * n + k)).collect::<Result<Vec<_>, _>>()?;
            let flags = decode_flags(&f[5 + 3 * n], n).map_err(|m| err(*line, format!("column \"flags\": {m}")))?;
            let frame =
                match (sequences, f.get(6 + 3 * n).map(String::is_empty), f.get(7 + 3 * n).map(String::is_empty)) {
                    (true, Some(false), Some(false)) => {
                        Some(SequenceFrame { sequence: whole(6 + 3 * n)?, frame: whole(7 + 3 * n)? })
                    }
                    (true, Some(true), Some(true)) | (false, _, _) => None,
                    _ => return Err(err(*line, "columns \"sequence\" and \"frame\": give both or neither".into())),
                };
            samples.push(Sample {
                placement,
                index: whole(2)?,
                centre: [num(3)?, num(4)?],
                raw,
                uncalibrated: unc,
                calibrated: cal,
                flags,
                frame,
            });
        }
        let d = Dataset { info, samples };
        d.validate().map_err(|e| DatasetError::Json { path: dir.join(INFO_FILE), message: e.to_string() })?;
        Ok(d)
    }
}

#[cfg(test)]
mod tests {
    use super::super::{DatasetSource, ObjectInfo, PlacementInfo, SequenceInfo, SequenceMotion};
    use super::*;
    use ncasense_board::testdir::TestDir;
    use ncasense_board::BoardGeometry;

    pub(crate) fn tiny() -> Dataset {
        let info = DatasetInfo {
            format_version: FORMAT_VERSION,
            geometry: BoardGeometry { rows: 1, cols: 2, ..BoardGeometry::PAPER },
            source: DatasetSource::Kit { root: "x".into() },
            objects: vec![ObjectInfo { name: "T".into(), mass_g: Some(72.0), face: None }],
            placements: vec![PlacementInfo {
                id: 0,
                object: "T".into(),
                x_mm: 1.5,
                y_mm: -2.0,
                rotation_deg: None,
                source: None,
                parent_id: None,
            }],
            calibrated_unit: "g".into(),
            uncalibrated_unit: "codes/256".into(),
            threshold: None,
            notes: vec![],
            sequences: vec![],
        };
        let s = |i: u32, raw: Option<Vec<u32>>| Sample {
            placement: 0,
            index: i,
            centre: [1.5, -2.0],
            raw,
            uncalibrated: vec![0.25, -1.0],
            calibrated: vec![10.5, 0.0],
            flags: vec![0, 0xA],
            frame: None,
        };
        Dataset { info, samples: vec![s(0, Some(vec![25_000_000, 7])), s(1, None)] }
    }

    #[test]
    fn round_trip() {
        let dir = TestDir::new("format_rt");
        let d = tiny();
        d.save(dir.path()).unwrap();
        assert_eq!(Dataset::load(dir.path()).unwrap(), d);
        let text = std::fs::read_to_string(dir.path().join(SAMPLES_FILE)).unwrap();
        assert!(text.starts_with(&format!("{}\n", header(2, false))), "no sequence columns: {text}");
    }

    pub(crate) fn tiny_sequence() -> Dataset {
        let mut d = tiny();
        d.info.sequences = vec![SequenceInfo {
            id: 0,
            frame_rate_hz: 20.0,
            frames: 3,
            motion: SequenceMotion::Recorded { note: "by hand".into() },
            parent_id: None,
        }];
        d.samples[0].frame = Some(SequenceFrame { sequence: 0, frame: 0 });
        d.samples[1].frame = Some(SequenceFrame { sequence: 0, frame: 2 });
        d.samples[1].centre = [4.0, -2.5];
        let mut still = d.samples[0].clone();
        still.index = 2;
        still.frame = None;
        d.samples.push(still);
        d
    }

    #[test]
    fn sequences_round_trip_with_their_columns() {
        let dir = TestDir::new("format_seq");
        let d = tiny_sequence();
        d.save(dir.path()).unwrap();
        assert_eq!(Dataset::load(dir.path()).unwrap(), d);
        let p = dir.path().join(SAMPLES_FILE);
        let text = std::fs::read_to_string(&p).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], header(2, true));
        assert!(lines[1].ends_with(",1:a,0,0") && lines[2].ends_with(",1:a,0,2") && lines[3].ends_with(",1:a,,"));
        // One of the two given: refused naming the line.
        std::fs::write(&p, text.replacen(",1:a,0,2", ",1:a,0,", 1)).unwrap();
        let e = Dataset::load(dir.path()).unwrap_err().to_string();
        assert!(e.contains("samples.csv:3") && e.contains("give both or neither"), "{e}");
        // A frame past the sequence's frames is refused.
        std::fs::write(&p, text.replacen(",1:a,0,2", ",1:a,0,3", 1)).unwrap();
        let e = Dataset::load(dir.path()).unwrap_err().to_string();
        assert!(e.contains("frame 3 of sequence 0"), "{e}");
        // Sequences in a version-1 side-car are refused.
        std::fs::write(&p, &text).unwrap();
        let info = dir.path().join(INFO_FILE);
        let json = std::fs::read_to_string(&info).unwrap();
        std::fs::write(&info, json.replacen("\"format_version\": 2", "\"format_version\": 1", 1)).unwrap();
        let e = Dataset::load(dir.path()).unwrap_err().to_string();
        assert!(e.contains("format_version 1 has no sequences"), "{e}");
        std::fs::write(&info, json.replacen("\"format_version\": 2", "\"format_version\": 3", 1)).unwrap();
        let e = Dataset::load(dir.path()).unwrap_err().to_string();
        assert!(e.contains("format_version 3 is not one this build reads (1..=2)"), "{e}");
    }

    /// A folder as version 1 wrote it (side-car without sequences, version 1) still loads.
    #[test]
    fn a_version_1_folder_loads() {
        let dir = TestDir::new("format_v1");
        let json = r#"{
  "format_version": 1,
  "geometry": GEOMETRY,
  "source": {"kind": "kit", "root": "x"},
  "objects": [{"name": "T", "mass_g": 72.0, "face": null}],
  "placements": [{"id": 0, "object": "T", "x_mm": 1.5, "y_mm": -2.0, "rotation_deg": null, "source": null}],
  "calibrated_unit": "g",
  "uncalibrated_unit": "codes/256",
  "threshold": null,
  "notes": []
}"#;
        let geometry = serde_json::to_string(&tiny().info.geometry).unwrap();
        std::fs::write(dir.path().join(INFO_FILE), json.replace("GEOMETRY", &geometry)).unwrap();
        let csv = "object,placement,sample,x_mm,y_mm,raw_0,raw_1,unc_0,unc_1,cal_0,cal_1,flags\n\
                   T,0,0,1.5,-2,25000000,7,0.25,-1,10.5,0,1:a\n\
                   T,0,1,1.5,-2,,,0.25,-1,10.5,0,1:a\n";
        std::fs::write(dir.path().join(SAMPLES_FILE), csv).unwrap();
        let d = Dataset::load(dir.path()).unwrap();
        let mut expected = tiny();
        expected.info.format_version = 1;
        assert_eq!(d, expected);
        // Written again, it is a version-2 file that reads back the same samples.
        let again = TestDir::new("format_v1_again");
        let mut d2 = d.clone();
        d2.info.format_version = FORMAT_VERSION;
        d2.save(again.path()).unwrap();
        assert_eq!(Dataset::load(again.path()).unwrap().samples, d.samples);
    }

    #[test]
    fn malformed_rows_name_the_line() {
        let dir = TestDir::new("format_bad");
        tiny().save(dir.path()).unwrap();
        let p = dir.path().join(SAMPLES_FILE);
        let text = std::fs::read_to_string(&p).unwrap();
        let bad = text.replacen("10.5", "ten", 1);
        std::fs::write(&p, bad).unwrap();
        let e = Dataset::load(dir.path()).unwrap_err().to_string();
        assert!(e.contains("samples.csv:2") && e.contains("cal_0"), "{e}");
        std::fs::write(&p, text.replace(",1:a", ",9:a")).unwrap();
        assert!(Dataset::load(dir.path()).is_err());
    }

    #[test]
    fn values_past_f32_and_unknown_side_car_keys_are_refused() {
        let dir = TestDir::new("format_f32");
        tiny().save(dir.path()).unwrap();
        let p = dir.path().join(SAMPLES_FILE);
        let text = std::fs::read_to_string(&p).unwrap();
        std::fs::write(&p, text.replacen("10.5", "1e39", 1)).unwrap();
        let e = Dataset::load(dir.path()).unwrap_err().to_string();
        assert!(e.contains("samples.csv:2") && e.contains("cal_0") && e.contains("f32"), "{e}");
        std::fs::write(&p, text).unwrap();
        let info = dir.path().join(INFO_FILE);
        let json = std::fs::read_to_string(&info).unwrap();
        std::fs::write(&info, json.replacen("\"notes\"", "\"notez\": [], \"notes\"", 1)).unwrap();
        let e = Dataset::load(dir.path()).unwrap_err().to_string();
        assert!(e.contains("dataset.json") && e.contains("unknown field `notez`"), "{e}");
    }

    #[test]
    fn a_geometry_past_max_coils_is_refused_before_samples_are_read() {
        let dir = TestDir::new("format_geometry");
        tiny().save(dir.path()).unwrap();
        let info = dir.path().join(INFO_FILE);
        let json = std::fs::read_to_string(&info).unwrap();
        assert!(json.contains("\"rows\": 1,"), "{json}");
        // rows * cols overflows usize; 2e8 coils would build a header of gigabytes.
        for (rows, product) in [("18446744073709551615", "18446744073709551615 x 2"), ("100000000", "100000000 x 2")] {
            std::fs::write(&info, json.replacen("\"rows\": 1,", &format!("\"rows\": {rows},"), 1)).unwrap();
            let e = Dataset::load(dir.path()).unwrap_err().to_string();
            assert!(e.contains("dataset.json") && e.contains(product) && e.contains("rows * cols <= 4194304"), "{e}");
        }
        std::fs::write(&info, json.replacen("\"rows\": 1,", "\"rows\": 0,", 1)).unwrap();
        let e = Dataset::load(dir.path()).unwrap_err().to_string();
        assert!(e.contains("dataset.json: geometry: board needs at least 1 row"), "{e}");
    }

    #[test]
    fn save_new_refuses_inputs_and_existing_sets_without_force() {
        let root = TestDir::new("format_save_new");
        let a = root.path().join("a");
        let d = tiny();
        d.save_new(&a, &[], false).unwrap();
        assert_eq!(Dataset::load(&a).unwrap(), d);
        let e = d.save_new(&a, &[], false).unwrap_err().to_string();
        assert!(e.contains("already exists") && e.contains("--force"), "{e}");
        let e = d.save_new(&a, &[&a], true).unwrap_err().to_string();
        assert!(e.contains("onto the input"), "{e}");
        let mut smaller = d.clone();
        smaller.samples.truncate(1);
        smaller.save_new(&a, &[], true).unwrap();
        assert_eq!(Dataset::load(&a).unwrap(), smaller);
        let other = root.path().join("not_a_set");
        std::fs::create_dir(&other).unwrap();
        std::fs::write(other.join("keep.txt"), "mine").unwrap();
        let e = d.save_new(&other, &[], true).unwrap_err().to_string();
        assert!(e.contains("not a data set folder"), "{e}");
        assert_eq!(std::fs::read_to_string(other.join("keep.txt")).unwrap(), "mine");
        let mut bad = d.clone();
        bad.samples[0].calibrated[0] = f32::INFINITY;
        assert!(bad.save_new(&root.path().join("bad"), &[], false).is_err());
        assert!(!root.path().join("bad").exists());
        let names: Vec<_> = std::fs::read_dir(root.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names.len(), 2, "no temporary folder left: {names:?}");
    }

    #[test]
    fn huge_files_are_refused_naming_the_limit() {
        let dir = TestDir::new("format_huge");
        tiny().save(dir.path()).unwrap();
        std::fs::remove_file(dir.path().join(SAMPLES_FILE)).unwrap();
        std::os::unix::fs::symlink("/dev/zero", dir.path().join(SAMPLES_FILE)).unwrap();
        let e = Dataset::load(dir.path()).unwrap_err().to_string();
        assert!(e.contains("samples.csv") && e.contains("1 GiB limit for data set samples file"), "{e}");
    }

    #[test]
    fn flags_codec() {
        assert_eq!(encode_flags(&[0, 2, 0, 0x10]), "1:2;3:10");
        assert_eq!(decode_flags("1:2;3:10", 4).unwrap(), vec![0, 2, 0, 0x10]);
        assert_eq!(decode_flags("7:1", 4).unwrap_err().to_string(), "flags entry \"7:1\": coil 7 not in 0..4");
        assert!(decode_flags("x", 4).is_err());
    }
}

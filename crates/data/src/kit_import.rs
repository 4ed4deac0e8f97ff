//! Import of the reference kit's recordings as they lie on disk (SPEC §2): one folder per
//! placement (a folder with files and no sub-folders; a folder holding both files and
//! sub-folders is a problem, reported like a malformed placement), the object named by the 4th character
//! from the end of the folder's path, and in it
//! - `center_of_mass_estimate.csv`: a `CAMERA` column holding the centre's x then y, mm;
//! - `calibrated_sensor_data_all_recordings.csv`: grams per coil;
//! - `uncalibrated_sensor_data.csv`: raw, baseline-relative readings per coil;
//!
//! each readings file with a header row, a first index/time column and then one column per
//! coil (row-major), one row per sample. A placement folder with a missing or malformed file
//! is reported by path and line; [`ImportPolicy`] says whether it is skipped (and listed in
//! the [`ImportReport`]) or the import refused. Nothing is dropped silently.
//!
//! Row order: the kit's readings put coil row 0 at the *top* (+y) of its camera frame, while
//! SPEC §1 (and the board twin, and every model trained here on twin data) puts row 0 at −y;
//! the centres are in the same frame either way. [`KitImportOptions::flip_rows`] reverses the
//! rows of every reading on import, so the imported data set follows SPEC §1 (for models
//! trained in the SPEC order); without it the readings keep the kit's order (for the kit's own
//! models). The data set's notes say which.

use super::format::{finite_f32, F32_RANGE_MESSAGE, FORMAT_VERSION};
use super::{Dataset, DatasetError, DatasetInfo, DatasetSource, ObjectInfo, PlacementInfo, Sample};
use ncasense_agent::flip_rows;
use ncasense_board::csv::{parse_csv, parse_number, CsvTable};
use ncasense_board::objects::catalogue_object;
use ncasense_board::BoardGeometry;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// The centre file's name.
pub const CENTRE_FILE: &str = "center_of_mass_estimate.csv";
/// The calibrated readings file's name.
pub const CALIBRATED_FILE: &str = "calibrated_sensor_data_all_recordings.csv";
/// The uncalibrated readings file's name.
pub const UNCALIBRATED_FILE: &str = "uncalibrated_sensor_data.csv";

/// What to do with a placement folder that cannot be read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImportPolicy {
    /// Skip it and list the problem in the report.
    Skip,
    /// Stop the import with the problem as the error.
    Refuse,
}

/// How to import the kit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct KitImportOptions {
    /// What to do with a placement folder that cannot be read.
    pub policy: ImportPolicy,
    /// Reverse the order of each reading's coil rows (kit order, row 0 at +y, to SPEC §1's,
    /// row 0 at −y); see the module docs.
    pub flip_rows: bool,
}

impl KitImportOptions {
    /// Readings in the kit's own row order, with this policy.
    pub fn new(policy: ImportPolicy) -> Self {
        KitImportOptions { policy, flip_rows: false }
    }
}

/// One problem found in the kit.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ImportProblem {
    /// The file (or folder).
    pub path: PathBuf,
    /// 1-based line, where one applies.
    pub line: Option<usize>,
    /// What is wrong.
    pub message: String,
}

impl std::fmt::Display for ImportProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.line {
            Some(l) => write!(f, "{}:{l}: {}", self.path.display(), self.message),
            None => write!(f, "{}: {}", self.path.display(), self.message),
        }
    }
}

/// What an import did.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ImportReport {
    /// Placement folders imported.
    pub placements: usize,
    /// Samples imported.
    pub samples: usize,
    /// Folders skipped, with why.
    pub skipped: Vec<ImportProblem>,
}

/// Leaf folders (with at least one file, no sub-folders) under `dir`, sorted by path; a
/// folder holding both files and sub-folders goes to `mixed` (its sub-folders are searched).
fn leaf_folders(dir: &Path, out: &mut Vec<PathBuf>, mixed: &mut Vec<ImportProblem>) -> Result<(), DatasetError> {
    let io = |e| DatasetError::Io { path: dir.into(), source: e };
    let mut entries: Vec<_> = std::fs::read_dir(dir).map_err(io)?.collect::<Result<_, _>>().map_err(io)?;
    entries.sort_by_key(|e| e.path());
    let (mut files, mut subdirs) = (0, Vec::new());
    for e in entries {
        let ty = e.file_type().map_err(|err| DatasetError::Io { path: e.path(), source: err })?;
        if ty.is_dir() {
            subdirs.push(e.path());
        } else {
            files += 1;
        }
    }
    if subdirs.is_empty() {
        if files > 0 {
            out.push(dir.to_path_buf());
        }
    } else {
        if files > 0 {
            mixed.push(problem(
                dir,
                None,
                format!(
                    "holds {files} file(s) and {} sub-folder(s): a placement folder holds files only, so its files \
                     are not imported (move them into a folder of their own)",
                    subdirs.len()
                ),
            ));
        }
        for s in subdirs {
            leaf_folders(&s, out, mixed)?;
        }
    }
    Ok(())
}

fn problem(path: &Path, line: Option<usize>, message: impl Into<String>) -> ImportProblem {
    ImportProblem { path: path.to_path_buf(), line, message: message.into() }
}

fn read_table(path: &Path) -> Result<CsvTable, ImportProblem> {
    let text = ncasense_fsio::limits::KIT_CSV.read_to_string(path).map_err(|e| {
        let message = e.to_string();
        let prefix = format!("{}: ", path.display());
        problem(path, None, message.strip_prefix(&prefix).unwrap_or(&message))
    })?;
    parse_csv(&text).map_err(|e| problem(path, Some(e.line()), e.to_string()))
}

/// The centre (x, y mm) in a `center_of_mass_estimate.csv` (the kit's, or what `vision label`
/// writes): the `CAMERA` column's first two rows.
pub fn read_centre(path: &Path) -> Result<[f32; 2], ImportProblem> {
    let t = read_table(path)?;
    let c = t.column("CAMERA").ok_or_else(|| problem(path, Some(1), "no column \"CAMERA\" in the header"))?;
    if t.rows.len() < 2 {
        return Err(problem(path, None, format!("column CAMERA needs 2 rows (x then y), found {}", t.rows.len())));
    }
    let mut xy = [0.0f32; 2];
    for (k, (line, f)) in t.rows.iter().take(2).enumerate() {
        let v = f.get(c).ok_or_else(|| problem(path, Some(*line), "row is shorter than the header"))?;
        let x = parse_number(v, "CAMERA").map_err(|e| problem(path, Some(*line), e.to_string()))?;
        xy[k] = finite_f32(x)
            .ok_or_else(|| problem(path, Some(*line), format!("column \"CAMERA\": {v} {F32_RANGE_MESSAGE}")))?;
    }
    Ok(xy)
}

fn read_readings(path: &Path, coils: usize) -> Result<Vec<Vec<f32>>, ImportProblem> {
    let t = read_table(path)?;
    if t.header.len() != coils + 1 {
        return Err(problem(
            path,
            Some(1),
            format!(
                "header has {} columns, expected {} (an index column and {coils} coils)",
                t.header.len(),
                coils + 1
            ),
        ));
    }
    if t.rows.is_empty() {
        return Err(problem(path, None, "no samples (only a header)"));
    }
    t.rows
        .iter()
        .map(|(line, f)| {
            if f.len() != coils + 1 {
                return Err(problem(path, Some(*line), format!("{} fields, expected {}", f.len(), coils + 1)));
            }
            f[1..]
                .iter()
                .zip(&t.header[1..])
                .map(|(v, h)| {
                    let x = parse_number(v, h).map_err(|e| problem(path, Some(*line), e.to_string()))?;
                    finite_f32(x)
                        .ok_or_else(|| problem(path, Some(*line), format!("column {h:?}: {v} {F32_RANGE_MESSAGE}")))
                })
                .collect()
        })
        .collect()
}

struct KitPlacement {
    object: String,
    centre: [f32; 2],
    calibrated: Vec<Vec<f32>>,
    uncalibrated: Vec<Vec<f32>>,
}

fn read_placement(dir: &Path, coils: usize) -> Result<KitPlacement, ImportProblem> {
    let s = dir.to_string_lossy();
    let chars: Vec<char> = s.chars().collect();
    if chars.len() < 4 {
        return Err(problem(dir, None, "path too short to hold the object letter (4th character from the end)"));
    }
    let object = chars[chars.len() - 4].to_string();
    if !chars[chars.len() - 4].is_alphanumeric() {
        return Err(problem(dir, None, format!("4th character from the end, {object:?}, is not an object letter")));
    }
    let centre = read_centre(&dir.join(CENTRE_FILE))?;
    let calibrated = read_readings(&dir.join(CALIBRATED_FILE), coils)?;
    let uncalibrated = read_readings(&dir.join(UNCALIBRATED_FILE), coils)?;
    if calibrated.len() != uncalibrated.len() {
        return Err(problem(
            dir,
            None,
            format!(
                "{CALIBRATED_FILE} has {} samples but {UNCALIBRATED_FILE} has {}",
                calibrated.len(),
                uncalibrated.len()
            ),
        ));
    }
    Ok(KitPlacement { object, centre, calibrated, uncalibrated })
}

/// Import the kit under `root` for a board of `geometry` (the kit's is
/// [`BoardGeometry::PAPER`]). Placement ids follow the sorted folder paths.
pub fn import_kit(
    root: &Path,
    geometry: BoardGeometry,
    options: KitImportOptions,
) -> Result<(Dataset, ImportReport), DatasetError> {
    let policy = options.policy;
    geometry.validate().map_err(|e| DatasetError::Invalid(e.to_string()))?;
    if !root.is_dir() {
        return Err(DatasetError::Kit(format!("{} is not a folder", root.display())));
    }
    let (mut leaves, mut mixed) = (Vec::new(), Vec::new());
    leaf_folders(root, &mut leaves, &mut mixed)?;
    if let Some(first) = mixed.first() {
        if policy == ImportPolicy::Refuse {
            return Err(DatasetError::Kit(first.to_string()));
        }
    }
    if leaves.is_empty() {
        return Err(DatasetError::Kit(format!("{} holds no placement folders (folders with files)", root.display())));
    }
    let coils = geometry.coils();
    let mut report = ImportReport { skipped: mixed, ..ImportReport::default() };
    let mut placements: Vec<PlacementInfo> = Vec::new();
    let mut samples = Vec::new();
    let mut objects: Vec<ObjectInfo> = Vec::new();
    for dir in leaves {
        let kp = match read_placement(&dir, coils) {
            Ok(kp) => kp,
            Err(p) if policy == ImportPolicy::Skip => {
                report.skipped.push(p);
                continue;
            }
            Err(p) => return Err(DatasetError::Kit(p.to_string())),
        };
        let id = placements.len() as u32;
        if !objects.iter().any(|o| o.name == kp.object) {
            let known = catalogue_object(&kp.object);
            objects.push(ObjectInfo {
                name: kp.object.clone(),
                mass_g: known.as_ref().map(|o| o.mass_g),
                face: known.map(|o| o.face),
            });
        }
        for (index, (mut cal, mut unc)) in kp.calibrated.into_iter().zip(kp.uncalibrated).enumerate() {
            if options.flip_rows {
                // Lengths were checked against the geometry's coil count.
                flip_rows(&mut cal, geometry.cols);
                flip_rows(&mut unc, geometry.cols);
            }
            samples.push(Sample {
                placement: id,
                index: index as u32,
                centre: kp.centre,
                raw: None,
                uncalibrated: unc,
                calibrated: cal,
                flags: vec![0; coils],
                frame: None,
            });
        }
        placements.push(PlacementInfo {
            id,
            object: kp.object,
            x_mm: kp.centre[0],
            y_mm: kp.centre[1],
            rotation_deg: None,
            source: Some(dir.to_string_lossy().into_owned()),
            parent_id: None,
        });
    }
    if placements.is_empty() {
        return Err(DatasetError::Kit(format!(
            "no placement folder under {} could be read ({} skipped; first: {})",
            root.display(),
            report.skipped.len(),
            report.skipped[0]
        )));
    }
    report.placements = placements.len();
    report.samples = samples.len();
    let mut notes = vec![format!("imported from the reference kit layout at {}", root.display())];
    notes.push(if options.flip_rows {
        format!(
            "reading rows flipped on import: the kit's coil row 0 (+y in its camera frame) is stored as row {}, so row 0 \
             lies at -y as in SPEC §1",
            geometry.rows - 1
        )
    } else {
        "reading rows in the kit's order: coil row 0 at +y of its camera frame (SPEC §1 puts it at -y; import with \
         --flip-rows for that order)"
            .to_string()
    });
    notes.extend(report.skipped.iter().map(|p| format!("skipped: {p}")));
    let info = DatasetInfo {
        format_version: FORMAT_VERSION,
        geometry,
        source: DatasetSource::Kit { root: root.to_string_lossy().into_owned() },
        objects,
        placements,
        calibrated_unit: "g".into(),
        uncalibrated_unit: "the kit's uncalibrated_sensor_data.csv values (raw, baseline-relative)".into(),
        threshold: None,
        notes,
        sequences: Vec::new(),
    };
    Ok((Dataset { info, samples }, report))
}

#[cfg(test)]
mod tests {
    use super::*;
    use ncasense_board::testdir::TestDir;
    use std::fmt::Write as _;

    fn readings_csv(rows: usize, base: f32) -> String {
        let mut s = String::from(",");
        s.push_str(&(0..16).map(|k| format!("s{k}")).collect::<Vec<_>>().join(","));
        s.push('\n');
        for r in 0..rows {
            let _ = write!(s, "{r}");
            for k in 0..16 {
                let _ = write!(s, ",{}", base + r as f32 + k as f32 * 0.5);
            }
            s.push('\n');
        }
        s
    }

    fn write_placement(root: &Path, rel: &str, x: f32, y: f32, rows: usize) -> PathBuf {
        let d = root.join(rel);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join(CENTRE_FILE), format!(",CAMERA\n0,{x}\n1,{y}\n")).unwrap();
        std::fs::write(d.join(CALIBRATED_FILE), readings_csv(rows, 10.0)).unwrap();
        std::fs::write(d.join(UNCALIBRATED_FILE), readings_csv(rows, 100.0)).unwrap();
        d
    }

    #[test]
    fn imports_a_kit_tree() {
        let t = TestDir::new("kit_ok");
        write_placement(t.path(), "Threshold0g/T/T_01", 12.5, -3.0, 5);
        write_placement(t.path(), "Threshold0g/T/T_02", -40.0, 20.0, 4);
        write_placement(t.path(), "Threshold0g/A/A_01", 1.0, 2.0, 3);
        let (d, rep) = import_kit(
            &t.path().join("Threshold0g"),
            BoardGeometry::PAPER,
            KitImportOptions::new(ImportPolicy::Refuse),
        )
        .unwrap();
        assert_eq!(rep.placements, 3);
        assert_eq!(rep.samples, 12);
        assert!(rep.skipped.is_empty());
        d.validate().unwrap();
        // Sorted paths: A_01, T_01, T_02.
        assert_eq!(d.info.placements[0].object, "A");
        assert_eq!(d.info.placements[1].object, "T");
        assert_eq!([d.info.placements[1].x_mm, d.info.placements[1].y_mm], [12.5, -3.0]);
        let s = &d.samples[3];
        assert_eq!(s.placement, 1);
        assert_eq!(s.calibrated[2], 11.0);
        assert_eq!(s.uncalibrated[0], 100.0);
        assert_eq!(d.info.objects.iter().find(|o| o.name == "A").unwrap().mass_g, Some(150.0));
        // And it saves and loads in the project's format.
        let out = TestDir::new("kit_out");
        d.save(out.path()).unwrap();
        assert_eq!(Dataset::load(out.path()).unwrap(), d);
    }

    #[test]
    fn flip_rows_reverses_the_coil_rows_of_both_kinds_and_keeps_the_centre() {
        let t = TestDir::new("kit_flip");
        write_placement(t.path(), "T/T_01", 12.5, -3.0, 2);
        let kept = import_kit(t.path(), BoardGeometry::PAPER, KitImportOptions::new(ImportPolicy::Refuse)).unwrap().0;
        let options = KitImportOptions { policy: ImportPolicy::Refuse, flip_rows: true };
        let flipped = import_kit(t.path(), BoardGeometry::PAPER, options).unwrap().0;
        flipped.validate().unwrap();
        assert_eq!(flipped.samples.len(), kept.samples.len());
        for (a, b) in kept.samples.iter().zip(&flipped.samples) {
            assert_eq!(a.centre, b.centre);
            for row in 0..4 {
                for col in 0..4 {
                    let (k, f) = (row * 4 + col, (3 - row) * 4 + col);
                    assert_eq!(b.calibrated[f], a.calibrated[k], "calibrated row {row} col {col}");
                    assert_eq!(b.uncalibrated[f], a.uncalibrated[k], "uncalibrated row {row} col {col}");
                }
            }
        }
        // Kit column s0 (kit row 0, col 0) is now SPEC row 3, col 0.
        assert_eq!(flipped.samples[0].calibrated[12], 10.0);
        assert_ne!(flipped.samples[0].calibrated, kept.samples[0].calibrated);
        assert!(flipped.info.notes.iter().any(|n| n.contains("rows flipped")), "{:?}", flipped.info.notes);
        assert!(kept.info.notes.iter().any(|n| n.contains("kit's order")), "{:?}", kept.info.notes);
    }

    #[test]
    fn bad_folders_are_reported_or_refused() {
        let t = TestDir::new("kit_bad");
        write_placement(t.path(), "L/L_01", 0.0, 0.0, 3);
        let missing = write_placement(t.path(), "L/L_02", 0.0, 0.0, 3);
        std::fs::remove_file(missing.join(UNCALIBRATED_FILE)).unwrap();
        let malformed = write_placement(t.path(), "L/L_03", 0.0, 0.0, 3);
        let mut text = readings_csv(3, 10.0);
        text = text.replacen("\n1,", "\n1,oops,", 1);
        std::fs::write(malformed.join(CALIBRATED_FILE), text).unwrap();
        let nocam = write_placement(t.path(), "L/L_04", 0.0, 0.0, 3);
        std::fs::write(nocam.join(CENTRE_FILE), ",X\n0,1\n1,2\n").unwrap();

        let (d, rep) = import_kit(t.path(), BoardGeometry::PAPER, KitImportOptions::new(ImportPolicy::Skip)).unwrap();
        assert_eq!(rep.placements, 1);
        assert_eq!(d.samples.len(), 3);
        assert_eq!(rep.skipped.len(), 3);
        let msgs: Vec<String> = rep.skipped.iter().map(|p| p.to_string()).collect();
        assert!(msgs[0].contains("L_02") && msgs[0].contains(UNCALIBRATED_FILE), "{}", msgs[0]);
        assert!(msgs[1].contains(CALIBRATED_FILE) && msgs[1].contains(":3:"), "{}", msgs[1]);
        assert!(msgs[2].contains("CAMERA"), "{}", msgs[2]);
        assert!(d.info.notes.iter().any(|n| n.contains("skipped")));

        let e = import_kit(t.path(), BoardGeometry::PAPER, KitImportOptions::new(ImportPolicy::Refuse))
            .unwrap_err()
            .to_string();
        assert!(e.contains("L_02"), "{e}");
        assert!(import_kit(&t.path().join("nowhere"), BoardGeometry::PAPER, KitImportOptions::new(ImportPolicy::Skip))
            .is_err());
    }

    #[test]
    fn values_past_f32_are_refused_with_file_and_line() {
        let t = TestDir::new("kit_f32");
        let d = write_placement(t.path(), "T/T_01", 0.0, 0.0, 3);
        let text = readings_csv(3, 10.0).replacen("\n1,", "\n1,1e39,", 1);
        std::fs::write(d.join(UNCALIBRATED_FILE), text.replacen("1e39,11", "1e39", 1)).unwrap();
        let e = import_kit(t.path(), BoardGeometry::PAPER, KitImportOptions::new(ImportPolicy::Refuse))
            .unwrap_err()
            .to_string();
        assert!(e.contains(UNCALIBRATED_FILE) && e.contains(":3:") && e.contains("f32"), "{e}");
        std::fs::write(d.join(UNCALIBRATED_FILE), readings_csv(3, 10.0)).unwrap();
        std::fs::write(d.join(CENTRE_FILE), ",CAMERA\n0,-4e38\n1,0\n").unwrap();
        let e = import_kit(t.path(), BoardGeometry::PAPER, KitImportOptions::new(ImportPolicy::Refuse))
            .unwrap_err()
            .to_string();
        assert!(e.contains(CENTRE_FILE) && e.contains(":2:"), "{e}");
    }

    #[test]
    fn a_folder_with_files_and_sub_folders_is_reported_not_dropped() {
        let t = TestDir::new("kit_mixed");
        write_placement(t.path(), "T/T_01", 0.0, 0.0, 3);
        write_placement(t.path(), "T/T_01/A_02", 1.0, 1.0, 2);
        let e = import_kit(t.path(), BoardGeometry::PAPER, KitImportOptions::new(ImportPolicy::Refuse))
            .unwrap_err()
            .to_string();
        assert!(e.contains("T_01") && e.contains("sub-folder"), "{e}");
        let (d, rep) = import_kit(t.path(), BoardGeometry::PAPER, KitImportOptions::new(ImportPolicy::Skip)).unwrap();
        assert_eq!((rep.placements, d.samples.len()), (1, 2));
        assert_eq!(rep.skipped.len(), 1);
        assert!(rep.skipped[0].to_string().contains("not imported"), "{}", rep.skipped[0]);
        assert!(d.info.notes.iter().any(|n| n.contains("sub-folder")), "{:?}", d.info.notes);
    }
}

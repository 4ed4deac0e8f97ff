//! Loading what the trainer and the evaluation take: a data set's readings as arrays from a
//! folder or a JSON file, the board twin's quick data set split by placement, and the objects
//! a generation places (by catalogue name or from a user file).

use std::path::Path;

use ncasense_board::objects::{all_catalogue, paper_objects};
use ncasense_board::ObjectShape;
use serde::Deserialize;

use crate::{generate, Dataset, DatasetError, GenerateOptions, ReadingKind, TrainingArrays};

/// The JSON form of [`TrainingArrays`]: `{"rows", "cols", "readings": [...], "targets": [[x, y], ...]}`.
#[derive(Deserialize)]
struct ArraysFile {
    rows: usize,
    cols: usize,
    readings: Vec<f32>,
    targets: Vec<[f32; 2]>,
}

/// Readings and targets from `path`: a data-set folder (`dataset.json` + `samples.csv`; its
/// `kind` readings, those below `threshold` set to 0 when given) or a JSON file
/// `{"rows", "cols", "readings": [...], "targets": [[x, y], ...]}` (readings row-major per
/// sample, taken as they are). The sizes are not checked here: the trainer's `TrainingData`
/// validates them.
pub fn load_training_arrays(
    path: &Path,
    kind: ReadingKind,
    threshold: Option<f32>,
) -> Result<TrainingArrays, DatasetError> {
    if path.is_dir() {
        return Ok(Dataset::load(path)?.training_arrays(kind, threshold));
    }
    let text = ncasense_fsio::limits::TRAINING_ARRAYS.read_to_string(path)?;
    let f: ArraysFile = serde_json::from_str(&text).map_err(|e| DatasetError::Json {
        path: path.into(),
        message: format!("not a training data JSON file {{\"rows\", \"cols\", \"readings\", \"targets\"}}: {e}"),
    })?;
    Ok(TrainingArrays { rows: f.rows, cols: f.cols, readings: f.readings, targets: f.targets })
}

/// The board twin's quick data set (`GenerateOptions::quick(seed)`, all 9 objects of the
/// paper) split 50/50 by placement with `seed`: (train, test), no placement in both.
pub fn quick_twin_split(seed: u64) -> Result<(Dataset, Dataset), DatasetError> {
    generate(&GenerateOptions::quick(seed))?.dataset.split_by_placement(0.5, seed)
}

/// The objects a generation places: the catalogue's or `user`'s by `names` (user objects
/// first, so a user object may replace a catalogue name); without names, all of `user`, or
/// the paper's nine objects when there are none.
pub fn choose_objects(names: Option<&[String]>, user: Vec<ObjectShape>) -> Result<Vec<ObjectShape>, DatasetError> {
    match names {
        None if user.is_empty() => Ok(paper_objects()),
        None => Ok(user),
        Some(names) => names.iter().map(|n| find_object(n, &user)).collect(),
    }
}

/// The object called `name`: one of `user`'s, else the catalogue's; the refusal lists the
/// known names.
pub fn find_object(name: &str, user: &[ObjectShape]) -> Result<ObjectShape, DatasetError> {
    let catalogue = all_catalogue();
    user.iter().chain(&catalogue).find(|o| o.name == name).cloned().ok_or_else(|| {
        let known: Vec<&str> = user.iter().chain(&catalogue).map(|o| o.name.as_str()).collect();
        DatasetError::Invalid(format!("no object {name:?}; known: {}", known.join(", ")))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str) -> std::path::PathBuf {
        std::env::temp_dir().join(format!("ncasense-data-load-{name}-{}", std::process::id()))
    }

    #[test]
    fn arrays_from_a_json_file_or_a_folder() {
        let file = temp("arrays.json");
        std::fs::write(&file, r#"{"rows": 1, "cols": 2, "readings": [1, 2, 3, 4], "targets": [[0, 1], [2, 3]]}"#)
            .unwrap();
        let a = load_training_arrays(&file, ReadingKind::Calibrated, Some(10.0)).unwrap();
        assert_eq!((a.rows, a.cols, a.readings.len(), a.targets), (1, 2, 4, vec![[0.0, 1.0], [2.0, 3.0]]));
        std::fs::write(&file, r#"{"rows": 1}"#).unwrap();
        let e = load_training_arrays(&file, ReadingKind::Calibrated, None).unwrap_err().to_string();
        assert!(e.contains("arrays.json") && e.contains("not a training data JSON file"), "{e}");
        std::fs::remove_file(&file).ok();
        let e = load_training_arrays(&temp("missing.json"), ReadingKind::Calibrated, None).unwrap_err();
        assert!(e.to_string().contains("missing.json"), "{e}");

        let dir = temp("folder");
        let (train, _) = quick_twin_split(3).unwrap();
        train.save(&dir).unwrap();
        let a = load_training_arrays(&dir, ReadingKind::Uncalibrated, None).unwrap();
        assert_eq!(a, train.training_arrays(ReadingKind::Uncalibrated, None));
        let t = load_training_arrays(&dir, ReadingKind::Calibrated, Some(1e9)).unwrap();
        assert!(t.readings.iter().all(|&v| v == 0.0));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn the_twin_split_shares_no_placement() {
        let (train, test) = quick_twin_split(0).unwrap();
        assert!(!train.samples.is_empty() && !test.samples.is_empty());
        let parents = |d: &Dataset| d.info.placements.iter().map(|p| p.parent_id.unwrap()).collect::<Vec<_>>();
        let train_placements = parents(&train);
        assert!(parents(&test).iter().all(|p| !train_placements.contains(p)));
    }

    #[test]
    fn objects_by_name_user_first() {
        assert_eq!(choose_objects(None, vec![]).unwrap().len(), 9);
        let mut mine = find_object("T", &[]).unwrap();
        mine.mass_g = 1.0;
        let chosen = choose_objects(Some(&["T".into(), "A".into()]), vec![mine.clone()]).unwrap();
        assert_eq!((chosen[0].mass_g, chosen[1].name.as_str()), (1.0, "A"));
        assert_eq!(choose_objects(None, vec![mine]).unwrap().len(), 1);
        let e = choose_objects(Some(&["nope".into()]), vec![]).unwrap_err().to_string();
        assert!(e.contains("\"nope\"") && e.contains("known: A"), "{e}");
    }
}

//! Building one data set from many recordings: [`merge`] (placements renumbered, each one's
//! source recorded in [`PlacementInfo::source`]) and [`append_placements`] (adds placements to
//! a data set folder atomically: the new set is written into a temporary folder beside it and
//! renamed into place, so an interrupted append leaves the old set as it was).
//!
//! Sets combine only when they describe the same board and the same readings: geometry,
//! calibrated unit, uncalibrated unit, threshold and the reading kinds recorded must be equal,
//! else a [`MergeError`] names the two sets and the field.

use std::path::Path;

use super::{Dataset, DatasetError, DatasetSource, PlacementInfo};

/// Why data sets could not be combined.
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    /// Nothing to merge.
    #[error("merge needs at least one data set; none given")]
    Empty,
    /// Two sets disagree on a field that must be equal.
    #[error("{first} and {second} differ in {field}: {first_value} vs {second_value}; only sets of the same board and readings merge")]
    Mismatch {
        /// The first set's name.
        first: String,
        /// The other set's name.
        second: String,
        /// The field (`geometry`, `calibrated_unit`, `uncalibrated_unit`, `threshold`, `reading kinds`).
        field: &'static str,
        /// The first set's value.
        first_value: String,
        /// The other set's value.
        second_value: String,
    },
    /// The same object name with different mass or face.
    #[error("{first} and {second} describe object {object:?} differently (mass or contact face)")]
    Object {
        /// The first set's name.
        first: String,
        /// The other set's name.
        second: String,
        /// The object.
        object: String,
    },
    /// The result does not hold together.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
}

/// The fields that must agree, as (name, value in words).
fn shape(d: &Dataset) -> [(&'static str, String); 5] {
    [
        ("geometry", format!("{:?}", d.info.geometry)),
        ("calibrated_unit", d.info.calibrated_unit.clone()),
        ("uncalibrated_unit", d.info.uncalibrated_unit.clone()),
        ("threshold", format!("{:?}", d.info.threshold)),
        ("reading kinds", format!("{:?}", d.reading_kinds())),
    ]
}

/// Merge `sets`, each given with its name (a folder path, say), into one: placements in the
/// order given and renumbered, each placement's `source` set to `name: <its old source>` (or
/// `name: placement <id>`), the objects united, the samples' placement ids renumbered.
pub fn merge(sets: &[(&str, &Dataset)]) -> Result<Dataset, MergeError> {
    let (first_name, first) = *sets.first().ok_or(MergeError::Empty)?;
    let reference = shape(first);
    let mut out = Dataset { info: first.info.clone(), samples: Vec::new() };
    out.info.placements.clear();
    out.info.objects.clear();
    out.info.sequences.clear();
    out.info.notes = vec![format!(
        "merged from {} data sets: {}",
        sets.len(),
        sets.iter().map(|s| s.0).collect::<Vec<_>>().join(", ")
    )];
    out.info.source = DatasetSource::Derived { note: out.info.notes[0].clone() };
    for &(name, d) in sets {
        for ((field, want), (_, got)) in reference.iter().zip(shape(d)) {
            if *want != got {
                return Err(MergeError::Mismatch {
                    first: first_name.into(),
                    second: name.into(),
                    field,
                    first_value: want.clone(),
                    second_value: got,
                });
            }
        }
        for o in &d.info.objects {
            match out.info.objects.iter().find(|x| x.name == o.name) {
                Some(x) if x != o => {
                    return Err(MergeError::Object {
                        first: first_name.into(),
                        second: name.into(),
                        object: o.name.clone(),
                    })
                }
                Some(_) => {}
                None => out.info.objects.push(o.clone()),
            }
        }
        let base = out.info.placements.len() as u32;
        let sequence_base = out.info.sequences.len() as u32;
        out.info
            .sequences
            .extend(d.info.sequences.iter().map(|q| super::SequenceInfo { id: sequence_base + q.id, ..q.clone() }));
        for p in &d.info.placements {
            let source = match &p.source {
                Some(s) => format!("{name}: {s}"),
                None => format!("{name}: placement {}", p.id),
            };
            out.info.placements.push(PlacementInfo { id: base + p.id, source: Some(source), ..p.clone() });
        }
        out.samples.extend(d.samples.iter().map(|s| {
            let mut s = s.clone();
            s.placement += base;
            if let Some(f) = &mut s.frame {
                f.sequence += sequence_base;
            }
            s
        }));
    }
    out.validate().map_err(DatasetError::from)?;
    Ok(out)
}

/// Append the placements of `new` (named `new_name` in their sources) to the data set folder
/// `dir`, atomically (see the module docs); returns the combined set.
pub fn append_placements(dir: &Path, new: &Dataset, new_name: &str) -> Result<Dataset, MergeError> {
    let old = Dataset::load(dir)?;
    let dir_name = dir.display().to_string();
    let mut merged = merge(&[(&dir_name, &old), (new_name, new)])?;
    // The old set keeps its own history and sources; only the new placements are marked.
    merged.info.source = old.info.source.clone();
    merged.info.notes = old.info.notes.clone();
    merged.info.notes.push(format!("appended {} placement(s) from {new_name}", new.info.placements.len()));
    for (p, o) in merged.info.placements.iter_mut().zip(&old.info.placements) {
        p.source = o.source.clone();
    }
    merged.save_new(dir, &[], true)?;
    Ok(merged)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{DatasetInfo, ObjectInfo, Sample};
    use ncasense_board::testdir::TestDir;
    use ncasense_board::BoardGeometry;

    fn one(object: &str, x: f32, unit: &str) -> Dataset {
        let info = DatasetInfo {
            format_version: crate::format::FORMAT_VERSION,
            geometry: BoardGeometry::PAPER,
            source: DatasetSource::Derived { note: "test".into() },
            objects: vec![ObjectInfo { name: object.into(), mass_g: None, face: None }],
            placements: vec![PlacementInfo {
                id: 0,
                object: object.into(),
                x_mm: x,
                y_mm: 1.0,
                rotation_deg: None,
                source: None,
                parent_id: None,
            }],
            calibrated_unit: "g".into(),
            uncalibrated_unit: unit.into(),
            threshold: None,
            notes: vec![],
            sequences: vec![],
        };
        let samples = (0..3)
            .map(|i| Sample {
                placement: 0,
                index: i,
                centre: [x, 1.0],
                raw: None,
                uncalibrated: vec![x + i as f32; 16],
                calibrated: vec![1.0; 16],
                flags: vec![0; 16],
                frame: None,
            })
            .collect();
        Dataset { info, samples }
    }

    #[test]
    fn merge_renumbers_and_records_sources() {
        let (a, b) = (one("A", 1.0, "codes"), one("T", 2.0, "codes"));
        let m = merge(&[("a", &a), ("b", &b), ("c", &a)]).unwrap();
        assert_eq!(m.info.placements.len(), 3);
        let ids: Vec<u32> = m.info.placements.iter().map(|p| p.id).collect();
        assert_eq!(ids, [0, 1, 2]);
        let sources: Vec<&str> = m.info.placements.iter().map(|p| p.source.as_deref().unwrap()).collect();
        assert_eq!(sources, ["a: placement 0", "b: placement 0", "c: placement 0"]);
        assert_eq!(m.info.objects.len(), 2);
        assert_eq!(m.samples[4].placement, 1);
        m.validate().unwrap();
    }

    #[test]
    fn merge_names_the_sets_and_the_field_that_differ() {
        let (a, b) = (one("A", 1.0, "codes"), one("A", 2.0, "Hz"));
        let e = merge(&[("first", &a), ("second", &b)]).unwrap_err();
        let text = e.to_string();
        assert!(text.contains("first and second differ in uncalibrated_unit: codes vs Hz"), "{text}");
        let mut c = one("A", 3.0, "codes");
        c.info.geometry.pitch = 40.0;
        let e = merge(&[("first", &a), ("third", &c)]).unwrap_err();
        assert!(matches!(e, MergeError::Mismatch { field: "geometry", .. }), "{e}");
        let mut d = one("A", 3.0, "codes");
        d.info.objects[0].mass_g = Some(72.0);
        assert!(matches!(merge(&[("a", &a), ("d", &d)]), Err(MergeError::Object { .. })));
        assert!(matches!(merge(&[]), Err(MergeError::Empty)));
    }

    #[test]
    fn append_is_atomic_and_keeps_the_old_set_on_refusal() {
        let t = TestDir::new("append");
        let dir = t.path().join("set");
        one("A", 1.0, "codes").save(&dir).unwrap();
        let grown = append_placements(&dir, &one("T", 5.0, "codes"), "recording 1").unwrap();
        assert_eq!(grown.info.placements.len(), 2);
        let back = Dataset::load(&dir).unwrap();
        assert_eq!(back, grown);
        assert_eq!(back.info.placements[1].source.as_deref(), Some("recording 1: placement 0"));
        // A recording that does not fit is refused and the set stays as it was.
        let e = append_placements(&dir, &one("T", 5.0, "Hz"), "recording 2").unwrap_err();
        assert!(e.to_string().contains("uncalibrated_unit"), "{e}");
        assert_eq!(Dataset::load(&dir).unwrap(), grown);
        // No temporary folder is left beside it.
        let left: Vec<_> = std::fs::read_dir(t.path()).unwrap().collect();
        assert_eq!(left.len(), 1);
    }
}

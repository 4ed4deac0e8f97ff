//! Deriving data sets: the train/test split by placement (seeded; a placement's samples all
//! go to one side; a sequence of a moving object, with its placements, all to one side),
//! subsets of placements, and thresholding (readings under N set to 0).

use super::{Dataset, DatasetError, DatasetInfo, DatasetSource, PlacementInfo, ReadingKind, SequenceInfo, Threshold};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Shuffle the placement ids `0..placements` with `seed` and cut them: the first
/// `round(placements * test_fraction)` go to the test side. Returns (train, test), each sorted.
pub fn split_placement_ids(
    placements: usize,
    test_fraction: f64,
    seed: u64,
) -> Result<(Vec<u32>, Vec<u32>), DatasetError> {
    if !(test_fraction > 0.0 && test_fraction < 1.0) {
        return Err(DatasetError::Invalid(format!("test fraction must be in (0, 1), got {test_fraction}")));
    }
    if placements < 2 {
        return Err(DatasetError::Invalid(format!(
            "a split needs at least 2 placements, the data set has {placements}"
        )));
    }
    let mut ids: Vec<u32> = (0..placements as u32).collect();
    ids.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    let n_test = ((placements as f64 * test_fraction).round() as usize).clamp(1, placements - 1);
    let mut test = ids[..n_test].to_vec();
    let mut train = ids[n_test..].to_vec();
    test.sort_unstable();
    train.sort_unstable();
    Ok((train, test))
}

impl Dataset {
    /// A data set holding only the placements `ids` (in the given order), renumbered
    /// 0.., each remembering its id here in `parent_id`.
    pub fn subset_placements(&self, ids: &[u32], note: &str) -> Result<Dataset, DatasetError> {
        let mut map = vec![u32::MAX; self.info.placements.len()];
        let mut placements = Vec::with_capacity(ids.len());
        for (new, &old) in ids.iter().enumerate() {
            let p = self.info.placements.get(old as usize).ok_or_else(|| {
                DatasetError::Invalid(format!("placement {old} is not among the {}", self.info.placements.len()))
            })?;
            if map[old as usize] != u32::MAX {
                return Err(DatasetError::Invalid(format!("placement {old} named twice")));
            }
            map[old as usize] = new as u32;
            placements.push(PlacementInfo { id: new as u32, parent_id: Some(p.id), ..p.clone() });
        }
        let mut samples: Vec<_> = self
            .samples
            .iter()
            .filter(|s| map[s.placement as usize] != u32::MAX)
            .map(|s| {
                let mut s = s.clone();
                s.placement = map[s.placement as usize];
                s
            })
            .collect();
        samples.sort_by_key(|s| (s.placement, s.index));
        let mut used: Vec<u32> = samples.iter().filter_map(|s| s.frame.map(|f| f.sequence)).collect();
        used.sort_unstable();
        used.dedup();
        let sequences = used
            .iter()
            .enumerate()
            .map(|(new, &old)| SequenceInfo {
                id: new as u32,
                parent_id: Some(old),
                ..self.info.sequences[old as usize].clone()
            })
            .collect();
        for f in samples.iter_mut().filter_map(|s| s.frame.as_mut()) {
            f.sequence = used.binary_search(&f.sequence).expect("listed above") as u32;
        }
        let names: Vec<&str> = placements.iter().map(|p| p.object.as_str()).collect();
        let objects = self.info.objects.iter().filter(|o| names.contains(&o.name.as_str())).cloned().collect();
        let mut notes = self.info.notes.clone();
        notes.push(note.to_string());
        let info = DatasetInfo {
            objects,
            placements,
            source: DatasetSource::Derived { note: note.to_string() },
            notes,
            sequences,
            ..self.info.clone()
        };
        Ok(Dataset { info, samples })
    }

    /// Split 50/50 (or `test_fraction`) by placement: (train, test), no placement in both.
    /// A data set with sequences is split by sequence: the placements of one sequence (and
    /// any placement sharing a sequence with them) all go to one side, each static placement
    /// is a unit of its own.
    pub fn split_by_placement(&self, test_fraction: f64, seed: u64) -> Result<(Dataset, Dataset), DatasetError> {
        if !self.info.sequences.is_empty() {
            return self.split_by_sequence(test_fraction, seed);
        }
        let (train, test) = split_placement_ids(self.info.placements.len(), test_fraction, seed)?;
        Ok((
            self.subset_placements(&train, &format!("train split (test fraction {test_fraction}, seed {seed})"))?,
            self.subset_placements(&test, &format!("test split (test fraction {test_fraction}, seed {seed})"))?,
        ))
    }

    /// The units a split keeps whole: groups of placement ids, two placements in one group
    /// when a sequence holds samples of both (in order of their smallest placement id).
    pub fn split_units(&self) -> Vec<Vec<u32>> {
        let n = self.info.placements.len();
        let mut parent: Vec<usize> = (0..n).collect();
        fn root(parent: &mut [usize], mut i: usize) -> usize {
            while parent[i] != i {
                parent[i] = parent[parent[i]];
                i = parent[i];
            }
            i
        }
        let mut first_of_sequence: Vec<Option<usize>> = vec![None; self.info.sequences.len()];
        for s in &self.samples {
            let Some(f) = s.frame else { continue };
            let Some(slot) = first_of_sequence.get_mut(f.sequence as usize) else { continue };
            let p = s.placement as usize;
            match *slot {
                None => *slot = Some(p),
                Some(q) => {
                    let (a, b) = (root(&mut parent, p), root(&mut parent, q));
                    parent[a.max(b)] = a.min(b);
                }
            }
        }
        let mut groups: Vec<Vec<u32>> = Vec::new();
        let mut group_of_root = vec![usize::MAX; n];
        for p in 0..n {
            let r = root(&mut parent, p);
            if group_of_root[r] == usize::MAX {
                group_of_root[r] = groups.len();
                groups.push(Vec::new());
            }
            groups[group_of_root[r]].push(p as u32);
        }
        groups
    }

    /// Split by sequence (see [`Dataset::split_by_placement`]): the units of
    /// [`Dataset::split_units`] shuffled with `seed` and cut at `test_fraction`.
    pub fn split_by_sequence(&self, test_fraction: f64, seed: u64) -> Result<(Dataset, Dataset), DatasetError> {
        let units = self.split_units();
        let (train_units, test_units) = split_placement_ids(units.len(), test_fraction, seed)
            .map_err(|e| DatasetError::Invalid(format!("{e} (counting each sequence, with its placements, as one)")))?;
        let ids = |chosen: &[u32]| {
            let mut v: Vec<u32> = chosen.iter().flat_map(|&u| units[u as usize].iter().copied()).collect();
            v.sort_unstable();
            v
        };
        let note = |side: &str| format!("{side} split by sequence (test fraction {test_fraction}, seed {seed})");
        Ok((
            self.subset_placements(&ids(&train_units), &note("train"))?,
            self.subset_placements(&ids(&test_units), &note("test"))?,
        ))
    }

    /// A copy with readings of `kind` below `value` set to 0 (the kit's 25 g and 40 g copies).
    pub fn thresholded(&self, kind: ReadingKind, value: f32) -> Result<Dataset, DatasetError> {
        if !value.is_finite() {
            return Err(DatasetError::Invalid(format!("threshold must be a finite number, got {value}")));
        }
        let mut d = self.clone();
        for s in &mut d.samples {
            let r = match kind {
                ReadingKind::Calibrated => &mut s.calibrated,
                ReadingKind::Uncalibrated => &mut s.uncalibrated,
            };
            r.iter_mut().filter(|v| **v < value).for_each(|v| *v = 0.0);
        }
        d.info.threshold = Some(Threshold { kind, value });
        d.info.notes.push(format!("{kind:?} readings under {value} set to 0"));
        Ok(d)
    }

    /// Objects with their placement ids, for per-object experiments.
    pub fn placements_by_object(&self) -> Vec<(String, Vec<u32>)> {
        let mut out: Vec<(String, Vec<u32>)> = Vec::new();
        for p in &self.info.placements {
            match out.iter_mut().find(|(o, _)| *o == p.object) {
                Some((_, v)) => v.push(p.id),
                None => out.push((p.object.clone(), vec![p.id])),
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::super::generate::{generate, GenerateOptions};
    use super::*;
    use std::collections::HashSet;

    #[test]
    fn split_never_shares_a_placement() {
        let g = generate(&GenerateOptions {
            placements_per_object: Some(6),
            samples_per_placement: 3,
            ..GenerateOptions::quick(7)
        })
        .unwrap();
        let d = g.dataset;
        let (train, test) = d.split_by_placement(0.5, 42).unwrap();
        let tr: HashSet<u32> = train.info.placements.iter().map(|p| p.parent_id.unwrap()).collect();
        let te: HashSet<u32> = test.info.placements.iter().map(|p| p.parent_id.unwrap()).collect();
        assert!(tr.is_disjoint(&te));
        assert_eq!(tr.len() + te.len(), d.info.placements.len());
        assert_eq!(te.len(), d.info.placements.len() / 2);
        assert_eq!(train.samples.len() + test.samples.len(), d.samples.len());
        // Every test sample's centre is its parent placement's.
        for s in &test.samples {
            let parent = &d.info.placements[test.placement_of(s).parent_id.unwrap() as usize];
            assert_eq!([parent.x_mm, parent.y_mm], s.centre);
        }
        train.validate().unwrap();
        test.validate().unwrap();
        // Seeded: same seed same split, other seed another.
        let (_, again) = d.split_by_placement(0.5, 42).unwrap();
        assert_eq!(again, test);
        let (_, other) = d.split_by_placement(0.5, 43).unwrap();
        assert_ne!(other.info.placements, test.info.placements);
        assert!(d.split_by_placement(1.5, 1).is_err());
    }

    #[test]
    fn threshold_zeroes_small_readings() {
        let g = generate(&GenerateOptions {
            placements_per_object: Some(2),
            samples_per_placement: 2,
            ..GenerateOptions::quick(1)
        })
        .unwrap();
        let t = g.dataset.thresholded(ReadingKind::Calibrated, 25.0).unwrap();
        assert!(t.samples.iter().flat_map(|s| &s.calibrated).all(|v| *v == 0.0 || *v >= 25.0));
        assert!(t.samples.iter().flat_map(|s| &s.calibrated).any(|v| *v >= 25.0));
        let (r, _) = g.dataset.readings_and_targets(ReadingKind::Calibrated, Some(25.0));
        let (r2, _) = t.readings_and_targets(ReadingKind::Calibrated, None);
        assert_eq!(r, r2);
    }
}

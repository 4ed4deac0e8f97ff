//! Summary statistics of a data set: counts per object, value ranges of each reading kind,
//! flagged samples, and the spread of the true centres.

use super::{Dataset, ReadingKind};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;

/// Placements and samples of one object.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectCount {
    /// Object name.
    pub object: String,
    /// Placements.
    pub placements: usize,
    /// Samples.
    pub samples: usize,
}

/// Minimum, maximum and mean of a set of values.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ValueRange {
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
    /// Mean.
    pub mean: f64,
}

impl ValueRange {
    fn of(values: impl Iterator<Item = f64>) -> Option<ValueRange> {
        let (mut min, mut max, mut sum, mut n) = (f64::INFINITY, f64::NEG_INFINITY, 0.0, 0usize);
        for v in values {
            min = min.min(v);
            max = max.max(v);
            sum += v;
            n += 1;
        }
        (n > 0).then(|| ValueRange { min, max, mean: sum / n as f64 })
    }
}

/// The statistics `ncasense data stats` prints.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DatasetStats {
    /// Samples.
    pub samples: usize,
    /// Placements.
    pub placements: usize,
    /// Per object, in order of first appearance.
    pub per_object: Vec<ObjectCount>,
    /// Calibrated readings over all coils.
    pub calibrated: Option<ValueRange>,
    /// Uncalibrated readings over all coils.
    pub uncalibrated: Option<ValueRange>,
    /// Calibrated readings per coil (row-major).
    pub calibrated_per_coil: Vec<Option<ValueRange>>,
    /// Raw codes, when recorded.
    pub raw: Option<ValueRange>,
    /// Samples with at least one flagged coil.
    pub flagged_samples: usize,
    /// True centre x over placements, mm.
    pub centre_x: Option<ValueRange>,
    /// True centre y over placements, mm.
    pub centre_y: Option<ValueRange>,
}

impl Dataset {
    /// Compute the statistics.
    pub fn stats(&self) -> DatasetStats {
        let mut per_object: Vec<ObjectCount> = Vec::new();
        for p in &self.info.placements {
            match per_object.iter_mut().find(|o| o.object == p.object) {
                Some(o) => o.placements += 1,
                None => per_object.push(ObjectCount { object: p.object.clone(), placements: 1, samples: 0 }),
            }
        }
        for s in &self.samples {
            let name = self.object_of(s);
            if let Some(o) = per_object.iter_mut().find(|o| o.object == name) {
                o.samples += 1;
            }
        }
        let all =
            |kind: ReadingKind| ValueRange::of(self.samples.iter().flat_map(|s| s.readings(kind)).map(|v| *v as f64));
        DatasetStats {
            samples: self.samples.len(),
            placements: self.info.placements.len(),
            per_object,
            calibrated: all(ReadingKind::Calibrated),
            uncalibrated: all(ReadingKind::Uncalibrated),
            calibrated_per_coil: (0..self.coils())
                .map(|k| ValueRange::of(self.samples.iter().map(|s| s.calibrated[k] as f64)))
                .collect(),
            raw: ValueRange::of(self.samples.iter().filter_map(|s| s.raw.as_ref()).flatten().map(|c| *c as f64)),
            flagged_samples: self.samples.iter().filter(|s| s.flags.iter().any(|f| *f != 0)).count(),
            centre_x: ValueRange::of(self.info.placements.iter().map(|p| p.x_mm as f64)),
            centre_y: ValueRange::of(self.info.placements.iter().map(|p| p.y_mm as f64)),
        }
    }
}

impl DatasetStats {
    /// A Markdown summary.
    pub fn to_markdown(&self) -> String {
        let mut s = format!("# Data set\n\n{} samples in {} placements\n\n", self.samples, self.placements);
        s.push_str("| object | placements | samples |\n|---|---|---|\n");
        for o in &self.per_object {
            let _ = writeln!(s, "| {} | {} | {} |", o.object, o.placements, o.samples);
        }
        s.push_str("\n| values | min | max | mean |\n|---|---|---|---|\n");
        let row = |s: &mut String, name: &str, r: &Option<ValueRange>| {
            if let Some(r) = r {
                let _ = writeln!(s, "| {name} | {:.3} | {:.3} | {:.3} |", r.min, r.max, r.mean);
            }
        };
        row(&mut s, "calibrated (g)", &self.calibrated);
        row(&mut s, "uncalibrated", &self.uncalibrated);
        row(&mut s, "raw codes", &self.raw);
        row(&mut s, "centre x (mm)", &self.centre_x);
        row(&mut s, "centre y (mm)", &self.centre_y);
        for (k, r) in self.calibrated_per_coil.iter().enumerate() {
            row(&mut s, &format!("calibrated coil {k} (g)"), r);
        }
        let _ = writeln!(s, "\n{} samples with a flagged coil", self.flagged_samples);
        s
    }
}

#[cfg(test)]
mod tests {
    use super::super::generate::{generate, GenerateOptions};

    #[test]
    fn counts_add_up() {
        let g = generate(&GenerateOptions {
            placements_per_object: Some(3),
            samples_per_placement: 4,
            ..GenerateOptions::quick(5)
        })
        .unwrap();
        let st = g.dataset.stats();
        assert_eq!(st.placements, 27);
        assert_eq!(st.samples, 108);
        assert_eq!(st.per_object.len(), 9);
        assert!(st.per_object.iter().all(|o| o.placements == 3 && o.samples == 12));
        let c = st.calibrated.unwrap();
        assert!(c.max > c.min && c.max < 700.0);
        assert!(st.raw.unwrap().min > 2.0e7);
        assert!(st.to_markdown().contains("| B | 3 | 12 |"));
    }
}

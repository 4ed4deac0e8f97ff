//! What real boards' data have and the twin's lack, found and handled with a message each
//! ([`Dataset::for_evaluation`]): samples with flagged coils (LDC1614 error bits) are left
//! out, placements whose camera truth lies off the board are left out, a thresholded copy
//! (the kit's 25 g / 40 g folders) is named, objects not in the catalogue (unknown mass) are
//! named (accuracy still works), the row order of the readings is said, and a reading kind
//! that was never recorded (all zero) is reported missing.

use super::{Dataset, DatasetError, ReadingKind};

/// What [`Dataset::for_evaluation`] found and did, one message per quirk.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct QuirkReport {
    /// Samples left out because a coil was flagged.
    pub flagged_samples: usize,
    /// Placements left out because their true centre lies off the board (ids in the input).
    pub off_board_placements: Vec<u32>,
    /// One line per quirk, for the report.
    pub messages: Vec<String>,
}

impl Dataset {
    /// The reading kinds this set recorded: a kind whose every reading is 0 was not recorded
    /// (a live recording without a calibration writes zeros).
    pub fn reading_kinds(&self) -> Vec<ReadingKind> {
        [ReadingKind::Calibrated, ReadingKind::Uncalibrated]
            .into_iter()
            .filter(|&k| self.samples.iter().any(|s| s.readings(k).iter().any(|v| *v != 0.0)))
            .collect()
    }

    /// Which row order the readings are in, from the set's notes (the kit importer writes it).
    pub fn row_order(&self) -> String {
        self.info
            .notes
            .iter()
            .find(|n| n.starts_with("reading rows"))
            .cloned()
            .unwrap_or_else(|| "rows as recorded (SPEC §1 order: coil row 0 at -y)".into())
    }

    /// Placements whose true centre lies outside the board's extent.
    pub fn off_board_placements(&self) -> Vec<u32> {
        let e = self.info.geometry.extent();
        self.info
            .placements
            .iter()
            .filter(|p| {
                let (x, y) = (p.x_mm as f64, p.y_mm as f64);
                !(x >= e[0] && x <= e[2] && y >= e[1] && y <= e[3])
            })
            .map(|p| p.id)
            .collect()
    }

    /// The set ready for training and scoring: samples with a flagged coil and placements
    /// whose truth lies off the board left out, with a message for each quirk found
    /// (including thresholding, unknown masses and missing reading kinds, which change
    /// nothing). Refuses a set with no placement left.
    pub fn for_evaluation(&self) -> Result<(Dataset, QuirkReport), DatasetError> {
        let mut report = QuirkReport::default();
        let off = self.off_board_placements();
        let mut keep: Vec<u32> = self.info.placements.iter().map(|p| p.id).filter(|id| !off.contains(id)).collect();
        if !off.is_empty() {
            let e = self.info.geometry.extent();
            report.messages.push(format!(
                "{} placement(s) left out: their true centre lies off the board (x {} .. {} mm, y {} .. {} mm): ids {:?}",
                off.len(),
                e[0],
                e[2],
                e[1],
                e[3],
                off
            ));
        }
        report.off_board_placements = off;
        let mut d = if keep.len() == self.info.placements.len() {
            self.clone()
        } else {
            keep.sort_unstable();
            if keep.is_empty() {
                return Err(DatasetError::Invalid(format!(
                    "every one of the {} placements has its true centre off the board; nothing to evaluate",
                    self.info.placements.len()
                )));
            }
            self.subset_placements(&keep, "placements with the true centre off the board left out")?
        };
        report.flagged_samples = d.samples.iter().filter(|s| s.flags.iter().any(|f| *f != 0)).count();
        if report.flagged_samples > 0 {
            d.samples.retain(|s| s.flags.iter().all(|f| *f == 0));
            report.messages.push(format!(
                "{} sample(s) left out: a coil was flagged by the LDC1614 (error bits in the flags column)",
                report.flagged_samples
            ));
            if d.samples.is_empty() {
                return Err(DatasetError::Invalid("every sample has a flagged coil; nothing to evaluate".into()));
            }
        }
        if let Some(t) = self.info.threshold {
            report.messages.push(format!(
                "a thresholded copy: {:?} readings under {} were set to 0 (like the kit's 25 g / 40 g folders)",
                t.kind, t.value
            ));
        }
        let unknown: Vec<&str> =
            self.info.objects.iter().filter(|o| o.mass_g.is_none()).map(|o| o.name.as_str()).collect();
        if !unknown.is_empty() {
            report.messages.push(format!(
                "object(s) not in the catalogue, mass unknown: {} (accuracy is measured all the same)",
                unknown.join(", ")
            ));
        }
        for k in [ReadingKind::Calibrated, ReadingKind::Uncalibrated] {
            if !d.reading_kinds().contains(&k) {
                report.messages.push(format!("no {k:?} readings were recorded (all are 0)").to_lowercase());
            }
        }
        Ok((d, report))
    }
}

#[cfg(test)]
mod tests {
    use crate::{generate, GenerateOptions, ReadingKind};

    #[test]
    fn off_board_flagged_unknown_and_missing_kinds_are_named() {
        let mut d = generate(&GenerateOptions {
            placements_scale: 0.02,
            samples_per_placement: 3,
            ..GenerateOptions::quick(1)
        })
        .unwrap()
        .dataset;
        let (clean, rep) = d.for_evaluation().unwrap();
        assert_eq!((clean.samples.len(), rep.flagged_samples), (d.samples.len(), 0));
        assert!(rep.messages.is_empty(), "{:?}", rep.messages);
        d.info.placements[0].x_mm = 500.0;
        d.samples[5].flags[3] = 0x40;
        d.info.objects[0].mass_g = None;
        for s in &mut d.samples {
            s.calibrated.iter_mut().for_each(|v| *v = 0.0);
        }
        let (clean, rep) = d.for_evaluation().unwrap();
        assert_eq!(rep.off_board_placements, [0]);
        assert_eq!(rep.flagged_samples, 1);
        assert_eq!(clean.info.placements.len(), d.info.placements.len() - 1);
        assert!(clean.samples.iter().all(|s| s.flags.iter().all(|f| *f == 0)));
        assert_eq!(clean.reading_kinds(), [ReadingKind::Uncalibrated]);
        let all = rep.messages.join("\n");
        for needle in ["off the board", "flagged", "mass unknown", "no calibrated readings"] {
            assert!(all.contains(needle), "{needle}: {all}");
        }
        assert!(d.row_order().contains("as recorded"));
    }
}

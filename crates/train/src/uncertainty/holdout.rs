//! Holding placements out of an NCA's training so that its stated radius is calibrated on
//! positions it never saw (split conformal calibration).
//!
//! Why: calibrated on its own training samples, the radius is too small for new placements.
//! The NCA fits the positions it trains on more closely than new ones (on the twin's
//! paper-sized split, seed 1: 6.12 mm mean error on its training samples, 6.61 mm on the test
//! placements), so a radius that held 90 % of its training errors held only 83.7–87 % of the
//! test errors (README, "How sure is an estimate"). Errors on held-out placements are
//! exchangeable with those on test placements, so a radius fitted to cover 90 % of them covers
//! about 90 % of the test samples.
//!
//! How many: a placement's samples differ little (their errors are mostly the position's), so
//! the radius is only as precise as the number of held-out placements allows. A tenth of the
//! twin's 443 training placements (44) gave 85.0–92.6 % on the test split over four seeds; a
//! quarter (111) gave 88.2–92.0 %, for about 0.1 mm of mean error from training on fewer
//! placements. [`CALIBRATION_SHARE`] is a quarter.
//!
//! [`hold_out`] draws the held-out share from the *distinct true centres* of a training set:
//! every sample of a placement has its placement's centre, so a placement's samples stay on
//! one side (as a split by placement keeps them) without the data set's placement table,
//! for any training data (a data-set folder, a training-arrays file, built-in data).

use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::TrainingData;

/// The share of a training set's distinct centres (placements) `ncasense train` holds out of
/// an NCA's training to calibrate its stated radius on: a quarter (see the module docs).
pub const CALIBRATION_SHARE: f64 = 0.25;

/// The fewest distinct centres a training set needs for [`hold_out`] to hold some out; with
/// fewer, the radius is calibrated on the training samples themselves.
pub const MIN_CENTRES: usize = 10;

/// Why a training set could not be divided.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum HoldoutError {
    /// The share is outside `(0, 1)`.
    #[error("calibration share {0}: accepted range is 0 < share < 1")]
    Share(f64),
}

/// A training set divided into the samples an NCA trains on and the held-out samples its
/// radius is calibrated on; no true centre is on both sides.
#[derive(Clone, Debug, PartialEq)]
pub struct CalibrationSplit {
    /// The samples to train on (in their order in the set).
    pub fit: TrainingData,
    /// The held-out samples to calibrate on (in their order in the set).
    pub calibration: TrainingData,
    /// Distinct centres held out.
    pub held_out_centres: usize,
    /// Distinct centres in the whole set.
    pub centres: usize,
}

/// Hold out `round(share * centres)` (at least 1) of `data`'s distinct true centres, drawn with
/// `seed`, with every sample at them. `None` when the set has fewer than [`MIN_CENTRES`]
/// distinct centres (too few to hold some out and still train on the rest).
pub fn hold_out(data: &TrainingData, share: f64, seed: u64) -> Result<Option<CalibrationSplit>, HoldoutError> {
    if !(share > 0.0 && share < 1.0) {
        return Err(HoldoutError::Share(share));
    }
    // Group samples by their exact centre, groups numbered in order of first appearance.
    let key = |t: &[f32; 2]| (t[0].to_bits(), t[1].to_bits());
    let mut group_of = std::collections::HashMap::new();
    let groups: Vec<usize> = data
        .targets
        .iter()
        .map(|t| {
            let next = group_of.len();
            *group_of.entry(key(t)).or_insert(next)
        })
        .collect();
    let centres = group_of.len();
    if centres < MIN_CENTRES {
        return Ok(None);
    }
    let mut order: Vec<usize> = (0..centres).collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    let n_held = ((centres as f64 * share).round() as usize).clamp(1, centres - 1);
    let mut held = vec![false; centres];
    for &g in &order[..n_held] {
        held[g] = true;
    }
    let cells = data.rows * data.cols;
    let empty = || TrainingData { rows: data.rows, cols: data.cols, readings: Vec::new(), targets: Vec::new() };
    let (mut fit, mut calibration) = (empty(), empty());
    for (i, &g) in groups.iter().enumerate() {
        let side = if held[g] { &mut calibration } else { &mut fit };
        side.readings.extend_from_slice(&data.readings[i * cells..(i + 1) * cells]);
        side.targets.push(data.targets[i]);
    }
    Ok(Some(CalibrationSplit { fit, calibration, held_out_centres: n_held, centres }))
}

/// What `ncasense train` holds out of an NCA's training to calibrate its stated radius on:
/// [`hold_out`] of [`CALIBRATION_SHARE`] of `data`'s centres, drawn with a seed derived from the
/// training's `seed` (`None`: too few centres; calibrate on `data` itself).
pub fn for_calibration(data: &TrainingData, seed: u64) -> Result<Option<CalibrationSplit>, HoldoutError> {
    hold_out(data, CALIBRATION_SHARE, seed ^ 0xca1b_0a7e)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `centres` placements of `per` samples each, interleaved (placement `i % centres`).
    fn set(centres: usize, per: usize) -> TrainingData {
        let n = centres * per;
        let targets: Vec<[f32; 2]> = (0..n).map(|i| [(i % centres) as f32 * 1.5, -((i % centres) as f32)]).collect();
        let readings: Vec<f32> = (0..n * 4).map(|v| v as f32).collect();
        TrainingData::new(2, 2, readings, targets).unwrap()
    }

    #[test]
    fn held_out_centres_are_never_trained_on_and_every_sample_lands_once() {
        let data = set(40, 5);
        let s = hold_out(&data, 0.1, 3).unwrap().unwrap();
        assert_eq!((s.centres, s.held_out_centres), (40, 4));
        assert_eq!(s.calibration.targets.len(), 4 * 5, "a centre's samples go together");
        assert_eq!(s.fit.targets.len() + s.calibration.targets.len(), data.targets.len());
        assert!(s.calibration.targets.iter().all(|t| !s.fit.targets.contains(t)), "no centre on both sides");
        // Readings travel with their sample.
        for side in [&s.fit, &s.calibration] {
            side.validate().unwrap();
            for (k, t) in side.targets.iter().enumerate() {
                let reading = &side.readings[k * 4..k * 4 + 4];
                let found = (0..data.targets.len())
                    .any(|i| data.targets[i] == *t && data.readings[i * 4..i * 4 + 4] == *reading);
                assert!(found, "sample {k} ({t:?}, {reading:?}) is a sample of the set");
            }
        }
        assert_eq!(hold_out(&data, 0.1, 3).unwrap(), Some(s.clone()), "seeded");
        assert_ne!(hold_out(&data, 0.1, 4).unwrap().unwrap().calibration, s.calibration, "the seed draws");
    }

    #[test]
    fn too_few_centres_or_a_bad_share() {
        assert_eq!(hold_out(&set(MIN_CENTRES - 1, 50), 0.5, 0).unwrap(), None);
        let s = hold_out(&set(MIN_CENTRES, 2), 0.01, 0).unwrap().unwrap();
        assert_eq!(s.held_out_centres, 1, "at least one centre is held out");
        let s = hold_out(&set(MIN_CENTRES, 2), 0.99, 0).unwrap().unwrap();
        assert_eq!(s.held_out_centres, MIN_CENTRES - 1, "at least one centre is trained on");
        for bad in [0.0, 1.0, -0.5, f64::NAN] {
            let e = hold_out(&set(20, 1), bad, 0).unwrap_err();
            assert!(e.to_string().contains("0 < share < 1"), "{e}");
        }
    }
}

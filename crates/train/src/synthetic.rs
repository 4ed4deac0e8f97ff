//! A small synthetic stand-in for real sensor data, for the absolute variant, until the board
//! twin (module `board`) provides physically modelled data sets.
//!
//! **Stand-in, not a sensor model.** A disc of random radius and load is pressed at a random
//! centre on the 4 x 4 board of SPEC §1 (30 mm coils at 37.5 mm pitch); each coil reads the
//! force on its own area: the overlap area of the disc with the coil's 30 mm square times the
//! disc's pressure (load / disc area), in newtons. No foam, crosstalk, saturation, calibration
//! or noise. It gives the trainer and the benchmarks a task of the real shape (readings that
//! tell where the load is) without pretending to be the sensor.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::data::TrainingData;

/// Settings of [`disc_press`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DiscPressConfig {
    /// Samples to make.
    pub samples: usize,
    /// Board rows (coils).
    pub rows: usize,
    /// Board columns (coils).
    pub cols: usize,
    /// Coil pitch, mm.
    pub pitch_mm: f32,
    /// Coil side, mm.
    pub coil_mm: f32,
    /// Disc radius range, mm.
    pub radius_mm: [f32; 2],
    /// Load range, N.
    pub load_n: [f32; 2],
    /// Seed.
    pub seed: u64,
}

impl Default for DiscPressConfig {
    fn default() -> Self {
        DiscPressConfig {
            samples: 1000,
            rows: 4,
            cols: 4,
            pitch_mm: 37.5,
            coil_mm: 30.0,
            radius_mm: [15.0, 30.0],
            load_n: [0.5, 6.0],
            seed: 0,
        }
    }
}

/// Sub-samples per coil side for the overlap area (midpoint rule).
const SUBSAMPLES: usize = 40;

/// Area (mm²) of the disc (`centre`, `radius`) inside the axis-aligned square of side `side`
/// centred at `square`, by the midpoint rule on a 40 x 40 grid.
pub fn disc_square_overlap(centre: [f32; 2], radius: f32, square: [f32; 2], side: f32) -> f32 {
    let h = side / SUBSAMPLES as f32;
    let r2 = radius * radius;
    let mut inside = 0usize;
    for i in 0..SUBSAMPLES {
        let y = square[1] - side / 2.0 + (i as f32 + 0.5) * h - centre[1];
        for j in 0..SUBSAMPLES {
            let x = square[0] - side / 2.0 + (j as f32 + 0.5) * h - centre[0];
            if x * x + y * y <= r2 {
                inside += 1;
            }
        }
    }
    inside as f32 * h * h
}

/// Make the stand-in data set: centres uniform over the square spanned by the outer coils'
/// centres, radius and load uniform in their ranges. Targets in board millimetres.
pub fn disc_press(config: &DiscPressConfig) -> TrainingData {
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let (rows, cols, p) = (config.rows.max(1), config.cols.max(1), config.pitch_mm);
    let half_x = (cols as f32 - 1.0) / 2.0 * p;
    let half_y = (rows as f32 - 1.0) / 2.0 * p;
    let mut readings = Vec::with_capacity(config.samples * rows * cols);
    let mut targets = Vec::with_capacity(config.samples);
    let range = |rng: &mut ChaCha8Rng, r: [f32; 2]| if r[1] > r[0] { rng.gen_range(r[0]..r[1]) } else { r[0] };
    for _ in 0..config.samples {
        let centre = [range(&mut rng, [-half_x, half_x]), range(&mut rng, [-half_y, half_y])];
        let radius = range(&mut rng, config.radius_mm);
        let load = range(&mut rng, config.load_n);
        let pressure = load / (std::f32::consts::PI * radius * radius);
        for r in 0..rows {
            for q in 0..cols {
                let coil = ncasense_agent::cell_position(rows, cols, p, r, q);
                readings.push(disc_square_overlap(centre, radius, coil, config.coil_mm) * pressure);
            }
        }
        targets.push(centre);
    }
    TrainingData { rows, cols, readings, targets }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlap_of_a_covering_disc_is_the_coil_and_far_discs_read_zero() {
        let a = disc_square_overlap([0.0, 0.0], 100.0, [0.0, 0.0], 30.0);
        assert!((a - 900.0).abs() < 1e-3);
        assert_eq!(disc_square_overlap([100.0, 0.0], 20.0, [0.0, 0.0], 30.0), 0.0);
        let small = disc_square_overlap([0.0, 0.0], 10.0, [0.0, 0.0], 30.0);
        assert!((small - std::f32::consts::PI * 100.0).abs() / 314.0 < 0.05, "{small}");
    }

    #[test]
    fn data_are_valid_and_the_load_is_under_the_centre() {
        let d = disc_press(&DiscPressConfig { samples: 50, ..Default::default() });
        d.validate().unwrap();
        assert_eq!(d.len(), 50);
        for i in 0..d.len() {
            let r = d.reading(i);
            let best = (0..16).max_by(|&a, &b| r[a].total_cmp(&r[b])).unwrap();
            let pos = ncasense_agent::cell_position(4, 4, 37.5, best / 4, best % 4);
            let t = d.targets[i];
            // The coil that reads most is the one nearest the centre or a neighbour of it.
            assert!((pos[0] - t[0]).abs() <= 37.5 + 1e-3 && (pos[1] - t[1]).abs() <= 37.5 + 1e-3);
            assert!(r.iter().sum::<f32>() > 0.0);
        }
    }
}

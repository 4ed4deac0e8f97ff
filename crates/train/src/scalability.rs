//! The scalability data of SPEC §3: binary contact masks of random tetrominoes on a board of
//! tiles (8 x 8 for training), with the tetromino's centre as the target, in tiles, in the
//! board frame (`cell_position` with pitch 1). The relative variant is trained on these and
//! evaluated on boards from 4 x 4 to 100 x 100.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::data::TrainingData;

/// A polygon outline in unit squares (one unit = one tile).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Outline {
    /// Name of the shape.
    pub name: &'static str,
    /// Vertices in order (either orientation).
    pub vertices: &'static [[f32; 2]],
}

/// The seven tetrominoes of SPEC §2, in unit squares.
pub const TETROMINOES: [Outline; 7] = [
    Outline { name: "L", vertices: &[[0., 0.], [0., 3.], [1., 3.], [1., 1.], [2., 1.], [2., 0.]] },
    Outline { name: "J", vertices: &[[0., 0.], [0., 1.], [1., 1.], [1., 3.], [2., 3.], [2., 0.]] },
    Outline { name: "S", vertices: &[[0., 0.], [0., 1.], [1., 1.], [1., 2.], [3., 2.], [3., 1.], [2., 1.], [2., 0.]] },
    Outline { name: "Z", vertices: &[[0., 2.], [2., 2.], [2., 1.], [3., 1.], [3., 0.], [1., 0.], [1., 1.], [0., 1.]] },
    Outline { name: "T", vertices: &[[0., 0.], [0., 1.], [1., 1.], [1., 2.], [2., 2.], [2., 1.], [3., 1.], [3., 0.]] },
    Outline { name: "O", vertices: &[[0., 0.], [0., 2.], [2., 2.], [2., 0.]] },
    Outline { name: "I", vertices: &[[0., 0.], [0., 1.], [4., 1.], [4., 0.]] },
];

/// How shapes are placed on the board.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Placement {
    /// Rotations by multiples of 90 degrees and whole-tile offsets: the shape covers whole
    /// tiles, so the contact mask is the shape itself (the default).
    #[default]
    Grid,
    /// Any rotation angle and any offset; a tile is in contact when its centre lies inside.
    Free,
}

/// Settings of [`scalability_data`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ScalabilityConfig {
    /// Board rows (8).
    pub rows: usize,
    /// Board columns (8).
    pub cols: usize,
    /// Samples (1000).
    pub samples: usize,
    /// Placement.
    pub placement: Placement,
    /// Seed.
    pub seed: u64,
}

impl Default for ScalabilityConfig {
    fn default() -> Self {
        ScalabilityConfig { rows: 8, cols: 8, samples: 1000, placement: Placement::Grid, seed: 0 }
    }
}

/// Area centroid of a simple polygon (shoelace formula).
pub fn polygon_centroid(v: &[[f32; 2]]) -> [f32; 2] {
    let (mut a, mut cx, mut cy) = (0.0f64, 0.0f64, 0.0f64);
    for i in 0..v.len() {
        let (p, q) = (v[i], v[(i + 1) % v.len()]);
        let cross = p[0] as f64 * q[1] as f64 - q[0] as f64 * p[1] as f64;
        a += cross;
        cx += (p[0] + q[0]) as f64 * cross;
        cy += (p[1] + q[1]) as f64 * cross;
    }
    [(cx / (3.0 * a)) as f32, (cy / (3.0 * a)) as f32]
}

/// Whether a point is inside a polygon (even-odd rule).
pub fn inside(v: &[[f32; 2]], p: [f32; 2]) -> bool {
    let mut ins = false;
    let mut j = v.len() - 1;
    for i in 0..v.len() {
        let (a, b) = (v[i], v[j]);
        if (a[1] > p[1]) != (b[1] > p[1]) && p[0] < (b[0] - a[0]) * (p[1] - a[1]) / (b[1] - a[1]) + a[0] {
            ins = !ins;
        }
        j = i;
    }
    ins
}

/// The binary contact mask (`rows * cols`, row-major, 1 = contact) of a polygon given in the
/// board frame in tiles: a tile touches when its centre lies inside.
pub fn rasterize(v: &[[f32; 2]], rows: usize, cols: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(rows * cols);
    for r in 0..rows {
        for q in 0..cols {
            let p = ncasense_agent::cell_position(rows, cols, 1.0, r, q);
            out.push(if inside(v, p) { 1.0 } else { 0.0 });
        }
    }
    out
}

/// Place an outline at random (rotation, then offset keeping it on the board); returns the
/// placed vertices in the board frame (tiles).
pub fn place<R: Rng + ?Sized>(
    shape: &Outline,
    rows: usize,
    cols: usize,
    placement: Placement,
    rng: &mut R,
) -> Vec<[f32; 2]> {
    // Grid placement turns about the origin, so integer vertices stay integer; free
    // placement turns about the centroid.
    let c = match placement {
        Placement::Grid => [0.0, 0.0],
        Placement::Free => polygon_centroid(shape.vertices),
    };
    let angle = match placement {
        Placement::Grid => rng.gen_range(0..4) as f32 * std::f32::consts::FRAC_PI_2,
        Placement::Free => rng.gen_range(0.0..std::f32::consts::TAU),
    };
    let (s, co) = angle.sin_cos();
    let mut v: Vec<[f32; 2]> = shape
        .vertices
        .iter()
        .map(|p| {
            let (x, y) = (p[0] - c[0], p[1] - c[1]);
            [co * x - s * y, s * x + co * y]
        })
        .collect();
    if placement == Placement::Grid {
        for p in v.iter_mut() {
            *p = [p[0].round_ties_even_if_near(), p[1].round_ties_even_if_near()];
        }
    }
    let min_x = v.iter().map(|p| p[0]).fold(f32::INFINITY, f32::min);
    let max_x = v.iter().map(|p| p[0]).fold(f32::NEG_INFINITY, f32::max);
    let min_y = v.iter().map(|p| p[1]).fold(f32::INFINITY, f32::min);
    let max_y = v.iter().map(|p| p[1]).fold(f32::NEG_INFINITY, f32::max);
    let (w, h) = (cols as f32, rows as f32);
    // Offsets that keep the bounding box on the board (left edge at -w/2).
    let (lo_x, hi_x) = (-w / 2.0 - min_x, w / 2.0 - max_x);
    let (lo_y, hi_y) = (-h / 2.0 - min_y, h / 2.0 - max_y);
    let pick = |rng: &mut R, lo: f32, hi: f32| -> f32 {
        if hi <= lo {
            return (lo + hi) / 2.0;
        }
        match placement {
            Placement::Free => rng.gen_range(lo..=hi),
            // Whole-tile offsets from the lowest: the vertices (integers) land on tile corners.
            Placement::Grid => lo + rng.gen_range(0..=(hi - lo + 1e-4).floor() as i64) as f32,
        }
    };
    let (ox, oy) = (pick(rng, lo_x, hi_x), pick(rng, lo_y, hi_y));
    v.iter().map(|p| [p[0] + ox, p[1] + oy]).collect()
}

/// Rounding that snaps values within 1e-4 of a multiple of 0.5 onto it (rotations by
/// multiples of 90 degrees leave tiny errors).
trait Snap {
    fn round_ties_even_if_near(self) -> Self;
}

impl Snap for f32 {
    fn round_ties_even_if_near(self) -> f32 {
        let h = (self * 2.0).round() / 2.0;
        if (self - h).abs() < 1e-4 {
            h
        } else {
            self
        }
    }
}

/// Make the scalability data: random tetrominoes, random placement; target = the shape's
/// area centroid in tiles (board frame). Samples whose mask has no contact are drawn again.
pub fn scalability_data(config: &ScalabilityConfig) -> TrainingData {
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let (rows, cols) = (config.rows.max(1), config.cols.max(1));
    let mut readings = Vec::with_capacity(config.samples * rows * cols);
    let mut targets = Vec::with_capacity(config.samples);
    while targets.len() < config.samples {
        let shape = &TETROMINOES[rng.gen_range(0..TETROMINOES.len())];
        let v = place(shape, rows, cols, config.placement, &mut rng);
        let mask = rasterize(&v, rows, cols);
        if mask.iter().all(|&m| m == 0.0) {
            continue;
        }
        readings.extend_from_slice(&mask);
        targets.push(polygon_centroid(&v));
    }
    TrainingData { rows, cols, readings, targets }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_tetrominoes_cover_four_tiles_centred_on_the_target() {
        let d = scalability_data(&ScalabilityConfig { samples: 200, ..Default::default() });
        d.validate().unwrap();
        for i in 0..d.len() {
            let m = d.reading(i);
            let tiles: Vec<usize> = (0..64).filter(|&k| m[k] == 1.0).collect();
            assert_eq!(tiles.len(), 4, "sample {i}");
            let mean = tiles.iter().fold([0.0f32; 2], |a, &k| {
                let p = ncasense_agent::cell_position(8, 8, 1.0, k / 8, k % 8);
                [a[0] + p[0] / 4.0, a[1] + p[1] / 4.0]
            });
            let t = d.targets[i];
            assert!((mean[0] - t[0]).abs() < 1e-4 && (mean[1] - t[1]).abs() < 1e-4, "{mean:?} vs {t:?}");
        }
    }

    #[test]
    fn free_placement_stays_on_the_board() {
        let d = scalability_data(&ScalabilityConfig { samples: 100, placement: Placement::Free, ..Default::default() });
        for t in &d.targets {
            assert!(t[0].abs() < 4.0 && t[1].abs() < 4.0);
        }
        assert_eq!(polygon_centroid(TETROMINOES[5].vertices), [1.0, 1.0]);
    }
}

//! Where a simulated board's readings come from: the [`ReadingSource`] trait, and
//! [`OverlapModel`], a small stand-in board model used until (and besides) the full twin of
//! [`ncasense_board`].
//!
//! The overlap model, in four documented steps:
//! 1. the object's contact face (a disc, a square, a hexagon or a polyomino of 25 mm squares,
//!    from its catalogue name) is placed at (x, y) with a rotation;
//! 2. each coil's share of the face is its overlap area, measured on a 16 x 16 grid of points in
//!    the coil's 30 mm square, over the face's area; uniform pressure gives the coil
//!    `mass x share` grams, plus [`OverlapModel::CROSSTALK`] of each edge neighbour's load;
//! 3. the load saturates smoothly at [`OverlapModel::SATURATION_G`] (about 6.7 N);
//! 4. the code falls linearly from the coil's idle code (about 25.2 million: an 18 uH, 100 pF
//!    tank at 3.75 MHz against a 40 MHz reference) by the coil's sensitivity (codes per gram,
//!    with a +-10 % per-coil spread drawn from the seed), plus Gaussian noise.

use ldc1614::{ChannelReading, ErrorFlags, MAX_CODE};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

pub use ncasense_board::motion::PlacedObject;

/// Anything that turns what lies on the board into one scan of channel readings.
pub trait ReadingSource {
    /// Channels per scan (16 for the 4 x 4 board), row-major coils.
    fn channels(&self) -> usize;
    /// Whether `object` names an object this source can simulate.
    fn knows_object(&self, object: &str) -> bool;
    /// One scan with `object` on the board (or nothing).
    fn scan(&mut self, object: Option<&PlacedObject>) -> Vec<ChannelReading>;
}

/// A contact face the overlap model knows, in its own frame (centred on its centroid), mm.
#[derive(Clone, Debug, PartialEq)]
pub enum Face {
    /// A disc of this radius.
    Disc(f64),
    /// A square of this side.
    Square(f64),
    /// A regular hexagon of this circumradius.
    Hexagon(f64),
    /// A union of unit squares of this side at these integer cells (centred on the union's
    /// centroid).
    Polyomino(f64, Vec<[i32; 2]>),
}

impl Face {
    /// The face and mass (g) of a catalogue object.
    pub fn catalogue(name: &str) -> Option<(Face, f64)> {
        let poly = |cells: &[[i32; 2]]| Face::Polyomino(25.0, cells.to_vec());
        Some(match name {
            "A" => (Face::Disc(25.0), 150.0),
            "B" => (Face::Square(72.0), 500.0),
            "H" => (Face::Hexagon(25.0), 100.0),
            "L" => (poly(&[[0, 0], [0, 1], [0, 2], [1, 0]]), 72.0),
            "J" => (poly(&[[1, 0], [1, 1], [1, 2], [0, 0]]), 72.0),
            "S" => (poly(&[[0, 0], [1, 0], [1, 1], [2, 1]]), 72.0),
            "Z" => (poly(&[[1, 0], [2, 0], [0, 1], [1, 1]]), 72.0),
            "T" => (poly(&[[0, 0], [1, 0], [2, 0], [1, 1]]), 72.0),
            "O" => (poly(&[[0, 0], [1, 0], [0, 1], [1, 1]]), 72.0),
            "I" => (poly(&[[0, 0], [1, 0], [2, 0], [3, 0]]), 72.0),
            "X" => (poly(&[[1, 0], [0, 1], [1, 1], [2, 1], [1, 2]]), 72.0),
            _ => return None,
        })
    }

    /// Whether the point (u, v), in the face's frame, lies on the face.
    pub fn contains(&self, u: f64, v: f64) -> bool {
        match self {
            Face::Disc(r) => u * u + v * v <= r * r,
            Face::Square(s) => u.abs() <= s / 2.0 && v.abs() <= s / 2.0,
            Face::Hexagon(r) => {
                // Vertices at 0, 60, ... degrees: |v| <= r sqrt3/2 and the two slanted sides.
                let h = r * 3f64.sqrt() / 2.0;
                v.abs() <= h && 3f64.sqrt() * u.abs() + v.abs() <= 2.0 * h
            }
            Face::Polyomino(unit, cells) => {
                let n = cells.len() as f64;
                let cx = cells.iter().map(|c| c[0] as f64 + 0.5).sum::<f64>() / n;
                let cy = cells.iter().map(|c| c[1] as f64 + 0.5).sum::<f64>() / n;
                let (gx, gy) = (u / unit + cx, v / unit + cy);
                cells
                    .iter()
                    .any(|c| gx >= c[0] as f64 && gx < c[0] as f64 + 1.0 && gy >= c[1] as f64 && gy < c[1] as f64 + 1.0)
            }
        }
    }

    /// The face's area, mm².
    pub fn area(&self) -> f64 {
        match self {
            Face::Disc(r) => std::f64::consts::PI * r * r,
            Face::Square(s) => s * s,
            Face::Hexagon(r) => 1.5 * 3f64.sqrt() * r * r,
            Face::Polyomino(unit, cells) => unit * unit * cells.len() as f64,
        }
    }
}

/// The stand-in board model described in the module docs.
#[derive(Clone, Debug)]
pub struct OverlapModel {
    rows: usize,
    cols: usize,
    pitch: f64,
    coil_size: f64,
    idle_codes: Vec<f64>,
    sensitivity: Vec<f64>,
    noise_codes: f64,
    rng: ChaCha8Rng,
}

impl OverlapModel {
    /// Share of a coil's load seen by each edge neighbour (SPEC §1: 1.57 %).
    pub const CROSSTALK: f64 = 0.0157;
    /// Load at which a coil saturates, grams (6.72 N / 9.81).
    pub const SATURATION_G: f64 = 685.0;
    /// Idle code: 3.75 MHz x 2^28 / 40 MHz.
    pub const IDLE_CODE: f64 = 25_165_824.0;
    /// Mean code change per gram of load.
    pub const CODES_PER_GRAM: f64 = 1200.0;

    /// The paper's 4 x 4 board (30 mm coils, 37.5 mm pitch), each coil's idle code and
    /// sensitivity drawn from `seed`, with `noise_codes` standard deviation of sample noise.
    pub fn paper(seed: u64, noise_codes: f64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let n = 16;
        let idle_codes = (0..n).map(|_| Self::IDLE_CODE * (1.0 + rng.gen_range(-0.02..0.02))).collect();
        let sensitivity = (0..n).map(|_| Self::CODES_PER_GRAM * (1.0 + rng.gen_range(-0.1..0.1))).collect();
        OverlapModel {
            rows: 4,
            cols: 4,
            pitch: 37.5,
            coil_size: 30.0,
            idle_codes,
            sensitivity,
            noise_codes: noise_codes.max(0.0),
            rng,
        }
    }

    /// Grams on each coil (steps 1-3 of the module docs), row-major.
    pub fn loads(&self, object: &PlacedObject) -> Vec<f64> {
        let n = self.rows * self.cols;
        let Some((face, mass)) = Face::catalogue(&object.object) else { return vec![0.0; n] };
        let (sin, cos) = object.angle_deg.to_radians().sin_cos();
        const GRID: usize = 16;
        let cell_area = (self.coil_size / GRID as f64).powi(2);
        let mut direct = vec![0.0; n];
        for (k, load) in direct.iter_mut().enumerate() {
            let (row, col) = (k / self.cols, k % self.cols);
            let cx = -(self.cols as f64) * self.pitch / 2.0 + (col as f64 + 0.5) * self.pitch;
            let cy = -(self.rows as f64) * self.pitch / 2.0 + (row as f64 + 0.5) * self.pitch;
            let mut hits = 0usize;
            for i in 0..GRID {
                for j in 0..GRID {
                    let x = cx - self.coil_size / 2.0 + (j as f64 + 0.5) * self.coil_size / GRID as f64;
                    let y = cy - self.coil_size / 2.0 + (i as f64 + 0.5) * self.coil_size / GRID as f64;
                    let (dx, dy) = (x - object.x, y - object.y);
                    // Into the face's frame: rotate by -angle.
                    if face.contains(cos * dx + sin * dy, -sin * dx + cos * dy) {
                        hits += 1;
                    }
                }
            }
            *load = mass * hits as f64 * cell_area / face.area();
        }
        let mut spread = direct.clone();
        for (k, &load) in direct.iter().enumerate() {
            let (row, col) = (k / self.cols, k % self.cols);
            let neighbours = [(0, 1), (0, -1), (1, 0), (-1, 0)];
            for (dr, dc) in neighbours {
                let (r, c) = (row as i64 + dr, col as i64 + dc);
                if r >= 0 && c >= 0 && (r as usize) < self.rows && (c as usize) < self.cols {
                    spread[r as usize * self.cols + c as usize] += Self::CROSSTALK * load;
                }
            }
        }
        spread.iter().map(|&g| Self::SATURATION_G * (g / Self::SATURATION_G).tanh()).collect()
    }
}

impl ReadingSource for OverlapModel {
    fn channels(&self) -> usize {
        self.rows * self.cols
    }

    fn knows_object(&self, object: &str) -> bool {
        Face::catalogue(object).is_some()
    }

    fn scan(&mut self, object: Option<&PlacedObject>) -> Vec<ChannelReading> {
        let loads = object.map(|o| self.loads(o)).unwrap_or_else(|| vec![0.0; self.channels()]);
        let noise = Normal::new(0.0, self.noise_codes).expect("noise sd is finite and >= 0");
        (0..self.channels())
            .map(|k| {
                let ideal = self.idle_codes[k] - self.sensitivity[k] * loads[k] + noise.sample(&mut self.rng);
                let code = ideal.round().clamp(0.0, MAX_CODE as f64) as u32;
                ChannelReading { code, flags: ErrorFlags::NONE }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn placed(object: &str, x: f64, y: f64, angle_deg: f64) -> PlacedObject {
        PlacedObject { object: object.into(), x, y, angle_deg }
    }

    #[test]
    fn square_on_one_coil_loads_that_coil() {
        let m = OverlapModel::paper(1, 0.0);
        // The 72 mm square B centred on coil (1, 1) at (-18.75, -18.75).
        let loads = m.loads(&placed("B", -18.75, -18.75, 0.0));
        let heaviest = (0..16).max_by(|&a, &b| loads[a].total_cmp(&loads[b])).unwrap();
        assert_eq!(heaviest, 5);
        // The 72 mm square covers coil 5 fully: 900 / 5184 of 500 g, plus crosstalk.
        assert!((loads[5] - 500.0 * 900.0 / 5184.0).abs() < 10.0, "{}", loads[5]);
        let total: f64 = loads.iter().sum();
        assert!(total < 500.0 && total > 200.0, "{total}");
    }

    #[test]
    fn off_board_object_gives_no_load_and_rotation_matters() {
        let m = OverlapModel::paper(1, 0.0);
        assert!(m.loads(&placed("A", 500.0, 0.0, 0.0)).iter().all(|&g| g == 0.0));
        let a = m.loads(&placed("I", 0.0, 18.75, 0.0));
        let b = m.loads(&placed("I", 0.0, 18.75, 90.0));
        assert!(a.iter().zip(&b).any(|(p, q)| (p - q).abs() > 5.0));
        assert!(m.loads(&placed("nope", 0.0, 0.0, 0.0)).iter().all(|&g| g == 0.0));
    }

    #[test]
    fn codes_fall_under_load() {
        let mut m = OverlapModel::paper(2, 0.0);
        let idle = m.scan(None);
        let loaded = m.scan(Some(&placed("A", 18.75, 18.75, 0.0)));
        assert!(loaded[10].code + 20_000 < idle[10].code);
        assert!((loaded[0].code as i64 - idle[0].code as i64).abs() < 10);
        assert!(idle.iter().all(|r| (20_000_000..30_000_000).contains(&r.code)));
    }

    #[test]
    fn face_areas_match_membership() {
        for name in ["A", "B", "H", "L", "X"] {
            let (face, _) = Face::catalogue(name).unwrap();
            let mut hits = 0;
            for i in 0..200 {
                for j in 0..200 {
                    if face.contains(-100.0 + i as f64, -100.0 + j as f64) {
                        hits += 1;
                    }
                }
            }
            let rel = (hits as f64 - face.area()).abs() / face.area();
            assert!(rel < 0.05, "{name}: {hits} vs {}", face.area());
        }
    }
}

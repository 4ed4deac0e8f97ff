//! Objects moving on the twin: a [`PathSpec`] (a straight line, a circle or a wandering walk
//! at a given speed and rotation rate) turned into one [`Placement`] per frame, and
//! [`BoardTwin::record_motion`], which records a sequence of frames the way
//! [`BoardTwin::record_placement`] records an object lying still.
//!
//! The centre moves inside a rectangle (the board's extent shrunk by the object's reach, see
//! [`free_region`]) and is reflected at its edges like a billiard ball, so a path of any length
//! stays on the board and the speed along it is exactly the given one. The angle turns at the
//! rotation rate from a random start. Paths are drawn from the caller's random stream, so a
//! seed fixes them.

use super::geometry::BoardGeometry;
use super::objects::{ObjectShape, Placement};
use super::twin::{normal, BoardTwin, PlacementRecording};
use rand::Rng;
use rand_distr::Distribution;
use serde::{Deserialize, Serialize};

/// The fastest path speed accepted, mm/s (the paper's board is 150 mm across).
pub const MAX_PATH_SPEED_MM_S: f64 = 5_000.0;
/// The fastest rotation rate accepted, degrees per second (either sign).
pub const MAX_ROTATION_DEG_S: f64 = 3_600.0;
/// The largest circle radius accepted, mm.
pub const MAX_RADIUS_MM: f64 = 10_000.0;
/// The largest heading diffusion of a walk accepted, rad/√s.
pub const MAX_TURN_RAD_SQRT_S: f64 = 100.0;
/// The slowest frame rate accepted, Hz.
pub const MIN_FRAME_RATE_HZ: f64 = 0.1;
/// The fastest frame rate accepted, Hz.
pub const MAX_FRAME_RATE_HZ: f64 = 10_000.0;

/// The shape of a path.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum PathShape {
    /// From a random start in a random direction, straight on (reflected at the edges).
    Line,
    /// Round a circle of this radius (mm) about a random centre, in a random direction; the
    /// radius shrinks to fit the free region when it does not.
    Circle {
        /// Radius, mm (0 < r <= [`MAX_RADIUS_MM`]).
        radius_mm: f64,
    },
    /// At constant speed, the heading wandering as a Brownian motion (reflected at the edges).
    Walk {
        /// Standard deviation of the heading's change over one second, rad (0..=[`MAX_TURN_RAD_SQRT_S`]).
        turn_rad_per_sqrt_s: f64,
    },
}

/// A path and how fast it is run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PathSpec {
    /// The path's shape.
    pub shape: PathShape,
    /// Speed of the centre along the path, mm/s (0..=[`MAX_PATH_SPEED_MM_S`]).
    pub speed_mm_s: f64,
    /// Rotation rate of the object, degrees per second, counter-clockwise positive.
    pub rotation_deg_s: f64,
}

/// Why a path cannot be run.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum PathError {
    /// The speed is out of range.
    #[error("path speed {0} mm/s: accepted range is 0..={MAX_PATH_SPEED_MM_S} mm/s")]
    Speed(f64),
    /// The rotation rate is out of range.
    #[error("rotation rate {0} deg/s: accepted range is -{MAX_ROTATION_DEG_S}..={MAX_ROTATION_DEG_S} deg/s")]
    Rotation(f64),
    /// The circle's radius is out of range.
    #[error("circle radius {0} mm: accepted range is 0 < radius <= {MAX_RADIUS_MM} mm")]
    Radius(f64),
    /// The walk's heading diffusion is out of range.
    #[error("walk turn {0} rad/sqrt(s): accepted range is 0..={MAX_TURN_RAD_SQRT_S}")]
    Turn(f64),
    /// The frame rate is out of range.
    #[error("frame rate {0} Hz: accepted range is {MIN_FRAME_RATE_HZ}..={MAX_FRAME_RATE_HZ} Hz")]
    FrameRate(f64),
}

impl PathSpec {
    /// Check every number against its accepted range.
    pub fn validate(&self) -> Result<(), PathError> {
        if !(0.0..=MAX_PATH_SPEED_MM_S).contains(&self.speed_mm_s) {
            return Err(PathError::Speed(self.speed_mm_s));
        }
        if !(self.rotation_deg_s.is_finite() && self.rotation_deg_s.abs() <= MAX_ROTATION_DEG_S) {
            return Err(PathError::Rotation(self.rotation_deg_s));
        }
        match self.shape {
            PathShape::Line => Ok(()),
            PathShape::Circle { radius_mm: r } if r > 0.0 && r <= MAX_RADIUS_MM => Ok(()),
            PathShape::Circle { radius_mm } => Err(PathError::Radius(radius_mm)),
            PathShape::Walk { turn_rad_per_sqrt_s: s } if (0.0..=MAX_TURN_RAD_SQRT_S).contains(&s) => Ok(()),
            PathShape::Walk { turn_rad_per_sqrt_s } => Err(PathError::Turn(turn_rad_per_sqrt_s)),
        }
    }

    /// The placement at each of `frames` frames, `1 / frame_rate_hz` s apart, the centre
    /// inside `region` (`[x_min, y_min, x_max, y_max]`, see [`free_region`]); start, direction
    /// and starting angle drawn from `rng`.
    pub fn poses<R: Rng + ?Sized>(
        &self,
        region: [f64; 4],
        frames: usize,
        frame_rate_hz: f64,
        rng: &mut R,
    ) -> Result<Vec<Placement>, PathError> {
        self.validate()?;
        if !(MIN_FRAME_RATE_HZ..=MAX_FRAME_RATE_HZ).contains(&frame_rate_hz) {
            return Err(PathError::FrameRate(frame_rate_hz));
        }
        let dt = 1.0 / frame_rate_hz;
        let uniform = |lo: f64, hi: f64, rng: &mut R| if lo < hi { rng.gen_range(lo..hi) } else { 0.5 * (lo + hi) };
        let angle0: f64 = rng.gen_range(0.0..360.0);
        let heading0: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
        let v = self.speed_mm_s;
        let angle = |k: usize| (angle0 + self.rotation_deg_s * k as f64 * dt).rem_euclid(360.0);
        let mut out = Vec::with_capacity(frames);
        match self.shape {
            PathShape::Line | PathShape::Walk { .. } => {
                let turn = match self.shape {
                    PathShape::Walk { turn_rad_per_sqrt_s } => turn_rad_per_sqrt_s,
                    _ => 0.0,
                };
                let kick = normal(turn * dt.sqrt());
                let mut p = [uniform(region[0], region[2], rng), uniform(region[1], region[3], rng)];
                let mut heading = heading0;
                for k in 0..frames {
                    out.push(Placement::new(
                        fold(p[0], region[0], region[2]),
                        fold(p[1], region[1], region[3]),
                        angle(k),
                    ));
                    p[0] += v * dt * heading.cos();
                    p[1] += v * dt * heading.sin();
                    if turn > 0.0 {
                        heading += kick.sample(rng);
                    }
                }
            }
            PathShape::Circle { radius_mm } => {
                let half = 0.5 * (region[2] - region[0]).min(region[3] - region[1]).max(0.0);
                let r = radius_mm.min(half);
                let c = [uniform(region[0] + r, region[2] - r, rng), uniform(region[1] + r, region[3] - r, rng)];
                let sense = if rng.gen_bool(0.5) { 1.0 } else { -1.0 };
                let omega = if r > 0.0 { sense * v / r } else { 0.0 };
                for k in 0..frames {
                    let phi = heading0 + omega * k as f64 * dt;
                    out.push(Placement::new(c[0] + r * phi.cos(), c[1] + r * phi.sin(), angle(k)));
                }
            }
        }
        Ok(out)
    }
}

/// `x` folded into `lo..=hi` as a reflection at both ends would put it (a billiard ball's
/// coordinate); the middle when the interval is empty.
pub fn fold(x: f64, lo: f64, hi: f64) -> f64 {
    let w = hi - lo;
    if w.is_nan() || w <= 0.0 {
        return 0.5 * (lo + hi);
    }
    let u = (x - lo).rem_euclid(2.0 * w);
    lo + if u > w { 2.0 * w - u } else { u }
}

/// Where the centre of `object` may go on `geometry`'s board so that its face stays on the
/// board whatever its angle: the extent shrunk by the face's reach (its farthest vertex from
/// the centroid), and by at most 40 % of the half-size so that large objects still move.
pub fn free_region(object: &ObjectShape, geometry: &BoardGeometry) -> [f64; 4] {
    let e = geometry.extent();
    let c = object.face.centroid();
    let reach =
        object.face.outer.iter().map(|p| ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2)).sqrt()).fold(0.0, f64::max);
    let mx = reach.min(0.4 * (e[2] - e[0]));
    let my = reach.min(0.4 * (e[3] - e[1]));
    [e[0] + mx, e[1] + my, e[2] - mx, e[3] - my]
}

impl BoardTwin {
    /// Record a sequence of frames: a baseline of unloaded samples, then one sample per frame
    /// with what lies on the board then (`None`: nothing). How the object seats (each coil's
    /// gain and offset, as [`BoardTwin::seated_loads`]) is drawn once for the sequence; each
    /// coil remembers the largest load it has carried, so a coil the object leaves unloads on
    /// the hysteresis branch.
    pub fn record_motion(&self, frames: &[Option<(&ObjectShape, Placement)>], seed: u64) -> PlacementRecording {
        let mut session = self.session(seed);
        let baseline = session.baseline();
        let n = self.geometry.coils();
        let (gain, offset) = (normal(self.params.seating_gain_sd), normal(self.params.seating_offset_sd_n));
        let seating: Vec<(f64, f64)> =
            (0..n).map(|_| (1.0 + gain.sample(&mut session.rng), offset.sample(&mut session.rng))).collect();
        let mut peaks = vec![0.0f64; n];
        let mut samples = Vec::with_capacity(frames.len());
        for frame in frames {
            let loads = match frame {
                Some((object, placement)) => self.coil_loads(object, placement),
                None => vec![0.0; n],
            };
            let seated: Vec<f64> = loads
                .iter()
                .zip(&seating)
                .map(|(&l, &(g, o))| if l > 0.0 { (l * g + o).max(0.0) } else { 0.0 })
                .collect();
            for (p, &l) in peaks.iter_mut().zip(&seated) {
                *p = p.max(l);
            }
            samples.push(session.sample(&seated, Some(&peaks)));
        }
        PlacementRecording { baseline, samples }
    }
}

#[cfg(test)]
mod tests {
    use super::super::objects::catalogue_object;
    use super::super::physics::TwinParameters;
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn step_lengths(p: &[Placement]) -> Vec<f64> {
        p.windows(2).map(|w| ((w[1].x_mm - w[0].x_mm).powi(2) + (w[1].y_mm - w[0].y_mm).powi(2)).sqrt()).collect()
    }

    #[test]
    fn fold_reflects_at_both_ends() {
        assert_eq!(fold(5.0, 0.0, 10.0), 5.0);
        assert_eq!(fold(12.0, 0.0, 10.0), 8.0);
        assert_eq!(fold(-3.0, 0.0, 10.0), 3.0);
        assert_eq!(fold(23.0, 0.0, 10.0), 3.0);
        assert_eq!(fold(7.0, 2.0, 2.0), 2.0);
    }

    #[test]
    fn paths_run_at_their_speed_inside_the_region() {
        let region = [-40.0, -30.0, 40.0, 30.0];
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for shape in
            [PathShape::Line, PathShape::Circle { radius_mm: 20.0 }, PathShape::Walk { turn_rad_per_sqrt_s: 2.0 }]
        {
            let spec = PathSpec { shape, speed_mm_s: 50.0, rotation_deg_s: 90.0 };
            let p = spec.poses(region, 200, 20.0, &mut rng).unwrap();
            assert_eq!(p.len(), 200);
            assert!(p.iter().all(|q| q.x_mm >= -40.0 && q.x_mm <= 40.0 && q.y_mm >= -30.0 && q.y_mm <= 30.0));
            // 50 mm/s at 20 Hz: 2.5 mm a frame (a reflection or the circle's chord: a little less).
            let steps = step_lengths(&p);
            let mean = steps.iter().sum::<f64>() / steps.len() as f64;
            assert!(steps.iter().all(|&s| s <= 2.5 + 1e-9), "{shape:?}");
            assert!((mean - 2.5).abs() < 0.1, "{shape:?}: {mean}");
            // 90 deg/s at 20 Hz: 4.5 degrees a frame.
            let turn = (p[1].rotation_deg - p[0].rotation_deg).rem_euclid(360.0);
            assert!((turn - 4.5).abs() < 1e-9, "{turn}");
        }
        let still = PathSpec { shape: PathShape::Line, speed_mm_s: 0.0, rotation_deg_s: 0.0 };
        let p = still.poses(region, 5, 20.0, &mut rng).unwrap();
        assert!(p.iter().all(|q| *q == p[0]));
    }

    #[test]
    fn nonsense_paths_are_refused() {
        let ok = PathSpec { shape: PathShape::Line, speed_mm_s: 10.0, rotation_deg_s: 0.0 };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let bad = |spec: PathSpec| spec.poses([-1.0, -1.0, 1.0, 1.0], 3, 20.0, &mut ChaCha8Rng::seed_from_u64(1));
        assert_eq!(bad(PathSpec { speed_mm_s: -1.0, ..ok }).unwrap_err(), PathError::Speed(-1.0));
        assert!(matches!(bad(PathSpec { speed_mm_s: f64::NAN, ..ok }), Err(PathError::Speed(_))));
        assert!(matches!(bad(PathSpec { rotation_deg_s: 1e6, ..ok }), Err(PathError::Rotation(_))));
        assert!(matches!(
            bad(PathSpec { shape: PathShape::Circle { radius_mm: 0.0 }, ..ok }),
            Err(PathError::Radius(_))
        ));
        assert!(matches!(
            bad(PathSpec { shape: PathShape::Walk { turn_rad_per_sqrt_s: -1.0 }, ..ok }),
            Err(PathError::Turn(_))
        ));
        let e = ok.poses([-1.0, -1.0, 1.0, 1.0], 3, 0.0, &mut rng).unwrap_err();
        assert_eq!(e.to_string(), "frame rate 0 Hz: accepted range is 0.1..=10000 Hz");
    }

    #[test]
    fn a_moving_object_moves_the_readings() {
        let twin = BoardTwin::new(BoardGeometry::PAPER, TwinParameters::ideal(), 2).unwrap();
        let a = catalogue_object("A").unwrap();
        let left = Placement::new(-37.5, 0.0, 0.0);
        let right = Placement::new(37.5, 0.0, 0.0);
        let rec = twin.record_motion(&[Some((&a, left)), Some((&a, right)), None], 3);
        assert_eq!(rec.samples.len(), 3);
        let load = |s: &[crate::LdcReading], k: usize| rec.baseline[k] - s[k].code as f64;
        // Coil 4 (row 1, col 0) is under the object first, coil 7 (row 1, col 3) after.
        assert!(load(&rec.samples[0], 4) > 1000.0 && load(&rec.samples[0], 7).abs() < 100.0);
        assert!(load(&rec.samples[1], 7) > 1000.0 && load(&rec.samples[1], 4) < load(&rec.samples[0], 4));
        assert!(free_region(&a, &BoardGeometry::PAPER)[0] > BoardGeometry::PAPER.extent()[0]);
    }
}

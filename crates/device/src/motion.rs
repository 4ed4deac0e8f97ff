//! How objects move on the simulated board: a [`MotionScript`] (a JSON list of placements over
//! time, defined in [`ncasense_board::motion`] so that data sets read the same scripts) or a
//! [`RandomWalk`].

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use ncasense_board::motion::PlacedObject;
pub use ncasense_board::motion::{MotionScript, ScriptEntry, ScriptError};

/// The fastest typical speed of a random walk, mm/s (the board is 150 mm across).
pub const MAX_WALK_SPEED_MM_S: f64 = 10_000.0;
/// The largest extent of a random walk, mm.
pub const MAX_WALK_EXTENT_MM: f64 = 10_000.0;

/// Why a random walk cannot be set up.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum WalkError {
    /// The speed is not a finite number in range.
    #[error("random walk speed {0} mm/s: accepted range is 0..={MAX_WALK_SPEED_MM_S} mm/s")]
    Speed(f64),
    /// The extent is not a finite number in range.
    #[error("random walk extent {0} mm: accepted range is 0 < extent <= {MAX_WALK_EXTENT_MM} mm")]
    Extent(f64),
}

/// An object wandering over the board: its velocity changes by Gaussian kicks, it bounces off
/// the edges of `extent` and turns slowly.
#[derive(Clone, Debug)]
pub struct RandomWalk {
    object: PlacedObject,
    velocity: [f64; 2],
    speed_mm_s: f64,
    extent: f64,
    rng: ChaCha8Rng,
}

impl RandomWalk {
    /// A walk of `object` from the board centre with a typical speed of `speed_mm_s`
    /// (`0..=MAX_WALK_SPEED_MM_S`), kept within `|x|, |y| <= extent_mm`
    /// (`0 < extent_mm <= MAX_WALK_EXTENT_MM`).
    pub fn new(object: &str, speed_mm_s: f64, extent_mm: f64, seed: u64) -> Result<Self, WalkError> {
        if !(0.0..=MAX_WALK_SPEED_MM_S).contains(&speed_mm_s) {
            return Err(WalkError::Speed(speed_mm_s));
        }
        if !(extent_mm > 0.0 && extent_mm <= MAX_WALK_EXTENT_MM) {
            return Err(WalkError::Extent(extent_mm));
        }
        Ok(RandomWalk {
            object: PlacedObject { object: object.into(), x: 0.0, y: 0.0, angle_deg: 0.0 },
            velocity: [speed_mm_s, 0.0],
            speed_mm_s,
            extent: extent_mm,
            rng: ChaCha8Rng::seed_from_u64(seed),
        })
    }

    /// Advance by `dt` seconds and return the new placement.
    pub fn advance(&mut self, dt: f64) -> PlacedObject {
        let kick = Normal::new(0.0, self.speed_mm_s * dt.sqrt().max(1e-9)).expect("finite sd");
        for (k, v) in self.velocity.iter_mut().enumerate() {
            *v = 0.9 * *v + kick.sample(&mut self.rng);
            let p = if k == 0 { &mut self.object.x } else { &mut self.object.y };
            *p += *v * dt;
            if p.abs() > self.extent {
                *p = p.signum() * self.extent - (*p - p.signum() * self.extent);
                *v = -*v;
            }
            *p = p.clamp(-self.extent, self.extent);
        }
        self.object.angle_deg = (self.object.angle_deg + self.rng.gen_range(-20.0..20.0) * dt).rem_euclid(360.0);
        self.object.clone()
    }
}

/// What moves the objects of a simulation.
#[derive(Clone, Debug)]
pub enum Motion {
    /// Follow a script.
    Script(MotionScript),
    /// Wander at random.
    Walk(Box<RandomWalk>),
}

impl Motion {
    /// The scene at `t` seconds, `dt` after the previous call.
    pub fn scene(&mut self, t: f64, dt: f64) -> Option<PlacedObject> {
        match self {
            Motion::Script(s) => s.at(t),
            Motion::Walk(w) => Some(w.advance(dt)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_walk_stays_inside() {
        let mut w = RandomWalk::new("A", 40.0, 50.0, 3).unwrap();
        let mut moved = 0.0f64;
        let mut last = (0.0, 0.0);
        for _ in 0..2000 {
            let p = w.advance(0.05);
            assert!(p.x.abs() <= 50.0 && p.y.abs() <= 50.0);
            moved += ((p.x - last.0).powi(2) + (p.y - last.1).powi(2)).sqrt();
            last = (p.x, p.y);
        }
        assert!(moved > 100.0, "{moved}");
    }

    #[test]
    fn nonsense_walks_are_refused() {
        for speed in [f64::NAN, f64::INFINITY, -1.0, 1e5] {
            let e = RandomWalk::new("A", speed, 50.0, 1).err();
            assert!(matches!(e, Some(WalkError::Speed(_))), "{speed}: {e:?}");
        }
        for extent in [f64::NAN, 0.0, -50.0, f64::INFINITY] {
            assert!(matches!(RandomWalk::new("A", 30.0, extent, 1), Err(WalkError::Extent(_))), "{extent}");
        }
        let e = RandomWalk::new("A", f64::NAN, 50.0, 1).err().unwrap();
        assert_eq!(e.to_string(), "random walk speed NaN mm/s: accepted range is 0..=10000 mm/s");
        assert!(RandomWalk::new("A", 0.0, 75.0, 1).is_ok());
    }
}

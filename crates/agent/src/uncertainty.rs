//! The stated uncertainty of a board estimate: a radius around it that contains the true centre
//! for 90 % of estimates, made from how far the agents disagree.
//!
//! The agents themselves are the measure: the *spread* of the counted agents' estimates around
//! the board estimate ([`crate::Readout::board_estimate_with_spread`], the RMS distance). A
//! calibration, fitted on a training split (the train crate's `uncertainty` module), turns the
//! spread into a radius, `radius = floor + scale * spread`, in the estimate's units (mm for the
//! absolute variant). A constant radius is `scale = 0`, a radius proportional to the spread is
//! `floor = 0`. Every runner (the engine's inference, the live session, the swarm's onlooker,
//! the evaluation) calls [`UncertaintyCalibration::radius`], so a board reports the same radius
//! wherever it runs.

/// Turns the agents' spread into the radius that should contain the true centre with
/// probability [`UncertaintyCalibration::NOMINAL_COVERAGE`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UncertaintyCalibration {
    /// Radius per unit of spread (`>= 0`, finite).
    pub scale: f32,
    /// Radius at zero spread, in the estimate's units (`>= 0`, finite).
    pub floor: f32,
}

/// Why an [`UncertaintyCalibration`] cannot be used.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum UncertaintyError {
    /// `scale` is negative, NaN or infinite.
    Scale(f32),
    /// `floor` is negative, NaN or infinite.
    Floor(f32),
    /// Both are zero: every radius would be 0.
    AlwaysZero,
}

impl core::fmt::Display for UncertaintyError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            UncertaintyError::Scale(v) => write!(f, "uncertainty scale {v}: accepted range is a finite scale >= 0"),
            UncertaintyError::Floor(v) => write!(f, "uncertainty floor {v}: accepted range is a finite floor >= 0"),
            UncertaintyError::AlwaysZero => {
                write!(f, "uncertainty scale and floor are both 0: at least one must be > 0")
            }
        }
    }
}

impl UncertaintyCalibration {
    /// The probability the radius is fitted to contain the truth with: 0.9.
    pub const NOMINAL_COVERAGE: f32 = 0.9;

    /// Accept only finite, non-negative parameters, not both zero.
    pub fn check(&self) -> Result<(), UncertaintyError> {
        if !(self.scale.is_finite() && self.scale >= 0.0) {
            return Err(UncertaintyError::Scale(self.scale));
        }
        if !(self.floor.is_finite() && self.floor >= 0.0) {
            return Err(UncertaintyError::Floor(self.floor));
        }
        if self.scale == 0.0 && self.floor == 0.0 {
            return Err(UncertaintyError::AlwaysZero);
        }
        Ok(())
    }

    /// The 90 % radius for a board whose agents' estimates spread by `spread` (RMS distance
    /// from the board estimate, the estimate's units): `floor + scale * spread`.
    pub fn radius(&self, spread: f32) -> f32 {
        self.floor + self.scale * spread
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn radius_and_validity() {
        let c = UncertaintyCalibration { scale: 2.0, floor: 1.5 };
        assert_eq!(c.check(), Ok(()));
        assert_eq!(c.radius(0.0), 1.5);
        assert_eq!(c.radius(3.0), 7.5);
        assert_eq!(UncertaintyCalibration { scale: 0.0, floor: 4.0 }.radius(100.0), 4.0, "constant");
        let bad = [
            (UncertaintyCalibration { scale: -1.0, floor: 1.0 }, UncertaintyError::Scale(-1.0)),
            (UncertaintyCalibration { scale: 1.0, floor: f32::INFINITY }, UncertaintyError::Floor(f32::INFINITY)),
            (UncertaintyCalibration { scale: 0.0, floor: 0.0 }, UncertaintyError::AlwaysZero),
        ];
        for (c, e) in bad {
            assert_eq!(c.check(), Err(e));
        }
        assert!(matches!(
            UncertaintyCalibration { scale: f32::NAN, floor: 1.0 }.check(),
            Err(UncertaintyError::Scale(_))
        ));
    }
}

//! A model's calibrated uncertainty: the agent crate's [`UncertaintyCalibration`] (the 90 %
//! radius from the agents' spread) with where it came from, as a model carries it in its
//! configuration ([`crate::NcaConfig::uncertainty`]) and its file stores it (the
//! `ncasense_uncertainty` metadata key, JSON).
//!
//! A model without one is *uncalibrated*: runners then state no radius (JSON `null`), never a
//! made-up one. The fit itself is the train crate's (`ncasense_train::uncertainty`).

use ncasense_agent::UncertaintyCalibration;
use serde::{Deserialize, Serialize};

/// How a calibration's radius depends on the agents' spread: which parameters the fit was
/// free to choose.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CalibrationMethod {
    /// One radius for every estimate (`scale = 0`): ignores the agents.
    Constant,
    /// A radius proportional to the spread (`floor = 0`).
    Scaled,
    /// `floor + scale * spread`, both fitted.
    Affine,
}

impl CalibrationMethod {
    /// Every method, in the order the fit compares them.
    pub const ALL: [CalibrationMethod; 3] =
        [CalibrationMethod::Constant, CalibrationMethod::Scaled, CalibrationMethod::Affine];

    /// The name in files and reports: `constant`, `scaled`, `affine`.
    pub const fn name(self) -> &'static str {
        match self {
            CalibrationMethod::Constant => "constant",
            CalibrationMethod::Scaled => "scaled",
            CalibrationMethod::Affine => "affine",
        }
    }
}

/// A fitted calibration and its provenance.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CalibratedUncertainty {
    /// The form the fit chose.
    pub method: CalibrationMethod,
    /// Radius per unit of spread ([`UncertaintyCalibration::scale`]).
    pub scale: f32,
    /// Radius at zero spread, the estimate's units ([`UncertaintyCalibration::floor`]).
    pub floor: f32,
    /// The coverage the radius was fitted for (0.9).
    pub nominal_coverage: f32,
    /// The share of the calibration samples whose error was within their radius.
    pub training_coverage: f32,
    /// Samples the fit used.
    pub samples: usize,
}

impl CalibratedUncertainty {
    /// The calibration every runner applies.
    pub fn calibration(&self) -> UncertaintyCalibration {
        UncertaintyCalibration { scale: self.scale, floor: self.floor }
    }

    /// The 90 % radius for a board whose agents spread by `spread`.
    pub fn radius90(&self, spread: f32) -> f32 {
        self.calibration().radius(spread)
    }

    /// Accept only a usable calibration ([`UncertaintyCalibration::check`]) with coverages in
    /// `(0, 1)` and `[0, 1]`; the reason names the field and its accepted range.
    pub fn check(&self) -> Result<(), String> {
        self.calibration().check().map_err(|e| e.to_string())?;
        let c = self.nominal_coverage;
        if !(c > 0.0 && c < 1.0) {
            return Err(format!("nominal_coverage {c}: accepted range is 0 < nominal_coverage < 1"));
        }
        let t = self.training_coverage;
        if !(0.0..=1.0).contains(&t) {
            return Err(format!("training_coverage {t}: accepted range is 0..=1"));
        }
        Ok(())
    }

    /// The metadata value: this as JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }

    /// Read and check a metadata value; the error says what is wrong.
    pub fn from_json(text: &str) -> Result<Self, String> {
        let u: CalibratedUncertainty = serde_json::from_str(text).map_err(|e| {
            format!("expected JSON {{\"method\", \"scale\", \"floor\", \"nominal_coverage\", \"training_coverage\", \"samples\"}}: {e}")
        })?;
        u.check()?;
        Ok(u)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_round_trip_and_refusals() {
        let u = CalibratedUncertainty {
            method: CalibrationMethod::Affine,
            scale: 1.25,
            floor: 3.5,
            nominal_coverage: 0.9,
            training_coverage: 0.9012,
            samples: 1000,
        };
        let text = u.to_json();
        assert!(text.contains("\"method\":\"affine\""), "{text}");
        assert_eq!(CalibratedUncertainty::from_json(&text), Ok(u));
        assert_eq!(u.radius90(2.0), 6.0);
        let e = CalibratedUncertainty::from_json(&text.replace("3.5", "-3.5")).unwrap_err();
        assert!(e.contains("floor -3.5") && e.contains(">= 0"), "{e}");
        let e = CalibratedUncertainty::from_json(&text.replace("0.9,", "1.5,")).unwrap_err();
        assert!(e.contains("nominal_coverage 1.5"), "{e}");
        let e = CalibratedUncertainty::from_json("{\"method\":\"guess\"}").unwrap_err();
        assert!(e.contains("expected JSON"), "{e}");
    }
}

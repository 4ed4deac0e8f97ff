//! The twin's physics, one small function per step, from an object on the surface to a
//! coil's inductance. All numbers live in [`TwinParameters`], whose defaults are the paper's
//! figures (SPEC §1) where the paper gives one and stated, plausible choices where it does not.
//!
//! The chain, per coil `k`:
//! 1. [`contact_pressure`]: a rigid flat face presses uniformly, `p = m g / A_face`.
//! 2. [`direct_loads`]: the force on coil `k`'s square is `p * overlap_k` (exact polygon
//!    overlap; load on the gaps between coils is sensed by no coil directly).
//! 3. [`spread_loads`]: the foam and ferrite sheet spread each coil's load to its neighbours,
//!    a fraction `crosstalk_edge` to each edge neighbour and `crosstalk_diagonal` to each
//!    diagonal one; the coil keeps the rest (shares leaving the board are lost).
//! 4. [`saturate`]: the foam stops compressing near `F_sat` (6.72 N ± 0.78 N): a soft knee
//!    `F_eff = F / (1 + (F / F_sat)^n)^(1/n)`.
//! 5. [`response`]: the fractional inductance change, mostly linear:
//!    `dL/L = s * F_eff * (1 + q F_eff / F_sat) + hysteresis`, with a per-coil sensitivity `s`
//!    (manufacturing spread, edge coils weaker) and a small quadratic term `q`; on unloading
//!    from a peak `F_p` the foam lags, adding `s * h * 2 F_eff (1 - F_eff / F_p)`.
//! 6. [`inductance`]: `L = L0 (1 + dL/L)`; the ferrite approaching the coil raises `L`, so
//!    the resonance frequency and the LDC1614 code fall under load
//!    (see [`super::ldc_codes`]).

use super::geometry::BoardGeometry;
use super::ldc_codes::{frequency_to_code, resonance_frequency};
use serde::{Deserialize, Serialize};
use std::ops::RangeInclusive;

/// Standard gravity, m/s² (turns grams into newtons: `F = m g / 1000`).
pub const STANDARD_GRAVITY: f64 = 9.80665;

/// Accepted [`TwinParameters::inductance_h`], H: 1 nH to 100 mH. With
/// [`CAPACITANCE_RANGE_F`] this holds every LC tank that resonates in the LDC1614's sensor
/// range (1 kHz to 10 MHz in its datasheet: `L C` from 2.5e-16 to 2.5e-8 s²) with real parts,
/// and keeps `L C >= 1e-24`, far from f64 underflow (1e-300 H once made every idle code
/// infinite).
pub const INDUCTANCE_RANGE_H: RangeInclusive<f64> = 1e-9..=1e-1;
/// Accepted [`TwinParameters::capacitance_f`], F: 1 fF to 1 mF (see [`INDUCTANCE_RANGE_H`]).
pub const CAPACITANCE_RANGE_F: RangeInclusive<f64> = 1e-15..=1e-3;
/// Accepted [`TwinParameters::f_ref_hz`], Hz: 1 MHz to 100 MHz, around the LDC1614's
/// reference clock (an external 2 MHz to 40 MHz clock, or its 43.4 MHz internal oscillator).
pub const REFERENCE_CLOCK_RANGE_HZ: RangeInclusive<f64> = 1e6..=1e8;
/// Accepted idle resonance frequency `1 / (2 pi sqrt(L C))` of the nominal tank, Hz: 100 Hz
/// to 1 GHz, a decade past the LDC1614's 1 kHz to 10 MHz on each side, so the twin can still
/// show a tank outside the chip's range (codes past 28 bits are flagged over-range), while
/// the idle codes stay finite.
pub const RESONANCE_RANGE_HZ: RangeInclusive<f64> = 1e2..=1e9;

/// Every number of the twin, defaults from the paper (SPEC §1) or stated choices.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TwinParameters {
    /// Gravity, m/s².
    pub gravity: f64,
    /// Fraction of a coil's load passed to each edge neighbour (1.46 %: with the diagonal
    /// share, a neighbour then reads 1.57 % of what the pressed coil reads, the paper's figure).
    pub crosstalk_edge: f64,
    /// Fraction sensed by each diagonal neighbour (choice: 0.3 %, about the edge share squared
    /// times ten; the paper reports only the neighbour figure).
    pub crosstalk_diagonal: f64,
    /// Mean saturation force per coil, N (paper: 6.72 N).
    pub saturation_n: f64,
    /// Coil-to-coil spread (sd) of the saturation force, N (paper: ± 0.78 N).
    pub saturation_sd_n: f64,
    /// Sharpness `n` of the saturation knee (larger is sharper; 8 keeps 600 g within 4 % of
    /// linear).
    pub knee_sharpness: f64,
    /// Nominal fractional inductance change per newton (0.075 %/N: 600 g lowers f by about
    /// 0.22 %, some 55,000 codes).
    pub sensitivity_per_n: f64,
    /// Relative coil-to-coil spread (sd) of the sensitivity (manufacturing).
    pub sensitivity_sd: f64,
    /// Sensitivity factor for each board edge a coil touches (edge coils 0.9, corners 0.81).
    pub edge_gain_factor: f64,
    /// Mean quadratic term `q` of the response (relative to `F_sat`).
    pub nonlinearity: f64,
    /// Coil-to-coil spread (sd) of `q`.
    pub nonlinearity_sd: f64,
    /// Mean hysteresis coefficient `h` (unloading lags loading by up to `h/2` of the peak).
    pub hysteresis: f64,
    /// Coil-to-coil spread (sd) of `h`.
    pub hysteresis_sd: f64,
    /// Nominal coil inductance with no load, H.
    pub inductance_h: f64,
    /// Relative coil-to-coil spread (sd) of the idle inductance (the offset spread).
    pub inductance_sd: f64,
    /// Tank capacitance, F.
    pub capacitance_f: f64,
    /// LDC1614 reference clock, Hz.
    pub f_ref_hz: f64,
    /// Sample noise, sd in codes (about 1 g at the nominal sensitivity).
    pub noise_codes: f64,
    /// Slow drift: random walk of the idle code, sd in codes per square-root second.
    pub drift_codes_per_sqrt_s: f64,
    /// Sampling rate, Hz (paper: 20 Hz).
    pub sample_rate_hz: f64,
    /// Per-placement, per-coil relative spread (sd) of the sensed load: how the object seats
    /// in the foam each time it is put down (the repeatability the paper measures).
    pub seating_gain_sd: f64,
    /// Per-placement, per-coil additive load spread (sd), N (foam creep and recovery).
    pub seating_offset_sd_n: f64,
    /// Unloaded samples averaged for the baseline before each placement.
    pub baseline_samples: usize,
    /// Codes per unit of the uncalibrated reading: uncalibrated = (baseline - code) / this
    /// (256: the 28-bit result's upper 20 bits, so readings stay in the hundreds).
    pub uncalibrated_codes_per_unit: f64,
}

impl Default for TwinParameters {
    fn default() -> Self {
        TwinParameters {
            gravity: STANDARD_GRAVITY,
            crosstalk_edge: 0.0146,
            crosstalk_diagonal: 0.003,
            saturation_n: 6.72,
            saturation_sd_n: 0.78,
            knee_sharpness: 8.0,
            sensitivity_per_n: 7.5e-4,
            sensitivity_sd: 0.10,
            edge_gain_factor: 0.9,
            nonlinearity: 0.03,
            nonlinearity_sd: 0.01,
            hysteresis: 0.04,
            hysteresis_sd: 0.015,
            inductance_h: 18e-6,
            inductance_sd: 0.01,
            capacitance_f: 100e-12,
            f_ref_hz: 40e6,
            noise_codes: 100.0,
            drift_codes_per_sqrt_s: 20.0,
            sample_rate_hz: 20.0,
            seating_gain_sd: 0.02,
            seating_offset_sd_n: 0.03,
            baseline_samples: 20,
            uncalibrated_codes_per_unit: 256.0,
        }
    }
}

impl TwinParameters {
    /// The ideal twin: no noise, drift, spread, seating variation or crosstalk (for tests and
    /// for checking the chain by hand).
    pub fn ideal() -> Self {
        TwinParameters {
            crosstalk_edge: 0.0,
            crosstalk_diagonal: 0.0,
            saturation_sd_n: 0.0,
            sensitivity_sd: 0.0,
            edge_gain_factor: 1.0,
            nonlinearity: 0.0,
            nonlinearity_sd: 0.0,
            hysteresis: 0.0,
            hysteresis_sd: 0.0,
            inductance_sd: 0.0,
            noise_codes: 0.0,
            drift_codes_per_sqrt_s: 0.0,
            seating_gain_sd: 0.0,
            seating_offset_sd_n: 0.0,
            ..Self::default()
        }
    }

    /// Read parameters from a JSON file holding any subset of the fields (the rest keep their
    /// defaults); an unknown key is refused by name, a file past
    /// [`ncasense_fsio::limits::TWIN_PARAMETERS`] by size. The ranges are not checked here
    /// ([`TwinParameters::validate`]; the twin checks them when it is built).
    pub fn from_json_file(path: &std::path::Path) -> Result<Self, crate::BoardError> {
        let text = ncasense_fsio::limits::TWIN_PARAMETERS.read_to_string(path)?;
        serde_json::from_str(&text).map_err(|e| crate::BoardError::Json {
            path: path.into(),
            message: format!("not a twin parameters JSON object: {e}"),
        })
    }

    /// Check ranges: fractions in [0, 1) with the spread summing below 1, positive physical
    /// constants, non-negative spreads; the tank's inductance, capacitance and reference
    /// clock within [`INDUCTANCE_RANGE_H`], [`CAPACITANCE_RANGE_F`] and
    /// [`REFERENCE_CLOCK_RANGE_HZ`], its idle resonance frequency within
    /// [`RESONANCE_RANGE_HZ`] and the idle code it gives finite.
    pub fn validate(&self) -> Result<(), ParameterError> {
        let pos = [
            ("gravity", self.gravity),
            ("saturation_n", self.saturation_n),
            ("knee_sharpness", self.knee_sharpness),
            ("sensitivity_per_n", self.sensitivity_per_n),
            ("edge_gain_factor", self.edge_gain_factor),
            ("inductance_h", self.inductance_h),
            ("capacitance_f", self.capacitance_f),
            ("f_ref_hz", self.f_ref_hz),
            ("sample_rate_hz", self.sample_rate_hz),
            ("uncalibrated_codes_per_unit", self.uncalibrated_codes_per_unit),
        ];
        for (name, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(ParameterError::NotPositive { name, value: v });
            }
        }
        let ranges = [
            ("inductance_h", self.inductance_h, INDUCTANCE_RANGE_H, "H"),
            ("capacitance_f", self.capacitance_f, CAPACITANCE_RANGE_F, "F"),
            ("f_ref_hz", self.f_ref_hz, REFERENCE_CLOCK_RANGE_HZ, "Hz"),
        ];
        for (name, value, range, unit) in ranges {
            if !range.contains(&value) {
                return Err(ParameterError::OutOfRange { name, value, min: *range.start(), max: *range.end(), unit });
            }
        }
        let frequency_hz = resonance_frequency(self.inductance_h, self.capacitance_f);
        let idle_code = frequency_to_code(frequency_hz, self.f_ref_hz);
        if !(RESONANCE_RANGE_HZ.contains(&frequency_hz) && idle_code.is_finite()) {
            return Err(ParameterError::Resonance {
                inductance_h: self.inductance_h,
                capacitance_f: self.capacitance_f,
                frequency_hz,
            });
        }
        let nonneg = [
            ("crosstalk_edge", self.crosstalk_edge),
            ("crosstalk_diagonal", self.crosstalk_diagonal),
            ("saturation_sd_n", self.saturation_sd_n),
            ("sensitivity_sd", self.sensitivity_sd),
            ("nonlinearity_sd", self.nonlinearity_sd),
            ("hysteresis", self.hysteresis),
            ("hysteresis_sd", self.hysteresis_sd),
            ("inductance_sd", self.inductance_sd),
            ("noise_codes", self.noise_codes),
            ("drift_codes_per_sqrt_s", self.drift_codes_per_sqrt_s),
            ("seating_gain_sd", self.seating_gain_sd),
            ("seating_offset_sd_n", self.seating_offset_sd_n),
        ];
        for (name, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ParameterError::Negative { name, value: v });
            }
        }
        if 4.0 * (self.crosstalk_edge + self.crosstalk_diagonal) >= 1.0 {
            return Err(ParameterError::Crosstalk { edge: self.crosstalk_edge, diagonal: self.crosstalk_diagonal });
        }
        if self.baseline_samples == 0 {
            return Err(ParameterError::NoBaselineSamples);
        }
        Ok(())
    }
}

/// Which twin parameter is out of range, and what the range is.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum ParameterError {
    /// A constant that must be positive is not.
    #[error("{name} must be a positive number, got {value}")]
    NotPositive {
        /// The parameter's field name.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// A physical constant of the tank lies outside its plausible range.
    #[error("{name} = {value:e} {unit}: accepted range is {min:e}..={max:e} {unit}")]
    OutOfRange {
        /// The parameter's field name.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The smallest accepted value.
        min: f64,
        /// The largest accepted value.
        max: f64,
        /// The unit of all three.
        unit: &'static str,
    },
    /// The tank's idle resonance frequency lies outside [`RESONANCE_RANGE_HZ`].
    #[error(
        "inductance_h = {inductance_h:e} H with capacitance_f = {capacitance_f:e} F resonates at {frequency_hz:e} Hz: \
         accepted range is {:e}..={:e} Hz",
        RESONANCE_RANGE_HZ.start(),
        RESONANCE_RANGE_HZ.end()
    )]
    Resonance {
        /// `inductance_h`.
        inductance_h: f64,
        /// `capacitance_f`.
        capacitance_f: f64,
        /// The resonance frequency `1 / (2 pi sqrt(L C))`, Hz.
        frequency_hz: f64,
    },
    /// A spread or share that must be at least 0 is not.
    #[error("{name} must be a number >= 0, got {value}")]
    Negative {
        /// The parameter's field name.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// The crosstalk shares take most of the coil's own load.
    #[error("crosstalk shares must leave the coil most of its load: 4 * ({edge} + {diagonal}) must be < 1")]
    Crosstalk {
        /// `crosstalk_edge`.
        edge: f64,
        /// `crosstalk_diagonal`.
        diagonal: f64,
    },
    /// `baseline_samples` is 0.
    #[error("baseline_samples must be at least 1")]
    NoBaselineSamples,
}

/// Step 1: uniform contact pressure of a rigid flat face, N/mm² (`mass_g` in g, area in mm²).
pub fn contact_pressure(mass_g: f64, face_area_mm2: f64, gravity: f64) -> f64 {
    mass_g / 1000.0 * gravity / face_area_mm2
}

/// Step 2: force on each coil's square, N: pressure times the face's overlap with the square.
pub fn direct_loads(pressure: f64, overlaps_mm2: &[f64]) -> Vec<f64> {
    overlaps_mm2.iter().map(|a| pressure * a).collect()
}

/// Step 3: spread through foam and ferrite. Each coil passes `edge` of its load to each edge
/// neighbour and `diagonal` to each diagonal neighbour and keeps `1 - 4 edge - 4 diagonal`.
pub fn spread_loads(board: &BoardGeometry, loads: &[f64], edge: f64, diagonal: f64) -> Vec<f64> {
    let keep = 1.0 - 4.0 * (edge + diagonal);
    let mut out: Vec<f64> = loads.iter().map(|l| l * keep).collect();
    for (k, &l) in loads.iter().enumerate() {
        if l == 0.0 {
            continue;
        }
        for j in board.edge_neighbours(k) {
            out[j] += edge * l;
        }
        if diagonal > 0.0 {
            for j in board.diagonal_neighbours(k) {
                out[j] += diagonal * l;
            }
        }
    }
    out
}

/// Step 4: soft saturation `F / (1 + (F / F_sat)^n)^(1/n)` (0 for loads <= 0).
pub fn saturate(force_n: f64, saturation_n: f64, sharpness: f64) -> f64 {
    if force_n <= 0.0 {
        return 0.0;
    }
    force_n / (1.0 + (force_n / saturation_n).powf(sharpness)).powf(1.0 / sharpness)
}

/// One coil's own constants, drawn once per twin from [`TwinParameters`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CoilProperties {
    /// Idle inductance, H.
    pub inductance_h: f64,
    /// Fractional inductance change per newton (edge factor included).
    pub sensitivity_per_n: f64,
    /// Saturation force, N.
    pub saturation_n: f64,
    /// Quadratic term `q`.
    pub nonlinearity: f64,
    /// Hysteresis coefficient `h`.
    pub hysteresis: f64,
}

/// Step 5: fractional inductance change for an effective load `f_eff` (N) reached on the way
/// down from a peak effective load `peak_eff` (pass `peak_eff = f_eff` when loading).
pub fn response(coil: &CoilProperties, f_eff: f64, peak_eff: f64) -> f64 {
    let linear = f_eff * (1.0 + coil.nonlinearity * f_eff / coil.saturation_n);
    let lag =
        if peak_eff > f_eff && peak_eff > 0.0 { 2.0 * coil.hysteresis * f_eff * (1.0 - f_eff / peak_eff) } else { 0.0 };
    coil.sensitivity_per_n * (linear + lag)
}

/// Step 6: inductance under a fractional change, H.
pub fn inductance(coil: &CoilProperties, fractional_change: f64) -> f64 {
    coil.inductance_h * (1.0 + fractional_change)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parameter_files_refuse_unknown_keys_and_huge_files() {
        let path = std::env::temp_dir().join(format!("ncasense-physics-params-{}.json", std::process::id()));
        std::fs::write(&path, r#"{"gravity": 9.0}"#).unwrap();
        assert_eq!(TwinParameters::from_json_file(&path).unwrap().gravity, 9.0);
        std::fs::write(&path, r#"{"gravity": 9.0, "gravitty": 1.0}"#).unwrap();
        let e = TwinParameters::from_json_file(&path).unwrap_err().to_string();
        assert!(e.contains("ncasense-physics-params") && e.contains("unknown field `gravitty`"), "{e}");
        std::fs::remove_file(&path).ok();
        let e = TwinParameters::from_json_file(std::path::Path::new("/dev/zero")).unwrap_err().to_string();
        assert!(e.contains("16 MiB") && e.contains("twin parameters file"), "{e}");
    }

    #[test]
    fn pressure_by_hand() {
        // 91.77 g on 900 mm²: 0.9 N / 900 mm² = 0.001 N/mm².
        let p = contact_pressure(900.0 / STANDARD_GRAVITY, 900.0, STANDARD_GRAVITY);
        assert!((p - 0.001).abs() < 1e-15);
    }

    #[test]
    fn spread_by_hand() {
        let b = BoardGeometry::PAPER;
        let mut loads = vec![0.0; 16];
        loads[5] = 1.0;
        let s = spread_loads(&b, &loads, 0.02, 0.01);
        assert!((s[5] - 0.88).abs() < 1e-12);
        for j in [1, 4, 6, 9] {
            assert!((s[j] - 0.02).abs() < 1e-12);
        }
        for j in [0, 2, 8, 10] {
            assert!((s[j] - 0.01).abs() < 1e-12);
        }
        assert!((s.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        // A corner coil loses the shares that would leave the board.
        let mut c = vec![0.0; 16];
        c[0] = 1.0;
        let s = spread_loads(&b, &c, 0.02, 0.01);
        assert!((s.iter().sum::<f64>() - (0.88 + 0.04 + 0.01)).abs() < 1e-12);
    }

    #[test]
    fn saturation_knee() {
        assert_eq!(saturate(-1.0, 6.72, 8.0), 0.0);
        assert!((saturate(1.0, 6.72, 8.0) - 1.0).abs() < 1e-6);
        // At F = F_sat: F / 2^(1/8).
        assert!((saturate(6.72, 6.72, 8.0) - 6.72 / 2f64.powf(0.125)).abs() < 1e-12);
        assert!(saturate(100.0, 6.72, 8.0) < 6.72);
    }

    #[test]
    fn response_and_hysteresis() {
        let c = CoilProperties {
            inductance_h: 18e-6,
            sensitivity_per_n: 1e-3,
            saturation_n: 6.0,
            nonlinearity: 0.06,
            hysteresis: 0.1,
        };
        // Loading: 1e-3 * 3 * (1 + 0.06 * 0.5) = 3.09e-3.
        assert!((response(&c, 3.0, 3.0) - 3.09e-3).abs() < 1e-15);
        // Unloading from 6 to 3: lag 2 * 0.1 * 3 * 0.5 = 0.3 -> 1e-3 * (3.09 + 0.3).
        assert!((response(&c, 3.0, 6.0) - 3.39e-3).abs() < 1e-15);
        assert!((inductance(&c, 0.01) - 18.18e-6).abs() < 1e-18);
    }

    #[test]
    fn parameter_validation() {
        assert!(TwinParameters::default().validate().is_ok());
        assert!(TwinParameters::ideal().validate().is_ok());
        let bad = TwinParameters { crosstalk_edge: 0.3, ..TwinParameters::default() };
        assert!(bad.validate().is_err());
        let bad = TwinParameters { f_ref_hz: 0.0, ..TwinParameters::default() };
        assert!(bad.validate().unwrap_err().to_string().contains("f_ref_hz"));
    }

    #[test]
    fn the_tank_is_bounded_so_idle_codes_stay_finite() {
        // 1e-300 H with 1e-300 F: L C underflowed to 0 and every idle code was infinite.
        let tiny = TwinParameters { inductance_h: 1e-300, capacitance_f: 1e-300, ..TwinParameters::default() };
        assert_eq!(
            tiny.validate().unwrap_err().to_string(),
            "inductance_h = 1e-300 H: accepted range is 1e-9..=1e-1 H"
        );
        let tiny_c = TwinParameters { capacitance_f: 1e-300, ..TwinParameters::default() };
        assert!(matches!(tiny_c.validate(), Err(ParameterError::OutOfRange { name: "capacitance_f", .. })));
        let fast_clock = TwinParameters { f_ref_hz: 1e12, ..TwinParameters::default() };
        assert!(matches!(fast_clock.validate(), Err(ParameterError::OutOfRange { name: "f_ref_hz", .. })));
        // Each in range, but together 1 nH and 1 fF resonate at 159 GHz.
        let fast_tank = TwinParameters { inductance_h: 1e-9, capacitance_f: 1e-15, ..TwinParameters::default() };
        let e = fast_tank.validate().unwrap_err();
        assert!(matches!(e, ParameterError::Resonance { .. }), "{e}");
        assert!(e.to_string().contains("accepted range is 1e2..=1e9 Hz"), "{e}");
        // 0.1 H with 1 mF: 16 Hz, too slow.
        let slow_tank = TwinParameters { inductance_h: 0.1, capacitance_f: 1e-3, ..TwinParameters::default() };
        assert!(matches!(slow_tank.validate(), Err(ParameterError::Resonance { .. })));
        // The twin's own tank (3.75 MHz) and one past 28 bits (53 MHz, flagged over-range) pass.
        assert!(TwinParameters { capacitance_f: 0.5e-12, ..TwinParameters::default() }.validate().is_ok());
        let f = resonance_frequency(18e-6, 100e-12);
        assert!(RESONANCE_RANGE_HZ.contains(&f) && (3.7e6..3.8e6).contains(&f), "{f}");
    }
}

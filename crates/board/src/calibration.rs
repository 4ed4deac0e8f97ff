//! Calibration by indentation, as the paper did it: a uniform load over each coil's square,
//! 5 g to 600 g in increments, loading and then unloading (for hysteresis), repeated; a
//! polynomial per coil from the baseline-relative code to grams, fitted by least squares;
//! saved as JSON; applied to raw codes to give grams.
//!
//! The procedure can be simulated on a [`BoardTwin`] or read from a CSV recording
//! (`loaded_coil,repetition,phase,load_g,delta_0,...,delta_{n-1}`, where `delta_k` is the
//! mean baseline-relative code `baseline - code` of coil `k` at that level).

use super::ldc_codes::LdcReading;
use super::objects::{ObjectShape, Placement};
use super::polyfit::{fit_polynomial, rmse, Polynomial};
use super::twin::BoardTwin;
use super::BoardError;
use crate::csv::{parse_csv, parse_number};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::Path;

/// Whether a level was reached going up or coming down.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Load increasing.
    Loading,
    /// Load decreasing from the peak.
    Unloading,
}

/// How the indentation is run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IndentationProtocol {
    /// Load levels, g, ascending (the paper: 5 g to 600 g).
    pub loads_g: Vec<f64>,
    /// Times the whole sweep is repeated per coil.
    pub repetitions: usize,
    /// Samples averaged per level.
    pub samples_per_level: usize,
    /// Also step back down through the levels (for hysteresis).
    pub unloading: bool,
    /// Seed of the simulated run.
    pub seed: u64,
}

impl Default for IndentationProtocol {
    fn default() -> Self {
        Self::paper()
    }
}

impl IndentationProtocol {
    /// The paper's range: 5, 10, 25, 50 g, then 100 g to 600 g in steps of 50 g; 3
    /// repetitions, 10 samples per level, loading and unloading.
    pub fn paper() -> Self {
        let mut loads = vec![5.0, 10.0, 25.0, 50.0];
        loads.extend((2..=12).map(|i| i as f64 * 50.0));
        IndentationProtocol { loads_g: loads, repetitions: 3, samples_per_level: 10, unloading: true, seed: 0 }
    }

    /// Levels from `min_g` to `max_g` (inclusive) in steps of `step_g`, other settings as
    /// [`IndentationProtocol::paper`].
    pub fn stepped(min_g: f64, max_g: f64, step_g: f64) -> Result<Self, BoardError> {
        if !(min_g > 0.0 && max_g >= min_g && step_g > 0.0 && (min_g + max_g + step_g).is_finite()) {
            return Err(BoardError::Calibration(format!(
                "load steps need 0 < min <= max and step > 0, got min {min_g} g, max {max_g} g, step {step_g} g"
            )));
        }
        let n = ((max_g - min_g) / step_g + 1e-9).floor() as usize + 1;
        if n > 10_000 {
            return Err(BoardError::Calibration(format!("{n} load levels is too many (at most 10000)")));
        }
        let loads_g = (0..n).map(|i| min_g + i as f64 * step_g).collect();
        Ok(IndentationProtocol { loads_g, ..Self::paper() })
    }

    fn validate(&self) -> Result<(), BoardError> {
        let sorted = self.loads_g.windows(2).all(|w| w[0] < w[1]);
        if self.loads_g.is_empty() || !sorted || self.loads_g.iter().any(|l| !(l.is_finite() && *l > 0.0)) {
            return Err(BoardError::Calibration("load levels must be positive, finite and strictly ascending".into()));
        }
        if self.repetitions == 0 || self.samples_per_level == 0 {
            return Err(BoardError::Calibration("repetitions and samples per level must be at least 1".into()));
        }
        Ok(())
    }
}

/// One load level of the procedure: which coil was pressed, how hard, and the mean
/// baseline-relative code of every coil (row-major).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IndentationRecord {
    /// The coil under the indenter.
    pub loaded_coil: usize,
    /// Repetition number (0-based).
    pub repetition: usize,
    /// Going up or down.
    pub phase: Phase,
    /// Applied mass, g.
    pub load_g: f64,
    /// Mean `baseline - code` per coil over the level's samples.
    pub deltas: Vec<f64>,
}

/// Run the indentation procedure on the twin: for each coil and repetition a fresh baseline,
/// then an indenter exactly the coil's square at each level (seated anew at each level),
/// up and, if asked, back down.
pub fn simulate_indentation(
    twin: &BoardTwin,
    protocol: &IndentationProtocol,
) -> Result<Vec<IndentationRecord>, BoardError> {
    protocol.validate()?;
    let s = twin.geometry.coil_size;
    let mut out = Vec::new();
    for coil in 0..twin.geometry.coils() {
        let c = twin.geometry.coil(coil).centre;
        for rep in 0..protocol.repetitions {
            let seed = protocol.seed ^ ((coil as u64) << 32 | rep as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            let mut session = twin.session(seed);
            let baseline = session.baseline();
            let mut levels: Vec<(Phase, f64)> = protocol.loads_g.iter().map(|&l| (Phase::Loading, l)).collect();
            if protocol.unloading {
                levels.extend(protocol.loads_g.iter().rev().skip(1).map(|&l| (Phase::Unloading, l)));
            }
            let mut peaks: Vec<f64> = vec![0.0; twin.geometry.coils()];
            for (phase, load_g) in levels {
                let indenter = ObjectShape::new("indenter", load_g, vec![[0., 0.], [s, 0.], [s, s], [0., s]], vec![])?;
                let loads = twin.coil_loads(&indenter, &Placement::new(c[0], c[1], 0.0));
                let seated = twin.seated_loads(&loads, &mut session.rng);
                for (p, l) in peaks.iter_mut().zip(&seated) {
                    *p = (*p).max(*l);
                }
                let ideal = twin.ideal_codes(&seated, (phase == Phase::Unloading).then_some(&peaks[..]));
                let mut sum = vec![0.0; ideal.len()];
                for _ in 0..protocol.samples_per_level {
                    for (k, r) in session.sample_ideal(&ideal).iter().enumerate() {
                        sum[k] += baseline[k] - r.code as f64;
                    }
                }
                let deltas = sum.iter().map(|v| v / protocol.samples_per_level as f64).collect();
                out.push(IndentationRecord { loaded_coil: coil, repetition: rep, phase, load_g, deltas });
            }
        }
    }
    Ok(out)
}

/// Write indentation records as CSV (see the module docs for the columns).
pub fn write_records_csv(path: &Path, records: &[IndentationRecord]) -> Result<(), BoardError> {
    let n = records.first().map_or(0, |r| r.deltas.len());
    let mut s = String::from("loaded_coil,repetition,phase,load_g");
    for k in 0..n {
        let _ = write!(s, ",delta_{k}");
    }
    s.push('\n');
    for r in records {
        let phase = if r.phase == Phase::Loading { "loading" } else { "unloading" };
        let _ = write!(s, "{},{},{},{}", r.loaded_coil, r.repetition, phase, r.load_g);
        for d in &r.deltas {
            let _ = write!(s, ",{d}");
        }
        s.push('\n');
    }
    save_atomically(path, s.as_bytes())
}

/// Write `bytes` to `path` through a temporary sibling renamed over the old file
/// ([`ncasense_fsio::replace_file_atomically`]): an interrupted save leaves the old file or the
/// new one, never a truncated file.
fn save_atomically(path: &Path, bytes: &[u8]) -> Result<(), BoardError> {
    ncasense_fsio::replace_file_atomically(path, bytes).map_err(|e| {
        let (path, source) = e.into_path_and_io();
        BoardError::Io { path, source }
    })
}

/// Read indentation records from CSV for a board of `coils` coils; names the line and column
/// of anything malformed.
pub fn read_records_csv(path: &Path, coils: usize) -> Result<Vec<IndentationRecord>, BoardError> {
    let text = ncasense_fsio::limits::CALIBRATION_RECORDS.read_to_string(path)?;
    let err = |line: usize, message: String| BoardError::Csv { path: path.into(), line, message };
    let table = parse_csv(&text).map_err(|e| err(e.line(), e.to_string()))?;
    let need = ["loaded_coil", "repetition", "phase", "load_g"];
    let idx: Vec<usize> = need
        .iter()
        .map(|n| table.column(n).ok_or_else(|| err(1, format!("missing column {n:?}"))))
        .collect::<Result<_, _>>()?;
    let delta_idx: Vec<usize> = (0..coils)
        .map(|k| table.column(&format!("delta_{k}")).ok_or_else(|| err(1, format!("missing column \"delta_{k}\""))))
        .collect::<Result<_, _>>()?;
    let mut out = Vec::with_capacity(table.rows.len());
    for (line, f) in &table.rows {
        if f.len() != table.header.len() {
            return Err(err(*line, format!("{} fields, the header has {}", f.len(), table.header.len())));
        }
        let num = |i: usize, name: &str| parse_number(&f[i], name).map_err(|e| err(*line, e.to_string()));
        let coil = num(idx[0], "loaded_coil")?;
        if coil < 0.0 || coil.fract() != 0.0 || coil as usize >= coils {
            return Err(err(*line, format!("loaded_coil {} is not a coil index in 0..{coils}", f[idx[0]])));
        }
        let rep = num(idx[1], "repetition")?;
        if rep < 0.0 || rep.fract() != 0.0 {
            return Err(err(*line, format!("repetition {} is not a whole number >= 0", f[idx[1]])));
        }
        let phase = match f[idx[2]].as_str() {
            "loading" => Phase::Loading,
            "unloading" => Phase::Unloading,
            other => return Err(err(*line, format!("phase {other:?} is not \"loading\" or \"unloading\""))),
        };
        let load_g = num(idx[3], "load_g")?;
        let deltas =
            delta_idx.iter().enumerate().map(|(k, &i)| num(i, &format!("delta_{k}"))).collect::<Result<_, _>>()?;
        out.push(IndentationRecord { loaded_coil: coil as usize, repetition: rep as usize, phase, load_g, deltas });
    }
    Ok(out)
}

/// One coil's curve: grams from the baseline-relative code.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CoilCalibration {
    /// `grams = polynomial(baseline - code)`.
    pub polynomial: Polynomial,
    /// RMS residual of the fit, g.
    pub rmse_g: f64,
    /// Points the fit used.
    pub points: usize,
}

/// The polynomial degrees a calibration may have ([`Calibration::fit`] and
/// [`Calibration::load`]).
pub const DEGREE_RANGE: std::ops::RangeInclusive<usize> = 1..=6;

/// Why a [`Calibration`]'s curves cannot be applied (the field is named as in the JSON file:
/// `coils[k].polynomial.x_scale`).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CurveError {
    /// `degree` is outside [`DEGREE_RANGE`].
    #[error("degree {degree}: accepted range is {}..={}", DEGREE_RANGE.start(), DEGREE_RANGE.end())]
    Degree {
        /// The degree given.
        degree: usize,
    },
    /// A curve does not have `degree + 1` coefficients.
    #[error("coils[{coil}].polynomial.coeffs holds {got} coefficients: degree {degree} needs {}", degree + 1)]
    CoefficientCount {
        /// The coil's row-major index.
        coil: usize,
        /// The calibration's degree.
        degree: usize,
        /// Coefficients the curve holds.
        got: usize,
    },
    /// `x_scale` is not a finite positive number (`grams` divides by it).
    #[error("coils[{coil}].polynomial.x_scale = {value:?}: accepted range is a finite number > 0")]
    XScale {
        /// The coil's row-major index.
        coil: usize,
        /// The value given.
        value: f64,
    },
    /// A coefficient is not finite (only reachable from code: JSON holds finite numbers).
    #[error("coils[{coil}].polynomial.coeffs[{index}] = {value:?}: accepted range is a finite number")]
    Coefficient {
        /// The coil's row-major index.
        coil: usize,
        /// The coefficient's index (constant term 0).
        index: usize,
        /// The value given.
        value: f64,
    },
    /// `rmse_g` is not a finite number >= 0.
    #[error("coils[{coil}].rmse_g = {value:?}: accepted range is a finite number >= 0")]
    Rmse {
        /// The coil's row-major index.
        coil: usize,
        /// The value given.
        value: f64,
    },
}

/// A whole board's calibration, as saved to JSON.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// Coil rows.
    pub rows: usize,
    /// Coil columns.
    pub cols: usize,
    /// Polynomial degree.
    pub degree: usize,
    /// Per coil, row-major.
    pub coils: Vec<CoilCalibration>,
}

impl Calibration {
    /// Fit each coil's polynomial (degree `degree`, 1 to 6) to its own response in `records`
    /// (loading and unloading levels, plus the zero point of each repetition).
    pub fn fit(records: &[IndentationRecord], rows: usize, cols: usize, degree: usize) -> Result<Self, BoardError> {
        if !DEGREE_RANGE.contains(&degree) {
            return Err(BoardError::Calibration(format!("polynomial degree must be 1 to 6, got {degree}")));
        }
        let coils = (0..rows * cols)
            .map(|k| {
                let mine: Vec<&IndentationRecord> = records.iter().filter(|r| r.loaded_coil == k).collect();
                let mut reps: Vec<usize> = mine.iter().map(|r| r.repetition).collect();
                reps.sort_unstable();
                reps.dedup();
                let mut xs: Vec<f64> = vec![0.0; reps.len()];
                let mut ys: Vec<f64> = vec![0.0; reps.len()];
                for r in &mine {
                    xs.push(*r.deltas.get(k).ok_or_else(|| {
                        BoardError::Calibration(format!("record for coil {k} has only {} deltas", r.deltas.len()))
                    })?);
                    ys.push(r.load_g);
                }
                let polynomial =
                    fit_polynomial(&xs, &ys, degree).map_err(|e| BoardError::Calibration(format!("coil {k}: {e}")))?;
                Ok(CoilCalibration { rmse_g: rmse(&polynomial, &xs, &ys), points: xs.len(), polynomial })
            })
            .collect::<Result<_, BoardError>>()?;
        Ok(Calibration { rows, cols, degree, coils })
    }

    /// Check every curve against the degree: `degree` within [`DEGREE_RANGE`], `degree + 1`
    /// finite coefficients per coil, a finite positive `x_scale` and a finite `rmse_g >= 0`;
    /// the first problem is named by coil and field.
    pub fn validate_curves(&self) -> Result<(), CurveError> {
        if !DEGREE_RANGE.contains(&self.degree) {
            return Err(CurveError::Degree { degree: self.degree });
        }
        for (coil, c) in self.coils.iter().enumerate() {
            let p = &c.polynomial;
            if p.coeffs.len() != self.degree + 1 {
                return Err(CurveError::CoefficientCount { coil, degree: self.degree, got: p.coeffs.len() });
            }
            if !(p.x_scale.is_finite() && p.x_scale > 0.0) {
                return Err(CurveError::XScale { coil, value: p.x_scale });
            }
            if let Some((index, &value)) = p.coeffs.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(CurveError::Coefficient { coil, index, value });
            }
            if !(c.rmse_g.is_finite() && c.rmse_g >= 0.0) {
                return Err(CurveError::Rmse { coil, value: c.rmse_g });
            }
        }
        Ok(())
    }

    /// Grams on coil `k` for a baseline-relative code `delta = baseline - code`.
    pub fn grams(&self, k: usize, delta: f64) -> f64 {
        self.coils[k].polynomial.eval(delta)
    }

    /// Grams for one sample of raw readings against a baseline; a coil with any error flag
    /// reads 0 g (a failed channel, as the paper's fault model treats it).
    pub fn apply(&self, readings: &[LdcReading], baseline: &[f64]) -> Vec<f32> {
        readings
            .iter()
            .zip(baseline)
            .enumerate()
            .map(|(k, (r, b))| if r.flags != 0 { 0.0 } else { self.grams(k, b - r.code as f64) as f32 })
            .collect()
    }

    /// Save as pretty JSON, replacing the file atomically (a temporary sibling renamed over
    /// it: an interrupted save leaves the old calibration or the new one).
    pub fn save(&self, path: &Path) -> Result<(), BoardError> {
        let s = serde_json::to_string_pretty(self)
            .map_err(|e| BoardError::Json { path: path.into(), message: e.to_string() })?;
        save_atomically(path, s.as_bytes())
    }

    /// Load from JSON, checking that there is one curve per coil and that every curve fits
    /// the degree ([`Calibration::validate_curves`]); the message names the file and field.
    pub fn load(path: &Path) -> Result<Self, BoardError> {
        let s = ncasense_fsio::limits::CALIBRATION.read_to_string(path)?;
        let c: Calibration =
            serde_json::from_str(&s).map_err(|e| BoardError::Json { path: path.into(), message: e.to_string() })?;
        if c.rows.checked_mul(c.cols) != Some(c.coils.len()) {
            return Err(BoardError::Json {
                path: path.into(),
                message: format!("{} curves for a {} x {} board", c.coils.len(), c.rows, c.cols),
            });
        }
        c.validate_curves().map_err(|e| BoardError::Json { path: path.into(), message: e.to_string() })?;
        Ok(c)
    }
}

#[cfg(test)]
mod tests {
    use super::super::geometry::BoardGeometry;
    use super::super::physics::TwinParameters;
    use super::*;

    fn small_protocol() -> IndentationProtocol {
        IndentationProtocol { repetitions: 2, samples_per_level: 4, ..IndentationProtocol::paper() }
    }

    #[test]
    fn fit_recovers_loads_on_the_twin() {
        let twin = BoardTwin::new(BoardGeometry::PAPER, TwinParameters::default(), 11).unwrap();
        let recs = simulate_indentation(&twin, &small_protocol()).unwrap();
        assert_eq!(recs.len(), 16 * 2 * (15 + 14));
        let cal = Calibration::fit(&recs, 4, 4, 2).unwrap();
        for c in &cal.coils {
            assert!(c.rmse_g < 15.0, "rmse {}", c.rmse_g);
        }
        // 200 g on coil 5 through the twin, back to grams through the calibration.
        let s = twin.geometry.coil_size;
        let ind = ObjectShape::new("w", 200.0, vec![[0., 0.], [s, 0.], [s, s], [0., s]], vec![]).unwrap();
        let c = twin.geometry.coil(5).centre;
        let rec = twin.record_placement(&ind, &Placement::new(c[0], c[1], 0.0), 10, 3);
        let g: f32 = rec.samples.iter().map(|s| cal.apply(s, &rec.baseline)[5]).sum::<f32>() / 10.0;
        assert!((g - 200.0 * (1.0 - 4.0 * 0.0146 - 4.0 * 0.003) as f32).abs() < 25.0, "{g}");
    }

    #[test]
    fn records_csv_round_trip_and_errors() {
        let dir = crate::testdir::TestDir::new("calib_csv");
        let twin = BoardTwin::new(BoardGeometry::PAPER, TwinParameters::default(), 1).unwrap();
        let p = IndentationProtocol {
            loads_g: vec![50.0, 100.0],
            repetitions: 1,
            samples_per_level: 1,
            ..small_protocol()
        };
        let recs = simulate_indentation(&twin, &p).unwrap();
        let path = dir.path().join("rec.csv");
        write_records_csv(&path, &recs).unwrap();
        let back = read_records_csv(&path, 16).unwrap();
        assert_eq!(back.len(), recs.len());
        assert_eq!(back[3].phase, recs[3].phase);
        assert!((back[3].deltas[2] - recs[3].deltas[2]).abs() < 1e-9);
        let mut text = std::fs::read_to_string(&path).unwrap();
        text.push_str("0,0,sideways,5");
        text.push_str(&",1".repeat(16));
        text.push('\n');
        std::fs::write(&path, &text).unwrap();
        let e = read_records_csv(&path, 16).unwrap_err().to_string();
        assert!(e.contains("rec.csv:") && e.contains("sideways"), "{e}");
        let cal = Calibration::fit(&recs, 4, 4, 1).unwrap();
        let cp = dir.path().join("cal.json");
        cal.save(&cp).unwrap();
        // Saved again over itself: one rename, so a reader of the old file reads it whole
        // (an in-place write truncated it under the reader) and no temporary file is left.
        let old_text = std::fs::read(&cp).unwrap();
        let mut reader = std::fs::File::open(&cp).unwrap();
        let mut other = cal.clone();
        other.coils[0].rmse_g += 1.0;
        other.save(&cp).unwrap();
        let mut seen = Vec::new();
        std::io::Read::read_to_end(&mut reader, &mut seen).unwrap();
        assert_eq!(seen, old_text);
        assert_eq!(Calibration::load(&cp).unwrap().coils[0].rmse_g, other.coils[0].rmse_g);
        assert!(!dir.path().join(format!(".cal.json.tmp-{}", std::process::id())).exists());
        cal.save(&cp).unwrap();
        let back = Calibration::load(&cp).unwrap();
        assert_eq!((back.rows, back.cols, back.degree, back.coils.len()), (4, 4, 1, 16));
        for k in 0..16 {
            assert!((back.grams(k, 5000.0) - cal.grams(k, 5000.0)).abs() < 1e-9);
        }
        assert!(Calibration::fit(&recs, 4, 4, 9).is_err());

        let text = std::fs::read_to_string(&cp).unwrap().replacen("\"degree\"", "\"degre\": 1, \"degree\"", 1);
        std::fs::write(&cp, text).unwrap();
        let e = Calibration::load(&cp).unwrap_err().to_string();
        assert!(e.contains("cal.json") && e.contains("unknown field `degre`"), "{e}");
    }

    #[test]
    fn curves_that_do_not_fit_the_degree_or_divide_by_zero_are_refused() {
        let dir = crate::testdir::TestDir::new("calib_curves");
        let curve = |x_scale: f64, coeffs: Vec<f64>| CoilCalibration {
            polynomial: Polynomial { x_scale, coeffs },
            rmse_g: 0.025,
            points: 6,
        };
        let good = Calibration { rows: 1, cols: 2, degree: 2, coils: vec![curve(36889.0, vec![0.04, 397.7, 2.2]); 2] };
        assert_eq!(good.validate_curves(), Ok(()));
        let path = dir.path().join("cal.json");
        let load = |c: &Calibration| {
            c.save(&path).unwrap();
            Calibration::load(&path).map_err(|e| e.to_string())
        };
        assert_eq!(load(&good).unwrap(), good);
        // "degree": 5 with curves of 3 coefficients used to load.
        let e = load(&Calibration { degree: 5, ..good.clone() }).unwrap_err();
        assert!(e.contains("cal.json: coils[0].polynomial.coeffs holds 3 coefficients: degree 5 needs 6"), "{e}");
        let e = load(&Calibration { degree: 0, coils: vec![curve(1.0, vec![1.0]); 2], ..good.clone() }).unwrap_err();
        assert!(e.contains("cal.json: degree 0: accepted range is 1..=6"), "{e}");
        // "x_scale": 0 made every grams() NaN or infinite.
        let mut zero = good.clone();
        zero.coils[1].polynomial.x_scale = 0.0;
        let e = load(&zero).unwrap_err();
        assert!(
            e.contains("cal.json: coils[1].polynomial.x_scale = 0.0: accepted range is a finite number > 0"),
            "{e}"
        );
        zero.coils[1].polynomial.x_scale = -2.0;
        assert_eq!(zero.validate_curves(), Err(CurveError::XScale { coil: 1, value: -2.0 }));
        let mut inf = good.clone();
        inf.coils[0].polynomial.coeffs[2] = f64::INFINITY;
        assert_eq!(inf.validate_curves(), Err(CurveError::Coefficient { coil: 0, index: 2, value: f64::INFINITY }));
        let mut rmse = good.clone();
        rmse.coils[0].rmse_g = -1.0;
        assert!(load(&rmse).unwrap_err().contains("coils[0].rmse_g = -1"));
    }

    #[test]
    fn files_past_their_limit_are_refused_naming_the_limit() {
        let e = Calibration::load(Path::new("/dev/zero")).unwrap_err().to_string();
        assert!(e.contains("/dev/zero") && e.contains("16 MiB") && e.contains("calibration file"), "{e}");
    }

    #[test]
    fn protocol_steps() {
        let p = IndentationProtocol::stepped(5.0, 600.0, 5.0).unwrap();
        assert_eq!(p.loads_g.len(), 120);
        assert_eq!(*p.loads_g.last().unwrap(), 600.0);
        assert!(IndentationProtocol::stepped(5.0, 1.0, 5.0).is_err());
        assert!(IndentationProtocol::stepped(5.0, 100.0, 0.0).is_err());
    }
}

//! What the twin reports about one placement and about an indentation run: the mean reading of
//! every coil under a placed object ([`PlacementReadout`], as JSON or as board-shaped tables),
//! the indentation records of a run (simulated or read from CSV), and the characterization of
//! a twin with its overload sweep ([`characterize_twin`]).

use std::path::Path;

use serde::Serialize;

use crate::calibration::{read_records_csv, simulate_indentation};
use crate::ldc_codes::flag_names;
use crate::polygon::Point;
use crate::{
    characterize, BoardError, BoardTwin, Calibration, CharacterizationReport, IndentationProtocol, IndentationRecord,
    LdcReading, ObjectShape, Placement,
};

/// Why a placement could not be read out.
#[derive(Debug, thiserror::Error)]
pub enum ReadoutError {
    /// No samples were asked for.
    #[error("samples must be at least 1, got 0")]
    NoSamples,
    /// The calibration is for another board.
    #[error("the calibration has {calibration} coils, the board {board}")]
    CalibrationSize {
        /// Coils of the calibration.
        calibration: usize,
        /// Coils of the board.
        board: usize,
    },
}

/// Every coil's reading under one placed object, averaged over the recorded samples
/// (row-major coils).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PlacementReadout {
    /// The object's name.
    pub object: String,
    /// Where it lies.
    pub placement: Placement,
    /// The placed face's centroid, board mm.
    pub centre_mm: Point,
    /// The load each coil senses, N (noise-free).
    pub load_n: Vec<f64>,
    /// The mean 28-bit code.
    pub mean_code: Vec<f64>,
    /// The unloaded code measured before the object was put down.
    pub baseline_code: Vec<f64>,
    /// `(baseline - mean code) / uncalibrated_codes_per_unit`.
    pub uncalibrated: Vec<f64>,
    /// The mean calibrated reading, g.
    pub calibrated_g: Vec<f64>,
    /// The union of every sample's error flags.
    pub flags: Vec<u8>,
    /// Samples averaged.
    #[serde(skip)]
    pub samples: usize,
    /// The object's mass, g.
    #[serde(skip)]
    pub mass_g: f64,
    /// The object's contact area, mm².
    #[serde(skip)]
    pub area_mm2: f64,
    /// The divisor of `uncalibrated`.
    #[serde(skip)]
    pub codes_per_unit: f64,
    /// Board rows (the tables' shape).
    #[serde(skip)]
    pub rows: usize,
    /// Board columns.
    #[serde(skip)]
    pub cols: usize,
}

impl PlacementReadout {
    /// Put `object` on `twin` at `placement`, record `samples` samples (seeded by `seed`) and
    /// average them; grams through `calibration`. Refuses zero samples and a calibration of
    /// another coil count.
    pub fn measure(
        twin: &BoardTwin,
        object: &ObjectShape,
        placement: &Placement,
        calibration: &Calibration,
        samples: usize,
        seed: u64,
    ) -> Result<Self, ReadoutError> {
        let n = twin.geometry.coils();
        if samples == 0 {
            return Err(ReadoutError::NoSamples);
        }
        if calibration.coils.len() != n {
            return Err(ReadoutError::CalibrationSize { calibration: calibration.coils.len(), board: n });
        }
        let rec = twin.record_placement(object, placement, samples, seed);
        let mean = |f: &dyn Fn(&[LdcReading], usize) -> f64| -> Vec<f64> {
            (0..n).map(|k| rec.samples.iter().map(|s| f(s, k)).sum::<f64>() / rec.samples.len() as f64).collect()
        };
        let mean_code = mean(&|s, k| s[k].code as f64);
        let calibrated_g = mean(&|s, k| calibration.apply(s, &rec.baseline)[k] as f64);
        let codes_per_unit = twin.params.uncalibrated_codes_per_unit;
        let uncalibrated = (0..n).map(|k| (rec.baseline[k] - mean_code[k]) / codes_per_unit).collect();
        Ok(PlacementReadout {
            object: object.name.clone(),
            placement: *placement,
            centre_mm: object.placed(placement).centroid(),
            load_n: twin.coil_loads(object, placement),
            mean_code,
            flags: (0..n).map(|k| rec.samples.iter().fold(0, |f, s| f | s[k].flags)).collect(),
            baseline_code: rec.baseline,
            uncalibrated,
            calibrated_g,
            samples,
            mass_g: object.mass_g,
            area_mm2: object.area(),
            codes_per_unit,
            rows: twin.geometry.rows,
            cols: twin.geometry.cols,
        })
    }

    /// A heading line, then the sensed load, calibrated, uncalibrated and raw-code tables
    /// (and the error flags when any is raised), each shaped like the board seen from above.
    pub fn to_tables(&self) -> String {
        let (r, c, p) = (self.rows, self.cols, &self.placement);
        let mut s = format!(
            "object {} ({} g, {:.0} mm²) at ({:.2}, {:.2}) mm, rotated {:.1}°; true centre ({:.2}, {:.2}) mm; mean of {} samples\n\n",
            self.object, self.mass_g, self.area_mm2, p.x_mm, p.y_mm, p.rotation_deg, self.centre_mm[0], self.centre_mm[1], self.samples
        );
        let fmt = |v: &[f64], digits: usize| v.iter().map(|x| format!("{x:.digits$}")).collect::<Vec<_>>();
        s += &format!("sensed load (N):\n{}\n", coil_table(r, c, &fmt(&self.load_n, 3)));
        s += &format!("calibrated (g):\n{}\n", coil_table(r, c, &fmt(&self.calibrated_g, 1)));
        let unit = self.codes_per_unit;
        s += &format!("uncalibrated (baseline - code) / {unit}:\n{}\n", coil_table(r, c, &fmt(&self.uncalibrated, 1)));
        s += &format!("mean raw code:\n{}\n", coil_table(r, c, &fmt(&self.mean_code, 0)));
        if self.flags.iter().any(|f| *f != 0) {
            let names: Vec<String> =
                self.flags.iter().map(|f| if *f == 0 { "-".into() } else { flag_names(*f) }).collect();
            s += &format!("error flags:\n{}\n", coil_table(r, c, &names));
        }
        s
    }
}

/// Row-major per-coil `values` as a `rows x cols` table, highest row first so that it looks
/// like the board seen from above (y up); columns right-aligned to the widest value (at least 6).
/// Missing values print as blanks.
pub fn coil_table(rows: usize, cols: usize, values: &[String]) -> String {
    let w = values.iter().map(|v| v.len()).max().unwrap_or(1).max(6);
    let mut s = String::new();
    for r in (0..rows).rev() {
        let cell = |c: usize| values.get(r * cols + c).map_or("", String::as_str);
        let line: Vec<String> = (0..cols).map(|c| format!("{:>w$}", cell(c))).collect();
        s.push_str(&format!("  row {r}: {}\n", line.join(" ")));
    }
    s
}

/// The twin's calibration by the paper's indentation protocol and a quadratic per coil.
pub fn paper_calibration(twin: &BoardTwin) -> Result<Calibration, BoardError> {
    let records = simulate_indentation(twin, &IndentationProtocol::paper())?;
    Calibration::fit(&records, twin.geometry.rows, twin.geometry.cols, 2)
}

/// The indentation records of a run: read from the CSV at `recorded` (checked against the
/// twin's coil count) when given, else simulated on `twin` with `protocol`.
pub fn indentation_records(
    twin: &BoardTwin,
    protocol: &IndentationProtocol,
    recorded: Option<&Path>,
) -> Result<Vec<IndentationRecord>, BoardError> {
    match recorded {
        Some(path) => read_records_csv(path, twin.geometry.coils()),
        None => simulate_indentation(twin, protocol),
    }
}

/// Mean and worst fit RMSE over the coils of `calibration`, g.
pub fn fit_rmse_g(calibration: &Calibration) -> (f64, f64) {
    let worst = calibration.coils.iter().map(|c| c.rmse_g).fold(0.0, f64::max);
    let mean = calibration.coils.iter().map(|c| c.rmse_g).sum::<f64>() / calibration.coils.len().max(1) as f64;
    (mean, worst)
}

/// The range sweep of [`characterize_twin`]: one loading pass from 25 g to `max_g` in 25 g
/// steps (no unloading), `samples_per_level` samples each.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OverloadSweep {
    /// Largest load, g.
    pub max_g: f64,
    /// Samples averaged per level.
    pub samples_per_level: usize,
    /// Seed of the sweep's noise.
    pub seed: u64,
}

/// Characterize `twin` from its indentation `records`: fit a polynomial of `degree` per coil,
/// run the `overload` sweep when given (it measures the range), and report sensitivity,
/// range, crosstalk, RMSE, hysteresis and repeatability.
pub fn characterize_twin(
    twin: &BoardTwin,
    records: &[IndentationRecord],
    degree: usize,
    overload: Option<OverloadSweep>,
) -> Result<CharacterizationReport, BoardError> {
    let g = twin.geometry;
    let calibration = Calibration::fit(records, g.rows, g.cols, degree)?;
    let over = match overload {
        Some(o) => {
            let protocol = IndentationProtocol {
                repetitions: 1,
                unloading: false,
                samples_per_level: o.samples_per_level,
                seed: o.seed,
                ..IndentationProtocol::stepped(25.0, o.max_g, 25.0)?
            };
            Some(simulate_indentation(twin, &protocol)?)
        }
        None => None,
    };
    Ok(characterize(records, over.as_deref(), &calibration, |k| g.edge_neighbours(k), twin.params.gravity))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::all_catalogue;
    use crate::{BoardGeometry, TwinParameters};

    fn twin() -> BoardTwin {
        BoardTwin::new(BoardGeometry::PAPER, TwinParameters::default(), 1).unwrap()
    }

    #[test]
    fn tables_put_the_highest_row_first() {
        let values: Vec<String> = (0..6).map(|k| k.to_string()).collect();
        let t = coil_table(2, 3, &values);
        assert_eq!(t, "  row 1:      3      4      5\n  row 0:      0      1      2\n");
        assert_eq!(coil_table(1, 2, &["1234567".into()]), "  row 0: 1234567        \n");
    }

    #[test]
    fn a_heavy_square_reads_on_the_coils_under_it() {
        let twin = twin();
        let square = all_catalogue().into_iter().find(|o| o.name == "B").unwrap();
        let cal = paper_calibration(&twin).unwrap();
        let at = Placement::new(-56.25, -56.25, 0.0);
        let r = PlacementReadout::measure(&twin, &square, &at, &cal, 5, 3).unwrap();
        assert_eq!(r.calibrated_g.len(), 16);
        // Coil 0 (row 0, col 0) is under the square's centre; coil 15 is far from it.
        assert!(r.load_n[0] > 0.5 && r.load_n[15] < 0.01, "{:?}", r.load_n);
        assert!(r.calibrated_g[0] > 50.0 && r.calibrated_g[15].abs() < 20.0, "{:?}", r.calibrated_g);
        assert!(r.uncalibrated[0] > 0.0);
        assert!((r.centre_mm[0] + 56.25).abs() < 1e-9);
        let text = r.to_tables();
        assert!(text.starts_with("object B (500 g, 5184 mm²) at (-56.25, -56.25) mm"), "{text}");
        assert!(text.contains("calibrated (g):\n  row 3:") && text.contains("mean raw code:"), "{text}");
        let e = PlacementReadout::measure(&twin, &square, &at, &cal, 0, 3).unwrap_err();
        assert!(e.to_string().contains("samples must be at least 1"), "{e}");
        let small =
            BoardTwin::new(BoardGeometry { rows: 2, cols: 2, ..BoardGeometry::PAPER }, TwinParameters::default(), 1)
                .unwrap();
        let e = PlacementReadout::measure(&small, &square, &at, &cal, 1, 3).unwrap_err();
        assert!(e.to_string().contains("the calibration has 16 coils, the board 4"), "{e}");
    }

    #[test]
    fn characterization_with_and_without_the_overload_sweep() {
        let twin = twin();
        let protocol = IndentationProtocol { repetitions: 1, samples_per_level: 2, ..IndentationProtocol::paper() };
        let records = indentation_records(&twin, &protocol, None).unwrap();
        let cal = Calibration::fit(&records, 4, 4, 2).unwrap();
        let (mean, worst) = fit_rmse_g(&cal);
        assert!(mean > 0.0 && worst >= mean);
        let sweep = OverloadSweep { max_g: 1000.0, samples_per_level: 2, seed: 9 };
        let with = characterize_twin(&twin, &records, 2, Some(sweep)).unwrap();
        let without = characterize_twin(&twin, &records, 2, None).unwrap();
        assert_ne!(with.to_markdown(), without.to_markdown());
        assert!(characterize_twin(&twin, &records, 9, None).is_err());
        let missing = Path::new("/nonexistent/records.csv");
        assert!(indentation_records(&twin, &protocol, Some(missing)).is_err());
    }
}

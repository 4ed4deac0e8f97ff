//! Characterization of a board from its indentation records, with the metrics the paper
//! lists (repeatability, range, crosstalk, RMSE, hysteresis, sensitivity), per coil and
//! overall (mean and standard deviation over coils), as Markdown and JSON.
//!
//! Definitions (the paper names the metrics but not their formulas; these are ours):
//! - sensitivity: slope of a least-squares line through the coil's loading levels, codes/g;
//! - range: the load at which the response falls 5 % below the coil's low-load line (least
//!   squares through the origin over the levels up to 25 % of the largest load; two
//!   consecutive levels must fall below), linearly interpolated, N; when it never does, the
//!   largest load applied (`saturated: false`);
//! - crosstalk: at the largest loading level, the mean over the pressed coil's edge
//!   neighbours of `delta_neighbour / delta_pressed`, %;
//! - fit RMSE: the calibration curve's RMS residual, g and % of the largest load;
//! - hysteresis: the largest `|unloading - loading|` response at one level (averaged over
//!   repetitions) as % of the largest loading response;
//! - repeatability: `100 * (1 - CV)` averaged over loading levels, where CV is the standard
//!   deviation over repetitions of the level's response divided by its mean (0 when the
//!   protocol has one repetition: not measurable; the coil's entry is then `null`).

use super::calibration::{Calibration, IndentationRecord, Phase};
use super::polyfit::fit_polynomial;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;

/// Metrics of one coil.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CoilMetrics {
    /// Row-major coil index.
    pub coil: usize,
    /// Codes per gram.
    pub sensitivity_codes_per_g: f64,
    /// Force range before saturation, N.
    pub range_n: f64,
    /// Whether the knee was reached within the applied loads (else `range_n` is a lower bound).
    pub saturated: bool,
    /// Mean crosstalk to edge neighbours, %.
    pub crosstalk_pct: f64,
    /// Calibration fit RMSE, g.
    pub fit_rmse_g: f64,
    /// Fit RMSE as % of the largest applied load.
    pub fit_rmse_pct: f64,
    /// Hysteresis, % of full-scale response (`None` without unloading data).
    pub hysteresis_pct: Option<f64>,
    /// Repeatability score, % (`None` with a single repetition).
    pub repeatability_pct: Option<f64>,
}

/// Mean and standard deviation of one metric over coils.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation (0 for one value).
    pub sd: f64,
}

/// The whole report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CharacterizationReport {
    /// Per coil.
    pub coils: Vec<CoilMetrics>,
    /// Sensitivity over coils, codes/g.
    pub sensitivity_codes_per_g: Summary,
    /// Range over coils, N.
    pub range_n: Summary,
    /// Crosstalk over coils, %.
    pub crosstalk_pct: Summary,
    /// Fit RMSE over coils, g.
    pub fit_rmse_g: Summary,
    /// Hysteresis over coils, % (absent without unloading data).
    pub hysteresis_pct: Option<Summary>,
    /// Repeatability over coils, % (absent with one repetition).
    pub repeatability_pct: Option<Summary>,
    /// Gravity used to turn grams into newtons.
    pub gravity: f64,
}

fn summary(v: &[f64]) -> Summary {
    let n = v.len().max(1) as f64;
    let mean = v.iter().sum::<f64>() / n;
    let sd = if v.len() > 1 { (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt() } else { 0.0 };
    Summary { mean, sd }
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// The mean response of coil `k` per distinct load level of one phase: (load, per-repetition values).
fn levels(recs: &[&IndentationRecord], k: usize, phase: Phase) -> Vec<(f64, Vec<f64>)> {
    let mut out: Vec<(f64, Vec<f64>)> = Vec::new();
    for r in recs.iter().filter(|r| r.phase == phase) {
        match out.iter_mut().find(|(l, _)| *l == r.load_g) {
            Some((_, v)) => v.push(r.deltas[k]),
            None => out.push((r.load_g, vec![r.deltas[k]])),
        }
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

/// Compute the report from indentation records and the calibration fitted to them (the
/// records of `range_records`, when given, supply the range: e.g. an overload sweep past
/// the calibration range).
pub fn characterize(
    records: &[IndentationRecord],
    range_records: Option<&[IndentationRecord]>,
    calibration: &Calibration,
    edge_neighbours: impl Fn(usize) -> Vec<usize>,
    gravity: f64,
) -> CharacterizationReport {
    let n = calibration.coils.len();
    let max_load = records.iter().map(|r| r.load_g).fold(0.0, f64::max);
    let coils: Vec<CoilMetrics> = (0..n)
        .map(|k| {
            let mine: Vec<&IndentationRecord> = records.iter().filter(|r| r.loaded_coil == k).collect();
            let load = levels(&mine, k, Phase::Loading);
            let means: Vec<(f64, f64)> = load.iter().map(|(l, v)| (*l, mean(v))).collect();
            let (xs, ys): (Vec<f64>, Vec<f64>) = means.iter().cloned().unzip();
            let sensitivity = fit_polynomial(&xs, &ys, 1).map(|p| p.derivative(0.0)).unwrap_or(0.0);
            let range_src: Vec<&IndentationRecord> = match range_records {
                Some(r) => r.iter().filter(|r| r.loaded_coil == k).collect(),
                None => mine.clone(),
            };
            let (range_g, saturated) = knee(&levels(&range_src, k, Phase::Loading));
            let top = mine.iter().filter(|r| r.phase == Phase::Loading && r.load_g == max_load).collect::<Vec<_>>();
            let nb = edge_neighbours(k);
            let crosstalk = if top.is_empty() || nb.is_empty() {
                0.0
            } else {
                mean(
                    &top.iter()
                        .flat_map(|r| nb.iter().map(move |&j| 100.0 * r.deltas[j] / r.deltas[k].abs().max(1e-9)))
                        .collect::<Vec<_>>(),
                )
            };
            let full = means.iter().map(|m| m.1).fold(0.0, f64::max).max(1e-9);
            let unload = levels(&mine, k, Phase::Unloading);
            let hysteresis = (!unload.is_empty()).then(|| {
                unload
                    .iter()
                    .filter_map(|(l, v)| means.iter().find(|m| m.0 == *l).map(|m| (mean(v) - m.1).abs()))
                    .fold(0.0, f64::max)
                    / full
                    * 100.0
            });
            let repeatability = (load.iter().any(|(_, v)| v.len() > 1)).then(|| {
                let scores: Vec<f64> = load
                    .iter()
                    .filter(|(_, v)| v.len() > 1)
                    .map(|(_, v)| {
                        let s = summary(v);
                        (1.0 - s.sd / s.mean.abs().max(1e-9)).max(0.0)
                    })
                    .collect();
                100.0 * mean(&scores)
            });
            let rmse = calibration.coils[k].rmse_g;
            CoilMetrics {
                coil: k,
                sensitivity_codes_per_g: sensitivity,
                range_n: range_g / 1000.0 * gravity,
                saturated,
                crosstalk_pct: crosstalk,
                fit_rmse_g: rmse,
                fit_rmse_pct: 100.0 * rmse / max_load.max(1e-9),
                hysteresis_pct: hysteresis,
                repeatability_pct: repeatability,
            }
        })
        .collect();
    let pick = |f: &dyn Fn(&CoilMetrics) -> f64| summary(&coils.iter().map(f).collect::<Vec<_>>());
    let opt = |f: &dyn Fn(&CoilMetrics) -> Option<f64>| {
        let v: Vec<f64> = coils.iter().filter_map(f).collect();
        (!v.is_empty()).then(|| summary(&v))
    };
    CharacterizationReport {
        sensitivity_codes_per_g: pick(&|c| c.sensitivity_codes_per_g),
        range_n: pick(&|c| c.range_n),
        crosstalk_pct: pick(&|c| c.crosstalk_pct),
        fit_rmse_g: pick(&|c| c.fit_rmse_g),
        hysteresis_pct: opt(&|c| c.hysteresis_pct),
        repeatability_pct: opt(&|c| c.repeatability_pct),
        coils,
        gravity,
    }
}

/// The end of the linear range of a loading curve: (load in g, reached?). The low-load
/// slope is a least-squares line through the origin over the levels up to 25 % of the
/// largest load; from there on, the range ends at the first of two consecutive levels whose
/// response lies 5 % or more below that line (two, so that one badly seated level does not
/// end it), interpolated from the level before.
fn knee(levels: &[(f64, Vec<f64>)]) -> (f64, bool) {
    let pts: Vec<(f64, f64)> = levels.iter().map(|(l, v)| (*l, mean(v))).filter(|p| p.0 > 0.0).collect();
    let Some(last) = pts.last().copied() else { return (0.0, false) };
    let mut low: Vec<(f64, f64)> = pts.iter().copied().filter(|p| p.0 <= 0.25 * last.0).collect();
    if low.len() < 2 {
        low = pts.iter().copied().take(2).collect();
    }
    let (sxy, sxx) = low.iter().fold((0.0, 0.0), |(a, b), p| (a + p.0 * p.1, b + p.0 * p.0));
    let slope = sxy / sxx;
    if slope.is_nan() || slope <= 0.0 {
        return (last.0, false);
    }
    let cut = 0.95;
    let ratios: Vec<(f64, f64)> = pts.iter().map(|p| (p.0, p.1 / (slope * p.0))).collect();
    let start = ratios.iter().position(|p| p.0 > 0.25 * last.0).unwrap_or(ratios.len());
    for i in start.max(1)..ratios.len() {
        let below_next = ratios.get(i + 1).is_none_or(|n| n.1 < cut);
        if ratios[i].1 < cut && below_next {
            let (l0, r0) = ratios[i - 1];
            let (l1, r1) = ratios[i];
            let t = if r0 > r1 { ((r0 - cut) / (r0 - r1)).clamp(0.0, 1.0) } else { 1.0 };
            return (l0 + t * (l1 - l0), true);
        }
    }
    (last.0, false)
}

impl CharacterizationReport {
    /// The report as a Markdown document: overall table, then one row per coil.
    pub fn to_markdown(&self) -> String {
        let mut s = String::from("# Board characterization\n\n| metric | mean | sd |\n|---|---|---|\n");
        let row = |s: &mut String, name: &str, v: Option<Summary>| match v {
            Some(v) => {
                let _ = writeln!(s, "| {name} | {:.3} | {:.3} |", v.mean, v.sd);
            }
            None => {
                let _ = writeln!(s, "| {name} | n/a | n/a |");
            }
        };
        row(&mut s, "sensitivity (codes/g)", Some(self.sensitivity_codes_per_g));
        row(&mut s, "range (N)", Some(self.range_n));
        row(&mut s, "crosstalk (%)", Some(self.crosstalk_pct));
        row(&mut s, "fit RMSE (g)", Some(self.fit_rmse_g));
        row(&mut s, "hysteresis (%)", self.hysteresis_pct);
        row(&mut s, "repeatability (%)", self.repeatability_pct);
        s.push_str(
            "\nPaper (16 coils): repeatability 68.22 % ± 27.33 %, range 6.72 N ± 0.78 N, crosstalk 1.57 % ± 1.37 %.\n",
        );
        s.push_str("\n| coil | sensitivity (codes/g) | range (N) | crosstalk (%) | RMSE (g) | RMSE (% FS) | hysteresis (%) | repeatability (%) |\n");
        s.push_str("|---|---|---|---|---|---|---|---|\n");
        let o = |v: Option<f64>| v.map_or("n/a".to_string(), |x| format!("{x:.2}"));
        for c in &self.coils {
            let range = if c.saturated { format!("{:.2}", c.range_n) } else { format!(">= {:.2}", c.range_n) };
            let _ = writeln!(
                s,
                "| {} | {:.2} | {} | {:.2} | {:.2} | {:.2} | {} | {} |",
                c.coil,
                c.sensitivity_codes_per_g,
                range,
                c.crosstalk_pct,
                c.fit_rmse_g,
                c.fit_rmse_pct,
                o(c.hysteresis_pct),
                o(c.repeatability_pct)
            );
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::super::calibration::{simulate_indentation, IndentationProtocol};
    use super::super::geometry::BoardGeometry;
    use super::super::physics::TwinParameters;
    use super::super::twin::BoardTwin;
    use super::*;

    #[test]
    fn twin_metrics_are_near_the_paper() {
        let twin = BoardTwin::new(BoardGeometry::PAPER, TwinParameters::default(), 2).unwrap();
        let p = IndentationProtocol { samples_per_level: 4, ..IndentationProtocol::paper() };
        let recs = simulate_indentation(&twin, &p).unwrap();
        let cal = Calibration::fit(&recs, 4, 4, 2).unwrap();
        let sweep = IndentationProtocol {
            repetitions: 1,
            unloading: false,
            samples_per_level: 4,
            ..IndentationProtocol::stepped(50.0, 1400.0, 50.0).unwrap()
        };
        let over = simulate_indentation(&twin, &sweep).unwrap();
        let g = BoardGeometry::PAPER;
        let r = characterize(&recs, Some(&over), &cal, |k| g.edge_neighbours(k), twin.params.gravity);
        assert!(r.coils.iter().all(|c| c.saturated));
        assert!((r.range_n.mean - 6.72).abs() < 1.0, "range {:?}", r.range_n);
        // Crosstalk seen: 1.46 % / (1 - 4 (1.46 + 0.3) %) = 1.57 %, plus noise.
        assert!(r.crosstalk_pct.mean > 1.0 && r.crosstalk_pct.mean < 3.0, "{:?}", r.crosstalk_pct);
        let h = r.hysteresis_pct.unwrap();
        assert!(h.mean > 0.5 && h.mean < 5.0, "{h:?}");
        let md = r.to_markdown();
        assert!(md.contains("| 15 |"));
        let json = serde_json::to_string(&r).unwrap();
        assert!(json.contains("repeatability_pct"));
    }

    #[test]
    fn knee_by_hand() {
        // Linear 1/g to 400 g, then flat: the ratio to the line is 1 at 400 g and 0.8 at
        // 500 g, so it crosses 0.95 a quarter of the way: 425 g.
        let pts: Vec<(f64, Vec<f64>)> =
            (1..=6).map(|i| (i as f64 * 100.0, vec![(i as f64 * 100.0).min(400.0)])).collect();
        let (g, sat) = knee(&pts);
        assert!(sat);
        assert!((g - 425.0).abs() < 1e-9, "{g}");
        // One low level alone does not end the range.
        let mut dip = pts.clone();
        dip[2].1[0] = 250.0;
        assert!((knee(&dip).0 - 425.0).abs() < 1e-9);
        let lin: Vec<(f64, Vec<f64>)> = (1..=6).map(|i| (i as f64 * 100.0, vec![i as f64 * 100.0])).collect();
        assert_eq!(knee(&lin), (600.0, false));
    }
}

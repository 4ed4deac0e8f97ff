//! Every figure of a reproduction run, drawn into the report directory as PNG and SVG
//! ([`write_figures`]); [`super::markdown`] links them from `report.md`.

use std::path::Path;

use super::figures::{save, BoxPlot, CurvePlot, CurveSeries, Histogram};
use super::ReportError;
use crate::experiments::protocols::Curve;
use crate::experiments::results::{paper, Architecture, DataKind, ModelId, ReproduceResults};

const FIG: (u32, u32) = (760, 460);

pub(super) fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> ReportError + '_ {
    move |source| ReportError::Io { path: path.display().to_string(), source }
}

/// A curve as a plotted series, its levels multiplied by `scale`.
pub(super) fn curve_series(name: String, c: &Curve, scale: f64) -> CurveSeries {
    CurveSeries { name, points: c.points.iter().map(|p| (p.level * scale, p.summary.mean, p.summary.sd)).collect() }
}

/// Draw every figure of `r` into `dir`; returns (figure name, file stem relative to `dir`).
pub fn write_figures(r: &ReproduceResults, dir: &Path) -> Result<Vec<(String, String)>, ReportError> {
    let mut out = Vec::new();
    let mut put = |name: &str, stem: &str| out.push((name.to_string(), stem.to_string()));
    let nca = |data| ModelId { architecture: Architecture::Nca, data };

    // Accuracy: error histogram of the two NCAs.
    let series: Vec<(String, Vec<f64>)> = [DataKind::Calibrated, DataKind::Uncalibrated]
        .iter()
        .filter_map(|&d| r.accuracy_of(nca(d)).map(|a| (nca(d).label(), a.errors.clone())))
        .collect();
    if !series.is_empty() {
        let h = Histogram {
            title: "Error distribution of the NCA (test set)".into(),
            x_label: "distance to the true centre (mm)".into(),
            series,
            bins: 30,
            x_max: None,
        };
        save(&h, &dir.join("accuracy_histogram"), FIG)?;
        put("Error distribution, calibrated vs uncalibrated NCA", "accuracy_histogram");
    }

    // NCA vs CNN box plots.
    let boxes: Vec<(String, _)> = r.accuracy.iter().map(|a| (a.model.label(), a.accuracy.summary)).collect();
    if !boxes.is_empty() {
        let b = BoxPlot { title: "NCA vs centralized CNN".into(), y_label: "error (mm)".into(), boxes };
        save(&b, &dir.join("models_boxplot"), FIG)?;
        put("Box plots of the four models (median, IQR, whiskers = range, dot = mean)", "models_boxplot");
    }

    // Fault curves: the paper's zeroed readings for every model, with the paper's points.
    let cells = (r.data.rows * r.data.cols) as f64;
    let mut zeroed: Vec<CurveSeries> = r
        .faults
        .iter()
        .filter(|c| c.curve.kind == "zeroed")
        .map(|c| curve_series(c.model.label(), &c.curve, 1.0))
        .collect();
    zeroed.extend(super::fault_training::zeroed_series(r));
    if !zeroed.is_empty() {
        let p = CurvePlot {
            title: format!("Fault tolerance: k of {cells} readings set to 0"),
            x_label: "faulty coils k".into(),
            y_label: "error (mm), mean ± sd".into(),
            series: zeroed,
            reference: vec![(
                "paper (calibrated NCA)".into(),
                paper::FAULTS_CALIBRATED.iter().map(|&(k, v)| (k as f64, v)).collect(),
            )],
            x_names: None,
            y_max: None,
        };
        save(&p, &dir.join("faults_zeroed"), FIG)?;
        put("Fault tolerance (readings set to 0)", "faults_zeroed");
    }
    for data in [DataKind::Calibrated, DataKind::Uncalibrated] {
        let kinds: Vec<CurveSeries> = r
            .faults
            .iter()
            .filter(|c| c.model == nca(data))
            .map(|c| curve_series(format!("{} ({})", c.curve.kind, c.curve.detail), &c.curve, 1.0))
            .collect();
        if kinds.len() > 1 {
            let stem = format!("faults_kinds_{}", nca(data).slug());
            let p = CurvePlot {
                title: format!("{}: kinds of fault", nca(data).label()),
                x_label: "faulty coils / dead agents k".into(),
                y_label: "error (mm), mean ± sd".into(),
                series: kinds,
                reference: vec![],
                x_names: None,
                y_max: None,
            };
            save(&p, &dir.join(&stem), FIG)?;
            put(&format!("{}: zeroed, stuck, drifting coils and dead agents", nca(data).label()), &stem);
        }
    }

    if let Some(caption) = super::fault_training::write_figure(r, dir, FIG)? {
        put(&caption, super::fault_training::FIGURE);
    }

    // Noise curves.
    for (kind, title, x_label, scale) in [
        ("multiplicative", "Noise tolerance: r + N(0,1) r level", "noise level (%)", 100.0),
        ("additive", "Additive noise: r + N(0,1) sigma", "sigma (% of the reading scale)", 100.0),
    ] {
        let series: Vec<CurveSeries> = r
            .noise
            .iter()
            .filter(|c| c.curve.kind == kind)
            .map(|c| curve_series(c.model.label(), &c.curve, scale))
            .collect();
        if series.is_empty() {
            continue;
        }
        let stem = format!("noise_{kind}");
        let p = CurvePlot {
            title: title.into(),
            x_label: x_label.into(),
            y_label: "error (mm), mean ± sd".into(),
            series,
            reference: vec![],
            x_names: None,
            y_max: None,
        };
        save(&p, &dir.join(&stem), FIG)?;
        put(&format!("Noise tolerance ({kind})"), &stem);
    }

    // Scalability.
    if !r.scalability.is_empty() {
        let names: Vec<String> = r.scalability.iter().map(|p| p.size.to_string()).collect();
        let idx = |i: usize| i as f64;
        let mut p = CurvePlot {
            title: "Scalability: trained on 8x8, tested on N x N".into(),
            x_label: "board side N".into(),
            y_label: "error (tiles), mean ± sd".into(),
            series: vec![
                CurveSeries {
                    name: "global estimate (mean of contact agents)".into(),
                    points: r
                        .scalability
                        .iter()
                        .enumerate()
                        .map(|(i, p)| (idx(i), p.error_tiles.mean, p.error_tiles.sd))
                        .collect(),
                },
                CurveSeries {
                    name: "individual agents".into(),
                    points: r
                        .scalability
                        .iter()
                        .enumerate()
                        .map(|(i, p)| (idx(i), p.agent_error_tiles.mean, p.agent_error_tiles.sd))
                        .collect(),
                },
            ],
            reference: vec![(
                "paper range".into(),
                vec![(0.0, paper::SCALABILITY_TILES[0]), (0.0, paper::SCALABILITY_TILES[1])],
            )],
            x_names: Some(names.clone()),
            y_max: None,
        };
        p.series.extend(super::fcn::scalability_series(r));
        save(&p, &dir.join("scalability"), FIG)?;
        put("Scalability: error in tiles against board size", "scalability");
        let p = CurvePlot {
            title: format!("Steps until the agents agree (spread < {} tile)", r.settings.agree_threshold),
            x_label: "board side N".into(),
            y_label: "steps, mean ± sd".into(),
            series: vec![CurveSeries {
                name: "steps to agree".into(),
                points: r
                    .scalability
                    .iter()
                    .enumerate()
                    .map(|(i, p)| (idx(i), p.steps_to_agree.mean, p.steps_to_agree.sd))
                    .collect(),
            }],
            reference: vec![],
            x_names: Some(names),
            y_max: None,
        };
        save(&p, &dir.join("scalability_steps"), FIG)?;
        put("Scalability: steps to agree against board size", "scalability_steps");
    }

    // Convergence.
    let mut conv = Vec::new();
    for c in &r.convergence {
        conv.push(CurveSeries {
            name: format!("{}: error", c.model.label()),
            points: c.points.iter().map(|p| (p.step as f64, p.mean_error, p.sd_error)).collect(),
        });
        conv.push(CurveSeries {
            name: format!("{}: agents' spread", c.model.label()),
            points: c.points.iter().map(|p| (p.step as f64, p.mean_spread, f64::NAN)).collect(),
        });
    }
    if !conv.is_empty() {
        let p = CurvePlot {
            title: "Convergence over the NCA steps".into(),
            x_label: "step".into(),
            y_label: "mm".into(),
            series: conv,
            reference: vec![],
            x_names: None,
            y_max: None,
        };
        save(&p, &dir.join("convergence"), FIG)?;
        put("Convergence: error of the mean estimate and the agents' spread per step", "convergence");
    }
    out.extend(super::uncertainty::write_figures(r, dir)?);
    Ok(out)
}

//! The report's lines for fault-aware training (a departure from the paper): the table of the
//! calibrated NCA trained without and with faults under every fault kind, its series in the
//! zeroed-readings figure, and the figure of both NCAs' curves of every kind. Nothing is
//! written for results without it.

use std::fmt::Write as _;
use std::path::Path;

use super::figure_set::curve_series;
use super::figures::{save, CurvePlot, CurveSeries};
use super::markdown::f2;
use super::ReportError;
use crate::experiments::protocols::Curve;
use crate::experiments::results::{Architecture, DataKind, ModelId, ReproduceResults};

/// The file stem of the figure of both NCAs' fault curves.
pub(super) const FIGURE: &str = "faults_training";

/// The fault counts the table shows.
const TABLE_KS: [usize; 4] = [1, 3, 4, 8];

/// The NCA trained without faults on the data the fault-aware one was trained on.
fn without(r: &ReproduceResults) -> ModelId {
    let data = if r.accuracy.iter().any(|a| a.model.data == DataKind::Calibrated) {
        DataKind::Calibrated
    } else {
        DataKind::Uncalibrated
    };
    ModelId { architecture: Architecture::Nca, data }
}

fn at(c: Option<&Curve>, k: usize) -> String {
    c.and_then(|c| c.points.iter().find(|p| p.level == k as f64))
        .map_or("–".into(), |p| format!("{} ± {}", f2(p.summary.mean), f2(p.summary.sd)))
}

/// The fault-aware NCA's zeroed-readings curve, for the paper's fault figure.
pub(super) fn zeroed_series(r: &ReproduceResults) -> Option<CurveSeries> {
    let f = r.fault_training.as_ref()?;
    Some(curve_series(format!("{} fault-aware (departure)", without(r).label()), f.curve("zeroed")?, 1.0))
}

/// The comparison table under the fault curves.
pub(super) fn write_section(s: &mut String, r: &ReproduceResults) {
    let Some(f) = &r.fault_training else { return };
    let base = without(r);
    let clean = r.accuracy_of(base).map_or(f64::NAN, |a| a.summary.mean);
    let steps = f.training.first().map_or(0, |t| t.steps);
    let _ = writeln!(
        s,
        "\n### Fault-aware training (a departure from the paper)\n\nThe {} trained again with faults drawn for every \
         training sample (`ncasense train --faults {}`: per sample and cell, an agent dead or a coil's reading \
         faulty with those probabilities, redrawn every time the pool hands a state out) for {steps} steps against \
         {} (the README's study chose both), everything else as above (the same seeds, restarts and validation), \
         scored on the same test samples and fault protocols. Without faults its error is {} mm against {} mm for \
         the one trained without (a change of {} %).\n",
        base.label(),
        f.rates,
        r.settings.nca_train_steps,
        f2(f.accuracy.summary.mean),
        f2(clean),
        f2(100.0 * (f.accuracy.summary.mean / clean - 1.0)),
    );
    let _ = writeln!(s, "| fault | k | trained without faults | fault-aware |\n|---|---|---|---|");
    for kind in ["zeroed", "stuck", "drift", "dead_agent"] {
        let old = r.faults.iter().find(|c| c.model == base && c.curve.kind == kind).map(|c| &c.curve);
        for k in TABLE_KS {
            let _ = writeln!(s, "| {kind} | {k} | {} | {} |", at(old, k), at(f.curve(kind), k));
        }
    }
}

/// Draw both NCAs' curves of every fault kind into `dir`; returns the figure's caption, if
/// the results have a fault-aware NCA.
pub(super) fn write_figure(r: &ReproduceResults, dir: &Path, size: (u32, u32)) -> Result<Option<String>, ReportError> {
    let Some(f) = &r.fault_training else { return Ok(None) };
    let base = without(r);
    let mut all = Vec::new();
    for c in &f.curves {
        if let Some(old) = r.faults.iter().find(|m| m.model == base && m.curve.kind == c.kind) {
            all.push(curve_series(format!("{}, trained without faults", c.kind), &old.curve, 1.0));
        }
        all.push(curve_series(format!("{}, fault-aware", c.kind), c, 1.0));
    }
    let p = CurvePlot {
        title: format!("{}: trained without faults and fault-aware ({})", base.label(), f.rates),
        x_label: "faulty coils / dead agents k".into(),
        y_label: "error (mm), mean ± sd".into(),
        series: all,
        reference: vec![],
        x_names: None,
        y_max: None,
    };
    save(&p, &dir.join(FIGURE), size)?;
    Ok(Some(format!("{}: every fault kind, trained without faults and fault-aware (departure)", base.label())))
}

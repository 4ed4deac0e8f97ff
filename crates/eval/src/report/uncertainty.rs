//! The report's "Uncertainty" section (issue 17, a departure from the paper): how each NCA's
//! stated 90 % radius was calibrated (on the validation placements held out of the training
//! split when the run has them, else on the training samples; the three radius forms compared),
//! the calibration curve on the test split (nominal against observed coverage) as a table and a
//! figure, and the coverage with zeroed readings. Nothing is written for results without it.

use std::fmt::Write as _;
use std::path::Path;

use super::figures::{save, CurvePlot, CurveSeries};
use super::ReportError;
use crate::experiments::results::ReproduceResults;
use crate::experiments::uncertainty::{CalibrationSource, ReportedUncertainty};

const FIG: (u32, u32) = (760, 460);
/// The figure's file stem.
const STEM: &str = "uncertainty_calibration";

fn label(u: &ReportedUncertainty) -> String {
    format!("NCA ({})", u.data.name())
}

/// Draw the calibration curve of every NCA; returns (caption, stem) when drawn.
pub(super) fn write_figures(r: &ReproduceResults, dir: &Path) -> Result<Vec<(String, String)>, ReportError> {
    if r.uncertainty.is_empty() {
        return Ok(Vec::new());
    }
    let mut series: Vec<CurveSeries> = r
        .uncertainty
        .iter()
        .map(|u| CurveSeries {
            name: label(u),
            points: u.test.curve.iter().map(|p| (100.0 * p.nominal, 100.0 * p.observed, f64::NAN)).collect(),
        })
        .collect();
    series.push(CurveSeries {
        name: "ideal (observed = nominal)".into(),
        points: vec![(0.0, 0.0, f64::NAN), (100.0, 100.0, f64::NAN)],
    });
    let p = CurvePlot {
        title: "Calibration of the stated radius (test split)".into(),
        x_label: "nominal coverage (%)".into(),
        y_label: "observed coverage (%)".into(),
        series,
        reference: vec![],
        x_names: None,
        y_max: Some(100.0),
    };
    save(&p, &dir.join(STEM), FIG)?;
    Ok(vec![("Uncertainty: nominal against observed coverage of the stated radius".into(), STEM.into())])
}

/// The section's text; `figures` are the (caption, stem) pairs written.
pub(super) fn write_section(s: &mut String, r: &ReproduceResults, figures: &[(String, String)]) {
    if r.uncertainty.is_empty() {
        return;
    }
    let _ = writeln!(
        s,
        "## Uncertainty (a departure from the paper)\n\nEach board estimate comes with a radius that should hold the \
         true centre for 90 % of estimates, made from the agents themselves: the spread of the counted agents' \
         estimates around the board estimate (RMS distance), turned into a radius `floor + scale x spread` calibrated \
         on placements the model never trained on (the step range's mean step count at the model's fire rate). \
         Three forms were fitted at 90 % coverage of the calibration samples; the one with the smallest mean radius is \
         kept. Other coverages scale the 90 % radius by the Rayleigh quantile ratio `sqrt(ln(1 - p) / ln 0.1)`. A model \
         file stores its calibration as `ncasense_uncertainty`; `ncasense train` calibrates every NCA it trains on a \
         quarter of its training placements, held out of its training, and so does this section: the accuracy \
         table's NCA was kept for its error on the validation placements, which makes them too kind a calibration set, \
         so each NCA here is trained for the section (the paper's protocol, one run) on the training split less a \
         quarter of its placements and calibrated on that quarter.\n"
    );
    for u in &r.uncertainty {
        let _ = match u.source {
            CalibrationSource::HeldOutPlacements { held_out, of } => writeln!(
                s,
                "- {}: calibrated on {} samples of {held_out} of the training split's {of} placements, held out of its \
                 training; mean error {:.2} mm on the test samples below.",
                label(u),
                u.calibration_samples,
                u.test.mean_error
            ),
            CalibrationSource::TrainingSamples => writeln!(
                s,
                "- {}: the accuracy table's NCA, calibrated on {} of its own training samples (the training split has \
                 too few placements to hold some out: a radius fitted on samples the model trained on tends to be too \
                 small for new placements).",
                label(u),
                u.calibration_samples
            ),
        };
    }
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "| model | form | floor (mm) | scale | calibration coverage | mean radius on the calibration samples (mm) |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    for u in &r.uncertainty {
        for (i, f) in u.methods.iter().enumerate() {
            let (m, mean_radius) = (&f.calibration, f.mean_radius);
            let kept = if i == 0 { " (kept)" } else { "" };
            let _ = writeln!(
                s,
                "| {} | {}{kept} | {:.2} | {:.3} | {:.1} % | {} |",
                label(u),
                m.method.name(),
                m.floor,
                m.scale,
                100.0 * m.training_coverage,
                if mean_radius.is_finite() { format!("{mean_radius:.2}") } else { "–".into() }
            );
        }
    }
    let _ = writeln!(s, "\nOn the test split (the accuracy table's samples):\n");
    let mut head = String::from("| model | samples | mean spread (mm) | mean radius90 (mm) |");
    let mut rule = String::from("|---|---|---|---|");
    let levels: Vec<f64> = r.uncertainty[0].test.curve.iter().map(|p| p.nominal).collect();
    for l in &levels {
        let _ = write!(head, " {:.0} % |", 100.0 * l);
        rule.push_str("---|");
    }
    let _ = writeln!(s, "{head}\n{rule}");
    for u in &r.uncertainty {
        let t = &u.test;
        let mut row = format!(
            "| {} | {} | {:.2} | {:.2} |",
            label(u),
            t.samples,
            t.mean_spread,
            t.mean_radius90.unwrap_or(f64::NAN)
        );
        for p in &t.curve {
            let _ = write!(row, " {:.1} % |", 100.0 * p.observed);
        }
        let _ = writeln!(s, "{row}");
    }
    let _ = writeln!(s, "\n(columns from 10 %: observed coverage of the radius stated for that nominal coverage)\n");
    if r.uncertainty.iter().any(|u| !u.test.zeroed.is_empty()) {
        let _ =
            writeln!(s, "With k readings of each test sample set to 0 (the radius as calibrated on clean readings):\n");
        let _ = writeln!(
            s,
            "| model | k | coverage of the 90 % radius | mean radius90 (mm) | mean error (mm) |\n|---|---|---|---|---|"
        );
        for u in &r.uncertainty {
            for z in &u.test.zeroed {
                let _ = writeln!(
                    s,
                    "| {} | {} | {:.1} % | {:.2} | {:.2} |",
                    label(u),
                    z.zeroed,
                    100.0 * z.coverage90,
                    z.mean_radius90,
                    z.mean_error
                );
            }
        }
    }
    if let Some((cap, st)) = figures.iter().find(|f| f.1 == STEM) {
        let _ = writeln!(s, "\n![{cap}]({st}.png)\n\n*{cap}* ([SVG]({st}.svg))\n");
    }
}

//! Figures, the GIF of one sample and the report file of a reproduction run.
//!
//! Figures are drawn with `plotters` and written as PNG and SVG ([`figures`]); text in PNGs is
//! rendered with DejaVu Sans, committed in `assets/fonts/` with its licence, so no system font
//! library is needed. [`animation`] draws one sample's run as a GIF, one frame per NCA step.
//! [`crate::experiments::results`] holds every number of a reproduction run beside the paper's
//! (this module reads it; `experiments` never imports `report`), [`figure_set`] draws
//! all of its figures, and [`markdown`] writes the report directory (`report.md`,
//! `results.json`, figures, GIF).

use std::sync::Once;

use thiserror::Error;

pub mod animation;
mod fault_training;
mod fcn;
pub mod figure_set;
pub mod figures;
pub mod markdown;
pub mod objects;
mod uncertainty;

pub use crate::experiments::results::{ModelId, ReproduceResults, ReproduceSettings};
pub use animation::SampleAnimation;
pub use figure_set::write_figures;
pub use figures::{save, BoxPlot, CurvePlot, CurveSeries, DrawError, FigureFiles, Histogram, Plot};
pub use markdown::{render_markdown, write_report};

/// Why a whole run could not be written.
#[derive(Debug, Error)]
pub enum RunWriteError {
    /// The report.
    #[error(transparent)]
    Report(#[from] ReportError),
    /// The models.
    #[error(transparent)]
    Models(#[from] crate::experiments::reproduce::ReproduceError),
    /// The test data.
    #[error("{path}: {source}")]
    TestData {
        /// The folder.
        path: String,
        /// What the data set writer said.
        source: ncasense_data::DatasetError,
    },
}

/// Write a whole run into `dir`: the report ([`write_report`]), every model in `models/`, and,
/// on a user's data, the test data the saved models were scored on in `test_data/` (so that
/// `ncasense eval --model models/<file> --data test_data` prints the report's figures).
pub fn write_run(
    run: &crate::experiments::reproduce::Reproduction,
    dir: &std::path::Path,
) -> Result<(), RunWriteError> {
    write_report(&run.results, dir, Some(&run.animation))?;
    run.save_models(dir)?;
    if let Some(test) = &run.test_data {
        let path = dir.join("test_data");
        test.save_new(&path, &[], true)
            .map_err(|source| RunWriteError::TestData { path: path.display().to_string(), source })?;
    }
    Ok(())
}

/// DejaVu Sans (Bitstream Vera licence; see `assets/fonts/DejaVuSans-LICENSE.txt`).
pub static FONT_DEJAVU_SANS: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// Register the committed font as plotters' `sans-serif` (once per process).
pub fn ensure_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The font is a constant committed file; a failure here is a build defect that the
        // font test catches, and the figures then simply have no text in the PNGs.
        let _ = plotters::style::register_font("sans-serif", plotters::style::FontStyle::Normal, FONT_DEJAVU_SANS);
    });
}

/// Why a figure or report file could not be written.
#[derive(Debug, Error)]
pub enum ReportError {
    /// A file could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// Drawing failed.
    #[error("{path}: drawing failed: {message}")]
    Draw {
        /// The file.
        path: String,
        /// What plotters said.
        message: String,
    },
    /// Encoding an image failed.
    #[error("{path}: encoding failed: {message}")]
    Encode {
        /// The file.
        path: String,
        /// What the encoder said.
        message: String,
    },
}

#[cfg(test)]
mod tests {
    use crate::experiments::reproduce::{reproduce, Silent};
    use crate::experiments::results::ReproduceSettings;

    /// The whole reproduction pipeline on the tiny configuration, then its report (here, so
    /// that `experiments` never imports `report`): every stage runs, the
    /// split does not leak, every number the report needs is there.
    #[test]
    fn tiny_pipeline_runs_end_to_end() {
        let settings = ReproduceSettings::tiny(3);
        let run = reproduce(&settings, &mut Silent).unwrap();
        let r = &run.results;
        assert_eq!((run.ncas.len(), run.cnns.len()), (2, 2));
        assert_eq!(r.data.shared_placements, 0, "no placement in both splits");
        assert!(r.data.train_samples > 0 && r.data.test_samples > 0);
        assert!(r.data.validation_samples > 0, "restarts hold out validation placements");
        assert_eq!(r.training.len(), 2 * 5, "two runs of each of the four models and of the scalability model");
        assert_eq!(r.training.iter().filter(|t| t.selected).count(), 5, "one run kept per model");
        assert_eq!(r.accuracy.len(), 4);
        assert!(r.accuracy.iter().all(|a| a.accuracy.errors.len() == settings.accuracy_samples));
        assert!(r.accuracy.iter().all(|a| a.accuracy.summary.mean.is_finite()));
        // 4 fault kinds for each NCA, zeroed readings for each CNN, every k from 0 to 16.
        assert_eq!(r.faults.len(), 4 + 4 + 1 + 1);
        assert!(r.faults.iter().all(|c| c.curve.points.len() == 17));
        assert_eq!(r.noise.len(), 8);
        assert_eq!(r.scalability.len(), settings.scale_sizes.len());
        assert_eq!(r.scalability[2].mode, crate::experiments::ScaleMode::Window);
        assert_eq!(r.convergence.len(), 2);
        let ft = r.fault_training.as_ref().expect("the fault-aware NCA");
        assert_eq!((ft.curves.len(), ft.training.len()), (4, 2), "every fault kind; the other NCAs' runs");
        assert!(ft.curves.iter().all(|c| c.points.len() == 17));
        let fault_steps = settings.nca_train_steps * crate::experiments::fault_training::REPORT_FAULT_STEPS_FACTOR;
        assert!(ft.training.iter().all(|t| t.steps == fault_steps), "the fault-aware NCA trains longer");
        assert_eq!(ft.rates, crate::experiments::fault_training::REPORT_FAULT_RATES);
        assert_eq!(r.uncertainty.len(), 2, "both NCAs calibrated");
        let calibrated = |u: &crate::experiments::uncertainty::ReportedUncertainty| {
            u.test.curve.len() == 12 && u.methods[0].calibration.training_coverage >= 0.9
        };
        assert!(r.uncertainty.iter().all(calibrated));
        let held_out = |u: &crate::experiments::uncertainty::ReportedUncertainty| match u.source {
            crate::experiments::uncertainty::CalibrationSource::HeldOutPlacements { held_out, of } => {
                held_out > 0 && held_out < of && u.calibration_samples > 0 && u.test.mean_error.is_finite()
            }
            crate::experiments::uncertainty::CalibrationSource::TrainingSamples => false,
        };
        assert!(r.uncertainty.iter().all(held_out), "each radius calibrated on placements its NCA never trained on");
        assert_eq!(r.convergence[0].points.len(), settings.max_steps + 1);
        let sig = r.significance.expect("both reading kinds on the twin");
        assert!(sig.mann_whitney.p_value >= 0.0 && sig.mann_whitney.p_value <= 1.0);
        let names: Vec<&str> = r.timings.iter().map(|t| t.stage.as_str()).collect();
        assert!(names.contains(&"accuracy") && names.contains(&"scalability"));
        let dir = std::env::temp_dir().join(format!("ncasense-reproduce-{}", std::process::id()));
        super::write_report(r, &dir, Some(&run.animation)).unwrap();
        let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
        for needle in ["## Targets", "7.19", "12.7", "accuracy_histogram.png", "sample_run.gif", "Mann–Whitney"] {
            assert!(md.contains(needle), "report.md lacks {needle}");
        }
        assert!(md.contains("## Uncertainty") && md.contains("uncertainty_calibration.png"), "the uncertainty section");
        assert!(md.contains("placements, held out of its training; mean error"), "what each radius was calibrated on");
        assert!(md.contains("## Moving objects") && md.contains("## Several objects"), "issue 18's sections");
        let moving = r.moving_objects.as_ref().expect("the moving-objects section on the twin");
        let names: Vec<&str> = moving.runs.iter().map(|m| m.running.as_str()).collect();
        assert_eq!(names, ["carried", "reset", "motion-trained"], "the three ways of running");
        assert!(moving.runs.iter().all(|m| m.points.len() == moving.speeds_mm_s.len()), "every speed of every run");
        let t = moving.motion_training.as_ref().expect("how the model trained for motion was trained");
        assert_eq!((t.steps_per_frame, t.path.as_str()), (2, "walk"));
        assert!(md.contains("| NCA trained for motion, carried | 2 |"), "its row in the report's table");
        assert!(md.contains("model trained for motion"), "the report says how it was trained");
        for f in ["results.json", "models_boxplot.svg", "faults_zeroed.png", "scalability.png", "convergence.png"] {
            assert!(dir.join(f).exists(), "{f} written");
        }
        assert!(dir.join("moving_object.gif").exists() && dir.join("several_objects.png").exists());
        assert!(md.contains("Fault-aware training") && dir.join("faults_training.png").exists(), "fault-aware NCA");
        let said = format!("for {fault_steps} steps against {}", settings.nca_train_steps);
        assert!(md.contains(&said), "report.md lacks {said:?}");
        // results.json is plain JSON (a value that is not a number, e.g. the sd of one value, is null).
        let back: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap()).unwrap();
        assert_eq!(back["accuracy"].as_array().unwrap().len(), 4);
        assert!(back["accuracy"][0]["accuracy"]["summary"]["mean"].is_f64());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn the_committed_font_parses() {
        assert!(plotters::style::register_font(
            "ncasense-test",
            plotters::style::FontStyle::Normal,
            super::FONT_DEJAVU_SANS
        )
        .is_ok());
    }
}

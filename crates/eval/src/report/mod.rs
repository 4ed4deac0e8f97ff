//! Figures, the GIF of one sample and the report file of a reproduction run.
//!
//! Figures are drawn with `plotters` and written as PNG and SVG ([`figures`]); text in PNGs is
//! rendered with DejaVu Sans, committed in `assets/fonts/` with its licence, so no system font
//! library is needed. [`animation`] draws one sample's run as a GIF, one frame per NCA step.
//! [`results`] holds every number of a reproduction run beside the paper's, [`figure_set`] draws
//! all of its figures, and [`markdown`] writes the report directory (`report.md`,
//! `results.json`, figures, GIF).

use std::sync::Once;

use thiserror::Error;

pub mod animation;
pub mod figure_set;
pub mod figures;
pub mod markdown;
pub mod results;

pub use animation::SampleAnimation;
pub use figure_set::write_figures;
pub use figures::{save, BoxPlot, CurvePlot, CurveSeries, FigureFiles, Histogram, Plot};
pub use markdown::{render_markdown, write_report};
pub use results::{ModelId, ReproduceResults, ReproduceSettings};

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

//! # ncasense-eval: the paper's evaluation and its report
//!
//! Everything that scores a trained model the way the paper does, and draws the result:
//!
//! - [`experiments`]: the protocols (accuracy with its significance tests, faults, noise,
//!   convergence, scalability), the predictors they score (NCA, CNN, a constant guess), the
//!   statistics, and `reproduce`, which runs them all;
//! - [`report`]: the figures (PNG and SVG), the sample GIF and the Markdown report;
//! - [`protocol_study`]: the paper's training protocol against the improved one and each of
//!   its departures, over seeds and two data sets.
//!
//! It sits at the top of the library's data flow: it reads data sets (`ncasense-data`), trains
//! with `ncasense-train` and `ncasense-baseline`, and runs models with `ncasense-engine`.
#![forbid(unsafe_code)]
#![deny(missing_docs)]

pub mod experiments;
pub mod protocol_study;
pub mod report;

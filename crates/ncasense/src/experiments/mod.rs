//! The paper's experimental protocols (SPEC §5) and their statistics.
//!
//! Every protocol works on any model through a small `Predictor` trait, so the NCA and
//! the centralized CNN are measured by the same code: accuracy on test samples, fault and noise
//! tolerance, scalability across board sizes, and convergence over the NCA's steps.

pub mod stats;

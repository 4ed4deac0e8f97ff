//! The loss curve of a training run, saved as CSV and JSON.

use std::io::Write;
use std::path::Path;

use serde::{Deserialize, Serialize};

/// One training step's loss.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    /// 1-based step.
    pub step: usize,
    /// Batch loss.
    pub loss: f32,
    /// NCA steps of the run.
    pub nca_steps: usize,
    /// Seconds since training started.
    pub elapsed_s: f64,
}

/// The loss of every step of a run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LossCurve {
    /// In step order.
    pub points: Vec<CurvePoint>,
}

impl LossCurve {
    /// CSV text: header `step,loss,nca_steps,elapsed_s`, one row per step.
    pub fn to_csv(&self) -> String {
        let mut s = String::from("step,loss,nca_steps,elapsed_s\n");
        for p in &self.points {
            s.push_str(&format!("{},{},{},{:.6}\n", p.step, p.loss, p.nca_steps, p.elapsed_s));
        }
        s
    }

    /// Write the CSV to `path`.
    pub fn write_csv(&self, path: &Path) -> std::io::Result<()> {
        std::fs::File::create(path)?.write_all(self.to_csv().as_bytes())
    }

    /// Write the curve as JSON (`{"points": [{"step", "loss", "nca_steps", "elapsed_s"}, ...]}`).
    pub fn write_json(&self, path: &Path) -> std::io::Result<()> {
        let text = serde_json::to_string(self).map_err(std::io::Error::other)?;
        std::fs::File::create(path)?.write_all(text.as_bytes())
    }

    /// Mean loss of the last `n` steps (NaN when empty).
    pub fn tail_mean(&self, n: usize) -> f32 {
        let tail = &self.points[self.points.len().saturating_sub(n)..];
        tail.iter().map(|p| p.loss as f64).sum::<f64>() as f32 / tail.len() as f32
    }
}

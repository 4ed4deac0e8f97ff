//! Departures from the paper's optimiser that the improved protocol may use: a learning-rate
//! schedule ([`LrSchedule`]) and an exponential moving average of the weights ([`Ema`]).
//!
//! The paper trains with a constant learning rate and keeps the last weights; both stay the
//! default ([`LrSchedule::Constant`], no averaging), so a [`TrainConfig`](crate::TrainConfig)
//! that does not ask for them trains exactly as before.

use serde::{Deserialize, Serialize};

/// How the learning rate changes over a run (a factor on Adam's learning rate).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum LrSchedule {
    /// Always 1 (the paper).
    #[default]
    Constant,
    /// Linear warm-up from `1 / warmup_steps` to 1 over the first `warmup_steps` steps, then a
    /// half cosine from 1 down to `final_fraction` at the last step.
    WarmupCosine {
        /// Steps of the warm-up (0: none).
        warmup_steps: usize,
        /// The factor at the last step, in `0..=1`.
        final_fraction: f32,
    },
}

impl LrSchedule {
    /// The factor for step `step` (0-based) of a run of `total` steps.
    pub fn factor(&self, step: usize, total: usize) -> f32 {
        match *self {
            LrSchedule::Constant => 1.0,
            LrSchedule::WarmupCosine { warmup_steps, final_fraction } => {
                if step < warmup_steps {
                    return (step + 1) as f32 / warmup_steps as f32;
                }
                let span = total.saturating_sub(warmup_steps).saturating_sub(1).max(1);
                let t = ((step - warmup_steps) as f64 / span as f64).min(1.0);
                let cos = 0.5 * (1.0 + (std::f64::consts::PI * t).cos());
                (final_fraction as f64 + (1.0 - final_fraction as f64) * cos) as f32
            }
        }
    }

    /// Whether the schedule is usable (`final_fraction` inside `0..=1`, not NaN); the trainer
    /// refuses one that is not with a setting error naming the field and the accepted range.
    pub fn is_valid(&self) -> bool {
        match *self {
            LrSchedule::Constant => true,
            LrSchedule::WarmupCosine { final_fraction, .. } => (0.0..=1.0).contains(&final_fraction),
        }
    }
}

/// An exponential moving average of a model's tensors: after each update
/// `avg = d * avg + (1 - d) * weights` with `d = min(decay, (1 + t) / (10 + t))` at update `t`
/// (the warm-up keeps the first weights from dominating; it stays below 0.999 for the first
/// 8,990 updates, so within the paper's 5000 steps a cap of 0.999 or more never acts).
#[derive(Clone, Debug, PartialEq)]
pub struct Ema {
    decay: f32,
    updates: u64,
    tensors: Vec<Vec<f32>>,
}

impl Ema {
    /// An average that starts at `tensors`.
    pub fn new(decay: f32, tensors: &[&[f32]]) -> Self {
        Ema { decay, updates: 0, tensors: tensors.iter().map(|t| t.to_vec()).collect() }
    }

    /// Fold in the current weights (same tensors, same lengths as at [`Ema::new`]).
    pub fn update(&mut self, tensors: &[&[f32]]) {
        let t = self.updates as f64;
        let d = (self.decay as f64).min((1.0 + t) / (10.0 + t)) as f32;
        for (avg, now) in self.tensors.iter_mut().zip(tensors) {
            for (a, &w) in avg.iter_mut().zip(now.iter()) {
                *a = d * *a + (1.0 - d) * w;
            }
        }
        self.updates += 1;
    }

    /// The averaged tensors, in the order given.
    pub fn tensors(&self) -> &[Vec<f32>] {
        &self.tensors
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn warmup_cosine_rises_then_falls_to_the_final_fraction() {
        let s = LrSchedule::WarmupCosine { warmup_steps: 10, final_fraction: 0.1 };
        assert!((s.factor(0, 110) - 0.1).abs() < 1e-6);
        assert!((s.factor(9, 110) - 1.0).abs() < 1e-6);
        assert!((s.factor(10, 110) - 1.0).abs() < 1e-6);
        assert!((s.factor(109, 110) - 0.1).abs() < 1e-6);
        let mid = s.factor(60, 110);
        assert!((mid - 0.55).abs() < 0.02, "{mid}");
        assert_eq!(LrSchedule::Constant.factor(5, 10), 1.0);
        assert!(!LrSchedule::WarmupCosine { warmup_steps: 0, final_fraction: 1.5 }.is_valid());
        assert!(!LrSchedule::WarmupCosine { warmup_steps: 0, final_fraction: f32::NAN }.is_valid());
        assert!(s.is_valid());
    }

    #[test]
    fn ema_tracks_the_weights_with_its_decay() {
        let mut e = Ema::new(0.5, &[&[0.0, 0.0]]);
        // The first update's decay is min(0.5, 1/10) = 0.1.
        e.update(&[&[1.0, 2.0]]);
        assert!((e.tensors()[0][0] - 0.9).abs() < 1e-6 && (e.tensors()[0][1] - 1.8).abs() < 1e-6);
        for _ in 0..50 {
            e.update(&[&[1.0, 2.0]]);
        }
        assert!((e.tensors()[0][0] - 1.0).abs() < 1e-6);
    }
}

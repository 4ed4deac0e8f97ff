//! Adam (Kingma & Ba) exactly as PyTorch's `torch.optim.Adam` computes it without weight decay,
//! and the per-tensor gradient normalisation of the reference trainer.

use serde::{Deserialize, Serialize};

/// Adam's settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AdamConfig {
    /// Learning rate (1e-3).
    pub learning_rate: f32,
    /// First-moment decay (0.9).
    pub beta1: f32,
    /// Second-moment decay (0.999).
    pub beta2: f32,
    /// Denominator guard (1e-8).
    pub eps: f32,
}

impl Default for AdamConfig {
    fn default() -> Self {
        AdamConfig { learning_rate: 1e-3, beta1: 0.9, beta2: 0.999, eps: 1e-8 }
    }
}

/// Adam's state for a list of tensors.
#[derive(Clone, Debug)]
pub struct Adam {
    config: AdamConfig,
    step: u32,
    m: Vec<Vec<f32>>,
    v: Vec<Vec<f32>>,
}

impl Adam {
    /// Fresh moments for tensors of these lengths.
    pub fn new(config: AdamConfig, lengths: &[usize]) -> Self {
        Adam {
            config,
            step: 0,
            m: lengths.iter().map(|&n| vec![0.0; n]).collect(),
            v: lengths.iter().map(|&n| vec![0.0; n]).collect(),
        }
    }

    /// Steps taken.
    pub fn steps(&self) -> u32 {
        self.step
    }

    /// One update: `params[i] -= lr / (1 - b1^t) * m / (sqrt(v) / sqrt(1 - b2^t) + eps)`.
    ///
    /// # Panics
    /// If the tensors' count or lengths differ from those given to [`Adam::new`].
    pub fn update(&mut self, params: &mut [&mut [f32]], grads: &[&[f32]]) {
        self.update_scaled(params, grads, 1.0);
    }

    /// One update with the learning rate multiplied by `factor` (a schedule's value for this
    /// step); `factor` 1 is [`Adam::update`] exactly.
    ///
    /// # Panics
    /// If the tensors' count or lengths differ from those given to [`Adam::new`].
    pub fn update_scaled(&mut self, params: &mut [&mut [f32]], grads: &[&[f32]], factor: f32) {
        assert_eq!(params.len(), self.m.len());
        self.step += 1;
        let AdamConfig { learning_rate, beta1, beta2, eps } = self.config;
        let learning_rate = learning_rate * factor;
        let bc1 = 1.0 - (beta1 as f64).powi(self.step as i32);
        let bc2 = 1.0 - (beta2 as f64).powi(self.step as i32);
        let step_size = (learning_rate as f64 / bc1) as f32;
        let bc2_sqrt = bc2.sqrt() as f32;
        for (t, (p, g)) in params.iter_mut().zip(grads).enumerate() {
            let (m, v) = (&mut self.m[t], &mut self.v[t]);
            assert_eq!(p.len(), m.len());
            assert_eq!(g.len(), m.len());
            for i in 0..p.len() {
                m[i] = beta1 * m[i] + (1.0 - beta1) * g[i];
                v[i] = beta2 * v[i] + (1.0 - beta2) * g[i] * g[i];
                let denom = v[i].sqrt() / bc2_sqrt + eps;
                p[i] -= step_size * m[i] / denom;
            }
        }
    }
}

/// Divide a gradient tensor by its L2 norm plus `1e-8` (the reference's per-tensor
/// normalisation).
pub fn normalize_gradient(g: &mut [f32]) {
    let norm = g.iter().map(|&x| (x as f64) * (x as f64)).sum::<f64>().sqrt() as f32;
    let scale = 1.0 / (norm + 1e-8);
    for x in g.iter_mut() {
        *x *= scale;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_adam_step_moves_by_the_learning_rate() {
        // At t = 1, m̂ = g and v̂ = g², so the step is lr * g / (|g| + eps) ≈ lr * sign(g).
        let mut p = vec![1.0f32, -2.0];
        let mut adam = Adam::new(AdamConfig::default(), &[2]);
        adam.update(&mut [&mut p], &[&[0.5, -3.0]]);
        assert!((p[0] - (1.0 - 1e-3)).abs() < 1e-6, "{p:?}");
        assert!((p[1] - (-2.0 + 1e-3)).abs() < 1e-6, "{p:?}");
        assert_eq!(adam.steps(), 1);
    }

    #[test]
    fn normalised_gradient_has_unit_norm() {
        let mut g = vec![3.0f32, 4.0];
        normalize_gradient(&mut g);
        assert!((g[0] - 0.6).abs() < 1e-6 && (g[1] - 0.8).abs() < 1e-6);
        let mut z = vec![0.0f32; 3];
        normalize_gradient(&mut z);
        assert_eq!(z, vec![0.0; 3]);
    }
}

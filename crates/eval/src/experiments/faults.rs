//! Perturbations of one reading map: coil faults and sensor noise.
//!
//! The paper's fault is a reading replaced by zero; users also meet coils that stick at a
//! value, coils whose baseline drifts, and agents that die (they neither update nor pass on a
//! state). Noise is the paper's multiplicative Gaussian `r + N(0,1) r level` or an additive
//! Gaussian `r + N(0,1) sigma` in the readings' own units.

use rand::seq::index;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// What goes wrong at a faulty coil.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum FaultKind {
    /// The paper's fault: the reading is replaced by 0.
    Zeroed,
    /// The coil reports a constant `value` whatever the load.
    Stuck {
        /// The reported value (readings' units).
        value: f32,
    },
    /// The coil's baseline has drifted: its reading is shifted by `offset`.
    Drift {
        /// The shift (readings' units).
        offset: f32,
    },
    /// The agent is dead: it neither updates nor passes on a state (neighbours see zeros).
    DeadAgent,
}

impl FaultKind {
    /// Short name for tables and file names.
    pub fn name(&self) -> &'static str {
        match self {
            FaultKind::Zeroed => "zeroed",
            FaultKind::Stuck { .. } => "stuck",
            FaultKind::Drift { .. } => "drift",
            FaultKind::DeadAgent => "dead_agent",
        }
    }
}

/// `k` distinct coil indices out of `cells`, uniformly at random (all of them when
/// `k >= cells`), in increasing order.
pub fn choose_coils<R: Rng + ?Sized>(cells: usize, k: usize, rng: &mut R) -> Vec<usize> {
    let mut v = index::sample(rng, cells, k.min(cells)).into_vec();
    v.sort_unstable();
    v
}

/// Apply `kind` at `coils` of one map: `reading` and `alive` are `rows*cols` long.
pub fn apply_fault(kind: FaultKind, coils: &[usize], reading: &mut [f32], alive: &mut [bool]) {
    for &i in coils {
        match kind {
            FaultKind::Zeroed => reading[i] = 0.0,
            FaultKind::Stuck { value } => reading[i] = value,
            FaultKind::Drift { offset } => reading[i] += offset,
            FaultKind::DeadAgent => alive[i] = false,
        }
    }
}

/// How noise enters a reading.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoiseKind {
    /// The paper's: `r + N(0,1) * r * level` (level 0.1 = 10 %).
    Multiplicative,
    /// `r + N(0,1) * level`, level in the readings' units.
    Additive,
}

/// Add noise of `kind` and `level` to every value of `reading`, a fresh draw per value.
pub fn apply_noise<R: Rng + ?Sized>(kind: NoiseKind, level: f32, reading: &mut [f32], rng: &mut R) {
    if level == 0.0 {
        return;
    }
    for r in reading.iter_mut() {
        let z: f32 = StandardNormal.sample(rng);
        *r += match kind {
            NoiseKind::Multiplicative => z * *r * level,
            NoiseKind::Additive => z * level,
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn fault_masks_choose_exactly_k_distinct_coils() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut seen = [0usize; 16];
        for k in 0..=16 {
            for _ in 0..50 {
                let c = choose_coils(16, k, &mut rng);
                assert_eq!(c.len(), k);
                assert!(c.windows(2).all(|w| w[0] < w[1]), "distinct and sorted");
                assert!(c.iter().all(|&i| i < 16));
                for &i in &c {
                    seen[i] += 1;
                }
                let mut reading = [1.0f32; 16];
                let mut alive = [true; 16];
                apply_fault(FaultKind::Zeroed, &c, &mut reading, &mut alive);
                assert_eq!(reading.iter().filter(|&&r| r == 0.0).count(), k);
                apply_fault(FaultKind::DeadAgent, &c, &mut reading, &mut alive);
                assert_eq!(alive.iter().filter(|&&a| !a).count(), k);
            }
        }
        // Every coil gets picked: the choice is not biased to one end.
        assert!(seen.iter().all(|&s| s > 250), "{seen:?}");
        assert_eq!(choose_coils(16, 40, &mut rng).len(), 16);
    }

    #[test]
    fn a_new_choice_per_trial() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let a = choose_coils(16, 3, &mut rng);
        let differs = (0..20).any(|_| choose_coils(16, 3, &mut rng) != a);
        assert!(differs);
    }

    #[test]
    fn stuck_and_drift() {
        let mut r = [2.0f32, 3.0, 4.0];
        let mut alive = [true; 3];
        apply_fault(FaultKind::Stuck { value: 9.0 }, &[1], &mut r, &mut alive);
        apply_fault(FaultKind::Drift { offset: -1.5 }, &[2], &mut r, &mut alive);
        assert_eq!(r, [2.0, 9.0, 2.5]);
    }

    #[test]
    fn noise_scales_as_specified() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let n = 20000;
        let mut r = vec![10.0f32; n];
        apply_noise(NoiseKind::Multiplicative, 0.3, &mut r, &mut rng);
        let m: f64 = r.iter().map(|&v| v as f64).sum::<f64>() / n as f64;
        let sd = (r.iter().map(|&v| (v as f64 - m).powi(2)).sum::<f64>() / n as f64).sqrt();
        assert!((m - 10.0).abs() < 0.1 && (sd - 3.0).abs() < 0.1, "{m} {sd}");
        // Zero readings stay zero under multiplicative noise, not under additive noise.
        let mut z = vec![0.0f32; 100];
        apply_noise(NoiseKind::Multiplicative, 1.0, &mut z, &mut rng);
        assert!(z.iter().all(|&v| v == 0.0));
        apply_noise(NoiseKind::Additive, 2.0, &mut z, &mut rng);
        assert!(z.iter().any(|&v| v != 0.0));
    }
}

//! Fault-aware training in the report (a departure from the paper): the calibrated NCA trained
//! again with [`REPORT_FAULT_RATES`] (`ncasense train --faults`, [`ncasense_train::faults`])
//! for [`REPORT_FAULT_STEPS_FACTOR`] times the steps, everything else as the paper's, and
//! scored on the same test samples and fault protocols as the NCA trained without faults, so
//! the report's fault section shows both curves.

use serde::{Deserialize, Serialize};

use super::protocols::{Accuracy, Curve};
use super::results::TrainingSummary;
use ncasense_train::FaultRates;

/// The fault rates the report trains with (`--faults dead=0.3,zeroed=0.2,drop=0.05`): the
/// setting the README's fault-aware training study chose (`cargo run --release -p
/// ncasense-swarm --example fault_training`), the one measured that met the three
/// targets on the twin on every seed (1–3) at twice the steps ([`REPORT_FAULT_STEPS_FACTOR`])
/// with the improved protocol: 4 killed 1.57x / 1.40x / 1.48x, 3 zeroed 9.45–9.73 mm, clean
/// error 1.0–3.3 % worse. Without the dropped messages (`dead=0.3,zeroed=0.2`, the choice
/// before) seed 3's 4-killed median was 1.65x; dead 0.35 and 0.4 missed on one seed each, and
/// 0.4 cost more than 5 % of clean error on seed 2.
pub const REPORT_FAULT_RATES: FaultRates = FaultRates { dead: 0.3, zeroed: 0.2, stuck: 0.0, drift: 0.0, drop: 0.05 };

/// How many times the steps of the NCA trained without faults the fault-aware NCA trains for
/// (2: 10,000 steps at the paper's 5000). At 5000 steps `dead=0.3,zeroed=0.2` left the
/// 4-killed median at 1.60x to 1.68x over three seeds; at twice the steps, with the dropped
/// messages of [`REPORT_FAULT_RATES`], it came under 1.6x on all three, at 20 to 27 s a
/// fault-aware model on the README's shared 2-vCPU machine.
pub const REPORT_FAULT_STEPS_FACTOR: usize = 2;

/// The fault-aware NCA's figures beside the NCA trained without faults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FaultTrainingResults {
    /// The rates it was trained with.
    pub rates: FaultRates,
    /// Its training runs (as many as the other models', the best on validation kept).
    pub training: Vec<TrainingSummary>,
    /// Its accuracy on the accuracy stage's test samples (no faults).
    pub accuracy: Accuracy,
    /// Its fault curves, the kinds and counts of the NCAs' (zeroed, stuck, drift, dead agent).
    pub curves: Vec<Curve>,
}

impl FaultTrainingResults {
    /// The curve of one fault kind (`zeroed`, `stuck`, `drift`, `dead_agent`).
    pub fn curve(&self, kind: &str) -> Option<&Curve> {
        self.curves.iter().find(|c| c.kind == kind)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiments::evaluate::EvaluateOptions;
    use crate::experiments::{evaluate_saved, FaultOptions, SavedModel};
    use ncasense_model::{NcaConfig, StepRange};
    use ncasense_train::faults::FAULTS_METADATA_KEY;
    use ncasense_train::synthetic::{disc_press, DiscPressConfig};
    use ncasense_train::{train_with_plan, TrainConfig, TrainProtocol};

    /// `ncasense eval --faults` scores a fault-trained model file as any other: every fault
    /// kind (the dead agents' too) at every count, and the file says what it was trained with.
    #[test]
    fn a_fault_trained_model_file_is_scored_with_every_fault_kind() {
        let data = disc_press(&DiscPressConfig { samples: 40, ..Default::default() });
        let mut plan = TrainProtocol::Improved.plan(3);
        plan.config = TrainConfig {
            pool_size: 30,
            batch_size: 4,
            steps: 10,
            nca_steps: Some(StepRange { min: 3, max: 6 }),
            faults: REPORT_FAULT_RATES,
            ..plan.config
        };
        let trained = train_with_plan(NcaConfig::paper_absolute(), &plan, &data, |_| {}).unwrap();
        let path = std::env::temp_dir().join(format!("ncasense-fault-trained-{}.safetensors", std::process::id()));
        ncasense_model::io::save_with_metadata(&trained.model, &path, &trained.metadata()).unwrap();
        let loaded = ncasense_model::io::load(&path, &Default::default()).unwrap();
        assert_eq!(loaded.info.metadata[FAULTS_METADATA_KEY].parse::<FaultRates>().unwrap(), REPORT_FAULT_RATES);
        let model = SavedModel::load(&path).unwrap();
        std::fs::remove_file(&path).ok();
        let options = EvaluateOptions { max_samples: 40, seed: 1 };
        let ev = evaluate_saved(&model, &data, None, 37.5, &options, Some(FaultOptions { trials: 3 })).unwrap();
        let kinds: Vec<&str> = ev.faults.iter().map(|c| c.kind.as_str()).collect();
        assert_eq!(kinds, ["zeroed", "stuck", "drift", "dead_agent"]);
        assert!(ev.faults.iter().all(|c| c.points.len() == 17));
        let json = serde_json::to_value(&ev).unwrap();
        assert_eq!(json["faults"][3]["kind"], "dead_agent", "{json}");
    }
}

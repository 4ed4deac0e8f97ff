//! Tracking a moving object with the paper's (static) model on the board twin: error and lag
//! against the object's speed and the steps per frame, the agents' state carried from frame
//! to frame (as `ncasense live`) or reset every frame.
//!
//!     cargo run --release -p ncasense-eval --example tracking [-- --model FILE] [--save FILE]
//!         [--motion-model FILE] [--seed N] [--train-steps N] [--path line|circle|walk]
//!         [--sequences N] [--frames N] [--json]
//!
//! Without `--model` it first trains the paper's NCA (5000 steps) on the train half of the
//! paper-sized twin data set (calibrated readings); `--save FILE` keeps it for a later `--model`.
//! The moving-object sequences come from the same twin (same seed: the same board), each of
//! the nine objects moving `--sequences` times (default 2) for `--frames` frames (default 100,
//! 5 s at 20 Hz). The error is the mean distance between the board estimate and the true
//! centre over the frames after the first second; the lag is the delay that best aligns the
//! estimate with the truth. `--motion-model FILE` (a model from `ncasense train --motion`)
//! adds its rows, its state carried ("motion-trained"). Prints a Markdown table (or one JSON
//! object per point).

use std::time::Instant;

use ncasense_data::motion::MotionKind;
use ncasense_data::{generate, GenerateOptions, ReadingKind};
use ncasense_eval::experiments::tracking::{markdown_table, tracking_table, Running, TrackingSettings};
use ncasense_model::{NcaConfig, NcaModel};
use ncasense_train::{PoolTrainer, TrainConfig, TrainingData};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let value = |flag: &str| args.iter().position(|a| a == flag).and_then(|i| args.get(i + 1)).cloned();
    let seed: u64 = value("--seed").map_or(Ok(0), |s| s.parse())?;
    let train_steps: usize = value("--train-steps").map_or(Ok(5000), |s| s.parse())?;
    let json = args.iter().any(|a| a == "--json");
    let twin = GenerateOptions::paper(seed);
    let model = match value("--model") {
        Some(path) => NcaModel::load(&path)?,
        None => {
            let t0 = Instant::now();
            let generated = generate(&twin)?;
            let (train, _) = generated.dataset.split_by_placement(0.5, seed)?;
            let data = TrainingData::from(train.training_arrays(ReadingKind::Calibrated, None));
            let cfg = TrainConfig { steps: train_steps, seed, ..TrainConfig::default() };
            let mut trainer = PoolTrainer::new(NcaConfig::paper_absolute(), cfg, &data)?;
            trainer.run(|_| {})?;
            let model = trainer.into_model();
            if let Some(path) = value("--save") {
                model.save(&path)?;
            }
            eprintln!(
                "trained the paper's NCA ({train_steps} steps, {} training samples) in {:.1} s",
                data.len(),
                t0.elapsed().as_secs_f64()
            );
            model
        }
    };
    let mut settings = TrackingSettings { seed, ..TrackingSettings::default() };
    settings.steps_per_frame.push(20);
    if let Some(path) = value("--motion-model") {
        settings.motion_model = Some(NcaModel::load(&path)?);
        settings.runnings.push(Running::MotionTrained);
    }
    if let Some(p) = value("--path") {
        settings.motion.kind = Some(p.parse::<MotionKind>()?);
    }
    if let Some(n) = value("--sequences") {
        settings.motion.sequences = n.parse()?;
    }
    if let Some(n) = value("--frames") {
        settings.motion.frames = n.parse()?;
    }
    let t0 = Instant::now();
    let points = tracking_table(&model, &twin, &settings)?;
    eprintln!(
        "{} points ({} sequences of {} frames per speed, path {:?}) in {:.1} s",
        points.len(),
        settings.motion.sequences * twin.objects.len(),
        settings.motion.frames,
        settings.motion.kind,
        t0.elapsed().as_secs_f64()
    );
    if json {
        for p in &points {
            println!("{}", serde_json::to_string(p)?);
        }
    } else {
        print!("{}", markdown_table(&points));
    }
    Ok(())
}

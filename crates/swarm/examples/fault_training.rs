//! Fault-aware training measured (README "Fault-aware training"): models trained on the board
//! twin's paper-sized data set (split 50/50 by placement) with the default (improved) protocol
//! or `--protocol paper` (the one `reproduce` trains with), without and with `--faults` rates,
//! each scored on the unseen test placements:
//!
//! - clean: mean error of the batched engine over every test sample (the accuracy protocol);
//! - zeroed 3/16: mean error with 3 of 16 readings set to 0 (a new random choice per trial);
//! - dead 4/16 (batched): 4 of 16 agents dead from the start, batched engine;
//! - decentralized: `--samples` test samples (one per placement, objects interleaved) run by 16
//!   agent nodes on their own clocks in virtual time (`ncasense swarm run --transport sim`: 20
//!   Hz, 4 s), clean and with 4 agents killed at 2 s (`--kill 4`), for `--choices` distinct
//!   choices of which four; the ratio of each choice's mean error to the clean one, and the
//!   median and range of the ratios over the choices.
//!
//! ```text
//! cargo run --release -p ncasense-swarm --example fault_training -- \
//!     [--seeds 1,2] [--faults "none;dead=0.15,zeroed=0.1"] [--choices 30] [--samples 24] \
//!     [--steps-scale 1] [--protocol improved|paper] [--save-dir DIR]
//! ```
//!
//! `--faults` is a `;`-separated list of rate sets, each replacing the protocol's own (`none` =
//! the fault-free training: for the improved protocol, without its dead agents);
//! `--steps-scale` multiplies the protocol's 5000 training steps for every row (`none` too).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use ncasense::dataset::generate::{generate, GenerateOptions};
use ncasense::dataset::{Dataset, ReadingKind};
use ncasense::experiments::faults::FaultKind;
use ncasense::experiments::protocols::{accuracy, fault_curve};
use ncasense::experiments::stats::{mean, median};
use ncasense::experiments::{EngineNca, SampleSet};
use ncasense::model::{NcaConfig, NcaModel};
use ncasense::train::{train_with_plan, FaultRates, TrainProtocol, TrainingData};
use ncasense_swarm::{simulate, BoardSpec, CellId, ClockSpec, FaultKind as SwarmFault, FaultPlan, Frame};
use ncasense_swarm::{FrameSchedule, GroupConfig, SimConfig};
use rand::seq::index::sample as sample_indices;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const RATE_HZ: f64 = 20.0;
const SECONDS: f64 = 4.0;
const KILLED: usize = 4;

struct Settings {
    seeds: Vec<u64>,
    faults: Vec<FaultRates>,
    choices: usize,
    samples: usize,
    steps_scale: f64,
    protocol: TrainProtocol,
    trials: usize,
    save_dir: Option<PathBuf>,
}

fn parse() -> Result<Settings, String> {
    let mut s = Settings {
        seeds: vec![1],
        faults: vec![FaultRates::none(), "dead=0.15,zeroed=0.1,stuck=0.05,drift=0.05,drop=0.05".parse().unwrap()],
        choices: 30,
        samples: 24,
        steps_scale: 1.0,
        protocol: TrainProtocol::Improved,
        trials: 2000,
        save_dir: None,
    };
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let v = args.next().ok_or_else(|| format!("{flag} needs a value"))?;
        let bad = |what: &str| format!("{flag} {v:?}: {what}");
        match flag.as_str() {
            "--seeds" => {
                s.seeds = v.split(',').map(|x| x.trim().parse().map_err(|_| bad("a list of seeds"))).collect::<Result<_, _>>()?
            }
            "--faults" => {
                s.faults = v
                    .split(';')
                    .map(|x| if x.trim() == "none" { Ok(FaultRates::none()) } else { x.parse().map_err(|e| format!("{e}")) })
                    .collect::<Result<_, _>>()?
            }
            "--choices" => s.choices = v.parse().map_err(|_| bad("a count"))?,
            "--samples" => s.samples = v.parse().map_err(|_| bad("a count"))?,
            "--trials" => s.trials = v.parse().map_err(|_| bad("a count"))?,
            "--steps-scale" => s.steps_scale = v.parse().map_err(|_| bad("a number"))?,
            "--protocol" => {
                s.protocol = match v.as_str() {
                    "improved" => TrainProtocol::Improved,
                    "paper" => TrainProtocol::Paper,
                    _ => return Err(bad("improved or paper")),
                }
            }
            "--save-dir" => s.save_dir = Some(PathBuf::from(v)),
            _ => {
                return Err(format!(
                    "unknown flag {flag}; accepted: --seeds, --faults, --choices, --samples, --trials, --steps-scale, --protocol, --save-dir"
                ))
            }
        }
    }
    if s.choices == 0 || s.samples == 0 || s.trials == 0 || !(s.steps_scale > 0.0 && s.steps_scale <= 10.0) {
        return Err("--choices, --samples, --trials need at least 1, --steps-scale 0 < x <= 10".into());
    }
    Ok(s)
}

/// One held-out sample: readings and true centre.
struct Held {
    readings: Vec<f32>,
    centre: [f32; 2],
}

/// One sample per test placement, objects interleaved (placements are grouped by object).
fn held_out(test: &Dataset, n: usize) -> Vec<Held> {
    let firsts: Vec<_> = test.samples.iter().filter(|s| s.index == 0).collect();
    (0..n.min(firsts.len()))
        .map(|k| {
            let s = firsts[k * firsts.len() / n.min(firsts.len())];
            Held { readings: s.calibrated.clone(), centre: s.centre }
        })
        .collect()
}

fn decentralized(model: &NcaModel, h: &Held, killed: &[CellId], seed: u64) -> f32 {
    let board = BoardSpec::for_model(model, 4, 4).expect("a 4x4 board");
    let clock = ClockSpec::new(RATE_HZ);
    let mut faults = FaultPlan::none();
    for &cell in killed {
        faults = faults.with(Duration::from_secs_f64(SECONDS / 2.0), cell, SwarmFault::Kill);
    }
    let feed = FrameSchedule::fixed(4, 4, 1, Frame { readings: h.readings.clone(), truth: Some(h.centre) })
        .expect("a 4x4 frame");
    let sim = SimConfig {
        group: GroupConfig { board, clock, timeout: clock.period() * 5, faults, seed },
        duration: Duration::from_secs_f64(SECONDS),
        report_every: Duration::ZERO,
    };
    simulate(model, &feed, &sim).expect("a simulated run").last().error.unwrap_or(f32::NAN)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let s = parse()?;
    let t0 = Instant::now();
    let twin = generate(&GenerateOptions::paper(1))?;
    let (train, test) = twin.dataset.split_by_placement(0.5, 1)?;
    let train_set = TrainingData::from(train.training_arrays(ReadingKind::Calibrated, None));
    let test_set: SampleSet = TrainingData::from(test.training_arrays(ReadingKind::Calibrated, None));
    let held = held_out(&test, s.samples);
    eprintln!(
        "data: {} training, {} test samples, {} decentralized samples ({:.1} s); protocol {}, {} steps",
        train_set.len(),
        test_set.len(),
        held.len(),
        t0.elapsed().as_secs_f64(),
        s.protocol.name(),
        ((s.protocol.plan(0).config.steps as f64 * s.steps_scale).round() as usize).max(1)
    );
    // The same choices of which four die for every model.
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    let all: Vec<CellId> = (0..16).map(|i| CellId::new(i / 4, i % 4)).collect();
    let mut choices: Vec<Vec<CellId>> = Vec::new();
    while choices.len() < s.choices.min(1820) {
        let mut c: Vec<usize> = sample_indices(&mut rng, 16, KILLED).into_vec();
        c.sort_unstable();
        let cells: Vec<CellId> = c.iter().map(|&i| all[i]).collect();
        if !choices.contains(&cells) {
            choices.push(cells);
        }
    }
    println!("| faults | seed | clean mm | zeroed 3/16 mm | dead 4/16 batched mm | decentralized clean mm | 4 killed: median ratio (range) | train s |");
    println!("|---|---|---|---|---|---|---|---|");
    for rates in &s.faults {
        for &seed in &s.seeds {
            let mut plan = s.protocol.plan(seed);
            plan.config.faults = *rates;
            plan.config.steps = ((plan.config.steps as f64 * s.steps_scale).round() as usize).max(1);
            let t = Instant::now();
            let trained = train_with_plan(NcaConfig::paper_absolute(), &plan, &train_set, |_| {})?;
            let train_s = t.elapsed().as_secs_f64();
            let model = &trained.model;
            if let Some(dir) = &s.save_dir {
                std::fs::create_dir_all(dir)?;
                let name = if rates.is_none() { "none".to_string() } else { rates.to_string().replace(',', "_") };
                let path = dir.join(format!("faults-{name}-seed{seed}.safetensors"));
                ncasense::model::io::save_with_metadata(model, &path, &trained.metadata())?;
            }
            let nca = EngineNca::new(model, 4, 4)?;
            let indices: Vec<usize> = (0..test_set.len()).collect();
            let mut r = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
            let clean = accuracy(&nca, &test_set, &indices, model.config.pitch, &mut r)?.summary.mean;
            let at = |kind: FaultKind, k: usize, r: &mut ChaCha8Rng| -> Result<f64, Box<dyn std::error::Error>> {
                Ok(fault_curve(&nca, &test_set, kind, &[k], s.trials, r)?.points[0].summary.mean)
            };
            let zeroed = at(FaultKind::Zeroed, 3, &mut r)?;
            let dead = at(FaultKind::DeadAgent, KILLED, &mut r)?;
            let clean_dec: Vec<f64> =
                held.iter().enumerate().map(|(k, h)| decentralized(model, h, &[], 50 + k as u64) as f64).collect();
            let base = mean(&clean_dec);
            let mut ratios: Vec<f64> = choices
                .iter()
                .map(|cells| {
                    let e: Vec<f64> = held
                        .iter()
                        .enumerate()
                        .map(|(k, h)| decentralized(model, h, cells, 50 + k as u64) as f64)
                        .collect();
                    mean(&e) / base
                })
                .collect();
            ratios.sort_by(f64::total_cmp);
            let m = median(&ratios);
            let label = if rates.is_none() { "none".to_string() } else { rates.to_string() };
            println!(
                "| {label} | {seed} | {clean:.2} | {zeroed:.2} | {dead:.2} | {base:.2} | {m:.2}x ({:.2}–{:.2}) | {train_s:.0} |",
                ratios[0],
                ratios[ratios.len() - 1]
            );
        }
    }
    eprintln!("done in {:.0} s", t0.elapsed().as_secs_f64());
    Ok(())
}

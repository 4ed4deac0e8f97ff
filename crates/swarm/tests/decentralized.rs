//! Measured results of decentralized runs in virtual time (exact and reproducible), with the
//! reference kit's trained `Calibrated` model on samples of the board twin:
//!
//! - with nothing failing, the decentralized run's final error is within 10 % of the paper's
//!   synchronous simulation (one board-wide step with a random fire mask) on the same samples;
//! - with 25 % of the agents killed mid-run, the survivors' estimate stays within 2x of the
//!   no-fault error;
//! - restarted agents rejoin, frozen agents resume, lossy and late links degrade gracefully.

mod common;

use std::time::Duration;

use common::{fixed_feed, kit_model, mean, twin_samples, TwinSample};
use ncasense::model::NcaModel;
use ncasense_swarm::observe::{board_estimate, distance};
use ncasense_swarm::{
    simulate, synchronous_reference, BoardSpec, CellId, ClockSpec, FaultKind, FaultPlan, GroupConfig, LinkFaults,
    SimConfig,
};
use rand::SeedableRng;

const RATE_HZ: f64 = 20.0;
const SAMPLES: usize = 24;

fn config(board: BoardSpec, faults: FaultPlan, seed: u64) -> GroupConfig {
    let clock = ClockSpec::new(RATE_HZ);
    let timeout = clock.period() * 5 + (faults.link.delay + faults.link.jitter) * 2;
    GroupConfig { board, clock, timeout, faults, seed }
}

/// Final error of a virtual-time run of `seconds` on each sample, with faults from `faults(k)`.
fn decentralized_errors(
    model: &NcaModel,
    samples: &[TwinSample],
    seconds: f64,
    faults: impl Fn(usize, &BoardSpec) -> FaultPlan,
) -> Vec<f32> {
    let board = BoardSpec::for_model(model, 4, 4).unwrap();
    samples
        .iter()
        .enumerate()
        .map(|(k, s)| {
            let cfg = config(board, faults(k, &board), 100 + k as u64);
            let sim =
                SimConfig { group: cfg, duration: Duration::from_secs_f64(seconds), report_every: Duration::ZERO };
            let report = simulate(model, &fixed_feed(s), &sim).unwrap();
            report.last().error.expect("the truth is known and agents are heard")
        })
        .collect()
}

#[test]
fn no_fault_run_is_within_ten_percent_of_the_synchronous_simulation() {
    let model = kit_model("Calibrated");
    let samples = twin_samples(SAMPLES, 11);
    let board = BoardSpec::for_model(&model, 4, 4).unwrap();
    // 2 s at 20 Hz: about 40 ticks per agent, 32 updates at fire rate 0.8; the synchronous
    // simulation gets the same 40 steps with the same fire rate.
    let seconds = 2.0;
    let steps = (seconds * RATE_HZ) as usize;
    let dec = decentralized_errors(&model, &samples, seconds, |_, _| FaultPlan::none());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let sync: Vec<f32> = samples
        .iter()
        .map(|s| {
            let state = synchronous_reference(&model, &board, &fixed_feed(s), steps, 0.8, &mut rng).unwrap();
            let c = board.layout.channels();
            let cells: Vec<CellId> = board.all_cells().collect();
            let est = board_estimate(
                &board,
                cells.iter().map(|&cell| {
                    let at = board.index(cell) * c;
                    (cell, &state[at..at + c])
                }),
            )
            .unwrap();
            distance(est.mean, s.centre)
        })
        .collect();
    let (d, r) = (mean(&dec), mean(&sync));
    eprintln!("mean final error over {SAMPLES} twin samples: decentralized {d:.2} mm, synchronous {r:.2} mm");
    // The model does real work: far better than answering the board centre.
    let centre_guess = mean(&samples.iter().map(|s| distance([0.0, 0.0], s.centre)).collect::<Vec<_>>());
    assert!(r < 0.6 * centre_guess, "synchronous error {r} vs board-centre guess {centre_guess}");
    assert!((d - r).abs() <= 0.10 * r, "decentralized {d:.3} mm vs synchronous {r:.3} mm: more than 10 % apart");
}

#[test]
fn a_quarter_of_the_agents_killed_mid_run_stays_within_twice_the_no_fault_error() {
    let model = kit_model("Calibrated");
    let samples = twin_samples(SAMPLES, 12);
    let seconds = 4.0;
    let clean = decentralized_errors(&model, &samples, seconds, |_, _| FaultPlan::none());
    let killed = decentralized_errors(&model, &samples, seconds, |k, board| {
        let mut plan = FaultPlan::none();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(900 + k as u64);
        plan.kill_random(board, 4, Duration::from_secs(2), &mut rng).unwrap();
        plan
    });
    let (c, k) = (mean(&clean), mean(&killed));
    eprintln!("mean final error: no faults {c:.2} mm, 4 of 16 agents killed at 2 s {k:.2} mm ({:.2}x)", k / c);
    assert!(k <= 2.0 * c, "with 25 % killed the error is {k:.2} mm, more than twice {c:.2} mm");
}

#[test]
fn restarts_freezes_and_bad_links_degrade_gracefully() {
    let model = kit_model("Calibrated");
    let samples = twin_samples(12, 13);
    let seconds = 4.0;
    let clean = mean(&decentralized_errors(&model, &samples, seconds, |_, _| FaultPlan::none()));
    // Four agents restart from their initial state at 2 s; 2 s later they have caught up.
    let restarted = mean(&decentralized_errors(&model, &samples, seconds, |k, board| {
        let mut plan = FaultPlan::none();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(700 + k as u64);
        for c in plan.kill_random(board, 4, Duration::from_secs(2), &mut rng).unwrap() {
            plan.events.retain(|e| e.cell != c);
            plan = plan.with(Duration::from_secs(2), c, FaultKind::Restart);
        }
        plan
    }));
    // Two agents frozen from 1 s to 3 s.
    let frozen = mean(&decentralized_errors(&model, &samples, seconds, |_, _| {
        let mut plan = FaultPlan::none();
        plan.freeze(CellId::new(1, 1), Duration::from_secs(1), Duration::from_secs(2));
        plan.freeze(CellId::new(2, 3), Duration::from_secs(1), Duration::from_secs(2));
        plan
    }));
    // A fifth of the messages lost, the rest 10..40 ms late.
    let lossy = mean(&decentralized_errors(&model, &samples, seconds, |_, _| FaultPlan {
        link: LinkFaults { drop: 0.2, delay: Duration::from_millis(10), jitter: Duration::from_millis(30) },
        ..FaultPlan::none()
    }));
    eprintln!(
        "mean final error: clean {clean:.2} mm, 4 restarted at 2 s {restarted:.2}, 2 frozen 1..3 s {frozen:.2}, \
         20 % dropped + 10..40 ms delay {lossy:.2}"
    );
    // The faults did happen (the errors alone cannot tell: the model settles on one fixed
    // point per reading, so a run whose faults were ignored would score the same).
    let board = BoardSpec::for_model(&model, 4, 4).unwrap();
    let run = |faults: FaultPlan| {
        let sim = SimConfig {
            group: config(board, faults, 100),
            duration: Duration::from_secs_f64(seconds),
            report_every: Duration::ZERO,
        };
        simulate(&model, &fixed_feed(&samples[0]), &sim).unwrap().stats
    };
    let restart = FaultPlan::none().with(Duration::from_secs(2), CellId::new(1, 1), FaultKind::Restart);
    assert_eq!(run(restart).restarts, 1);
    let lossy_plan = FaultPlan {
        link: LinkFaults { drop: 0.2, delay: Duration::from_millis(10), jitter: Duration::from_millis(30) },
        ..FaultPlan::none()
    };
    let s = run(lossy_plan);
    let share = s.dropped as f64 / (s.dropped + s.delivered) as f64;
    assert!((0.15..0.25).contains(&share), "dropped {} of {} deliveries", s.dropped, s.dropped + s.delivered);
    assert!(restarted <= 1.25 * clean, "restarted agents did not rejoin: {restarted:.2} vs {clean:.2}");
    assert!(frozen <= 1.25 * clean, "frozen agents did not resume: {frozen:.2} vs {clean:.2}");
    assert!(lossy <= 1.5 * clean, "lossy links: {lossy:.2} vs {clean:.2}");
}

#[test]
fn a_1024_agent_board_runs_in_virtual_time() {
    // The kit's model on a 32x32 board (its constants are the cells' own positions): the
    // point here is scale, so only the run's bookkeeping is checked.
    let model = kit_model("Calibrated");
    let board = BoardSpec::for_model(&model, 32, 32).unwrap();
    let readings: Vec<f32> = board
        .all_cells()
        .map(|c| if (14..18).contains(&c.row) && (10..14).contains(&c.col) { 100.0 } else { 0.0 })
        .collect();
    let feed =
        ncasense_swarm::FrameSchedule::fixed(32, 32, 1, ncasense_swarm::Frame { readings, truth: None }).unwrap();
    let cfg = config(board, FaultPlan::none(), 3);
    let sim = SimConfig { group: cfg, duration: Duration::from_millis(500), report_every: Duration::from_millis(250) };
    let r = simulate(&model, &feed, &sim).unwrap();
    assert_eq!(r.observations.len(), 2);
    assert_eq!(r.last().publishing, 1024);
    let s = r.stats;
    assert_eq!(s.agents, 1024);
    assert!(s.ticks >= 1024 * 8, "ticks {}", s.ticks);
    assert_eq!(s.decode_errors, 0);
    // Every publication reaches each on-board neighbour: 8 inside, 5 on edges, 3 at corners.
    let links: u64 = board.all_cells().map(|c| board.neighbours(c).count() as u64).sum();
    let expected = s.published as f64 * links as f64 / 1024.0;
    assert!((s.delivered as f64 - expected).abs() < 0.02 * expected);
}

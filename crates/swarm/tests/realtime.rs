//! Real-time runs over the in-process transport: agents on their own timers, on a few OS
//! threads. Timing on a loaded machine is loose, so the checks are on convergence and
//! bookkeeping, with margins, never on tight timings.

mod common;

use std::sync::Arc;
use std::time::Duration;

use common::{fixed_feed, kit_model, twin_samples};
use ncasense::model::{NcaConfig, NcaModel};
use ncasense_swarm::{simulate, BoardSpec, ClockSpec, FaultPlan, Frame, FrameSchedule, GroupConfig, SimConfig, Swarm};
use rand::SeedableRng;

#[test]
fn a_4x4_board_converges_in_real_time_like_the_simulation() {
    let model = kit_model("Calibrated");
    let board = BoardSpec::for_model(&model, 4, 4).unwrap();
    let s = &twin_samples(1, 21)[0];
    let clock = ClockSpec::new(40.0);
    let config = GroupConfig { board, clock, timeout: clock.period() * 5, faults: FaultPlan::none(), seed: 9 };
    let duration = Duration::from_millis(1500);
    let sim =
        simulate(&model, &fixed_feed(s), &SimConfig { group: config.clone(), duration, report_every: Duration::ZERO })
            .unwrap();
    let expected = sim.last().error.unwrap();
    let swarm = Swarm::start_inproc(Arc::new(model), Arc::new(fixed_feed(s)), config, 2).unwrap();
    let last = swarm.watch(duration, Duration::from_millis(500), |_| {});
    let stats = swarm.stop().unwrap();
    let err = last.error.unwrap();
    eprintln!("real time 4x4: error {err:.2} mm (virtual time {expected:.2} mm), {stats:?}");
    assert_eq!(last.publishing, 16);
    assert!(err <= 1.5 * expected + 5.0, "real-time error {err:.2} mm vs simulated {expected:.2} mm");
    assert_eq!(stats.stats.decode_errors, 0);
    assert!(stats.stats.ticks >= 16 * 10, "{} ticks", stats.stats.ticks);
    assert!(stats.stats.delivered > stats.stats.published * 3, "each message reaches 3 to 8 neighbours");
}

#[test]
fn a_1024_agent_board_runs_on_two_threads() {
    let model = NcaModel::random(NcaConfig::paper_absolute(), 0.05, &mut rand_chacha::ChaCha8Rng::seed_from_u64(2));
    let board = BoardSpec::for_model(&model, 32, 32).unwrap();
    let feed = FrameSchedule::fixed(32, 32, 1, Frame { readings: vec![10.0; 1024], truth: None }).unwrap();
    let clock = ClockSpec::new(5.0);
    let config = GroupConfig { board, clock, timeout: Duration::from_secs(2), faults: FaultPlan::none(), seed: 1 };
    let swarm = Swarm::start_inproc(Arc::new(model), Arc::new(feed), config, 2).unwrap();
    let last = swarm.watch(Duration::from_millis(2000), Duration::from_millis(1000), |_| {});
    let stats = swarm.stop().unwrap();
    eprintln!("1024 agents in real time: {stats:?}");
    assert_eq!(last.publishing, 1024, "every agent was heard from within the timeout");
    assert_eq!(stats.stats.agents, 1024);
    assert!(stats.stats.published >= 1024 * 3, "published {}", stats.stats.published);
    assert_eq!(stats.stats.decode_errors, 0);
}

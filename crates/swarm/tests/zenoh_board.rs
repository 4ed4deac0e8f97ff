//! A 4x4 board over zenoh on loopback TCP in one test process: one zenoh session per agent,
//! each linked to its neighbours' sessions only (the board's own topology), no router. Two agents are killed mid-run; the other 14 keep
//! publishing and their estimate stays close to the no-fault one.
#![cfg(feature = "zenoh")]

mod common;

use std::sync::Arc;
use std::time::Duration;

use common::{fixed_feed, kit_model, twin_samples};
use ncasense_swarm::runtime::split_cells;
use ncasense_swarm::transport::zenoh::{free_loopback_ports, neighbour_mesh, open_groups};
use ncasense_swarm::{simulate, BoardSpec, CellId, ClockSpec, FaultKind, FaultPlan, GroupConfig, SimConfig, Swarm};

#[test]
fn a_4x4_zenoh_board_survives_two_killed_agents() {
    let model = kit_model("Calibrated");
    let board = BoardSpec::for_model(&model, 4, 4).unwrap();
    let s = &twin_samples(1, 31)[0];
    let clock = ClockSpec::new(20.0);
    let timeout = clock.period() * 5;
    let duration = Duration::from_secs(3);
    let sim = simulate(
        &model,
        &fixed_feed(s),
        &SimConfig {
            group: GroupConfig { board, clock, timeout, faults: FaultPlan::none(), seed: 4 },
            duration,
            report_every: Duration::ZERO,
        },
    )
    .unwrap();
    let clean = sim.last().error.unwrap();
    let kill = Duration::from_millis(1500);
    let faults =
        FaultPlan::none().with(kill, CellId::new(1, 1), FaultKind::Kill).with(kill, CellId::new(3, 0), FaultKind::Kill);
    let cells: Vec<CellId> = board.all_cells().collect();
    let groups = split_cells(&cells, 16);
    let ports = free_loopback_ports(16).unwrap();
    let options = neighbour_mesh("test-kill", &board, &groups, &ports).unwrap();
    let opened = std::time::Instant::now();
    let transports = open_groups(&board, groups, &options).unwrap();
    eprintln!("16 zenoh sessions opened in {:?}", opened.elapsed());
    let config = GroupConfig { board, clock, timeout, faults, seed: 4 };
    let swarm = Swarm::start(Arc::new(model), Arc::new(fixed_feed(s)), config, transports).unwrap();
    let mut before_kill = None;
    let last = swarm.watch(duration, Duration::from_millis(500), |o| {
        if o.at <= kill {
            before_kill = Some(o.clone());
        }
    });
    let stats = swarm.stop().unwrap();
    let err = last.error.unwrap();
    eprintln!(
        "zenoh 4x4, 2 killed at 1.5 s: final error {err:.2} mm (no-fault simulation {clean:.2} mm); before the kill {:?}; {stats:?}",
        before_kill.as_ref().and_then(|o| o.error)
    );
    assert_eq!(before_kill.map(|o| o.publishing), Some(16), "all 16 agents were heard before the kill");
    assert_eq!(last.publishing, 14, "the two killed agents fell silent, the 14 others kept publishing");
    // Each agent has its own session, so every delivery crossed a TCP link: each message
    // should reach 3 to 8 neighbours, less what was lost while the mesh formed.
    assert!(stats.stats.delivered > 2 * stats.stats.published, "{stats:?}");
    assert_eq!(stats.stats.decode_errors, 0);
    assert!(err <= 2.0 * clean + 5.0, "survivors' error {err:.2} mm vs no-fault {clean:.2} mm");
}

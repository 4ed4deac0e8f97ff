//! `swarm run --transport zenoh --processes`: the command line of each child process
//! (`ncasense swarm process`, its settings one JSON value) that
//! `ncasense_swarm::board_run::run_processes` supervises.

use std::process::Command;
use std::time::Duration;

use anyhow::{Context, Result};
use ncasense_swarm::board_run::{run_processes, ZenohLayout};
use ncasense_swarm::processes::{ChildSettings, Launch};
use ncasense_swarm::{FaultPlan, GroupConfig, SensorFeed};

use super::report::print_summary;
use super::RunArgs;

/// Run the board as child processes of this executable, one per group of `layout`.
pub(super) fn run(
    a: &RunArgs,
    config: &GroupConfig,
    layout: &ZenohLayout,
    feed: &dyn SensorFeed,
    duration: Duration,
    every: Duration,
) -> Result<()> {
    let exe = std::env::current_exe().context("locating the ncasense executable")?;
    let (common, feed_settings) = (&a.common, a.common.scheduled_feed()?);
    let launch = |k: usize, l: &Launch, faults: &FaultPlan| {
        let o = &layout.options[k];
        let settings = ChildSettings {
            model: common.model.clone(),
            rows: common.board.rows,
            cols: common.board.cols,
            cells: layout.groups[k].clone(),
            clock: config.clock,
            timeout: config.timeout,
            faults: faults.clone(),
            seed: common.seed.wrapping_add(k as u64),
            feed: feed_settings.clone(),
            board: a.board.clone(),
            listen: o.listen.clone(),
            connect: o.connect.clone(),
            gossip: o.gossip,
            launch: *l,
        };
        let mut cmd = Command::new(&exe);
        // Plain data (no maps, no custom serializers): serializing cannot fail; were it to, the
        // child would refuse the empty value by name.
        cmd.args(["swarm", "process", "--settings-json"]).arg(serde_json::to_string(&settings).unwrap_or_default());
        cmd
    };
    let name = format!("swarm board {}", a.board);
    let mut printer = a.out.printer(&config.board, &name, &common.model)?;
    let summary = run_processes(layout, config, feed, duration, every, launch, |o| printer.print(o))?;
    printer.finish()?;
    print_summary(summary, a.out.json);
    Ok(())
}

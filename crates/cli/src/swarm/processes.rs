//! `swarm run --transport zenoh --processes`: the command line of each child process
//! (`ncasense swarm agent`) that `ncasense_swarm::board_run::run_processes` supervises.

use std::process::Command;
use std::time::Duration;

use anyhow::{Context, Result};
use ncasense_swarm::board_run::{run_processes, ZenohLayout};
use ncasense_swarm::processes::Launch;
use ncasense_swarm::{FaultPlan, GroupConfig, SensorFeed};

use super::report::{print_summary, ObservationPrinter};
use super::{CommonArgs, FaultArgs, RunArgs, SensorKind};

/// The settings of `c` that a child needs, as its command-line arguments.
fn common_args(c: &CommonArgs, timeout: Duration) -> Vec<String> {
    let mut v: Vec<String> = [
        ("--model", c.model.display().to_string()),
        ("--rows", c.board.rows.to_string()),
        ("--cols", c.board.cols.to_string()),
        ("--rate", c.rate.to_string()),
        ("--jitter", c.jitter.to_string()),
        ("--drift", c.drift.to_string()),
        ("--timeout-ms", (timeout.as_secs_f64() * 1000.0).to_string()),
    ]
    .into_iter()
    .flat_map(|(k, v)| [k.to_string(), v])
    .collect();
    if c.sensor().ok() == Some(SensorKind::Twin) {
        v.extend(["--sensor".into(), "twin".into(), "--placements".into(), c.placements.to_string()]);
        v.extend(["--twin-seed".into(), c.twin_seed.to_string()]);
    }
    let flags = [("--uncalibrated", c.uncalibrated), ("--flip-rows", c.board.flip_rows)];
    v.extend(flags.into_iter().filter(|f| f.1).map(|f| f.0.to_string()));
    let options = [
        ("--object", c.object.clone()),
        ("--fire-rate", c.fire_rate.map(|f| f.to_string())),
        ("--readings", c.readings.as_ref().map(|p| p.display().to_string())),
        ("--hold", c.hold.map(|h| h.to_string())),
    ];
    v.extend(options.into_iter().filter_map(|(k, v)| Some([k.to_string(), v?])).flatten());
    for t in &c.truth {
        v.extend(["--truth".into(), format!("{},{}", t[0], t[1])]);
    }
    v
}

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
    let common = common_args(&a.common, config.timeout);
    let launch = |k: usize, l: &Launch, faults: &FaultPlan| {
        let cells: Vec<String> = layout.groups[k].iter().map(|c| format!("{}:{}", c.row, c.col)).collect();
        let seed = a.common.seed.wrapping_add(k as u64).to_string();
        let mut cmd = Command::new(&exe);
        cmd.args(["swarm", "agent", "--cells", &cells.join(",")]).args(&common).args(["--seed", &seed]);
        cmd.args(["--board", &a.board, "--duration", &l.duration.as_secs_f64().to_string()]);
        cmd.args(["--every", "0", "--json"]);
        let o = &layout.options[k];
        cmd.args(o.listen.iter().flat_map(|e| ["--listen", e.as_str()]));
        cmd.args(o.connect.iter().flat_map(|e| ["--connect", e.as_str()]));
        cmd.args((!o.gossip).then_some("--no-gossip")).args(FaultArgs::to_child_args(faults));
        cmd.args(l.wait_for_go.then_some("--wait-for-go"));
        cmd
    };
    let mut printer = ObservationPrinter::new(config.board.cells(), a.json);
    let summary = run_processes(layout, config, feed, duration, every, launch, |o| printer.print(o))?;
    printer.finish()?;
    print_summary(summary, a.json);
    Ok(())
}

//! `ncasense swarm`: truly decentralized runs, every agent a node with its own clock.
//!
//! - `swarm run` starts a whole board (threads in this process, zenoh sessions in this process
//!   or one child process per group, or virtual time) and prints the agents' mean estimate,
//!   their spread and, with `--truth`, the error over time; `--json` prints JSON lines.
//! - `swarm agent` starts one agent node (or a group) over zenoh, for one process per machine or
//!   per micro-controller gateway.
//! - `swarm watch` listens to a board's zenoh traffic and prints the same report.

#[cfg(feature = "zenoh")]
mod processes;
mod report;

use std::time::Duration;

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use ncasense::model::io::{self, LoadOptions};
use ncasense::model::NcaModel;
use ncasense_swarm::board_run::{self, Driver};
use ncasense_swarm::fault_options::{seconds, FaultOptions};
use ncasense_swarm::notation::{parse_cells, parse_event, parse_point, CellList};
use ncasense_swarm::settings::{SwarmSettings, TransportKind};
use ncasense_swarm::transport::ZenohOptions;
#[cfg(feature = "zenoh")]
use ncasense_swarm::{board_run::report_swarm, processes::announce_ready, Swarm};
use ncasense_swarm::{BoardSpec, CellId, GroupConfig, PortFeed, SensorFeed};
use std::sync::Arc;

pub(crate) use report::{print_stats, ObservationPrinter};

/// Arguments of `ncasense swarm`.
#[derive(Args, Debug)]
pub struct SwarmArgs {
    #[command(subcommand)]
    command: SwarmCommand,
}

#[derive(Subcommand, Debug)]
enum SwarmCommand {
    /// Run a whole board of agents; print the mean estimate, spread and error over time.
    Run(RunArgs),
    /// Run one agent node, or a group of nodes, over zenoh (feature `zenoh`).
    Agent(AgentArgs),
    /// Listen to a board's zenoh traffic and print the agents' mean estimate (feature `zenoh`).
    Watch(WatchArgs),
    /// One child process of `swarm run --processes` (a group of agents over zenoh).
    #[command(hide = true)]
    Process(ProcessArgs),
}

/// Arguments of the hidden `ncasense swarm process`: its settings as one JSON value.
#[derive(Args, Debug)]
struct ProcessArgs {
    /// `ncasense_swarm::processes::ChildSettings` as JSON.
    #[arg(long)]
    settings_json: String,
}

/// Arguments of `ncasense swarm run`.
#[derive(Args, Debug)]
struct RunArgs {
    #[command(flatten)]
    common: SwarmSettings,
    #[command(flatten)]
    faults: FaultOptions,
    /// How the agents talk.
    #[arg(long, value_enum, default_value_t = TransportKind::Inproc)]
    transport: TransportKind,
    /// Seconds to run (virtual seconds for `sim`).
    #[arg(long, default_value_t = 5.0)]
    duration: f64,
    /// Seconds between two report lines.
    #[arg(long, default_value_t = 0.5)]
    every: f64,
    /// Worker threads for `inproc` (default: the available cores), 1..=4096.
    #[arg(long, value_parser = crate::args::count(1, 4096))]
    threads: Option<usize>,
    /// Agents per zenoh session (and per process with `--processes`), 1..=65536 (MAX_SWARM_AGENTS).
    #[arg(long, default_value_t = 1, value_parser = crate::args::count(1, 65_536))]
    group_size: usize,
    /// zenoh: start one child process (`ncasense swarm agent`) per group.
    #[arg(long)]
    processes: bool,
    /// Board name in the zenoh keys `ncasense/<board>/cell/<row>/<col>/state`.
    #[arg(long, default_value = "board")]
    board: String,
    /// zenoh: first loopback TCP port (group k listens on port + k; default: free ports).
    #[arg(long)]
    port_base: Option<u16>,
    #[command(flatten)]
    out: OutputArgs,
}

/// Arguments of `ncasense swarm agent`.
#[derive(Args, Debug)]
struct AgentArgs {
    #[command(flatten)]
    common: SwarmSettings,
    #[command(flatten)]
    faults: FaultOptions,
    /// The agent's row.
    #[arg(long, required_unless_present = "cells", requires = "col")]
    row: Option<u16>,
    /// The agent's column.
    #[arg(long, requires = "row")]
    col: Option<u16>,
    /// A group of agents instead of one: `ROW:COL,ROW:COL,...`.
    #[arg(long, value_parser = parse_cells, conflicts_with_all = ["row", "col"])]
    cells: Option<CellList>,
    #[command(flatten)]
    zenoh: ZenohOptions,
    /// Seconds to run (0: until interrupted).
    #[arg(long, default_value_t = 0.0)]
    duration: f64,
    /// Seconds between two status lines (0: none).
    #[arg(long, default_value_t = 1.0)]
    every: f64,
    /// A fault for this node's agents: `KIND:ROW:COL@SECONDS`, kind kill, freeze, thaw or
    /// restart (repeatable).
    #[arg(long = "event", value_parser = parse_event)]
    events: Vec<(ncasense_swarm::FaultKind, CellId, f64)>,
    /// Print JSON lines instead of text (the last line is the run's summary).
    #[arg(long)]
    json: bool,
    /// When ready (model loaded, session open), print `{"ready":N}` and wait for a line on
    /// standard input before starting the clock (used by `swarm run --processes`).
    #[arg(long)]
    wait_for_go: bool,
}

/// Arguments of `ncasense swarm watch`.
#[derive(Args, Debug)]
struct WatchArgs {
    /// Weight file (for the state layout and variant of the board's agents).
    #[arg(long)]
    model: std::path::PathBuf,
    /// Board rows (1..=65535; rows * cols <= 65536, MAX_SWARM_AGENTS).
    #[arg(long, default_value_t = 4, value_parser = crate::args::count(1, 65_535))]
    rows: usize,
    /// Board columns (1..=65535).
    #[arg(long, default_value_t = 4, value_parser = crate::args::count(1, 65_535))]
    cols: usize,
    #[command(flatten)]
    zenoh: ZenohOptions,
    /// Seconds to watch (0: until interrupted).
    #[arg(long, default_value_t = 0.0)]
    duration: f64,
    /// Seconds between two report lines.
    #[arg(long, default_value_t = 0.5)]
    every: f64,
    /// An agent silent for longer than this many milliseconds is left out (0 < ms <= 1e12).
    #[arg(long, default_value_t = 500.0, value_parser = crate::args::positive::<f64>(1e12))]
    timeout_ms: f64,
    /// True centre `X,Y`, to report the error.
    #[arg(long, value_parser = parse_point, allow_hyphen_values = true)]
    truth: Option<[f32; 2]>,
    #[command(flatten)]
    out: OutputArgs,
}

/// Where a board's observations go besides the printed report (`swarm run` and `watch`).
#[derive(Args, Debug)]
struct OutputArgs {
    /// Print JSON lines instead of text.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    web: ncasense_web::WebOptions,
    #[cfg(feature = "ros2")]
    #[command(flatten)]
    ros: ncasense_ros2::RosOptions,
}

/// Run `ncasense swarm ...`.
pub fn run(args: SwarmArgs) -> Result<()> {
    match args.command {
        SwarmCommand::Run(a) => run_board(a),
        SwarmCommand::Agent(a) => run_agent(a),
        SwarmCommand::Watch(a) => run_watch(a),
        SwarmCommand::Process(a) => run_process(&a.settings_json),
    }
}

fn load_model(path: &std::path::Path) -> Result<NcaModel> {
    Ok(io::load(path, &LoadOptions::default()).with_context(|| format!("loading model {}", path.display()))?.model)
}

impl OutputArgs {
    /// The printer of a run's observations on `board` (named `name`, agents of `model`), which
    /// also feeds the dashboard (`--web`) and the ROS 2 bridge (`--ros2`) when asked for.
    fn printer(&self, board: &BoardSpec, name: &str, model: &std::path::Path) -> Result<ObservationPrinter> {
        let shape = (board.rows as usize, board.cols as usize);
        let web = match self.web.web {
            None => None,
            Some(addr) => {
                let model = model.display().to_string();
                let page = ncasense_web::EstimatesDashboard::start(&self.web, addr, shape, name, &model)?;
                eprintln!("{}", page.address_line());
                Some(page)
            }
        };
        #[cfg(feature = "ros2")]
        let ros = self.ros.start_for_estimates(shape, name)?;
        let out = report::Outputs {
            board: Some(*board),
            #[cfg(feature = "ros2")]
            ros,
            web,
        };
        Ok(ObservationPrinter::new(board.cells(), self.json).with(out))
    }
}

/// Print the port's counters, if the readings come from a port; fails when the port failed or
/// no frame's readings reached the agents (the estimates are then not the board's).
fn report_port(port: &Option<Arc<PortFeed>>, json: bool) -> Result<()> {
    if let Some(p) = port {
        report::print_port(&p.status(), json);
        p.finish()?;
    }
    Ok(())
}

fn run_board(a: RunArgs) -> Result<()> {
    let model = load_model(&a.common.model)?;
    let board = BoardSpec::for_model(&model, a.common.board.rows, a.common.board.cols)?;
    let (duration, every) = (seconds("--duration", a.duration)?, seconds("--every", a.every)?);
    let (config, killed) = a.common.group_config(board, &a.faults, duration, model.config.fire_rate)?;
    a.common.check_transport(a.transport, a.processes)?;
    let (feed, port) = a.common.readings(&board, duration)?;
    if !killed.is_empty() && !a.out.json {
        let list: Vec<String> = killed.iter().map(|c| format!("{}:{}", c.row, c.col)).collect();
        println!("killing {} agents: {}", killed.len(), list.join(" "));
    }
    let driver = match a.transport {
        TransportKind::Sim => Driver::Sim,
        TransportKind::Inproc => Driver::Inproc { threads: a.threads },
        TransportKind::Zenoh => match zenoh_driver(&a, &config, feed.as_ref(), duration, every)? {
            Some(driver) => driver,
            None => return Ok(()),
        },
    };
    let name = format!("swarm board {}", a.board);
    let mut printer = a.out.printer(&board, &name, &a.common.model)?;
    let stats = board_run::run_board(model, feed, config, driver, duration, every, |o| printer.print(o))?;
    printer.finish()?;
    print_stats(&stats, a.out.json);
    report_port(&port, a.out.json)
}

#[cfg(not(feature = "zenoh"))]
fn zenoh_driver(_: &RunArgs, _: &GroupConfig, _: &dyn SensorFeed, _: Duration, _: Duration) -> Result<Option<Driver>> {
    bail!("this ncasense was built without the zenoh transport; rebuild with `--features zenoh`")
}

/// The zenoh sessions of `swarm run`: in this process (a driver for `run_board`), or one child
/// process per group (run here; `None`).
#[cfg(feature = "zenoh")]
fn zenoh_driver(
    a: &RunArgs,
    config: &GroupConfig,
    feed: &dyn SensorFeed,
    duration: Duration,
    every: Duration,
) -> Result<Option<Driver>> {
    let layout =
        ncasense_swarm::board_run::ZenohLayout::new(&a.board, &config.board, a.group_size, a.port_base, a.processes)
            .context("--group-size or --port-base")?;
    if a.processes {
        processes::run(a, config, &layout, feed, duration, every)?;
        return Ok(None);
    }
    Ok(Some(Driver::Zenoh(layout)))
}

#[cfg(not(feature = "zenoh"))]
fn run_agent(_: AgentArgs) -> Result<()> {
    bail!("this ncasense was built without the zenoh transport; rebuild with `--features zenoh`")
}

#[cfg(feature = "zenoh")]
fn run_agent(a: AgentArgs) -> Result<()> {
    use ncasense_swarm::transport::zenoh::ZenohEndpoint;
    use ncasense_swarm::FaultEvent;
    let model = load_model(&a.common.model)?;
    let board = BoardSpec::for_model(&model, a.common.board.rows, a.common.board.cols)?;
    let cells = match (&a.cells, a.row, a.col) {
        (Some(c), _, _) if !c.0.is_empty() => c.0.clone(),
        (_, Some(r), Some(c)) => vec![CellId::new(r, c)],
        _ => bail!("give --row and --col, or a non-empty --cells list"),
    };
    let duration = seconds("--duration", a.duration)?;
    let horizon = if duration.is_zero() { Duration::from_secs(3600) } else { duration };
    let (mut config, _) = a.common.group_config(board, &a.faults, horizon, model.config.fire_rate)?;
    for &(kind, cell, at) in &a.events {
        config.faults.events.push(FaultEvent { at: seconds("--event time", at)?, cell, kind });
    }
    config.faults.check(&board).context("--event")?;
    let every = Some(seconds("--every", a.every)?).filter(|e| !e.is_zero());
    let readings = a.common.readings(&board, horizon)?;
    let endpoint = ZenohEndpoint::open(&board, &cells, &a.zenoh)?;
    let launch = ncasense_swarm::processes::Launch { duration, wait_for_go: a.wait_for_go };
    run_group(model, readings, config, vec![(cells, Box::new(endpoint))], launch, every, a.json)
}

#[cfg(not(feature = "zenoh"))]
fn run_process(_: &str) -> Result<()> {
    bail!("this ncasense was built without the zenoh transport; rebuild with `--features zenoh`")
}

/// A child of `swarm run --processes`: its group, with the settings its parent serialized.
#[cfg(feature = "zenoh")]
fn run_process(settings_json: &str) -> Result<()> {
    use ncasense_swarm::processes::ChildSettings;
    use ncasense_swarm::transport::zenoh::{ZenohEndpoint, ZenohOptions};
    let s: ChildSettings = serde_json::from_str(settings_json).context("--settings-json")?;
    let model = load_model(&s.model)?;
    let board = BoardSpec::for_model(&model, s.rows, s.cols)?;
    s.faults.check(&board).context("the child's faults")?;
    let feed = ncasense_swarm::schedule::scheduled_frames(&s.feed, &board, s.launch.duration)?;
    let (listen, connect, gossip) = (s.listen, s.connect, s.gossip);
    let zenoh = ZenohOptions { board: s.board, listen, connect, multicast_scouting: false, gossip };
    let endpoint = ZenohEndpoint::open(&board, &s.cells, &zenoh)?;
    let config = GroupConfig { board, clock: s.clock, timeout: s.timeout, faults: s.faults, seed: s.seed };
    run_group(model, (Arc::new(feed), None), config, vec![(s.cells, Box::new(endpoint))], s.launch, None, true)
}

/// Run one zenoh group until `launch.duration` (zero: until interrupted; after the go line when
/// `launch.wait_for_go`), printing an observation every `every`, then its counters.
#[cfg(feature = "zenoh")]
fn run_group(
    model: NcaModel,
    (feed, port): ncasense_swarm::settings::Readings,
    config: GroupConfig,
    transports: Vec<(Vec<CellId>, Box<dyn ncasense_swarm::Transport>)>,
    launch: ncasense_swarm::processes::Launch,
    every: Option<Duration>,
    json: bool,
) -> Result<()> {
    let agents = transports.iter().map(|(cells, _)| cells.len()).sum();
    if launch.wait_for_go {
        // Everything is loaded and the session is open: say so, then wait for the go line.
        let (mut stdout, mut stdin) = (std::io::stdout(), std::io::stdin().lock());
        announce_ready(agents, &mut stdout, &mut stdin).context("waiting for the go line on standard input")?;
    }
    let swarm = Swarm::start(Arc::new(model), feed, config, transports)?;
    let mut printer = ObservationPrinter::new(agents, json);
    report_swarm(&swarm, Some(launch.duration).filter(|d| !d.is_zero()), every, |o| printer.print(o));
    let stats = swarm.stop()?;
    printer.finish()?;
    print_stats(&stats, json);
    report_port(&port, json)
}

#[cfg(not(feature = "zenoh"))]
fn run_watch(_: WatchArgs) -> Result<()> {
    bail!("this ncasense was built without the zenoh transport; rebuild with `--features zenoh`")
}

#[cfg(feature = "zenoh")]
fn run_watch(a: WatchArgs) -> Result<()> {
    use ncasense_swarm::transport::zenoh::ZenohWatcher;
    let model = load_model(&a.model)?;
    let board = BoardSpec::for_model(&model, a.rows, a.cols)?;
    if !(a.timeout_ms.is_finite() && a.timeout_ms > 0.0) {
        bail!("--timeout-ms {}; accepted range is > 0", a.timeout_ms);
    }
    let timeout = Duration::from_secs_f64(a.timeout_ms / 1000.0);
    let watcher = ZenohWatcher::open(&board, &a.zenoh)?;
    let every = seconds("--every", a.every)?;
    let duration = Some(seconds("--duration", a.duration)?).filter(|d| !d.is_zero());
    let name = format!("swarm board {}", a.zenoh.board);
    let mut printer = a.out.printer(&board, &name, &a.model)?;
    let summary =
        ncasense_swarm::board_run::watch_board(&watcher, duration, every, timeout, a.truth, |o| printer.print(o));
    printer.finish()?;
    report::print_summary(summary, a.out.json);
    Ok(())
}

//! Running a whole board and reporting as it goes, whichever way its agents talk: in virtual
//! time ([`simulate_observing`](crate::sim::simulate_observing)), on threads in this process
//! over channels, or over zenoh (sessions in this process, or one child process per group with
//! [`crate::processes`]). A front end picks a [`Driver`] and hands over a callback for the
//! observations; it gets the run's counters.

use std::sync::Arc;
use std::time::Duration;

use ncasense_model::NcaModel;

use crate::group::GroupConfig;
use crate::observe::Observation;
use crate::runtime::{RunStats, Swarm};
use crate::sensor::SensorFeed;
use crate::sim::{simulate_observing, SimConfig};
use crate::SwarmError;

/// How the agents of a whole-board run talk.
pub enum Driver {
    /// Virtual time: exact and reproducible, as fast as the arithmetic allows.
    Sim,
    /// Worker threads in this process with channels between them (`None`: one per available
    /// core); never more threads than agents.
    Inproc {
        /// Worker threads asked for.
        threads: Option<usize>,
    },
    /// zenoh sessions in this process, one per group of the layout.
    #[cfg(feature = "zenoh")]
    Zenoh(zenoh_run::ZenohLayout),
}

/// Worker threads for `agents` agents: `asked`, or one per available core, within 1..=agents.
pub fn worker_threads(asked: Option<usize>, agents: usize) -> usize {
    asked.unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get())).clamp(1, agents.max(1))
}

/// The most agents one run of [`run_board`] starts (65,536: a 256 x 256 board; each agent is a
/// node with its own mailbox, clock and state). Past it the run is refused before any node is
/// built ([`SwarmError::TooManyAgents`] names the board).
pub const MAX_SWARM_AGENTS: usize = 1 << 16;

/// Run `model` on the board of `config` for `duration`, reading `feed`, calling `on` with an
/// observation every `every` (virtual time: at every `every` and at the end), and return the
/// counters. A simulated run's wall time is its virtual duration and it has no CPU times.
/// Boards past [`MAX_SWARM_AGENTS`] are refused.
pub fn run_board(
    model: NcaModel,
    feed: Arc<dyn SensorFeed>,
    config: GroupConfig,
    driver: Driver,
    duration: Duration,
    every: Duration,
    mut on: impl FnMut(&Observation),
) -> Result<RunStats, SwarmError> {
    let total = config.board.cells();
    if total > MAX_SWARM_AGENTS {
        let (rows, cols) = (config.board.rows as usize, config.board.cols as usize);
        return Err(SwarmError::TooManyAgents { rows, cols, max: MAX_SWARM_AGENTS });
    }
    let swarm = match driver {
        Driver::Sim => {
            let sim = SimConfig { group: config, duration, report_every: every };
            let (stats, _) = simulate_observing(&model, feed.as_ref(), &sim, |o| on(&o))?;
            return Ok(RunStats { stats, wall: duration, process_cpu: None, worker_cpu: None });
        }
        Driver::Inproc { threads } => {
            Swarm::start_inproc(Arc::new(model), feed, config, worker_threads(threads, total))?
        }
        #[cfg(feature = "zenoh")]
        Driver::Zenoh(layout) => {
            let transports = crate::transport::zenoh::open_groups(&config.board, layout.groups, &layout.options)?;
            Swarm::start(Arc::new(model), feed, config, transports)?
        }
    };
    swarm.watch(duration, every, on);
    swarm.stop()
}

/// Report a running swarm: every `every` (`None`: never) for `duration` (`None`: until the
/// process is interrupted, so this call does not return).
pub fn report_swarm(
    swarm: &Swarm,
    duration: Option<Duration>,
    every: Option<Duration>,
    mut on: impl FnMut(&Observation),
) {
    let Some(duration) = duration else {
        loop {
            std::thread::sleep(every.unwrap_or(Duration::from_secs(1)));
            if every.is_some() {
                on(&swarm.observe());
            }
        }
    };
    match every {
        None => std::thread::sleep(duration),
        Some(every) => {
            swarm.watch(duration, every, on);
        }
    }
}

#[cfg(feature = "zenoh")]
pub use zenoh_run::{run_processes, watch_board, ProcessRunError, ZenohLayout};

#[cfg(feature = "zenoh")]
mod zenoh_run {
    use std::process::Command;
    use std::time::Duration;

    use crate::group::GroupConfig;
    use crate::message::CellId;
    use crate::node::BoardSpec;
    use crate::observe::Observation;
    use crate::processes::{split_faults, Launch, ProcessError, Supervisor};
    use crate::runtime::split_cells;
    use crate::sensor::SensorFeed;
    use crate::summary::{ProcessesSummary, WatchSummary};
    use crate::transport::zenoh::{free_loopback_ports, neighbour_mesh, ZenohOptions, ZenohWatcher};
    use crate::transport::TransportError;
    use crate::FaultPlan;

    /// A board split into groups of agents, each with the zenoh options of its session (a
    /// mesh of neighbouring groups on loopback TCP), and a watcher's options when asked for.
    #[derive(Clone, Debug, PartialEq, Eq)]
    pub struct ZenohLayout {
        /// The groups, contiguous row-major blocks of cells.
        pub groups: Vec<Vec<CellId>>,
        /// Options of group `k`'s session.
        pub options: Vec<ZenohOptions>,
        /// Options of a watcher session every group connects to.
        pub watcher: Option<ZenohOptions>,
    }

    impl ZenohLayout {
        /// Groups of at most `group_size` agents of `board`, named `board_name` in the keys;
        /// group `k` listens on `port_base + k` (`None`: ports free now), the watcher, when
        /// asked for, on the next one.
        pub fn new(
            board_name: &str,
            board: &BoardSpec,
            group_size: usize,
            port_base: Option<u16>,
            watcher: bool,
        ) -> Result<Self, TransportError> {
            if group_size == 0 {
                return Err(TransportError::Config("group size 0; accepted range is >= 1".into()));
            }
            let cells: Vec<CellId> = board.all_cells().collect();
            let groups = split_cells(&cells, cells.len().div_ceil(group_size));
            let n_ports = groups.len() + usize::from(watcher);
            let ports: Vec<u16> = match port_base {
                Some(p) => (0..n_ports)
                    .map(|k| u16::try_from(p as usize + k).ok().filter(|&q| q != 0))
                    .collect::<Option<_>>()
                    .ok_or_else(|| {
                        TransportError::Config(format!("port base {p}: {n_ports} ports do not fit below 65536"))
                    })?,
                None => free_loopback_ports(n_ports)?,
            };
            let mut options = neighbour_mesh(board_name, board, &groups, &ports)?;
            let watcher = if watcher { options.pop() } else { None };
            Ok(ZenohLayout { groups, options, watcher })
        }
    }

    /// Why a multi-process run failed.
    #[derive(Debug, thiserror::Error)]
    pub enum ProcessRunError {
        /// The layout has no watcher options.
        #[error("the layout of a multi-process run needs a watcher session")]
        NoWatcher,
        /// The watcher session could not be opened.
        #[error("opening the watcher session: {0}")]
        Watcher(TransportError),
        /// A child process failed.
        #[error(transparent)]
        Process(#[from] ProcessError),
    }

    /// Run the board of `config` as one child process per group of `layout` for `duration`,
    /// reporting from a watcher session every `every`. `launch(k, launch, faults)` builds the
    /// command of group `k`'s process, `faults` being the faults it applies itself (see
    /// [`split_faults`]); `feed` gives the truth of the observations.
    pub fn run_processes(
        layout: &ZenohLayout,
        config: &GroupConfig,
        feed: &dyn SensorFeed,
        duration: Duration,
        every: Duration,
        mut launch: impl FnMut(usize, &Launch, &FaultPlan) -> Command,
        mut on: impl FnMut(&Observation),
    ) -> Result<ProcessesSummary, ProcessRunError> {
        let faults = split_faults(&config.faults, &layout.groups);
        let options = layout.watcher.as_ref().ok_or(ProcessRunError::NoWatcher)?;
        let watcher = ZenohWatcher::open(&config.board, options).map_err(ProcessRunError::Watcher)?;
        let mut supervisor =
            Supervisor::start(layout.groups.len(), duration, |k, l: &Launch| launch(k, l, &faults.own[k]))?;
        supervisor.run(&faults.supervisor, duration, every, |now| {
            let o = watcher.view().observe(watcher.elapsed(), config.timeout, feed.truth(now));
            on(&Observation { at: now, ..o });
        })?;
        let lives = supervisor.finish(Duration::from_secs(10));
        Ok(ProcessesSummary::new(&lives, watcher.counts()))
    }

    /// Report what `watcher` hears every `every` (at least 10 ms) for `duration` (`None`: until
    /// the process is interrupted); agents silent for longer than `timeout` are left out.
    pub fn watch_board(
        watcher: &ZenohWatcher,
        duration: Option<Duration>,
        every: Duration,
        timeout: Duration,
        truth: Option<[f32; 2]>,
        mut on: impl FnMut(&Observation),
    ) -> WatchSummary {
        let every = every.max(Duration::from_millis(10));
        loop {
            std::thread::sleep(every);
            let at = watcher.elapsed();
            on(&watcher.view().observe(at, timeout, truth));
            if duration.is_some_and(|d| at >= d) {
                break;
            }
        }
        let (frames, decode_errors) = watcher.counts();
        WatchSummary { frames, decode_errors }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::clock::ClockSpec;
    use crate::fault::FaultPlan;
    use crate::node::BoardSpec;
    use crate::sensor::{Frame, FrameSchedule};
    use ncasense_model::NcaConfig;
    use rand::SeedableRng;

    fn setup() -> (NcaModel, Arc<dyn SensorFeed>, GroupConfig) {
        let model = NcaModel::random(NcaConfig::paper_absolute(), 0.2, &mut rand_chacha::ChaCha8Rng::seed_from_u64(3));
        let board = BoardSpec::for_model(&model, 2, 2).unwrap();
        let frame = Frame { readings: vec![0.0, 50.0, 0.0, 10.0], truth: Some([1.0, 2.0]) };
        let feed = Arc::new(FrameSchedule::fixed(2, 2, 1, frame).unwrap());
        let clock = ClockSpec::new(100.0);
        let config =
            GroupConfig { board, clock, timeout: Duration::from_millis(100), faults: FaultPlan::none(), seed: 4 };
        (model, feed, config)
    }

    #[test]
    fn every_driver_reports_at_every_interval_and_counts() {
        let (second, half) = (Duration::from_secs(1), Duration::from_millis(250));
        for driver in [Driver::Sim, Driver::Inproc { threads: Some(2) }] {
            let (model, feed, config) = setup();
            let simulated = matches!(driver, Driver::Sim);
            let mut seen = Vec::new();
            let stats = run_board(model, feed, config, driver, second, half, |o| seen.push(o.clone())).unwrap();
            assert_eq!(seen.len(), 4, "{seen:?}");
            assert!(seen.iter().all(|o| o.error.is_some()), "the truth reaches the observations: {seen:?}");
            assert_eq!(stats.stats.agents, 4);
            assert!(stats.stats.published > 100, "{stats:?}");
            assert_eq!(stats.process_cpu.is_none(), simulated);
            if simulated {
                assert_eq!(stats.wall, second);
            }
        }
    }

    #[test]
    fn boards_past_the_agent_limit_are_refused_before_any_node_is_built() {
        for driver in [Driver::Sim, Driver::Inproc { threads: Some(2) }] {
            let (model, feed, mut config) = setup();
            let e = BoardSpec::for_model(&model, 257, 256).unwrap_err();
            assert!(matches!(e, SwarmError::TooManyAgents { rows: 257, cols: 256, .. }), "{e}");
            assert!(BoardSpec::for_model(&model, 256, 256).is_ok());
            // A board built by hand past the limit is refused by the run too.
            config.board = BoardSpec { rows: 65535, cols: 65535, ..config.board };
            let second = Duration::from_secs(1);
            let e = run_board(model, feed, config, driver, second, second, |_| {}).unwrap_err();
            assert!(matches!(e, SwarmError::TooManyAgents { rows: 65535, cols: 65535, max: MAX_SWARM_AGENTS }), "{e}");
            assert!(e.to_string().contains("4294836225 agents") && e.to_string().contains("65536"), "{e}");
        }
    }

    #[test]
    fn readings_too_large_for_f32_end_in_an_observation_that_names_the_agent_and_tick() {
        let (model, _, config) = setup();
        let frame = Frame { readings: vec![3.4e38; 4], truth: Some([1.0, 2.0]) };
        let feed = Arc::new(FrameSchedule::fixed(2, 2, 1, frame).unwrap());
        let mut seen = Vec::new();
        let (second, half) = (Duration::from_secs(1), Duration::from_millis(250));
        run_board(model, feed, config, Driver::Sim, second, half, |o| seen.push(o.clone())).unwrap();
        let e = seen.iter().find_map(|o| o.check_finite().err()).expect("the state leaves the finite range");
        let left = e.left_finite.expect("the view heard the state that left the finite range");
        assert!(left.heard_at <= e.at, "{e}");
        assert!(e.to_string().contains(&format!("agent {}", left.cell)), "{e}");
        assert!(e.to_string().contains(&format!("tick {}", left.tick)), "{e}");
    }

    #[test]
    fn threads_stay_within_the_agents() {
        assert_eq!(worker_threads(Some(64), 16), 16);
        assert_eq!(worker_threads(Some(0), 16), 1);
        assert_eq!(worker_threads(Some(3), 16), 3);
        assert!((1..=16).contains(&worker_threads(None, 16)));
    }
}

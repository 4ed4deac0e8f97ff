//! Arguments of `ncasense swarm`, and their conversion into the swarm library's settings.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use ncasense_swarm::fault_options::{FaultOptions, PlannedFaults};
use ncasense_swarm::schedule::ScheduledFeed;
use ncasense_swarm::{BoardSpec, CellId, ClockSpec, LinkFaults};

use crate::options::{BoardOptions, PortOptions};
pub use ncasense_swarm::notation::{
    parse_cell, parse_cells, parse_event, parse_freeze, parse_point, parse_restart, CellList,
};

/// How the agents of `swarm run` talk.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum TransportKind {
    /// Threads in this process with channels between them (real time).
    Inproc,
    /// zenoh sessions on loopback TCP, in this process or one process per group (real time).
    Zenoh,
    /// Virtual time: exact and reproducible, as fast as the arithmetic allows.
    Sim,
}

/// Where the agents' readings come from (`--sensor file|twin|port PATH`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SensorKind {
    /// Fixed readings from `--readings` (all zero without it).
    File,
    /// The board twin: objects put down at random placements, one after the other, each held
    /// for `--hold` seconds and sampled at 20 Hz (calibrated grams; `--uncalibrated` for raw).
    Twin,
    /// A live board: frames from a serial port, a pseudo-terminal (`ncasense device
    /// simulate`) or a captured stream, turned into readings as `ncasense live` does.
    Port(String),
}

impl SensorKind {
    /// Parse the one or two values of `--sensor`.
    pub fn parse(values: &[String]) -> Result<SensorKind> {
        match values {
            [] => Ok(SensorKind::File),
            [k] if k == "file" => Ok(SensorKind::File),
            [k] if k == "twin" => Ok(SensorKind::Twin),
            [k] if k == "port" => bail!("--sensor port needs the port's path: --sensor port /dev/ttyACM0"),
            [k, path] if k == "port" => Ok(SensorKind::Port(path.clone())),
            [k, extra] if k == "file" || k == "twin" => bail!("--sensor {k} takes no path (got {extra:?})"),
            [k, ..] => bail!("--sensor {k:?}: accepted values are file, twin, port PATH"),
        }
    }
}

/// Settings every swarm command shares: the model, the board, the clocks, the readings.
#[derive(Args, Clone, Debug)]
pub struct CommonArgs {
    /// Weight file (safetensors, PyTorch names; see `ncasense::model::io`).
    #[arg(long)]
    pub model: PathBuf,
    #[command(flatten)]
    pub board: BoardOptions,
    /// Source of the readings: `file` (`--readings`), `twin` (the board twin), or `port PATH`
    /// (a live board on a serial port, a pseudo-terminal or a captured stream).
    #[arg(long = "sensor", num_args = 1..=2, value_names = ["KIND", "PATH"], default_value = "file")]
    pub sensor_values: Vec<String>,
    #[command(flatten)]
    pub port: PortOptions,
    /// Twin: objects placed one after the other (default: 4), 1..=100000.
    #[arg(long, default_value_t = 4, value_parser = crate::args::count(1, 100_000))]
    pub placements: usize,
    /// Twin: put only this catalogue object down (e.g. `A`, `T`; default: the paper's nine in turn).
    #[arg(long)]
    pub object: Option<String>,
    /// Twin: seed of the twin's board, calibration and placements.
    #[arg(long, default_value_t = 0)]
    pub twin_seed: u64,
    /// Twin: use the uncalibrated readings instead of the calibrated grams.
    #[arg(long)]
    pub uncalibrated: bool,
    /// Readings: one board reading per line (rows*cols numbers, row-major; `#` comments), the
    /// format of `ncasense infer`. Several lines are shown one after the other, each for
    /// `--hold` seconds. Without it every reading is 0.
    #[arg(long)]
    pub readings: Option<PathBuf>,
    /// Seconds each reading line is held (default: the run's duration split evenly).
    #[arg(long)]
    pub hold: Option<f64>,
    /// True centre `X,Y` (board frame, the model's units), one for all readings or one per
    /// reading line, to report the error over time.
    #[arg(long = "truth", value_parser = parse_point, allow_hyphen_values = true)]
    pub truth: Vec<[f32; 2]>,
    /// Nominal ticks per second of every agent's own clock.
    #[arg(long, default_value_t = 20.0)]
    pub rate: f64,
    /// Tick jitter, a fraction of the period in [0, 1).
    #[arg(long, default_value_t = 0.2)]
    pub jitter: f64,
    /// Clock drift between agents, a fraction of the period in [0, 1).
    #[arg(long, default_value_t = 0.05)]
    pub drift: f64,
    /// Probability that a tick applies the update, in (0, 1] (default: the model's).
    #[arg(long)]
    pub fire_rate: Option<f64>,
    /// A neighbour silent for longer than this many milliseconds counts as absent (default:
    /// 5 periods plus twice the injected delay and jitter).
    #[arg(long)]
    pub timeout_ms: Option<f64>,
    /// Seed of every random choice (clock phases, fire draws, faults).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// Faults to inject.
#[derive(Args, Clone, Debug, Default)]
pub struct FaultArgs {
    /// Kill this many agents, chosen at random (seeded), at `--kill-at`.
    #[arg(long, default_value_t = 0)]
    pub kill: usize,
    /// Kill this agent (`ROW:COL`) at `--kill-at`; repeatable.
    #[arg(long = "kill-cell", value_parser = parse_cell)]
    pub kill_cells: Vec<CellId>,
    /// Seconds into the run at which the kills happen (default: half the duration).
    #[arg(long)]
    pub kill_at: Option<f64>,
    /// Probability that a message is lost on a link, in [0, 1].
    #[arg(long, default_value_t = 0.0)]
    pub drop: f64,
    /// Milliseconds of delay added to every delivery.
    #[arg(long, default_value_t = 0.0)]
    pub delay: f64,
    /// Extra delay per delivery, uniform in [0, this many milliseconds].
    #[arg(long, default_value_t = 0.0)]
    pub delay_jitter: f64,
    /// Freeze an agent: `ROW:COL@START+LENGTH` in seconds (it stops ticking and publishing,
    /// then resumes); repeatable.
    #[arg(long = "freeze", value_parser = parse_freeze)]
    pub freezes: Vec<(CellId, f64, f64)>,
    /// Restart an agent from its initial state: `ROW:COL@TIME` in seconds (brings a killed
    /// agent back); repeatable.
    #[arg(long = "restart", value_parser = parse_restart)]
    pub restarts: Vec<(CellId, f64)>,
}

/// How a zenoh session of `swarm agent` or `swarm watch` finds the others.
#[derive(Args, Clone, Debug)]
pub struct ZenohArgs {
    /// zenoh endpoint to listen on, e.g. `tcp/127.0.0.1:7447` (repeatable; default: an
    /// ephemeral loopback port).
    #[arg(long)]
    pub listen: Vec<String>,
    /// zenoh endpoint of another agent, group or watcher to connect to (repeatable).
    #[arg(long)]
    pub connect: Vec<String>,
    /// Enable zenoh's UDP multicast scouting (off by default).
    #[arg(long)]
    pub multicast: bool,
    /// Turn zenoh's gossip scouting off: keep only the links given by --connect.
    #[arg(long)]
    pub no_gossip: bool,
    /// Board name in the zenoh keys.
    #[arg(long, default_value = "board")]
    pub board: String,
}

#[cfg(feature = "zenoh")]
impl ZenohArgs {
    /// The session's options.
    pub fn options(&self) -> ncasense_swarm::transport::zenoh::ZenohOptions {
        let (listen, connect) = (self.listen.clone(), self.connect.clone());
        let (multicast_scouting, gossip) = (self.multicast, !self.no_gossip);
        ncasense_swarm::transport::zenoh::ZenohOptions {
            board: self.board.clone(),
            listen,
            connect,
            multicast_scouting,
            gossip,
        }
    }
}

/// `s` seconds, checked (0..1e9).
pub fn secs(what: &str, s: f64) -> Result<Duration> {
    if !(0.0..1e9).contains(&s) {
        bail!("{what} {s}; accepted range is 0..1e9 seconds");
    }
    Ok(Duration::from_secs_f64(s))
}

fn millis(what: &str, ms: f64) -> Result<Duration> {
    secs(what, ms / 1000.0).with_context(|| format!("{what} is given in milliseconds"))
}

impl CommonArgs {
    /// Where the readings come from.
    pub fn sensor(&self) -> Result<SensorKind> {
        SensorKind::parse(&self.sensor_values)
    }

    /// The fixed frames `--sensor file` or `--sensor twin` asks for (a port has none).
    pub fn scheduled_feed(&self) -> Result<ScheduledFeed> {
        let (hold, flip_rows) = (self.hold()?, self.board.flip_rows);
        match self.sensor()? {
            SensorKind::File => {
                Ok(ScheduledFeed::Lines { readings: self.readings.clone(), truth: self.truth.clone(), hold, flip_rows })
            }
            SensorKind::Twin if self.readings.is_some() || !self.truth.is_empty() => {
                bail!("--sensor twin makes its own readings and truth; drop --readings and --truth")
            }
            SensorKind::Twin => Ok(ScheduledFeed::Twin {
                placements: self.placements,
                object: self.object.clone(),
                twin_seed: self.twin_seed,
                uncalibrated: self.uncalibrated,
                hold,
                flip_rows,
            }),
            SensorKind::Port(path) => bail!("--sensor port {path} reads a live board, not fixed frames"),
        }
    }

    /// The hold time of `--hold`, when given.
    pub fn hold(&self) -> Result<Option<Duration>> {
        self.hold.map(|s| ncasense_swarm::schedule::hold_seconds(s).context("--hold")).transpose()
    }

    /// The clock settings; `model_fire_rate` is used when `--fire-rate` is not given.
    pub fn clock(&self, model_fire_rate: f32) -> Result<ClockSpec> {
        let spec = ClockSpec {
            rate_hz: self.rate,
            jitter: self.jitter,
            drift: self.drift,
            fire_rate: self.fire_rate.unwrap_or(model_fire_rate as f64),
        };
        spec.check().context("--rate, --jitter, --drift or --fire-rate")?;
        Ok(spec)
    }

    /// The neighbour timeout.
    pub fn timeout(&self, clock: &ClockSpec, link: &LinkFaults) -> Result<Duration> {
        match self.timeout_ms {
            Some(ms) if ms > 0.0 => millis("--timeout-ms", ms),
            Some(ms) => bail!("--timeout-ms {ms}; accepted range is > 0"),
            None => Ok(clock.period() * 5 + (link.delay + link.jitter) * 2),
        }
    }
}

impl FaultArgs {
    /// The link faults alone.
    pub fn link(&self) -> Result<LinkFaults> {
        if !(0.0..=1.0).contains(&self.drop) {
            bail!("--drop {}; accepted range is [0, 1]", self.drop);
        }
        Ok(LinkFaults {
            drop: self.drop,
            delay: millis("--delay", self.delay)?,
            jitter: millis("--delay-jitter", self.delay_jitter)?,
        })
    }

    /// The whole plan for `board` and a run of `duration`; random kills are drawn from the
    /// run's `seed`. Returns the plan and the cells it kills.
    pub fn plan(&self, board: &BoardSpec, duration: Duration, seed: u64) -> Result<PlannedFaults> {
        let options = FaultOptions {
            kill: self.kill,
            kill_cells: self.kill_cells.clone(),
            kill_at: self.kill_at.map(|s| secs("--kill-at", s)).transpose()?,
            link: self.link()?,
            freezes: (self.freezes.iter())
                .map(|&(c, from, length)| Ok((c, secs("--freeze start", from)?, secs("--freeze length", length)?)))
                .collect::<Result<_>>()?,
            restarts: self
                .restarts
                .iter()
                .map(|&(c, at)| Ok((c, secs("--restart time", at)?)))
                .collect::<Result<_>>()?,
        };
        options.plan(board, duration, seed).context("fault options")
    }
}

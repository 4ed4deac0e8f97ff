//! The settings of a swarm run as a user gives them (the flags of `ncasense swarm`, clap groups
//! under the `clap` feature), and their checked conversion into the library's types: where the
//! readings come from ([`SensorKind`], [`SwarmSettings::readings`]), the clocks
//! ([`SwarmSettings::clock`]), the neighbour timeout and the whole [`GroupConfig`] with its
//! fault plan ([`SwarmSettings::group_config`]). Every refusal names the flag, the value and
//! the accepted range.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use ncasense_device::session::{BoardOptions, PortOptions, PortOptionsError};

use crate::clock::{ClockError, ClockSpec};
use crate::fault::LinkFaults;
use crate::fault_options::{milliseconds, DurationError, FaultOptions, FaultOptionsError};
use crate::group::GroupConfig;
use crate::message::CellId;
use crate::node::BoardSpec;
use crate::port::{PortError, PortFeed, PortSettings};
use crate::schedule::{hold_seconds, scheduled_frames, FeedBuildError, ScheduleError, ScheduledFeed};
use crate::sensor::SensorFeed;

/// How the agents of a whole-board run talk.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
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

/// Why the settings of a run are refused.
#[derive(Debug, thiserror::Error)]
pub enum SettingsError {
    /// `--sensor port` without a path.
    #[error("--sensor port needs the port's path: --sensor port /dev/ttyACM0")]
    PortWithoutPath,
    /// `--sensor file PATH` or `--sensor twin PATH`.
    #[error("--sensor {kind} takes no path (got {extra:?})")]
    SensorPath {
        /// `file` or `twin`.
        kind: String,
        /// The path given.
        extra: String,
    },
    /// An unknown `--sensor` kind.
    #[error("--sensor {0:?}: accepted values are file, twin, port PATH")]
    SensorKind(String),
    /// The twin with readings or true centres of its own.
    #[error("--sensor twin makes its own readings and truth; drop --readings and --truth")]
    TwinWithReadings,
    /// Fixed frames asked of a live port.
    #[error("--sensor port {0} reads a live board, not fixed frames")]
    PortNotScheduled(String),
    /// A live port with a readings file.
    #[error("--sensor port reads the board; drop --readings")]
    PortWithReadings,
    /// A live port with several true centres.
    #[error("--sensor port takes at most one --truth (the object's centre for the whole run)")]
    PortTruths,
    /// A live port on a transport that is not real time.
    #[error("--sensor port runs in real time: use --transport inproc or zenoh, not sim")]
    PortInVirtualTime,
    /// A live port with one child process per group.
    #[error(
        "--sensor port with --processes: every child would open the port; drop --processes, or run `ncasense swarm \
         agent --sensor port PATH` on the machine wired to the board"
    )]
    PortInProcesses,
    /// The hold time is out of range.
    #[error("--hold")]
    Hold(#[source] ScheduleError),
    /// A clock setting is out of range.
    #[error("--rate, --jitter, --drift or --fire-rate")]
    Clock(#[source] ClockError),
    /// A neighbour timeout of 0 or less.
    #[error("--timeout-ms {0}; accepted range is > 0")]
    Timeout(f64),
    /// A time out of range.
    #[error(transparent)]
    Duration(#[from] DurationError),
    /// A fault setting is out of range.
    #[error(transparent)]
    Faults(#[from] FaultOptionsError),
    /// The fixed frames cannot be built.
    #[error(transparent)]
    Frames(#[from] FeedBuildError),
    /// The port's settings are refused.
    #[error(transparent)]
    PortOptions(#[from] PortOptionsError),
    /// The port cannot feed this board.
    #[error("--sensor port {path}")]
    Port {
        /// The port.
        path: String,
        /// Why.
        #[source]
        source: PortError,
    },
}

impl SensorKind {
    /// Parse the one or two values of `--sensor`.
    pub fn parse(values: &[String]) -> Result<SensorKind, SettingsError> {
        match values {
            [] => Ok(SensorKind::File),
            [k] if k == "file" => Ok(SensorKind::File),
            [k] if k == "twin" => Ok(SensorKind::Twin),
            [k] if k == "port" => Err(SettingsError::PortWithoutPath),
            [k, path] if k == "port" => Ok(SensorKind::Port(path.clone())),
            [k, extra] if k == "file" || k == "twin" => {
                Err(SettingsError::SensorPath { kind: k.clone(), extra: extra.clone() })
            }
            [k, ..] => Err(SettingsError::SensorKind(k.clone())),
        }
    }
}

/// Settings every swarm command shares: the model, the board, the clocks, the readings.
#[derive(Clone, Debug)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct SwarmSettings {
    /// Weight file (safetensors, PyTorch names; see `ncasense::model::io`).
    #[cfg_attr(feature = "clap", arg(long))]
    pub model: PathBuf,
    /// The board's size and row order.
    #[cfg_attr(feature = "clap", command(flatten))]
    pub board: BoardOptions,
    /// Source of the readings: `file` (`--readings`), `twin` (the board twin), or `port PATH`
    /// (a live board on a serial port, a pseudo-terminal or a captured stream).
    #[cfg_attr(
        feature = "clap",
        arg(long = "sensor", num_args = 1..=2, value_names = ["KIND", "PATH"], default_value = "file")
    )]
    pub sensor_values: Vec<String>,
    /// How a port's frames become readings.
    #[cfg_attr(feature = "clap", command(flatten))]
    pub port: PortOptions,
    /// Twin: objects placed one after the other (default: 4), 1..=100000.
    #[cfg_attr(
        feature = "clap",
        arg(long, default_value_t = 4, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=100_000))
    )]
    pub placements: usize,
    /// Twin: put only this catalogue object down (e.g. `A`, `T`; default: the paper's nine in turn).
    #[cfg_attr(feature = "clap", arg(long))]
    pub object: Option<String>,
    /// Twin: seed of the twin's board, calibration and placements.
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 0))]
    pub twin_seed: u64,
    /// Twin: use the uncalibrated readings instead of the calibrated grams.
    #[cfg_attr(feature = "clap", arg(long))]
    pub uncalibrated: bool,
    /// Readings: one board reading per line (rows*cols numbers, row-major; `#` comments), the
    /// format of `ncasense infer`. Several lines are shown one after the other, each for
    /// `--hold` seconds. Without it every reading is 0.
    #[cfg_attr(feature = "clap", arg(long))]
    pub readings: Option<PathBuf>,
    /// Seconds each reading line is held (default: the run's duration split evenly).
    #[cfg_attr(feature = "clap", arg(long))]
    pub hold: Option<f64>,
    /// True centre `X,Y` (board frame, the model's units), one for all readings or one per
    /// reading line, to report the error over time.
    #[cfg_attr(
        feature = "clap",
        arg(long = "truth", value_parser = crate::notation::parse_point, allow_hyphen_values = true)
    )]
    pub truth: Vec<[f32; 2]>,
    /// Nominal ticks per second of every agent's own clock.
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 20.0))]
    pub rate: f64,
    /// Tick jitter, a fraction of the period in [0, 1).
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 0.2))]
    pub jitter: f64,
    /// Clock drift between agents, a fraction of the period in [0, 1).
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 0.05))]
    pub drift: f64,
    /// Probability that a tick applies the update, in (0, 1] (default: the model's).
    #[cfg_attr(feature = "clap", arg(long))]
    pub fire_rate: Option<f64>,
    /// A neighbour silent for longer than this many milliseconds counts as absent (default:
    /// 5 periods plus twice the injected delay and jitter).
    #[cfg_attr(feature = "clap", arg(long))]
    pub timeout_ms: Option<f64>,
    /// Seed of every random choice (clock phases, fire draws, faults).
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 0))]
    pub seed: u64,
}

/// The agents' readings over a run (a schedule of frames, or a live port), and the port behind
/// them, to report its counters.
pub type Readings = (Arc<dyn SensorFeed>, Option<Arc<PortFeed>>);

impl SwarmSettings {
    /// Settings for the model at `model` with the flags' defaults: the paper's 4 x 4 board, all
    /// readings 0, 20 Hz clocks with 0.2 jitter and 0.05 drift, the model's fire rate.
    pub fn new(model: impl Into<PathBuf>) -> Self {
        SwarmSettings {
            model: model.into(),
            board: BoardOptions::default(),
            sensor_values: vec!["file".to_string()],
            port: PortOptions::default(),
            placements: 4,
            object: None,
            twin_seed: 0,
            uncalibrated: false,
            readings: None,
            hold: None,
            truth: Vec::new(),
            rate: 20.0,
            jitter: 0.2,
            drift: 0.05,
            fire_rate: None,
            timeout_ms: None,
            seed: 0,
        }
    }

    /// Where the readings come from.
    pub fn sensor(&self) -> Result<SensorKind, SettingsError> {
        SensorKind::parse(&self.sensor_values)
    }

    /// The fixed frames `--sensor file` or `--sensor twin` asks for (a port has none).
    pub fn scheduled_feed(&self) -> Result<ScheduledFeed, SettingsError> {
        let (hold, flip_rows) = (self.hold()?, self.board.flip_rows);
        match self.sensor()? {
            SensorKind::File => {
                Ok(ScheduledFeed::Lines { readings: self.readings.clone(), truth: self.truth.clone(), hold, flip_rows })
            }
            SensorKind::Twin if self.readings.is_some() || !self.truth.is_empty() => {
                Err(SettingsError::TwinWithReadings)
            }
            SensorKind::Twin => Ok(ScheduledFeed::Twin {
                placements: self.placements,
                object: self.object.clone(),
                twin_seed: self.twin_seed,
                uncalibrated: self.uncalibrated,
                hold,
                flip_rows,
            }),
            SensorKind::Port(path) => Err(SettingsError::PortNotScheduled(path)),
        }
    }

    /// The hold time of `--hold`, when given.
    pub fn hold(&self) -> Result<Option<Duration>, SettingsError> {
        self.hold.map(|s| hold_seconds(s).map_err(SettingsError::Hold)).transpose()
    }

    /// Refuse a live port on a transport that cannot read it: virtual time (`sim`), or one
    /// child process per group (`processes`).
    pub fn check_transport(&self, transport: TransportKind, processes: bool) -> Result<(), SettingsError> {
        let port = matches!(self.sensor()?, SensorKind::Port(_));
        match () {
            _ if port && transport == TransportKind::Sim => Err(SettingsError::PortInVirtualTime),
            _ if port && processes => Err(SettingsError::PortInProcesses),
            _ => Ok(()),
        }
    }

    /// The readings over a run of `duration` on `board`: the fixed frames, or the live port.
    pub fn readings(&self, board: &BoardSpec, duration: Duration) -> Result<Readings, SettingsError> {
        let SensorKind::Port(path) = self.sensor()? else {
            return Ok((Arc::new(scheduled_frames(&self.scheduled_feed()?, board, duration)?), None));
        };
        if self.readings.is_some() {
            return Err(SettingsError::PortWithReadings);
        }
        if self.truth.len() > 1 {
            return Err(SettingsError::PortTruths);
        }
        let (stream, _) = self.port.stream(&path, &self.board)?;
        let settings = PortSettings { stream, flip_rows: self.board.flip_rows, truth: self.truth.first().copied() };
        let port = Arc::new(PortFeed::open(board, settings).map_err(|source| SettingsError::Port { path, source })?);
        Ok((port.clone(), Some(port)))
    }

    /// The clock settings; `model_fire_rate` is used when `--fire-rate` is not given.
    pub fn clock(&self, model_fire_rate: f32) -> Result<ClockSpec, SettingsError> {
        let spec = ClockSpec {
            rate_hz: self.rate,
            jitter: self.jitter,
            drift: self.drift,
            fire_rate: self.fire_rate.unwrap_or(model_fire_rate as f64),
        };
        spec.check().map_err(SettingsError::Clock)?;
        Ok(spec)
    }

    /// The neighbour timeout: `--timeout-ms`, or 5 periods plus twice the link's delay and
    /// jitter.
    pub fn timeout(&self, clock: &ClockSpec, link: &LinkFaults) -> Result<Duration, SettingsError> {
        match self.timeout_ms {
            Some(ms) if ms > 0.0 => Ok(milliseconds("--timeout-ms", ms)?),
            Some(ms) => Err(SettingsError::Timeout(ms)),
            None => Ok(clock.period() * 5 + (link.delay + link.jitter) * 2),
        }
    }

    /// The configuration of a run of `duration` on `board` with `faults` (random kills drawn
    /// from `--seed`), and the cells the plan kills; `model_fire_rate` as for [`Self::clock`].
    pub fn group_config(
        &self,
        board: BoardSpec,
        faults: &FaultOptions,
        duration: Duration,
        model_fire_rate: f32,
    ) -> Result<(GroupConfig, Vec<CellId>), SettingsError> {
        let clock = self.clock(model_fire_rate)?;
        let planned = faults.plan(&board, duration, self.seed)?;
        let timeout = self.timeout(&clock, &planned.plan.link)?;
        Ok((GroupConfig { board, clock, timeout, faults: planned.plan, seed: self.seed }, planned.killed))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ncasense_model::NcaConfig;

    fn board() -> BoardSpec {
        BoardSpec::for_config(&NcaConfig::paper_absolute(), 4, 4)
    }

    fn with_sensor(values: &[&str]) -> SwarmSettings {
        SwarmSettings { sensor_values: values.iter().map(|v| v.to_string()).collect(), ..SwarmSettings::new("m") }
    }

    #[test]
    fn sensor_kinds_parse_and_refuse_by_name() {
        let parse = |v: &[&str]| SensorKind::parse(&v.iter().map(|s| s.to_string()).collect::<Vec<_>>());
        assert_eq!(parse(&[]).unwrap(), SensorKind::File);
        assert_eq!(parse(&["twin"]).unwrap(), SensorKind::Twin);
        assert_eq!(parse(&["port", "/dev/x"]).unwrap(), SensorKind::Port("/dev/x".into()));
        assert!(parse(&["port"]).unwrap_err().to_string().contains("needs the port's path"));
        assert_eq!(parse(&["twin", "x"]).unwrap_err().to_string(), "--sensor twin takes no path (got \"x\")");
        let e = parse(&["serial"]).unwrap_err().to_string();
        assert_eq!(e, "--sensor \"serial\": accepted values are file, twin, port PATH");
        let twin = SwarmSettings { truth: vec![[0.0; 2]], ..with_sensor(&["twin"]) };
        assert!(matches!(twin.scheduled_feed().unwrap_err(), SettingsError::TwinWithReadings));
        let port = with_sensor(&["port", "/dev/x"]);
        assert!(matches!(port.scheduled_feed().unwrap_err(), SettingsError::PortNotScheduled(_)));
        assert!(matches!(port.check_transport(TransportKind::Sim, false), Err(SettingsError::PortInVirtualTime)));
        assert!(matches!(port.check_transport(TransportKind::Zenoh, true), Err(SettingsError::PortInProcesses)));
        assert!(port.check_transport(TransportKind::Inproc, false).is_ok());
        let two = SwarmSettings { truth: vec![[0.0; 2]; 2], ..port };
        assert!(matches!(two.readings(&board(), Duration::ZERO), Err(SettingsError::PortTruths)));
    }

    #[test]
    fn clocks_timeouts_and_faults_are_checked() {
        let s = SwarmSettings::new("m");
        let clock = s.clock(0.5).unwrap();
        assert_eq!((clock.rate_hz, clock.fire_rate), (20.0, 0.5));
        let fast = SwarmSettings { rate: 0.0, ..SwarmSettings::new("m") };
        let e = fast.clock(0.5).unwrap_err();
        assert!(matches!(e, SettingsError::Clock(ClockError::Rate(_))), "{e:?}");
        let link = LinkFaults { delay: Duration::from_millis(10), ..LinkFaults::default() };
        assert_eq!(s.timeout(&clock, &link).unwrap(), Duration::from_millis(250 + 20));
        let zero = SwarmSettings { timeout_ms: Some(0.0), ..SwarmSettings::new("m") };
        assert_eq!(zero.timeout(&clock, &link).unwrap_err().to_string(), "--timeout-ms 0; accepted range is > 0");
        let faults = FaultOptions { kill: 2, delay: 10.0, ..FaultOptions::default() };
        let (config, killed) = s.group_config(board(), &faults, Duration::from_secs(2), 0.5).unwrap();
        assert_eq!((killed.len(), config.timeout), (2, Duration::from_millis(270)));
        let held = SwarmSettings { hold: Some(0.0), ..SwarmSettings::new("m") };
        assert!(held.scheduled_feed().unwrap_err().to_string().starts_with("--hold"));
        let too_many = FaultOptions { kill: 17, ..FaultOptions::default() };
        let e = s.group_config(board(), &too_many, Duration::ZERO, 0.5).unwrap_err().to_string();
        assert_eq!(e, "cannot kill 17 agents of a board of 16");
    }
}

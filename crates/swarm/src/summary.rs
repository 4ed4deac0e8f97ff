//! What a run reports, as values a front end prints: one line per [`Observation`], a run's
//! counters ([`RunSummary`]), a port's counters ([`PortSummary`]), the summary of a run of one
//! process per group ([`ProcessesSummary`]) and of a watcher ([`WatchSummary`]).
//!
//! Every report has a JSON form (serde; numbers rounded to keep lines short) and a text form
//! (computed from the unrounded values). A run's JSON summary is the line `{"summary": ...}`
//! ([`Summary`]); a port's is `{"port": ...}` ([`PortLine`]). Child processes of a multi-process
//! run print their [`RunSummary`] this way and the parent reads it back.

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::group::GroupStats;
use crate::observe::{NonFiniteEstimate, Observation};
use crate::port::PortStatus;
use crate::runtime::RunStats;

/// Round to `digits` decimals.
fn round(v: f64, digits: i32) -> f64 {
    let p = 10f64.powi(digits);
    (v * p).round() / p
}

/// One observation as a JSON line: seconds to 3 decimals, positions to 4 (`null` where unknown).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObservationLine {
    /// Seconds since the start of the run.
    pub t: f64,
    /// Mean estimated x of the agents heard from.
    pub mean_x: Option<f64>,
    /// Mean estimated y.
    pub mean_y: Option<f64>,
    /// Spread of the agents' estimates around the mean.
    pub spread: Option<f64>,
    /// The 90 % radius around the mean from the spread (`null`: the model is uncalibrated).
    #[serde(default)]
    pub radius90: Option<f64>,
    /// Agents whose estimate counts (0 when none).
    pub agents: usize,
    /// Agents publishing (alive, not frozen).
    pub publishing: usize,
    /// Distance of the mean from the true centre, when known.
    pub error: Option<f64>,
}

impl ObservationLine {
    /// The JSON form of `o`; an observation that is not finite is an error naming the time
    /// and the agent and tick at which a state left the finite range (JSON has no NaN).
    pub fn new(o: &Observation) -> Result<Self, NonFiniteEstimate> {
        o.check_finite()?;
        let r4 = |v: f32| round(v as f64, 4);
        Ok(ObservationLine {
            t: round(o.at.as_secs_f64(), 3),
            mean_x: o.estimate.map(|e| r4(e.mean[0])),
            mean_y: o.estimate.map(|e| r4(e.mean[1])),
            spread: o.estimate.map(|e| r4(e.spread)),
            radius90: o.estimate.and_then(|e| e.radius90).map(r4),
            agents: o.estimate.map_or(0, |e| e.agents),
            publishing: o.publishing,
            error: o.error.map(r4),
        })
    }
}

/// The text form of `o` on a board of `total` agents: time, mean, spread, the 90 % radius when
/// the model is calibrated, agents heard and, when the truth is known, the error.
pub fn observation_text(o: &Observation, total: usize) -> String {
    let t = o.at.as_secs_f64();
    match o.estimate {
        Some(e) => {
            let err = o.error.map_or(String::new(), |v| format!("  error {v:8.3}"));
            let radius = e.radius90.map_or(String::new(), |r| format!("  radius90 {r:8.3}"));
            format!(
                "t {t:7.2} s  mean ({:9.3}, {:9.3})  spread {:8.3}{radius}  agents {:>4}/{total}{err}",
                e.mean[0], e.mean[1], e.spread, e.agents
            )
        }
        None => format!("t {t:7.2} s  no agent heard from  ({} publishing)", o.publishing),
    }
}

/// The JSON line `{"summary": ...}` that ends a run's report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary<T> {
    /// The summary.
    pub summary: T,
}

impl<T> Summary<T> {
    /// Whether `line` looks like a summary line (without parsing it).
    pub fn is_summary_line(line: &str) -> bool {
        line.starts_with("{\"summary\"")
    }
}

/// A run's counters and resource use (rates to 3 decimals, CPU shares to 6).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// The counters of all the run's groups added up (their fields stand at the top level of
    /// the JSON object).
    #[serde(flatten)]
    pub counters: GroupStats,
    /// Wall seconds from start to stop.
    pub wall_s: f64,
    /// Messages published per agent per second.
    pub messages_per_agent_s: f64,
    /// Deliveries per agent per second.
    pub deliveries_per_agent_s: f64,
    /// Share of a core per agent, whole process.
    pub cpu_per_agent: Option<f64>,
    /// Share of a core per agent, the agents' worker threads alone.
    pub worker_cpu_per_agent: Option<f64>,
}

impl RunSummary {
    /// The JSON form of `s`.
    pub fn new(s: &RunStats) -> Self {
        RunSummary {
            counters: s.stats,
            wall_s: round(s.wall.as_secs_f64(), 3),
            messages_per_agent_s: round(s.messages_per_agent_per_second(), 3),
            deliveries_per_agent_s: round(s.deliveries_per_agent_per_second(), 3),
            cpu_per_agent: s.cpu_per_agent().map(|v| round(v, 6)),
            worker_cpu_per_agent: s.worker_cpu_per_agent().map(|v| round(v, 6)),
        }
    }
}

/// The text form of a run's counters: two lines, three when the CPU time is known.
pub fn run_stats_text(s: &RunStats) -> String {
    let g = &s.stats;
    let mut text = format!(
        "agents {}  wall {:.2} s  ticks {} (updates {})  published {} ({:.1}/agent/s)  delivered {} ({:.1}/agent/s)\n\
         frames {}  decode errors {}  dropped {}  refused {}  to dead agents {}  restarts {}  publish errors {}",
        g.agents,
        s.wall.as_secs_f64(),
        g.ticks,
        g.updates,
        g.published,
        s.messages_per_agent_per_second(),
        g.delivered,
        s.deliveries_per_agent_per_second(),
        g.frames,
        g.decode_errors,
        g.dropped,
        g.refused,
        g.to_dead,
        g.restarts,
        g.publish_errors
    );
    if let Some(c) = s.cpu_per_agent() {
        let workers =
            s.worker_cpu_per_agent().map_or(String::new(), |w| format!(", {:.4} % in the agents' threads", w * 100.0));
        text.push_str(&format!("\nCPU per agent {:.4} % of a core (process){workers}", c * 100.0));
    }
    text
}

/// A port feed's counters.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PortSummary {
    /// Frames read.
    pub frames: u64,
    /// Frames averaged for the baseline.
    pub baseline_frames: u64,
    /// Frames handed to the agents.
    pub applied: u64,
    /// Damaged or unreadable blocks.
    pub bad_blocks: u64,
    /// Blocks of another size than the board's.
    pub wrong_size: u64,
    /// Readings the board flagged.
    pub flagged: u64,
    /// Times the port was (re)opened.
    pub connects: u64,
}

impl PortSummary {
    /// The counters of `s`.
    pub fn new(s: &PortStatus) -> Self {
        let st = &s.stream;
        PortSummary {
            frames: st.frames,
            baseline_frames: st.baseline_frames,
            applied: s.applied,
            bad_blocks: s.bad_blocks(),
            wrong_size: st.wrong_size,
            flagged: st.flagged,
            connects: st.connects,
        }
    }
}

impl fmt::Display for PortSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "port: {} frames ({} for the baseline, {} applied), {} bad blocks ({} of another size), {} flagged \
             readings, {} connects",
            self.frames,
            self.baseline_frames,
            self.applied,
            self.bad_blocks,
            self.wrong_size,
            self.flagged,
            self.connects
        )
    }
}

/// The JSON line `{"port": ...}`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PortLine {
    /// The counters.
    pub port: PortSummary,
}

/// The summary of a run of one process per group: the children's own summaries added up, and
/// what the parent's watcher heard.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProcessesSummary {
    /// Processes started (one per group; a restart does not count again).
    pub processes: usize,
    /// Processes of which at least one life printed its summary.
    pub processes_reporting: usize,
    /// Agents in the summaries.
    pub agents_reporting: u64,
    /// Messages published.
    pub published: u64,
    /// Messages delivered.
    pub delivered: u64,
    /// Deliveries lost to the link faults.
    pub dropped: u64,
    /// Frames that failed to decode in the children.
    pub decode_errors: u64,
    /// Messages published per agent per second (weighted by each summary's agents).
    pub messages_per_agent_s: f64,
    /// Share of a core per agent (the children's process CPU, weighted by agents).
    pub cpu_per_agent: f64,
    /// Frames the watcher received.
    pub watcher_frames: u64,
    /// Frames the watcher could not decode.
    pub watcher_decode_errors: u64,
}

impl ProcessesSummary {
    /// Add up `lives[k]`, the summaries of the successive lives of process `k`; `watcher` is
    /// the watcher's (frames, decode errors).
    pub fn new(lives: &[Vec<RunSummary>], watcher: (u64, u64)) -> Self {
        let all: Vec<&RunSummary> = lives.iter().flatten().collect();
        let mut total = GroupStats::default();
        all.iter().for_each(|s| total.add(&s.counters));
        let agents = total.agents;
        let per_agent = |v: f64| if agents > 0 { v / agents as f64 } else { 0.0 };
        let cpu_cores: f64 = all.iter().filter_map(|s| Some(s.cpu_per_agent? * s.counters.agents as f64)).sum();
        let msgs: f64 = all.iter().map(|s| s.messages_per_agent_s * s.counters.agents as f64).sum();
        ProcessesSummary {
            processes: lives.len(),
            processes_reporting: lives.iter().filter(|l| !l.is_empty()).count(),
            agents_reporting: agents,
            published: total.published,
            delivered: total.delivered,
            dropped: total.dropped,
            decode_errors: total.decode_errors,
            messages_per_agent_s: per_agent(msgs),
            cpu_per_agent: per_agent(cpu_cores),
            watcher_frames: watcher.0,
            watcher_decode_errors: watcher.1,
        }
    }
}

impl fmt::Display for ProcessesSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "processes {} ({} reported)  agents reporting {}  published {}  delivered {}  dropped {}  decode errors {}",
            self.processes,
            self.processes_reporting,
            self.agents_reporting,
            self.published,
            self.delivered,
            self.dropped,
            self.decode_errors
        )?;
        write!(
            f,
            "messages {:.1}/agent/s  CPU per agent {:.3} % of a core (agent processes)  watcher heard {} frames ({} bad)",
            self.messages_per_agent_s,
            self.cpu_per_agent * 100.0,
            self.watcher_frames,
            self.watcher_decode_errors
        )
    }
}

/// What a watcher heard.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct WatchSummary {
    /// Frames received.
    pub frames: u64,
    /// Frames that failed to decode.
    pub decode_errors: u64,
}

impl fmt::Display for WatchSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "frames {}  decode errors {}", self.frames, self.decode_errors)
    }
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use super::*;
    use crate::observe::BoardEstimate;

    fn observation(error: Option<[f32; 2]>) -> Observation {
        let e = BoardEstimate { mean: [1.234_56, -2.0], spread: 0.5, agents: 15, radius90: None };
        Observation::new(Duration::from_millis(1500), Some(e), error, 16)
    }

    #[test]
    fn observations_round_in_json_but_not_in_text() {
        let o = observation(Some([1.234_56, 1.0]));
        let line = serde_json::to_string(&ObservationLine::new(&o).unwrap()).unwrap();
        assert_eq!(
            line,
            r#"{"t":1.5,"mean_x":1.2346,"mean_y":-2.0,"spread":0.5,"radius90":null,"agents":15,"publishing":16,"error":3.0}"#
        );
        assert_eq!(
            observation_text(&o, 16),
            "t    1.50 s  mean (    1.235,    -2.000)  spread    0.500  agents   15/16  error    3.000"
        );
        let silent = Observation::new(Duration::from_secs(2), None, Some([0.0, 0.0]), 3);
        assert_eq!(observation_text(&silent, 16), "t    2.00 s  no agent heard from  (3 publishing)");
        let line = ObservationLine::new(&silent).unwrap();
        assert_eq!((line.mean_x, line.agents, line.error), (None, 0, None));
    }

    #[test]
    fn a_non_finite_observation_has_no_json_line() {
        for mean in [[f32::NAN, 0.0], [0.0, f32::INFINITY]] {
            let e = BoardEstimate { mean, spread: 0.0, agents: 2, radius90: None };
            let o = Observation::new(Duration::from_millis(250), Some(e), None, 2);
            let err = ObservationLine::new(&o).unwrap_err();
            assert!(err.to_string().contains("t = 0.250 s is not a finite number"), "{err}");
        }
        let e = BoardEstimate { mean: [3.0e38, 0.0], spread: 0.0, agents: 2, radius90: None };
        let far = Observation::new(Duration::from_secs(1), Some(e), Some([-3.0e38, 0.0]), 2);
        assert!(far.error.is_some_and(f32::is_infinite));
        assert!(ObservationLine::new(&far).is_err(), "an infinite error is refused too");
    }

    fn stats(agents: u64, published: u64, cpu: Option<Duration>) -> RunStats {
        let stats = GroupStats { agents, published, delivered: 2 * published, ..GroupStats::default() };
        RunStats { stats, wall: Duration::from_secs(2), process_cpu: cpu, worker_cpu: None }
    }

    #[test]
    fn a_run_summary_survives_its_json_line() {
        let s = stats(4, 100, Some(Duration::from_millis(80)));
        let summary = RunSummary::new(&s);
        assert_eq!(summary.messages_per_agent_s, 12.5);
        assert_eq!(summary.cpu_per_agent, Some(0.01));
        let line = serde_json::to_string(&Summary { summary: summary.clone() }).unwrap();
        assert!(Summary::<RunSummary>::is_summary_line(&line), "{line}");
        assert!(line.starts_with(r#"{"summary":{"agents":4,"ticks":0,"#), "counters at the top level: {line}");
        assert!(line.contains(r#""delivered":200,"#), "{line}");
        let back: Summary<RunSummary> = serde_json::from_str(&line).unwrap();
        assert_eq!(back.summary, summary);
        let text = run_stats_text(&s);
        assert_eq!(text.lines().count(), 3, "{text}");
        assert!(text.starts_with("agents 4  wall 2.00 s  ticks 0 (updates 0)  published 100 (12.5/agent/s)"), "{text}");
        assert!(text.ends_with("CPU per agent 1.0000 % of a core (process)"), "{text}");
        assert_eq!(run_stats_text(&stats(4, 100, None)).lines().count(), 2);
    }

    #[test]
    fn the_processes_summary_weights_by_agents() {
        let one = |agents, published, rate, cpu| RunSummary {
            counters: GroupStats { agents, published, ..GroupStats::default() },
            messages_per_agent_s: rate,
            cpu_per_agent: cpu,
            ..RunSummary::default()
        };
        // Process 0 lived twice (a restart), process 1 never reported.
        let lives =
            vec![vec![one(1, 10, 20.0, Some(0.02)), one(1, 5, 10.0, None)], vec![], vec![one(2, 40, 20.0, None)]];
        let s = ProcessesSummary::new(&lives, (7, 1));
        assert_eq!((s.processes, s.processes_reporting, s.agents_reporting, s.published), (3, 2, 4, 55));
        assert!((s.messages_per_agent_s - 17.5).abs() < 1e-12);
        assert!((s.cpu_per_agent - 0.005).abs() < 1e-12);
        let text = s.to_string();
        assert!(text.starts_with("processes 3 (2 reported)  agents reporting 4  published 55"), "{text}");
        assert!(text.ends_with("watcher heard 7 frames (1 bad)"), "{text}");
        let empty = ProcessesSummary::new(&[vec![]], (0, 0));
        assert_eq!((empty.messages_per_agent_s, empty.cpu_per_agent), (0.0, 0.0));
    }
}

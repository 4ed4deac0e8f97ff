//! One operating-system process per group of agents, and the supervisor that runs them.
//!
//! The supervisor does not know which program its children run: the front end hands it a
//! launcher that builds the [`Command`] of process `k` for a [`Launch`] (how long to run, and
//! whether to wait for the go line). The children speak a small line protocol on their
//! standard streams:
//!
//! 1. when ready (model loaded, session open) a child waiting for the go line prints
//!    `{"ready":N}` ([`ReadyLine`], N its agents) and reads one line from its standard input
//!    ([`announce_ready`] is the child's half); the supervisor starts every process, waits
//!    until each is ready, then sends every one the go line, so that the fault times of all
//!    processes count from the same moment;
//! 2. the last line a child prints is its `{"summary": ...}` ([`RunSummary`]), which the
//!    supervisor collects when the child ends ([`Supervisor::finish`]).
//!
//! An agent that has a process to itself dies with it: a kill of such an agent kills the
//! process and a restart starts a fresh one, which rejoins from its initial state
//! ([`split_faults`]); every other fault is the child's own to apply. Children still running
//! when the supervisor is dropped (an error, an interrupted run) are killed.

use std::io::{self, BufRead, BufReader, Read, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::clock::ClockSpec;
use crate::fault::{FaultKind, FaultPlan};
use crate::message::CellId;
use crate::schedule::ScheduledFeed;
use crate::summary::{RunSummary, Summary};

/// Everything a child process (a group of agents over zenoh) runs with, handed to it as one
/// JSON value (`ncasense swarm process --settings-json`), so that no front end rebuilds a
/// command line flag by flag.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChildSettings {
    /// The model's weight file.
    pub model: PathBuf,
    /// Board rows.
    pub rows: usize,
    /// Board columns.
    pub cols: usize,
    /// The child's agents.
    pub cells: Vec<CellId>,
    /// Every agent's clock.
    pub clock: ClockSpec,
    /// A neighbour silent for longer counts as absent.
    pub timeout: Duration,
    /// The child's own faults (explicit cells and times, see [`split_faults`]).
    pub faults: FaultPlan,
    /// Seed of the child's random choices.
    pub seed: u64,
    /// The readings, rebuilt by the child for its `duration`.
    pub feed: ScheduledFeed,
    /// Board name in the zenoh keys.
    pub board: String,
    /// zenoh endpoints to listen on.
    pub listen: Vec<String>,
    /// zenoh endpoints to connect to.
    pub connect: Vec<String>,
    /// zenoh gossip scouting.
    pub gossip: bool,
    /// How long it runs, and whether it waits for the go line first.
    pub launch: Launch,
}

/// How a child process is to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Launch {
    /// How long it runs once started.
    pub duration: Duration,
    /// Whether it announces that it is ready and waits for the go line before starting its
    /// clock (the first start); a restarted process starts at once.
    pub wait_for_go: bool,
}

/// `{"ready": N}`: a child is ready with N agents and waits for the go line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ReadyLine {
    /// Agents of the child.
    pub ready: usize,
}

/// The child's half of the start protocol: print `{"ready":agents}` on `out`, flush it, and
/// wait for one line on `input`.
pub fn announce_ready(agents: usize, out: &mut impl Write, input: &mut impl BufRead) -> io::Result<()> {
    let line = serde_json::to_string(&ReadyLine { ready: agents }).map_err(io::Error::other)?;
    writeln!(out, "{line}")?;
    out.flush()?;
    let mut go = String::new();
    input.read_line(&mut go)?;
    Ok(())
}

/// What the supervisor does to a whole process.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ProcessFault {
    /// Kill the process.
    Kill,
    /// End the process (if it still runs) and start a fresh one for the rest of the run.
    Restart,
}

/// A fault the supervisor applies to a process at a time of the run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ProcessEvent {
    /// Time since the go line.
    pub at: Duration,
    /// Index of the process (of its group).
    pub process: usize,
    /// What happens.
    pub fault: ProcessFault,
}

/// A fault plan split between the processes and their supervisor.
#[derive(Clone, Debug, PartialEq)]
pub struct ProcessFaults {
    /// Each process's own plan (the run's link faults and the events of its cells).
    pub own: Vec<FaultPlan>,
    /// The kills and restarts of agents alone in their process, in time order.
    pub supervisor: Vec<ProcessEvent>,
}

/// Split `plan` over `groups` (one process each): the kill or restart of an agent alone in its
/// process becomes the supervisor's, every other event stays with the process of its cell.
pub fn split_faults(plan: &FaultPlan, groups: &[Vec<CellId>]) -> ProcessFaults {
    let mut supervisor = Vec::new();
    let own = groups
        .iter()
        .enumerate()
        .map(|(process, cells)| {
            let mut own = FaultPlan { link: plan.link, ..FaultPlan::none() };
            for e in plan.events.iter().filter(|e| cells.contains(&e.cell)) {
                match e.kind {
                    FaultKind::Kill if cells.len() == 1 => {
                        supervisor.push(ProcessEvent { at: e.at, process, fault: ProcessFault::Kill })
                    }
                    FaultKind::Restart if cells.len() == 1 => {
                        supervisor.push(ProcessEvent { at: e.at, process, fault: ProcessFault::Restart })
                    }
                    _ => own.events.push(*e),
                }
            }
            own
        })
        .collect();
    supervisor.sort_by_key(|e| e.at);
    ProcessFaults { own, supervisor }
}

/// Why the processes cannot run.
#[derive(Debug, thiserror::Error)]
pub enum ProcessError {
    /// A child could not be started.
    #[error("starting process {process} ({command}): {source}")]
    Spawn {
        /// Index of the process.
        process: usize,
        /// The command, as Rust's `Debug` writes it.
        command: String,
        /// The operating system's reason.
        source: io::Error,
    },
    /// A child ended before it printed its ready line.
    #[error("agent process {process} exited before it was ready: {command}")]
    NotReady {
        /// Index of the process.
        process: usize,
        /// The command.
        command: String,
    },
    /// Reading from or writing to a child failed.
    #[error("agent process {process}: {source}")]
    Io {
        /// Index of the process.
        process: usize,
        /// The operating system's reason.
        source: io::Error,
    },
}

/// One group's process over its lives.
struct AgentProcess {
    child: Option<Child>,
    stdout: Option<BufReader<ChildStdout>>,
    command: String,
    /// Summaries of the finished lives.
    lives: Vec<RunSummary>,
}

impl AgentProcess {
    fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// Wait for the child until `deadline`, then kill it; keep its summary if it printed one.
    fn finish(&mut self, deadline: Instant) {
        let Some(mut child) = self.child.take() else { return };
        loop {
            match child.try_wait() {
                Ok(Some(_)) => break,
                Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(20)),
                _ => {
                    let _ = child.kill();
                    let _ = child.wait();
                    break;
                }
            }
        }
        let mut out = String::new();
        if let Some(mut s) = self.stdout.take() {
            let _ = s.read_to_string(&mut out);
        }
        if let Some(line) = out.lines().rev().find(|l| Summary::<RunSummary>::is_summary_line(l)) {
            if let Ok(s) = serde_json::from_str::<Summary<RunSummary>>(line) {
                self.lives.push(s.summary);
            }
        }
    }
}

impl Drop for AgentProcess {
    fn drop(&mut self) {
        self.kill();
    }
}

/// The processes of a run; see the module docs.
pub struct Supervisor<L: FnMut(usize, &Launch) -> Command> {
    launch: L,
    processes: Vec<AgentProcess>,
}

impl<L: FnMut(usize, &Launch) -> Command> Supervisor<L> {
    /// Start `n` processes for a run of `duration`, wait until every one is ready, then send
    /// each the go line. `launch(k, launch)` builds the command of process `k`.
    pub fn start(n: usize, duration: Duration, launch: L) -> Result<Self, ProcessError> {
        let mut s = Supervisor { launch, processes: Vec::with_capacity(n) };
        let first = Launch { duration, wait_for_go: true };
        for k in 0..n {
            let p = s.spawn(k, &first)?;
            s.processes.push(p);
        }
        for (k, p) in s.processes.iter_mut().enumerate() {
            let out =
                p.stdout.as_mut().ok_or_else(|| ProcessError::NotReady { process: k, command: p.command.clone() })?;
            let mut line = String::new();
            loop {
                line.clear();
                if out.read_line(&mut line).map_err(|source| ProcessError::Io { process: k, source })? == 0 {
                    return Err(ProcessError::NotReady { process: k, command: p.command.clone() });
                }
                if line.starts_with("{\"ready\"") {
                    break;
                }
            }
        }
        for (k, p) in s.processes.iter_mut().enumerate() {
            let io = |source| ProcessError::Io { process: k, source };
            let stdin = p.child.as_mut().and_then(|c| c.stdin.as_mut());
            let stdin = stdin.ok_or_else(|| io(io::Error::other("no standard input")))?;
            stdin.write_all(b"go\n").map_err(io)?;
            stdin.flush().map_err(io)?;
        }
        Ok(s)
    }

    fn spawn(&mut self, k: usize, launch: &Launch) -> Result<AgentProcess, ProcessError> {
        let mut command = (self.launch)(k, launch);
        command.stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::inherit());
        let text = format!("{command:?}");
        let mut child =
            command.spawn().map_err(|source| ProcessError::Spawn { process: k, command: text.clone(), source })?;
        let stdout = child.stdout.take().map(BufReader::new);
        Ok(AgentProcess { child: Some(child), stdout, command: text, lives: Vec::new() })
    }

    /// Processes of the run.
    pub fn len(&self) -> usize {
        self.processes.len()
    }

    /// Whether the run has no process.
    pub fn is_empty(&self) -> bool {
        self.processes.is_empty()
    }

    /// Apply one fault to a process; `left` is the time left in the run (a restarted process
    /// runs that long). An index past the processes is ignored.
    pub fn apply(&mut self, fault: ProcessFault, process: usize, left: Duration) -> Result<(), ProcessError> {
        let Some(p) = self.processes.get_mut(process) else { return Ok(()) };
        match fault {
            ProcessFault::Kill => p.kill(),
            ProcessFault::Restart => {
                p.finish(Instant::now());
                // The new process boots while the others run, as a real restart would.
                let mut fresh = self.spawn(process, &Launch { duration: left, wait_for_go: false })?;
                let p = &mut self.processes[process];
                p.child = fresh.child.take();
                p.stdout = fresh.stdout.take();
                p.command = std::mem::take(&mut fresh.command);
            }
        }
        Ok(())
    }

    /// Run for `duration` from now (the go line): apply `events` at their times and call
    /// `report(t)` every `every` (at least 10 ms) and at the end, `t` the time since the start.
    pub fn run(
        &mut self,
        events: &[ProcessEvent],
        duration: Duration,
        every: Duration,
        mut report: impl FnMut(Duration),
    ) -> Result<(), ProcessError> {
        let every = every.max(Duration::from_millis(10));
        let start = Instant::now();
        let mut next_report = every.min(duration);
        let mut pending = events.iter().peekable();
        loop {
            let now = start.elapsed();
            while let Some(e) = pending.next_if(|e| e.at <= now) {
                self.apply(e.fault, e.process, duration.saturating_sub(now))?;
            }
            if now >= next_report {
                report(now);
                if next_report >= duration {
                    return Ok(());
                }
                next_report = (next_report + every).min(duration);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Wait up to `grace` for every process to end (then kill it) and return the summaries of
    /// each process's lives, in process order.
    pub fn finish(mut self, grace: Duration) -> Vec<Vec<RunSummary>> {
        let deadline = Instant::now() + grace;
        self.processes
            .iter_mut()
            .map(|p| {
                p.finish(deadline);
                std::mem::take(&mut p.lives)
            })
            .collect()
    }
}

#[cfg(all(test, unix))]
mod tests {
    use super::*;
    use crate::fault::FaultEvent;
    use crate::group::GroupStats;

    /// A child that speaks the protocol: ready line (when asked), sleep, summary with its
    /// number of agents = its process index + 1 and `published` = its run's milliseconds.
    fn launcher(k: usize, l: &Launch) -> Command {
        let summary = Summary {
            summary: RunSummary {
                counters: GroupStats {
                    agents: k as u64 + 1,
                    published: l.duration.as_millis() as u64,
                    ..Default::default()
                },
                ..Default::default()
            },
        };
        let line = serde_json::to_string(&summary).unwrap();
        let wait = if l.wait_for_go { r#"echo '{"ready":1}'; read go;"# } else { "" };
        let mut c = Command::new("sh");
        c.arg("-c").arg(format!("{wait} sleep {}; echo '{line}'", l.duration.as_secs_f64()));
        c
    }

    #[test]
    fn children_report_and_killed_ones_stay_silent() {
        let run = Duration::from_millis(300);
        let mut s = Supervisor::start(3, run, launcher).unwrap();
        assert_eq!(s.len(), 3);
        let kill = [ProcessEvent { at: Duration::from_millis(50), process: 1, fault: ProcessFault::Kill }];
        let mut reports = Vec::new();
        s.run(&kill, run, Duration::from_millis(100), |t| reports.push(t)).unwrap();
        assert_eq!(reports.len(), 3, "{reports:?}");
        assert!(reports[2] >= run);
        let lives = s.finish(Duration::from_secs(10));
        let agents: Vec<Vec<u64>> = lives.iter().map(|l| l.iter().map(|s| s.counters.agents).collect()).collect();
        assert_eq!(agents, vec![vec![1], vec![], vec![3]]);
    }

    #[test]
    fn a_restarted_child_runs_for_the_rest_of_the_run() {
        let run = Duration::from_millis(400);
        let mut s = Supervisor::start(1, run, launcher).unwrap();
        let restart = [ProcessEvent { at: Duration::from_millis(100), process: 0, fault: ProcessFault::Restart }];
        s.run(&restart, run, run, |_| {}).unwrap();
        let lives = s.finish(Duration::from_secs(10));
        // The first life was ended by the restart; the second ran for what was left.
        assert_eq!(lives[0].len(), 1, "{lives:?}");
        let left = lives[0][0].counters.published;
        assert!((200..=300).contains(&left), "{left} ms");
    }

    #[test]
    fn a_child_that_dies_before_it_is_ready_is_reported() {
        let err = Supervisor::start(2, Duration::ZERO, |k, _: &Launch| {
            let mut c = Command::new("sh");
            c.arg("-c").arg(if k == 0 { r#"echo '{"ready":1}'; read go"# } else { "exit 3" });
            c
        })
        .err()
        .expect("process 1 never gets ready");
        assert!(matches!(err, ProcessError::NotReady { process: 1, .. }), "{err}");
        let missing = Supervisor::start(1, Duration::ZERO, |_, _: &Launch| Command::new("/nonexistent/agent")).err();
        assert!(missing.unwrap().to_string().contains("/nonexistent/agent"));
    }

    #[test]
    fn the_ready_line_is_what_the_supervisor_waits_for() {
        let mut out = Vec::new();
        announce_ready(4, &mut out, &mut &b"go\n"[..]).unwrap();
        assert_eq!(String::from_utf8(out).unwrap(), "{\"ready\":4}\n");
    }

    #[test]
    fn lone_agents_die_with_their_process() {
        let (a, b, c) = (CellId::new(0, 0), CellId::new(0, 1), CellId::new(1, 0));
        let s = Duration::from_secs;
        let plan = FaultPlan::none()
            .with(s(2), a, FaultKind::Restart)
            .with(s(1), a, FaultKind::Kill)
            .with(s(1), b, FaultKind::Kill)
            .with(s(3), c, FaultKind::Freeze);
        let split = split_faults(&plan, &[vec![a], vec![b, c]]);
        assert_eq!(
            split.supervisor,
            vec![
                ProcessEvent { at: s(1), process: 0, fault: ProcessFault::Kill },
                ProcessEvent { at: s(2), process: 0, fault: ProcessFault::Restart },
            ]
        );
        assert!(split.own[0].events.is_empty());
        assert_eq!(
            split.own[1].events,
            vec![
                FaultEvent { at: s(1), cell: b, kind: FaultKind::Kill },
                FaultEvent { at: s(3), cell: c, kind: FaultKind::Freeze }
            ]
        );
    }
}

#[cfg(test)]
mod settings_tests {
    use super::*;
    use crate::fault::{FaultEvent, LinkFaults};

    #[test]
    fn child_settings_survive_their_json_and_refuse_unknown_keys() {
        let ms = Duration::from_millis;
        let settings = ChildSettings {
            model: PathBuf::from("m.safetensors"),
            rows: 4,
            cols: 4,
            cells: vec![CellId::new(0, 1), CellId::new(3, 3)],
            clock: ClockSpec { rate_hz: 20.0, jitter: 0.2, drift: 0.05, fire_rate: 0.8 },
            timeout: ms(275),
            faults: FaultPlan {
                events: vec![FaultEvent { at: ms(1500), cell: CellId::new(0, 1), kind: FaultKind::Freeze }],
                link: LinkFaults { drop: 0.25, delay: ms(3), jitter: ms(1) },
            },
            seed: 9,
            feed: ScheduledFeed::Twin {
                placements: 3,
                object: Some("T".into()),
                twin_seed: 2,
                uncalibrated: true,
                hold: Some(ms(700)),
                flip_rows: true,
            },
            board: "b".into(),
            listen: vec!["tcp/127.0.0.1:7447".into()],
            connect: vec![],
            gossip: false,
            launch: Launch { duration: Duration::from_secs(4), wait_for_go: true },
        };
        let json = serde_json::to_string(&settings).unwrap();
        assert_eq!(serde_json::from_str::<ChildSettings>(&json).unwrap(), settings);
        let misspelt = json.replacen("\"seed\"", "\"sead\"", 1);
        let e = serde_json::from_str::<ChildSettings>(&misspelt).unwrap_err();
        assert!(e.to_string().contains("sead"), "{e}");
    }
}

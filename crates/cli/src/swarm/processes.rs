//! `swarm run --transport zenoh --processes`: one child process (`ncasense swarm agent`) per
//! group of agents, all peers of one zenoh mesh on loopback TCP, and a watcher session in this
//! process that reports the board. A kill of an agent that has a process to itself kills that
//! process; restarting such an agent starts a fresh process (it rejoins from its initial
//! state). Other faults are handed to the children as explicit events.

use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use ncasense_swarm::transport::zenoh::{ZenohOptions, ZenohWatcher};
use ncasense_swarm::{CellId, FaultKind, FaultPlan, GroupConfig, Observation, SensorFeed};

use super::report::{print_json, RunSummary, Summary};
use super::{feed, print_observation, CommonArgs, FaultArgs, RunArgs};

struct Member {
    args: Vec<String>,
    child: Option<Child>,
    stdout: Option<BufReader<ChildStdout>>,
    /// Summaries of the finished lives of this group's processes.
    summaries: Vec<RunSummary>,
}

fn common_args(c: &CommonArgs, seed: u64, timeout: Duration) -> Vec<String> {
    let mut v = vec![
        "--model".to_string(),
        c.model.display().to_string(),
        "--rows".into(),
        c.board.rows.to_string(),
        "--cols".into(),
        c.board.cols.to_string(),
        "--rate".into(),
        c.rate.to_string(),
        "--jitter".into(),
        c.jitter.to_string(),
        "--drift".into(),
        c.drift.to_string(),
        "--timeout-ms".into(),
        (timeout.as_secs_f64() * 1000.0).to_string(),
        "--seed".into(),
        seed.to_string(),
    ];
    if c.sensor().ok() == Some(super::SensorKind::Twin) {
        v.extend(["--sensor".into(), "twin".into(), "--placements".into(), c.placements.to_string()]);
        v.extend(["--twin-seed".into(), c.twin_seed.to_string()]);
    }
    if let Some(o) = &c.object {
        v.extend(["--object".into(), o.clone()]);
    }
    if c.uncalibrated {
        v.push("--uncalibrated".into());
    }
    if c.board.flip_rows {
        v.push("--flip-rows".into());
    }
    if let Some(f) = c.fire_rate {
        v.extend(["--fire-rate".into(), f.to_string()]);
    }
    if let Some(p) = &c.readings {
        v.extend(["--readings".into(), p.display().to_string()]);
    }
    if let Some(h) = c.hold {
        v.extend(["--hold".into(), h.to_string()]);
    }
    for t in &c.truth {
        v.extend(["--truth".into(), format!("{},{}", t[0], t[1])]);
    }
    v
}

/// Start a child; with `wait`, it prepares itself and waits for the go line (see
/// `--wait-for-go`), otherwise it starts as soon as it is ready.
fn spawn(exe: &std::path::Path, m: &mut Member, wait: bool) -> Result<()> {
    let mut child = Command::new(exe)
        .args(&m.args)
        .args(wait.then_some("--wait-for-go"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .with_context(|| format!("starting {} {}", exe.display(), m.args.join(" ")))?;
    m.stdout = child.stdout.take().map(BufReader::new);
    m.child = Some(child);
    Ok(())
}

/// Wait for the child's ready line.
fn ready(m: &mut Member) -> Result<()> {
    let mut line = String::new();
    let out = m.stdout.as_mut().context("child without standard output")?;
    loop {
        line.clear();
        if out.read_line(&mut line)? == 0 {
            anyhow::bail!("an agent process exited before it was ready: {}", m.args.join(" "));
        }
        if line.starts_with("{\"ready\"") {
            return Ok(());
        }
    }
}

/// Tell a ready child to start.
fn go(m: &mut Member) -> Result<()> {
    let child = m.child.as_mut().context("no child to start")?;
    let stdin = child.stdin.as_mut().context("child without standard input")?;
    stdin.write_all(b"go\n")?;
    stdin.flush()?;
    Ok(())
}

fn finish(m: &mut Member, deadline: Instant) {
    let Some(mut child) = m.child.take() else { return };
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
    if let Some(mut s) = m.stdout.take() {
        let _ = s.read_to_string(&mut out);
    }
    if let Some(line) = out.lines().rev().find(|l| l.starts_with("{\"summary\"")) {
        if let Ok(s) = serde_json::from_str::<Summary<RunSummary>>(line) {
            m.summaries.push(s.summary);
        }
    }
}

/// Run the board as child processes; see the module docs.
pub(super) fn run(
    a: &RunArgs,
    config: &GroupConfig,
    groups: Vec<Vec<CellId>>,
    options: &[ZenohOptions],
    duration: Duration,
    every: Duration,
) -> Result<()> {
    let exe = std::env::current_exe().context("locating the ncasense executable")?;
    let n = groups.len();
    let plan = &config.faults;
    // An agent alone in its process dies with it and restarts as a new process; every other
    // fault is the child's to apply.
    let mut process_events: Vec<(Duration, usize, FaultKind)> = Vec::new();
    let mut members = Vec::with_capacity(n);
    for (k, cells) in groups.into_iter().enumerate() {
        let mut own = FaultPlan { link: plan.link, ..FaultPlan::none() };
        for e in plan.events.iter().filter(|e| cells.contains(&e.cell)) {
            if cells.len() == 1 && matches!(e.kind, FaultKind::Kill | FaultKind::Restart) {
                process_events.push((e.at, k, e.kind));
            } else {
                own.events.push(*e);
            }
        }
        let list: Vec<String> = cells.iter().map(|c| format!("{}:{}", c.row, c.col)).collect();
        let mut args = vec!["swarm".to_string(), "agent".into(), "--cells".into(), list.join(",")];
        args.extend(common_args(&a.common, a.common.seed.wrapping_add(k as u64), config.timeout));
        args.extend(["--board".into(), a.board.clone(), "--duration".into(), duration.as_secs_f64().to_string()]);
        args.extend(["--every".into(), "0".into(), "--json".into()]);
        for l in &options[k].listen {
            args.extend(["--listen".into(), l.clone()]);
        }
        for c in &options[k].connect {
            args.extend(["--connect".into(), c.clone()]);
        }
        if !options[k].gossip {
            args.push("--no-gossip".into());
        }
        args.extend(FaultArgs::to_child_args(&own));
        members.push(Member { args, child: None, stdout: None, summaries: Vec::new() });
    }
    process_events.sort_by_key(|e| e.0);
    // Start every process, wait until each is ready (model loaded, session open), then start
    // them together, so that the fault times of all processes count from the same moment.
    let watcher = ZenohWatcher::open(&config.board, &options[n]).context("opening the watcher session")?;
    for m in members.iter_mut() {
        spawn(&exe, m, true)?;
    }
    for m in members.iter_mut() {
        ready(m)?;
    }
    for m in members.iter_mut() {
        go(m)?;
    }
    let feed = feed(&a.common, &config.board, duration)?;
    let total = config.board.cells();
    let start = Instant::now();
    let mut next_report = every.max(Duration::from_millis(10)).min(duration);
    let mut pending = process_events.into_iter().peekable();
    loop {
        let now = start.elapsed();
        while let Some(&(at, k, kind)) = pending.peek() {
            if at > now {
                break;
            }
            pending.next();
            let m = &mut members[k];
            match kind {
                FaultKind::Kill => {
                    if let Some(mut c) = m.child.take() {
                        let _ = c.kill();
                        let _ = c.wait();
                    }
                }
                FaultKind::Restart => {
                    finish(m, Instant::now());
                    let mut args = m.args.clone();
                    let left = duration.saturating_sub(now);
                    if let Some(i) = args.iter().position(|s| s == "--duration") {
                        args[i + 1] = left.as_secs_f64().to_string();
                    }
                    m.args = args;
                    // The new process boots while the others run, as a real restart would.
                    spawn(&exe, m, false)?;
                }
                _ => {}
            }
        }
        if now >= next_report {
            let at = watcher.elapsed();
            let (est, publishing) = watcher.view().estimate(at, config.timeout);
            print_observation(&Observation::new(now, est, feed.truth(now), publishing), total, a.json);
            if next_report >= duration {
                break;
            }
            next_report = (next_report + every.max(Duration::from_millis(10))).min(duration);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let deadline = Instant::now() + Duration::from_secs(10);
    for m in members.iter_mut() {
        finish(m, deadline);
    }
    let lives: Vec<&RunSummary> = members.iter().flat_map(|m| &m.summaries).collect();
    let sum = |f: fn(&RunSummary) -> u64| -> u64 { lives.iter().map(|s| f(s)).sum() };
    let agents = sum(|s| s.agents);
    let cpu_cores: f64 = lives.iter().filter_map(|s| Some(s.cpu_per_agent? * s.agents as f64)).sum();
    let msgs: f64 = lives.iter().map(|s| s.messages_per_agent_s * s.agents as f64).sum();
    let (frames, bad) = watcher.counts();
    let reported = members.iter().filter(|m| !m.summaries.is_empty()).count();
    let per_agent = |v: f64| if agents > 0 { v / agents as f64 } else { 0.0 };
    let (published, delivered, dropped) = (sum(|s| s.published), sum(|s| s.delivered), sum(|s| s.dropped));
    let decode_errors = sum(|s| s.decode_errors);
    if a.json {
        let summary = serde_json::json!({
            "processes": n,
            "processes_reporting": reported,
            "agents_reporting": agents,
            "published": published,
            "delivered": delivered,
            "dropped": dropped,
            "decode_errors": decode_errors,
            "messages_per_agent_s": per_agent(msgs),
            "cpu_per_agent": per_agent(cpu_cores),
            "watcher_frames": frames,
            "watcher_decode_errors": bad,
        });
        print_json(&Summary { summary });
    } else {
        println!(
            "processes {n} ({reported} reported)  agents reporting {agents}  published {published}  delivered \
             {delivered}  dropped {dropped}  decode errors {decode_errors}"
        );
        println!(
            "messages {:.1}/agent/s  CPU per agent {:.3} % of a core (agent processes)  watcher heard {frames} frames ({bad} bad)",
            per_agent(msgs),
            per_agent(cpu_cores) * 100.0
        );
    }
    Ok(())
}

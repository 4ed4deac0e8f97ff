//! What the swarm commands print: one line per observation and a run summary, as text or as
//! JSON lines (serde).

use ncasense_swarm::{Observation, PortStatus, RunStats};
use serde::{Deserialize, Serialize};

/// Round to `digits` decimals (keeps the JSON lines short).
fn round(v: f64, digits: i32) -> f64 {
    let p = 10f64.powi(digits);
    (v * p).round() / p
}

/// One observation as a JSON line.
#[derive(Serialize)]
struct ObservationLine {
    t: f64,
    mean_x: Option<f64>,
    mean_y: Option<f64>,
    spread: Option<f64>,
    agents: usize,
    publishing: usize,
    error: Option<f64>,
}

/// Print one observation as text or JSON.
pub(crate) fn print_observation(o: &Observation, total: usize, json: bool) {
    let t = o.at.as_secs_f64();
    if json {
        let r4 = |v: f32| round(v as f64, 4);
        let line = ObservationLine {
            t: round(t, 3),
            mean_x: o.estimate.map(|e| r4(e.mean[0])),
            mean_y: o.estimate.map(|e| r4(e.mean[1])),
            spread: o.estimate.map(|e| r4(e.spread)),
            agents: o.estimate.map_or(0, |e| e.agents),
            publishing: o.publishing,
            error: o.error.map(r4),
        };
        print_json(&line);
        return;
    }
    match o.estimate {
        Some(e) => {
            let err = o.error.map_or(String::new(), |v| format!("  error {v:8.3}"));
            println!(
                "t {t:7.2} s  mean ({:9.3}, {:9.3})  spread {:8.3}  agents {:>4}/{total}{err}",
                e.mean[0], e.mean[1], e.spread, e.agents
            );
        }
        None => println!("t {t:7.2} s  no agent heard from  ({} publishing)", o.publishing),
    }
}

/// Print `value` as one JSON line.
pub(crate) fn print_json<T: Serialize>(value: &T) {
    match serde_json::to_string(value) {
        Ok(line) => println!("{line}"),
        Err(e) => eprintln!("cannot print a JSON line: {e}"),
    }
}

/// `{"summary": ...}`.
#[derive(Serialize, Deserialize)]
pub(crate) struct Summary<T> {
    pub summary: T,
}

/// A run's counters and resource use, as `swarm run`/`swarm agent --json` print them (and
/// `swarm run --processes` reads them back from its children).
#[derive(Serialize, Deserialize, Default)]
pub(crate) struct RunSummary {
    pub agents: u64,
    pub wall_s: f64,
    pub ticks: u64,
    pub updates: u64,
    pub published: u64,
    pub publish_errors: u64,
    pub frames: u64,
    pub decode_errors: u64,
    pub delivered: u64,
    pub dropped: u64,
    pub refused: u64,
    pub to_dead: u64,
    pub restarts: u64,
    pub messages_per_agent_s: f64,
    pub deliveries_per_agent_s: f64,
    pub cpu_per_agent: Option<f64>,
    pub worker_cpu_per_agent: Option<f64>,
}

/// Print a run's counters and resource use.
pub(crate) fn print_stats(s: &RunStats, json: bool) {
    let g = &s.stats;
    let cpu = s.cpu_per_agent();
    if json {
        let summary = RunSummary {
            agents: g.agents,
            wall_s: round(s.wall.as_secs_f64(), 3),
            ticks: g.ticks,
            updates: g.updates,
            published: g.published,
            publish_errors: g.publish_errors,
            frames: g.frames,
            decode_errors: g.decode_errors,
            delivered: g.delivered,
            dropped: g.dropped,
            refused: g.refused,
            to_dead: g.to_dead,
            restarts: g.restarts,
            messages_per_agent_s: round(s.messages_per_agent_per_second(), 3),
            deliveries_per_agent_s: round(s.deliveries_per_agent_per_second(), 3),
            cpu_per_agent: cpu.map(|v| round(v, 6)),
            worker_cpu_per_agent: s.worker_cpu_per_agent().map(|v| round(v, 6)),
        };
        print_json(&Summary { summary });
        return;
    }
    println!(
        "agents {}  wall {:.2} s  ticks {} (updates {})  published {} ({:.1}/agent/s)  delivered {} ({:.1}/agent/s)",
        g.agents,
        s.wall.as_secs_f64(),
        g.ticks,
        g.updates,
        g.published,
        s.messages_per_agent_per_second(),
        g.delivered,
        s.deliveries_per_agent_per_second()
    );
    println!(
        "frames {}  decode errors {}  dropped {}  refused {}  to dead agents {}  restarts {}  publish errors {}",
        g.frames, g.decode_errors, g.dropped, g.refused, g.to_dead, g.restarts, g.publish_errors
    );
    if let Some(c) = cpu {
        println!(
            "CPU per agent {:.4} % of a core (process){}",
            c * 100.0,
            s.worker_cpu_per_agent().map_or(String::new(), |w| format!(", {:.4} % in the agents' threads", w * 100.0))
        );
    }
}

/// A port's counters as `{"port": ...}`.
#[derive(Serialize)]
struct PortLine {
    frames: u64,
    baseline_frames: u64,
    applied: u64,
    bad_blocks: u64,
    wrong_size: u64,
    flagged: u64,
    connects: u64,
}

/// Print a port feed's counters.
pub(crate) fn print_port(s: &PortStatus, json: bool) {
    let st = &s.stream;
    if json {
        let port = PortLine {
            frames: st.frames,
            baseline_frames: st.baseline_frames,
            applied: s.applied,
            bad_blocks: s.bad_blocks(),
            wrong_size: st.wrong_size,
            flagged: st.flagged,
            connects: st.connects,
        };
        print_json(&serde_json::json!({ "port": port }));
    } else {
        println!(
            "port: {} frames ({} for the baseline, {} applied), {} bad blocks ({} of another size), {} flagged \
             readings, {} connects",
            st.frames,
            st.baseline_frames,
            s.applied,
            s.bad_blocks(),
            st.wrong_size,
            st.flagged,
            st.connects
        );
    }
}

//! What the swarm commands print: the reports of `ncasense_swarm::summary`, as text or as JSON
//! lines.

use ncasense_swarm::summary::{
    observation_text, run_stats_text, ObservationLine, PortLine, PortSummary, RunSummary, Summary,
};
use ncasense_swarm::{Observation, PortStatus, RunStats};
use serde::Serialize;

/// Print `value` as one JSON line.
pub(crate) fn print_json<T: Serialize>(value: &T) {
    match serde_json::to_string(value) {
        Ok(line) => println!("{line}"),
        Err(e) => eprintln!("cannot print a JSON line: {e}"),
    }
}

/// Print `line` as JSON, or `text` of it.
fn emit<T: Serialize>(json: bool, line: T, text: impl FnOnce(&T) -> String) {
    if json {
        print_json(&line);
    } else {
        println!("{}", text(&line));
    }
}

/// Print one observation of a board of `total` agents.
pub(crate) fn print_observation(o: &Observation, total: usize, json: bool) {
    emit(json, ObservationLine::new(o), |_| observation_text(o, total));
}

/// Print a run's counters and resource use.
pub(crate) fn print_stats(s: &RunStats, json: bool) {
    emit(json, Summary { summary: RunSummary::new(s) }, |_| run_stats_text(s));
}

/// Print a port feed's counters.
pub(crate) fn print_port(s: &PortStatus, json: bool) {
    emit(json, PortLine { port: PortSummary::new(s) }, |l| l.port.to_string());
}

/// Print a summary that has a text form.
#[cfg(feature = "zenoh")]
pub(crate) fn print_summary<T: Serialize + std::fmt::Display>(summary: T, json: bool) {
    emit(json, Summary { summary }, |s| s.summary.to_string());
}

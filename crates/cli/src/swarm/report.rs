//! What the swarm commands print: the reports of `ncasense_swarm::summary`, as text or as JSON
//! lines.

use ncasense_swarm::summary::{
    observation_text, run_stats_text, ObservationLine, PortLine, PortSummary, RunSummary, Summary,
};
use ncasense_swarm::{NonFiniteEstimate, Observation, PortStatus, RunStats};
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

/// Prints the observations of a board of `total` agents until one is not finite; from then on
/// nothing more, and [`ObservationPrinter::finish`] is that observation's error (naming the
/// agent and tick at which a state left the finite range).
pub(crate) struct ObservationPrinter {
    total: usize,
    json: bool,
    failed: Option<NonFiniteEstimate>,
}

impl ObservationPrinter {
    /// A printer for a board of `total` agents, as JSON lines or text.
    pub(crate) fn new(total: usize, json: bool) -> Self {
        ObservationPrinter { total, json, failed: None }
    }

    /// Print one observation (nothing once one was not finite).
    pub(crate) fn print(&mut self, o: &Observation) {
        if self.failed.is_some() {
            return;
        }
        match ObservationLine::new(o) {
            Ok(line) => emit(self.json, line, |_| observation_text(o, self.total)),
            Err(e) => self.failed = Some(e),
        }
    }

    /// The error of the first observation that was not finite.
    pub(crate) fn finish(self) -> Result<(), NonFiniteEstimate> {
        self.failed.map_or(Ok(()), Err)
    }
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

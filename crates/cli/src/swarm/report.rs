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

/// Where the observations go besides stdout: the ROS 2 bridge (`--ros2`) and the dashboard
/// (`--web`), both fed the observation in mm on the board frame.
#[derive(Default)]
pub(crate) struct Outputs {
    /// The board (for the units); `None`: no outputs.
    pub(crate) board: Option<ncasense_swarm::BoardSpec>,
    #[cfg(feature = "ros2")]
    pub(crate) ros: Option<ncasense_ros2::Bridge>,
    pub(crate) web: Option<ncasense_web::EstimatesDashboard>,
}

/// Prints the observations of a board of `total` agents (and hands them to the outputs) until
/// one is not finite; from then on nothing more, and [`ObservationPrinter::finish`] is that
/// observation's error (naming the agent and tick at which a state left the finite range).
pub(crate) struct ObservationPrinter {
    total: usize,
    json: bool,
    failed: Option<NonFiniteEstimate>,
    outputs: Outputs,
}

impl ObservationPrinter {
    /// A printer for a board of `total` agents, as JSON lines or text.
    pub(crate) fn new(total: usize, json: bool) -> Self {
        ObservationPrinter { total, json, failed: None, outputs: Outputs::default() }
    }

    /// The same printer, handing every observation to `outputs` too.
    pub(crate) fn with(self, outputs: Outputs) -> Self {
        ObservationPrinter { outputs, ..self }
    }

    /// Print one observation (nothing once one was not finite).
    pub(crate) fn print(&mut self, o: &Observation) {
        if self.failed.is_some() {
            return;
        }
        match ObservationLine::new(o) {
            Ok(line) => emit(self.json, line, |_| observation_text(o, self.total)),
            Err(e) => return self.failed = Some(e),
        }
        if let Some(board) = &self.outputs.board {
            let heard = o.heard_estimates(board);
            #[cfg(feature = "ros2")]
            if let Some(bridge) = &self.outputs.ros {
                bridge.publish_estimates(&heard);
            }
            if let Some(web) = &mut self.outputs.web {
                web.publish(&heard);
            }
        }
    }

    /// Stop the outputs; the error of the first observation that was not finite.
    pub(crate) fn finish(self) -> Result<(), NonFiniteEstimate> {
        #[cfg(feature = "ros2")]
        crate::ros::report(self.outputs.ros);
        if let Some(web) = self.outputs.web {
            web.shutdown();
        }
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

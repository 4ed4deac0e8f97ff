//! A swarm's estimates on the dashboard (`ncasense swarm run --web`): each observation of the
//! agents' estimates ([`HeardEstimates`], from nodes that each read their own coil) pushed to
//! the pages as it arrives and drawn as a session's frames are: the agents' dots, their mean
//! with its trail, the spread ring, the truth and the error plot. There are no readings (they
//! stay on the nodes; the coils are drawn grey) and no session to command, so the page shows
//! no buttons and any command is refused.

use std::time::Instant;

use ncasense_device::estimates::HeardEstimates;
use ncasense_device::session::{FrameUpdate, Phase, StreamStats};

use crate::message::{BoardDrawing, Hello, Snapshot};
use crate::options::{address_line, RemoteRefused, WebOptions};
use crate::server::{DashboardServer, ServerConfig, ServerError};

/// Why the swarm's dashboard could not start.
#[derive(Debug, thiserror::Error)]
pub enum EstimatesDashboardError {
    /// The address is refused.
    #[error(transparent)]
    Remote(#[from] RemoteRefused),
    /// The server could not start.
    #[error(transparent)]
    Server(#[from] ServerError),
}

/// The dashboard of a swarm's estimates; see the module docs.
pub struct EstimatesDashboard {
    server: DashboardServer,
    address: String,
    state: Snapshot,
    last: Option<Instant>,
}

impl EstimatesDashboard {
    /// Serve the dashboard at `addr` (checked against `options` as [`WebOptions::server_config`]
    /// does) for a `rows x cols` board of agents; `source` and `model` name them on the page.
    pub fn start(
        options: &WebOptions,
        addr: std::net::SocketAddr,
        (rows, cols): (usize, usize),
        source: &str,
        model: &str,
    ) -> Result<Self, EstimatesDashboardError> {
        let hello = Hello {
            board: BoardDrawing::paper(rows, cols),
            source: source.to_string(),
            model: model.to_string(),
            unit: "none (readings stay on the nodes)".into(),
            replay: false,
            control: false,
        };
        // Ctrl-C keeps its default (ending the process): a swarm's loop has no stop to look at.
        let config = ServerConfig { catch_ctrl_c: false, ..options.server_config(addr, hello)? };
        let server = DashboardServer::start(config.clone())?;
        let address = address_line(&server, &config);
        let state = Snapshot {
            frames: 0,
            t_s: 0.0,
            frame: None,
            stats: StreamStats::default(),
            truth: None,
            recording: None,
            status: format!("waiting for the agents of {source}"),
            replay: None,
        };
        server.publish(&state);
        Ok(EstimatesDashboard { server, address, state, last: None })
    }

    /// The line that tells the user where the page is.
    pub fn address_line(&self) -> &str {
        &self.address
    }

    /// The address the server listens on.
    pub fn local_addr(&self) -> std::net::SocketAddr {
        self.server.local_addr()
    }

    /// Push one observation to the pages (the newest replaces one not yet sent); refuse the
    /// commands that came meanwhile.
    pub fn publish(&mut self, e: &HeardEstimates) {
        while let Some(pending) = self.server.next_command() {
            pending.refuse("a swarm run takes no commands: each agent node runs on its own");
        }
        let now = Instant::now();
        let fps = self.last.map_or(0.0, |t| 1.0 / now.duration_since(t).as_secs_f64().max(1e-6));
        self.last = Some(now);
        self.state.frames += 1;
        self.state.t_s = e.at.as_secs_f64();
        self.state.truth = e.truth;
        let counted: Vec<[f32; 2]> = e.counted().collect();
        self.state.status = format!("{} of {} agents heard, {} counted", e.heard, e.agents.len(), counted.len());
        self.state.frame = e.mean.map(|mean| FrameUpdate {
            seq: u32::try_from(self.state.frames).unwrap_or(u32::MAX),
            timestamp_us: u32::try_from(e.at.as_micros()).unwrap_or(u32::MAX),
            phase: Phase::Live,
            codes: Vec::new(),
            flags: Vec::new(),
            readings: None,
            estimates: counted,
            mean,
            spread: e.spread.unwrap_or(0.0),
            radius90: e.radius90,
            fps,
            dropped: 0,
            stats: Default::default(),
        });
        self.server.publish(&self.state);
    }

    /// Whether Ctrl-C was pressed.
    pub fn interrupted(&self) -> bool {
        self.server.interrupted()
    }

    /// Close the pages and stop the server.
    pub fn shutdown(self) {
        self.server.shutdown();
    }
}

//! # ncasense-web: the browser dashboard of a live session
//!
//! A consumer of the device crate's [`LiveSession`], like the terminal view of `ncasense-tui`
//! and the JSON lines of `ncasense live`: a small HTTP server (axum on a current-thread tokio
//! runtime) serves one page, shipped inside the binary, that draws the board to scale in mm
//! with +y up (the camera's view), the coils coloured by reading, every agent's estimate,
//! their mean with a trail, the truth when the source knows it, the link's counters and a
//! 60 s plot of the estimate; its buttons take a new baseline, restart the agents and start or
//! stop a labelled recording.
//!
//! - [`server`]: the server ([`DashboardServer`]): frames pushed over a WebSocket as they
//!   arrive, coalesced to each page's pace (a watch channel: only the newest waits), commands
//!   back through a bounded queue;
//! - [`message`]: what travels on the socket, and the commands' checks;
//! - [`drive`]: the live loop that feeds the server from a session and carries out the
//!   commands;
//! - [`replay`]: a recording of `ncasense live --record` played into a session at its pace
//!   (once or in a loop);
//! - [`options`]: the `--web` flags and the server settings they make (loopback, token);
//! - [`estimates`]: a swarm's estimates (`ncasense swarm run --web`) on the same page.
//!
//! [`LiveSession`]: ncasense_device::session::LiveSession

#![forbid(unsafe_code)]
#![deny(missing_docs)]

pub mod drive;
pub mod estimates;
pub mod message;
pub mod options;
pub mod replay;
pub mod server;

pub use drive::{drive, DriveEnd, DriveError, DriveOptions};
pub use estimates::{EstimatesDashboard, EstimatesDashboardError};
pub use message::{BoardDrawing, Command, CommandError, Hello, ReplayState, Reply, Snapshot, SPEED_RANGE};
pub use options::{address_line, RemoteRefused, WebOptions};
pub use replay::{spawn_player, Recording, ReplayControl, ReplayError};
pub use server::{DashboardServer, PendingCommand, ServerConfig, ServerError};

/// The address the dashboard listens on by default (loopback only).
pub const DEFAULT_ADDR: &str = "127.0.0.1:8080";

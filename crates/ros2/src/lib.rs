//! A live session's estimates on a ROS 2 bus, in pure Rust (DDS from `rustdds` through
//! `ros2-client`: no ROS install needed, and it talks to ROS 2 Humble and Jazzy nodes on Fast
//! DDS or Cyclone DDS), and its recordings as MCAP files in the form `ros2 bag` writes.
//!
//! Under a namespace (default `/ncasense`), on the DDS domain of `ROS_DOMAIN_ID`:
//!
//! | topic | type | what |
//! |---|---|---|
//! | `contact` | `geometry_msgs/msg/PointStamped` | the mean of the agents' estimates, m, in `frame_id` (default `ncasense_board`: origin at the board centre, x and y as in SPEC §1, z up) |
//! | `agents` | `geometry_msgs/msg/PoseArray` | every agent's estimate, row-major |
//! | `readings` | `std_msgs/msg/Float32MultiArray` | what the agents were given, `rows x cols`, the unit in the labels |
//! | `contact_present` | `std_msgs/msg/Bool` | whether a reading exceeds the presence threshold |
//! | `/diagnostics` | `diagnostic_msgs/msg/DiagnosticArray` | the link's health, once a second |
//!
//! The streams use the sensor-data QoS (best effort, keep last 5) or reliable; diagnostics are
//! reliable. Messages carry the board's time stamp mapped onto the host clock
//! ([`convert::BoardClock`]); frames of the baseline publish nothing but diagnostics.
//!
//! - [`config`]: names, domain, QoS and their checks;
//! - [`msg`]: the message types, their CDR form and `ros2msg` schemas;
//! - [`convert`]: frame to messages, board clock, diagnostics;
//! - `bridge`: the DDS side (a thread behind a bounded hand-off);
//! - `attach`: the bridge and the MCAP file on a live session, or a bridge for a swarm's
//!   estimates ([`ncasense_device::estimates::HeardEstimates`]);
//! - `recording`: the MCAP file.
//!
//! `bridge`, `attach`, `recording` and [`msg::cdr_bytes`] need the cargo feature `dds` (rustdds,
//! ros2-client and mcap: heavy to compile, so off by default; `ncasense-cli`'s `ros2` feature
//! turns it on).

#![deny(missing_docs)]

#[cfg(feature = "dds")]
pub mod attach;
#[cfg(feature = "dds")]
pub mod bridge;
pub mod config;
pub mod convert;
pub mod msg;
#[cfg(feature = "dds")]
pub mod recording;

#[cfg(feature = "dds")]
pub use attach::AttachError;
#[cfg(feature = "dds")]
pub use bridge::{Bridge, BridgeError, BridgeSink, BridgeStats, LatencySummary};
pub use config::{domain_from, parse_qos, BridgeConfig, ConfigError, RosOptions, StreamQos, MAX_DOMAIN_ID};
#[cfg(feature = "dds")]
pub use recording::{McapError, McapRecording, MCAP_FILE};

//! `--ros2` and the `--ros-*` flags of `live` (and `replay`): the session's frames on a ROS 2
//! bus through `ncasense-ros2`, and `recording.mcap` beside a `--record`ing.

use std::path::Path;

use anyhow::{Context, Result};
use clap::Args;
use ncasense::device::session::LiveSession;
use ncasense_ros2::{Bridge, BridgeConfig, McapRecording, MCAP_FILE};

/// The ROS 2 flags.
#[derive(Args, Clone)]
pub struct RosArgs {
    /// Publish on ROS 2 (pure-Rust DDS, no ROS install): contact, agents, readings,
    /// contact_present under --ros-namespace, and /diagnostics once a second.
    #[arg(long)]
    pub ros2: bool,
    /// Namespace of the topics.
    #[arg(long, default_value = "/ncasense")]
    pub ros_namespace: String,
    /// ROS 2 node name.
    #[arg(long, default_value = "ncasense")]
    pub ros_node: String,
    /// DDS domain, 0..=232 (default: ROS_DOMAIN_ID, else 0).
    #[arg(long)]
    pub ros_domain: Option<String>,
    /// header.frame_id of the stamped messages (origin at the board centre, z up).
    #[arg(long, default_value = "ncasense_board")]
    pub ros_frame: String,
    /// QoS of the streams: sensor-data (best effort, keep last 5) or reliable.
    #[arg(long, default_value = "sensor-data")]
    pub ros_qos: String,
}

impl RosArgs {
    /// Start the bridge (with --ros2) and the MCAP file (with a recording folder) on `session`.
    pub fn attach(
        &self,
        session: &mut LiveSession,
        record: Option<&Path>,
        port: &str,
        codes_per_unit: f64,
    ) -> Result<Option<Bridge>> {
        let (unit, presence) = if session.is_calibrated() {
            ("g".to_string(), 5.0)
        } else {
            (format!("(baseline - code) / {codes_per_unit}"), 2.0)
        };
        let domain = ncasense_ros2::domain_from(
            self.ros_domain.as_deref(),
            std::env::var(ncasense_ros2::config::DOMAIN_ENV).ok().as_deref(),
        )?;
        let config = BridgeConfig {
            namespace: self.ros_namespace.clone(),
            node: self.ros_node.clone(),
            domain,
            frame_id: self.ros_frame.clone(),
            qos: ncasense_ros2::parse_qos(&self.ros_qos).context("--ros-qos")?,
            hardware_id: port.to_string(),
            ..BridgeConfig::new(unit, presence)
        };
        config.check()?;
        if let Some(dir) = record {
            session.add_sink(Box::new(McapRecording::create(&dir.join(MCAP_FILE), &config, session.board())?));
        }
        if !self.ros2 {
            return Ok(None);
        }
        let bridge = Bridge::start(config, session.board())?;
        session.add_sink(Box::new(bridge.sink()));
        Ok(Some(bridge))
    }
}

/// Stop the bridge (publishing what is queued) and say what it did on stderr.
pub fn report(bridge: Option<Bridge>) {
    let Some(bridge) = bridge else { return };
    let s = bridge.shutdown();
    let latency = s.latency.map_or("no frame published".into(), |l| {
        format!("decode-to-DDS latency median {} us, p99 {} us, max {} us", l.median_us, l.p99_us, l.max_us)
    });
    eprintln!(
        "ros2: {} frames published, {} dropped (DDS behind), {} write errors, {} diagnostics; {latency}",
        s.published, s.backlog_dropped, s.write_errors, s.diagnostics
    );
}

//! Wiring the bridge to what produces estimates, as the commands do it: a live session
//! (`ncasense live`, `ncasense replay`) gets the bridge as a sink and, beside a recording,
//! the MCAP file; a swarm's observer (`ncasense swarm run`, `swarm watch`) gets a bridge it
//! hands each observation to ([`Bridge::publish_estimates`]).

use std::path::Path;

use ncasense_device::session::LiveSession;

use crate::bridge::{Bridge, BridgeError};
use crate::config::{ConfigError, RosOptions, DOMAIN_ENV};
use crate::recording::{McapError, McapRecording, MCAP_FILE};

/// Why the bridge or the MCAP file could not be attached.
#[derive(Debug, thiserror::Error)]
pub enum AttachError {
    /// A `--ros-*` setting is refused.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The MCAP file could not be created.
    #[error(transparent)]
    Mcap(#[from] McapError),
    /// DDS could not start.
    #[error(transparent)]
    Bridge(#[from] BridgeError),
}

/// `ROS_DOMAIN_ID` as set in the environment.
fn env_domain() -> Option<String> {
    std::env::var(DOMAIN_ENV).ok()
}

impl RosOptions {
    /// On `session`: the MCAP file `recording.mcap` in `record` (when recording, with or
    /// without `--ros2`) and, with `--ros2`, the bridge (returned: stop it with
    /// [`Bridge::shutdown`] after the session's last frame). `port` names the hardware in
    /// `/diagnostics`; readings are grams on a calibrated session, else baseline-relative
    /// codes over `codes_per_unit`.
    pub fn attach(
        &self,
        session: &mut LiveSession,
        record: Option<&Path>,
        port: &str,
        codes_per_unit: f64,
    ) -> Result<Option<Bridge>, AttachError> {
        let (unit, presence) = if session.is_calibrated() {
            ("g".to_string(), 5.0)
        } else {
            (format!("(baseline - code) / {codes_per_unit}"), 2.0)
        };
        let config = self.bridge_config(env_domain().as_deref(), unit, presence, port)?;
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

    /// With `--ros2`, a bridge for a swarm's estimates on a `rows x cols` board (`name` in
    /// `/diagnostics`); `None` without it.
    pub fn start_for_estimates(&self, (rows, cols): (usize, usize), name: &str) -> Result<Option<Bridge>, AttachError> {
        if !self.ros2 {
            return Ok(None);
        }
        let config = self.bridge_config(env_domain().as_deref(), "none (readings stay on the nodes)", 0.0, name)?;
        Ok(Some(Bridge::start(config, (rows, cols))?))
    }
}

//! What the bridge publishes where: namespace, node, DDS domain, frame, quality of service;
//! [`RosOptions`] is how a user gives them (the `--ros2` and `--ros-*` flags of `ncasense live`,
//! `replay`, `swarm run` and `swarm watch`, a clap group under the `clap` feature).

/// The highest DDS domain ROS 2 accepts (the RTPS port mapping leaves no room above it).
pub const MAX_DOMAIN_ID: u16 = 232;
/// The environment variable ROS 2 reads the domain from.
pub const DOMAIN_ENV: &str = "ROS_DOMAIN_ID";

/// How the frame streams are delivered (diagnostics are always reliable).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum StreamQos {
    /// ROS 2's sensor-data profile: best effort, keep the last 5 (what `ros2 topic echo` and
    /// most sensor subscribers expect).
    #[default]
    SensorData,
    /// Reliable, keep the last 5 (for subscribers that ask for reliable delivery).
    Reliable,
}

/// Why a bridge setting is refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ConfigError {
    /// The domain is not a number in `0..=MAX_DOMAIN_ID`.
    #[error("{source_name} {value:?}: accepted range is 0..={MAX_DOMAIN_ID} (the DDS domain ROS 2 uses)")]
    Domain {
        /// Where it came from: `--ros-domain` or `ROS_DOMAIN_ID`.
        source_name: String,
        /// The value given.
        value: String,
    },
    /// A namespace or node name ROS 2 would refuse.
    #[error("{what} {value:?}: {rule}")]
    Name {
        /// Which setting.
        what: &'static str,
        /// The value given.
        value: String,
        /// What a valid one looks like.
        rule: &'static str,
    },
    /// A `--ros-qos` that is not one of the profiles.
    #[error("--ros-qos {0:?}: accepted values are sensor-data (best effort, keep last 5) and reliable")]
    Qos(String),
}

/// Everything the bridge needs besides the session.
#[derive(Clone, Debug, PartialEq)]
pub struct BridgeConfig {
    /// Namespace of the topics, e.g. `/ncasense` (absolute, no trailing slash).
    pub namespace: String,
    /// Node name, e.g. `ncasense`.
    pub node: String,
    /// DDS domain, `0..=MAX_DOMAIN_ID`.
    pub domain: u16,
    /// `header.frame_id` of the stamped messages.
    pub frame_id: String,
    /// Delivery of the frame streams.
    pub qos: StreamQos,
    /// Unit of the readings, written into the `readings` layout's labels (e.g. `g`).
    pub reading_unit: String,
    /// `contact_present` is true when a reading exceeds this (in the readings' unit).
    pub presence_threshold: f32,
    /// What `/diagnostics` names as the hardware (the port).
    pub hardware_id: String,
}

impl BridgeConfig {
    /// The defaults: namespace `/ncasense`, node `ncasense`, domain 0, frame `ncasense_board`,
    /// sensor-data QoS, readings in `unit`, contact above `presence_threshold`.
    pub fn new(reading_unit: impl Into<String>, presence_threshold: f32) -> Self {
        BridgeConfig {
            namespace: "/ncasense".into(),
            node: "ncasense".into(),
            domain: 0,
            frame_id: "ncasense_board".into(),
            qos: StreamQos::SensorData,
            reading_unit: reading_unit.into(),
            presence_threshold,
            hardware_id: String::new(),
        }
    }

    /// Check the names the way ROS 2 does (letters, digits, underscores; a namespace of
    /// `/`-separated such tokens, none starting with a digit).
    pub fn check(&self) -> Result<(), ConfigError> {
        let token_ok = |t: &str| {
            !t.is_empty()
                && !t.starts_with(|c: char| c.is_ascii_digit())
                && t.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
                && !t.contains("__")
        };
        if !token_ok(&self.node) {
            return Err(ConfigError::Name {
                what: "node name",
                value: self.node.clone(),
                rule: "letters, digits and single underscores, not starting with a digit",
            });
        }
        let ns = &self.namespace;
        let ns_ok = ns == "/" || (ns.starts_with('/') && !ns.ends_with('/') && ns[1..].split('/').all(token_ok));
        if !ns_ok {
            return Err(ConfigError::Name {
                what: "namespace",
                value: ns.clone(),
                rule: "'/' or '/'-separated names of letters, digits and single underscores (e.g. /ncasense)",
            });
        }
        if self.domain > MAX_DOMAIN_ID {
            return Err(ConfigError::Domain { source_name: "domain".into(), value: self.domain.to_string() });
        }
        Ok(())
    }

    /// The topic name under the namespace, e.g. `/ncasense/contact`.
    pub fn topic(&self, name: &str) -> String {
        if self.namespace == "/" {
            format!("/{name}")
        } else {
            format!("{}/{name}", self.namespace)
        }
    }
}

/// The ROS 2 settings as a user gives them.
#[derive(Clone, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct RosOptions {
    /// Publish on ROS 2 (pure-Rust DDS, no ROS install): contact, agents, readings,
    /// contact_present under --ros-namespace, and /diagnostics once a second.
    #[cfg_attr(feature = "clap", arg(long))]
    pub ros2: bool,
    /// Namespace of the topics.
    #[cfg_attr(feature = "clap", arg(long, default_value = "/ncasense"))]
    pub ros_namespace: String,
    /// ROS 2 node name.
    #[cfg_attr(feature = "clap", arg(long, default_value = "ncasense"))]
    pub ros_node: String,
    /// DDS domain, 0..=232 (default: ROS_DOMAIN_ID, else 0).
    #[cfg_attr(feature = "clap", arg(long))]
    pub ros_domain: Option<String>,
    /// header.frame_id of the stamped messages (origin at the board centre, z up).
    #[cfg_attr(feature = "clap", arg(long, default_value = "ncasense_board"))]
    pub ros_frame: String,
    /// QoS of the streams: sensor-data (best effort, keep last 5) or reliable.
    #[cfg_attr(feature = "clap", arg(long, default_value = "sensor-data"))]
    pub ros_qos: String,
}

impl Default for RosOptions {
    /// Off; the defaults of [`BridgeConfig::new`].
    fn default() -> Self {
        RosOptions {
            ros2: false,
            ros_namespace: "/ncasense".into(),
            ros_node: "ncasense".into(),
            ros_domain: None,
            ros_frame: "ncasense_board".into(),
            ros_qos: "sensor-data".into(),
        }
    }
}

impl RosOptions {
    /// The bridge's settings, checked: these names, the domain of `--ros-domain` or else
    /// `env_domain` (`ROS_DOMAIN_ID` as read from the environment), readings in `unit`,
    /// contact above `presence_threshold`, `hardware_id` named in `/diagnostics`.
    pub fn bridge_config(
        &self,
        env_domain: Option<&str>,
        unit: impl Into<String>,
        presence_threshold: f32,
        hardware_id: &str,
    ) -> Result<BridgeConfig, ConfigError> {
        let config = BridgeConfig {
            namespace: self.ros_namespace.clone(),
            node: self.ros_node.clone(),
            domain: domain_from(self.ros_domain.as_deref(), env_domain)?,
            frame_id: self.ros_frame.clone(),
            qos: parse_qos(&self.ros_qos)?,
            hardware_id: hardware_id.to_string(),
            ..BridgeConfig::new(unit, presence_threshold)
        };
        config.check()?;
        Ok(config)
    }
}

/// The domain: `flag` when given, else `ROS_DOMAIN_ID` (`env`, as read from the environment)
/// when set and not empty, else 0.
pub fn domain_from(flag: Option<&str>, env: Option<&str>) -> Result<u16, ConfigError> {
    let (source_name, text) = match (flag, env.map(str::trim).filter(|e| !e.is_empty())) {
        (Some(f), _) => ("--ros-domain", f),
        (None, Some(e)) => (DOMAIN_ENV, e),
        (None, None) => return Ok(0),
    };
    text.trim()
        .parse::<u16>()
        .ok()
        .filter(|d| *d <= MAX_DOMAIN_ID)
        .ok_or_else(|| ConfigError::Domain { source_name: source_name.into(), value: text.to_string() })
}

/// `sensor-data` or `reliable`.
pub fn parse_qos(text: &str) -> Result<StreamQos, ConfigError> {
    match text {
        "sensor-data" | "best-effort" => Ok(StreamQos::SensorData),
        "reliable" => Ok(StreamQos::Reliable),
        other => Err(ConfigError::Qos(other.to_string())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn domain_comes_from_the_flag_then_the_environment_and_stays_in_range() {
        assert_eq!(domain_from(None, None), Ok(0));
        assert_eq!(domain_from(None, Some("")), Ok(0));
        assert_eq!(domain_from(None, Some("42")), Ok(42));
        assert_eq!(domain_from(Some("7"), Some("42")), Ok(7));
        assert_eq!(domain_from(Some("232"), None), Ok(232));
        for bad in ["233", "-1", "seven", "65536"] {
            let e = domain_from(Some(bad), None).unwrap_err();
            assert!(e.to_string().contains("--ros-domain") && e.to_string().contains("0..=232"), "{e}");
        }
        let e = domain_from(None, Some("300")).unwrap_err();
        assert!(e.to_string().starts_with("ROS_DOMAIN_ID \"300\""), "{e}");
    }

    #[test]
    fn names_are_checked_as_ros_2_does() {
        let good = BridgeConfig::new("g", 5.0);
        assert_eq!(good.check(), Ok(()));
        assert_eq!(good.topic("contact"), "/ncasense/contact");
        let root = BridgeConfig { namespace: "/".into(), ..good.clone() };
        assert_eq!(root.check(), Ok(()));
        assert_eq!(root.topic("contact"), "/contact");
        assert_eq!(BridgeConfig { namespace: "/robot/skin_1".into(), ..good.clone() }.check(), Ok(()));
        for ns in ["ncasense", "/ncasense/", "/a//b", "/1st", "/with space", "/a__b"] {
            let e = BridgeConfig { namespace: ns.into(), ..good.clone() }.check().unwrap_err();
            assert!(e.to_string().starts_with("namespace"), "{ns}: {e}");
        }
        for node in ["", "9lives", "a-b", "a/b"] {
            let e = BridgeConfig { node: node.into(), ..good.clone() }.check().unwrap_err();
            assert!(e.to_string().starts_with("node name"), "{node}: {e}");
        }
        assert!(BridgeConfig { domain: 233, ..good }.check().is_err());
    }

    #[test]
    fn options_give_a_checked_config() {
        let o = RosOptions { ros_domain: Some("5".into()), ..RosOptions::default() };
        let c = o.bridge_config(Some("9"), "g", 5.0, "/dev/ttyACM0").unwrap();
        assert_eq!((c.domain, c.hardware_id.as_str(), c.qos), (5, "/dev/ttyACM0", StreamQos::SensorData));
        assert_eq!(RosOptions::default().bridge_config(Some("9"), "g", 5.0, "").unwrap().domain, 9);
        let bad_qos = RosOptions { ros_qos: "fast".into(), ..RosOptions::default() };
        assert!(bad_qos.bridge_config(None, "g", 5.0, "").unwrap_err().to_string().starts_with("--ros-qos"));
        let bad_ns = RosOptions { ros_namespace: "ncasense".into(), ..RosOptions::default() };
        assert!(bad_ns.bridge_config(None, "g", 5.0, "").is_err());
    }

    #[test]
    fn qos_names() {
        assert_eq!(parse_qos("reliable"), Ok(StreamQos::Reliable));
        assert_eq!(parse_qos("sensor-data"), Ok(StreamQos::SensorData));
        assert!(parse_qos("fast").unwrap_err().to_string().contains("sensor-data"));
    }
}

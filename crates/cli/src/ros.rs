//! `--ros2` and the `--ros-*` flags (`ncasense_ros2::RosOptions`) of `live`, `replay` and
//! `swarm`: what the bridge did, on stderr at the end.

/// Stop the bridge (publishing what is queued) and say what it did on stderr.
pub fn report(bridge: Option<ncasense_ros2::Bridge>) {
    if let Some(bridge) = bridge {
        eprintln!("{}", bridge.shutdown());
    }
}

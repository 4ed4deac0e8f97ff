//! From a session's frame to ROS 2 messages: the board's time stamp on the host clock, the
//! estimates in metres (REP 103), the readings as a 2-D array, and the link's health as a
//! diagnostic status.

use ncasense_device::estimates::HeardEstimates;
use ncasense_device::session::{FrameUpdate, Phase, StreamStats};

use crate::config::BridgeConfig;
use crate::msg::{
    Bool, DiagnosticArray, DiagnosticStatus, Float32MultiArray, Header, KeyValue, MultiArrayDimension,
    MultiArrayLayout, Point, PointStamped, Pose, PoseArray, Quaternion, Time,
};

/// How far the board's clock may run from the host's before the mapping is taken afresh, ns.
pub const REANCHOR_NS: i128 = 1_000_000_000;

/// Maps the board's 32-bit microsecond time stamps (which wrap after about 71 minutes) onto
/// the host clock: the first frame anchors board time to the host time it arrived at; later
/// frames keep the board's own spacing (free of the host's scheduling jitter). A board that
/// restarts its clock, or drifts more than [`REANCHOR_NS`] from the host, is anchored anew.
#[derive(Clone, Debug, Default)]
pub struct BoardClock {
    anchor: Option<(i128, i128)>,
    last_raw: u32,
    wraps: i128,
}

impl BoardClock {
    /// A clock that anchors on its first frame.
    pub fn new() -> Self {
        BoardClock::default()
    }

    /// The host time, ns since the Unix epoch, of a frame stamped `board_us` by the board that
    /// arrived at `host_ns`.
    pub fn host_nanos(&mut self, board_us: u32, host_ns: i128) -> i128 {
        if self.anchor.is_some() && board_us < self.last_raw {
            if self.last_raw - board_us > u32::MAX / 2 {
                self.wraps += 1;
            } else {
                self.anchor = None;
            }
        }
        self.last_raw = board_us;
        let board_ns = (self.wraps * (1i128 << 32) + i128::from(board_us)) * 1000;
        if let Some((board0, host0)) = self.anchor {
            let mapped = host0 + board_ns - board0;
            if (mapped - host_ns).abs() <= REANCHOR_NS {
                return mapped;
            }
        }
        self.anchor = Some((board_ns, host_ns));
        host_ns
    }
}

/// The host clock now, ns since the Unix epoch.
pub fn unix_nanos_now() -> i128 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos() as i128).unwrap_or(0)
}

/// One frame's messages.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameMessages {
    /// `contact`: the mean of the agents' estimates, m.
    pub contact: PointStamped,
    /// `agents`: every agent's estimate, row-major, m.
    pub agents: PoseArray,
    /// `readings`: what the agents were given, `rows x cols` (`None` for a swarm's
    /// estimates, whose readings stay on the agents' nodes).
    pub readings: Option<Float32MultiArray>,
    /// `contact_present`: whether a reading exceeds the presence threshold.
    pub contact_present: Bool,
}

fn metres(mm: [f32; 2]) -> Point {
    Point { x: f64::from(mm[0]) / 1000.0, y: f64::from(mm[1]) / 1000.0, z: 0.0 }
}

/// The messages of a frame of a `rows x cols` board, stamped `stamp`; `None` while the
/// baseline is taken (no readings reach the agents yet).
pub fn frame_messages(
    update: &FrameUpdate,
    (rows, cols): (usize, usize),
    stamp: Time,
    config: &BridgeConfig,
) -> Option<FrameMessages> {
    if update.phase == Phase::Baseline {
        return None;
    }
    let readings = update.readings.as_ref()?;
    let header = Header { stamp, frame_id: config.frame_id.clone() };
    let unit = &config.reading_unit;
    let dim = |label: &str, size: usize, stride: usize| MultiArrayDimension {
        label: format!("{label} [{unit}]"),
        size: size as u32,
        stride: stride as u32,
    };
    Some(FrameMessages {
        contact: PointStamped { header: header.clone(), point: metres(update.mean) },
        agents: PoseArray {
            header,
            poses: update
                .estimates
                .iter()
                .map(|e| Pose { position: metres(*e), orientation: Quaternion::IDENTITY })
                .collect(),
        },
        readings: Some(Float32MultiArray {
            layout: MultiArrayLayout {
                dim: vec![dim("rows", rows, rows * cols), dim("cols", cols, cols)],
                data_offset: 0,
            },
            data: readings.clone(),
        }),
        contact_present: Bool { data: readings.iter().any(|r| *r > config.presence_threshold) },
    })
}

/// The messages of a swarm's estimates (`ncasense swarm run` and `swarm watch`), stamped
/// `stamp`: `contact` is the mean of the counted agents, `agents` has one pose per agent,
/// row-major, an agent not heard (or not counting) at NaN with a zero quaternion, and
/// `contact_present` says whether any agent's estimate counts (the relative variant's agents
/// count only under contact; the absolute variant's whenever heard). `None` while no agent
/// counts (nothing to say where the object is). No `readings`: they stay on the nodes.
pub fn estimate_messages(e: &HeardEstimates, stamp: Time, config: &BridgeConfig) -> Option<FrameMessages> {
    let mean = e.mean?;
    let header = Header { stamp, frame_id: config.frame_id.clone() };
    let silent = Pose {
        position: Point { x: f64::NAN, y: f64::NAN, z: f64::NAN },
        orientation: Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 0.0 },
    };
    let poses = e
        .agents
        .iter()
        .map(|a| a.map_or(silent, |p| Pose { position: metres(p), orientation: Quaternion::IDENTITY }))
        .collect();
    Some(FrameMessages {
        contact: PointStamped { header: header.clone(), point: metres(mean) },
        agents: PoseArray { header, poses },
        readings: None,
        contact_present: Bool { data: e.counted().next().is_some() },
    })
}

/// The link's figures as of the latest frame (the link panel of `ncasense live`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LinkHealth {
    /// Frames per second over the last two seconds.
    pub frame_rate_hz: f64,
    /// The stream's counters.
    pub stream: StreamStats,
    /// Agents whose estimates reached the bridge with the latest frame.
    pub agents_heard: usize,
}

impl LinkHealth {
    /// The figures of a swarm's estimates arriving at `rate_hz` (no link counters: each node
    /// reads its own sensor).
    pub fn of_estimates(e: &HeardEstimates, rate_hz: f64) -> Self {
        LinkHealth { frame_rate_hz: rate_hz, stream: StreamStats::default(), agents_heard: e.heard }
    }

    /// The figures of `update` and the counters after it.
    pub fn of(update: &FrameUpdate, stream: &StreamStats) -> Self {
        LinkHealth { frame_rate_hz: update.fps, stream: *stream, agents_heard: update.estimates.len() }
    }
}

/// `/diagnostics` for `health` (`None`: no frame yet), `frame_age_s` after its frame: STALE
/// without a frame for 2 s, WARN when frames were lost or damaged since `previous`, else OK.
/// `backlog_dropped` counts the frames the bridge itself dropped because DDS fell behind.
pub fn diagnostics(
    health: Option<&LinkHealth>,
    previous: Option<&LinkHealth>,
    frame_age_s: f64,
    backlog_dropped: u64,
    hardware_id: &str,
    stamp: Time,
) -> DiagnosticArray {
    let h = health.copied().unwrap_or_default();
    let p = previous.copied().unwrap_or_default();
    let s = &h.stream;
    let damaged = |now: &StreamStats, before: &StreamStats| {
        now.dropped > before.dropped || now.crc_errors > before.crc_errors || now.malformed > before.malformed
    };
    let (level, message) = if health.is_none() || frame_age_s > 2.0 {
        (DiagnosticStatus::STALE, "no frames from the board".to_string())
    } else if damaged(s, &p.stream) {
        (DiagnosticStatus::WARN, "frames lost or damaged on the link".to_string())
    } else {
        (DiagnosticStatus::OK, format!("{:.1} frames/s", h.frame_rate_hz))
    };
    let kv = |key: &str, value: String| KeyValue { key: key.to_string(), value };
    DiagnosticArray {
        header: Header { stamp, frame_id: String::new() },
        status: vec![DiagnosticStatus {
            level,
            name: "ncasense: board link".into(),
            message,
            hardware_id: hardware_id.to_string(),
            values: vec![
                kv("frame rate (Hz)", format!("{:.2}", h.frame_rate_hz)),
                kv("frames", s.frames.to_string()),
                kv("dropped", s.dropped.to_string()),
                kv("CRC errors", s.crc_errors.to_string()),
                kv("malformed", s.malformed.to_string()),
                kv("resyncs", s.resyncs.to_string()),
                kv("flagged readings", s.flagged.to_string()),
                kv("agents heard", h.agents_heard.to_string()),
                kv("dropped by the bridge (DDS behind)", backlog_dropped.to_string()),
            ],
        }],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ncasense_device::decoder::DecoderStats;

    const S: i128 = 1_000_000_000;

    #[test]
    fn board_time_keeps_its_spacing_on_the_host_clock() {
        let mut clock = BoardClock::new();
        let t0 = 1_700_000_000 * S;
        assert_eq!(clock.host_nanos(1_000_000, t0), t0, "the first frame anchors");
        // 50 ms later on the board, the host saw it 7 ms late: the board's spacing wins.
        assert_eq!(clock.host_nanos(1_050_000, t0 + 57_000_000), t0 + 50_000_000);
        // The 32-bit counter wraps: time goes on.
        let mut clock = BoardClock::new();
        clock.host_nanos(u32::MAX - 9_999, t0);
        assert_eq!(clock.host_nanos(40_000, t0 + 50_000_000), t0 + 50_000_000);
        // A board that restarts its clock, or one far off the host's, is anchored anew.
        assert_eq!(clock.host_nanos(10, t0 + 60 * S), t0 + 60 * S);
        assert_eq!(clock.host_nanos(5_000_010, t0 + 70 * S), t0 + 70 * S, "5 s on the board, 10 s on the host");
        assert_eq!(clock.host_nanos(5_050_010, t0 + 70 * S + 50_000_000), t0 + 70 * S + 50_000_000);
    }

    fn update(phase: Phase) -> FrameUpdate {
        FrameUpdate {
            seq: 3,
            timestamp_us: 150_000,
            phase,
            codes: vec![0; 4],
            flags: vec![0; 4],
            readings: (phase == Phase::Live).then(|| vec![0.0, 12.5, 1.0, 0.0]),
            estimates: vec![[10.0, -20.0], [30.0, 40.0], [-5.0, 5.0], [0.0, 0.0]],
            mean: [8.75, 6.25],
            spread: 0.0,
            radius90: None,
            fps: 20.0,
            dropped: 0,
            stats: DecoderStats::default(),
        }
    }

    #[test]
    fn a_live_frame_becomes_metres_a_2d_array_and_a_presence() {
        let config = BridgeConfig::new("g", 5.0);
        let stamp = Time { sec: 12, nanosec: 5 };
        assert!(frame_messages(&update(Phase::Baseline), (2, 2), stamp, &config).is_none());
        let m = frame_messages(&update(Phase::Live), (2, 2), stamp, &config).unwrap();
        assert_eq!(m.contact.header, Header { stamp, frame_id: "ncasense_board".into() });
        assert_eq!(m.contact.point, Point { x: 0.00875, y: 0.00625, z: 0.0 });
        assert_eq!(m.agents.poses.len(), 4);
        assert_eq!(m.agents.poses[1].position, Point { x: 0.03, y: 0.04, z: 0.0 });
        assert_eq!(m.agents.poses[1].orientation, Quaternion::IDENTITY);
        let dims: Vec<(String, u32, u32)> =
            m.readings.as_ref().unwrap().layout.dim.iter().map(|d| (d.label.clone(), d.size, d.stride)).collect();
        assert_eq!(dims, vec![("rows [g]".to_string(), 2, 4), ("cols [g]".to_string(), 2, 2)]);
        assert_eq!(m.readings.unwrap().data, vec![0.0, 12.5, 1.0, 0.0]);
        assert!(m.contact_present.data);
        let light = BridgeConfig::new("g", 20.0);
        assert!(!frame_messages(&update(Phase::Live), (2, 2), stamp, &light).unwrap().contact_present.data);
    }

    #[test]
    fn diagnostics_say_stale_warn_or_ok_with_the_link_figures() {
        let stamp = Time::default();
        let none = diagnostics(None, None, 0.0, 0, "/dev/ttyACM0", stamp);
        assert_eq!(none.status[0].level, DiagnosticStatus::STALE);
        let u = update(Phase::Live);
        let mut stream = StreamStats { frames: 40, dropped: 1, crc_errors: 2, flagged: 3, ..StreamStats::default() };
        let first = LinkHealth::of(&u, &stream);
        let d = diagnostics(Some(&first), None, 0.1, 4, "/dev/ttyACM0", stamp);
        assert_eq!(d.status[0].level, DiagnosticStatus::WARN, "losses since the start");
        let value = |d: &DiagnosticArray, key: &str| {
            d.status[0].values.iter().find(|kv| kv.key == key).map(|kv| kv.value.clone()).unwrap()
        };
        assert_eq!(value(&d, "frame rate (Hz)"), "20.00");
        assert_eq!(value(&d, "CRC errors"), "2");
        assert_eq!(value(&d, "flagged readings"), "3");
        assert_eq!(value(&d, "agents heard"), "4");
        assert_eq!(value(&d, "dropped by the bridge (DDS behind)"), "4");
        assert_eq!(d.status[0].hardware_id, "/dev/ttyACM0");
        stream.frames = 60;
        let second = LinkHealth::of(&u, &stream);
        assert_eq!(diagnostics(Some(&second), Some(&first), 0.1, 4, "", stamp).status[0].level, DiagnosticStatus::OK);
        assert_eq!(
            diagnostics(Some(&second), Some(&first), 2.5, 4, "", stamp).status[0].level,
            DiagnosticStatus::STALE
        );
    }

    #[test]
    fn a_swarms_estimates_become_metres_with_silent_agents_at_nan() {
        let config = BridgeConfig::new("g", 5.0);
        let stamp = Time { sec: 7, nanosec: 0 };
        let mut e = HeardEstimates {
            at: std::time::Duration::from_secs(1),
            rows: 1,
            cols: 3,
            agents: vec![Some([10.0, 20.0]), None, Some([30.0, 40.0])],
            mean: Some([20.0, 30.0]),
            spread: Some(14.1),
            radius90: None,
            heard: 3,
            truth: None,
        };
        let m = estimate_messages(&e, stamp, &config).unwrap();
        assert_eq!(m.contact.point, Point { x: 0.02, y: 0.03, z: 0.0 });
        assert_eq!(m.contact.header.frame_id, "ncasense_board");
        assert_eq!(m.agents.poses.len(), 3, "one pose per agent, row-major");
        assert_eq!(m.agents.poses[2].position, Point { x: 0.03, y: 0.04, z: 0.0 });
        assert!(m.agents.poses[1].position.x.is_nan() && m.agents.poses[1].orientation.w == 0.0);
        assert!(m.readings.is_none());
        assert!(m.contact_present.data);
        e.mean = None;
        e.agents = vec![None; 3];
        assert!(estimate_messages(&e, stamp, &config).is_none(), "no agent counts: nothing to publish");
        assert_eq!(LinkHealth::of_estimates(&e, 2.0).agents_heard, 3);
    }
}

//! The bridge onto DDS: a [`BridgeSink`] on the session's loop turns each frame into messages
//! and hands them over through a short queue ([`BACKLOG`] frames; when DDS falls behind the
//! oldest is dropped and counted), and a thread of the bridge's own writes them to DDS and
//! publishes `/diagnostics` once a second. The live loop never waits for the network: no
//! subscriber, a vanished one or a slow reliable one only costs frames on that thread.

use std::collections::VecDeque;
use std::sync::mpsc;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use ncasense_device::estimates::HeardEstimates;
use ncasense_device::session::{FrameUpdate, SinkError, StreamStats, UpdateSink};
use ros2_client::qos::{History, Reliability, WhenFull};
use ros2_client::{Context, ContextOptions, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher, QosProfile};
use serde::Serialize;

use crate::config::{BridgeConfig, ConfigError, StreamQos};
use crate::convert::{
    diagnostics, estimate_messages, frame_messages, unix_nanos_now, BoardClock, FrameMessages, LinkHealth,
};
use crate::msg::{self, MessageType, Time};

/// Frames the hand-off holds before it drops the oldest.
pub const BACKLOG: usize = 8;
/// Samples of the publish latency kept for the summary (the most recent ones).
pub const LATENCY_SAMPLES: usize = 100_000;
/// How often `/diagnostics` is published.
pub const DIAGNOSTICS_PERIOD: Duration = Duration::from_secs(1);
/// How long a reliable write waits for room in the send window before it counts as failed.
pub const RELIABLE_WAIT: Duration = Duration::from_millis(20);

/// Why the bridge cannot start.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// A setting is out of range.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// DDS could not start (no usable network interface, ports taken, ...).
    #[error("ROS 2: DDS could not start on domain {domain} ({what}): {message}")]
    Dds {
        /// The domain asked for.
        domain: u16,
        /// What was being created: the participant, the node, a topic, a publisher.
        what: String,
        /// DDS's own message.
        message: String,
    },
}

/// The publish latency, from the frame's hand-over by the session (decoded, readings made,
/// agents stepped) to the last of its messages written to DDS.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct LatencySummary {
    /// Frames measured.
    pub samples: usize,
    /// Median, us.
    pub median_us: u64,
    /// 99th percentile, us.
    pub p99_us: u64,
    /// Largest, us.
    pub max_us: u64,
}

/// What the bridge did so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct BridgeStats {
    /// Frames the session handed over (baseline frames included).
    pub frames: u64,
    /// Frames whose messages were written to DDS.
    pub published: u64,
    /// Frames dropped from the hand-off because DDS fell behind.
    pub backlog_dropped: u64,
    /// Writes DDS refused (a full reliable window, a closing socket).
    pub write_errors: u64,
    /// `/diagnostics` messages written.
    pub diagnostics: u64,
    /// The publish latency, once a frame was published.
    pub latency: Option<LatencySummary>,
}

struct Pending {
    messages: FrameMessages,
    handed_at: Instant,
}

#[derive(Default)]
struct State {
    pending: VecDeque<Pending>,
    health: Option<(LinkHealth, Instant)>,
    closing: bool,
    stats: BridgeStats,
    latencies_us: Vec<u32>,
    next_latency: usize,
    /// When the latest swarm observation was handed over.
    last_estimates: Option<Instant>,
}

impl State {
    fn record_latency(&mut self, us: u32) {
        if self.latencies_us.len() < LATENCY_SAMPLES {
            self.latencies_us.push(us);
        } else {
            self.latencies_us[self.next_latency] = us;
            self.next_latency = (self.next_latency + 1) % LATENCY_SAMPLES;
        }
    }

    fn stats(&self) -> BridgeStats {
        BridgeStats { latency: summarise(&self.latencies_us), ..self.stats }
    }
}

impl std::fmt::Display for BridgeStats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "ros2: {} frames published, {} dropped (DDS behind), {} write errors, {} diagnostics; ",
            self.published, self.backlog_dropped, self.write_errors, self.diagnostics
        )?;
        match self.latency {
            None => write!(f, "no frame published"),
            Some(l) => {
                write!(f, "decode-to-DDS latency median {} us, p99 {} us, max {} us", l.median_us, l.p99_us, l.max_us)
            }
        }
    }
}

fn summarise(samples: &[u32]) -> Option<LatencySummary> {
    if samples.is_empty() {
        return None;
    }
    let mut sorted = samples.to_vec();
    sorted.sort_unstable();
    let at = |q: f64| u64::from(sorted[((sorted.len() - 1) as f64 * q).round() as usize]);
    Some(LatencySummary { samples: sorted.len(), median_us: at(0.5), p99_us: at(0.99), max_us: at(1.0) })
}

struct Shared {
    state: Mutex<State>,
    wake: Condvar,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, State> {
        // A panic on the DDS thread leaves plain counters behind: keep using them.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Queue one frame's messages (the oldest dropped past [`BACKLOG`]) and wake the DDS
    /// thread; never waits for it.
    fn hand_over(&self, messages: Option<FrameMessages>, health: LinkHealth, handed_at: Instant) {
        let mut state = self.lock();
        state.stats.frames += 1;
        state.health = Some((health, handed_at));
        if let Some(messages) = messages {
            if state.pending.len() >= BACKLOG {
                state.pending.pop_front();
                state.stats.backlog_dropped += 1;
            }
            state.pending.push_back(Pending { messages, handed_at });
        }
        drop(state);
        self.wake.notify_one();
    }
}

/// The running bridge; see the module docs. Dropping it publishes what is still queued and
/// stops the DDS thread.
pub struct Bridge {
    shared: Arc<Shared>,
    config: BridgeConfig,
    board: (usize, usize),
    thread: Option<JoinHandle<()>>,
}

/// The session's side of the bridge: add it with
/// [`ncasense_device::session::LiveSession::add_sink`].
pub struct BridgeSink {
    shared: Arc<Shared>,
    config: BridgeConfig,
    board: (usize, usize),
    clock: BoardClock,
}

/// The DDS entities, created and used on the bridge's thread.
struct Topics {
    // Kept alive for the publishers.
    _node: Node,
    contact: Publisher<msg::PointStamped>,
    agents: Publisher<msg::PoseArray>,
    readings: Publisher<msg::Float32MultiArray>,
    contact_present: Publisher<msg::Bool>,
    diagnostics: Publisher<msg::DiagnosticArray>,
}

fn stream_qos(choice: StreamQos) -> QosProfile {
    let sensor = QosProfile::subscription_default().history(History::KeepLast { depth: 5 });
    match choice {
        StreamQos::SensorData => sensor,
        StreamQos::Reliable => sensor.reliability(Reliability::Reliable { when_full: WhenFull::Wait(RELIABLE_WAIT) }),
    }
}

impl Topics {
    fn create(config: &BridgeConfig) -> Result<Self, BridgeError> {
        let domain = config.domain;
        let dds = |what: &str| {
            let what = what.to_string();
            move |e: &dyn std::fmt::Display| BridgeError::Dds { domain, what, message: e.to_string() }
        };
        let context =
            Context::with_options(ContextOptions::new().domain_id(domain)).map_err(|e| dds("participant")(&e))?;
        let name = NodeName::new(&config.namespace, &config.node).map_err(|e| dds("node name")(&format!("{e:?}")))?;
        let mut node = context
            .new_node(name, NodeOptions::new().enable_rosout(false))
            .map_err(|e| dds("node")(&format!("{e:?}")))?;
        let streams = stream_qos(config.qos);
        let diag_qos = QosProfile::subscription_default()
            .history(History::KeepLast { depth: 10 })
            .reliability(Reliability::Reliable { when_full: WhenFull::Wait(RELIABLE_WAIT) });
        fn publisher<M: Serialize>(
            node: &mut Node,
            namespace: &str,
            topic: &str,
            ty: MessageType,
            qos: &QosProfile,
        ) -> Result<Publisher<M>, String> {
            let name = Name::new(namespace, topic).map_err(|e| format!("topic {topic}: {e:?}"))?;
            let topic = node
                .create_topic(&name, MessageTypeName::new(ty.package, ty.name), qos)
                .map_err(|e| format!("topic {topic}: {e}"))?;
            node.create_publisher(&topic, None).map_err(|e| format!("publisher: {e}"))
        }
        let ns = config.namespace.as_str();
        let topic_err = |e: String| dds("topics")(&e);
        Ok(Topics {
            contact: publisher(&mut node, ns, "contact", msg::POINT_STAMPED, &streams).map_err(topic_err)?,
            agents: publisher(&mut node, ns, "agents", msg::POSE_ARRAY, &streams).map_err(topic_err)?,
            readings: publisher(&mut node, ns, "readings", msg::FLOAT32_MULTI_ARRAY, &streams).map_err(topic_err)?,
            contact_present: publisher(&mut node, ns, "contact_present", msg::BOOL, &streams).map_err(topic_err)?,
            diagnostics: publisher(&mut node, "/", "diagnostics", msg::DIAGNOSTIC_ARRAY, &diag_qos)
                .map_err(topic_err)?,
            _node: node,
        })
    }

    /// Write one frame's messages; the number of writes DDS refused.
    fn publish(&self, m: FrameMessages) -> u64 {
        [
            self.contact.publish(m.contact).is_err(),
            self.agents.publish(m.agents).is_err(),
            m.readings.is_some_and(|r| self.readings.publish(r).is_err()),
            self.contact_present.publish(m.contact_present).is_err(),
        ]
        .into_iter()
        .filter(|failed| *failed)
        .count() as u64
    }
}

impl Bridge {
    /// Check `config`, start DDS (participant, node, the five publishers) for a `rows x cols`
    /// board and the thread that writes to it. Fails with a clear error when a setting is out
    /// of range or DDS cannot start.
    pub fn start(config: BridgeConfig, board: (usize, usize)) -> Result<Self, BridgeError> {
        config.check()?;
        let shared = Arc::new(Shared { state: Mutex::new(State::default()), wake: Condvar::new() });
        let (ready_tx, ready_rx) = mpsc::channel();
        let domain = config.domain;
        let thread = {
            let shared = shared.clone();
            let config = config.clone();
            std::thread::Builder::new()
                .name("ncasense-ros2".into())
                .spawn(move || match Topics::create(&config) {
                    Err(e) => {
                        let _ = ready_tx.send(Err(e));
                    }
                    Ok(topics) => {
                        let _ = ready_tx.send(Ok(()));
                        publish_loop(&shared, &topics, &config);
                    }
                })
                .map_err(|e| BridgeError::Dds { domain, what: "thread".into(), message: e.to_string() })?
        };
        let started = ready_rx.recv().unwrap_or_else(|_| {
            Err(BridgeError::Dds {
                domain: config.domain,
                what: "thread".into(),
                message: "it stopped at start".into(),
            })
        });
        if let Err(e) = started {
            let _ = thread.join();
            return Err(e);
        }
        Ok(Bridge { shared, config, board, thread: Some(thread) })
    }

    /// A sink for the session's loop.
    pub fn sink(&self) -> BridgeSink {
        BridgeSink {
            shared: self.shared.clone(),
            config: self.config.clone(),
            board: self.board,
            clock: BoardClock::new(),
        }
    }

    /// Publish one observation of a swarm's estimates (`ncasense swarm run` and `swarm watch`:
    /// [`estimate_messages`], stamped with the host clock now) as the session's frames are, and
    /// count its agents heard for `/diagnostics`; never waits for DDS. The rate in
    /// `/diagnostics` is that of these calls.
    pub fn publish_estimates(&self, e: &HeardEstimates) {
        let handed_at = Instant::now();
        let messages = estimate_messages(e, Time::from_unix_nanos(unix_nanos_now()), &self.config);
        let rate_hz = {
            let mut state = self.shared.lock();
            let rate = state.last_estimates.map_or(0.0, |t: Instant| 1.0 / handed_at.duration_since(t).as_secs_f64());
            state.last_estimates = Some(handed_at);
            if rate.is_finite() {
                rate
            } else {
                0.0
            }
        };
        self.shared.hand_over(messages, LinkHealth::of_estimates(e, rate_hz), handed_at);
    }

    /// What the bridge did so far.
    pub fn stats(&self) -> BridgeStats {
        self.shared.lock().stats()
    }

    /// Publish what is still queued, stop the DDS thread and say what the bridge did.
    pub fn shutdown(mut self) -> BridgeStats {
        self.stop();
        self.stats()
    }

    fn stop(&mut self) {
        self.shared.lock().closing = true;
        self.shared.wake.notify_all();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        self.stop();
    }
}

fn publish_loop(shared: &Shared, topics: &Topics, config: &BridgeConfig) {
    let mut next_diagnostics = Instant::now();
    let mut previous: Option<LinkHealth> = None;
    loop {
        let mut state = shared.lock();
        while state.pending.is_empty() && !state.closing && Instant::now() < next_diagnostics {
            let wait = next_diagnostics.saturating_duration_since(Instant::now());
            state = shared.wake.wait_timeout(state, wait).unwrap_or_else(|e| e.into_inner()).0;
        }
        if let Some(p) = state.pending.pop_front() {
            drop(state);
            let refused = topics.publish(p.messages);
            let us = p.handed_at.elapsed().as_micros().min(u128::from(u32::MAX)) as u32;
            let mut state = shared.lock();
            state.stats.write_errors += refused;
            if refused == 0 {
                state.stats.published += 1;
                state.record_latency(us);
            }
            continue;
        }
        if state.closing {
            return;
        }
        // The diagnostics are due.
        next_diagnostics += DIAGNOSTICS_PERIOD;
        let health = state.health;
        let dropped = state.stats.backlog_dropped;
        drop(state);
        let age = health.map_or(f64::INFINITY, |(_, at)| at.elapsed().as_secs_f64());
        let now = health.map(|(h, _)| h);
        let message = diagnostics(
            now.as_ref(),
            previous.as_ref(),
            age,
            dropped,
            &config.hardware_id,
            Time::from_unix_nanos(unix_nanos_now()),
        );
        previous = now.or(previous);
        let refused = topics.diagnostics.publish(message).is_err();
        let mut state = shared.lock();
        if refused {
            state.stats.write_errors += 1;
        } else {
            state.stats.diagnostics += 1;
        }
    }
}

impl UpdateSink for BridgeSink {
    fn frame(&mut self, update: &FrameUpdate, stream: &StreamStats) -> Result<(), SinkError> {
        let handed_at = Instant::now();
        let stamp = Time::from_unix_nanos(self.clock.host_nanos(update.timestamp_us, unix_nanos_now()));
        let messages = frame_messages(update, self.board, stamp, &self.config);
        self.shared.hand_over(messages, LinkHealth::of(update, stream), handed_at);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latency_summary_takes_median_p99_and_max() {
        assert_eq!(summarise(&[]), None);
        let samples: Vec<u32> = (1..=1000).rev().collect();
        let s = summarise(&samples).unwrap();
        assert_eq!((s.samples, s.median_us, s.p99_us, s.max_us), (1000, 501, 990, 1000));
    }

    fn live_update(seq: u32) -> FrameUpdate {
        FrameUpdate {
            seq,
            timestamp_us: seq * 50_000,
            phase: ncasense_device::session::Phase::Live,
            codes: vec![0; 4],
            flags: vec![0; 4],
            readings: Some(vec![0.0; 4]),
            estimates: vec![[seq as f32, 0.0]; 4],
            mean: [seq as f32, 0.0],
            spread: 0.0,
            radius90: None,
            fps: 20.0,
            dropped: 0,
            stats: Default::default(),
        }
    }

    #[test]
    fn a_stalled_dds_thread_costs_the_oldest_frames_never_the_live_loop() {
        // No thread takes from the hand-off: the sink must still return at once every time.
        let shared = Arc::new(Shared { state: Mutex::new(State::default()), wake: Condvar::new() });
        let mut sink = BridgeSink {
            shared: shared.clone(),
            config: BridgeConfig::new("g", 5.0),
            board: (2, 2),
            clock: BoardClock::new(),
        };
        let started = Instant::now();
        for seq in 0..20 {
            sink.frame(&live_update(seq), &StreamStats::default()).unwrap();
        }
        assert!(started.elapsed() < Duration::from_secs(1));
        let state = shared.lock();
        assert_eq!((state.stats.frames, state.stats.backlog_dropped), (20, 20 - BACKLOG as u64));
        let kept: Vec<f64> = state.pending.iter().map(|p| p.messages.contact.point.x * 1000.0).collect();
        let newest: Vec<f64> = (20 - BACKLOG as u32..20).map(f64::from).collect();
        assert_eq!(kept, newest, "the newest frames are kept, in order");
        assert_eq!(state.health.unwrap().0.agents_heard, 4);
    }

    #[test]
    fn latency_samples_keep_the_most_recent() {
        let mut state = State::default();
        for us in 0..(LATENCY_SAMPLES as u32 + 10) {
            state.record_latency(us);
        }
        assert_eq!(state.latencies_us.len(), LATENCY_SAMPLES);
        assert_eq!(state.latencies_us[0], LATENCY_SAMPLES as u32, "the oldest were overwritten");
        assert_eq!(state.latencies_us[10], 10);
    }
}

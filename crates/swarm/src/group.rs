//! A group of agent nodes driven by one thread: a priority queue of timed events (each node's
//! next tick, delayed deliveries, scheduled faults) over the nodes' own clocks. Many nodes per
//! thread keep a 1,024-agent board on a few OS threads, while every node still ticks on its
//! own timer. The group does no I/O and reads no clock: the real-time runtime feeds it wall
//! time and network frames, the simulator virtual time and a loopback.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap};
use std::time::Duration;

use ncasense_agent::{UpdateRule, MAX_CHANNELS};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::clock::{ClockSpec, NodeClock};
use crate::fault::{FaultKind, FaultPlan, LinkFaults, Liveness};
use crate::mailbox::Receipt;
use crate::message::{CellId, StateMessage};
use crate::node::{AgentNode, BoardSpec};
use crate::sensor::SensorFeed;

/// Counters of a group (or, summed, of a run).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct GroupStats {
    /// Agents in the group.
    pub agents: u64,
    /// Clock ticks of live agents.
    pub ticks: u64,
    /// Ticks that applied the update rule.
    pub updates: u64,
    /// Messages published.
    pub published: u64,
    /// Publications the transport refused.
    pub publish_errors: u64,
    /// Frames received from the transport.
    pub frames: u64,
    /// Frames that failed to decode.
    pub decode_errors: u64,
    /// Deliveries into a mailbox that it accepted.
    pub delivered: u64,
    /// Deliveries lost to the injected drop probability.
    pub dropped: u64,
    /// Deliveries the mailbox refused (outdated, wrong width, ...).
    pub refused: u64,
    /// Deliveries to a dead agent (discarded).
    pub to_dead: u64,
    /// Agent restarts.
    pub restarts: u64,
}

impl GroupStats {
    /// Add another group's counters.
    pub fn add(&mut self, o: &GroupStats) {
        self.agents += o.agents;
        self.ticks += o.ticks;
        self.updates += o.updates;
        self.published += o.published;
        self.publish_errors += o.publish_errors;
        self.frames += o.frames;
        self.decode_errors += o.decode_errors;
        self.delivered += o.delivered;
        self.dropped += o.dropped;
        self.refused += o.refused;
        self.to_dead += o.to_dead;
        self.restarts += o.restarts;
    }
}

#[derive(Clone, Copy, Debug)]
enum Event {
    Tick(usize),
    Deliver(usize, StateMessage),
    Fault(usize, FaultKind),
}

#[derive(Clone, Copy, Debug)]
struct Scheduled {
    at: Duration,
    order: u64,
    event: Event,
}

impl PartialEq for Scheduled {
    fn eq(&self, other: &Self) -> bool {
        (self.at, self.order) == (other.at, other.order)
    }
}
impl Eq for Scheduled {}
impl PartialOrd for Scheduled {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Scheduled {
    // Reversed: the earliest event is the greatest, so `BinaryHeap` pops it first.
    fn cmp(&self, other: &Self) -> Ordering {
        (other.at, other.order).cmp(&(self.at, self.order))
    }
}

struct Slot {
    node: AgentNode,
    clock: NodeClock,
    live: Liveness,
    ticking: bool,
}

/// Everything a group needs besides its cells.
#[derive(Clone, Debug)]
pub struct GroupConfig {
    /// The board.
    pub board: BoardSpec,
    /// Every node's timer.
    pub clock: ClockSpec,
    /// A neighbour silent for longer than this is absent (zeros).
    pub timeout: Duration,
    /// Faults (only those naming this group's cells apply).
    pub faults: FaultPlan,
    /// Seed of the group's random numbers.
    pub seed: u64,
}

/// A set of nodes with their event queue.
pub struct NodeGroup {
    board: BoardSpec,
    slots: Vec<Slot>,
    index: HashMap<CellId, usize>,
    heap: BinaryHeap<Scheduled>,
    order: u64,
    rng: ChaCha8Rng,
    timeout: Duration,
    link: LinkFaults,
    stats: GroupStats,
}

impl NodeGroup {
    /// Nodes for `cells` (each on the board, no repeats), born at `start` with the readings
    /// of `feed`; their first ticks fall at a random phase within one period of `start`.
    pub fn new(config: &GroupConfig, cells: &[CellId], feed: &dyn SensorFeed, start: Duration) -> Self {
        let board = config.board;
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let mut reading = [0.0f32; MAX_CHANNELS];
        let sensor = board.layout.sensor;
        let mut g = NodeGroup {
            board,
            slots: Vec::with_capacity(cells.len()),
            index: HashMap::with_capacity(cells.len()),
            heap: BinaryHeap::new(),
            order: 0,
            rng: rng.clone(),
            timeout: config.timeout,
            link: config.faults.link,
            stats: GroupStats { agents: cells.len() as u64, ..GroupStats::default() },
        };
        for &cell in cells {
            feed.reading(cell, start, &mut reading[..sensor]);
            let node = AgentNode::new(&board, cell, &reading[..sensor], rng.gen(), start);
            let clock = config.clock.node_clock(&mut rng);
            let first = start + clock.phase(&mut rng);
            let i = g.slots.len();
            g.index.insert(cell, i);
            g.slots.push(Slot { node, clock, live: Liveness::Running, ticking: true });
            g.schedule(first, Event::Tick(i));
        }
        for e in &config.faults.events {
            if let Some(&i) = g.index.get(&e.cell) {
                g.schedule(e.at, Event::Fault(i, e.kind));
            }
        }
        g.rng = rng;
        g
    }

    fn schedule(&mut self, at: Duration, event: Event) {
        self.order += 1;
        self.heap.push(Scheduled { at, order: self.order, event });
    }

    /// When the next event is due (`None`: nothing left, every node is dead or frozen).
    pub fn next_event_at(&self) -> Option<Duration> {
        self.heap.peek().map(|s| s.at)
    }

    /// The group's counters.
    pub fn stats(&self) -> GroupStats {
        self.stats
    }

    /// Each node's cell, current state and liveness.
    pub fn nodes(&self) -> impl Iterator<Item = (CellId, &[f32], Liveness)> {
        self.slots.iter().map(|s| (s.node.cell(), s.node.state(), s.live))
    }

    /// The node at `cell`, if the group holds it.
    pub fn node(&self, cell: CellId) -> Option<&AgentNode> {
        self.index.get(&cell).map(|&i| &self.slots[i].node)
    }

    /// Run every event due at or before `now`; each message to publish goes to `publish`,
    /// which returns whether the transport took it.
    pub fn run_due(
        &mut self,
        now: Duration,
        rule: &UpdateRule<'_>,
        feed: &dyn SensorFeed,
        publish: &mut dyn FnMut(&StateMessage) -> bool,
    ) {
        while self.heap.peek().is_some_and(|s| s.at <= now) {
            let Some(Scheduled { at, event, .. }) = self.heap.pop() else { break };
            match event {
                Event::Tick(i) => self.tick(i, at, now, rule, feed, publish),
                Event::Deliver(i, msg) => self.deliver(i, &msg, now),
                Event::Fault(i, kind) => self.fault(i, kind, now),
            }
        }
    }

    fn tick(
        &mut self,
        i: usize,
        due: Duration,
        now: Duration,
        rule: &UpdateRule<'_>,
        feed: &dyn SensorFeed,
        publish: &mut dyn FnMut(&StateMessage) -> bool,
    ) {
        let slot = &mut self.slots[i];
        if slot.live != Liveness::Running {
            slot.ticking = false;
            return;
        }
        let sensor = self.board.layout.sensor;
        let mut reading = [0.0f32; MAX_CHANNELS];
        feed.reading(slot.node.cell(), now, &mut reading[..sensor]);
        slot.node.set_reading(&reading[..sensor]);
        let fire = slot.clock.fires(&mut self.rng);
        let msg = slot.node.tick(rule, now, fire, self.timeout);
        self.stats.ticks += 1;
        self.stats.updates += fire as u64;
        if publish(&msg) {
            self.stats.published += 1;
        } else {
            self.stats.publish_errors += 1;
        }
        let interval = slot.clock.next_interval(&mut self.rng);
        // A timer that fell behind (a loaded machine) skips the missed ticks, as a real one does.
        let next = if due + interval < now { now + interval } else { due + interval };
        self.schedule(next, Event::Tick(i));
    }

    fn deliver(&mut self, i: usize, msg: &StateMessage, now: Duration) {
        let slot = &mut self.slots[i];
        if slot.live == Liveness::Dead {
            self.stats.to_dead += 1;
            return;
        }
        match slot.node.receive(msg, now) {
            Receipt::Accepted => self.stats.delivered += 1,
            _ => self.stats.refused += 1,
        }
    }

    fn fault(&mut self, i: usize, kind: FaultKind, now: Duration) {
        let incarnation: u32 = self.rng.gen();
        let slot = &mut self.slots[i];
        match kind {
            FaultKind::Kill => slot.live = Liveness::Dead,
            FaultKind::Freeze => {
                if slot.live == Liveness::Running {
                    slot.live = Liveness::Frozen;
                }
            }
            FaultKind::Thaw => {
                if slot.live == Liveness::Frozen {
                    slot.live = Liveness::Running;
                }
            }
            FaultKind::Restart => {
                slot.node.restart(incarnation, now);
                slot.live = Liveness::Running;
                self.stats.restarts += 1;
            }
        }
        let slot = &mut self.slots[i];
        if slot.live == Liveness::Running && !slot.ticking {
            slot.ticking = true;
            let first = now + slot.clock.phase(&mut self.rng);
            self.schedule(first, Event::Tick(i));
        }
    }

    /// Take a frame from the network at `now`: decode it (errors are counted, never fatal)
    /// and hand it to every local node that neighbours its sender, each delivery passing the
    /// link faults (lost, or delayed into the queue).
    pub fn on_frame(&mut self, frame: &[u8], now: Duration) {
        self.stats.frames += 1;
        let msg = match StateMessage::decode(frame) {
            Ok(m) => m,
            Err(_) => {
                self.stats.decode_errors += 1;
                return;
            }
        };
        self.on_message(&msg, now);
    }

    /// Like [`NodeGroup::on_frame`] for an already decoded message.
    pub fn on_message(&mut self, msg: &StateMessage, now: Duration) {
        if !self.board.contains(msg.cell) {
            self.stats.refused += 1;
            return;
        }
        let board = self.board;
        for n in board.neighbours(msg.cell) {
            let Some(&i) = self.index.get(&n) else { continue };
            if self.link.is_perfect() {
                self.deliver(i, msg, now);
                continue;
            }
            match self.link.deliver(&mut self.rng) {
                None => self.stats.dropped += 1,
                Some(d) if d.is_zero() => self.deliver(i, msg, now),
                Some(d) => self.schedule(now + d, Event::Deliver(i, *msg)),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensor::{Frame, FrameSchedule};
    use ncasense_model::{NcaConfig, NcaModel};

    fn setup(faults: FaultPlan) -> (GroupConfig, NcaModel, FrameSchedule) {
        let c = NcaConfig::paper_absolute();
        let board = BoardSpec::for_config(&c, 2, 2);
        let model = NcaModel::random(c, 0.2, &mut ChaCha8Rng::seed_from_u64(9));
        let feed = FrameSchedule::fixed(2, 2, 1, Frame { readings: vec![0.0, 50.0, 0.0, 10.0], truth: None }).unwrap();
        let config =
            GroupConfig { board, clock: ClockSpec::new(100.0), timeout: Duration::from_millis(100), faults, seed: 4 };
        (config, model, feed)
    }

    /// Drive a group alone in virtual time, looping its publications back to itself.
    fn drive(g: &mut NodeGroup, model: &NcaModel, feed: &FrameSchedule, until: Duration) -> Vec<StateMessage> {
        let rule = model.rule().unwrap();
        let mut sent = Vec::new();
        while let Some(t) = g.next_event_at() {
            if t > until {
                break;
            }
            let mut out = Vec::new();
            g.run_due(t, &rule, feed, &mut |m| {
                out.push(m.encode());
                true
            });
            for f in out {
                sent.push(StateMessage::decode(&f).unwrap());
                g.on_frame(&f, t);
            }
        }
        sent
    }

    #[test]
    fn nodes_tick_on_their_own_clocks_and_hear_each_other() {
        let (config, model, feed) = setup(FaultPlan::none());
        let cells: Vec<CellId> = config.board.all_cells().collect();
        let mut g = NodeGroup::new(&config, &cells, &feed, Duration::ZERO);
        let sent = drive(&mut g, &model, &feed, Duration::from_secs(1));
        let s = g.stats();
        // 4 nodes at about 100 Hz (5 % drift) for 1 s.
        assert!((360..=440).contains(&s.ticks), "ticks {}", s.ticks);
        assert_eq!(s.published, s.ticks);
        assert!(s.updates < s.ticks && s.updates > s.ticks / 2, "fire rate 0.8: {} of {}", s.updates, s.ticks);
        // On a 2x2 board every node neighbours the 3 others.
        assert_eq!(s.delivered, 3 * s.published);
        // Interleaved, not in lockstep: consecutive messages mostly come from different cells,
        // and the per-cell tick counts differ.
        let counts: Vec<usize> = cells.iter().map(|c| sent.iter().filter(|m| m.cell == *c).count()).collect();
        assert!(counts.iter().any(|&n| n != counts[0]), "per-cell ticks {counts:?}");
        g.on_frame(&[7, 7, 7], Duration::from_secs(1));
        assert_eq!(g.stats().decode_errors, 1);
    }

    #[test]
    fn kill_freeze_restart_and_lossy_links() {
        let a = CellId::new(0, 0);
        let b = CellId::new(1, 1);
        let mut faults = FaultPlan::none().with(Duration::from_millis(300), a, FaultKind::Kill);
        faults.freeze(b, Duration::from_millis(200), Duration::from_millis(300));
        faults.link = LinkFaults { drop: 0.3, delay: Duration::from_millis(5), jitter: Duration::from_millis(5) };
        let (config, model, feed) = setup(faults.with(Duration::from_millis(700), a, FaultKind::Restart));
        let cells: Vec<CellId> = config.board.all_cells().collect();
        let mut g = NodeGroup::new(&config, &cells, &feed, Duration::ZERO);
        let sent = drive(&mut g, &model, &feed, Duration::from_secs(1));
        let when = |c: CellId| sent.iter().filter(move |m| m.cell == c);
        // a is silent between its death at 300 ms and its restart at 700 ms, then starts a new life.
        let a_msgs: Vec<&StateMessage> = when(a).collect();
        let gap = a_msgs.windows(2).map(|w| w[1].timestamp_us.saturating_sub(w[0].timestamp_us)).max().unwrap();
        assert!(a_msgs.iter().any(|m| m.sequence == 0 && m.incarnation != a_msgs[0].incarnation));
        assert!(gap < 20_000, "timestamps restart with the new life");
        assert_eq!(g.stats().restarts, 1);
        assert!(a_msgs.len() < 70, "a was dead for 40 % of the run: {} messages", a_msgs.len());
        let b_msgs = when(b).count();
        assert!(b_msgs < 80, "b was frozen for 30 % of the run: {b_msgs}");
        let s = g.stats();
        let share = s.dropped as f64 / (s.dropped + s.delivered + s.refused + s.to_dead) as f64;
        assert!((0.2..0.4).contains(&share), "dropped share {share}");
        assert!(s.to_dead > 0);
    }
}

//! One agent as an independent node: its own state, its own sensor reading, its mailbox of
//! neighbour states. It knows nothing else about the board. On each tick of its own clock it
//! gathers a 3x3 block from the mailbox (absent and stale neighbours are zeros, as at the board
//! edge), applies the update rule of [`ncasense_agent`] once, and hands back the message to
//! publish. The node does no I/O and reads no clock: its driver (the real-time [`crate::runtime`]
//! or the virtual-time [`crate::sim`]) says what time it is.

use std::time::Duration;

use ncasense_agent::{
    initial_state, BoardGeometry, Readout, StateLayout, UpdateRule, Variant, BLOCK_CELLS, MAX_CHANNELS,
};

use crate::mailbox::{Mailbox, Receipt};
use crate::message::{CellId, StateMessage};

/// The coil pitch of the paper's board, mm (SPEC §1).
pub const PAPER_PITCH_MM: f32 = 37.5;

/// The board-level facts every node is built with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoardSpec {
    /// Rows of cells.
    pub rows: u16,
    /// Columns of cells.
    pub cols: u16,
    /// Cell pitch in the estimate's units (37.5 mm; 1 tile for the relative variant).
    pub pitch: f32,
    /// The state layout of the model.
    pub layout: StateLayout,
    /// The model's variant.
    pub variant: Variant,
    /// How the model orders its two estimate channels (the reference kit's relative model
    /// outputs `(Δrow, Δcol)`; everything trained here `(x, y)`).
    pub estimate_order: ncasense_model::EstimateOrder,
    /// The model's calibration of the stated 90 % radius (`None`: uncalibrated, no radius is
    /// stated). No agent states a radius (each knows only its neighbours): the onlooker that
    /// assembles an observation makes it from the spread of the agents' reported estimates
    /// ([`crate::observe::board_estimate`]).
    pub uncertainty: Option<ncasense_agent::UncertaintyCalibration>,
}

impl BoardSpec {
    /// Number of cells.
    pub fn cells(&self) -> usize {
        self.rows as usize * self.cols as usize
    }

    /// Every cell, row-major.
    pub fn all_cells(&self) -> impl Iterator<Item = CellId> + '_ {
        (0..self.rows).flat_map(move |r| (0..self.cols).map(move |c| CellId::new(r, c)))
    }

    /// Row-major index of `cell`.
    pub fn index(&self, cell: CellId) -> usize {
        cell.row as usize * self.cols as usize + cell.col as usize
    }

    /// Whether `cell` lies on the board.
    pub fn contains(&self, cell: CellId) -> bool {
        cell.row < self.rows && cell.col < self.cols
    }

    /// Millimetres per unit of the estimates: 1 for a board whose pitch is given in mm, the
    /// paper's pitch ([`PAPER_PITCH_MM`]) for the relative variant's tiles (pitch 1).
    pub fn mm_per_unit(&self) -> f32 {
        if self.variant == Variant::Relative {
            PAPER_PITCH_MM / self.pitch
        } else {
            1.0
        }
    }

    /// The board's geometry for the agent crate's board functions.
    pub fn geometry(&self) -> BoardGeometry {
        BoardGeometry { rows: self.rows as usize, cols: self.cols as usize, pitch: self.pitch }
    }

    /// How an agent's estimate is read out of its state (the agent crate's [`Readout`]).
    pub fn readout(&self) -> Readout {
        Readout { layout: self.layout, variant: self.variant, order: self.estimate_order }
    }

    /// Centre of `cell` in the board frame (SPEC §1).
    pub fn position(&self, cell: CellId) -> [f32; 2] {
        self.geometry().position(self.index(cell))
    }

    /// The on-board neighbours of `cell` (up to 8; the cell itself excluded).
    pub fn neighbours(&self, cell: CellId) -> impl Iterator<Item = CellId> + '_ {
        (-1i32..=1).flat_map(move |dy| {
            (-1i32..=1).filter_map(move |dx| {
                let (r, c) = (cell.row as i32 + dy, cell.col as i32 + dx);
                let ok = (dy, dx) != (0, 0) && r >= 0 && c >= 0 && r < self.rows as i32 && c < self.cols as i32;
                ok.then(|| CellId::new(r as u16, c as u16))
            })
        })
    }
}

/// Counters of one node.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct NodeStats {
    /// Ticks of the node's clock.
    pub ticks: u64,
    /// Ticks that applied the update rule.
    pub updates: u64,
    /// Messages accepted into the mailbox.
    pub accepted: u64,
    /// Messages refused by the mailbox (outdated, not a neighbour, off board, wrong width).
    pub refused: u64,
    /// Times the node was restarted.
    pub restarts: u64,
}

/// One agent.
#[derive(Clone, Debug)]
pub struct AgentNode {
    cell: CellId,
    channels: usize,
    state: [f32; MAX_CHANNELS],
    start: [f32; MAX_CHANNELS],
    layout: StateLayout,
    mailbox: Mailbox,
    incarnation: u32,
    sequence: u32,
    born_at: Duration,
    stats: NodeStats,
}

impl AgentNode {
    /// A node for `cell` in its initial state (SPEC §3: the estimate and constants are the
    /// cell's position for the absolute variant, zero for the relative one; hidden zero), with
    /// sensor `reading`, born at `now` on its driver's clock. `incarnation` should differ
    /// between lives of the same cell (a random number or a start time).
    pub fn new(board: &BoardSpec, cell: CellId, reading: &[f32], incarnation: u32, now: Duration) -> Self {
        let layout = board.layout;
        let channels = layout.channels();
        let mut start = [0.0; MAX_CHANNELS];
        initial_state(&layout, board.variant, board.position(cell), reading, &mut start);
        AgentNode {
            cell,
            channels,
            state: start,
            start,
            layout,
            mailbox: Mailbox::new(cell, board.rows, board.cols, channels),
            incarnation,
            sequence: 0,
            born_at: now,
            stats: NodeStats::default(),
        }
    }

    /// The node's cell.
    pub fn cell(&self) -> CellId {
        self.cell
    }

    /// The current state (`channels` numbers).
    pub fn state(&self) -> &[f32] {
        &self.state[..self.channels]
    }

    /// The current estimate channels.
    pub fn estimate(&self) -> &[f32] {
        &self.state[self.layout.estimate_range()]
    }

    /// The node's counters.
    pub fn stats(&self) -> NodeStats {
        self.stats
    }

    /// The current incarnation.
    pub fn incarnation(&self) -> u32 {
        self.incarnation
    }

    /// The mailbox (ages of the neighbours' latest states).
    pub fn mailbox(&self) -> &Mailbox {
        &self.mailbox
    }

    /// Write a new sensor reading into the sensor channels (extra numbers are ignored,
    /// missing ones are left as they were).
    pub fn set_reading(&mut self, reading: &[f32]) {
        for (ch, v) in self.layout.sensor_range().zip(reading) {
            self.state[ch] = *v;
        }
    }

    /// Offer a neighbour's message received at `now`.
    pub fn receive(&mut self, msg: &StateMessage, now: Duration) -> Receipt {
        let r = self.mailbox.offer(msg, now);
        if r == Receipt::Accepted {
            self.stats.accepted += 1;
        } else {
            self.stats.refused += 1;
        }
        r
    }

    /// One tick at `now`: when `fire` is true, apply `rule` once to the block gathered from the
    /// mailbox (neighbours silent for longer than `timeout` are zeros); then return the
    /// message to publish (sent on every tick, fired or not, so neighbours know the node lives).
    ///
    /// # Panics
    /// If `rule`'s layout differs from the board's the node was built with.
    pub fn tick(&mut self, rule: &UpdateRule<'_>, now: Duration, fire: bool, timeout: Duration) -> StateMessage {
        assert_eq!(rule.layout(), self.layout, "the rule's layout must match the board's");
        self.stats.ticks += 1;
        if fire {
            let c = self.channels;
            let mut block = [0.0f32; BLOCK_CELLS * MAX_CHANNELS];
            self.mailbox.gather(&self.state[..c], now, timeout, &mut block[..BLOCK_CELLS * c]);
            let mut next = [0.0f32; MAX_CHANNELS];
            rule.step(&block[..BLOCK_CELLS * c], &mut next[..c]);
            self.state[..c].copy_from_slice(&next[..c]);
            self.stats.updates += 1;
        }
        self.message(now)
    }

    /// The message describing the current state at `now` (and count it as sent).
    fn message(&mut self, now: Duration) -> StateMessage {
        let ts = now.saturating_sub(self.born_at).as_micros().min(u64::MAX as u128) as u64;
        let m = StateMessage::new(self.cell, self.incarnation, self.sequence, ts, &self.state[..self.channels]);
        self.sequence = self.sequence.wrapping_add(1);
        m
    }

    /// Restart the node at `now` as a new `incarnation`: back to its initial estimate and
    /// hidden state, keeping its current sensor reading; the mailbox is emptied.
    pub fn restart(&mut self, incarnation: u32, now: Duration) {
        let sensor = self.layout.sensor_range();
        let mut reading = [0.0f32; MAX_CHANNELS];
        let n = sensor.len();
        reading[..n].copy_from_slice(&self.state[sensor.clone()]);
        self.state = self.start;
        self.state[sensor].copy_from_slice(&reading[..n]);
        self.mailbox.clear();
        self.incarnation = incarnation;
        self.sequence = 0;
        self.born_at = now;
        self.stats.restarts += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ncasense_agent::{gather_block, step_board};
    use ncasense_model::{NcaConfig, NcaModel};
    use rand::SeedableRng;

    fn board(rows: u16, cols: u16) -> BoardSpec {
        BoardSpec::for_config(&NcaConfig::paper_absolute(), rows, cols)
    }

    #[test]
    fn neighbours_and_indices() {
        let b = board(3, 4);
        assert_eq!(b.neighbours(CellId::new(0, 0)).count(), 3);
        assert_eq!(b.neighbours(CellId::new(1, 1)).count(), 8);
        assert_eq!(b.neighbours(CellId::new(2, 3)).count(), 3);
        assert_eq!(b.index(CellId::new(2, 3)), 11);
        assert_eq!(b.all_cells().count(), 12);
    }

    /// With every neighbour's current state in its mailbox, one tick of every node equals one
    /// synchronous step of the reference board: the node runs the very same rule.
    #[test]
    fn a_full_mailbox_tick_is_the_reference_step() {
        let b = board(3, 3);
        let model = NcaModel::random(NcaConfig::paper_absolute(), 0.3, &mut rand_chacha::ChaCha8Rng::seed_from_u64(5));
        let rule = model.rule().unwrap();
        let readings = [0.0, 10.0, 3.0, 0.0, 250.0, 40.0, 0.0, 0.0, 7.0];
        let mut nodes: Vec<AgentNode> =
            b.all_cells().map(|cell| AgentNode::new(&b, cell, &[readings[b.index(cell)]], 1, Duration::ZERO)).collect();
        let c = b.layout.channels();
        let mut board_state: Vec<f32> = nodes.iter().flat_map(|n| n.state().to_vec()).collect();
        let t = Duration::from_millis(5);
        for round in 0..3 {
            let msgs: Vec<StateMessage> = nodes.iter_mut().map(|n| n.message(t)).collect();
            for n in nodes.iter_mut() {
                for m in &msgs {
                    n.receive(m, t);
                }
            }
            for n in nodes.iter_mut() {
                n.tick(&rule, t, true, Duration::from_secs(1));
            }
            let mut next = vec![0.0; board_state.len()];
            step_board(&rule, 3, 3, &board_state, |_, _| true, &mut next);
            board_state = next;
            for n in &nodes {
                let at = b.index(n.cell()) * c;
                assert_eq!(n.state(), &board_state[at..at + c], "round {round} cell {}", n.cell());
            }
        }
        // Stale neighbours are zeros, like the board edge: a lone node equals a 1x1 board.
        let mut lone = nodes[4].clone();
        let late = t + Duration::from_secs(2);
        lone.tick(&rule, late, true, Duration::from_secs(1));
        let mut block = vec![0.0; 9 * c];
        gather_block(nodes[4].state(), 1, 1, c, 0, 0, &mut block);
        let mut expect = vec![0.0; c];
        rule.step(&block, &mut expect);
        assert_eq!(lone.state(), &expect[..]);
    }

    #[test]
    fn restart_returns_to_the_initial_state_and_keeps_the_reading() {
        let b = board(2, 2);
        let model = NcaModel::random(NcaConfig::paper_absolute(), 0.3, &mut rand_chacha::ChaCha8Rng::seed_from_u64(6));
        let rule = model.rule().unwrap();
        let mut n = AgentNode::new(&b, CellId::new(1, 0), &[5.0], 1, Duration::ZERO);
        let initial = n.state().to_vec();
        for k in 0..4 {
            n.tick(&rule, Duration::from_millis(k), true, Duration::from_secs(1));
        }
        n.set_reading(&[9.0]);
        assert_ne!(n.state(), &initial[..]);
        n.restart(2, Duration::from_secs(3));
        let mut expect = initial.clone();
        expect[4] = 9.0;
        assert_eq!(n.state(), &expect[..]);
        let m = n.tick(&rule, Duration::from_secs(4), false, Duration::from_secs(1));
        assert_eq!((m.incarnation, m.sequence, m.timestamp_us), (2, 0, 1_000_000));
        assert_eq!(n.stats().restarts, 1);
    }
}

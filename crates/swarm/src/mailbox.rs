//! An agent's mailbox: the latest state each of its (up to 8) neighbours sent, with when it
//! arrived on the agent's own clock. The update rule reads its 3x3 block from here; a
//! neighbour that never spoke, is off the board, or has been silent longer than the timeout
//! reads as zeros, exactly like the zero padding at the board edge.

use std::time::Duration;

use ncasense_agent::{BLOCK_CELLS, MAX_CHANNELS};

use crate::message::{CellId, StateMessage};

/// What the mailbox did with an offered message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Receipt {
    /// Stored as the sender's latest state.
    Accepted,
    /// The sender is not one of this cell's 8 neighbours (or is this cell itself).
    NotNeighbour,
    /// The sender lies outside the board.
    OffBoard,
    /// An older (or repeated) message of the same incarnation than the one already held.
    Outdated,
    /// The state has a different channel count than this agent's layout.
    WrongChannels {
        /// Channels in the message.
        found: usize,
        /// Channels this agent expects.
        expected: usize,
    },
}

#[derive(Clone, Copy, Debug)]
struct Slot {
    incarnation: u32,
    sequence: u32,
    received_at: Duration,
    state: [f32; MAX_CHANNELS],
}

/// Latest neighbour states of one cell on a `rows x cols` board.
#[derive(Clone, Debug)]
pub struct Mailbox {
    cell: CellId,
    rows: u16,
    cols: u16,
    channels: usize,
    slots: [Option<Slot>; BLOCK_CELLS],
}

impl Mailbox {
    /// An empty mailbox for `cell`, whose states have `channels` numbers.
    pub fn new(cell: CellId, rows: u16, cols: u16, channels: usize) -> Self {
        Mailbox { cell, rows, cols, channels, slots: [None; BLOCK_CELLS] }
    }

    /// Block index (`dy * 3 + dx`, each 0..3) of `other` relative to this cell, if it is a
    /// neighbour.
    fn slot_of(&self, other: CellId) -> Option<usize> {
        let dy = other.row as i32 - self.cell.row as i32;
        let dx = other.col as i32 - self.cell.col as i32;
        if (dy, dx) == (0, 0) || dy.abs() > 1 || dx.abs() > 1 {
            return None;
        }
        Some(((dy + 1) * 3 + (dx + 1)) as usize)
    }

    /// Offer a received message, arrived at `now` on this agent's clock.
    pub fn offer(&mut self, msg: &StateMessage, now: Duration) -> Receipt {
        if msg.cell.row >= self.rows || msg.cell.col >= self.cols {
            return Receipt::OffBoard;
        }
        let Some(at) = self.slot_of(msg.cell) else {
            return Receipt::NotNeighbour;
        };
        if msg.state().len() != self.channels {
            return Receipt::WrongChannels { found: msg.state().len(), expected: self.channels };
        }
        if let Some(old) = &self.slots[at] {
            if old.incarnation == msg.incarnation && msg.sequence <= old.sequence {
                return Receipt::Outdated;
            }
        }
        let mut state = [0.0; MAX_CHANNELS];
        state[..self.channels].copy_from_slice(msg.state());
        self.slots[at] = Some(Slot { incarnation: msg.incarnation, sequence: msg.sequence, received_at: now, state });
        Receipt::Accepted
    }

    /// How long ago the neighbour at offset (`dy`, `dx`), each in -1..=1, was last heard from
    /// (`None`: never, or not a neighbour).
    pub fn age(&self, dy: i32, dx: i32, now: Duration) -> Option<Duration> {
        if !(-1..=1).contains(&dy) || !(-1..=1).contains(&dx) || (dy, dx) == (0, 0) {
            return None;
        }
        let s = self.slots[((dy + 1) * 3 + (dx + 1)) as usize].as_ref()?;
        Some(now.saturating_sub(s.received_at))
    }

    /// Number of neighbours heard from within `timeout` of `now`.
    pub fn fresh_neighbours(&self, now: Duration, timeout: Duration) -> usize {
        self.slots.iter().flatten().filter(|s| now.saturating_sub(s.received_at) <= timeout).count()
    }

    /// Forget every neighbour (a restarted agent knows nothing).
    pub fn clear(&mut self) {
        self.slots = [None; BLOCK_CELLS];
    }

    /// Fill `block` (`9 * channels`, row-major over the 3x3 neighbourhood) with `own` at the
    /// centre and each neighbour's latest state, or zeros where the neighbour is off the board,
    /// never heard from, or silent for longer than `timeout`. Returns how many neighbours were
    /// fresh.
    pub fn gather(&self, own: &[f32], now: Duration, timeout: Duration, block: &mut [f32]) -> usize {
        let c = self.channels;
        let mut fresh = 0;
        for (k, slot) in self.slots.iter().enumerate() {
            let dst = &mut block[k * c..(k + 1) * c];
            if k == 4 {
                dst.copy_from_slice(&own[..c]);
                continue;
            }
            match slot {
                Some(s) if now.saturating_sub(s.received_at) <= timeout => {
                    dst.copy_from_slice(&s.state[..c]);
                    fresh += 1;
                }
                _ => dst.fill(0.0),
            }
        }
        fresh
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(row: u16, col: u16, inc: u32, seq: u32, v: f32) -> StateMessage {
        StateMessage::new(CellId::new(row, col), inc, seq, 0, &[v, v + 1.0])
    }

    #[test]
    fn neighbours_fill_their_place_and_go_stale() {
        let mut mb = Mailbox::new(CellId::new(1, 1), 3, 3, 2);
        let t = Duration::from_millis;
        assert_eq!(mb.offer(&msg(0, 2, 7, 0, 5.0), t(10)), Receipt::Accepted); // dy -1, dx +1 -> slot 2
        assert_eq!(mb.offer(&msg(2, 1, 7, 0, 9.0), t(40)), Receipt::Accepted); // dy +1, dx 0 -> slot 7
        let mut block = [1.0f32; 18];
        let fresh = mb.gather(&[-1.0, -2.0], t(50), t(100), &mut block);
        assert_eq!(fresh, 2);
        assert_eq!(&block[4..6], &[5.0, 6.0]);
        assert_eq!(&block[8..10], &[-1.0, -2.0]);
        assert_eq!(&block[14..16], &[9.0, 10.0]);
        assert!(block[..4].iter().all(|&v| v == 0.0));
        assert_eq!(mb.age(-1, 1, t(50)), Some(t(40)));
        assert_eq!(mb.age(0, 1, t(50)), None);
        // At 115 ms the first neighbour has been silent 105 ms > 100 ms: absent.
        let fresh = mb.gather(&[-1.0, -2.0], t(115), t(100), &mut block);
        assert_eq!(fresh, 1);
        assert!(block[4..6].iter().all(|&v| v == 0.0));
        assert_eq!(mb.fresh_neighbours(t(115), t(100)), 1);
    }

    #[test]
    fn order_restart_and_bad_senders() {
        let mut mb = Mailbox::new(CellId::new(0, 0), 2, 2, 2);
        let t = Duration::from_millis(1);
        assert_eq!(mb.offer(&msg(0, 1, 1, 5, 1.0), t), Receipt::Accepted);
        assert_eq!(mb.offer(&msg(0, 1, 1, 4, 2.0), t), Receipt::Outdated);
        assert_eq!(mb.offer(&msg(0, 1, 1, 5, 2.0), t), Receipt::Outdated);
        assert_eq!(mb.offer(&msg(0, 1, 2, 0, 3.0), t), Receipt::Accepted, "a new incarnation restarts the count");
        assert_eq!(mb.offer(&msg(0, 0, 1, 9, 0.0), t), Receipt::NotNeighbour);
        assert_eq!(mb.offer(&msg(1, 2, 1, 9, 0.0), t), Receipt::OffBoard);
        let wide = StateMessage::new(CellId::new(1, 1), 1, 0, 0, &[0.0; 3]);
        assert_eq!(mb.offer(&wide, t), Receipt::WrongChannels { found: 3, expected: 2 });
        let mut block = [0.0f32; 18];
        mb.gather(&[0.0, 0.0], t, Duration::from_secs(1), &mut block);
        assert_eq!(&block[10..12], &[3.0, 4.0]);
        mb.clear();
        assert_eq!(mb.fresh_neighbours(t, Duration::from_secs(1)), 0);
    }
}

//! The sequence pool's bookkeeping: where each entry stands (a run and its next frame, or an
//! object lying still), how a fresh entry is drawn, and how an entry moves on after a window.
//! The states themselves live in the trainer; this part has no engine, so it is tested alone.

use rand::Rng;

use super::data::MotionData;

/// Where a pool entry stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Entry {
    /// Frames of a moving object: the entry's next window is frames `next_frame ..
    /// next_frame + window` of run `run` ([`MotionData::runs`]).
    Moving {
        /// The run.
        run: usize,
        /// The first frame of the next window.
        next_frame: usize,
    },
    /// An object lying still: each window draws a fresh static sample whose readings are
    /// written into the carried state (the paper's pool), the same readings every frame.
    Still,
}

/// How fresh entries are drawn.
#[derive(Clone, Debug, PartialEq)]
pub struct EntryDraw {
    /// Runs long enough for a window (indices into [`MotionData::runs`]).
    pub eligible: Vec<usize>,
    /// Frames per window.
    pub window: usize,
    /// Probability that a fresh entry is [`Entry::Still`].
    pub still_share: f32,
}

impl EntryDraw {
    /// The draw for `data` and `window`; `None` when no run has `window` frames.
    pub fn new(data: &MotionData, window: usize, still_share: f32) -> Option<Self> {
        let eligible: Vec<usize> = (0..data.runs.len()).filter(|&r| data.runs[r].frames() >= window).collect();
        (!eligible.is_empty()).then_some(EntryDraw { eligible, window, still_share })
    }

    /// A fresh entry: still with probability `still_share`, otherwise a random eligible run
    /// from a random frame that leaves room for one window.
    pub fn fresh<R: Rng + ?Sized>(&self, data: &MotionData, rng: &mut R) -> Entry {
        if self.still_share > 0.0 && rng.gen::<f32>() < self.still_share {
            return Entry::Still;
        }
        let run = self.eligible[rng.gen_range(0..self.eligible.len())];
        let last_start = data.runs[run].frames() - self.window;
        Entry::Moving { run, next_frame: rng.gen_range(0..=last_start) }
    }

    /// The entry after it ran one window: the next window of the same run, or `None` when
    /// the run has no whole window left (the sequence is finished: draw a fresh entry).
    pub fn advanced(&self, data: &MotionData, entry: Entry) -> Option<Entry> {
        match entry {
            Entry::Still => Some(Entry::Still),
            Entry::Moving { run, next_frame } => {
                let next = next_frame + self.window;
                (next + self.window <= data.runs[run].frames()).then_some(Entry::Moving { run, next_frame: next })
            }
        }
    }
}

//! Where each agent's own reading comes from. A [`SensorFeed`] answers "what does the coil under
//! cell (r, c) read at time t"; every node asks only about its own cell. Feeds: a schedule of
//! fixed frames (readings from a file, the board twin's samples, a recorded data set) and the
//! latest frame of a live source (a serial port reader writes it, the nodes read it).

use std::sync::{Arc, Mutex};
use std::time::Duration;

use crate::message::CellId;

/// A source of per-cell readings over time.
pub trait SensorFeed: Send + Sync {
    /// Write the reading of `cell` at `at` (time since the start of the run) into `out`
    /// (as many numbers as the model has sensor channels).
    fn reading(&self, cell: CellId, at: Duration, out: &mut [f32]);
    /// The true centre of the object at `at`, when the feed knows it (twin, data set).
    fn truth(&self, at: Duration) -> Option<[f32; 2]>;
}

/// One board-wide frame of readings.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Readings, row-major `[rows][cols][sensor channels]`.
    pub readings: Vec<f32>,
    /// The true centre, when known.
    pub truth: Option<[f32; 2]>,
}

/// A feed that was built with the wrong number of readings.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum FeedError {
    /// A frame's length is not `rows * cols * sensor`.
    #[error(
        "frame {frame} has {found} readings; a {rows}x{cols} board with {sensor} sensor channels needs {expected}"
    )]
    FrameLength {
        /// Index of the frame.
        frame: usize,
        /// Readings found.
        found: usize,
        /// Readings expected.
        expected: usize,
        /// Board rows.
        rows: u16,
        /// Board columns.
        cols: u16,
        /// Sensor channels per cell.
        sensor: usize,
    },
    /// No frames at all.
    #[error("a frame schedule needs at least one frame")]
    Empty,
    /// A reading is NaN or infinite.
    #[error("frame {frame}, reading {index} is not a finite number")]
    NonFinite {
        /// Index of the frame.
        frame: usize,
        /// Index of the reading within the frame.
        index: usize,
    },
}

/// Frames shown one after the other, each for `hold`; the last one stays.
#[derive(Clone, Debug)]
pub struct FrameSchedule {
    cols: u16,
    sensor: usize,
    hold: Duration,
    frames: Vec<Frame>,
}

impl FrameSchedule {
    /// A schedule over a `rows x cols` board with `sensor` channels per cell.
    pub fn new(rows: u16, cols: u16, sensor: usize, hold: Duration, frames: Vec<Frame>) -> Result<Self, FeedError> {
        if frames.is_empty() {
            return Err(FeedError::Empty);
        }
        let expected = rows as usize * cols as usize * sensor;
        for (k, f) in frames.iter().enumerate() {
            if f.readings.len() != expected {
                return Err(FeedError::FrameLength { frame: k, found: f.readings.len(), expected, rows, cols, sensor });
            }
            if let Some(index) = f.readings.iter().position(|v| !v.is_finite()) {
                return Err(FeedError::NonFinite { frame: k, index });
            }
        }
        Ok(FrameSchedule { cols, sensor, hold, frames })
    }

    /// A single frame held for the whole run.
    pub fn fixed(rows: u16, cols: u16, sensor: usize, frame: Frame) -> Result<Self, FeedError> {
        Self::new(rows, cols, sensor, Duration::MAX, vec![frame])
    }

    fn frame_at(&self, at: Duration) -> &Frame {
        let k = if self.hold.is_zero() { 0 } else { (at.as_nanos() / self.hold.as_nanos().max(1)) as usize };
        &self.frames[k.min(self.frames.len() - 1)]
    }
}

impl SensorFeed for FrameSchedule {
    fn reading(&self, cell: CellId, at: Duration, out: &mut [f32]) {
        let f = self.frame_at(at);
        let i = (cell.row as usize * self.cols as usize + cell.col as usize) * self.sensor;
        let n = out.len().min(self.sensor);
        out[..n].copy_from_slice(&f.readings[i..i + n]);
    }

    fn truth(&self, at: Duration) -> Option<[f32; 2]> {
        self.frame_at(at).truth
    }
}

/// The latest frame of a live source, shared between the reader that writes it and the
/// nodes that read it.
#[derive(Clone, Debug)]
pub struct LatestFrame {
    cols: u16,
    sensor: usize,
    frame: Arc<Mutex<Frame>>,
}

impl LatestFrame {
    /// Start with `frame` (checked like a schedule's).
    pub fn new(rows: u16, cols: u16, sensor: usize, frame: Frame) -> Result<Self, FeedError> {
        FrameSchedule::fixed(rows, cols, sensor, frame.clone())?;
        Ok(LatestFrame { cols, sensor, frame: Arc::new(Mutex::new(frame)) })
    }

    /// Replace the frame (readings must have the same length as the first one's; a frame of
    /// another length is refused and the old one kept).
    pub fn set(&self, frame: Frame) -> bool {
        let mut f = self.frame.lock().unwrap_or_else(|e| e.into_inner());
        if frame.readings.len() != f.readings.len() || frame.readings.iter().any(|v| !v.is_finite()) {
            return false;
        }
        *f = frame;
        true
    }
}

impl SensorFeed for LatestFrame {
    fn reading(&self, cell: CellId, _at: Duration, out: &mut [f32]) {
        let f = self.frame.lock().unwrap_or_else(|e| e.into_inner());
        let i = (cell.row as usize * self.cols as usize + cell.col as usize) * self.sensor;
        let n = out.len().min(self.sensor);
        out[..n].copy_from_slice(&f.readings[i..i + n]);
    }

    fn truth(&self, _at: Duration) -> Option<[f32; 2]> {
        self.frame.lock().unwrap_or_else(|e| e.into_inner()).truth
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedule_steps_through_frames_and_holds_the_last() {
        let f = |v: f32| Frame { readings: vec![v; 4], truth: Some([v, -v]) };
        let s = FrameSchedule::new(2, 2, 1, Duration::from_secs(1), vec![f(1.0), f(2.0)]).unwrap();
        let mut out = [0.0];
        s.reading(CellId::new(1, 1), Duration::from_millis(999), &mut out);
        assert_eq!(out, [1.0]);
        s.reading(CellId::new(0, 1), Duration::from_millis(1000), &mut out);
        assert_eq!(out, [2.0]);
        assert_eq!(s.truth(Duration::from_secs(60)), Some([2.0, -2.0]));
        let err =
            FrameSchedule::new(2, 2, 1, Duration::from_secs(1), vec![Frame { readings: vec![0.0; 3], truth: None }]);
        assert!(matches!(err, Err(FeedError::FrameLength { frame: 0, found: 3, expected: 4, .. })));
        assert_eq!(FrameSchedule::new(2, 2, 1, Duration::ZERO, vec![]).unwrap_err(), FeedError::Empty);
        let nan = Frame { readings: vec![0.0, f32::NAN, 0.0, 0.0], truth: None };
        assert_eq!(FrameSchedule::fixed(2, 2, 1, nan).unwrap_err(), FeedError::NonFinite { frame: 0, index: 1 });
    }

    #[test]
    fn latest_frame_is_replaced_only_by_a_frame_of_the_same_size() {
        let live = LatestFrame::new(1, 2, 1, Frame { readings: vec![1.0, 2.0], truth: None }).unwrap();
        let mut out = [0.0];
        live.reading(CellId::new(0, 1), Duration::ZERO, &mut out);
        assert_eq!(out, [2.0]);
        assert!(live.set(Frame { readings: vec![5.0, 6.0], truth: Some([0.0, 0.0]) }));
        assert!(!live.set(Frame { readings: vec![5.0], truth: None }));
        live.reading(CellId::new(0, 0), Duration::ZERO, &mut out);
        assert_eq!(out, [5.0]);
        assert_eq!(live.truth(Duration::ZERO), Some([0.0, 0.0]));
    }
}

//! Which readings every node sees at which time: the [`FrameSchedule`]s of a run built from
//! reading lines (a file, or one empty board) or from a board twin's placements.
//!
//! - [`lines_schedule`]: `n` board readings shown one after the other, each for `hold` (by
//!   default the run's duration split evenly), with none, one, or one true centre per line;
//! - [`PlacementPlan`] and [`placements_schedule`]: objects put down one after the other, each
//!   held for `hold` and sampled at [`TWIN_SAMPLE_HZ`]; the samples come from a generator
//!   (the board twin) in its order, object by object, and the plan interleaves them: placement
//!   0 of every object in turn, then placement 1, ...
//!
//! Both flip the rows when asked (models trained with row 0 at +y, see
//! [`ncasense_model::readings`]).

use std::path::PathBuf;
use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::node::BoardSpec;
use crate::sensor::{FeedError, Frame, FrameSchedule};

/// Samples per second of a twin placement.
pub const TWIN_SAMPLE_HZ: f64 = 20.0;

/// Why a schedule cannot be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ScheduleError {
    /// The readings give one number per cell, the model wants more.
    #[error("the readings give one number per cell, but the model has {0} sensor channels")]
    SensorChannels(usize),
    /// A hold time that is not a positive number of seconds below 1e9.
    #[error("hold {0} s; accepted range is > 0 and < 1e9 seconds")]
    Hold(f64),
    /// The true centres do not match the reading lines.
    #[error("{truths} true centres for {lines} reading lines; give none, one, or one per line")]
    TruthCount {
        /// Centres given.
        truths: usize,
        /// Reading lines.
        lines: usize,
    },
    /// No placements asked for.
    #[error("0 placements; accepted range is >= 1")]
    NoPlacements,
    /// No objects to place.
    #[error("no objects to place")]
    NoObjects,
    /// The generator returned another number of samples than the plan asks for.
    #[error("the plan needs {expected} samples ({objects} objects x {per_object} placements x {per_placement}), got {found}")]
    SampleCount {
        /// Samples the plan needs.
        expected: usize,
        /// Samples given.
        found: usize,
        /// Objects of the plan.
        objects: usize,
        /// Placements per object.
        per_object: usize,
        /// Samples per placement.
        per_placement: usize,
    },
    /// A frame does not fit the board.
    #[error(transparent)]
    Feed(#[from] FeedError),
}

/// A hold time in seconds, checked.
pub fn hold_seconds(s: f64) -> Result<Duration, ScheduleError> {
    if !(s > 0.0 && s < 1e9) {
        return Err(ScheduleError::Hold(s));
    }
    Ok(Duration::from_secs_f64(s))
}

fn check_sensor(board: &BoardSpec) -> Result<(), ScheduleError> {
    match board.layout.sensor {
        1 => Ok(()),
        n => Err(ScheduleError::SensorChannels(n)),
    }
}

fn flip(frames: &mut [Frame], board: &BoardSpec, flip_rows: bool) {
    if flip_rows {
        for f in frames {
            ncasense_model::readings::flip_rows(&mut f.readings, board.cols as usize);
        }
    }
}

/// `lines` (each `rows * cols` readings, row-major) shown one after the other, each for `hold`
/// (default: `duration` split evenly over the lines); `truth` is empty, one centre for all
/// lines, or one per line.
pub fn lines_schedule(
    board: &BoardSpec,
    lines: Vec<Vec<f32>>,
    truth: &[[f32; 2]],
    hold: Option<Duration>,
    duration: Duration,
    flip_rows: bool,
) -> Result<FrameSchedule, ScheduleError> {
    check_sensor(board)?;
    let n = lines.len();
    if !(truth.is_empty() || truth.len() == 1 || truth.len() == n) {
        return Err(ScheduleError::TruthCount { truths: truth.len(), lines: n });
    }
    let hold = hold.unwrap_or(duration / n.max(1) as u32);
    let mut frames: Vec<Frame> = lines
        .into_iter()
        .enumerate()
        .map(|(k, readings)| Frame { readings, truth: truth.get(if truth.len() == n { k } else { 0 }).copied() })
        .collect();
    flip(&mut frames, board, flip_rows);
    Ok(FrameSchedule::new(board.rows, board.cols, 1, hold, frames)?)
}

/// A feed of fixed frames, described by what makes them (so that a child process of
/// `swarm run --processes` rebuilds the very frames of its parent from a few settings).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum ScheduledFeed {
    /// The lines of a readings file (one board of zeros without one), see [`lines_schedule`].
    Lines {
        /// The readings file (`ncasense infer`'s format).
        readings: Option<PathBuf>,
        /// None, one, or one true centre per line.
        truth: Vec<[f32; 2]>,
        /// How long each line is shown (default: the run split evenly).
        hold: Option<Duration>,
        /// Reverse the rows of every reading.
        flip_rows: bool,
    },
    /// The board twin's placements, see [`PlacementPlan`].
    Twin {
        /// Placements shown one after the other.
        placements: usize,
        /// The only catalogue object put down (default: the paper's nine in turn).
        object: Option<String>,
        /// Seed of the twin's board, calibration and placements.
        twin_seed: u64,
        /// The uncalibrated readings instead of the calibrated grams.
        uncalibrated: bool,
        /// How long each placement is held (default: the run split evenly).
        hold: Option<Duration>,
        /// Reverse the rows of every reading.
        flip_rows: bool,
    },
}

/// How a run of twin placements is generated and ordered.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PlacementPlan {
    /// Placements shown in the run.
    pub placements: usize,
    /// Objects the generator places.
    pub objects: usize,
    /// Placements the generator makes of each object.
    pub per_object: usize,
    /// Samples of each placement (at [`TWIN_SAMPLE_HZ`]).
    pub samples_per_placement: usize,
}

impl PlacementPlan {
    /// `placements` placements of `objects` objects in turn, each held for `hold` (default:
    /// `duration` split evenly over the placements).
    pub fn new(
        placements: usize,
        objects: usize,
        hold: Option<Duration>,
        duration: Duration,
    ) -> Result<Self, ScheduleError> {
        if placements == 0 {
            return Err(ScheduleError::NoPlacements);
        }
        if objects == 0 {
            return Err(ScheduleError::NoObjects);
        }
        let hold = hold.unwrap_or(duration / placements as u32);
        Ok(PlacementPlan {
            placements,
            objects,
            per_object: placements.div_ceil(objects),
            samples_per_placement: ((hold.as_secs_f64() * TWIN_SAMPLE_HZ).ceil() as usize).max(1),
        })
    }

    /// The generator's placement indices in the order they are shown: placement k of each
    /// object in turn, then placement k + 1.
    pub fn order(&self) -> impl Iterator<Item = usize> {
        let (per, objects) = (self.per_object, self.objects);
        (0..per).flat_map(move |k| (0..objects).map(move |o| o * per + k)).take(self.placements)
    }
}

/// The schedule of `plan` from the generator's `samples` (readings and true centre, object by
/// object, placement by placement, `samples_per_placement` each), one sample per
/// 1 / [`TWIN_SAMPLE_HZ`] seconds.
pub fn placements_schedule(
    board: &BoardSpec,
    plan: &PlacementPlan,
    samples: &[(Vec<f32>, [f32; 2])],
    flip_rows: bool,
) -> Result<FrameSchedule, ScheduleError> {
    check_sensor(board)?;
    let spp = plan.samples_per_placement;
    let expected = plan.objects * plan.per_object * spp;
    if samples.len() != expected {
        return Err(ScheduleError::SampleCount {
            expected,
            found: samples.len(),
            objects: plan.objects,
            per_object: plan.per_object,
            per_placement: spp,
        });
    }
    let mut frames: Vec<Frame> = plan
        .order()
        .flat_map(|p| &samples[p * spp..(p + 1) * spp])
        .map(|(readings, centre)| Frame { readings: readings.clone(), truth: Some(*centre) })
        .collect();
    flip(&mut frames, board, flip_rows);
    let step = Duration::from_secs_f64(1.0 / TWIN_SAMPLE_HZ);
    Ok(FrameSchedule::new(board.rows, board.cols, 1, step, frames)?)
}

/// Why [`scheduled_frames`] cannot build a feed's frames.
#[derive(Debug, thiserror::Error)]
pub enum FeedBuildError {
    /// The readings file cannot be read.
    #[error("reading {}", path.display())]
    Readings {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: ncasense_model::readings::ReadingsFileError,
    },
    /// The true centres do not match the reading lines.
    #[error("{truths} --truth values for {lines} reading lines; give none, one, or one per line")]
    TruthCount {
        /// Centres given.
        truths: usize,
        /// Reading lines.
        lines: usize,
    },
    /// The placements cannot be planned.
    #[error("--placements or --hold")]
    Plan(#[source] ScheduleError),
    /// The twin's objects or readings.
    #[error(transparent)]
    Twin(#[from] ncasense_device::twin_source::TwinPlacementsError),
    /// The frames do not fit the board.
    #[error(transparent)]
    Schedule(#[from] ScheduleError),
}

/// The frames of `feed` over a run of `duration`: its reading lines (see [`lines_schedule`]),
/// or its twin placements (see [`PlacementPlan`]) generated by the board twin of the data sets.
pub fn scheduled_frames(
    feed: &ScheduledFeed,
    board: &BoardSpec,
    duration: Duration,
) -> Result<FrameSchedule, FeedBuildError> {
    use ncasense_device::twin_source::{placement_samples, twin_objects};
    match feed {
        ScheduledFeed::Lines { readings, truth, hold, flip_rows } => {
            let lines: Vec<Vec<f32>> = match readings {
                Some(path) => ncasense_model::readings::read_readings(path, board.cells())
                    .map_err(|source| FeedBuildError::Readings { path: path.clone(), source })?
                    .into_iter()
                    .map(|l| l.values)
                    .collect(),
                None => vec![vec![0.0; board.cells()]],
            };
            match lines_schedule(board, lines, truth, *hold, duration, *flip_rows) {
                Err(ScheduleError::TruthCount { truths, lines }) => Err(FeedBuildError::TruthCount { truths, lines }),
                other => Ok(other?),
            }
        }
        ScheduledFeed::Twin { object, twin_seed, placements, uncalibrated, hold, flip_rows } => {
            let objects = twin_objects(object.as_deref())?;
            let plan = PlacementPlan::new(*placements, objects.len(), *hold, duration).map_err(FeedBuildError::Plan)?;
            let size = (board.rows as usize, board.cols as usize);
            let per = (plan.per_object, plan.samples_per_placement);
            let samples = placement_samples(size, objects, *twin_seed, per, *uncalibrated)?;
            Ok(placements_schedule(board, &plan, &samples, *flip_rows)?)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::message::CellId;
    use crate::sensor::SensorFeed;
    use ncasense_model::NcaConfig;

    /// A 2x2 board of the paper's absolute model.
    fn board() -> BoardSpec {
        BoardSpec::for_config(&NcaConfig::paper_absolute(), 2, 2)
    }

    fn read(s: &FrameSchedule, row: u16, col: u16, at_ms: u64) -> f32 {
        let mut out = [f32::NAN];
        s.reading(CellId::new(row, col), Duration::from_millis(at_ms), &mut out);
        out[0]
    }

    #[test]
    fn lines_split_the_run_and_carry_their_truth() {
        let lines = vec![vec![1.0, 2.0, 3.0, 4.0], vec![5.0, 6.0, 7.0, 8.0]];
        let truth = [[1.0, 1.0], [2.0, 2.0]];
        let s = lines_schedule(&board(), lines.clone(), &truth, None, Duration::from_secs(4), false).unwrap();
        assert_eq!((read(&s, 0, 1, 1999), read(&s, 0, 1, 2000)), (2.0, 6.0), "2 s per line");
        assert_eq!(s.truth(Duration::from_secs(3)), Some([2.0, 2.0]));
        // One centre for all lines; rows flipped; a given hold.
        let hold = Some(Duration::from_secs(1));
        let s = lines_schedule(&board(), lines.clone(), &truth[..1], hold, Duration::from_secs(9), true).unwrap();
        assert_eq!((read(&s, 0, 0, 0), read(&s, 1, 0, 0), read(&s, 0, 0, 1000)), (3.0, 1.0, 7.0));
        assert_eq!(s.truth(Duration::from_secs(5)), Some([1.0, 1.0]));
        let three = [[0.0, 0.0]; 3];
        let e = lines_schedule(&board(), lines, &three, None, Duration::from_secs(1), false).unwrap_err();
        assert_eq!(e, ScheduleError::TruthCount { truths: 3, lines: 2 });
        assert_eq!(hold_seconds(0.0).unwrap_err(), ScheduleError::Hold(0.0));
        assert!(hold_seconds(f64::NAN).is_err());
    }

    #[test]
    fn placements_interleave_the_objects_at_20_hz() {
        // 3 placements of 2 objects held 0.1 s: 2 per object, 2 samples each.
        let plan = PlacementPlan::new(3, 2, Some(Duration::from_millis(100)), Duration::from_secs(60)).unwrap();
        assert_eq!((plan.per_object, plan.samples_per_placement), (2, 2));
        assert_eq!(plan.order().collect::<Vec<_>>(), vec![0, 2, 1], "A0, B0, A1");
        // Sample k reads k on every coil; its centre is (k, -k).
        let samples: Vec<(Vec<f32>, [f32; 2])> = (0..8).map(|k| (vec![k as f32; 4], [k as f32, -(k as f32)])).collect();
        let s = placements_schedule(&board(), &plan, &samples, false).unwrap();
        let seen: Vec<f32> = (0..6).map(|k| read(&s, 1, 1, k * 50)).collect();
        assert_eq!(seen, vec![0.0, 1.0, 4.0, 5.0, 2.0, 3.0]);
        assert_eq!(s.truth(Duration::from_millis(100)), Some([4.0, -4.0]));
        assert_eq!(read(&s, 0, 0, 10_000), 3.0, "the last sample stays");
        let e = placements_schedule(&board(), &plan, &samples[..7], false).unwrap_err();
        assert!(matches!(e, ScheduleError::SampleCount { expected: 8, found: 7, .. }), "{e:?}");
        assert_eq!(PlacementPlan::new(0, 2, None, Duration::from_secs(1)).unwrap_err(), ScheduleError::NoPlacements);
        // Without a hold the run is split over the placements: 4 s / 2 = 2 s = 40 samples.
        let plan = PlacementPlan::new(2, 9, None, Duration::from_secs(4)).unwrap();
        assert_eq!((plan.per_object, plan.samples_per_placement), (1, 40));
    }

    #[test]
    fn feeds_build_their_frames() {
        let board4 = BoardSpec::for_config(&NcaConfig::paper_absolute(), 4, 4);
        let twin = |object: Option<&str>, placements| ScheduledFeed::Twin {
            placements,
            object: object.map(str::to_string),
            twin_seed: 1,
            uncalibrated: false,
            hold: Some(Duration::from_millis(100)),
            flip_rows: false,
        };
        // Two placements of A, each held 0.1 s (2 samples), then the last sample stays.
        let s = scheduled_frames(&twin(Some("A"), 2), &board4, Duration::from_secs(1)).unwrap();
        let (first, second) = (s.truth(Duration::ZERO).unwrap(), s.truth(Duration::from_millis(100)).unwrap());
        assert_ne!(first, second, "the second placement is elsewhere");
        let e = scheduled_frames(&twin(Some("nope"), 2), &board4, Duration::from_secs(1)).unwrap_err();
        assert!(e.to_string().contains("--object \"nope\" is not in the catalogue"), "{e}");
        let e = scheduled_frames(&twin(None, 0), &board4, Duration::from_secs(1)).unwrap_err();
        assert!(matches!(e, FeedBuildError::Plan(ScheduleError::NoPlacements)), "{e:?}");
        // No readings file: one empty board; two centres for it are refused by flag.
        let lines = |truth: Vec<[f32; 2]>| ScheduledFeed::Lines { readings: None, truth, hold: None, flip_rows: false };
        let s = scheduled_frames(&lines(vec![[1.0, 2.0]]), &board(), Duration::from_secs(1)).unwrap();
        assert_eq!((read(&s, 1, 1, 500), s.truth(Duration::ZERO)), (0.0, Some([1.0, 2.0])));
        let e = scheduled_frames(&lines(vec![[0.0; 2]; 2]), &board(), Duration::from_secs(1)).unwrap_err();
        assert_eq!(e.to_string(), "2 --truth values for 1 reading lines; give none, one, or one per line");
        let missing = ScheduledFeed::Lines {
            readings: Some(PathBuf::from("/nonexistent/readings.txt")),
            truth: vec![],
            hold: None,
            flip_rows: false,
        };
        let e = scheduled_frames(&missing, &board(), Duration::from_secs(1)).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/readings.txt"), "{e}");
    }
}

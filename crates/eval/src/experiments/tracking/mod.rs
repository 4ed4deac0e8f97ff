//! Tracking a moving object with a model trained on objects lying still: the model runs frame
//! by frame through each sequence of a moving-object data set (format version 2), and its
//! board estimate at every frame is scored against that frame's true centre.
//!
//! Two ways of running ([`Running`]): the agents' state **carried** from frame to frame, the
//! new readings written into the sensor channel and `N` asynchronous steps run per frame (what
//! `ncasense live` does), or **reset** every frame (fresh initial state from the frame's
//! readings, then `N` steps: the static protocol applied to each frame alone). For each way
//! [`score_tracks`] gives the mean error (frames after a warm-up) and the **lag**: the delay `d` for
//! which the estimate at time `t` lies closest on average to the truth at `t - d`
//! ([`estimate_lag`], searched in steps of a few milliseconds with the truth interpolated
//! between frames). [`tracking_table`] measures both against the object's speed and the steps
//! per frame on the board twin, which is what `cargo run --release -p ncasense-eval --example
//! tracking` prints.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use ncasense_data::motion::{MotionKind, MotionSettings};
use ncasense_data::{generate_motion, Dataset, DatasetError, GenerateOptions, ReadingKind};
use ncasense_engine::{BoardShape, Engine, EngineError, ForwardOptions};
use ncasense_model::NcaModel;

mod lag;

use lag::distance;
#[cfg(test)]
use lag::truth_at;
pub use lag::{agents_lag, estimate_lag, mean_error_at_delay, Lag, LagSearch};

/// How the agents go from one frame to the next.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Running {
    /// State carried over; new readings written in; `N` steps per frame (as `live`).
    Carried,
    /// Fresh initial state from each frame's readings, then `N` steps.
    Reset,
    /// A model trained for motion ([`TrackingSettings::motion_model`], `ncasense train
    /// --motion`), its state carried as [`Running::Carried`].
    MotionTrained,
}

impl Running {
    /// The name in tables.
    pub fn name(self) -> &'static str {
        match self {
            Running::Carried => "carried",
            Running::Reset => "reset",
            Running::MotionTrained => "motion-trained",
        }
    }
}

/// Why tracking could not run.
#[derive(Debug, thiserror::Error)]
pub enum TrackingError {
    /// The data set has no sequence with a stored frame.
    #[error("the data set has no sequences (generate one with `data generate --motion ...`)")]
    NoSequences,
    /// The model's board is not the data's, or it is not a one-sensor absolute model.
    #[error("{0}")]
    Model(String),
    /// A setting is out of range.
    #[error("{0}")]
    Setting(String),
    /// The engine refused a run.
    #[error("engine: {0}")]
    Engine(#[from] EngineError),
    /// The data set could not be generated.
    #[error(transparent)]
    Data(#[from] DatasetError),
}

/// The most steps per frame accepted.
pub const MAX_STEPS_PER_FRAME: usize = 1000;

/// One sequence as the model sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct SequenceTrack {
    /// Frames per second.
    pub frame_rate_hz: f64,
    /// The frame index of each stored frame (increasing; gaps where the board was empty).
    pub frames: Vec<u32>,
    /// The true centre at each stored frame, mm.
    pub truth: Vec<[f32; 2]>,
    /// The readings of each stored frame, `rows * cols` each, row-major.
    pub readings: Vec<Vec<f32>>,
    /// The board estimate after each stored frame (filled by [`run_tracks`]; `None` where no
    /// agent counts).
    pub estimates: Vec<Option<[f32; 2]>>,
}

/// Each sequence of `data` with its readings of `kind` (below `threshold` set to 0).
pub fn sequence_tracks(data: &Dataset, kind: ReadingKind, threshold: Option<f32>) -> Vec<SequenceTrack> {
    data.sequences()
        .into_iter()
        .map(|q| {
            let info = &data.info.sequences[q.id as usize];
            let samples: Vec<_> = q.samples.iter().map(|&i| &data.samples[i]).collect();
            SequenceTrack {
                frame_rate_hz: info.frame_rate_hz,
                frames: samples.iter().map(|s| s.frame.map_or(0, |f| f.frame)).collect(),
                truth: samples.iter().map(|s| s.centre).collect(),
                readings: samples
                    .iter()
                    .map(|s| {
                        s.readings(kind)
                            .iter()
                            .map(|&v| if threshold.is_some_and(|t| v < t) { 0.0 } else { v })
                            .collect()
                    })
                    .collect(),
                estimates: Vec::new(),
            }
        })
        .collect()
}

/// Run `model` through every track (all tracks in one batch), `steps_per_frame` steps per
/// frame, the state carried or reset; fills each track's `estimates`. A track shorter than
/// the longest keeps its last readings until the batch ends (its later estimates are not
/// read). `seed` drives the fire masks.
pub fn run_tracks(
    model: &NcaModel,
    rows: usize,
    cols: usize,
    tracks: &mut [SequenceTrack],
    running: Running,
    steps_per_frame: usize,
    seed: u64,
) -> Result<(), TrackingError> {
    if !(1..=MAX_STEPS_PER_FRAME).contains(&steps_per_frame) {
        return Err(TrackingError::Setting(format!(
            "steps per frame {steps_per_frame}: accepted range is 1..={MAX_STEPS_PER_FRAME}"
        )));
    }
    if model.config.layout.sensor != 1 {
        return Err(TrackingError::Model(format!(
            "the model reads {} sensor channels per cell; a data set gives 1",
            model.config.layout.sensor
        )));
    }
    let cells = rows * cols;
    if let Some(bad) = tracks.iter().flat_map(|t| &t.readings).find(|r| r.len() != cells) {
        return Err(TrackingError::Model(format!(
            "a frame has {} readings but the board is {rows}x{cols} ({cells} cells)",
            bad.len()
        )));
    }
    let engine = Engine::new(model)?;
    let b = tracks.len();
    let longest = tracks.iter().map(|t| t.readings.len()).max().unwrap_or(0);
    if b == 0 || longest == 0 {
        return Err(TrackingError::NoSequences);
    }
    let shape = BoardShape::new(b, rows, cols);
    let frame_readings = |k: usize| -> Vec<f32> {
        tracks.iter().flat_map(|t| t.readings[k.min(t.readings.len() - 1)].iter().copied()).collect()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let options = ForwardOptions::rate(model.config.fire_rate.clamp(0.0, 1.0));
    let c = model.config.layout.channels();
    let v = model.config.layout.sensor_range().start;
    let mut state = engine.initial_states(shape, &frame_readings(0))?;
    let mut estimates = vec![Vec::with_capacity(longest); b];
    for k in 0..longest {
        let readings = frame_readings(k);
        match running {
            Running::Reset => state = engine.initial_states(shape, &readings)?,
            Running::Carried | Running::MotionTrained => {
                for (g, r) in readings.iter().enumerate() {
                    state[g * c + v] = *r;
                }
            }
        }
        engine.forward(shape, &mut state, steps_per_frame, &options, &mut rng)?;
        for (e, m) in estimates.iter_mut().zip(engine.mean_estimates(shape, &state, None)?) {
            e.push(m);
        }
    }
    for (t, mut e) in tracks.iter_mut().zip(estimates) {
        e.truncate(t.readings.len());
        t.estimates = e;
    }
    Ok(())
}

/// What [`score_tracks`] measures for one way of running.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct TrackingPoint {
    /// The object's speed, mm/s.
    pub speed_mm_s: f64,
    /// Carried or reset.
    pub running: Running,
    /// Steps per frame.
    pub steps_per_frame: usize,
    /// Mean error over the frames after the warm-up, mm.
    pub mean_error_mm: f64,
    /// The lag (`None` for an object that does not move).
    pub lag: Option<Lag>,
    /// The lag against a reference run instead of the truth ([`agents_lag`]: what the
    /// agents' dynamics add to the static model; `None` without a reference or motion).
    pub agents_lag: Option<Lag>,
    /// Frames scored.
    pub frames: usize,
}

/// Score `tracks` that [`run_tracks`] has filled (run `running`, `steps_per_frame` steps per
/// frame, objects at `speed_mm_s`): the mean error after the warm-up and the lag.
pub fn score_tracks(
    tracks: &[SequenceTrack],
    running: Running,
    steps_per_frame: usize,
    speed_mm_s: f64,
    search: LagSearch,
) -> Result<TrackingPoint, TrackingError> {
    let warmup = search.warmup_frames;
    let mean = mean_error_at_delay(tracks, warmup, 0.0).ok_or_else(|| {
        TrackingError::Setting(format!("no frame after the warm-up of {warmup} frames has an estimate"))
    })?;
    let frames = tracks.iter().map(|t| t.frames.iter().filter(|&&f| f >= warmup).count()).sum();
    let lag = estimate_lag(tracks, warmup, search.max_ms, search.step_ms);
    Ok(TrackingPoint { speed_mm_s, running, steps_per_frame, mean_error_mm: mean, lag, frames, agents_lag: None })
}

/// What [`tracking_table`] measures.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackingSettings {
    /// Object speeds, mm/s.
    pub speeds_mm_s: Vec<f64>,
    /// Steps per frame.
    pub steps_per_frame: Vec<usize>,
    /// Ways of running.
    pub runnings: Vec<Running>,
    /// The path (line, circle or walk; `frames`, `sequences`, `frame_rate_hz`, radius, turn
    /// and rotation rate from here, the speed from `speeds_mm_s`).
    pub motion: MotionSettings,
    /// Readings the model reads.
    pub kind: ReadingKind,
    /// Readings below this set to 0.
    pub threshold: Option<f32>,
    /// Warm-up and lag search.
    pub search: LagSearch,
    /// Seed of the fire masks.
    pub seed: u64,
    /// Steps per frame of the reference run (reset every frame) that [`agents_lag`] compares
    /// with, each run with its own model (the motion-trained run with the motion model's);
    /// `None`: no agents' lag.
    pub reference_steps: Option<usize>,
    /// The model that [`Running::MotionTrained`] runs (the static model runs the others).
    pub motion_model: Option<NcaModel>,
}

impl Default for TrackingSettings {
    /// The grid: 0, 25, 50, 100, 150 mm/s; 1, 2, 5, 10 steps per frame; carried and
    /// reset; straight lines of 100 frames at 20 Hz, 2 per object; calibrated readings.
    fn default() -> Self {
        TrackingSettings {
            speeds_mm_s: vec![0.0, 25.0, 50.0, 100.0, 150.0],
            steps_per_frame: vec![1, 2, 5, 10],
            runnings: vec![Running::Carried, Running::Reset],
            motion: MotionSettings {
                kind: Some(MotionKind::Line),
                frames: 100,
                sequences: 2,
                ..MotionSettings::default()
            },
            kind: ReadingKind::Calibrated,
            threshold: None,
            search: LagSearch::default(),
            seed: 1,
            reference_steps: Some(20),
            motion_model: None,
        }
    }
}

/// For every speed: moving-object sequences from the twin of `twin` (its objects, seed and
/// board; the motion of `settings`), then `model` run every way at every step count. Points
/// in the order speed, running, steps.
pub fn tracking_table(
    model: &NcaModel,
    twin: &GenerateOptions,
    settings: &TrackingSettings,
) -> Result<Vec<TrackingPoint>, TrackingError> {
    let mut out = Vec::new();
    for &speed in &settings.speeds_mm_s {
        let motion = MotionSettings { speed_mm_s: speed, ..settings.motion.clone() };
        let data = generate_motion(twin, &motion)?.dataset;
        let tracks = sequence_tracks(&data, settings.kind, settings.threshold);
        if tracks.is_empty() {
            return Err(TrackingError::NoSequences);
        }
        let (rows, cols) = (data.info.geometry.rows, data.info.geometry.cols);
        // The agents' lag compares a run with its own model reset every frame: the static
        // model's reference for its runs, the motion model's for the motion-trained one.
        let reference_of = |m: &NcaModel| -> Result<Option<Vec<SequenceTrack>>, TrackingError> {
            match settings.reference_steps {
                Some(n) => {
                    let mut r = tracks.clone();
                    run_tracks(m, rows, cols, &mut r, Running::Reset, n, settings.seed ^ 0x5EED)?;
                    Ok(Some(r))
                }
                None => Ok(None),
            }
        };
        let reference = reference_of(model)?;
        let mut motion_reference = None;
        for &running in &settings.runnings {
            let (runner, reference) = match (running, &settings.motion_model) {
                (Running::MotionTrained, Some(m)) => {
                    if motion_reference.is_none() {
                        motion_reference = Some(reference_of(m)?);
                    }
                    (m, motion_reference.as_ref().and_then(Option::as_ref))
                }
                (Running::MotionTrained, None) => {
                    return Err(TrackingError::Setting("the motion-trained run needs a motion model".into()))
                }
                _ => (model, reference.as_ref()),
            };
            for &n in &settings.steps_per_frame {
                let mut t = tracks.clone();
                run_tracks(runner, rows, cols, &mut t, running, n, settings.seed)?;
                let mut p = score_tracks(&t, running, n, speed, settings.search)?;
                p.agents_lag = reference.and_then(|r| agents_lag(&t, r, settings.search));
                out.push(p);
            }
        }
    }
    Ok(out)
}

/// The mean speed of the true centre over `tracks`, mm/s (path length over duration, frames
/// across gaps left out).
pub fn mean_speed(tracks: &[SequenceTrack]) -> f64 {
    let (mut length, mut seconds) = (0.0, 0.0);
    for t in tracks {
        for (w, f) in t.truth.windows(2).zip(t.frames.windows(2)) {
            if f[1] == f[0] + 1 {
                length += distance(w[0], w[1]);
                seconds += 1.0 / t.frame_rate_hz;
            }
        }
    }
    if seconds > 0.0 {
        length / seconds
    } else {
        0.0
    }
}

/// Tracking on a data set's own sequences (what `ncasense eval` adds for a data set with
/// sequences): `model` run both ways at 1, 2, 5 and 10 steps per frame, the speed the
/// sequences' mean speed, the agents' lag against a reset run of 20 steps per frame; `None`
/// when the data set has no sequences.
pub fn track_dataset(
    model: &NcaModel,
    data: &Dataset,
    kind: ReadingKind,
    threshold: Option<f32>,
    seed: u64,
) -> Result<Option<Vec<TrackingPoint>>, TrackingError> {
    let tracks = sequence_tracks(data, kind, threshold);
    if tracks.is_empty() {
        return Ok(None);
    }
    let speed = (mean_speed(&tracks) * 10.0).round() / 10.0;
    let (rows, cols) = (data.info.geometry.rows, data.info.geometry.cols);
    let mut reference = tracks.clone();
    run_tracks(model, rows, cols, &mut reference, Running::Reset, 20, seed ^ 0x5EED)?;
    let mut out = Vec::new();
    for running in [Running::Carried, Running::Reset] {
        for n in [1, 2, 5, 10] {
            let mut t = tracks.clone();
            run_tracks(model, rows, cols, &mut t, running, n, seed)?;
            let mut p = score_tracks(&t, running, n, speed, LagSearch::default())?;
            p.agents_lag = agents_lag(&t, &reference, LagSearch::default());
            out.push(p);
        }
    }
    Ok(Some(out))
}

/// The points as a Markdown table: one row per speed and way of running, one column per
/// step count, each cell `error mm / lag ms`, followed by the agents' lag in parentheses when
/// measured.
pub fn markdown_table(points: &[TrackingPoint]) -> String {
    let mut steps: Vec<usize> = points.iter().map(|p| p.steps_per_frame).collect();
    steps.sort_unstable();
    steps.dedup();
    let mut s = String::from("| speed (mm/s) | state |");
    for n in &steps {
        s.push_str(&format!(" {n} step{} / frame |", if *n == 1 { "" } else { "s" }));
    }
    s.push_str("\n|---|---|");
    s.push_str(&"---|".repeat(steps.len()));
    s.push('\n');
    let mut rows: Vec<(f64, Running)> = Vec::new();
    for p in points {
        if !rows.iter().any(|r| r.0 == p.speed_mm_s && r.1 == p.running) {
            rows.push((p.speed_mm_s, p.running));
        }
    }
    for (speed, running) in rows {
        s.push_str(&format!("| {speed} | {} |", running.name()));
        for n in &steps {
            match points.iter().find(|p| p.speed_mm_s == speed && p.running == running && p.steps_per_frame == *n) {
                Some(p) => {
                    let lag = p.lag.map_or("-".to_string(), |l| format!("{:.0} ms", l.lag_ms));
                    let agents = p.agents_lag.map_or(String::new(), |l| format!(" ({:.0} ms)", l.lag_ms));
                    s.push_str(&format!(" {:.1} mm / {lag}{agents} |", p.mean_error_mm));
                }
                None => s.push_str(" |"),
            }
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests;

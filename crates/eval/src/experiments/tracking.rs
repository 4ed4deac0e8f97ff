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

/// How the agents go from one frame to the next.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Running {
    /// State carried over; new readings written in; `N` steps per frame (as `live`).
    Carried,
    /// Fresh initial state from each frame's readings, then `N` steps.
    Reset,
}

impl Running {
    /// The name in tables.
    pub fn name(self) -> &'static str {
        match self {
            Running::Carried => "carried",
            Running::Reset => "reset",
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
            Running::Carried => {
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

/// The true centre of `track` at (fractional) frame `f`, linear between stored frames;
/// `None` outside them or across a gap.
fn truth_at(track: &SequenceTrack, f: f64) -> Option<[f32; 2]> {
    let i = track.frames.partition_point(|&x| (x as f64) <= f);
    if i == 0 {
        return None;
    }
    let (a, fa) = (i - 1, track.frames[i - 1] as f64);
    if (f - fa).abs() < 1e-9 {
        return Some(track.truth[a]);
    }
    let fb = *track.frames.get(i)? as f64;
    if fb - fa > 1.0 + 1e-9 {
        return None;
    }
    let w = ((f - fa) / (fb - fa)) as f32;
    let (p, q) = (track.truth[a], track.truth[i]);
    Some([p[0] + w * (q[0] - p[0]), p[1] + w * (q[1] - p[1])])
}

fn distance(a: [f32; 2], b: [f32; 2]) -> f64 {
    (((a[0] - b[0]) as f64).powi(2) + ((a[1] - b[1]) as f64).powi(2)).sqrt()
}

/// The mean distance between each estimate (frames from `warmup` on) and the truth `delay_ms`
/// earlier, over all tracks; `None` when no frame counts.
pub fn mean_error_at_delay(tracks: &[SequenceTrack], warmup: u32, delay_ms: f64) -> Option<f64> {
    let (mut sum, mut n) = (0.0, 0usize);
    for t in tracks {
        let shift = delay_ms * 1e-3 * t.frame_rate_hz;
        for ((&f, e), _) in t.frames.iter().zip(&t.estimates).zip(&t.truth) {
            let (Some(e), true) = (e, f >= warmup) else { continue };
            if let Some(truth) = truth_at(t, f as f64 - shift) {
                sum += distance(*e, truth);
                n += 1;
            }
        }
    }
    (n > 0).then(|| sum / n as f64)
}

/// The lag found by [`estimate_lag`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Lag {
    /// The delay that best aligns estimate and truth, ms.
    pub lag_ms: f64,
    /// The mean error at that delay, mm (what is left when the lag is taken out).
    pub error_at_lag_mm: f64,
}

/// The delay in `0..=max_ms` (in steps of `step_ms`) at which the estimates lie closest on
/// average to the delayed truth ([`mean_error_at_delay`]); `None` when the truth moves less
/// than 1 mm over the frames counted (no delay can be told then) or no frame counts.
pub fn estimate_lag(tracks: &[SequenceTrack], warmup: u32, max_ms: f64, step_ms: f64) -> Option<Lag> {
    let moved: f64 = tracks
        .iter()
        .map(|t| {
            let from = t.frames.partition_point(|&f| f < warmup);
            t.truth.get(from..).map_or(0.0, |s| s.windows(2).map(|w| distance(w[0], w[1])).sum::<f64>())
        })
        .sum();
    if moved < 1.0 || !(step_ms > 0.0 && max_ms >= 0.0) {
        return None;
    }
    let steps = (max_ms / step_ms).floor() as usize;
    (0..=steps)
        .filter_map(|i| {
            let d = i as f64 * step_ms;
            mean_error_at_delay(tracks, warmup, d).map(|e| Lag { lag_ms: d, error_at_lag_mm: e })
        })
        .min_by(|a, b| a.error_at_lag_mm.total_cmp(&b.error_at_lag_mm))
}

/// The lag of `tracks`' estimates against `reference`'s estimates (the same sequences run
/// another way, e.g. reset every frame with many steps: the static model's answer at each
/// frame) instead of the truth. A static model's error depends on where the object lies; the
/// reference carries the same position-dependent error, so this delay is what running frame by
/// frame adds, without the bias that makes the lag against the truth uncertain at low speeds.
/// `None` when the tracks do not pair up or nothing moves.
pub fn agents_lag(tracks: &[SequenceTrack], reference: &[SequenceTrack], search: LagSearch) -> Option<Lag> {
    // Nothing to tell when the object itself does not move (the reference's noise would pass
    // for motion).
    if tracks.len() != reference.len() || estimate_lag(tracks, search.warmup_frames, 0.0, 1.0).is_none() {
        return None;
    }
    let mut paired = Vec::with_capacity(tracks.len());
    for (t, r) in tracks.iter().zip(reference) {
        if t.frames != r.frames || r.estimates.len() != r.frames.len() {
            return None;
        }
        let keep: Vec<usize> = (0..r.frames.len()).filter(|&i| r.estimates[i].is_some()).collect();
        paired.push(SequenceTrack {
            frame_rate_hz: t.frame_rate_hz,
            frames: keep.iter().map(|&i| t.frames[i]).collect(),
            truth: keep.iter().filter_map(|&i| r.estimates[i]).collect(),
            readings: Vec::new(),
            estimates: keep.iter().map(|&i| t.estimates.get(i).copied().flatten()).collect(),
        });
    }
    estimate_lag(&paired, search.warmup_frames, search.max_ms, search.step_ms)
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

/// Limits of the lag search and the warm-up, shared by [`score_tracks`] and [`tracking_table`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LagSearch {
    /// Frames at the start of each sequence not scored (the agents settle first).
    pub warmup_frames: u32,
    /// The largest delay searched, ms.
    pub max_ms: f64,
    /// The resolution of the search, ms.
    pub step_ms: f64,
}

impl Default for LagSearch {
    /// 20 frames of warm-up (1 s at 20 Hz), delays up to 1 s in 5 ms steps.
    fn default() -> Self {
        LagSearch { warmup_frames: 20, max_ms: 1000.0, step_ms: 5.0 }
    }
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
    /// with; `None`: no agents' lag.
    pub reference_steps: Option<usize>,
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
        let reference = match settings.reference_steps {
            Some(n) => {
                let mut r = tracks.clone();
                run_tracks(model, rows, cols, &mut r, Running::Reset, n, settings.seed ^ 0x5EED)?;
                Some(r)
            }
            None => None,
        };
        for &running in &settings.runnings {
            for &n in &settings.steps_per_frame {
                let mut t = tracks.clone();
                run_tracks(model, rows, cols, &mut t, running, n, settings.seed)?;
                let mut p = score_tracks(&t, running, n, speed, settings.search)?;
                p.agents_lag = reference.as_ref().and_then(|r| agents_lag(&t, r, settings.search));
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
mod tests {
    use super::*;
    use ncasense_model::NcaConfig;

    /// A circle at 100 mm/s sampled at 20 Hz, and estimates that are the truth `delay` frames
    /// late plus a fixed offset.
    fn delayed(delay: usize, frames: usize) -> SequenceTrack {
        let truth: Vec<[f32; 2]> = (0..frames)
            .map(|k| {
                let phi = k as f32 * 0.05 * 100.0 / 40.0;
                [40.0 * phi.cos(), 40.0 * phi.sin()]
            })
            .collect();
        let estimates = (0..frames).map(|k| Some(truth[k.saturating_sub(delay)]).map(|p| [p[0] + 0.5, p[1]])).collect();
        SequenceTrack {
            frame_rate_hz: 20.0,
            frames: (0..frames as u32).collect(),
            truth,
            readings: Vec::new(),
            estimates,
        }
    }

    #[test]
    fn the_lag_estimator_finds_a_known_delay() {
        for delay in [0, 1, 3, 7] {
            let tracks = [delayed(delay, 120), delayed(delay, 80)];
            let lag = estimate_lag(&tracks, 10, 1000.0, 5.0).unwrap();
            assert!((lag.lag_ms - 50.0 * delay as f64).abs() < 5.1, "{delay} frames: {lag:?}");
            assert!(lag.error_at_lag_mm < 0.6, "{lag:?}");
            let at_zero = mean_error_at_delay(&tracks, 10, 0.0).unwrap();
            assert!(delay == 0 || at_zero > 3.0 * lag.error_at_lag_mm, "{at_zero}");
        }
        // Half a frame (25 ms): found between the frames through the interpolated truth.
        let mut t = delayed(0, 100);
        let truth = t.truth.clone();
        t.estimates = (0..100)
            .map(|k: usize| {
                let (a, b) = (truth[k.saturating_sub(1)], truth[k]);
                Some([(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0])
            })
            .collect();
        let lag = estimate_lag(&[t], 5, 500.0, 5.0).unwrap();
        assert!((lag.lag_ms - 25.0).abs() <= 5.0, "{lag:?}");
    }

    /// A static model's error that depends on the position hides the lag against the truth;
    /// against a reference with the same error the delay comes out.
    #[test]
    fn the_agents_lag_cancels_a_position_dependent_error() {
        let biased = |p: [f32; 2]| [p[0] + 0.3 * p[1], p[1] - 0.2 * p[0]];
        let truth = delayed(0, 120);
        let mut reference = truth.clone();
        reference.estimates = truth.truth.iter().map(|&p| Some(biased(p))).collect();
        let mut late = truth.clone();
        late.estimates = (0..120).map(|k: usize| Some(biased(truth.truth[k.saturating_sub(4)]))).collect();
        let search = LagSearch { warmup_frames: 10, ..LagSearch::default() };
        let lag = agents_lag(&[late.clone()], &[reference.clone()], search).unwrap();
        assert!((lag.lag_ms - 200.0).abs() < 5.1 && lag.error_at_lag_mm < 0.01, "{lag:?}");
        assert_eq!(agents_lag(&[late.clone()], &[], search), None, "tracks must pair up");
        let mut still = late.clone();
        still.truth = vec![[1.0, 2.0]; 120];
        assert_eq!(agents_lag(&[still], &[reference.clone()], search), None, "no motion, no lag");
        reference.frames[3] = 99;
        assert_eq!(agents_lag(&[late], &[reference], search), None);
    }

    #[test]
    fn no_lag_for_an_object_lying_still() {
        let mut t = delayed(0, 50);
        t.truth = vec![[3.0, 4.0]; 50];
        t.estimates = vec![Some([3.0, 5.0]); 50];
        assert_eq!(estimate_lag(&[t.clone()], 0, 1000.0, 5.0), None);
        assert_eq!(mean_error_at_delay(&[t], 0, 0.0), Some(1.0));
    }

    #[test]
    fn truth_is_interpolated_but_not_across_gaps() {
        let mut t = delayed(0, 4);
        t.frames = vec![0, 1, 3, 4];
        assert_eq!(truth_at(&t, 0.0), Some(t.truth[0]));
        let half = truth_at(&t, 0.5).unwrap();
        assert!((half[0] - (t.truth[0][0] + t.truth[1][0]) / 2.0).abs() < 1e-5);
        assert_eq!(truth_at(&t, 2.0), None, "frame 2 is a gap");
        assert_eq!(truth_at(&t, -0.5), None);
        assert_eq!(truth_at(&t, 4.5), None);
    }

    #[test]
    fn carried_and_reset_runs_differ_and_fill_every_frame() {
        let model = NcaModel::new(NcaConfig::paper_absolute(), &mut ChaCha8Rng::seed_from_u64(3));
        let track = |k: usize| SequenceTrack {
            frame_rate_hz: 20.0,
            frames: (0..k as u32).collect(),
            truth: vec![[0.0, 0.0]; k],
            readings: (0..k).map(|i| (0..16).map(|c| if c == i % 16 { 50.0 } else { 0.0 }).collect()).collect(),
            estimates: Vec::new(),
        };
        let mut a = vec![track(6), track(4)];
        let mut b = a.clone();
        run_tracks(&model, 4, 4, &mut a, Running::Carried, 2, 9).unwrap();
        run_tracks(&model, 4, 4, &mut b, Running::Reset, 2, 9).unwrap();
        assert_eq!((a[0].estimates.len(), a[1].estimates.len()), (6, 4));
        assert!(a[0].estimates.iter().all(Option::is_some));
        // Frame 0 starts from the same state; later frames differ by what was carried.
        assert_eq!(a[0].estimates[0], b[0].estimates[0]);
        assert_ne!(a[0].estimates[5], b[0].estimates[5]);
        let e = run_tracks(&model, 4, 4, &mut a, Running::Carried, 0, 9).unwrap_err();
        assert!(e.to_string().contains("steps per frame 0: accepted range is 1..=1000"), "{e}");
        let e = run_tracks(&model, 3, 4, &mut a, Running::Carried, 1, 9).unwrap_err();
        assert!(e.to_string().contains("16 readings but the board is 3x4"), "{e}");
    }

    #[test]
    fn a_data_sets_sequences_are_tracked_at_their_speed() {
        use ncasense_board::objects::catalogue_object;
        let twin = GenerateOptions { objects: vec![catalogue_object("A").unwrap()], ..GenerateOptions::quick(2) };
        let motion = MotionSettings {
            kind: Some(MotionKind::Line),
            frames: 30,
            sequences: 2,
            speed_mm_s: 40.0,
            ..Default::default()
        };
        let data = generate_motion(&twin, &motion).unwrap().dataset;
        let tracks = sequence_tracks(&data, ReadingKind::Calibrated, None);
        assert_eq!((tracks.len(), tracks[0].readings.len(), tracks[0].readings[0].len()), (2, 30, 16));
        assert!((mean_speed(&tracks) - 40.0).abs() < 2.0, "{}", mean_speed(&tracks));
        let model = NcaModel::new(NcaConfig::paper_absolute(), &mut ChaCha8Rng::seed_from_u64(3));
        let points = track_dataset(&model, &data, ReadingKind::Calibrated, None, 1).unwrap().unwrap();
        assert_eq!(points.len(), 8);
        assert!(points.iter().all(|p| p.frames == 20 && p.mean_error_mm.is_finite() && p.lag.is_some()));
        let still = GenerateOptions { placements_per_object: Some(1), ..GenerateOptions::quick(1) };
        let still = ncasense_data::generate(&still).unwrap().dataset;
        assert_eq!(track_dataset(&model, &still, ReadingKind::Calibrated, None, 1).unwrap(), None);
    }

    #[test]
    fn the_table_has_one_cell_per_point() {
        let p = |speed, running, n, lag: Option<f64>| TrackingPoint {
            speed_mm_s: speed,
            running,
            steps_per_frame: n,
            mean_error_mm: 2.0,
            lag: lag.map(|l| Lag { lag_ms: l, error_at_lag_mm: 1.0 }),
            frames: 10,
            agents_lag: lag.map(|l| Lag { lag_ms: l / 2.0, error_at_lag_mm: 1.0 }),
        };
        let t = markdown_table(&[
            p(0.0, Running::Carried, 1, None),
            p(0.0, Running::Carried, 2, None),
            p(50.0, Running::Reset, 1, Some(120.0)),
        ]);
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines[0], "| speed (mm/s) | state | 1 step / frame | 2 steps / frame |");
        assert_eq!(lines[2], "| 0 | carried | 2.0 mm / - | 2.0 mm / - |");
        assert_eq!(lines[3], "| 50 | reset | 2.0 mm / 120 ms (60 ms) | |");
    }
}

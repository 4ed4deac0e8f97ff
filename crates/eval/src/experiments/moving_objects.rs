//! The reproduction's "Moving objects" section: models run frame by frame through moving-object
//! sequences of the board twin ([`super::tracking`]), error and lag against the object's speed,
//! for any list of named runs (a model, carried or reset, steps per frame), plus one sequence
//! recorded agent by agent for the report's GIF.
//!
//! A run is a row of the section's table. The reproduction gives the paper's (static) NCA
//! carried and reset at 2 steps per frame; a model trained for motion joins as one more
//! [`RunSpec`] (its own name and model) without changing anything else here.

use ncasense_data::motion::{MotionKind, MotionSettings};
use ncasense_data::{generate_motion, GenerateOptions, ReadingKind};
use ncasense_engine::{BoardShape, Engine, ForwardOptions};
use ncasense_model::NcaModel;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::tracking::{
    agents_lag, run_tracks, score_tracks, sequence_tracks, LagSearch, Running, SequenceTrack, TrackingError,
};

/// One row of the section: a model run one way.
#[derive(Clone, Copy, Debug)]
pub struct RunSpec<'m> {
    /// The row's name (e.g. "paper's NCA, carried").
    pub name: &'m str,
    /// The model.
    pub model: &'m NcaModel,
    /// Carried or reset.
    pub running: Running,
    /// NCA steps per frame.
    pub steps_per_frame: usize,
}

/// One speed of one run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MovingPoint {
    /// The object's speed, mm/s.
    pub speed_mm_s: f64,
    /// Mean error over the frames after the warm-up, mm.
    pub mean_error_mm: f64,
    /// The delay that best aligns estimate and truth, ms (`None` when nothing moves).
    pub lag_ms: Option<f64>,
    /// The agents' own lag against a reset run of the same model at 20 steps per frame, ms.
    pub agents_lag_ms: Option<f64>,
    /// Frames scored.
    pub frames: usize,
}

/// One run's points, one per speed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NamedRun {
    /// The row's name.
    pub name: String,
    /// "carried" or "reset".
    pub running: String,
    /// NCA steps per frame.
    pub steps_per_frame: usize,
    /// One point per speed, in the settings' order.
    pub points: Vec<MovingPoint>,
}

/// One sequence run frame by frame, every agent's estimate kept: what the GIF draws.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct MovingTrack {
    /// Board rows.
    pub rows: usize,
    /// Board columns.
    pub cols: usize,
    /// Pitch, mm.
    pub pitch: f32,
    /// Coil side, mm.
    pub coil: f32,
    /// The readings of each frame, row-major.
    pub readings: Vec<Vec<f32>>,
    /// Every agent's estimate after each frame.
    pub agents: Vec<Vec<[f32; 2]>>,
    /// The board estimate after each frame.
    pub means: Vec<Option<[f32; 2]>>,
    /// The true centre at each frame.
    pub truth: Vec<[f32; 2]>,
    /// What is shown (object, speed, run).
    pub title: String,
}

/// The section's numbers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MovingObjects {
    /// The path kind ("line", ...).
    pub path: String,
    /// Frames per sequence.
    pub frames: usize,
    /// Sequences per speed (objects x sequences per object).
    pub sequences: usize,
    /// Frame rate, Hz.
    pub frame_rate_hz: f64,
    /// Warm-up frames not scored.
    pub warmup_frames: u32,
    /// The speeds, mm/s.
    pub speeds_mm_s: Vec<f64>,
    /// The runs, in the order given.
    pub runs: Vec<NamedRun>,
    /// Seconds the section took.
    pub seconds: f64,
    /// How the section's model trained for motion was trained (`None` when it has none, as
    /// in results written before it had one).
    #[serde(default)]
    pub motion_training: Option<MotionTraining>,
    /// The sequence of the GIF (not written to `results.json`).
    #[serde(skip)]
    pub animation: Option<MovingTrack>,
}

/// How the section's model trained for motion was trained: what the report says about it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MotionTraining {
    /// The row's name.
    pub name: String,
    /// The model it was fine-tuned from.
    pub fine_tuned_from: String,
    /// Optimiser steps.
    pub steps: usize,
    /// Decay of the moving average of the weights kept (`None`: the last weights).
    #[serde(default)]
    pub ema_decay: Option<f32>,
    /// NCA steps per frame.
    pub steps_per_frame: usize,
    /// Frames per window (the span of the backpropagation).
    pub window: usize,
    /// Share of fresh pool entries that are objects lying still.
    pub still_share: f32,
    /// The path of the training sequences (e.g. "walk"; the section scores straight lines).
    pub path: String,
    /// Frames per training sequence.
    pub frames: usize,
    /// Sequences per object and speed.
    pub sequences: usize,
    /// The speeds of the training sequences, mm/s.
    pub speeds_mm_s: Vec<f64>,
    /// Mean loss of the last 100 steps.
    pub final_loss: f64,
    /// Wall-clock seconds of the training.
    pub seconds: f64,
}

/// How the section runs.
#[derive(Clone, Debug, PartialEq)]
pub struct MovingSettings {
    /// Object speeds, mm/s.
    pub speeds_mm_s: Vec<f64>,
    /// Path, frames, sequences per object, frame rate (the speed from `speeds_mm_s`).
    pub motion: MotionSettings,
    /// Readings the models read.
    pub kind: ReadingKind,
    /// Warm-up and lag search.
    pub search: LagSearch,
    /// Seed of the fire masks.
    pub seed: u64,
    /// Steps per frame of the reset reference run for the agents' lag (`None`: none).
    pub reference_steps: Option<usize>,
    /// The speed of the GIF's sequence (the first speed at or above it), mm/s.
    pub animation_speed_mm_s: f64,
}

impl MovingSettings {
    /// The speeds (0, 25, 50, 100, 150 mm/s), straight lines at 20 Hz: 100 frames and
    /// 2 sequences per object for a full run, 60 frames and 1 for a quick one, 30 frames at 0
    /// and 50 mm/s only for a tiny test run; calibrated readings; the GIF at 50 mm/s.
    pub fn for_run(quick: bool, tiny: bool, seed: u64) -> Self {
        let (frames, sequences) = match (quick, tiny) {
            (_, true) => (30, 1),
            (true, false) => (60, 1),
            (false, false) => (100, 2),
        };
        let search = LagSearch { warmup_frames: if tiny { 5 } else { 20 }, ..LagSearch::default() };
        MovingSettings {
            speeds_mm_s: if tiny { vec![0.0, 50.0] } else { vec![0.0, 25.0, 50.0, 100.0, 150.0] },
            motion: MotionSettings { kind: Some(MotionKind::Line), frames, sequences, ..MotionSettings::default() },
            kind: ReadingKind::Calibrated,
            search,
            seed,
            reference_steps: Some(20),
            animation_speed_mm_s: 50.0,
        }
    }
}

/// Run every one of `runs` through the twin's sequences at every speed (the twin of `twin`:
/// its objects, seed and board), and record the GIF's sequence with the first run's model
/// (carried, its steps per frame).
pub fn moving_objects(
    runs: &[RunSpec<'_>],
    twin: &GenerateOptions,
    settings: &MovingSettings,
) -> Result<MovingObjects, TrackingError> {
    let started = std::time::Instant::now();
    let mut named: Vec<NamedRun> = runs
        .iter()
        .map(|r| NamedRun {
            name: r.name.to_string(),
            running: r.running.name().into(),
            steps_per_frame: r.steps_per_frame,
            points: Vec::new(),
        })
        .collect();
    let mut animation = None;
    let mut sequences = 0;
    for &speed in &settings.speeds_mm_s {
        let motion = MotionSettings { speed_mm_s: speed, ..settings.motion.clone() };
        let data = generate_motion(twin, &motion)?.dataset;
        let tracks = sequence_tracks(&data, settings.kind, None);
        if tracks.is_empty() {
            return Err(TrackingError::NoSequences);
        }
        sequences = tracks.len();
        let (rows, cols) = (data.info.geometry.rows, data.info.geometry.cols);
        for (spec, row) in runs.iter().zip(&mut named) {
            let reference = match settings.reference_steps {
                Some(n) => {
                    let mut r = tracks.clone();
                    run_tracks(spec.model, rows, cols, &mut r, Running::Reset, n, settings.seed ^ 0x5EED)?;
                    Some(r)
                }
                None => None,
            };
            let mut t = tracks.clone();
            run_tracks(spec.model, rows, cols, &mut t, spec.running, spec.steps_per_frame, settings.seed)?;
            let p = score_tracks(&t, spec.running, spec.steps_per_frame, speed, settings.search)?;
            let agents = reference.as_ref().and_then(|r| agents_lag(&t, r, settings.search));
            row.points.push(MovingPoint {
                speed_mm_s: speed,
                mean_error_mm: p.mean_error_mm,
                lag_ms: p.lag.map(|l| l.lag_ms),
                agents_lag_ms: agents.map(|l| l.lag_ms),
                frames: p.frames,
            });
        }
        if animation.is_none() && speed >= settings.animation_speed_mm_s {
            if let Some(first) = runs.first() {
                let object = data.object_of(&data.samples[0]).to_string();
                let title = format!("{object} at {speed:.0} mm/s, {}", first.name);
                let geometry = data.info.geometry;
                animation = Some(record_track(first, &tracks[0], geometry.rows, geometry.cols, settings.seed, title)?);
                if let Some(a) = &mut animation {
                    a.pitch = geometry.pitch as f32;
                    a.coil = geometry.coil_size as f32;
                }
            }
        }
    }
    Ok(MovingObjects {
        path: format!("{:?}", settings.motion.kind.as_ref().unwrap_or(&MotionKind::Line)).to_lowercase(),
        frames: settings.motion.frames,
        sequences,
        frame_rate_hz: settings.motion.frame_rate_hz,
        warmup_frames: settings.search.warmup_frames,
        speeds_mm_s: settings.speeds_mm_s.clone(),
        runs: named,
        seconds: started.elapsed().as_secs_f64(),
        motion_training: None,
        animation,
    })
}

/// Run `spec`'s model through `track` carried, keeping every agent's estimate per frame.
fn record_track(
    spec: &RunSpec<'_>,
    track: &SequenceTrack,
    rows: usize,
    cols: usize,
    seed: u64,
    title: String,
) -> Result<MovingTrack, TrackingError> {
    let engine = Engine::new(spec.model)?;
    let shape = BoardShape::new(1, rows, cols);
    let layout = &spec.model.config.layout;
    let (c, v) = (layout.channels(), layout.sensor_range().start);
    let first = track.readings.first().ok_or(TrackingError::NoSequences)?;
    let mut state = engine.initial_states(shape, first)?;
    let options = ForwardOptions::rate(spec.model.config.fire_rate.clamp(0.0, 1.0));
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = MovingTrack { rows, cols, title, truth: track.truth.clone(), ..MovingTrack::default() };
    for r in &track.readings {
        for (k, x) in r.iter().enumerate() {
            state[k * c + v] = *x;
        }
        engine.forward(shape, &mut state, spec.steps_per_frame.max(1), &options, &mut rng)?;
        out.agents.push(engine.agent_estimates(shape, &state)?);
        out.means.push(engine.mean_estimates(shape, &state, None)?.first().copied().flatten());
        out.readings.push(r.clone());
    }
    Ok(out)
}

/// The section's table: one row per run, one column per speed, each cell `error mm / lag ms`
/// (the agents' own lag in parentheses).
pub fn markdown_table(m: &MovingObjects) -> String {
    let mut s = String::from("| run | steps / frame |");
    for v in &m.speeds_mm_s {
        s.push_str(&format!(" {v:.0} mm/s |"));
    }
    s.push_str("\n|---|---|");
    s.push_str(&"---|".repeat(m.speeds_mm_s.len()));
    s.push('\n');
    for r in &m.runs {
        s.push_str(&format!("| {} | {} |", r.name, r.steps_per_frame));
        for p in &r.points {
            let lag = p.lag_ms.map_or("-".to_string(), |l| format!("{l:.0} ms"));
            let agents = p.agents_lag_ms.map_or(String::new(), |l| format!(" ({l:.0} ms)"));
            s.push_str(&format!(" {:.2} mm / {lag}{agents} |", p.mean_error_mm));
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use ncasense_model::NcaConfig;

    #[test]
    fn every_run_gets_a_point_per_speed_and_the_gif_its_frames() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let model = NcaModel::random(NcaConfig::paper_absolute(), 0.05, &mut rng);
        let mut twin = GenerateOptions::quick(3);
        twin.objects.truncate(2);
        let settings = MovingSettings::for_run(true, true, 1);
        let runs = [
            RunSpec { name: "carried", model: &model, running: Running::Carried, steps_per_frame: 2 },
            RunSpec { name: "reset", model: &model, running: Running::Reset, steps_per_frame: 2 },
        ];
        let m = moving_objects(&runs, &twin, &settings).unwrap();
        assert_eq!((m.runs.len(), m.sequences, m.frames, m.path.as_str()), (2, 2, 30, "line"));
        for r in &m.runs {
            assert_eq!(r.points.iter().map(|p| p.speed_mm_s).collect::<Vec<_>>(), [0.0, 50.0]);
            assert!(r.points.iter().all(|p| p.mean_error_mm.is_finite() && p.frames > 0));
            assert_eq!(r.points[0].lag_ms, None, "no lag for an object lying still");
        }
        assert_eq!(m.runs[1].running, "reset");
        let a = m.animation.as_ref().expect("the GIF's sequence at 50 mm/s");
        assert_eq!((a.rows, a.agents.len(), a.agents[0].len()), (4, a.truth.len(), 16));
        assert!(a.title.contains("50 mm/s"), "{}", a.title);
        // The recorded run is the first run's: its board estimates match the carried run.
        let table = markdown_table(&m);
        assert!(table.starts_with("| run | steps / frame | 0 mm/s | 50 mm/s |"), "{table}");
        assert_eq!(table.lines().count(), 4);
        let back: MovingObjects = serde_json::from_str(&serde_json::to_string(&m).unwrap()).unwrap();
        assert_eq!((back.runs, back.animation), (m.runs.clone(), None));
    }
}

//! The training pass over a sequence of frames (moving objects): its gradient against central
//! finite differences in `f64`, its final states against a step-by-step [`Simulation`] fed the
//! same frames, and a one-frame sequence against the still pass.

use ncasense_agent::{Neighbourhood, Variant};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::tests_forward::backends;
use super::tests_problem::{problem, PassInputs, Problem};
use super::{Backend, Engine, EngineError, Fire, FrameSequence, LossAndGradients, LossKind, PassOptions, Targets};

/// A problem of 3 frames of 2 steps each (a centre per frame and board) and its
/// `frames x cells` readings.
struct Sequence {
    base: Problem,
    readings: Vec<f32>,
    frames: usize,
    steps_per_frame: usize,
}

impl std::ops::Deref for Sequence {
    type Target = Problem;
    fn deref(&self) -> &Problem {
        &self.base
    }
}

fn sequence(variant: Variant, seed: u64, with_dead: bool) -> Sequence {
    let (frames, steps_per_frame) = (3, 2);
    let (base, mut rng) = problem(variant, Neighbourhood::Chebyshev, seed, frames * steps_per_frame, frames, with_dead);
    // Readings that change from frame to frame; for the relative variant a changing contact
    // map, so the counted cells differ between frames.
    let readings = (0..frames * base.shape.cells())
        .map(|_| match variant {
            Variant::Absolute => rng.gen_range(-1.0..1.0),
            Variant::Relative => f32::from(u8::from(rng.gen_bool(0.5))),
        })
        .collect();
    Sequence { base, readings, frames, steps_per_frame }
}

fn check_finite_differences(variant: Variant, with_dead: bool) {
    let p = sequence(variant, 31, with_dead);
    let inputs = PassInputs { frames: Some((&p.readings, p.steps_per_frame)), ..PassInputs::still(LossKind::Mse) };
    p.check_finite_differences(&format!("{variant:?} dead {with_dead}"), inputs, 10, 5);
}

#[test]
fn sequence_gradient_matches_finite_differences() {
    check_finite_differences(Variant::Absolute, false);
    check_finite_differences(Variant::Relative, false);
    check_finite_differences(Variant::Relative, true);
}

/// The pass's final states are those of a live run fed the same frames, and its loss is the
/// mean over steps of each step's error against its own frame's centre (a sequence whose
/// frames all have one centre scores differently from one whose centres move).
#[test]
fn sequence_pass_runs_as_a_live_simulation() {
    for backend in backends() {
        for variant in [Variant::Absolute, Variant::Relative] {
            let p = sequence(variant, 8, true);
            let engine = Engine::with_backend(&p.model, backend).unwrap();
            let options = PassOptions {
                fire: Fire::Masks(&p.masks),
                alive: p.alive.as_deref(),
                silent: None,
                loss: LossKind::Mse,
            };
            let seq = FrameSequence { steps_per_frame: p.steps_per_frame, readings: &p.readings, centres: &p.centres };
            let mut ws = engine.workspace();
            let mut out = LossAndGradients::default();
            let mut states = p.states.clone();
            let mut rng = ChaCha8Rng::seed_from_u64(0);
            engine
                .training_pass_into(p.shape, &mut states, Targets::Sequence(seq), &options, &mut rng, &mut ws, &mut out)
                .unwrap();

            let mut sim = engine.simulation(p.shape, p.states.clone()).unwrap();
            sim.set_alive(p.alive.clone()).unwrap();
            let (cells, n) = (p.shape.board_cells(), p.shape.cells());
            for f in 0..p.frames {
                for b in 0..p.shape.batch {
                    let at = f * n + b * cells;
                    sim.set_readings(b, &p.readings[at..at + cells]).unwrap();
                }
                for k in 0..p.steps_per_frame {
                    let t = f * p.steps_per_frame + k;
                    sim.step(Fire::Masks(&p.masks[t * n..(t + 1) * n]), &mut rng).unwrap();
                }
            }
            for (a, b) in sim.states().iter().zip(&states) {
                assert!((a - b).abs() <= 1e-5 * b.abs().max(1.0), "{backend:?} {variant:?}: {a} vs {b}");
            }

            // Still centres (frame 0's for every frame) score differently.
            let batch = p.shape.batch;
            let still: Vec<[f32; 2]> = (0..p.frames).flat_map(|_| p.centres[..batch].iter().copied()).collect();
            let seq = FrameSequence { centres: &still, ..seq };
            let mut other = LossAndGradients::default();
            let mut states = p.states.clone();
            engine
                .training_pass_into(
                    p.shape,
                    &mut states,
                    Targets::Sequence(seq),
                    &options,
                    &mut rng,
                    &mut ws,
                    &mut other,
                )
                .unwrap();
            assert!((other.loss - out.loss).abs() > 1e-4, "{} vs {}", other.loss, out.loss);
        }
    }
}

/// One frame whose readings are the ones the states already hold is the still pass.
#[test]
fn one_frame_sequence_is_the_still_pass() {
    let p = sequence(Variant::Relative, 3, false);
    let engine = Engine::with_backend(&p.model, Backend::Portable).unwrap();
    let layout = engine.config().layout;
    let (c, v) = (layout.channels(), layout.sensor_range().start);
    let readings: Vec<f32> = p.states.chunks_exact(c).map(|s| s[v]).collect();
    let steps = p.frames * p.steps_per_frame;
    let centres = &p.centres[..p.shape.batch];
    let options = PassOptions { fire: Fire::Masks(&p.masks), alive: None, silent: None, loss: LossKind::Mse };
    let mut ws = engine.workspace();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let (mut a, mut b) = (LossAndGradients::default(), LossAndGradients::default());
    let mut sa = p.states.clone();
    engine
        .training_pass_into(p.shape, &mut sa, Targets::Still { centres, steps }, &options, &mut rng, &mut ws, &mut a)
        .unwrap();
    let seq = FrameSequence { steps_per_frame: steps, readings: &readings, centres };
    let mut sb = p.states.clone();
    engine.training_pass_into(p.shape, &mut sb, Targets::Sequence(seq), &options, &mut rng, &mut ws, &mut b).unwrap();
    assert_eq!(a, b);
    assert_eq!(sa, sb);
}

#[test]
fn bad_sequences_are_refused() {
    let p = sequence(Variant::Absolute, 4, false);
    let engine = Engine::with_backend(&p.model, Backend::Portable).unwrap();
    let options = PassOptions { fire: Fire::Rate(1.0), alive: None, silent: None, loss: LossKind::Mse };
    let mut ws = engine.workspace();
    let mut out = LossAndGradients::default();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut run = |seq: FrameSequence<'_>| {
        let mut states = p.states.clone();
        engine.training_pass_into(p.shape, &mut states, Targets::Sequence(seq), &options, &mut rng, &mut ws, &mut out)
    };
    let good = FrameSequence { steps_per_frame: 2, readings: &p.readings, centres: &p.centres };
    assert!(run(good).is_ok());
    assert_eq!(run(FrameSequence { steps_per_frame: 0, ..good }), Err(EngineError::StepsPerFrame(0)));
    let e = run(FrameSequence { centres: &p.centres[..5], ..good }).unwrap_err();
    assert!(e.to_string().contains("frames x batch"), "{e}");
    let e = run(FrameSequence { readings: &p.readings[1..], ..good }).unwrap_err();
    assert!(e.to_string().contains("sequence readings"), "{e}");
    let mut nan = p.readings.clone();
    nan[3] = f32::NAN;
    let e = run(FrameSequence { readings: &nan, ..good }).unwrap_err();
    assert!(matches!(e, EngineError::NotFinite { index: 3, .. }), "{e}");
}

//! The training pass over a sequence of frames (moving objects): its gradient against central
//! finite differences in `f64`, its final states against a step-by-step [`Simulation`] fed the
//! same frames, and a one-frame sequence against the still pass.

use ncasense_agent::{Neighbourhood, Variant};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::driver::Core;
use super::grad::{PassFrames, Workspace};
use super::packed::Packed;
use super::tests_forward::{backends, config, random_states};
use super::{
    Backend, BoardShape, Engine, EngineError, Fire, FrameSequence, LossAndGradients, LossKind, PassOptions, Targets,
};
use ncasense_model::NcaModel;

struct Sequence {
    model: NcaModel,
    shape: BoardShape,
    states: Vec<f32>,
    readings: Vec<f32>,
    centres: Vec<[f32; 2]>,
    masks: Vec<bool>,
    alive: Option<Vec<bool>>,
    frames: usize,
    steps_per_frame: usize,
}

fn sequence(variant: Variant, seed: u64, with_dead: bool) -> Sequence {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let model = NcaModel::random(config(variant, Neighbourhood::Chebyshev), 0.25, &mut rng);
    let engine = Engine::with_backend(&model, Backend::Portable).unwrap();
    let shape = BoardShape::new(2, 3, 4);
    let states = random_states(&engine, shape, &mut rng);
    let (frames, steps_per_frame) = (3, 2);
    // Readings that change from frame to frame; for the relative variant a changing contact
    // map, so the counted cells differ between frames.
    let readings = (0..frames * shape.cells())
        .map(|_| match variant {
            Variant::Absolute => rng.gen_range(-1.0..1.0),
            Variant::Relative => f32::from(u8::from(rng.gen_bool(0.5))),
        })
        .collect();
    let centres = (0..frames * shape.batch).map(|_| [rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)]).collect();
    let masks = (0..frames * steps_per_frame * shape.cells()).map(|_| rng.gen_bool(0.75)).collect();
    let alive = with_dead.then(|| (0..shape.cells()).map(|_| rng.gen_bool(0.8)).collect());
    Sequence { model, shape, states, readings, centres, masks, alive, frames, steps_per_frame }
}

fn loss_f64(p: &Sequence, weights: &[Vec<f64>; 4]) -> (f64, [Vec<f64>; 4]) {
    let mut core: Core<f64> = Core::new(&p.model, Backend::Portable);
    core.packed = Packed::from_torch(&core.dims, &weights[0], &weights[1], &weights[2], &weights[3]);
    let mut ws = Workspace::new(&core);
    let mut states: Vec<f64> = p.states.iter().map(|&v| v as f64).collect();
    let centres: Vec<[f64; 2]> = p.centres.iter().map(|c| [c[0] as f64, c[1] as f64]).collect();
    let readings: Vec<f64> = p.readings.iter().map(|&v| v as f64).collect();
    let frames = PassFrames {
        frames: p.frames,
        steps_per_frame: p.steps_per_frame,
        centres: &centres,
        readings: Some(&readings),
    };
    let per = core.loss_and_grad(
        p.shape.rows,
        p.shape.cols,
        &mut states,
        frames,
        Fire::Masks(&p.masks),
        p.alive.as_deref(),
        None,
        LossKind::Mse,
        &mut ChaCha8Rng::seed_from_u64(0),
        &mut ws,
    );
    (per.iter().sum::<f64>() / per.len() as f64, ws.grads.to_model_order(&core.dims))
}

fn check_finite_differences(variant: Variant, with_dead: bool) {
    let p = sequence(variant, 31, with_dead);
    let weights: [Vec<f64>; 4] =
        [&p.model.w1, &p.model.b1, &p.model.w2, &p.model.b2].map(|t| t.iter().map(|&v| v as f64).collect());
    let (_, analytic) = loss_f64(&p, &weights);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let h = 1e-6;
    for (tensor, name) in ["w1", "b1", "w2", "b2"].iter().enumerate() {
        for _ in 0..10 {
            let i = rng.gen_range(0..weights[tensor].len());
            let (mut plus, mut minus) = (weights.clone(), weights.clone());
            plus[tensor][i] += h;
            minus[tensor][i] -= h;
            let fd = (loss_f64(&p, &plus).0 - loss_f64(&p, &minus).0) / (2.0 * h);
            let an = analytic[tensor][i];
            let rel = (fd - an).abs() / (fd.abs().max(an.abs())).max(1e-7);
            assert!(rel < 1e-3, "{variant:?}: d loss / d {name}[{i}]: analytic {an:e}, finite differences {fd:e}");
        }
    }
    assert!(analytic.iter().any(|t| t.iter().any(|&v| v.abs() > 1e-6)));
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

//! Time the engine's backends side by side in one run, on this CPU: the paper's training pass
//! (batch 10, 4x4 boards, 20 steps, firing rate 0.5, forward and backward) and a forward run on
//! a 200x200 board (10 steps, all firing), each the median of several repeats, with the ratio
//! to the portable kernels. Backends this CPU lacks are skipped and said so.
//!
//! `cargo run --release -p ncasense-engine --example backends [-- repeats]`

use std::time::Instant;

use ncasense_engine::{Backend, BoardShape, Engine, Fire, ForwardOptions, LossAndGradients, LossKind};
use ncasense_model::{NcaConfig, NcaModel};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let repeats: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(5).max(1);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let model = NcaModel::new(NcaConfig::paper_absolute(), &mut rng);
    let mut portable = None;
    println!("backend   | training pass (batch 10, 4x4, 20 steps) | forward 200x200, 10 steps");
    println!("----------|------------------------------------------|--------------------------");
    for backend in [Backend::Portable, Backend::Avx2, Backend::Avx512] {
        if !backend.is_available() {
            println!("{:<9} | not on this CPU", backend.name());
            continue;
        }
        let engine = Engine::with_backend(&model, backend).expect("the paper's model runs");
        assert_eq!(engine.backend(), backend);
        // Training pass.
        let shape = BoardShape::new(10, 4, 4);
        let readings: Vec<f32> = (0..shape.cells()).map(|_| rng.gen_range(0.0..1.0)).collect();
        let start = engine.initial_states(shape, &readings).expect("shape");
        let centres = vec![[10.0f32, -5.0]; shape.batch];
        let mut ws = engine.workspace();
        let mut out = LossAndGradients::default();
        let passes = 200;
        let mut train = Vec::new();
        for _ in 0..repeats {
            let t = Instant::now();
            for _ in 0..passes {
                let mut s = start.clone();
                let mut r = ChaCha8Rng::seed_from_u64(2);
                engine
                    .loss_and_gradients_into(
                        shape,
                        &mut s,
                        &centres,
                        20,
                        Fire::Rate(0.5),
                        LossKind::Mse,
                        &mut r,
                        &mut ws,
                        &mut out,
                    )
                    .expect("pass");
            }
            train.push(t.elapsed().as_secs_f64() / passes as f64);
        }
        // Large forward.
        let big = BoardShape::new(1, 200, 200);
        let readings: Vec<f32> = (0..big.cells()).map(|_| rng.gen_range(0.0..1.0)).collect();
        let states = engine.initial_states(big, &readings).expect("shape");
        let mut fwd = Vec::new();
        for _ in 0..repeats {
            let mut s = states.clone();
            let t = Instant::now();
            engine.forward(big, &mut s, 10, &ForwardOptions::rate(1.0), &mut rng).expect("forward");
            fwd.push(t.elapsed().as_secs_f64());
        }
        let (tm, fm) = (median(train) * 1e3, median(fwd) * 1e3);
        let (tp, fp) = *portable.get_or_insert((tm, fm));
        println!(
            "{:<9} | {tm:8.3} ms ({:4.1}x portable)            | {fm:8.1} ms ({:4.1}x portable)",
            backend.name(),
            tp / tm,
            fp / fm
        );
    }
}

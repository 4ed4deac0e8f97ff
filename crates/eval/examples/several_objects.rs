//! Several objects at once on large boards with the paper's relative (scalability) model:
//! per-object error, the share of objects found, and what touching objects give.
//!
//!     cargo run --release -p ncasense-eval --example several_objects [-- --model FILE]
//!         [--scenes N] [--steps N] [--seed N] [--json]
//!
//! The model defaults to the reference kit's `Scalability.safetensors` (the paper's relative
//! NCA, trained on 8x8 binary tetrominoes; `crates/ncasense/tests/fixtures/kit/`). Boards of
//! 20x20 and 50x50 cells carry 2 to 5 tetrominoes, three cells apart, one cell apart, or each
//! touching another; each connected contact region gives one estimate.

use ncasense_eval::experiments::several::{markdown_table, several_point, Spacing};
use ncasense_model::NcaModel;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let value = |flag: &str| args.iter().position(|a| a == flag).and_then(|i| args.get(i + 1)).cloned();
    let default_model = concat!(env!("CARGO_MANIFEST_DIR"), "/../ncasense/tests/fixtures/kit/Scalability.safetensors");
    let model = NcaModel::load(value("--model").unwrap_or_else(|| default_model.to_string()))?;
    let scenes: usize = value("--scenes").map_or(Ok(50), |s| s.parse())?;
    let steps: usize = value("--steps").map_or(Ok(20), |s| s.parse())?;
    let seed: u64 = value("--seed").map_or(Ok(0), |s| s.parse())?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut points = Vec::new();
    for size in [20, 50] {
        for spacing in [Spacing::Apart { gap: 3 }, Spacing::Apart { gap: 1 }, Spacing::Touching] {
            for count in 2..=5 {
                points.push(several_point(&model, size, count, spacing, scenes, steps, &mut rng)?);
            }
        }
    }
    if args.iter().any(|a| a == "--json") {
        for p in &points {
            println!("{}", serde_json::to_string(p)?);
        }
    } else {
        print!("{}", markdown_table(&points));
    }
    Ok(())
}

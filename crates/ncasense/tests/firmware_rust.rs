//! The exported Rust module compiles against the agent crate and holds the model it was made
//! from: two generated files are committed as fixtures and compiled here as modules; one test
//! checks that regenerating them gives the same text, another that the statics step exactly
//! like the models.
//!
//! To refresh the fixtures after an intended change of the generator:
//! `NCASENSE_BLESS=1 cargo test -p ncasense --test firmware_rust`.

#[path = "fixtures/firmware/model_f32.rs"]
mod model_f32;
#[allow(dead_code)] // the firmware constants are for the user; not all are read here
#[path = "fixtures/firmware/model_int8.rs"]
mod model_int8;

use std::path::PathBuf;

use ncasense::agent::{gather_block, Agent, Neighbourhood, StateBlock};
use ncasense::firmware::{rust_module, FirmwareWeights};
use ncasense::model::quantize::{calibrate, initial_board, quantize, QuantizedModel};
use ncasense::model::{NcaConfig, NcaModel};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const SOURCE: &str = "the seeded fixture model of tests/firmware_rust.rs";

/// The fixture model: the paper's real-data layout with a small hidden layer (to keep the
/// fixture small), Manhattan neighbourhood, seeded random weights; and its int8 quantization.
fn fixture_models() -> (NcaModel, QuantizedModel, Vec<Vec<f32>>) {
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    let config = NcaConfig { hidden_units: 8, neighbourhood: Neighbourhood::Manhattan, ..NcaConfig::paper_absolute() };
    let model = NcaModel::random(config, 0.2, &mut rng);
    let readings: Vec<Vec<f32>> = (0..2).map(|_| (0..16).map(|_| rng.gen_range(0.0..3.0)).collect()).collect();
    let ranges = calibrate(&model, 4, 4, readings.iter().map(|r| r.as_slice()), &mut rng).unwrap();
    let quantized = quantize(&model, &ranges).unwrap();
    (model, quantized, readings)
}

fn fixture_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/firmware").join(name)
}

#[test]
fn regenerating_gives_the_committed_fixtures() {
    let (model, quantized, _) = fixture_models();
    let bless = std::env::var_os("NCASENSE_BLESS").is_some();
    for (name, text) in [
        ("model_f32.rs", rust_module(&FirmwareWeights::F32(&model), SOURCE).unwrap()),
        ("model_int8.rs", rust_module(&FirmwareWeights::Int8(&quantized), SOURCE).unwrap()),
    ] {
        let path = fixture_path(name);
        if bless {
            std::fs::write(&path, &text).unwrap();
        }
        let committed = std::fs::read_to_string(&path).unwrap();
        assert!(
            committed == text,
            "{} differs from the generator's output; rerun with NCASENSE_BLESS=1 if intended",
            path.display()
        );
    }
}

#[test]
fn generated_statics_step_like_the_models() {
    let (model, quantized, readings) = fixture_models();
    assert_eq!(model_f32::LAYOUT, model.config.layout);
    assert_eq!(model_f32::NEIGHBOURHOOD, model.config.neighbourhood);
    assert_eq!(model_f32::VARIANT, model.config.variant);
    assert_eq!((model_f32::PITCH, model_f32::FIRE_RATE), (model.config.pitch, model.config.fire_rate));
    assert_eq!((model_f32::STEPS_MIN, model_f32::STEPS_MAX), (model.config.steps.min, model.config.steps.max));
    assert_eq!(model_int8::HIDDEN_UNITS, 8);
    assert_eq!(model_f32::WEIGHTS.w1, &model.w1[..]);
    assert_eq!(model_int8::WEIGHTS.w2, &quantized.w2[..]);

    let f32_agent = Agent::<_, { model_f32::CHANNELS }>::new(model_f32::rule().unwrap()).unwrap();
    let int8_agent = Agent::<_, { model_int8::CHANNELS }>::new(model_int8::rule().unwrap()).unwrap();
    let (f32_rule, int8_rule) = (model.rule().unwrap(), quantized.rule().unwrap());
    let state = initial_board(&model.config, 4, 4, &readings[1]);
    for cell in 0..16 {
        let mut flat = vec![0.0f32; 9 * 15];
        gather_block(&state, 4, 4, 15, cell / 4, cell % 4, &mut flat);
        let block: StateBlock<15> = std::array::from_fn(|k| std::array::from_fn(|c| flat[k * 15 + c]));
        let mut want = [0.0f32; 15];
        f32_rule.step(&flat, &mut want);
        assert_eq!(f32_agent.update(&block), want, "f32 cell {cell}");
        int8_rule.step(&flat, &mut want);
        assert_eq!(int8_agent.update(&block), want, "int8 cell {cell}");
    }
}

//! The exported C header compiles with the machine's C compiler, and its `nca_step` computes
//! what the Rust agent crate computes: within 1e-5 for f32, exactly for int8.
//!
//! The compiler is `$CC`, else `cc`, else `gcc`; without any the tests say so and pass (CI
//! has gcc).

use std::fmt::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

use ncasense::agent::{Neighbourhood, Variant};
use ncasense::firmware::{c_header, FirmwareWeights};
use ncasense::model::quantize::{calibrate, initial_board, quantize, QuantizedModel};
use ncasense::model::{NcaConfig, NcaModel};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn find_compiler() -> Option<String> {
    let candidates = std::env::var("CC").ok().into_iter().chain(["cc".to_string(), "gcc".to_string()]);
    candidates.into_iter().find(|cc| Command::new(cc).arg("--version").output().is_ok_and(|o| o.status.success()))
}

/// Compile `header` with a main that steps every block and prints the outputs; returns them.
fn run_c(cc: &str, dir: &Path, header: &str, channels: usize, blocks: &[Vec<f32>]) -> Vec<Vec<f32>> {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join("nca_model.h"), header).unwrap();
    let mut main = String::from("#include <stdio.h>\n#include \"nca_model.h\"\n\n");
    let _ = writeln!(main, "static const float blocks[{}][9 * NCA_CHANNELS] = {{", blocks.len());
    for b in blocks {
        let items: Vec<String> = b.iter().map(|v| format!("{v:?}f")).collect();
        let _ = writeln!(main, "    {{{}}},", items.join(", "));
    }
    main.push_str(
        "};\n\nint main(void) {\n    float out[NCA_CHANNELS];\n    unsigned b;\n    int c;\n\
         for (b = 0; b < sizeof blocks / sizeof blocks[0]; b++) {\n        nca_step(blocks[b], out);\n\
         for (c = 0; c < NCA_CHANNELS; c++) printf(\"%.9g%c\", out[c], c + 1 == NCA_CHANNELS ? '\\n' : ' ');\n    }\n\
         return 0;\n}\n",
    );
    std::fs::write(dir.join("main.c"), main).unwrap();
    let exe = dir.join("nca_check");
    let compiled = Command::new(cc)
        .args(["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off", "-o"])
        .arg(&exe)
        .arg(dir.join("main.c"))
        .output()
        .unwrap();
    assert!(compiled.status.success(), "C compile failed:\n{}", String::from_utf8_lossy(&compiled.stderr));
    let run = Command::new(&exe).output().unwrap();
    assert!(run.status.success());
    let text = String::from_utf8(run.stdout).unwrap();
    let outs: Vec<Vec<f32>> =
        text.lines().map(|l| l.split_whitespace().map(|v| v.parse::<f32>().unwrap()).collect()).collect();
    assert_eq!(outs.len(), blocks.len());
    assert!(outs.iter().all(|o| o.len() == channels));
    outs
}

/// A model of the given kind with random weights, its int8 quantization, and test blocks
/// taken from real runs (with one off-distribution block and, for the relative variant, one
/// without contact).
fn setup(variant: Variant, neighbourhood: Neighbourhood, seed: u64) -> (NcaModel, QuantizedModel, Vec<Vec<f32>>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let base = match variant {
        Variant::Absolute => NcaConfig::paper_absolute(),
        Variant::Relative => NcaConfig::paper_relative(),
    };
    let config = NcaConfig { neighbourhood, ..base };
    let model = NcaModel::random(config, 0.15, &mut rng);
    let mut readings: Vec<Vec<f32>> = (0..3).map(|_| (0..16).map(|_| rng.gen_range(-0.5..4.0)).collect()).collect();
    for cell in [0, 5, 10, 15] {
        readings[0][cell] = readings[0][cell].abs() + 0.1; // the test blocks' centres are in contact
    }
    let ranges = calibrate(&model, 4, 4, readings.iter().map(|r| r.as_slice()), &mut rng).unwrap();
    let quantized = quantize(&model, &ranges).unwrap();
    let c = config.layout.channels();
    let state = initial_board(&config, 4, 4, &readings[0]);
    let mut blocks = Vec::new();
    for cell in [0usize, 5, 10, 15] {
        let mut block = vec![0.0f32; 9 * c];
        ncasense::agent::gather_block(&state, 4, 4, c, cell / 4, cell % 4, &mut block);
        blocks.push(block);
    }
    let mut wild: Vec<f32> = (0..9 * c).map(|_| rng.gen_range(-30.0..30.0)).collect();
    wild[4 * c + config.layout.sensor_range().start] = 2.0;
    blocks.push(wild.clone());
    wild[4 * c + config.layout.sensor_range().start] = -1.0;
    blocks.push(wild);
    (model, quantized, blocks)
}

fn check(variant: Variant, neighbourhood: Neighbourhood, seed: u64) {
    let Some(cc) = find_compiler() else {
        eprintln!("SKIPPED: no C compiler found ($CC, cc, gcc); the exported C header was not compiled");
        return;
    };
    let (model, quantized, blocks) = setup(variant, neighbourhood, seed);
    let c = model.config.layout.channels();
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!(
        "firmware_c_{}_{}",
        variant.name(),
        neighbourhood.name()
    ));

    let header = c_header(&FirmwareWeights::F32(&model), "a random test model").unwrap();
    let from_c = run_c(&cc, &dir.join("f32"), &header, c, &blocks);
    let rule = model.rule().unwrap();
    for (b, (block, got)) in blocks.iter().zip(&from_c).enumerate() {
        let mut want = vec![0.0f32; c];
        rule.step(block, &mut want);
        for (ch, (g, w)) in got.iter().zip(&want).enumerate() {
            assert!((g - w).abs() <= 1e-5 * w.abs().max(1.0), "f32 block {b} channel {ch}: C {g} vs Rust {w}");
        }
    }

    let header = c_header(&FirmwareWeights::Int8(&quantized), "a random test model").unwrap();
    let from_c = run_c(&cc, &dir.join("int8"), &header, c, &blocks);
    let rule = quantized.rule().unwrap();
    let mut moved = 0;
    for (b, (block, got)) in blocks.iter().zip(&from_c).enumerate() {
        let mut want = vec![0.0f32; c];
        rule.step(block, &mut want);
        assert_eq!(got, &want, "int8 block {b}: C and Rust must agree exactly");
        moved += usize::from(want[..2] != block[4 * c..4 * c + 2]);
    }
    assert!(moved >= blocks.len() - 1, "the steps did change the estimates");
}

#[test]
fn c_header_matches_rust_absolute_chebyshev() {
    check(Variant::Absolute, Neighbourhood::Chebyshev, 11);
}

#[test]
fn c_header_matches_rust_relative_manhattan() {
    check(Variant::Relative, Neighbourhood::Manhattan, 12);
}

//! Cross-check against an independent implementation: the fixtures under `tests/fixtures/`
//! were computed by `tools/crosscheck_numpy.py` (NumPy, float64, PyTorch's conv semantics,
//! nothing taken from this crate) and, for the reference kit's own models, by PyTorch itself
//! (`tools/crosscheck_torch.py`). Each case's weight file is loaded through `model::io`, run
//! with the case's fire masks, and every stored frame, every agent's estimate and the mean are
//! compared, both for the batched engine (`Inference::run_masked`) and for the cell-by-cell
//! reference (`Inference::run_masked_reference`, i.e. `ncasense_agent::step_board`).

use std::path::{Path, PathBuf};

use ncasense::engine::inference::Inference;
use ncasense::model::io::{load, LoadOptions, LoadedModel};
use ncasense::model::{EstimateOrder, NcaModel};
use serde_json::Value;

/// Which implementation of the steps is checked.
#[derive(Clone, Copy, Debug)]
enum Steps {
    /// The batched engine (`Inference::run_masked`).
    Engine,
    /// The cell-by-cell reference `step_board`.
    StepBoard,
}

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests").join("fixtures")
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array().expect("array").iter().map(|x| x.as_f64().expect("number")).collect()
}

/// Largest of `|a - b| / max(1, |b|)`.
fn worst(found: &[f32], expected: &[f64]) -> f64 {
    assert_eq!(found.len(), expected.len());
    found.iter().zip(expected).map(|(&a, &b)| (a as f64 - b).abs() / b.abs().max(1.0)).fold(0.0, f64::max)
}

/// Run every case of a fixture file; returns the worst relative difference seen.
fn check(fixture: &str, model_dir: &Path, tolerance: f64) -> f64 {
    let text = std::fs::read_to_string(fixtures().join(fixture)).expect("fixture");
    let doc: Value = serde_json::from_str(&text).expect("fixture JSON");
    let cases = doc["cases"].as_array().expect("cases");
    assert!(!cases.is_empty());
    let mut overall = 0.0f64;
    for case in cases {
        let name = case["name"].as_str().unwrap();
        let path = model_dir.join(case["model"].as_str().unwrap());
        // The fixtures read every agent's E as (x, y), as SPEC §3 does, whatever the model's
        // convention (the kit's relative model loads as row-col; see tests/kit_conventions.rs).
        let options = LoadOptions { estimate_order: Some(EstimateOrder::XY), ..Default::default() };
        let LoadedModel { model, .. } = load(&path, &options).unwrap_or_else(|e| panic!("{e}"));
        check_config(name, &model, case);
        let rows = case["rows"].as_u64().unwrap() as usize;
        let cols = case["cols"].as_u64().unwrap() as usize;
        let reading: Vec<f32> = floats(&case["reading"]).into_iter().map(|v| v as f32).collect();
        let fires: Vec<Vec<bool>> =
            case["fires"].as_array().unwrap().iter().map(|f| floats(f).iter().map(|&v| v != 0.0).collect()).collect();
        let inf = Inference::new(&model, rows, cols).unwrap_or_else(|e| panic!("{name}: {e}"));
        for steps_by in [Steps::Engine, Steps::StepBoard] {
            let run = |steps: usize| {
                let mask = |t: usize, r: usize, c: usize| fires[t][r * cols + c];
                match steps_by {
                    Steps::Engine => inf.run_masked(&reading, steps, mask),
                    Steps::StepBoard => inf.run_masked_reference(&reading, steps, mask),
                }
                .unwrap()
            };
            for frame in case["frames"].as_array().unwrap() {
                let steps = frame["step"].as_u64().unwrap() as usize;
                let err = worst(&run(steps), &floats(&frame["state"]));
                assert!(
                    err <= tolerance,
                    "{fixture} {name} ({steps_by:?}): step {steps} differs by {err:e} (tolerance {tolerance:e})"
                );
                overall = overall.max(err);
            }
            let steps = case["steps"].as_u64().unwrap() as usize;
            let est = inf.estimate(&run(steps), steps);
            let agents: Vec<f32> = est.agents.iter().flatten().copied().collect();
            let expected: Vec<f64> = case["agents"].as_array().unwrap().iter().flat_map(floats).collect();
            let err = worst(&agents, &expected);
            assert!(err <= tolerance, "{fixture} {name} ({steps_by:?}): agents differ by {err:e}");
            match (&case["mean"], est.mean) {
                (Value::Null, None) => {}
                (m, Some(mean)) if !m.is_null() => {
                    let err = worst(&mean, &floats(m));
                    assert!(err <= tolerance, "{fixture} {name} ({steps_by:?}): mean differs by {err:e}");
                }
                (m, mean) => panic!("{fixture} {name} ({steps_by:?}): mean {mean:?}, expected {m}"),
            }
        }
    }
    overall
}

fn check_config(name: &str, model: &NcaModel, case: &Value) {
    let c = &model.config;
    let layout = floats(&case["layout"]);
    assert_eq!(
        [c.layout.estimate, c.layout.constants, c.layout.sensor, c.layout.hidden].map(|v| v as f64).to_vec(),
        layout,
        "{name}: layout"
    );
    assert_eq!(c.variant.name(), case["variant"].as_str().unwrap(), "{name}: variant");
    assert_eq!(c.neighbourhood.name(), case["neighbourhood"].as_str().unwrap(), "{name}: neighbourhood");
    assert_eq!(c.pitch as f64, case["pitch"].as_f64().unwrap(), "{name}: pitch");
}

#[test]
fn tiny_models_match_numpy_on_both_variants_neighbourhoods_and_boards() {
    let worst = check("crosscheck/tiny.json", &fixtures().join("crosscheck"), 1e-5);
    eprintln!("tiny models: worst relative difference {worst:e}");
}

/// The kit's trained models amplify float32 rounding over 20 steps with readings of ~180: on
/// these inputs PyTorch's own float32 result differs from float64 by up to 8.2e-5 (relative,
/// per state element; `tools/crosscheck_torch.py` prints it), this crate's by 6.9e-5. The tiny
/// models stay within 1e-5.
const KIT_TOLERANCE: f64 = 2e-4;

#[test]
fn kit_models_match_numpy() {
    let worst = check("crosscheck/kit_numpy.json", &fixtures().join("kit"), KIT_TOLERANCE);
    eprintln!("kit models vs numpy: worst relative difference {worst:e}");
}

#[test]
fn kit_models_match_pytorch() {
    let worst = check("crosscheck/kit_torch.json", &fixtures().join("kit"), KIT_TOLERANCE);
    eprintln!("kit models vs pytorch f32: worst relative difference {worst:e}");
}

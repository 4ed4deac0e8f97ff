//! `ncasense eval` end to end: a twin data set, a short training, the figures as JSON and text.

mod common;

use common::{ncasense, path, quick_twin_split, temp_dir};

#[test]
fn eval_scores_a_trained_model_on_a_data_set() {
    let dir = temp_dir("eval");
    let (_, train, test) = quick_twin_split(&dir);
    let model = dir.join("model.safetensors");
    let args = ["--steps", "300", "--pool", "200", "--seed", "1", "--quiet", "--out", &path(&model)];
    let (ok, _, err) = ncasense(&[&["train", "--data", &path(&train), "--test", &path(&test)][..], &args].concat());
    assert!(ok, "{err}");
    // train reports its test figures through the same evaluation as eval.
    assert!(err.contains("guessing the board centre") && err.contains("object T"), "{err}");

    let train_err = err;
    let (ok, out, err) = ncasense(&["eval", "--model", &path(&model), "--data", &path(&test), "--seed", "1", "--json"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out}"));
    let (mean, centre) = (v["error"]["mean"].as_f64().unwrap(), v["board_centre"]["mean"].as_f64().unwrap());
    assert!(mean.is_finite() && mean < centre, "mean {mean} mm, board centre {centre} mm");
    for key in ["median", "sd", "q1", "q3"] {
        assert!(v["error"][key].as_f64().unwrap().is_finite(), "{key}: {v}");
    }
    assert_eq!(v["unit"], "mm");
    let objects = v["per_object"].as_array().unwrap();
    assert_eq!(objects.len(), 9, "the paper's nine objects: {v}");
    let samples = v["samples"].as_u64().unwrap();
    assert_eq!(objects.iter().map(|o| o["samples"].as_u64().unwrap()).sum::<u64>(), samples);
    // The same figures as train printed for the test set (same protocol, same seed).
    assert!(train_err.contains(&format!("mean {mean:.3} mm")), "eval's mean {mean}; train said {train_err}");
    let (ok, text, err) = ncasense(&["eval", "--model", &path(&model), "--data", &path(&test), "--seed", "1"]);
    assert!(ok && text.contains(&format!("mean {mean:.3} mm")) && text.contains("object A"), "{text}{err}");
    // eval says how the file was trained: the default protocol with its dead agents, not for
    // motion.
    assert!(
        text.contains("trained: protocol improved; with the protocol's own dead agents (dead=0.1,zeroed=0,stuck=0,drift=0,drop=0)\n"),
        "{text}"
    );
    assert_eq!(v["trained"]["protocol"], "improved");
    assert_eq!(v["trained"]["faults"]["dead"].as_f64().map(|d| (d * 1e6).round()), Some(1e5), "{}", v["trained"]);
    assert!(v["trained"]["motion"].is_null(), "{}", v["trained"]);

    // train calibrated the model's 90 % radius on the training split; eval scores it.
    let u = &v["uncertainty"];
    assert!(
        u["calibration"]["method"].is_string() && u["calibration"]["training_coverage"].as_f64() >= Some(0.899),
        "{u}"
    );
    let coverage = u["coverage90"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&coverage) && u["mean_radius90"].as_f64() > Some(0.0), "{u}");
    let curve = u["curve"].as_array().unwrap();
    assert_eq!(curve.len(), 12, "nominal 10 % to 99 %: {u}");
    assert!(curve.iter().all(|p| p["nominal"].is_f64() && p["observed"].is_f64()), "{u}");
    assert!(text.contains("observed coverage at nominal 50 %: ") && text.contains("95 %: "), "{text}");
    // infer states the radius of a calibrated model.
    let reading = "0 0 1.5 0 0 10 80 20 0 30 170 40 0 5 30 5\n";
    let readings = dir.join("r.csv");
    std::fs::write(&readings, reading).unwrap();
    let (ok, out, err) = ncasense(&["infer", "--model", &path(&model), "--readings", &path(&readings)]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out}{err}"));
    assert!(ok && v["radius90"].as_f64() > Some(0.0) && v["spread"].is_f64(), "{v}");
    // An existing file is calibrated by eval --calibrate-on into a new file; the original stays.
    let again = dir.join("again.safetensors");
    let calibrate = ["--calibrate-on", &path(&train), "--calibrated-out", &path(&again)];
    let (ok, out, err) =
        ncasense(&[&["eval", "--model", &path(&model), "--data", &path(&test), "--json"][..], &calibrate].concat());
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out}"));
    assert!(v["uncertainty"]["coverage90"].is_f64(), "{v}");
    let loaded = ncasense::model::io::load(&again, &Default::default()).unwrap();
    assert!(loaded.model.config.uncertainty.is_some() && loaded.info.metadata.contains_key("ncasense_training"));
    let (ok, _, err) =
        ncasense(&["eval", "--model", &path(&model), "--data", &path(&test), "--calibrate-on", &path(&train)]);
    assert!(!ok && err.contains("--calibrated-out"), "{err}");

    let (ok, _, err) =
        ncasense(&["eval", "--model", &path(&model), "--data", &path(&test), "--readings", "uncalibrated"]);
    assert!(ok, "{err}");
    let (ok, _, err) = ncasense(&["eval", "--model", &path(&model), "--data", &path(&dir.join("missing"))]);
    assert!(!ok && err.contains("missing"), "{err}");
    let (ok, _, err) = ncasense(&["eval", "--model", &path(&model), "--data", &path(&test), "--samples", "0"]);
    assert!(!ok && err.contains("at least 1 sample"), "{err}");
}

#[test]
fn fault_aware_training_is_recorded_in_the_file_and_eval_says_so() {
    let dir = temp_dir("eval-faults");
    let (data, model) = (dir.join("data"), dir.join("faults.safetensors"));
    let (ok, _, err) = ncasense(&["data", "generate", "--quick", "--seed", "2", "--out", &path(&data)]);
    assert!(ok, "{err}");
    let train = |faults: &str, extra: &[&str]| {
        let args = ["train", "--data", &path(&data), "--steps", "60", "--pool", "50", "--quiet", "--faults", faults];
        ncasense(&[&args[..], &["--out", &path(&model)], extra].concat())
    };
    let (ok, _, err) = train("dead=0.25,drop=0.1", &[]);
    assert!(ok, "{err}");
    let (ok, out, err) =
        ncasense(&["eval", "--model", &path(&model), "--data", &path(&data), "--samples", "50", "--json"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out}"));
    let f = &v["trained"]["faults"];
    assert!(f["dead"].as_f64() == Some(0.25) && (f["drop"].as_f64().unwrap() - 0.1).abs() < 1e-6, "{f}");
    let (ok, text, _) = ncasense(&["eval", "--model", &path(&model), "--data", &path(&data), "--samples", "50"]);
    assert!(ok && text.contains("fault-aware (dead=0.25,zeroed=0,stuck=0,drift=0,drop=0.1)"), "{text}");
    // A rate out of range is refused naming the key and the range; the CNN has no agents.
    let (ok, _, err) = train("dead=2", &[]);
    assert!(!ok && err.contains("dead") && err.contains("0..=1"), "{err}");
    let (ok, _, err) = train("dead=0.1", &["--model", "cnn"]);
    assert!(!ok && err.contains("--faults is fault-aware training of the NCA"), "{err}");
    // The motion trainer draws no faults: asking it for some is refused, not ignored.
    let (ok, _, err) = train("dead=0.1", &["--motion", &path(&data)]);
    assert!(!ok && err.contains("the motion trainer (--motion) draws no faults"), "{err}");
}

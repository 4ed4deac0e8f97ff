//! The commands a lab runs on its own board, end to end: `train --model nca|cnn` on a data-set
//! folder (and on the built-in data), `data merge`, `live --record --label --append-to` (an
//! interrupted recording leaves the set as it was) and `reproduce --data` on a set too small
//! to split.

mod common;

use std::path::Path;

use common::{ncasense, path, quick_twin_split, temp_dir};
use serde_json::Value;

/// `data stats --json` of a data set.
fn stats(dir: &Path) -> Value {
    let (ok, out, err) = ncasense(&["data", "stats", "--json", "--data", &path(dir)]);
    assert!(ok, "{err}");
    serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out}"))
}

/// A data set's two files, to tell whether it changed.
fn files_of(dir: &Path) -> (Vec<u8>, Vec<u8>) {
    (std::fs::read(dir.join("dataset.json")).unwrap(), std::fs::read(dir.join("samples.csv")).unwrap())
}

#[test]
fn train_cnn_on_a_data_set_saves_its_settings_and_scores_as_eval_does() {
    let dir = temp_dir("cnn");
    let (_, train, test) = quick_twin_split(&dir);
    let model = dir.join("cnn.safetensors");
    let (ok, _, err) = ncasense(&[
        "train",
        "--model",
        "cnn",
        "--data",
        &path(&train),
        "--test",
        &path(&test),
        "--steps",
        "300",
        "--seed",
        "3",
        "--quiet",
        "--out",
        &path(&model),
    ]);
    assert!(ok, "{err}");
    assert!(err.contains("CNN model") && err.contains("object T"), "{err}");
    assert!(err.contains("trained the CNN 300 steps"), "{err}");
    assert!(dir.join("cnn.safetensors.loss.csv").exists() && dir.join("cnn.safetensors.loss.json").exists());
    let curve = std::fs::read_to_string(dir.join("cnn.safetensors.loss.csv")).unwrap();
    assert_eq!(curve.lines().count(), 301, "a header and one line per step");

    // The file says how it was trained (the paper's batch and learning rate, the steps given).
    let bytes = std::fs::read(&model).unwrap();
    let settings = ncasense::baseline::io::cnn_training_settings(&bytes).unwrap().expect("training settings");
    assert_eq!((settings.steps, settings.batch, settings.learning_rate), (300, 10, 1e-3));

    // eval tells the kind from the file and prints the figures train printed.
    let train_err = err;
    let (ok, out, err) = ncasense(&["eval", "--model", &path(&model), "--data", &path(&test), "--seed", "3"]);
    assert!(ok, "{err}");
    assert!(out.contains("CNN model"), "{out}");
    let mean_line = |text: &str| text.lines().find(|l| l.contains("mean ") && l.contains(" mm")).map(str::to_string);
    assert!(mean_line(&out).is_some(), "{out}");
    assert_eq!(mean_line(&out), mean_line(&train_err), "eval: {out}\ntrain: {train_err}");

    // A CNN is absolute only; NCA-only refusals are named.
    let (ok, _, err) = ncasense(&[
        "train",
        "--model",
        "cnn",
        "--variant",
        "relative",
        "--steps",
        "1",
        "--quiet",
        "--out",
        &path(&dir.join("r.safetensors")),
    ]);
    assert!(!ok && err.contains("--model cnn") && err.contains("absolute"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn train_nca_on_builtin_disc_data_writes_model_and_curves_and_refuses_json_models() {
    let dir = temp_dir("nca");
    let st = dir.join("m.safetensors");
    let quick = |out: &Path, steps: &str| {
        let small = ["--pool", "20", "--samples", "20", "--min-steps", "2", "--max-steps", "4", "--quiet"];
        let mut argv = vec!["train".to_string(), "--builtin".into(), "disc".into(), "--steps".into(), steps.into()];
        argv.extend(small.iter().map(|s| s.to_string()));
        argv.extend(["--out".to_string(), path(out)]);
        let argv: Vec<&str> = argv.iter().map(String::as_str).collect();
        ncasense(&argv)
    };
    let (ok, _, err) = quick(&st, "3");
    assert!(ok, "{err}");
    let back = ncasense::model::io::load(&st, &Default::default()).unwrap().model;
    assert_eq!(back.w1.len(), 128 * 45);
    let csv = std::fs::read_to_string(dir.join("m.safetensors.loss.csv")).unwrap();
    assert_eq!(csv.lines().count(), 4);
    assert!(dir.join("m.safetensors.loss.json").exists());
    let (ok, _, err) = quick(&dir.join("m.json"), "1");
    assert!(!ok && err.contains("use a path ending in .safetensors"), "{err}");
    assert!(!dir.join("m.json").exists());
    let missing = path(&dir.join("missing.json"));
    let (ok, _, err) = ncasense(&["train", "--steps", "1", "--data", &missing, "--quiet", "--out", &path(&st)]);
    assert!(!ok && err.contains("missing.json"), "{err}");
    // A trainer setting out of range names the flag.
    let (ok, _, err) = ncasense(&["train", "--builtin", "disc", "--pool", "5", "--batch", "6", "--out", &path(&st)]);
    assert!(!ok && err.contains("--batch"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn data_merge_combines_sets_and_refuses_unsafe_outputs() {
    let dir = temp_dir("merge");
    let (a, b, m) = (dir.join("a"), dir.join("b"), dir.join("m"));
    for (out, seed) in [(&a, "0"), (&b, "1")] {
        let (ok, _, err) = ncasense(
            &["data", "generate", "--placements", "2", "--samples", "3", "--seed", seed, "--out"]
                .iter()
                .copied()
                .chain([path(out).as_str()])
                .collect::<Vec<_>>(),
        );
        assert!(ok, "{err}");
    }
    let (na, nb) = (stats(&a)["placements"].as_u64().unwrap(), stats(&b)["placements"].as_u64().unwrap());
    let (ok, out, err) = ncasense(&["data", "merge", &path(&a), &path(&b), "--out", &path(&m)]);
    assert!(ok, "{err}");
    assert!(out.contains(&format!("{} placements", na + nb)), "{out}");
    let merged = stats(&m);
    assert_eq!(merged["placements"].as_u64().unwrap(), na + nb);
    assert_eq!(merged["samples"].as_u64().unwrap(), (na + nb) * 3);
    let info: Value = serde_json::from_slice(&std::fs::read(m.join("dataset.json")).unwrap()).unwrap();
    let last = info["placements"].as_array().unwrap().last().unwrap().clone();
    assert_eq!(last["id"].as_u64().unwrap(), na + nb - 1, "placements renumbered");
    assert!(last["source"].as_str().unwrap().starts_with(&path(&b)), "{last}");

    // Onto an input: refused, the input untouched.
    let before = files_of(&a);
    let (ok, _, err) = ncasense(&["data", "merge", &path(&a), &path(&b), "--out", &path(&a), "--force"]);
    assert!(!ok && err.contains(&path(&a)), "{err}");
    assert_eq!(files_of(&a), before);
    // Onto an existing set: only with --force.
    let (ok, _, err) = ncasense(&["data", "merge", &path(&b), &path(&a), "--out", &path(&m)]);
    assert!(!ok && err.contains("--force"), "{err}");
    let (ok, _, err) = ncasense(&["data", "merge", &path(&b), &path(&a), "--out", &path(&m), "--force"]);
    assert!(ok, "{err}");
    let info: Value = serde_json::from_slice(&std::fs::read(m.join("dataset.json")).unwrap()).unwrap();
    assert!(info["placements"][0]["source"].as_str().unwrap().starts_with(&path(&b)), "{info}");
    // Sets of different boards: the field named.
    let c = dir.join("c");
    let (ok, _, err) = ncasense(&[
        "data",
        "generate",
        "--placements",
        "1",
        "--samples",
        "2",
        "--rows",
        "3",
        "--cols",
        "3",
        "--out",
        &path(&c),
    ]);
    assert!(ok, "{err}");
    let (ok, _, err) = ncasense(&["data", "merge", &path(&a), &path(&c), "--out", &path(&dir.join("bad"))]);
    assert!(!ok && err.contains("geometry"), "{err}");
    assert!(!dir.join("bad").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn live_record_appends_a_placement_and_an_interrupted_recording_changes_nothing() {
    let dir = temp_dir("append");
    let cal = dir.join("calibration.json");
    let (ok, _, err) = ncasense(&["board", "calibrate", "--out", &path(&cal)]);
    assert!(ok, "{err}");
    let script = dir.join("script.json");
    std::fs::write(&script, r#"[{"t": 0, "object": null}, {"t": 1, "object": "B", "x": 10, "y": -5}]"#).unwrap();
    let capture = dir.join("capture.bin");
    common::simulate_to_file(&capture, Some(&script), &["--frames", "60", "--rate", "20"]);
    let live = |record: &Path, label: &str, append: Option<&Path>, port: &Path| {
        let mut argv: Vec<String> = ["live", "--json", "--baseline-frames", "10", "--settle-frames", "30", "--label"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        argv.extend([label.into(), "--calibration".into(), path(&cal), "--record".into(), path(record)]);
        if let Some(ds) = append {
            argv.extend(["--append-to".into(), path(ds)]);
        }
        argv.extend(["--port".into(), path(port)]);
        let argv: Vec<&str> = argv.iter().map(String::as_str).collect();
        ncasense(&argv)
    };
    // The first placement, its data set merged into a set of its own.
    let (ok, _, err) = live(&dir.join("rec1"), "B@10,-5", None, &capture);
    assert!(ok, "{err}");
    let ds = dir.join("ds");
    let (ok, _, err) = ncasense(&["data", "merge", &path(&dir.join("rec1/dataset")), "--out", &path(&ds)]);
    assert!(ok, "{err}");
    // The second appended.
    let (ok, _, err) = live(&dir.join("rec2"), "B@12,-4", Some(&ds), &capture);
    assert!(ok, "{err}");
    assert!(err.contains("appended") && err.contains(&path(&ds)), "{err}");
    let st = stats(&ds);
    assert_eq!((st["placements"].as_u64(), st["samples"].as_u64()), (Some(2), Some(40)), "{st}");
    let info: Value = serde_json::from_slice(&std::fs::read(ds.join("dataset.json")).unwrap()).unwrap();
    assert_eq!(info["placements"][1]["x_mm"].as_f64(), Some(12.0), "{info}");

    // A recording that stops with an error (a board of another size starts sending) leaves
    // the set as it was.
    let other = dir.join("capture-8x8.bin");
    common::simulate_to_file(&other, None, &["--rows", "8", "--cols", "8", "--frames", "20", "--rate", "20"]);
    let broken = dir.join("broken.bin");
    let mut bytes = std::fs::read(&capture).unwrap();
    bytes.extend(std::fs::read(&other).unwrap());
    std::fs::write(&broken, bytes).unwrap();
    let before = files_of(&ds);
    let (ok, _, err) = live(&dir.join("rec3"), "B@0,0", Some(&ds), &broken);
    assert!(!ok, "{err}");
    assert!(err.contains(&path(&ds)) && err.contains("not appended"), "{err}");
    assert_eq!(files_of(&ds), before);
    // A set that does not exist is refused before recording.
    let (ok, _, err) = live(&dir.join("rec4"), "B@0,0", Some(&dir.join("none")), &capture);
    assert!(!ok && err.contains("none"), "{err}");
    assert!(!dir.join("rec4").exists(), "nothing recorded");
    let (ok, _, err) = ncasense(&["live", "--json", "--append-to", &path(&ds), "--port", &path(&capture)]);
    assert!(!ok && err.contains("--append-to needs --label"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn reproduce_on_a_set_of_one_placement_names_the_count_and_the_minimum() {
    let dir = temp_dir("one");
    let one = dir.join("one");
    let (ok, _, err) =
        ncasense(&["data", "generate", "--placements", "1", "--samples", "3", "--objects", "A", "--out", &path(&one)]);
    assert!(ok, "{err}");
    let (ok, _, err) = ncasense(&["reproduce", "--data", &path(&one), "--out", &path(&dir.join("report")), "--json"]);
    assert!(!ok, "{err}");
    assert!(err.contains("1 placement") && err.contains("at least 2"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

//! Moving and several objects from the command line: `data generate --motion` writes format
//! version 2 (sequences, frames), `data split` keeps sequences whole, `eval` on such a set adds
//! the tracking table (and a `tracking` key with `--json`), and `infer` with a relative model
//! prints one estimate per connected contact region.

mod common;

use common::{kit_arg, ncasense, temp_dir};
use ncasense::dataset::Dataset;

#[test]
fn motion_data_split_and_eval() {
    let dir = temp_dir("motion");
    let data = dir.join("moving");
    let d = data.to_str().unwrap();
    let (ok, out, err) = ncasense(&[
        "data",
        "generate",
        "--out",
        d,
        "--quick",
        "--objects",
        "A,T",
        "--motion",
        "circle",
        "--speed",
        "80",
        "--frames",
        "30",
        "--sequences",
        "3",
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("generated 180 samples in 6 placements"), "{out}");
    let set = Dataset::load(&data).unwrap();
    assert_eq!((set.info.format_version, set.info.sequences.len()), (2, 6));
    let (train, test) = (dir.join("train"), dir.join("test"));
    let (ok, _, err) = ncasense(&[
        "data",
        "split",
        "--data",
        d,
        "--train-out",
        train.to_str().unwrap(),
        "--test-out",
        test.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let (train, test) = (Dataset::load(&train).unwrap(), Dataset::load(&test).unwrap());
    assert_eq!(train.info.sequences.len() + test.info.sequences.len(), 6);
    let parents = |x: &Dataset| x.info.sequences.iter().map(|q| q.parent_id.unwrap()).collect::<Vec<_>>();
    assert!(parents(&train).iter().all(|p| !parents(&test).contains(p)));
    assert!(train.samples.iter().chain(&test.samples).all(|s| s.frame.is_some()));

    let model = kit_arg("Calibrated.safetensors");
    let (ok, out, err) = ncasense(&["eval", "--model", &model, "--data", d]);
    assert!(ok, "{err}");
    assert!(out.contains("tracking its sequences (error / lag):") && out.contains("| carried |"), "{out}");
    let (ok, out, err) = ncasense(&["eval", "--model", &model, "--data", d, "--json"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let points = v["tracking"].as_array().unwrap();
    assert_eq!(points.len(), 8);
    assert!((points[0]["speed_mm_s"].as_f64().unwrap() - 80.0).abs() < 3.0, "{}", points[0]);
    assert_eq!(v["architecture"], "NCA", "the accuracy figures are kept beside");

    let (ok, _, err) = ncasense(&["data", "generate", "--out", d, "--motion", "spiral", "--force"]);
    assert!(!ok && err.contains("expected line, circle, walk or script:FILE"), "{err}");
    let (ok, _, err) =
        ncasense(&["data", "generate", "--out", d, "--quick", "--motion", "line", "--speed", "9000", "--force"]);
    assert!(!ok && err.contains("path speed 9000 mm/s: accepted range is 0..=5000"), "{err}");
}

#[test]
fn infer_prints_one_estimate_per_contact_region() {
    let dir = temp_dir("regions");
    let mut reading = vec!["0"; 100];
    for (r, c) in [(1, 1), (1, 2), (1, 3), (2, 2), (6, 6), (7, 6), (8, 6), (8, 7)] {
        reading[r * 10 + c] = "1";
    }
    let file = dir.join("two.csv");
    std::fs::write(&file, reading.join(",") + "\n").unwrap();
    let model = kit_arg("Scalability.safetensors");
    let args = [
        "infer",
        "--model",
        &model,
        "--readings",
        file.to_str().unwrap(),
        "--rows",
        "10",
        "--cols",
        "10",
        "--fire-rate",
        "1",
        "--steps",
        "20",
    ];
    let (ok, out, err) = ncasense(&args);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let objects = v["objects"].as_array().unwrap();
    assert_eq!(objects.len(), 2, "{v}");
    // The T's centre is (-2.5, -3.25) tiles, the L's (1.75, 2.75).
    for (o, truth) in objects.iter().zip([[-2.5, -3.25], [1.75, 2.75]]) {
        let (x, y) = (o[0].as_f64().unwrap(), o[1].as_f64().unwrap());
        assert!((x - truth[0]).hypot(y - truth[1]) < 0.5, "{o} vs {truth:?}");
    }
    let absolute = kit_arg("Calibrated.safetensors");
    let (ok, out, _) = ncasense(&[&args[..2], &[absolute.as_str()], &args[3..9]].concat());
    assert!(!ok || !out.contains("objects"), "absolute models print no objects");
}

//! `ncasense board` and `ncasense data`: the twin and the data-set pipeline end to end.

mod common;

use common::{ncasense, temp_dir};

#[test]
fn simulate_prints_loads_where_the_object_is() {
    let (ok, out, err) =
        ncasense(&["board", "simulate", "--object", "B", "--x=-56.25", "--y=-56.25", "--samples", "5", "--json"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let g: Vec<f64> = v["calibrated_g"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    // A 72 mm square centred on coil 0 covers all of coil 0's square: 500 g * 900 / 5184 = 87 g.
    assert!(g[0] > 60.0 && g[0] < 110.0, "{g:?}");
    assert!(g[15].abs() < 10.0, "{g:?}");
    let (ok, out, _) = ncasense(&["board", "simulate", "--object", "T", "--samples", "2"]);
    assert!(ok);
    assert!(out.contains("calibrated (g):") && out.contains("row 3:"));
    let (ok, _, err) = ncasense(&["board", "simulate", "--object", "nope"]);
    assert!(!ok && err.contains("no object \"nope\""), "{err}");
}

#[test]
fn calibrate_and_characterize() {
    let d = temp_dir("cal");
    let cal = d.join("cal.json");
    let rec = d.join("rec.csv");
    let (ok, out, err) = ncasense(&[
        "board",
        "calibrate",
        "--out",
        cal.to_str().unwrap(),
        "--records-out",
        rec.to_str().unwrap(),
        "--repetitions",
        "2",
        "--samples",
        "3",
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("fitted 16 coils"));
    let md = d.join("report.md");
    let js = d.join("report.json");
    let (ok, _, err) = ncasense(&[
        "board",
        "characterize",
        "--from-records",
        rec.to_str().unwrap(),
        "--markdown",
        md.to_str().unwrap(),
        "--json",
        js.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(std::fs::read_to_string(&md).unwrap().contains("| crosstalk (%) |"));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&js).unwrap()).unwrap();
    assert_eq!(v["coils"].as_array().unwrap().len(), 16);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn generate_split_threshold_stats() {
    let d = temp_dir("data");
    let ds = d.join("ds");
    let (ok, out, err) = ncasense(&["data", "generate", "--out", ds.to_str().unwrap(), "--quick", "--seed", "4"]);
    assert!(ok, "{err}");
    assert!(out.contains("generated 900 samples in 90 placements"), "{out}");
    let (tr, te) = (d.join("tr"), d.join("te"));
    let (ok, out, err) = ncasense(&[
        "data",
        "split",
        "--data",
        ds.to_str().unwrap(),
        "--train-out",
        tr.to_str().unwrap(),
        "--test-out",
        te.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("train: 45 placements, 450 samples"), "{out}");
    let th = d.join("th");
    let (ok, _, err) = ncasense(&[
        "data",
        "threshold",
        "--data",
        te.to_str().unwrap(),
        "--out",
        th.to_str().unwrap(),
        "--value",
        "25",
    ]);
    assert!(ok, "{err}");
    let png = d.join("cov.png");
    let (ok, out, err) = ncasense(&["data", "stats", "--data", th.to_str().unwrap(), "--png", png.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(out.contains("450 samples in 45 placements"), "{out}");
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
    let (ok, _, err) = ncasense(&["data", "stats", "--data", d.join("missing").to_str().unwrap()]);
    assert!(!ok && err.contains("dataset.json"), "{err}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn import_refuses_or_skips_a_broken_kit() {
    let d = temp_dir("kit");
    let good = d.join("kit/S/S_01");
    let bad = d.join("kit/S/S_02");
    for f in [&good, &bad] {
        std::fs::create_dir_all(f).unwrap();
        std::fs::write(f.join("center_of_mass_estimate.csv"), ",CAMERA\n0,3.5\n1,-7\n").unwrap();
    }
    let header = format!(",{}\n", (0..16).map(|k| k.to_string()).collect::<Vec<_>>().join(","));
    let row = |i: usize| format!("{i},{}\n", vec!["1.5"; 16].join(","));
    let readings = format!("{header}{}{}", row(0), row(1));
    for name in ["calibrated_sensor_data_all_recordings.csv", "uncalibrated_sensor_data.csv"] {
        std::fs::write(good.join(name), &readings).unwrap();
    }
    std::fs::write(bad.join("calibrated_sensor_data_all_recordings.csv"), &readings).unwrap();
    let out_dir = d.join("out");
    let kit = d.join("kit");
    let (ok, _, err) =
        ncasense(&["data", "import", "--kit", kit.to_str().unwrap(), "--out", out_dir.to_str().unwrap()]);
    assert!(!ok && err.contains("S_02") && err.contains("uncalibrated_sensor_data.csv"), "{err}");
    let (ok, out, err) =
        ncasense(&["data", "import", "--kit", kit.to_str().unwrap(), "--out", out_dir.to_str().unwrap(), "--skip-bad"]);
    assert!(ok, "{err}");
    assert!(err.contains("skipped") && err.contains("S_02"), "{err}");
    assert!(out.contains("imported 1 placements, 2 samples (1 folders skipped)"), "{out}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn import_flip_rows_stores_the_kit_rows_in_the_spec_order() {
    let d = temp_dir("kit-flip");
    let place = d.join("kit/T/T_01");
    std::fs::create_dir_all(&place).unwrap();
    std::fs::write(place.join("center_of_mass_estimate.csv"), ",CAMERA\n0,3.5\n1,-7\n").unwrap();
    // Coil k reads k: kit row 0 holds 0..=3, kit row 3 holds 12..=15.
    let header = format!(",{}\n", (0..16).map(|k| k.to_string()).collect::<Vec<_>>().join(","));
    let row = format!("0,{}\n", (0..16).map(|k| k.to_string()).collect::<Vec<_>>().join(","));
    for name in ["calibrated_sensor_data_all_recordings.csv", "uncalibrated_sensor_data.csv"] {
        std::fs::write(place.join(name), format!("{header}{row}")).unwrap();
    }
    let kit = d.join("kit");
    let (kept, flipped) = (d.join("kept"), d.join("flipped"));
    let (ok, _, err) = ncasense(&["data", "import", "--kit", kit.to_str().unwrap(), "--out", kept.to_str().unwrap()]);
    assert!(ok, "{err}");
    let (ok, out, err) = ncasense(&[
        "data",
        "import",
        "--kit",
        kit.to_str().unwrap(),
        "--out",
        flipped.to_str().unwrap(),
        "--flip-rows",
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("rows flipped"), "{out}");
    let kept = ncasense::dataset::Dataset::load(&kept).unwrap();
    let flipped = ncasense::dataset::Dataset::load(&flipped).unwrap();
    let expect: Vec<f32> = [12, 13, 14, 15, 8, 9, 10, 11, 4, 5, 6, 7, 0, 1, 2, 3].iter().map(|&v| v as f32).collect();
    assert_eq!(kept.samples[0].calibrated, (0..16).map(|v| v as f32).collect::<Vec<_>>());
    assert_eq!(flipped.samples[0].calibrated, expect);
    assert_eq!(flipped.samples[0].uncalibrated, expect);
    assert_eq!(flipped.samples[0].centre, [3.5, -7.0]);
    let _ = std::fs::remove_dir_all(&d);
}

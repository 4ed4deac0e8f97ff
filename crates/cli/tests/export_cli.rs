//! `ncasense export` and `ncasense int8-report` end to end, on the reference kit's model.

mod common;

use common::{kit_arg, ncasense, temp_dir};

fn kit_model() -> String {
    kit_arg("Calibrated.safetensors")
}

#[test]
fn footprint_of_the_paper_model() {
    let (ok, out, err) = ncasense(&["export", "--footprint"]);
    assert!(ok, "{err}");
    // 7,436 f32 numbers; int8: 7,296 weights + 326 f32 scales and biases.
    assert!(out.contains("29744 B") && out.contains("8600 B"), "{out}");
    assert!(out.contains("7701") && out.contains("600 MHz"), "{out}");
    let (ok, out, err) = ncasense(&["export", "--footprint", "--model", &kit_model()]);
    assert!(ok, "{err}");
    assert!(out.contains("Calibrated.safetensors") && out.contains("29744 B"));
}

#[test]
fn exports_c_and_rust_and_refuses_int8_without_calibration() {
    let dir = temp_dir("formats");
    let header = dir.join("nca_model.h");
    let (ok, _, err) =
        ncasense(&["export", "--model", &kit_model(), "--format", "c-header", "--out", header.to_str().unwrap()]);
    assert!(ok, "{err}");
    let text = std::fs::read_to_string(&header).unwrap();
    assert!(text.contains("#define NCA_CHANNELS 15") && text.contains("static inline void nca_step("));
    assert!(text.contains("static const float nca_w1[NCA_HIDDEN_UNITS * NCA_PERCEPTION_WIDTH]"));

    let (ok, out, err) = ncasense(&["export", "--model", &kit_model(), "--format", "rust"]);
    assert!(ok, "{err}");
    assert!(out.contains("pub static WEIGHTS: MlpWeights<'static>") && out.contains("static W1: [f32; 5760]"));

    let (ok, _, err) = ncasense(&["export", "--model", &kit_model(), "--format", "rust", "--precision", "int8"]);
    assert!(!ok && err.contains("--precision int8 needs --activation-data"), "{err}");
    let (ok, _, err) = ncasense(&["export", "--model", "/nonexistent/model.safetensors", "--format", "rust"]);
    assert!(!ok && err.contains("/nonexistent/model.safetensors"), "{err}");
    let (ok, _, err) = ncasense(&["export", "--model", &kit_model()]);
    assert!(!ok && err.contains("--format"), "{err}");
}

#[test]
fn int8_export_and_accuracy_report_on_twin_data() {
    let dir = temp_dir("int8");
    let data = dir.join("data");
    let (ok, _, err) = ncasense(&["data", "generate", "--quick", "--seed", "3", "--out", data.to_str().unwrap()]);
    assert!(ok, "{err}");
    let (ok, out, err) = ncasense(&[
        "export",
        "--model",
        &kit_model(),
        "--format",
        "c-header",
        "--precision",
        "int8",
        "--activation-data",
        data.to_str().unwrap(),
        "--calibration-samples",
        "5",
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("#define NCA_PRECISION_INT8 1") && out.contains("static const int8_t nca_w1["));
    // The old name of --activation-data still works and gives the same header.
    let d = data.to_str().unwrap();
    let old = ["--format", "c-header", "--precision", "int8", "--calibration", d, "--calibration-samples", "5"];
    let (ok, old_out, err) = ncasense(&[&["export", "--model", &kit_model()][..], &old[..]].concat());
    assert!(ok && old_out == out, "{err}");
    // A data set of another pitch is refused, naming the folder.
    let wide = dir.join("wide");
    let json = std::fs::read_to_string(data.join("dataset.json")).unwrap().replace("37.5", "40.0");
    std::fs::create_dir_all(&wide).unwrap();
    std::fs::write(wide.join("dataset.json"), json).unwrap();
    std::fs::copy(data.join("samples.csv"), wide.join("samples.csv")).unwrap();
    let w = wide.to_str().unwrap();
    let (ok, _, err) = ncasense(&[
        "export",
        "--model",
        &kit_model(),
        "--format",
        "rust",
        "--precision",
        "int8",
        "--activation-data",
        w,
    ]);
    assert!(!ok && err.contains("wide") && err.contains("pitch is 40 mm"), "{err}");

    let (ok, out, err) = ncasense(&[
        "int8-report",
        "--model",
        &kit_model(),
        "--data",
        data.to_str().unwrap(),
        "--samples",
        "12",
        "--calibration-samples",
        "6",
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("12 samples") && out.contains("f32 error") && out.contains("int8 error"), "{out}");
    assert!(out.contains("int8 mean error - f32 mean error:"), "{out}");
}

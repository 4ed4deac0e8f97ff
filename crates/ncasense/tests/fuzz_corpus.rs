//! Replays the committed fuzz corpus on stable Rust: every file of
//! `fuzz/corpus/<target>/` goes through the same check the cargo-fuzz target runs
//! (`fuzz/checks.rs`), so an input that once crashed a loader, or a seed, keeps being tried by
//! `cargo test`. Inputs that crash a loader not yet fixed lie in `fuzz/crashes/<target>/`,
//! which is not replayed (see `fuzz/README.md`).

#[path = "../fuzz/checks.rs"]
mod checks;

use checks::Verdict;

use std::path::{Path, PathBuf};

fn corpus_dir(target: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz").join("corpus").join(target)
}

/// Every file of a corpus folder, sorted; panics if the folder is missing or empty.
fn corpus_files(target: &str, dir: &Path) -> Vec<PathBuf> {
    let entries = std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    let mut files: Vec<PathBuf> = entries.map(|e| e.expect("corpus entry").path()).filter(|p| p.is_file()).collect();
    files.sort();
    assert!(!files.is_empty(), "{}: the corpus of target {target} is empty", dir.display());
    files
}

/// Runs `check` on every file of `dir`; panics, naming the file, when a check panics, or when
/// a hand-made seed (`seed-*`, unless named `seed-refused-*`) is refused: the seeds are there
/// to take the re-validation path.
fn replay_dir(target: &str, dir: &Path, check: fn(&[u8]) -> Verdict) {
    for path in corpus_files(target, dir) {
        let bytes = std::fs::read(&path).expect("corpus file");
        let outcome = std::panic::catch_unwind(|| check(&bytes));
        let Ok(verdict) = outcome else { panic!("target {target}: the check panicked on {}", path.display()) };
        let name = path.file_name().unwrap_or_default().to_string_lossy();
        if name.starts_with("seed-") && !name.starts_with("seed-refused-") {
            assert_eq!(verdict, Verdict::Accepted, "target {target}: the seed {} is refused", path.display());
        }
    }
}

fn replay(target: &str) {
    let check = checks::TARGETS.iter().find(|(name, _)| *name == target).expect("a known target").1;
    replay_dir(target, &corpus_dir(target), check);
}

#[test]
fn every_target_has_a_corpus_and_a_replay_test() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz").join("corpus");
    let mut folders: Vec<String> = std::fs::read_dir(&dir)
        .expect("corpus folder")
        .map(|e| e.expect("corpus entry").file_name().to_string_lossy().into_owned())
        .collect();
    folders.sort();
    let mut targets: Vec<String> = checks::TARGETS.iter().map(|(name, _)| name.to_string()).collect();
    targets.sort();
    assert_eq!(folders, targets, "corpus folders and checked targets differ");
    let manifest = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/Cargo.toml")).unwrap();
    for t in &targets {
        assert!(manifest.contains(&format!("name = \"{t}\"")), "fuzz/Cargo.toml lists no target {t}");
    }
}

#[test]
fn split_nul_cuts_into_exactly_n_parts() {
    assert_eq!(checks::split_nul(b"a\0b\0c", 2), vec![&b"a"[..], &b"b\0c"[..]]);
    assert_eq!(checks::split_nul(b"a", 3), vec![&b"a"[..], &b""[..], &b""[..]]);
    assert_eq!(checks::split_nul(b"", 1), vec![&b""[..]]);
}

#[test]
fn a_panicking_check_or_an_empty_corpus_fails_the_replay() {
    let scratch = checks::Scratch::new("replay-self-test");
    let empty = std::panic::catch_unwind(|| replay_dir("self-test", scratch.path(), |_| Verdict::Refused));
    assert!(empty.is_err(), "an empty corpus folder must fail");
    std::fs::write(scratch.path().join("input"), b"x").unwrap();
    replay_dir("self-test", scratch.path(), |_| Verdict::Refused);
    let panics = std::panic::catch_unwind(|| replay_dir("self-test", scratch.path(), |_| panic!("a failing check")));
    assert!(panics.is_err(), "a check that panics must fail the replay");
    std::fs::write(scratch.path().join("seed-good"), b"x").unwrap();
    let refused = std::panic::catch_unwind(|| replay_dir("self-test", scratch.path(), |_| Verdict::Refused));
    assert!(refused.is_err(), "a refused seed must fail the replay");
}

macro_rules! replay_tests {
    ($($name:ident),* $(,)?) => {
        $(
            #[test]
            fn $name() {
                replay(stringify!($name));
            }
        )*
    };
}

replay_tests!(
    frame_decoder,
    model_file,
    readings,
    dataset_folder,
    kit_csv,
    calibration_json,
    twin_params_json,
    objects_json,
    swarm_message,
    vision_image,
    motion_script,
    cnn_file,
    calibration_records,
    training_arrays,
);

/// Writes the hand-made seeds of every target into `fuzz/corpus/<target>/seed-*`. Run it after a format
/// change: `cargo test -p ncasense --test fuzz_corpus -- --ignored write_seed_corpus`.
#[test]
#[ignore = "writes the seed corpus into the source tree"]
fn write_seed_corpus() {
    use ncasense::agent::{StateLayout, Variant};
    use ncasense::board::calibration::{simulate_indentation, Calibration, IndentationProtocol};
    use ncasense::board::{BoardGeometry, BoardTwin, TwinParameters};
    use ncasense::dataset::{Dataset, DatasetInfo, DatasetSource, ObjectInfo, PlacementInfo, Sample};
    use ncasense::model::{NcaConfig, NcaModel};
    use rand::SeedableRng;

    let write = |target: &str, name: &str, bytes: &[u8]| {
        let dir = corpus_dir(target);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(format!("seed-{name}")), bytes).unwrap();
    };
    let with_selector = |selector: u8, text: &str| [&[selector][..], text.as_bytes()].concat();

    // frame_decoder: the first byte picks the mode (`% 3`: 0 auto, 1 binary, 2 CSV) and the
    // chunk size (`1 + b >> 2`).
    let frame = ncasense::device::Frame {
        sequence: 7,
        timestamp_us: 123_456,
        channels: (0..16u32)
            .map(|k| ldc1614::ChannelReading { code: 0x0100_0000 + k * 977, flags: Default::default() })
            .collect(),
    };
    let mut binary = Vec::new();
    ncasense::device::encode_frame(&frame, &mut binary).unwrap();
    ncasense::device::encode_frame(&frame, &mut binary).unwrap();
    write("frame_decoder", "binary", &[&[0x82][..], &binary].concat());
    let csv = ncasense::device::encode_csv_line(&frame);
    write("frame_decoder", "csv", &with_selector(0x02, &format!("{csv}\n{csv}\n")));
    write("frame_decoder", "auto-chunked", &[&[0x21][..], &binary, csv.as_bytes(), b"\n"].concat());

    // model_file: two tiny models, absolute and relative.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    for (name, layout, variant) in [
        ("tiny-absolute", StateLayout { estimate: 2, constants: 2, sensor: 1, hidden: 1 }, Variant::Absolute),
        ("tiny-relative", StateLayout { estimate: 2, constants: 0, sensor: 1, hidden: 1 }, Variant::Relative),
    ] {
        let base = if variant == Variant::Absolute { NcaConfig::paper_absolute() } else { NcaConfig::paper_relative() };
        let config = NcaConfig { layout, hidden_units: 2, ..base };
        let mut model = NcaModel::new(config, &mut rng);
        model.w2.iter_mut().enumerate().for_each(|(i, w)| *w = 0.01 * i as f32);
        let bytes = ncasense::model::io::to_bytes(&model, &Default::default()).unwrap();
        write("model_file", &format!("{name}.safetensors"), &bytes);
    }

    // readings: the first byte is the cell count - 1 (mod 16).
    write(
        "readings",
        "4-cells",
        &with_selector(3, "# a comment\n1,2,3,4\n\n 5 6  7\t8 # trailing\r\n9, 10 ,11, -1.5e2\n"),
    );
    write(
        "readings",
        "16-cells",
        &with_selector(15, &format!("{}\n", (0..16).map(|k| k.to_string()).collect::<Vec<_>>().join(","))),
    );
    write("readings", "refused-empty-field", &with_selector(1, "\u{feff}0.5 0.25\n1,,2\n"));

    // dataset_folder: dataset.json, NUL, samples.csv.
    let info = DatasetInfo {
        format_version: 1,
        geometry: BoardGeometry { rows: 1, cols: 2, ..BoardGeometry::PAPER },
        source: DatasetSource::Kit { root: "kit".into() },
        objects: vec![ObjectInfo { name: "T".into(), mass_g: Some(72.0), face: None }],
        placements: vec![PlacementInfo {
            id: 0,
            object: "T".into(),
            x_mm: 1.5,
            y_mm: -2.0,
            rotation_deg: None,
            source: None,
            parent_id: None,
        }],
        calibrated_unit: "g".into(),
        uncalibrated_unit: "codes/256".into(),
        threshold: None,
        notes: vec![],
        sequences: vec![],
    };
    let sample = |index: u32, raw: Option<Vec<u32>>| Sample {
        placement: 0,
        index,
        centre: [1.5, -2.0],
        raw,
        uncalibrated: vec![0.25, -1.0],
        calibrated: vec![10.5, 0.0],
        flags: vec![0, 0xA],
        frame: None,
    };
    let scratch = checks::Scratch::new("seed");
    let dataset = Dataset { info, samples: vec![sample(0, Some(vec![25_000_000, 7])), sample(1, None)] };
    dataset.save(scratch.path()).unwrap();
    let json = std::fs::read(scratch.path().join("dataset.json")).unwrap();
    let samples = std::fs::read(scratch.path().join("samples.csv")).unwrap();
    write("dataset_folder", "tiny", &[&json[..], &[0], &samples].concat());

    // kit_csv: the first byte picks the board (here 2 x 2: 1 + 1 % 4, 1 + (5 / 4) % 4).
    let readings = |base: f32| {
        let mut s = String::from(",s0,s1,s2,s3\n");
        for r in 0..3 {
            s += &format!("{r},{},{},{},{}\n", base + r as f32, base + 0.5, base - 1.0, base * 2.0);
        }
        s
    };
    let kit = format!(",CAMERA\n0,12.5\n1,-3.25\n\0{}\0{}", readings(10.0), readings(0.5));
    write("kit_csv", "2x2", &with_selector(5, &kit));
    write("kit_csv", "2x2-flipped", &with_selector(5 | 16, &kit));

    // calibration_json: a fit on a 1 x 2 twin.
    let twin =
        BoardTwin::new(BoardGeometry { rows: 1, cols: 2, ..BoardGeometry::PAPER }, TwinParameters::ideal(), 3).unwrap();
    let protocol = IndentationProtocol {
        loads_g: vec![50.0, 200.0, 400.0],
        repetitions: 1,
        samples_per_level: 2,
        ..IndentationProtocol::paper()
    };
    let records = simulate_indentation(&twin, &protocol).unwrap();
    let calibration = Calibration::fit(&records, 1, 2, 2).unwrap();
    calibration.save(&scratch.path().join("c.json")).unwrap();
    write("calibration_json", "1x2-degree-2", &std::fs::read(scratch.path().join("c.json")).unwrap());

    // twin_params_json: all fields, none (defaults), and a partial object.
    write("twin_params_json", "default", serde_json::to_string_pretty(&TwinParameters::default()).unwrap().as_bytes());
    write("twin_params_json", "empty", b"{}");
    write("twin_params_json", "partial", b"{\"noise_codes\": 0, \"crosstalk_edge\": 0.2, \"baseline_samples\": 3}");

    // objects_json: one object, and an array with a hole.
    write("objects_json", "one", br#"{"name": "sq", "mass_g": 100, "outer": [[0,0],[30,0],[30,30],[0,30]]}"#);
    write(
        "objects_json",
        "array-with-hole",
        br#"[{"name": "ring", "mass_g": 50.5, "outer": [[0,0],[40,0],[40,40],[0,40]], "holes": [[[10,10],[10,30],[30,30],[30,10]]]}, {"name": "tri", "mass_g": 1, "outer": [[0,0],[10,0],[0,10]]}]"#,
    );

    // swarm_message: one message of three channels.
    let message = ncasense_swarm::StateMessage::new(
        ncasense_swarm::CellId::new(3, 2),
        0xDEAD_BEEF,
        41,
        1_234_567,
        &[-3.0, 0.5, 1e-3],
    );
    write("swarm_message", "three-channels", &message.encode());

    // vision_image: a 24 x 24 marker (white square, black centre) as PNG and JPEG, and a
    // 16-bit RGBA PNG.
    let marker = image::RgbImage::from_fn(24, 24, |x, y| match (x, y) {
        (8..=11, 8..=11) => image::Rgb([0, 0, 0]),
        (4..=15, 4..=15) => image::Rgb([255, 255, 255]),
        _ => image::Rgb([70, 70, 70]),
    });
    for (name, format) in [("marker.png", image::ImageFormat::Png), ("marker.jpg", image::ImageFormat::Jpeg)] {
        let mut bytes = std::io::Cursor::new(Vec::new());
        marker.write_to(&mut bytes, format).unwrap();
        write("vision_image", name, &bytes.into_inner());
    }
    let rgba16 = image::ImageBuffer::<image::Rgba<u16>, _>::from_fn(3, 2, |x, y| {
        image::Rgba([x as u16 * 9000, y as u16 * 30000, 65535, 40000])
    });
    let mut bytes = std::io::Cursor::new(Vec::new());
    image::DynamicImage::ImageRgba16(rgba16).write_to(&mut bytes, image::ImageFormat::Png).unwrap();
    write("vision_image", "rgba16.png", &bytes.into_inner());

    // motion_script: a script of known objects (A, T, X), and one naming an unknown object.
    let script = r#"[{"t": 0.5, "object": "A", "x": -20, "y": 15}, {"t": 2.0, "object": "T", "x": 30, "y": -30, "angle_deg": 90}, {"t": 3.0, "object": null}]"#;
    write("motion_script", "three-entries.json", script.as_bytes());
    write("motion_script", "refused-unknown-object.json", br#"[{"t": 1, "object": "Q", "x": 0, "y": 0}]"#);

    // cnn_file: a tiny CNN (2 x 2 board, one channel, one hidden unit).
    let tiny = ncasense::baseline::CnnConfig { rows: 2, cols: 2, conv_channels: 1, hidden_units: 1 };
    let cnn = ncasense::baseline::CnnModel::new(tiny, &mut rand_chacha::ChaCha8Rng::seed_from_u64(2));
    write("cnn_file", "tiny.safetensors", &ncasense::baseline::io::cnn_to_bytes(&cnn).unwrap());

    // calibration_records: the first byte is the coil count - 1 (mod 16).
    let records =
        "loaded_coil,repetition,phase,load_g,delta_0,delta_1\n0,0,loading,50,12.5,0.25\n1,0,unloading,0,0,-1\n";
    write("calibration_records", "two-coils.csv", &with_selector(1, records));
    write(
        "calibration_records",
        "refused-coil-3.csv",
        &with_selector(1, &records.replace("1,0,unloading", "3,0,unloading")),
    );

    // training_arrays: one 1 x 2 sample, and a board of no cells.
    write(
        "training_arrays",
        "one-sample.json",
        br#"{"rows": 1, "cols": 2, "readings": [1.0, 2.5], "targets": [[0.5, -0.5]]}"#,
    );
    write(
        "training_arrays",
        "refused-empty-board.json",
        br#"{"rows": 0, "cols": 2, "readings": [], "targets": [[0, 0]]}"#,
    );
}

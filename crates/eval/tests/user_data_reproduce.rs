//! `reproduce` on a user's data set: a small kit-layout recording made by a generator of this
//! test's own (its own coil response, a saturating exponential with per-coil gain, and its own
//! noise, unlike the board twin), imported with the kit importer, run with short training; the
//! report's saved-model figures must equal what `evaluate_saved` prints for the model files on
//! the test data written beside the report. A second run with one reading kind and one object
//! skips what those data cannot support and still writes every figure.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use ncasense_board::BoardGeometry;
use ncasense_data::{import_kit, Dataset, ImportPolicy, KitImportOptions};
use ncasense_eval::experiments::evaluate::EvaluateOptions;
use ncasense_eval::experiments::reproduce::{reproduce_on, DataSource, Silent};
use ncasense_eval::experiments::results::ReproduceSettings;
use ncasense_eval::experiments::{evaluate_saved, SavedModel};
use ncasense_eval::report::write_run;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ncasense-user-data-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// This test's own board: a coil reads `gain * (1 - exp(-load / 60))` of a Gaussian load
/// footprint (sigma 22 mm, 150 g), plus noise uniform in +-3 % of full scale and a per-coil
/// offset; the uncalibrated readings are the same through a per-coil power law.
fn write_kit(root: &Path, placements: &[(char, f32, f32)], samples: usize, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let gains: Vec<f32> = (0..16).map(|_| rng.gen_range(0.7..1.3)).collect();
    let offsets: Vec<f32> = (0..16).map(|_| rng.gen_range(-2.0..2.0)).collect();
    let header = format!(",{}\n", (0..16).map(|k| format!("s{k}")).collect::<Vec<_>>().join(","));
    for (n, &(object, x, y)) in placements.iter().enumerate() {
        let dir = root.join(format!("{object}_{n:02}"));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("center_of_mass_estimate.csv"), format!(",CAMERA\n0,{x}\n1,{y}\n")).unwrap();
        let (mut cal, mut unc) = (header.clone(), header.clone());
        for t in 0..samples {
            let _ = write!(cal, "{t}");
            let _ = write!(unc, "{t}");
            for k in 0..16 {
                let (row, col) = (k / 4, k % 4);
                let (cx, cy) = (-56.25 + col as f32 * 37.5, -56.25 + row as f32 * 37.5);
                let d2 = (cx - x).powi(2) + (cy - y).powi(2);
                let load = 150.0 * (-d2 / (2.0 * 22.0f32.powi(2))).exp();
                let grams =
                    (100.0 * gains[k] * (1.0 - (-load / 60.0).exp()) + rng.gen_range(-3.0..3.0) + offsets[k]).max(0.0);
                let _ = write!(cal, ",{grams}");
                let _ = write!(unc, ",{}", 40.0 * (grams / 100.0).powf(0.8 + 0.02 * k as f32));
            }
            cal.push('\n');
            unc.push('\n');
        }
        std::fs::write(dir.join("calibrated_sensor_data_all_recordings.csv"), cal).unwrap();
        std::fs::write(dir.join("uncalibrated_sensor_data.csv"), unc).unwrap();
    }
}

fn placements(objects: &[char], n: usize, seed: u64) -> Vec<(char, f32, f32)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|i| (objects[i % objects.len()], rng.gen_range(-60.0..60.0), rng.gen_range(-60.0..60.0))).collect()
}

fn short(seed: u64) -> ReproduceSettings {
    ReproduceSettings { restarts: 1, accuracy_samples: 30, ..ReproduceSettings::tiny(seed) }
}

#[test]
fn the_report_of_a_kit_recording_equals_eval_of_its_saved_models() {
    let dir = temp("kit");
    write_kit(&dir.join("train"), &placements(&['A', 'T', 'Q'], 12, 1), 5, 7);
    write_kit(&dir.join("test"), &placements(&['A', 'T', 'Q'], 6, 2), 5, 7);
    let import = |p: &Path| {
        let options = KitImportOptions { policy: ImportPolicy::Refuse, flip_rows: true };
        import_kit(p, BoardGeometry::PAPER, options).unwrap().0
    };
    let (train, test) = (import(&dir.join("train")), import(&dir.join("test")));
    let source = DataSource::TrainTest {
        train: Box::new(train),
        train_name: "train".into(),
        test: Box::new(test),
        test_name: "test".into(),
    };
    let settings = short(4);
    let run = reproduce_on(&settings, &source, &mut Silent).unwrap();
    let r = &run.results;
    assert_eq!(r.accuracy.len(), 4, "both reading kinds: NCA and CNN on each");
    assert!(r.significance.is_some());
    let d = r.data.dataset.as_ref().expect("a user data set is described");
    assert!(d.row_order.contains("flipped"), "{}", d.row_order);
    assert_eq!(d.per_object.iter().map(|o| o.placements).sum::<usize>(), 18);
    assert!(d.quirks.iter().any(|q| q.contains("Q") && q.contains("mass unknown")), "{:?}", d.quirks);
    assert_eq!(d.coverage.2.iter().sum::<u32>(), 18, "every placement lies on the board's coverage map");
    let out = dir.join("report");
    write_run(&run, &out).unwrap();
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    for needle in ["### Your data set", "## The saved models", "stays on the board twin", "Mann–Whitney"] {
        assert!(md.contains(needle), "report.md lacks {needle}");
    }
    // Every saved model, loaded from its file and scored on the written test data, prints the
    // report's figures.
    let test_data = Dataset::load(&out.join("test_data")).unwrap();
    assert_eq!(r.saved_models.len(), 4);
    for figures in &r.saved_models {
        let model = SavedModel::load(&out.join(&figures.file)).unwrap();
        let kind = match figures.model.data {
            ncasense_eval::experiments::results::DataKind::Calibrated => ncasense_data::ReadingKind::Calibrated,
            ncasense_eval::experiments::results::DataKind::Uncalibrated => ncasense_data::ReadingKind::Uncalibrated,
        };
        let set = ncasense_train::TrainingData::from(test_data.training_arrays(kind, None));
        let options = EvaluateOptions { max_samples: settings.accuracy_samples, seed: settings.seed };
        let ev =
            evaluate_saved(&model, &set, Some(&test_data.sample_objects()), 37.5, &options, None).unwrap().accuracy;
        assert_eq!(ev, figures.evaluation, "{}", figures.model.label());
        assert!(ev.error.mean.is_finite() && ev.per_object.len() == 3);
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn one_reading_kind_and_one_object_are_skipped_with_reasons() {
    let dir = temp("single");
    write_kit(&dir.join("kit"), &placements(&['T'], 8, 3), 4, 9);
    let (mut data, _) =
        import_kit(&dir.join("kit"), BoardGeometry::PAPER, KitImportOptions::new(ImportPolicy::Refuse)).unwrap();
    data.samples.iter_mut().for_each(|s| s.calibrated.iter_mut().for_each(|v| *v = 0.0));
    data.samples[0].flags[2] = 0x10;
    data.info.placements[1].x_mm = 400.0;
    data.samples.iter_mut().filter(|s| s.placement == 1).for_each(|s| s.centre[0] = 400.0);
    let source = DataSource::Split { data: Box::new(data), name: "kit".into(), test_fraction: 0.5 };
    let run = reproduce_on(&short(5), &source, &mut Silent).unwrap();
    let r = &run.results;
    assert_eq!(r.accuracy.len(), 2, "uncalibrated NCA and CNN only");
    assert!(r.significance.is_none());
    let skipped: Vec<&str> = r.skipped.iter().map(|k| k.reason.as_str()).collect();
    assert!(skipped.iter().any(|k| k.contains("uncalibrated readings only")), "{skipped:?}");
    assert!(skipped.iter().any(|k| k.contains("one object")), "{skipped:?}");
    let quirks = &r.data.dataset.as_ref().unwrap().quirks;
    assert!(quirks.iter().any(|q| q.contains("flagged")) && quirks.iter().any(|q| q.contains("off the board")));
    let out = dir.join("report");
    write_run(&run, &out).unwrap();
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("### Skipped") && md.contains("uncalibrated readings only"));
    for f in
        ["models_boxplot.png", "faults_zeroed.png", "noise_multiplicative.png", "convergence.png", "sample_run.gif"]
    {
        assert!(out.join(f).metadata().map(|m| m.len() > 0).unwrap_or(false), "{f} written");
    }
    assert!(!out.join("faults_kinds_nca_calibrated.png").exists(), "no figure of a model that was not trained");
    std::fs::remove_dir_all(&dir).ok();
}

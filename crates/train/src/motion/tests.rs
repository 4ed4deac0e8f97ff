//! The motion trainer: the pool's bookkeeping, learning on a tiny twin motion set,
//! determinism, metadata and refused settings.

use std::collections::BTreeMap;

use super::*;
use ncasense_data::motion::{MotionKind, MotionSettings};
use ncasense_data::{generate, generate_motion, Dataset, GenerateOptions, ReadingKind};

/// A few of the paper's objects on the twin.
fn twin(seed: u64) -> GenerateOptions {
    let mut opts = GenerateOptions::quick(seed);
    opts.objects.truncate(3);
    opts
}

/// Moving objects: `sequences` lines per object of `frames` frames at 50 mm/s.
fn moving(seed: u64, sequences: usize, frames: usize) -> Dataset {
    let motion =
        MotionSettings { kind: Some(MotionKind::Line), frames, sequences, speed_mm_s: 50.0, ..Default::default() };
    generate_motion(&twin(seed), &motion).unwrap().dataset
}

fn still(seed: u64) -> TrainingData {
    TrainingData::from(generate(&twin(seed)).unwrap().dataset.training_arrays(ReadingKind::Calibrated, None))
}

fn small(seed: u64, steps: usize) -> MotionConfig {
    MotionConfig { pool_size: 30, batch_size: 4, steps, window: 3, steps_per_frame: 2, seed, ..Default::default() }
}

/// Runs of the given lengths (readings and centres the frame index, so frames are traceable).
fn runs(lengths: &[usize]) -> MotionData {
    let runs = lengths
        .iter()
        .enumerate()
        .map(|(s, &n)| FrameRun {
            sequence: s as u32,
            first_frame: 0,
            readings: (0..n * 4).map(|i| (i / 4) as f32).collect(),
            centres: (0..n).map(|f| [f as f32, s as f32]).collect(),
        })
        .collect();
    MotionData { rows: 2, cols: 2, runs }
}

#[test]
fn entries_advance_by_a_window_and_finished_runs_restart() {
    let data = runs(&[10, 3]);
    let draw = EntryDraw::new(&data, 4, 0.0).unwrap();
    assert_eq!(draw.eligible, vec![0], "a run shorter than a window is never drawn");
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for _ in 0..100 {
        match draw.fresh(&data, &mut rng) {
            Entry::Moving { run: 0, next_frame } => assert!(next_frame <= 6, "{next_frame}: leaves room for a window"),
            e => panic!("{e:?}"),
        }
    }
    let at = |next_frame| Entry::Moving { run: 0, next_frame };
    assert_eq!(draw.advanced(&data, at(0)), Some(at(4)));
    assert_eq!(draw.advanced(&data, at(2)), Some(at(6)), "frames 6..10 are the last whole window");
    assert_eq!(draw.advanced(&data, at(4)), None, "frames 8..12 run past the end: restart");
    assert_eq!(draw.advanced(&data, Entry::Still), Some(Entry::Still));
    assert!(EntryDraw::new(&data, 11, 0.0).is_none());
    let half = EntryDraw::new(&data, 4, 0.5).unwrap();
    let stills = (0..1000).filter(|_| half.fresh(&data, &mut rng) == Entry::Still).count();
    assert!((400..600).contains(&stills), "{stills} of 1000 still at share 0.5");
}

#[test]
fn a_sequence_with_missing_frames_is_cut_into_runs() {
    let mut data = moving(2, 1, 12);
    let first = data.sequences()[0].samples.clone();
    let (centre3, reading6) = (data.samples[first[3]].centre, data.samples[first[6]].calibrated.clone());
    data.samples.remove(first[5]);
    let m = MotionData::from_dataset(&data, ReadingKind::Calibrated, None).unwrap();
    let lengths: Vec<(u32, u32, usize)> = m.runs.iter().map(|r| (r.sequence, r.first_frame, r.frames())).collect();
    assert_eq!(&lengths[..2], &[(0, 0, 5), (0, 6, 6)], "{lengths:?}");
    assert_eq!(m.runs.len(), 4, "three objects, one sequence each, the first cut in two");
    assert_eq!(m.runs[0].centres[3], centre3);
    assert_eq!(m.reading(1, 0), &reading6[..]);
    // Readings below a threshold read 0.
    let cut = MotionData::from_dataset(&data, ReadingKind::Calibrated, Some(f32::INFINITY)).unwrap();
    assert!(cut.runs.iter().all(|r| r.readings.iter().all(|&v| v == 0.0)));
    let no_motion = generate(&twin(2)).unwrap().dataset;
    assert!(matches!(
        MotionData::from_dataset(&no_motion, ReadingKind::Calibrated, None),
        Err(MotionError::NoSequences)
    ));
}

#[test]
fn the_pool_advances_the_drawn_entries_and_restarts_finished_ones() {
    let data = MotionData::from_dataset(&moving(3, 2, 10), ReadingKind::Calibrated, None).unwrap();
    let still = still(3);
    let config = MotionConfig { reset_fraction: 0.0, still_share: 0.3, ..small(5, 40) };
    let mut t = MotionTrainer::new(NcaConfig::paper_absolute(), config, &data, Some(&still)).unwrap();
    let (mut advanced, mut restarted) = (0, 0);
    for _ in 0..40 {
        let before = t.entries().to_vec();
        t.step().unwrap();
        let changed: Vec<usize> = (0..before.len()).filter(|&i| before[i] != t.entries()[i]).collect();
        assert!(changed.len() <= config.batch_size);
        for i in changed {
            match (before[i], t.entries()[i]) {
                (Entry::Moving { run, next_frame }, Entry::Moving { run: r, next_frame: n })
                    if r == run && n == next_frame + config.window =>
                {
                    advanced += 1
                }
                (Entry::Moving { run, next_frame }, _) => {
                    assert!(next_frame + 2 * config.window > data.runs[run].frames(), "restarted before its end");
                    restarted += 1;
                }
                (Entry::Still, e) => panic!("a still entry changed to {e:?} without a reset"),
            }
        }
    }
    assert!(advanced > 10 && restarted > 5, "{advanced} advanced, {restarted} restarted");
    assert!(t.entries().contains(&Entry::Still));
}

#[test]
fn training_on_a_tiny_motion_set_lowers_the_loss_and_is_reproducible() {
    let data = MotionData::from_dataset(&moving(4, 2, 20), ReadingKind::Calibrated, None).unwrap();
    let still = still(4);
    let run = |seed| {
        let mut t = MotionTrainer::new(NcaConfig::paper_absolute(), small(seed, 600), &data, Some(&still)).unwrap();
        t.run(|_| {}).unwrap();
        (t.model().clone(), t.curve().clone())
    };
    let (a, curve) = run(7);
    // A fresh model guesses about the board centre (the first steps' loss); the carried
    // states blow up at first, then the loss falls well below that guess.
    let first = curve.points[..25].iter().map(|p| p.loss).sum::<f32>() / 25.0;
    let last = curve.tail_mean(25);
    assert!(last < 0.6 * first, "loss {first} -> {last}");
    assert_eq!(curve.points[0].nca_steps, 6, "3 frames x 2 steps");
    let (b, _) = run(7);
    assert_eq!((&a.w1, &a.b1, &a.w2, &a.b2), (&b.w1, &b.b1, &b.w2, &b.b2), "same seed, same weights");
    let (c, _) = run(8);
    assert_ne!(a.w1, c.w1);
}

#[test]
fn the_motion_metadata_round_trips_through_a_model_file() {
    let data = runs(&[6]);
    let t =
        MotionTrainer::new(NcaConfig::paper_absolute(), MotionConfig { still_share: 0.0, ..small(1, 1) }, &data, None)
            .unwrap();
    let meta = t.metadata(Some("static.safetensors".into()));
    assert_eq!((meta.trained_for.as_str(), meta.steps_per_frame, meta.window, meta.frames), ("motion", 2, 3, 6));
    let bytes = ncasense_model::io::to_bytes(t.model(), &meta.to_metadata()).unwrap();
    let origin = std::path::Path::new("<memory>");
    let loaded = ncasense_model::io::from_bytes(&bytes, origin, &Default::default()).unwrap();
    assert_eq!(&loaded.model, t.model(), "a normal model file");
    assert_eq!(MotionMetadata::from_metadata(&loaded.info.metadata).unwrap(), Some(meta));
    assert_eq!(MotionMetadata::from_metadata(&BTreeMap::new()).unwrap(), None);
    let bad: BTreeMap<String, String> = [(MOTION_METADATA_KEY.to_string(), "{\"window\": 2}".to_string())].into();
    assert!(matches!(MotionMetadata::from_metadata(&bad), Err(MotionError::BadMetadata(_))));
}

#[test]
fn bad_settings_are_refused_naming_the_setting_and_range() {
    let data = runs(&[6, 4]);
    let refuse = |config: MotionConfig| {
        MotionTrainer::new(NcaConfig::paper_absolute(), config, &data, None).map(|_| ()).unwrap_err().to_string()
    };
    let base = MotionConfig { still_share: 0.0, ..small(1, 1) };
    let e = refuse(MotionConfig { steps_per_frame: 0, ..base });
    assert!(e.contains("steps_per_frame = 0") && e.contains("1..=1000"), "{e}");
    let e = refuse(MotionConfig { window: 1001, ..base });
    assert!(e.contains("window = 1001") && e.contains("1..=1000"), "{e}");
    let e = refuse(MotionConfig { window: 7, ..base });
    assert!(e.contains("--window 7") && e.contains("longest has 6") && e.contains("1..=6"), "{e}");
    let e = refuse(MotionConfig { still_share: 0.5, ..base });
    assert!(e.contains("still_share = 0.5") && e.contains("without static samples"), "{e}");
    let e = refuse(MotionConfig { still_share: 1.5, ..base });
    assert!(e.contains("still_share = 1.5") && e.contains("0..=1"), "{e}");
    let e = refuse(MotionConfig { batch_size: 40, ..base });
    assert!(e.contains("batch_size = 40") && e.contains("1..=pool_size"), "{e}");

    assert_eq!(args::steps_per_frame_flag("5"), Ok(5));
    for (parse, text) in [(args::steps_per_frame_flag as fn(&str) -> _, "0"), (args::window_flag, "1001")] {
        let e = parse(text).unwrap_err();
        assert!(e.contains("accepted range is 1..=1000"), "{e}");
    }
    assert!(args::window_flag("two").unwrap_err().contains("not a whole number"));
    assert!(args::still_share_flag("-0.1").unwrap_err().contains("0..=1"));
}

#[cfg(feature = "clap")]
#[test]
fn the_flags_refuse_bad_values_with_the_flag_and_range() {
    use clap::Parser;
    #[derive(Parser, Debug)]
    struct Cli {
        #[command(flatten)]
        motion: MotionArgs,
    }
    let parse = |args: &[&str]| Cli::try_parse_from(std::iter::once("train").chain(args.iter().copied()));
    let ok = parse(&["--motion", "moving", "--steps-per-frame", "5", "--window", "4"]).unwrap().motion;
    assert_eq!((ok.steps_per_frame, ok.window, ok.still_share), (5, 4, 0.5));
    assert_eq!(parse(&[]).unwrap().motion, MotionArgs::default());
    let e = parse(&["--motion", "moving", "--steps-per-frame", "0"]).unwrap_err().to_string();
    assert!(e.contains("--steps-per-frame") && e.contains("accepted range is 1..=1000"), "{e}");
    let e = parse(&["--motion", "moving", "--still-share", "2"]).unwrap_err().to_string();
    assert!(e.contains("--still-share") && e.contains("0..=1"), "{e}");
    let e = parse(&["--window", "4"]).unwrap_err().to_string();
    assert!(e.contains("--motion"), "--window without --motion: {e}");
}

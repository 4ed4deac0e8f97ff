//! Tests of tracking: the run, the lag search and the table.

use super::*;
use ncasense_model::NcaConfig;

/// A circle at 100 mm/s sampled at 20 Hz, and estimates that are the truth `delay` frames
/// late plus a fixed offset.
fn delayed(delay: usize, frames: usize) -> SequenceTrack {
    let truth: Vec<[f32; 2]> = (0..frames)
        .map(|k| {
            let phi = k as f32 * 0.05 * 100.0 / 40.0;
            [40.0 * phi.cos(), 40.0 * phi.sin()]
        })
        .collect();
    let estimates = (0..frames).map(|k| Some(truth[k.saturating_sub(delay)]).map(|p| [p[0] + 0.5, p[1]])).collect();
    SequenceTrack { frame_rate_hz: 20.0, frames: (0..frames as u32).collect(), truth, readings: Vec::new(), estimates }
}

#[test]
fn the_lag_estimator_finds_a_known_delay() {
    for delay in [0, 1, 3, 7] {
        let tracks = [delayed(delay, 120), delayed(delay, 80)];
        let lag = estimate_lag(&tracks, 10, 1000.0, 5.0).unwrap();
        assert!((lag.lag_ms - 50.0 * delay as f64).abs() < 5.1, "{delay} frames: {lag:?}");
        assert!(lag.error_at_lag_mm < 0.6, "{lag:?}");
        let at_zero = mean_error_at_delay(&tracks, 10, 0.0).unwrap();
        assert!(delay == 0 || at_zero > 3.0 * lag.error_at_lag_mm, "{at_zero}");
    }
    // Half a frame (25 ms): found between the frames through the interpolated truth.
    let mut t = delayed(0, 100);
    let truth = t.truth.clone();
    t.estimates = (0..100)
        .map(|k: usize| {
            let (a, b) = (truth[k.saturating_sub(1)], truth[k]);
            Some([(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0])
        })
        .collect();
    let lag = estimate_lag(&[t], 5, 500.0, 5.0).unwrap();
    assert!((lag.lag_ms - 25.0).abs() <= 5.0, "{lag:?}");
}

/// A static model's error that depends on the position hides the lag against the truth;
/// against a reference with the same error the delay comes out.
#[test]
fn the_agents_lag_cancels_a_position_dependent_error() {
    let biased = |p: [f32; 2]| [p[0] + 0.3 * p[1], p[1] - 0.2 * p[0]];
    let truth = delayed(0, 120);
    let mut reference = truth.clone();
    reference.estimates = truth.truth.iter().map(|&p| Some(biased(p))).collect();
    let mut late = truth.clone();
    late.estimates = (0..120).map(|k: usize| Some(biased(truth.truth[k.saturating_sub(4)]))).collect();
    let search = LagSearch { warmup_frames: 10, ..LagSearch::default() };
    let lag = agents_lag(&[late.clone()], &[reference.clone()], search).unwrap();
    assert!((lag.lag_ms - 200.0).abs() < 5.1 && lag.error_at_lag_mm < 0.01, "{lag:?}");
    assert_eq!(agents_lag(&[late.clone()], &[], search), None, "tracks must pair up");
    let mut still = late.clone();
    still.truth = vec![[1.0, 2.0]; 120];
    assert_eq!(agents_lag(&[still], &[reference.clone()], search), None, "no motion, no lag");
    reference.frames[3] = 99;
    assert_eq!(agents_lag(&[late], &[reference], search), None);
}

#[test]
fn no_lag_for_an_object_lying_still() {
    let mut t = delayed(0, 50);
    t.truth = vec![[3.0, 4.0]; 50];
    t.estimates = vec![Some([3.0, 5.0]); 50];
    assert_eq!(estimate_lag(&[t.clone()], 0, 1000.0, 5.0), None);
    assert_eq!(mean_error_at_delay(&[t], 0, 0.0), Some(1.0));
}

#[test]
fn truth_is_interpolated_but_not_across_gaps() {
    let mut t = delayed(0, 4);
    t.frames = vec![0, 1, 3, 4];
    assert_eq!(truth_at(&t, 0.0), Some(t.truth[0]));
    let half = truth_at(&t, 0.5).unwrap();
    assert!((half[0] - (t.truth[0][0] + t.truth[1][0]) / 2.0).abs() < 1e-5);
    assert_eq!(truth_at(&t, 2.0), None, "frame 2 is a gap");
    assert_eq!(truth_at(&t, -0.5), None);
    assert_eq!(truth_at(&t, 4.5), None);
}

#[test]
fn carried_and_reset_runs_differ_and_fill_every_frame() {
    let model = NcaModel::new(NcaConfig::paper_absolute(), &mut ChaCha8Rng::seed_from_u64(3));
    let track = |k: usize| SequenceTrack {
        frame_rate_hz: 20.0,
        frames: (0..k as u32).collect(),
        truth: vec![[0.0, 0.0]; k],
        readings: (0..k).map(|i| (0..16).map(|c| if c == i % 16 { 50.0 } else { 0.0 }).collect()).collect(),
        estimates: Vec::new(),
    };
    let mut a = vec![track(6), track(4)];
    let mut b = a.clone();
    run_tracks(&model, 4, 4, &mut a, Running::Carried, 2, 9).unwrap();
    run_tracks(&model, 4, 4, &mut b, Running::Reset, 2, 9).unwrap();
    assert_eq!((a[0].estimates.len(), a[1].estimates.len()), (6, 4));
    assert!(a[0].estimates.iter().all(Option::is_some));
    // Frame 0 starts from the same state; later frames differ by what was carried.
    assert_eq!(a[0].estimates[0], b[0].estimates[0]);
    assert_ne!(a[0].estimates[5], b[0].estimates[5]);
    let e = run_tracks(&model, 4, 4, &mut a, Running::Carried, 0, 9).unwrap_err();
    assert!(e.to_string().contains("steps per frame 0: accepted range is 1..=1000"), "{e}");
    let e = run_tracks(&model, 3, 4, &mut a, Running::Carried, 1, 9).unwrap_err();
    assert!(e.to_string().contains("16 readings but the board is 3x4"), "{e}");
}

#[test]
fn a_data_sets_sequences_are_tracked_at_their_speed() {
    use ncasense_board::objects::catalogue_object;
    let twin = GenerateOptions { objects: vec![catalogue_object("A").unwrap()], ..GenerateOptions::quick(2) };
    let motion = MotionSettings {
        kind: Some(MotionKind::Line),
        frames: 30,
        sequences: 2,
        speed_mm_s: 40.0,
        ..Default::default()
    };
    let data = generate_motion(&twin, &motion).unwrap().dataset;
    let tracks = sequence_tracks(&data, ReadingKind::Calibrated, None);
    assert_eq!((tracks.len(), tracks[0].readings.len(), tracks[0].readings[0].len()), (2, 30, 16));
    assert!((mean_speed(&tracks) - 40.0).abs() < 2.0, "{}", mean_speed(&tracks));
    let model = NcaModel::new(NcaConfig::paper_absolute(), &mut ChaCha8Rng::seed_from_u64(3));
    let points = track_dataset(&model, &data, ReadingKind::Calibrated, None, 1).unwrap().unwrap();
    assert_eq!(points.len(), 8);
    assert!(points.iter().all(|p| p.frames == 20 && p.mean_error_mm.is_finite() && p.lag.is_some()));
    let still = GenerateOptions { placements_per_object: Some(1), ..GenerateOptions::quick(1) };
    let still = ncasense_data::generate(&still).unwrap().dataset;
    assert_eq!(track_dataset(&model, &still, ReadingKind::Calibrated, None, 1).unwrap(), None);
}

#[test]
fn the_table_has_one_cell_per_point() {
    let p = |speed, running, n, lag: Option<f64>| TrackingPoint {
        speed_mm_s: speed,
        running,
        steps_per_frame: n,
        mean_error_mm: 2.0,
        lag: lag.map(|l| Lag { lag_ms: l, error_at_lag_mm: 1.0 }),
        frames: 10,
        agents_lag: lag.map(|l| Lag { lag_ms: l / 2.0, error_at_lag_mm: 1.0 }),
    };
    let t = markdown_table(&[
        p(0.0, Running::Carried, 1, None),
        p(0.0, Running::Carried, 2, None),
        p(50.0, Running::Reset, 1, Some(120.0)),
    ]);
    let lines: Vec<&str> = t.lines().collect();
    assert_eq!(lines[0], "| speed (mm/s) | state | 1 step / frame | 2 steps / frame |");
    assert_eq!(lines[2], "| 0 | carried | 2.0 mm / - | 2.0 mm / - |");
    assert_eq!(lines[3], "| 50 | reset | 2.0 mm / 120 ms (60 ms) | |");
}

#[test]
fn the_motion_trained_run_runs_the_motion_model_carried() {
    use ncasense_board::objects::catalogue_object;
    let twin = GenerateOptions { objects: vec![catalogue_object("A").unwrap()], ..GenerateOptions::quick(2) };
    let model = NcaModel::new(NcaConfig::paper_absolute(), &mut ChaCha8Rng::seed_from_u64(3));
    let other = NcaModel::new(NcaConfig::paper_absolute(), &mut ChaCha8Rng::seed_from_u64(4));
    let mut settings = TrackingSettings {
        speeds_mm_s: vec![50.0],
        steps_per_frame: vec![2],
        runnings: vec![Running::Carried, Running::MotionTrained],
        reference_steps: None,
        ..TrackingSettings::default()
    };
    settings.motion.frames = 30;
    let e = tracking_table(&model, &twin, &settings).unwrap_err();
    assert!(e.to_string().contains("needs a motion model"), "{e}");
    settings.motion_model = Some(model.clone());
    let same = tracking_table(&model, &twin, &settings).unwrap();
    assert_eq!(same[1].running, Running::MotionTrained);
    assert_eq!(same[0].mean_error_mm, same[1].mean_error_mm, "the same model carried: the same run");
    settings.motion_model = Some(other);
    let differs = tracking_table(&model, &twin, &settings).unwrap();
    assert_eq!(differs[0], same[0]);
    assert_ne!(differs[1].mean_error_mm, same[1].mean_error_mm, "the motion model runs the third way");
    assert!(markdown_table(&differs).contains("| 50 | motion-trained |"));
}

#[test]
fn the_motion_trained_agents_lag_is_against_the_motion_models_own_reset_run() {
    use ncasense_board::objects::catalogue_object;
    let twin = GenerateOptions { objects: vec![catalogue_object("A").unwrap()], ..GenerateOptions::quick(2) };
    let model = NcaModel::new(NcaConfig::paper_absolute(), &mut ChaCha8Rng::seed_from_u64(3));
    let other = NcaModel::new(NcaConfig::paper_absolute(), &mut ChaCha8Rng::seed_from_u64(4));
    let mut settings = TrackingSettings {
        speeds_mm_s: vec![100.0],
        steps_per_frame: vec![2],
        runnings: vec![Running::Carried, Running::MotionTrained],
        motion_model: Some(other.clone()),
        ..TrackingSettings::default()
    };
    settings.motion.frames = 40;
    let both = tracking_table(&model, &twin, &settings).unwrap();
    // The other model as the static one, carried: the same run, against its own reference.
    settings.runnings = vec![Running::Carried];
    let alone = tracking_table(&other, &twin, &settings).unwrap();
    assert_eq!(both[1].mean_error_mm, alone[0].mean_error_mm, "the same run");
    assert!(alone[0].agents_lag.is_some(), "a moving object has an agents' lag");
    assert_eq!(both[1].agents_lag, alone[0].agents_lag, "measured against the motion model's reset run");
    let static_only = tracking_table(&model, &twin, &settings).unwrap();
    assert_eq!(both[0], static_only[0], "the static model's runs keep their own reference");
}

//! The stages of [`super::reproduce`] for moving and several objects (issue 18): the
//! calibrated NCA run frame by frame through the twin's moving-object sequences, carried and
//! reset, and a model trained for motion (the calibrated NCA fine-tuned by truncated
//! backpropagation through time on the twin's random walks, [`ncasense_train::motion`]) carried
//! ([`crate::experiments::moving_objects`]; more runs join through `extra`), and the
//! scalability NCA on 20x20 boards with 2 to 5 objects
//! ([`crate::experiments::several::several_section`]).
//!
//! Sizes follow the run: a full run uses 100-frame sequences (2 per object) and 50 scenes per
//! point, and trains for motion 2000 steps on walks of 100 frames (2 per object at 25, 50, 100
//! and 150 mm/s); `--quick` 60 frames (1 per object), 20 scenes and 150 motion steps on walks of
//! 60 frames (1 per object and speed); a smoke run (fewer than 100 NCA training steps, the
//! tests' tiny settings) 30 frames at two speeds, 2 scenes and 10 motion steps on walks of 30
//! frames at 50 mm/s.

use super::pipeline::{twin_options, PreparedData};
use super::stages::{mean_of, stage_seed, Stage};
use super::ReproduceError;
use crate::experiments::moving_objects::{moving_objects, MotionTraining, MovingObjects, MovingSettings, RunSpec};
use crate::experiments::results::{DataKind, ReproduceSettings};
use crate::experiments::several::{several_section, SeveralObjects};
use crate::experiments::tracking::Running;
use ncasense_data::motion::{MotionKind, MotionSettings};
use ncasense_data::{generate_motion, ReadingKind};
use ncasense_model::NcaModel;
use ncasense_train::motion::{MotionConfig, MotionData, MotionTrainer};
use ncasense_train::{TrainProtocol, TrainingData};

/// The name of the motion-trained row.
pub(super) const MOTION_RUN: &str = "NCA trained for motion, carried";

/// NCA steps per frame of every row (and of the motion training).
const STEPS_PER_FRAME: usize = 2;

/// Whether `settings` are a smoke run (see the module docs).
fn smoke(settings: &ReproduceSettings) -> bool {
    settings.nca_train_steps < 100
}

/// The "Moving objects" stage: on the twin only (`None` on a user's data set, whose board the
/// twin does not model). `ncas` are the run's NCAs in the order of `data.kinds`; the paper's
/// NCA carried and reset and the NCA trained for motion ([`MOTION_RUN`]) come first, `extra`
/// runs follow.
pub(super) fn measure_moving(
    settings: &ReproduceSettings,
    data: &PreparedData,
    ncas: &[NcaModel],
    extra: &[RunSpec<'_>],
    stage: &mut Stage<'_>,
) -> Result<Option<MovingObjects>, ReproduceError> {
    let calibrated = data.kinds.iter().position(|k| k.0 == DataKind::Calibrated);
    let (Some((model, still)), None) =
        (calibrated.and_then(|i| Some((ncas.get(i)?, data.train_sets.get(i)?))), &data.test_dataset)
    else {
        return Ok(None);
    };
    let (motion_model, training) = train_for_motion(settings, model, still, stage)?;
    let moving = MovingSettings::for_run(settings.quick, smoke(settings), stage_seed(settings.seed, 91));
    stage.start("moving objects", 1);
    let spf = STEPS_PER_FRAME;
    let mut runs = vec![
        RunSpec { name: "paper's NCA, carried", model, running: Running::Carried, steps_per_frame: spf },
        RunSpec { name: "paper's NCA, reset", model, running: Running::Reset, steps_per_frame: spf },
        RunSpec { name: MOTION_RUN, model: &motion_model, running: Running::MotionTrained, steps_per_frame: spf },
    ];
    runs.extend_from_slice(extra);
    let mut m = moving_objects(&runs, &twin_options(settings), &moving)
        .map_err(|e| ReproduceError::Setting(format!("moving objects: {e}")))?;
    m.motion_training = Some(training);
    stage.progress.advance(1, "");
    let at50 = |r: usize| m.runs[r].points.iter().find(|p| p.speed_mm_s == 50.0).map_or(f64::NAN, |p| p.mean_error_mm);
    stage.done(&format!("at 50 mm/s: carried {:.2} mm, trained for motion {:.2} mm", at50(0), at50(2)));
    Ok(Some(m))
}

/// Fine-tune `model` for motion (see the module docs): windows of 8 frames (4 in a smoke run)
/// with [`STEPS_PER_FRAME`] steps per frame, the paper's protocol's settings otherwise with a
/// moving average of the weights (decay 0.999, the improved protocol's), half the fresh pool
/// entries objects lying still (samples of `still`, the calibrated training split). The twin's walks share the board of the scored straight lines but not their paths.
fn train_for_motion(
    settings: &ReproduceSettings,
    model: &NcaModel,
    still: &TrainingData,
    stage: &mut Stage<'_>,
) -> Result<(NcaModel, MotionTraining), ReproduceError> {
    let (steps, frames, sequences, window, speeds) = match (smoke(settings), settings.quick) {
        (true, _) => (10, 30, 1, 4, vec![50.0]),
        (false, true) => (150, 60, 1, 8, vec![25.0, 50.0, 100.0, 150.0]),
        (false, false) => (2000, 100, 2, 8, vec![25.0, 50.0, 100.0, 150.0]),
    };
    let twin = twin_options(settings);
    let mut data: Option<MotionData> = None;
    for &speed in &speeds {
        let walk =
            MotionSettings { kind: Some(MotionKind::Walk), speed_mm_s: speed, frames, sequences, ..Default::default() };
        let d = MotionData::from_dataset(&generate_motion(&twin, &walk)?.dataset, ReadingKind::Calibrated, None)?;
        match &mut data {
            Some(all) => all.runs.extend(d.runs),
            None => data = Some(d),
        }
    }
    let data = data.ok_or(ReproduceError::Setting("no motion training speeds".into()))?;
    let seed = stage_seed(settings.seed, 93);
    // The paper's settings with a weight average: without it the last weights of a short
    // fine-tuning are noisier (measured in the README, "Model trained for motion").
    let ema_decay = Some(ncasense_train::protocol::IMPROVED_EMA_DECAY);
    let train = ncasense_train::TrainConfig { steps, ema_decay, ..TrainProtocol::Paper.plan(seed).config };
    let still_share = 0.5;
    let config = MotionConfig::with_training(&train, STEPS_PER_FRAME, window, still_share);
    stage.start("train the NCA for motion", steps as u64);
    let t0 = std::time::Instant::now();
    let mut trainer = MotionTrainer::with_model(model.clone(), config, &data, Some(still))?;
    let mut losses = Vec::with_capacity(steps);
    let progress = &mut *stage.progress;
    trainer.run(|r| {
        losses.push(r.loss);
        progress.advance(1, "");
    })?;
    let final_loss = mean_of(&losses[losses.len().saturating_sub(100)..]);
    let seconds = t0.elapsed().as_secs_f64();
    stage.done(&format!("{steps} steps on {} walks: final loss {final_loss:.3} in {seconds:.1} s", data.runs.len()));
    let training = MotionTraining {
        name: MOTION_RUN.into(),
        fine_tuned_from: "the calibrated NCA".into(),
        steps,
        ema_decay,
        steps_per_frame: STEPS_PER_FRAME,
        window,
        still_share,
        path: "walk".into(),
        frames,
        sequences,
        speeds_mm_s: speeds,
        final_loss,
        seconds,
    };
    Ok((trainer.averaged_model(), training))
}

/// The "Several objects" stage with the scalability NCA.
pub(super) fn measure_several(
    settings: &ReproduceSettings,
    scale_model: &NcaModel,
    stage: &mut Stage<'_>,
) -> Result<SeveralObjects, ReproduceError> {
    let scenes = match (smoke(settings), settings.quick) {
        (true, _) => 2,
        (false, true) => 20,
        (false, false) => 50,
    };
    stage.start("several objects", 1);
    let s = several_section(scale_model, scenes, stage_seed(settings.seed, 92))
        .map_err(|e| ReproduceError::Setting(format!("several objects: {e}")))?;
    stage.progress.advance(1, "");
    stage.done(&format!("{} points of {scenes} scenes", s.points.len()));
    Ok(s)
}

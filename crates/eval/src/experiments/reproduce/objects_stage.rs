//! The stages of [`super::reproduce`] for moving and several objects (issue 18): the
//! calibrated NCA run frame by frame through the twin's moving-object sequences, carried and
//! reset ([`crate::experiments::moving_objects`]; more runs, e.g. a model trained for motion,
//! join through `extra`), and the scalability NCA on 20x20 boards with 2 to 5 objects
//! ([`crate::experiments::several::several_section`]).
//!
//! Sizes follow the run: a full run uses 100-frame sequences (2 per object) and 50 scenes per
//! point, `--quick` 60 frames (1 per object) and 20 scenes, and a smoke run (fewer than 100 NCA
//! training steps, the tests' tiny settings) 30 frames at two speeds and 2 scenes.

use super::pipeline::{twin_options, PreparedData};
use super::stages::{stage_seed, Stage};
use super::ReproduceError;
use crate::experiments::moving_objects::{moving_objects, MovingObjects, MovingSettings, RunSpec};
use crate::experiments::results::{DataKind, ReproduceSettings};
use crate::experiments::several::{several_section, SeveralObjects};
use crate::experiments::tracking::Running;
use ncasense_model::NcaModel;

/// Whether `settings` are a smoke run (see the module docs).
fn smoke(settings: &ReproduceSettings) -> bool {
    settings.nca_train_steps < 100
}

/// The "Moving objects" stage: on the twin only (`None` on a user's data set, whose board the
/// twin does not model). `ncas` are the run's NCAs in the order of `data.kinds`; `extra` runs
/// follow the paper's NCA's two.
pub(super) fn measure_moving(
    settings: &ReproduceSettings,
    data: &PreparedData,
    ncas: &[NcaModel],
    extra: &[RunSpec<'_>],
    stage: &mut Stage<'_>,
) -> Result<Option<MovingObjects>, ReproduceError> {
    let calibrated = data.kinds.iter().position(|k| k.0 == DataKind::Calibrated);
    let (Some(model), None) = (calibrated.and_then(|i| ncas.get(i)), &data.test_dataset) else {
        return Ok(None);
    };
    let moving = MovingSettings::for_run(settings.quick, smoke(settings), stage_seed(settings.seed, 91));
    stage.start("moving objects", 1);
    let mut runs = vec![
        RunSpec { name: "paper's NCA, carried", model, running: Running::Carried, steps_per_frame: 2 },
        RunSpec { name: "paper's NCA, reset", model, running: Running::Reset, steps_per_frame: 2 },
    ];
    runs.extend_from_slice(extra);
    let m = moving_objects(&runs, &twin_options(settings), &moving)
        .map_err(|e| ReproduceError::Setting(format!("moving objects: {e}")))?;
    stage.progress.advance(1, "");
    let at50 = m.runs[0].points.iter().find(|p| p.speed_mm_s == 50.0).map_or(f64::NAN, |p| p.mean_error_mm);
    stage.done(&format!("carried at 50 mm/s: {at50:.2} mm"));
    Ok(Some(m))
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

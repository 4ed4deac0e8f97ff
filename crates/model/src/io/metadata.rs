//! The `__metadata__` block of a weight file: the keys this crate writes, the reference kit's
//! keys it also reads, and the accepted range of every value.
//!
//! Keys written (all values are strings, as safetensors requires):
//!
//! | key | value |
//! |---|---|
//! | `format` | `ncasense-nca` |
//! | `format_version` | `1` |
//! | `estimate_channels`, `constant_channels`, `sensor_channels`, `hidden_channels` | the state layout |
//! | `variant` | `absolute` or `relative` |
//! | `neighbourhood` | `chebyshev` or `manhattan` |
//! | `hidden_units` | width of the MLP's hidden layer |
//! | `fire_rate` | probability in `(0, 1]` |
//! | `steps_min`, `steps_max` | step range `[min, max)` |
//! | `pitch` | board pitch in the estimate's units |
//! | `estimate_order` | `x-y` or `row-col` ([`EstimateOrder`](crate::EstimateOrder)) |
//! | `ncasense_uncertainty` | only when calibrated: JSON of [`CalibratedUncertainty`](crate::CalibratedUncertainty) |
//!
//! The reference kit's files carry `estimation_dim`, `constant_dim`, `sensor_dim`, `hidden_dim`
//! (and the derived `state_dim`, `out_dimension`); they are read as the layout when this crate's
//! own layout keys are absent. Other keys (e.g. the kit's `source`) are kept but not interpreted.
//! A file without `estimate_order` orders its estimate `(x, y)` (SPEC §3), except a relative
//! model whose layout came from the kit's keys: the kit's relative models output `(Δrow, Δcol)`,
//! so such a file reads as `row-col` (see [`super::load`]).

use std::collections::BTreeMap;
use std::path::Path;

use ncasense_agent::{Neighbourhood, StateLayout, Variant};

use super::ModelFileError;
use crate::{CalibratedUncertainty, EstimateOrder, NcaConfig, StepRange};

/// The newest metadata format version this build reads and the one it writes.
pub const FORMAT_VERSION: u32 = 1;
/// The value of the `format` key in an NCA weight file.
pub const FORMAT_NAME: &str = "ncasense-nca";
/// The most steps per run a file may ask for.
pub const MAX_STEPS: usize = 100_000;

pub(super) const FORMAT: &str = "format";
pub(super) const VERSION: &str = "format_version";
const ESTIMATE: &str = "estimate_channels";
const CONSTANTS: &str = "constant_channels";
const SENSOR: &str = "sensor_channels";
const HIDDEN: &str = "hidden_channels";
const VARIANT: &str = "variant";
const NEIGHBOURHOOD: &str = "neighbourhood";
const HIDDEN_UNITS: &str = "hidden_units";
const FIRE_RATE: &str = "fire_rate";
const STEPS_MIN: &str = "steps_min";
const STEPS_MAX: &str = "steps_max";
const PITCH: &str = "pitch";
pub(super) const ESTIMATE_ORDER: &str = "estimate_order";
/// The key of a calibrated model's [`CalibratedUncertainty`](crate::CalibratedUncertainty).
pub const UNCERTAINTY: &str = "ncasense_uncertainty";

/// Every key this format writes (extra metadata may not reuse them).
pub(super) const RESERVED: [&str; 15] = [
    FORMAT,
    VERSION,
    ESTIMATE,
    CONSTANTS,
    SENSOR,
    HIDDEN,
    VARIANT,
    NEIGHBOURHOOD,
    HIDDEN_UNITS,
    FIRE_RATE,
    STEPS_MIN,
    STEPS_MAX,
    PITCH,
    ESTIMATE_ORDER,
    UNCERTAINTY,
];

const KIT_ESTIMATE: &str = "estimation_dim";
const KIT_CONSTANTS: &str = "constant_dim";
const KIT_SENSOR: &str = "sensor_dim";
const KIT_HIDDEN: &str = "hidden_dim";
const KIT_STATE: &str = "state_dim";
const KIT_OUT: &str = "out_dimension";

/// Where the state layout of a loaded model came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LayoutSource {
    /// The caller's override.
    Override,
    /// This crate's metadata keys.
    Metadata,
    /// The reference kit's metadata keys (`estimation_dim`, ...).
    KitMetadata,
    /// Inferred from the tensor shapes with the paper's defaults.
    Shapes,
}

/// The settings a file's metadata states (`None`: not stated).
#[derive(Clone, Debug, Default)]
pub(super) struct Stated {
    pub layout: Option<(StateLayout, LayoutSource)>,
    pub variant: Option<Variant>,
    pub neighbourhood: Option<Neighbourhood>,
    pub hidden_units: Option<usize>,
    pub fire_rate: Option<f32>,
    pub steps: Option<StepRange>,
    pub pitch: Option<f32>,
    pub estimate_order: Option<EstimateOrder>,
    pub uncertainty: Option<CalibratedUncertainty>,
}

/// The fire rate's accepted range, `(0, 1]`.
pub(super) fn check_fire_rate(rate: f32) -> Result<(), String> {
    if rate.is_finite() && rate > 0.0 && rate <= 1.0 {
        Ok(())
    } else {
        Err("accepted range is 0 < fire_rate <= 1".into())
    }
}

/// The step range's accepted form: `1 <= min < max <= MAX_STEPS + 1`.
pub(super) fn check_steps(steps: StepRange) -> Result<(), String> {
    if steps.min >= 1 && steps.max > steps.min && steps.max <= MAX_STEPS + 1 {
        Ok(())
    } else {
        Err(format!("accepted: 1 <= steps_min < steps_max <= {} (half-open range)", MAX_STEPS + 1))
    }
}

/// The pitch's accepted range: finite and `> 0`.
pub(super) fn check_pitch(pitch: f32) -> Result<(), String> {
    if pitch.is_finite() && pitch > 0.0 {
        Ok(())
    } else {
        Err("accepted range is a finite pitch > 0".into())
    }
}

/// The metadata this crate writes for a configuration.
pub(super) fn write(config: &NcaConfig) -> BTreeMap<String, String> {
    let l = config.layout;
    [
        (FORMAT, FORMAT_NAME.to_string()),
        (VERSION, FORMAT_VERSION.to_string()),
        (ESTIMATE, l.estimate.to_string()),
        (CONSTANTS, l.constants.to_string()),
        (SENSOR, l.sensor.to_string()),
        (HIDDEN, l.hidden.to_string()),
        (VARIANT, config.variant.name().to_string()),
        (NEIGHBOURHOOD, config.neighbourhood.name().to_string()),
        (HIDDEN_UNITS, config.hidden_units.to_string()),
        (FIRE_RATE, config.fire_rate.to_string()),
        (STEPS_MIN, config.steps.min.to_string()),
        (STEPS_MAX, config.steps.max.to_string()),
        (PITCH, config.pitch.to_string()),
        (ESTIMATE_ORDER, config.estimate_order.name().to_string()),
    ]
    .into_iter()
    .chain(config.uncertainty.map(|u| (UNCERTAINTY, u.to_json())))
    .map(|(k, v)| (k.to_string(), v))
    .collect()
}

/// Read and range-check what the metadata states.
pub(super) fn read(meta: &BTreeMap<String, String>, path: &Path) -> Result<Stated, ModelFileError> {
    let bad = |key: &'static str, value: &str, reason: String| ModelFileError::BadMetadata {
        key,
        value: value.to_string(),
        reason,
        path: path.to_path_buf(),
    };
    if let Some(format) = meta.get(FORMAT) {
        if format != FORMAT_NAME {
            return Err(bad(FORMAT, format, format!("this is not an NCA weight file; expected {FORMAT_NAME:?}")));
        }
    }
    if let Some(v) = meta.get(VERSION) {
        let found: u32 = v.trim().parse().map_err(|_| bad(VERSION, v, "expected a whole number".into()))?;
        if found == 0 {
            return Err(bad(VERSION, v, format!("accepted range is 1..={FORMAT_VERSION}")));
        }
        if found > FORMAT_VERSION {
            return Err(ModelFileError::UnsupportedVersion {
                found,
                supported: FORMAT_VERSION,
                path: path.to_path_buf(),
            });
        }
    }
    let count = |key: &'static str| -> Result<Option<usize>, ModelFileError> {
        match meta.get(key) {
            None => Ok(None),
            Some(v) => match v.trim().parse::<usize>() {
                Ok(n) if n <= ncasense_agent::MAX_CHANNELS => Ok(Some(n)),
                _ => Err(bad(key, v, format!("accepted range is 0..={} channels", ncasense_agent::MAX_CHANNELS))),
            },
        }
    };
    let number = |key: &'static str| -> Result<Option<f32>, ModelFileError> {
        match meta.get(key) {
            None => Ok(None),
            Some(v) => v.trim().parse::<f32>().map(Some).map_err(|_| bad(key, v, "expected a number".into())),
        }
    };

    let mut stated = Stated::default();
    if let Some([estimate, constants, sensor, hidden]) = group([ESTIMATE, CONSTANTS, SENSOR, HIDDEN], &count, &bad)? {
        stated.layout = Some((StateLayout { estimate, constants, sensor, hidden }, LayoutSource::Metadata));
    } else if let Some([estimate, constants, sensor, hidden]) =
        group([KIT_ESTIMATE, KIT_CONSTANTS, KIT_SENSOR, KIT_HIDDEN], &count, &bad)?
    {
        let layout = StateLayout { estimate, constants, sensor, hidden };
        if let Some(state) = count(KIT_STATE)? {
            if state != layout.channels() {
                return Err(bad(
                    KIT_STATE,
                    &meta[KIT_STATE],
                    format!("disagrees with the channel counts, which sum to {}", layout.channels()),
                ));
            }
        }
        if let Some(out) = count(KIT_OUT)? {
            if out != layout.update_width() {
                return Err(bad(
                    KIT_OUT,
                    &meta[KIT_OUT],
                    format!("disagrees with estimation_dim + hidden_dim = {}", layout.update_width()),
                ));
            }
        }
        stated.layout = Some((layout, LayoutSource::KitMetadata));
    }
    if let Some((layout, _)) = stated.layout {
        if let Err(e) = layout.check() {
            let key =
                if stated.layout.map(|l| l.1) == Some(LayoutSource::KitMetadata) { KIT_ESTIMATE } else { ESTIMATE };
            return Err(bad(key, &format_layout(&layout), e.to_string()));
        }
    }
    if let Some(v) = meta.get(VARIANT) {
        stated.variant = Some(match v.trim() {
            "absolute" => Variant::Absolute,
            "relative" => Variant::Relative,
            _ => return Err(bad(VARIANT, v, "accepted: absolute, relative".into())),
        });
    }
    if let Some(v) = meta.get(NEIGHBOURHOOD) {
        stated.neighbourhood = Some(
            Neighbourhood::from_name(v.trim())
                .ok_or_else(|| bad(NEIGHBOURHOOD, v, "accepted: chebyshev, manhattan".into()))?,
        );
    }
    if let Some(v) = meta.get(HIDDEN_UNITS) {
        let max = ncasense_agent::MAX_HIDDEN_UNITS;
        stated.hidden_units = Some(match v.trim().parse::<usize>() {
            Ok(n) if (1..=max).contains(&n) => n,
            _ => return Err(bad(HIDDEN_UNITS, v, format!("accepted range is 1..={max}"))),
        });
    }
    if let Some(rate) = number(FIRE_RATE)? {
        check_fire_rate(rate).map_err(|r| bad(FIRE_RATE, &meta[FIRE_RATE], r))?;
        stated.fire_rate = Some(rate);
    }
    let step = |key: &'static str| -> Result<Option<usize>, ModelFileError> {
        match meta.get(key) {
            None => Ok(None),
            Some(v) => v.trim().parse::<usize>().map(Some).map_err(|_| bad(key, v, "expected a whole number".into())),
        }
    };
    match (step(STEPS_MIN)?, step(STEPS_MAX)?) {
        (None, None) => {}
        (Some(min), Some(max)) => {
            let steps = StepRange { min, max };
            check_steps(steps).map_err(|r| bad(STEPS_MAX, &format!("{min}..{max}"), r))?;
            stated.steps = Some(steps);
        }
        (Some(_), None) => return Err(bad(STEPS_MAX, "", "missing; steps_min and steps_max come together".into())),
        (None, Some(_)) => return Err(bad(STEPS_MIN, "", "missing; steps_min and steps_max come together".into())),
    }
    if let Some(pitch) = number(PITCH)? {
        check_pitch(pitch).map_err(|r| bad(PITCH, &meta[PITCH], r))?;
        stated.pitch = Some(pitch);
    }
    if let Some(v) = meta.get(ESTIMATE_ORDER) {
        stated.estimate_order = Some(
            EstimateOrder::from_name(v)
                .ok_or_else(|| bad(ESTIMATE_ORDER, v, format!("accepted: {}", EstimateOrder::NAMES)))?,
        );
    }
    if let Some(v) = meta.get(UNCERTAINTY) {
        stated.uncertainty = Some(CalibratedUncertainty::from_json(v).map_err(|r| bad(UNCERTAINTY, v, r))?);
    }
    Ok(stated)
}

/// Read a group of keys that must come all together or not at all.
fn group<F, B>(keys: [&'static str; 4], count: &F, bad: &B) -> Result<Option<[usize; 4]>, ModelFileError>
where
    F: Fn(&'static str) -> Result<Option<usize>, ModelFileError>,
    B: Fn(&'static str, &str, String) -> ModelFileError,
{
    let values = [count(keys[0])?, count(keys[1])?, count(keys[2])?, count(keys[3])?];
    if values.iter().all(Option::is_none) {
        return Ok(None);
    }
    if let Some(i) = values.iter().position(Option::is_none) {
        return Err(bad(keys[i], "", format!("missing; the layout keys {} come together", keys.join(", "))));
    }
    Ok(Some(values.map(|v| v.unwrap_or_default())))
}

/// A layout as `estimate/constants/sensor/hidden`, e.g. `2/2/1/10`.
pub fn format_layout(layout: &StateLayout) -> String {
    format!("{}/{}/{}/{}", layout.estimate, layout.constants, layout.sensor, layout.hidden)
}

/// Why a layout string could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("layout {text:?}: {reason}")]
pub struct LayoutParseError {
    /// The text given.
    pub text: String,
    /// What is wrong and what is accepted.
    pub reason: String,
}

/// Parse a layout written `estimate/constants/sensor/hidden` (e.g. `2/2/1/10`; commas or
/// colons also separate), or the names `absolute` / `relative` for the paper's layouts.
pub fn parse_layout(text: &str) -> Result<StateLayout, LayoutParseError> {
    let err = |reason: &str| LayoutParseError { text: text.to_string(), reason: reason.to_string() };
    match text.trim() {
        "absolute" | "paper-absolute" => return Ok(StateLayout::PAPER_ABSOLUTE),
        "relative" | "paper-relative" => return Ok(StateLayout::PAPER_RELATIVE),
        _ => {}
    }
    let parts: Vec<&str> = text.split(['/', ',', ':']).map(str::trim).collect();
    if parts.len() != 4 {
        return Err(err("expected four channel counts estimate/constants/sensor/hidden, e.g. 2/2/1/10"));
    }
    let mut n = [0usize; 4];
    for (slot, part) in n.iter_mut().zip(&parts) {
        *slot = match part.parse::<usize>() {
            Ok(v) if v <= ncasense_agent::MAX_CHANNELS => v,
            _ => {
                return Err(err(&format!(
                    "each channel count must be a whole number in 0..={}",
                    ncasense_agent::MAX_CHANNELS
                )))
            }
        };
    }
    let layout = StateLayout { estimate: n[0], constants: n[1], sensor: n[2], hidden: n[3] };
    layout.check().map_err(|e| err(&e.to_string()))?;
    Ok(layout)
}

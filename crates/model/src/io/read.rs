//! The stages of [`super::from_bytes`]: parse the container and its metadata, validate every
//! tensor (presence, dtype, the layout and hidden width, shapes, finite values), and build the
//! configuration (perception bank and neighbourhood, variant, settings, estimate order) and
//! the model.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use ncasense_agent::{Neighbourhood, StateLayout, Variant, FILTERS_PER_CHANNEL};
use safetensors::tensor::{Dtype, TensorView};
use safetensors::SafeTensors;

use super::metadata::{self, Stated};
use super::{
    check_overrides, filter_mismatch, format_layout, infer_layout, parse, wrong_filters, LayoutSource, LoadOptions,
    LoadedModel, ModelFileError, ModelFileInfo, RuleErrorDisplay, SettingSource, B1, B2, PERCEPTION, TENSOR_NAMES, W1,
    W2,
};
use crate::{EstimateOrder, NcaConfig, NcaModel};

/// The container, the raw metadata and what the metadata states.
pub(super) struct ParsedFile<'a> {
    tensors: SafeTensors<'a>,
    raw_meta: BTreeMap<String, String>,
    stated: Stated,
}

/// Stage 1: parse the container and the metadata, and check the caller's overrides.
pub(super) fn parse_file<'a>(
    bytes: &'a [u8],
    path: &Path,
    options: &LoadOptions,
) -> Result<ParsedFile<'a>, ModelFileError> {
    let tensors = parse(bytes, path)?;
    let raw_meta: BTreeMap<String, String> = SafeTensors::read_metadata(bytes)
        .ok()
        .and_then(|(_, m)| m.metadata().clone())
        .map(|m| m.into_iter().collect())
        .unwrap_or_default();
    let stated = metadata::read(&raw_meta, path)?;
    check_overrides(options, path)?;
    Ok(ParsedFile { tensors, raw_meta, stated })
}

/// Every tensor checked against the layout, as numbers.
pub(super) struct CheckedTensors {
    layout: StateLayout,
    layout_from: LayoutSource,
    hidden_units: usize,
    values: HashMap<&'static str, Vec<f32>>,
}

/// Stage 2: every tensor present with dtype F32 and no stranger; the layout and hidden width
/// (stated, or inferred from the shapes); every shape as the layout says; every value finite.
pub(super) fn validate_tensors(
    file: &ParsedFile<'_>,
    options: &LoadOptions,
    path: &Path,
) -> Result<CheckedTensors, ModelFileError> {
    let (tensors, stated) = (&file.tensors, &file.stated);
    let views = tensor_views(tensors, path)?;
    let shape = |name: &str| views[name].shape().to_vec();

    // Layout and hidden width: stated, or inferred from the shapes.
    let (layout, layout_from) = match (options.layout, stated.layout) {
        (Some(l), _) => (l, LayoutSource::Override),
        (None, Some((l, from))) => (l, from),
        (None, None) => (infer_layout(&shape(W1), &shape(W2), path)?, LayoutSource::Shapes),
    };
    let w1_shape = shape(W1);
    let hidden_units = match stated.hidden_units {
        Some(h) => h,
        None => match w1_shape.as_slice() {
            [h, _, 1, 1] if *h >= 1 => *h,
            _ => {
                return Err(ModelFileError::UnusableShape {
                    tensor: W1,
                    found: w1_shape,
                    reason: "expected [hidden_units, 3*channels, 1, 1] with hidden_units >= 1".into(),
                    path: path.to_path_buf(),
                })
            }
        },
    };
    let c = layout.channels();
    let pw = layout.perception_width();
    let uw = layout.update_width();
    let because = format!(
        "layout {} from {}, {hidden_units} hidden units",
        format_layout(&layout),
        match layout_from {
            LayoutSource::Override => "the caller",
            LayoutSource::Metadata => "the metadata",
            LayoutSource::KitMetadata => "the kit's metadata",
            LayoutSource::Shapes => "the shapes",
        }
    );
    for (name, expected) in [
        (PERCEPTION, vec![FILTERS_PER_CHANNEL * c, 1, 3, 3]),
        (W1, vec![hidden_units, pw, 1, 1]),
        (B1, vec![hidden_units]),
        (W2, vec![uw, hidden_units, 1, 1]),
        (B2, vec![uw]),
    ] {
        let found = shape(name);
        if found != expected {
            return Err(ModelFileError::WrongShape {
                tensor: name,
                expected,
                found,
                because: because.clone(),
                path: path.to_path_buf(),
            });
        }
    }

    // Numbers: little-endian f32, all finite.
    let mut values = HashMap::new();
    for name in TENSOR_NAMES {
        let v: Vec<f32> =
            views[name].data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
        if let Some((index, &value)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return Err(ModelFileError::NonFinite { tensor: name, index, value, path: path.to_path_buf() });
        }
        values.insert(name, v);
    }

    Ok(CheckedTensors { layout, layout_from, hidden_units, values })
}

/// Every tensor of the paper's network, present and F32, and no other tensor.
fn tensor_views<'a>(
    tensors: &SafeTensors<'a>,
    path: &Path,
) -> Result<HashMap<&'static str, TensorView<'a>>, ModelFileError> {
    let names: Vec<String> = {
        let mut n: Vec<String> = tensors.names().into_iter().map(String::from).collect();
        n.sort();
        n
    };
    let mut views = HashMap::new();
    for name in TENSOR_NAMES {
        let view = tensors.tensor(name).map_err(|_| ModelFileError::MissingTensor {
            tensor: name,
            found: names.clone(),
            path: path.to_path_buf(),
        })?;
        if view.dtype() != Dtype::F32 {
            return Err(ModelFileError::WrongDtype {
                tensor: name,
                expected: "F32",
                found: format!("{:?}", view.dtype()),
                path: path.to_path_buf(),
            });
        }
        views.insert(name, view);
    }
    if let Some(extra) = names.iter().find(|n| !TENSOR_NAMES.contains(&n.as_str())) {
        return Err(ModelFileError::UnexpectedTensor { tensor: extra.clone(), path: path.to_path_buf() });
    }
    Ok(views)
}

/// Stage 3: the neighbourhood from the perception bank, the variant and the settings (caller,
/// metadata or the paper's defaults), the estimate order, and the model, whose rule is checked.
pub(super) fn build_model(
    file: ParsedFile<'_>,
    tensors: CheckedTensors,
    options: &LoadOptions,
    path: &Path,
) -> Result<LoadedModel, ModelFileError> {
    let ParsedFile { raw_meta, stated, .. } = file;
    let CheckedTensors { layout, layout_from, hidden_units, mut values } = tensors;
    let c = layout.channels();
    // The fixed perception bank, and with it the neighbourhood when not stated.
    let mut defaulted = Vec::new();
    if layout_from == LayoutSource::Shapes {
        defaulted.push("layout");
    }
    let bank = &values[PERCEPTION];
    let neighbourhood = match options.neighbourhood.or(stated.neighbourhood) {
        Some(n) if filter_mismatch(bank, c, n).is_none() => n,
        Some(n) => return Err(wrong_filters(bank, c, n, path)),
        None => {
            defaulted.push("neighbourhood");
            if filter_mismatch(bank, c, Neighbourhood::Manhattan).is_none() {
                Neighbourhood::Manhattan
            } else if filter_mismatch(bank, c, Neighbourhood::Chebyshev).is_none() {
                Neighbourhood::Chebyshev
            } else {
                return Err(wrong_filters(bank, c, Neighbourhood::Chebyshev, path));
            }
        }
    };

    let variant = options.variant.or(stated.variant).unwrap_or_else(|| {
        defaulted.push("variant");
        if layout.constants == 0 {
            Variant::Relative
        } else {
            Variant::Absolute
        }
    });
    let paper = match variant {
        Variant::Absolute => NcaConfig::paper_absolute(),
        Variant::Relative => NcaConfig::paper_relative(),
    };
    let fire_rate = options.fire_rate.or(stated.fire_rate).unwrap_or_else(|| {
        defaulted.push("fire_rate");
        paper.fire_rate
    });
    let steps = options.steps.or(stated.steps).unwrap_or_else(|| {
        defaulted.push("steps");
        paper.steps
    });
    let pitch = options.pitch.or(stated.pitch).unwrap_or_else(|| {
        defaulted.push("pitch");
        paper.pitch
    });

    let (estimate_order, estimate_order_from) = match (options.estimate_order, stated.estimate_order) {
        (Some(o), _) => (o, SettingSource::Override),
        (None, Some(o)) => (o, SettingSource::Metadata),
        (None, None) if layout_from == LayoutSource::KitMetadata && variant == Variant::Relative => {
            (EstimateOrder::RowCol, SettingSource::KitConvention)
        }
        (None, None) => (EstimateOrder::XY, SettingSource::Default),
    };
    if estimate_order == EstimateOrder::RowCol && variant == Variant::Absolute {
        let reason = "row-col is accepted only with the relative variant (an absolute estimate starts at the \
                      cell's (x, y)); accepted here: x-y"
            .to_string();
        return Err(match estimate_order_from {
            SettingSource::Override => ModelFileError::BadOverride {
                option: "estimate_order",
                value: estimate_order.name().into(),
                reason,
                path: path.to_path_buf(),
            },
            _ => ModelFileError::BadMetadata {
                key: metadata::ESTIMATE_ORDER,
                value: estimate_order.name().into(),
                reason,
                path: path.to_path_buf(),
            },
        });
    }

    let uncertainty = stated.uncertainty;
    let config = NcaConfig {
        layout,
        variant,
        neighbourhood,
        hidden_units,
        fire_rate,
        steps,
        pitch,
        estimate_order,
        uncertainty,
    };
    let mut take = |name| values.remove(name).unwrap_or_default();
    let model = NcaModel { config, w1: take(W1), b1: take(B1), w2: take(W2), b2: take(B2) };
    model.rule().map_err(|e| ModelFileError::Rule { source: RuleErrorDisplay(e), path: path.to_path_buf() })?;
    Ok(LoadedModel { model, info: ModelFileInfo { metadata: raw_meta, layout_from, defaulted, estimate_order_from } })
}

//! Tests of the weight-file reader and writer: round trips, every error path, and the
//! inference of settings for files without metadata.

use std::collections::HashMap;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::NcaConfig;

fn model(config: NcaConfig) -> NcaModel {
    NcaModel::random(config, 0.3, &mut ChaCha8Rng::seed_from_u64(11))
}

/// The tensors PyTorch's `state_dict` would hold for `m`, as editable raw tensors.
fn torch_tensors(m: &NcaModel) -> BTreeMap<String, RawTensor> {
    let l = m.config.layout;
    let hu = m.config.hidden_units;
    [
        (
            PERCEPTION,
            RawTensor::f32(vec![3 * l.channels(), 1, 3, 3], &perception_bank(l.channels(), m.config.neighbourhood)),
        ),
        (W1, RawTensor::f32(vec![hu, l.perception_width(), 1, 1], &m.w1)),
        (B1, RawTensor::f32(vec![hu], &m.b1)),
        (W2, RawTensor::f32(vec![l.update_width(), hu, 1, 1], &m.w2)),
        (B2, RawTensor::f32(vec![l.update_width()], &m.b2)),
    ]
    .into_iter()
    .map(|(n, t)| (n.to_string(), t))
    .collect()
}

fn write(tensors: &BTreeMap<String, RawTensor>, meta: Option<&BTreeMap<String, String>>) -> Vec<u8> {
    let meta: Option<HashMap<String, String>> = meta.map(|m| m.clone().into_iter().collect());
    safetensors::serialize(tensors.iter().map(|(n, t)| (n.as_str(), t)), meta).unwrap()
}

fn read(bytes: &[u8]) -> Result<LoadedModel, ModelFileError> {
    from_bytes(bytes, Path::new("model.safetensors"), &LoadOptions::default())
}

fn with_meta(m: &NcaModel, edit: impl FnOnce(&mut BTreeMap<String, String>)) -> Vec<u8> {
    let mut meta = metadata::write(&m.config);
    edit(&mut meta);
    write(&torch_tensors(m), Some(&meta))
}

#[test]
fn round_trip_is_identical_and_bytes_are_reproducible() {
    let dir = std::env::temp_dir().join(format!("ncasense-io-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for mut config in [NcaConfig::paper_absolute(), NcaConfig::paper_relative()] {
        for n in [Neighbourhood::Chebyshev, Neighbourhood::Manhattan] {
            config.neighbourhood = n;
            config.fire_rate = 0.65;
            config.steps = StepRange { min: 7, max: 9 };
            config.hidden_units = 24;
            let m = model(config);
            let path = dir.join(format!("{}-{}.safetensors", config.variant.name(), n.name()));
            m.save(&path).unwrap();
            let loaded = load(&path, &LoadOptions::default()).unwrap();
            assert_eq!(loaded.model, m);
            assert!(loaded.info.defaulted.is_empty(), "{:?}", loaded.info.defaulted);
            assert_eq!(loaded.info.layout_from, LayoutSource::Metadata);
            assert_eq!(loaded.info.metadata["format_version"], "1");
            assert_eq!(std::fs::read(&path).unwrap(), to_bytes(&m, &BTreeMap::new()).unwrap());
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Saving over a model replaces the file in one rename: a reader that opened the old file
/// reads it whole (with an in-place write it saw the file truncated), no temporary sibling is
/// left, and a folder at the path is refused and left as it was.
#[test]
fn saving_over_a_model_replaces_it_atomically() {
    let dir = std::env::temp_dir().join(format!("ncasense-io-atomic-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("m.safetensors");
    let (old, new) = (model(NcaConfig::paper_absolute()), model(NcaConfig::paper_relative()));
    old.save(&path).unwrap();
    let old_bytes = std::fs::read(&path).unwrap();
    let mut reader = std::fs::File::open(&path).unwrap();
    new.save(&path).unwrap();
    let mut seen = Vec::new();
    std::io::Read::read_to_end(&mut reader, &mut seen).unwrap();
    assert_eq!(seen, old_bytes, "the old file stays whole for a reader that had it open");
    assert_eq!(NcaModel::load(&path).unwrap(), new);
    let names: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names, vec![std::ffi::OsString::from("m.safetensors")], "no temporary file is left");
    let folder = dir.join("folder");
    std::fs::create_dir(&folder).unwrap();
    assert!(matches!(new.save(&folder), Err(ModelFileError::Io { .. })));
    assert!(folder.is_dir());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn extra_metadata_is_kept_and_reserved_keys_are_refused() {
    let m = model(NcaConfig::paper_absolute());
    let extra: BTreeMap<String, String> = [("trained_steps".to_string(), "5000".to_string())].into();
    let bytes = to_bytes(&m, &extra).unwrap();
    assert_eq!(read(&bytes).unwrap().info.metadata["trained_steps"], "5000");
    let reserved: BTreeMap<String, String> = [("pitch".to_string(), "1".to_string())].into();
    assert!(matches!(to_bytes(&m, &reserved).unwrap_err(), ModelFileError::ReservedKey { .. }));
}

#[test]
fn the_uncertainty_calibration_round_trips_and_is_checked() {
    let mut m = model(NcaConfig::paper_absolute());
    let plain = to_bytes(&m, &BTreeMap::new()).unwrap();
    let loaded = read(&plain).unwrap();
    assert_eq!(loaded.model.config.uncertainty, None, "no key: uncalibrated");
    assert!(!loaded.info.metadata.contains_key(metadata::UNCERTAINTY));
    let u = crate::CalibratedUncertainty {
        method: crate::CalibrationMethod::Scaled,
        scale: 2.5,
        floor: 0.0,
        nominal_coverage: 0.9,
        training_coverage: 0.9,
        samples: 40,
    };
    m.config.uncertainty = Some(u);
    let loaded = read(&to_bytes(&m, &BTreeMap::new()).unwrap()).unwrap();
    assert_eq!(loaded.model, m, "the calibration comes back with the model");
    assert_eq!(loaded.info.metadata[metadata::UNCERTAINTY], u.to_json());
    let reserved: BTreeMap<String, String> = [(metadata::UNCERTAINTY.to_string(), "{}".to_string())].into();
    assert!(matches!(to_bytes(&m, &reserved).unwrap_err(), ModelFileError::ReservedKey { .. }));
    m.config.uncertainty = Some(crate::CalibratedUncertainty { scale: f32::NAN, ..u });
    let e = to_bytes(&m, &BTreeMap::new()).map(|_| ()).unwrap_err();
    assert!(matches!(&e, ModelFileError::BadMetadata { key: metadata::UNCERTAINTY, .. }), "{e}");
}

#[test]
fn refuses_to_save_what_it_could_not_load() {
    let mut m = model(NcaConfig::paper_absolute());
    m.w2[3] = f32::INFINITY;
    let e = to_bytes(&m, &BTreeMap::new()).unwrap_err();
    assert!(matches!(e, ModelFileError::NonFinite { tensor: W2, index: 3, .. }), "{e}");
    let mut m = model(NcaConfig::paper_absolute());
    m.config.fire_rate = 0.0;
    assert!(matches!(to_bytes(&m, &BTreeMap::new()).unwrap_err(), ModelFileError::BadMetadata { .. }));
    m.config.fire_rate = 0.5;
    m.b1.pop();
    assert!(matches!(to_bytes(&m, &BTreeMap::new()).unwrap_err(), ModelFileError::Rule { .. }));
}

#[test]
fn missing_and_unexpected_tensors_are_named() {
    let m = model(NcaConfig::paper_absolute());
    let mut t = torch_tensors(&m);
    t.remove(B2);
    let e = read(&write(&t, None)).unwrap_err();
    assert!(matches!(e, ModelFileError::MissingTensor { tensor: B2, .. }), "{e}");
    assert!(e.to_string().contains("`update.3.bias` is missing"), "{e}");
    assert!(e.to_string().contains("model.safetensors"), "{e}");
    assert_eq!(e.tensor(), Some(B2));

    let mut t = torch_tensors(&m);
    t.insert("update.4.weight".into(), RawTensor::f32(vec![1], &[0.0]));
    let e = read(&write(&t, None)).unwrap_err();
    assert!(matches!(&e, ModelFileError::UnexpectedTensor { tensor, .. } if tensor == "update.4.weight"), "{e}");

    // The centralized CNN is not an NCA: the message lists what the file holds.
    let cnn: BTreeMap<String, RawTensor> =
        [("conv.0.weight".to_string(), RawTensor::f32(vec![16, 1, 3, 3], &[0.0; 144]))].into_iter().collect();
    let e = read(&write(&cnn, None)).unwrap_err();
    assert!(e.to_string().contains("conv.0.weight"), "{e}");
}

#[test]
fn wrong_dtype_is_named() {
    let m = model(NcaConfig::paper_absolute());
    let mut t = torch_tensors(&m);
    let b1: Vec<u8> = m.b1.iter().flat_map(|&x| (x as f64).to_le_bytes()).collect();
    t.insert(B1.into(), RawTensor { dtype: Dtype::F64, shape: vec![128], bytes: b1 });
    let e = read(&write(&t, None)).unwrap_err();
    assert!(matches!(&e, ModelFileError::WrongDtype { tensor: B1, found, .. } if found == "F64"), "{e}");
    assert!(e.to_string().contains("expected F32"), "{e}");
}

#[test]
fn wrong_shapes_name_the_tensor_and_both_shapes() {
    let m = model(NcaConfig::paper_absolute());
    // The metadata says 2/2/1/10 but the second layer has 11 outputs.
    let mut t = torch_tensors(&m);
    t.insert(B2.into(), RawTensor::f32(vec![11], &[0.0; 11]));
    let bytes = write(&t, Some(&metadata::write(&m.config)));
    let e = read(&bytes).unwrap_err();
    match &e {
        ModelFileError::WrongShape { tensor, expected, found, because, .. } => {
            assert_eq!(*tensor, B2);
            assert_eq!(expected, &vec![12]);
            assert_eq!(found, &vec![11]);
            assert!(because.contains("2/2/1/10 from the metadata"), "{because}");
        }
        other => panic!("{other}"),
    }
    assert!(e.to_string().contains("`update.3.bias` has shape [11], expected [12]"), "{e}");

    // An override layout that does not fit the shapes.
    let bytes = write(&torch_tensors(&m), None);
    let opts = LoadOptions { layout: Some(StateLayout::PAPER_RELATIVE), ..Default::default() };
    let e = from_bytes(&bytes, Path::new("m"), &opts).unwrap_err();
    assert!(
        matches!(&e, ModelFileError::WrongShape { tensor: PERCEPTION, expected, .. } if expected == &vec![39, 1, 3, 3]),
        "{e}"
    );

    // A first layer that is not a 1x1 conv cannot give a layout.
    let mut t = torch_tensors(&m);
    t.insert(W1.into(), RawTensor::f32(vec![128, 45], &m.w1));
    let e = read(&write(&t, None)).unwrap_err();
    assert!(matches!(e, ModelFileError::UnusableShape { tensor: W1, .. }), "{e}");
}

#[test]
fn truncated_and_corrupt_files_give_clear_errors() {
    let m = model(NcaConfig::paper_absolute());
    let bytes = to_bytes(&m, &BTreeMap::new()).unwrap();
    let e = read(&bytes[..bytes.len() - 10]).unwrap_err();
    assert!(matches!(e, ModelFileError::Corrupt { .. }), "{e}");
    assert!(e.to_string().contains("truncated"), "{e}");
    let e = read(&bytes[..100]).unwrap_err();
    assert!(e.to_string().contains("truncated"), "{e}");
    let e = read(&bytes[..5]).unwrap_err();
    assert!(e.to_string().contains("5 bytes long"), "{e}");
    let mut extra = bytes.clone();
    extra.extend_from_slice(&[0; 4]);
    let e = read(&extra).unwrap_err();
    assert!(e.to_string().contains("4 unexpected bytes"), "{e}");
    let mut garbled = bytes.clone();
    garbled[9] = b'#';
    let e = read(&garbled).unwrap_err();
    assert!(e.to_string().contains("not a valid JSON"), "{e}");
    let e = load("/nonexistent/m.safetensors", &LoadOptions::default()).unwrap_err();
    assert!(matches!(e, ModelFileError::Io { .. }), "{e}");
    let e = load("/dev/zero", &LoadOptions::default()).unwrap_err();
    assert!(matches!(e, ModelFileError::TooLarge(_)), "{e:?}");
    assert!(e.to_string().contains("256 MiB limit for model file"), "{e}");
}

#[test]
fn non_finite_weights_are_refused() {
    let m = model(NcaConfig::paper_absolute());
    for (name, index) in [(W1, 7usize), (B2, 0)] {
        let mut t = torch_tensors(&m);
        let raw = t.get_mut(name).unwrap();
        raw.bytes[4 * index..4 * index + 4].copy_from_slice(&f32::NAN.to_le_bytes());
        let e = read(&write(&t, None)).unwrap_err();
        assert!(matches!(e, ModelFileError::NonFinite { tensor, index: i, .. } if tensor == name && i == index), "{e}");
        assert!(e.to_string().contains(name), "{e}");
    }
}

#[test]
fn bad_metadata_values_name_the_key_and_range() {
    let m = model(NcaConfig::paper_absolute());
    for (key, value, expect) in [
        ("fire_rate", "1.5", "0 < fire_rate <= 1"),
        ("fire_rate", "fast", "expected a number"),
        ("steps_min", "40", "steps_min < steps_max"),
        ("variant", "diagonal", "absolute, relative"),
        ("neighbourhood", "hex", "chebyshev, manhattan"),
        ("pitch", "-1", "pitch > 0"),
        ("hidden_units", "100000", "1..=256"),
        ("sensor_channels", "0", "at least 1 sensor"),
        ("hidden_channels", "1000", "0..=32"),
        ("format", "ncasense-cnn", "not an NCA"),
        ("estimate_order", "y-x", "x-y, row-col"),
        ("estimate_order", "row-col", "only with the relative variant"),
    ] {
        let e = read(&with_meta(&m, |meta| {
            meta.insert(key.into(), value.into());
        }))
        .unwrap_err();
        assert!(matches!(e, ModelFileError::BadMetadata { .. }), "{key}: {e}");
        assert!(e.to_string().contains(expect), "{key}: {e}");
    }
    let e = read(&with_meta(&m, |meta| {
        meta.remove("hidden_channels");
    }))
    .unwrap_err();
    assert!(matches!(e, ModelFileError::BadMetadata { key: "hidden_channels", .. }), "{e}");
    let e = read(&with_meta(&m, |meta| {
        meta.insert("format_version".into(), "2".into());
    }))
    .unwrap_err();
    assert!(matches!(e, ModelFileError::UnsupportedVersion { found: 2, supported: 1, .. }), "{e}");
    // hidden_units stated but the shapes say otherwise.
    let e = read(&with_meta(&m, |meta| {
        meta.insert("hidden_units".into(), "64".into());
    }))
    .unwrap_err();
    assert!(matches!(e, ModelFileError::WrongShape { tensor: W1, .. }), "{e}");
}

#[test]
fn bad_overrides_are_refused() {
    let m = model(NcaConfig::paper_absolute());
    let bytes = write(&torch_tensors(&m), None);
    for opts in [
        LoadOptions { fire_rate: Some(2.0), ..Default::default() },
        LoadOptions { steps: Some(StepRange { min: 5, max: 5 }), ..Default::default() },
        LoadOptions { pitch: Some(f32::NAN), ..Default::default() },
        LoadOptions {
            layout: Some(StateLayout { estimate: 0, constants: 2, sensor: 1, hidden: 10 }),
            ..Default::default()
        },
    ] {
        let e = from_bytes(&bytes, Path::new("m"), &opts).unwrap_err();
        assert!(matches!(e, ModelFileError::BadOverride { .. }), "{opts:?}: {e}");
    }
}

#[test]
fn files_without_metadata_infer_the_paper_layouts() {
    for (config, layout, variant) in [
        (NcaConfig::paper_absolute(), StateLayout::PAPER_ABSOLUTE, Variant::Absolute),
        (NcaConfig::paper_relative(), StateLayout::PAPER_RELATIVE, Variant::Relative),
    ] {
        let m = model(config);
        let loaded = read(&write(&torch_tensors(&m), None)).unwrap();
        assert_eq!(loaded.model, m, "the paper defaults reproduce the config");
        assert_eq!(loaded.model.config.layout, layout);
        assert_eq!(loaded.model.config.variant, variant);
        assert_eq!(loaded.info.layout_from, LayoutSource::Shapes);
        assert_eq!(loaded.info.defaulted, ["layout", "neighbourhood", "variant", "fire_rate", "steps", "pitch"]);
        assert!(loaded.info.metadata.is_empty());
    }
    // Overrides win, and a Manhattan-masked bank is recognised.
    let mut c = NcaConfig::paper_absolute();
    c.neighbourhood = Neighbourhood::Manhattan;
    let m = model(c);
    let bytes = write(&torch_tensors(&m), None);
    let loaded = read(&bytes).unwrap();
    assert_eq!(loaded.model.config.neighbourhood, Neighbourhood::Manhattan);
    let opts = LoadOptions {
        variant: Some(Variant::Relative),
        fire_rate: Some(1.0),
        steps: Some(StepRange { min: 20, max: 21 }),
        pitch: Some(2.0),
        ..Default::default()
    };
    let c = from_bytes(&bytes, Path::new("m"), &opts).unwrap().model.config;
    assert_eq!((c.variant, c.fire_rate, c.steps.min, c.steps.max, c.pitch), (Variant::Relative, 1.0, 20, 21, 2.0));

    // Shapes that fit no default layout need an explicit one.
    let mut c = NcaConfig::paper_absolute();
    c.layout = StateLayout { estimate: 2, constants: 3, sensor: 1, hidden: 10 };
    let m = model(c);
    let bytes = write(&torch_tensors(&m), None);
    let e = read(&bytes).unwrap_err();
    assert!(matches!(e, ModelFileError::AmbiguousLayout { channels: 16, update_width: 12, .. }), "{e}");
    let opts = LoadOptions { layout: Some(c.layout), ..Default::default() };
    let loaded = from_bytes(&bytes, Path::new("m"), &opts).unwrap();
    assert_eq!(loaded.model.config.layout, c.layout);
    assert_eq!(loaded.info.layout_from, LayoutSource::Override);
}

#[test]
fn kit_metadata_gives_the_layout_and_is_checked() {
    let m = model(NcaConfig::paper_relative());
    let kit: BTreeMap<String, String> = [
        ("source", "kit"),
        ("state_dim", "13"),
        ("estimation_dim", "2"),
        ("constant_dim", "0"),
        ("sensor_dim", "1"),
        ("hidden_dim", "10"),
        ("out_dimension", "12"),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v.to_string()))
    .collect();
    let loaded = read(&write(&torch_tensors(&m), Some(&kit))).unwrap();
    assert_eq!(loaded.info.layout_from, LayoutSource::KitMetadata);
    // A relative model of the kit's outputs (Δrow, Δcol): the kit's convention, recorded.
    assert_eq!(loaded.info.estimate_order_from, SettingSource::KitConvention);
    assert_eq!(loaded.model.config.estimate_order, crate::EstimateOrder::RowCol);
    let mut expected = m.clone();
    expected.config.estimate_order = crate::EstimateOrder::RowCol;
    assert_eq!(loaded.model, expected);
    let mut bad = kit.clone();
    bad.insert("state_dim".into(), "15".into());
    let e = read(&write(&torch_tensors(&m), Some(&bad))).unwrap_err();
    assert!(matches!(e, ModelFileError::BadMetadata { key: "state_dim", .. }), "{e}");
}

#[test]
fn perception_bank_is_checked() {
    let m = model(NcaConfig::paper_absolute());
    // PyTorch order: out channel 3c+f = filter f on channel c.
    let bank = perception_bank(15, Neighbourhood::Chebyshev);
    assert_eq!(&bank[4..5], &[1.0], "identity centre of channel 0");
    assert_eq!(bank[9..18], [-0.125, 0.0, 0.125, -0.25, 0.0, 0.25, -0.125, 0.0, 0.125]);
    assert_eq!(bank[18..27], [-0.125, -0.25, -0.125, 0.0, 0.0, 0.0, 0.125, 0.25, 0.125]);
    assert_eq!(bank[27..36], bank[0..9]);

    let mut t = torch_tensors(&m);
    let i = (3 * 4 + 1) * 9 + 5; // channel 4 (the sensor), sobel-x, row 1, col 2
    t.get_mut(PERCEPTION).unwrap().bytes[4 * i..4 * i + 4].copy_from_slice(&0.5f32.to_le_bytes());
    let e = read(&write(&t, Some(&metadata::write(&m.config)))).unwrap_err();
    match e {
        ModelFileError::WrongFilters { index, expected, found, .. } => {
            assert_eq!((index, expected, found), ([13, 0, 1, 2], 0.25, 0.5));
        }
        other => panic!("{other}"),
    }

    // Manhattan stated (or asked for), full bank: refused, PyTorch would compute Chebyshev.
    let mut c = m.config;
    c.neighbourhood = Neighbourhood::Manhattan;
    let bytes = write(&torch_tensors(&m), Some(&metadata::write(&c)));
    let e = read(&bytes).unwrap_err();
    assert!(matches!(e, ModelFileError::WrongFilters { neighbourhood: "manhattan", index: [1, 0, 0, 0], .. }), "{e}");
    let opts = LoadOptions { neighbourhood: Some(Neighbourhood::Manhattan), ..Default::default() };
    let e = from_bytes(&write(&torch_tensors(&m), None), Path::new("m"), &opts).unwrap_err();
    assert!(matches!(e, ModelFileError::WrongFilters { .. }), "{e}");
    // Chebyshev stated, Manhattan bank: refused (the corners are missing).
    let mut mm = m.clone();
    mm.config.neighbourhood = Neighbourhood::Manhattan;
    let bytes = write(&torch_tensors(&mm), Some(&metadata::write(&m.config)));
    let e = read(&bytes).unwrap_err();
    assert!(matches!(e, ModelFileError::WrongFilters { neighbourhood: "chebyshev", index: [1, 0, 0, 0], .. }), "{e}");
}

#[test]
fn layout_strings() {
    assert_eq!(parse_layout("2/2/1/10").unwrap(), StateLayout::PAPER_ABSOLUTE);
    assert_eq!(parse_layout("relative").unwrap(), StateLayout::PAPER_RELATIVE);
    assert_eq!(parse_layout("2,0,1,10").unwrap(), StateLayout::PAPER_RELATIVE);
    assert!(parse_layout("2/2/1").is_err());
    assert!(parse_layout("2/2/0/10").unwrap_err().to_string().contains("sensor"));
    assert!(parse_layout("2/2/1/99999999999999999999").is_err());
    assert_eq!(format_layout(&StateLayout::PAPER_ABSOLUTE), "2/2/1/10");
}

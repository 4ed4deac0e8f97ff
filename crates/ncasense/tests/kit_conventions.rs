//! The reference kit's models read correctly (`tests/fixtures/kit/README.md`, "Observed
//! conventions"): the kit's relative `Scalability` model outputs `(Δrow, Δcol)`, and the loader
//! records that convention so that inference gives `(x, y)`.

use std::path::{Path, PathBuf};

use ncasense::agent::cell_position;
use ncasense::engine::inference::Inference;
use ncasense::model::io::{load, LoadOptions, SettingSource};
use ncasense::model::{EstimateOrder, NcaModel};

fn kit(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/kit").join(name)
}

/// Tetrominoes as (row, col) cells, several orientations and places on an 8x8 board.
fn shapes() -> Vec<(&'static str, Vec<(usize, usize)>)> {
    vec![
        // T, bar on top (row 2), stem below.
        ("T down", vec![(2, 2), (2, 3), (2, 4), (3, 3)]),
        // T, bar at the bottom, stem above.
        ("T up", vec![(5, 3), (5, 4), (5, 5), (4, 4)]),
        // T on its side: bar in a column, stem to the right.
        ("T right", vec![(1, 5), (2, 5), (3, 5), (2, 6)]),
        // L: a column of three with a foot to the right.
        ("L", vec![(3, 1), (4, 1), (5, 1), (5, 2)]),
    ]
}

/// Mean distance (tiles) between the contact agents' estimates and the shape's centroid, and
/// the distance of the board's global estimate from it.
fn errors(model: &NcaModel, cells: &[(usize, usize)]) -> (f64, f64) {
    let (rows, cols) = (8, 8);
    let mut reading = vec![0.0f32; rows * cols];
    for &(r, c) in cells {
        reading[r * cols + c] = 1.0;
    }
    let positions: Vec<[f32; 2]> = cells.iter().map(|&(r, c)| cell_position(rows, cols, 1.0, r, c)).collect();
    let truth = [
        positions.iter().map(|p| p[0] as f64).sum::<f64>() / 4.0,
        positions.iter().map(|p| p[1] as f64).sum::<f64>() / 4.0,
    ];
    let inf = Inference::new(model, rows, cols).unwrap();
    let state = inf.run_masked(&reading, 20, |_, _, _| true).unwrap();
    let est = inf.estimate(&state, 20);
    let dist = |p: [f32; 2]| (p[0] as f64 - truth[0]).hypot(p[1] as f64 - truth[1]);
    let agents = cells.iter().map(|&(r, c)| dist(est.agents[r * cols + c])).sum::<f64>() / cells.len() as f64;
    (agents, dist(est.mean.unwrap()))
}

#[test]
fn the_kit_scalability_model_loads_as_row_col_and_points_at_the_centroid() {
    let loaded = load(kit("Scalability.safetensors"), &LoadOptions::default()).unwrap();
    assert_eq!(loaded.model.config.estimate_order, EstimateOrder::RowCol);
    assert_eq!(loaded.info.estimate_order_from, SettingSource::KitConvention);
    let as_xy = load(
        kit("Scalability.safetensors"),
        &LoadOptions { estimate_order: Some(EstimateOrder::XY), ..Default::default() },
    )
    .unwrap();
    assert_eq!(as_xy.info.estimate_order_from, SettingSource::Override);
    for (name, cells) in shapes() {
        let (agents, mean) = errors(&loaded.model, &cells);
        let (agents_xy, _) = errors(&as_xy.model, &cells);
        eprintln!("{name}: agents {agents:.3} tiles (read as x-y: {agents_xy:.3}), mean {mean:.3}");
        assert!(agents < 0.4, "{name}: the contact agents miss the centroid by {agents:.3} tiles on average");
        assert!(agents < 0.5 * agents_xy, "{name}: row-col {agents:.3} vs x-y {agents_xy:.3}");
        assert!(mean < 0.3, "{name}: the global estimate misses by {mean:.3} tiles");
    }
}

#[test]
fn the_kit_absolute_models_keep_x_y_and_row_col_is_refused_for_them() {
    for name in ["Calibrated.safetensors", "Uncalibrated.safetensors"] {
        let loaded = load(kit(name), &LoadOptions::default()).unwrap();
        assert_eq!(loaded.model.config.estimate_order, EstimateOrder::XY, "{name}");
        assert_eq!(loaded.info.estimate_order_from, SettingSource::Default, "{name}");
        let e = load(kit(name), &LoadOptions { estimate_order: Some(EstimateOrder::RowCol), ..Default::default() })
            .unwrap_err()
            .to_string();
        assert!(e.contains("estimate_order") && e.contains("relative variant"), "{e}");
    }
}

#[test]
fn the_estimate_order_survives_a_save() {
    let model = load(kit("Scalability.safetensors"), &LoadOptions::default()).unwrap().model;
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("kit-conventions");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("scalability-resaved.safetensors");
    model.save(&path).unwrap();
    let back = load(&path, &LoadOptions::default()).unwrap();
    assert_eq!(back.model, model);
    assert_eq!(back.info.estimate_order_from, SettingSource::Metadata);
    assert_eq!(back.info.metadata.get("estimate_order").map(String::as_str), Some("row-col"));
}

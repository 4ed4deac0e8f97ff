//! Several objects on one large board with the relative (scalability) variant: two to five
//! tetrominoes' binary contact masks on an N x N board at once, apart or touching; each
//! connected contact region's agents should agree on their own object's centre.
//!
//! A region is a set of contact cells connected through the model's neighbourhood (8 cells for
//! Chebyshev, 4 for Manhattan; the one definition, [`ncasense_engine::inference::regions`], that
//! `infer`, `eval` and `live` use too): agents of different regions never see each other, so the
//! region is what a decentralized board can call one object. Its estimate is the mean of its
//! agents' estimates (cell position + `E`, tiles), as the relative readout takes over the
//! whole board. [`run_scene`] scores each object against the region holding it: the error
//! (tiles), found (within 0.5 tile), and, when objects touch and share a region, whether the
//! agents still tell them apart (the mean of each object's own agents against its centre)
//! or give one merged estimate (the region's mean against the centre of all its cells).
//!
//! [`dataset_objects`] does the same for a data set (`ncasense eval`'s `"objects"`): one
//! estimate per region of each sample, the set's one centre per sample against the nearest.

use rand::{Rng, RngCore, SeedableRng};
use serde::{Deserialize, Serialize};

use super::scalability::{random_tetromino, ContactSample};
use super::stats::Summary;
use ncasense_engine::inference::regions::{contact_regions, mean_point as mean_of, object_estimates};
use ncasense_engine::inference::{Inference, InferenceError, RunOptions};
use ncasense_model::NcaModel;
use ncasense_train::TrainingData;

/// How far apart objects are placed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Spacing {
    /// At least `gap` empty cells between any two objects (in every direction, diagonals too).
    Apart {
        /// Empty cells between objects (1: one cell apart).
        gap: usize,
    },
    /// Every object after the first touches one placed before (side or corner), none overlap.
    Touching,
}

impl Spacing {
    /// The name in tables.
    pub fn name(self) -> String {
        match self {
            Spacing::Apart { gap } => format!("{gap} cell{} apart", if gap == 1 { "" } else { "s" }),
            Spacing::Touching => "touching".into(),
        }
    }
}

/// Objects on one board.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Scene {
    /// Board side.
    pub size: usize,
    /// The objects (their cells and centres, tiles, board frame).
    pub objects: Vec<ContactSample>,
}

/// The smallest Chebyshev distance between a cell of `a` and one of `b`.
fn distance(a: &[(usize, usize)], b: &[(usize, usize)]) -> usize {
    a.iter().flat_map(|p| b.iter().map(move |q| p.0.abs_diff(q.0).max(p.1.abs_diff(q.1)))).min().unwrap_or(usize::MAX)
}

/// Draw `count` tetrominoes on a `size x size` board with `spacing` (each object redrawn up
/// to 1000 times); `None` when they do not fit. Boards smaller than 4 are refused.
pub fn place_objects(size: usize, count: usize, spacing: Spacing, rng: &mut dyn RngCore) -> Option<Scene> {
    if size < 4 {
        return None;
    }
    let mut objects: Vec<ContactSample> = Vec::with_capacity(count);
    for _ in 0..count {
        let fits = |o: &ContactSample, placed: &[ContactSample]| {
            let d: Vec<usize> = placed.iter().map(|p| distance(&o.cells, &p.cells)).collect();
            match spacing {
                Spacing::Apart { gap } => d.iter().all(|&d| d > gap),
                Spacing::Touching => d.iter().all(|&d| d >= 1) && (placed.is_empty() || d.contains(&1)),
            }
        };
        let o = (0..1000).map(|_| random_tetromino(size, rng)).find(|o| fits(o, &objects))?;
        objects.push(o);
    }
    Some(Scene { size, objects })
}

/// One object's result.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ObjectResult {
    /// Distance of its region's estimate from its centre, tiles.
    pub error_tiles: f64,
    /// Whether its region holds another object too.
    pub merged: bool,
    /// Distance of the mean of its own agents' estimates from its centre, tiles (whether the
    /// agents of a merged region still point at their own object).
    pub own_agents_error_tiles: f64,
    /// For a merged region: the distance of the region's estimate from the centre of all its
    /// cells, tiles.
    pub merged_error_tiles: Option<f64>,
}

/// One scene's result.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SceneResult {
    /// Per object, in the scene's order.
    pub objects: Vec<ObjectResult>,
    /// Each region's estimate (tiles, board frame): what `infer` would print per region.
    pub estimates: Vec<[f32; 2]>,
}

fn dist(a: [f32; 2], b: [f32; 2]) -> f64 {
    ((a[0] - b[0]) as f64).hypot((a[1] - b[1]) as f64)
}

/// What [`region_estimates`] gives.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RegionEstimates {
    /// Each connected contact region's cells (row-major indices, sorted).
    pub regions: Vec<Vec<usize>>,
    /// Each region's estimate (tiles, board frame).
    pub estimates: Vec<[f32; 2]>,
    /// Every agent's estimate, row-major.
    pub agents: Vec<[f32; 2]>,
}

/// The estimate of each connected contact region of `reading` (> 0 is contact) after running
/// `inference` (of `model`) for `steps` steps, each cell firing with `fire_rate`.
pub fn region_estimates(
    model: &NcaModel,
    inference: &Inference<'_>,
    reading: &[f32],
    steps: usize,
    fire_rate: f32,
    rng: &mut dyn RngCore,
) -> Result<RegionEstimates, InferenceError> {
    let (rows, cols) = (inference.rows(), inference.cols());
    let state = inference.run_masked(reading, steps, |_, _, _| rng.gen::<f32>() < fire_rate)?;
    let agents = inference.estimate(&state, steps).agents;
    let regions = contact_regions(model, reading, rows, cols);
    let estimates = regions.iter().map(|r| mean_of(r.iter().map(|&k| agents[k]))).collect();
    Ok(RegionEstimates { regions, estimates, agents })
}

/// Run `model` on `scene` (its binary contact mask) for `steps` steps and score every object
/// (see the module docs).
pub fn run_scene(
    model: &NcaModel,
    scene: &Scene,
    steps: usize,
    rng: &mut dyn RngCore,
) -> Result<SceneResult, InferenceError> {
    let n = scene.size;
    let inference = Inference::new(model, n, n)?;
    let mut reading = vec![0.0f32; n * n];
    for o in &scene.objects {
        for &(r, c) in &o.cells {
            reading[r * n + c] = 1.0;
        }
    }
    let RegionEstimates { regions, estimates, agents } =
        region_estimates(model, &inference, &reading, steps, model.config.fire_rate.clamp(0.0, 1.0), rng)?;
    let region_of = |k: usize| regions.iter().position(|r| r.binary_search(&k).is_ok());
    let objects = scene
        .objects
        .iter()
        .map(|o| {
            let (r, c) = o.cells[0];
            let region = region_of(r * n + c).expect("a contact cell lies in a region");
            let sharing = scene
                .objects
                .iter()
                .filter(|p| p.cells.iter().any(|&(r, c)| region_of(r * n + c) == Some(region)))
                .count();
            let own = mean_of(o.cells.iter().map(|&(r, c)| agents[r * n + c]));
            let union =
                mean_of(regions[region].iter().map(|&k| ncasense_agent::cell_position(n, n, 1.0, k / n, k % n)));
            ObjectResult {
                error_tiles: dist(estimates[region], o.centre),
                merged: sharing > 1,
                own_agents_error_tiles: dist(own, o.centre),
                merged_error_tiles: (sharing > 1).then(|| dist(estimates[region], union)),
            }
        })
        .collect();
    Ok(SceneResult { objects, estimates })
}

/// The figures of one (board, count, spacing) cell of the table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SeveralPoint {
    /// Board side.
    pub size: usize,
    /// Objects per board.
    pub count: usize,
    /// How they were placed.
    pub spacing: Spacing,
    /// Scenes run.
    pub scenes: usize,
    /// Mean per-object error of the objects alone in their region, tiles (`None` if none was).
    pub separate_error_tiles: Option<f64>,
    /// Share of all objects whose region's estimate is within 0.5 tile of their centre.
    pub found_share: f64,
    /// Share of objects sharing their region with another.
    pub merged_share: f64,
    /// Mean error of a merged region's estimate from its cells' centre, tiles.
    pub merged_error_tiles: Option<f64>,
    /// Mean error of the mean of a merged object's own agents from its centre, tiles.
    pub merged_own_agents_error_tiles: Option<f64>,
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// `scenes` scenes of `count` objects with `spacing` on a `size x size` board, scored; scenes
/// that do not fit are redrawn up to `10 * scenes` times in all.
pub fn several_point(
    model: &NcaModel,
    size: usize,
    count: usize,
    spacing: Spacing,
    scenes: usize,
    steps: usize,
    rng: &mut dyn RngCore,
) -> Result<SeveralPoint, InferenceError> {
    let mut results: Vec<ObjectResult> = Vec::new();
    let mut run = 0;
    for _ in 0..scenes.saturating_mul(10) {
        if run == scenes {
            break;
        }
        let Some(scene) = place_objects(size, count, spacing, rng) else { continue };
        results.extend(run_scene(model, &scene, steps, rng)?.objects);
        run += 1;
    }
    let separate: Vec<f64> = results.iter().filter(|o| !o.merged).map(|o| o.error_tiles).collect();
    let merged: Vec<&ObjectResult> = results.iter().filter(|o| o.merged).collect();
    let total = results.len().max(1) as f64;
    Ok(SeveralPoint {
        size,
        count,
        spacing,
        scenes: run,
        separate_error_tiles: mean(&separate),
        found_share: results.iter().filter(|o| o.error_tiles <= 0.5).count() as f64 / total,
        merged_share: merged.len() as f64 / total,
        merged_error_tiles: mean(&merged.iter().filter_map(|o| o.merged_error_tiles).collect::<Vec<_>>()),
        merged_own_agents_error_tiles: mean(&merged.iter().map(|o| o.own_agents_error_tiles).collect::<Vec<_>>()),
    })
}

/// One estimate per contact region of each scored sample of a data set, and how the set's one
/// true centre per sample fares against them (`ncasense eval`'s `"objects"`). The data-set
/// format carries one centre per sample, so what is scored is that centre against the nearest
/// region's estimate: the per-object error, and found (within [`DatasetObjects::found_within`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetObjects {
    /// Per scored sample, one estimate per connected contact region (the model's unit).
    pub objects: Vec<Vec<[f32; 2]>>,
    /// Mean regions per sample.
    pub mean_regions: f64,
    /// Distance of each sample's centre from the nearest region's estimate, over the samples
    /// with contact.
    pub nearest_error: Summary,
    /// Share of all scored samples with a region's estimate within `found_within`.
    pub found_share: f64,
    /// Found means within this distance: 0.5 tile (relative variant) or half the pitch, mm.
    pub found_within: f64,
}

/// Whether `eval` scores `model` per contact region on a `rows x cols` board: the relative
/// variant (as `infer` prints its `"objects"`), or any board bigger than the paper's 4x4.
pub fn scores_regions(model: &NcaModel, rows: usize, cols: usize) -> bool {
    model.config.variant == ncasense_agent::Variant::Relative || rows * cols > 16
}

/// [`DatasetObjects`] of the samples `indices` of `set` (indices past its end are left out;
/// each run `steps` steps at the model's fire rate, masks from `seed`).
pub fn dataset_objects(
    model: &NcaModel,
    set: &TrainingData,
    indices: &[usize],
    steps: usize,
    seed: u64,
) -> Result<DatasetObjects, InferenceError> {
    let (rows, cols) = (set.rows, set.cols);
    let cells = set.cells();
    let inference = Inference::new(model, rows, cols)?;
    let indices: Vec<usize> = indices.iter().copied().filter(|&i| i < set.len()).collect();
    let n = indices.len();
    let readings: Vec<&[f32]> = indices.iter().map(|&i| &set.readings[i * cells..(i + 1) * cells]).collect();
    let targets: Vec<[f32; 2]> = indices.iter().map(|&i| set.targets[i]).collect();
    let estimates = inference.run(&readings, &RunOptions { steps: Some(steps.max(1)), fire_rate: None, seed })?;
    let objects: Vec<Vec<[f32; 2]>> =
        estimates.iter().zip(&readings).map(|(e, r)| object_estimates(model, r, &e.agents, rows, cols)).collect();
    let found_within =
        if model.config.variant == ncasense_agent::Variant::Relative { 0.5 } else { model.config.pitch as f64 / 2.0 };
    let nearest: Vec<f64> = objects
        .iter()
        .zip(&targets)
        .filter_map(|(o, &t)| o.iter().map(|&p| dist(p, t)).min_by(f64::total_cmp))
        .collect();
    let found = nearest.iter().filter(|&&d| d <= found_within).count();
    Ok(DatasetObjects {
        mean_regions: objects.iter().map(Vec::len).sum::<usize>() as f64 / n.max(1) as f64,
        nearest_error: Summary::of(&nearest),
        found_share: found as f64 / n.max(1) as f64,
        found_within,
        objects,
    })
}

/// One board of the report's figure: its objects, regions and estimates (tiles).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneFigure {
    /// Board side.
    pub size: usize,
    /// Each object's cells (row, col).
    pub objects: Vec<Vec<(usize, usize)>>,
    /// Each object's true centre.
    pub centres: Vec<[f32; 2]>,
    /// Each contact region's cells (row-major indices).
    pub regions: Vec<Vec<usize>>,
    /// Each region's estimate.
    pub estimates: Vec<[f32; 2]>,
}

/// The reproduction's "Several objects" section: [`several_point`] for 2 to 5 objects, three
/// cells apart, one cell apart and touching, on 20x20 boards, and one board for the figure.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SeveralObjects {
    /// NCA steps per scene.
    pub steps: usize,
    /// The points, by spacing then count.
    pub points: Vec<SeveralPoint>,
    /// One board of four objects one cell apart.
    pub figure: Option<SceneFigure>,
    /// Seconds the section took.
    pub seconds: f64,
}

/// The section for `model` (relative variant): `scenes` scenes per point, the model's mean
/// step count, masks and placements from `seed`.
pub fn several_section(model: &NcaModel, scenes: usize, seed: u64) -> Result<SeveralObjects, InferenceError> {
    let started = std::time::Instant::now();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let steps = (model.config.steps.min + model.config.steps.max) / 2;
    let mut points = Vec::new();
    for spacing in [Spacing::Apart { gap: 3 }, Spacing::Apart { gap: 1 }, Spacing::Touching] {
        for count in 2..=5 {
            points.push(several_point(model, 20, count, spacing, scenes, steps, &mut rng)?);
        }
    }
    let figure = match place_objects(20, 4, Spacing::Apart { gap: 1 }, &mut rng) {
        Some(scene) => {
            let n = scene.size;
            let mut reading = vec![0.0f32; n * n];
            scene.objects.iter().flat_map(|o| &o.cells).for_each(|&(r, c)| reading[r * n + c] = 1.0);
            let inference = Inference::new(model, n, n)?;
            let fire = model.config.fire_rate.clamp(0.0, 1.0);
            let e = region_estimates(model, &inference, &reading, steps, fire, &mut rng)?;
            Some(SceneFigure {
                size: n,
                objects: scene.objects.iter().map(|o| o.cells.clone()).collect(),
                centres: scene.objects.iter().map(|o| o.centre).collect(),
                regions: e.regions,
                estimates: e.estimates,
            })
        }
        None => None,
    };
    Ok(SeveralObjects { steps, points, figure, seconds: started.elapsed().as_secs_f64() })
}

/// The points as a Markdown table.
pub fn markdown_table(points: &[SeveralPoint]) -> String {
    let f = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.3}"));
    let mut s = String::from(
        "| board | objects | spacing | scenes | error, separate (tiles) | found (<= 0.5 tile) | merged | merged: region vs union centre | merged: own agents vs own centre |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for p in points {
        s.push_str(&format!(
            "| {n}x{n} | {} | {} | {} | {} | {:.0} % | {:.0} % | {} | {} |\n",
            p.count,
            p.spacing.name(),
            p.scenes,
            f(p.separate_error_tiles),
            100.0 * p.found_share,
            100.0 * p.merged_share,
            f(p.merged_error_tiles),
            f(p.merged_own_agents_error_tiles),
            n = p.size
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use ncasense_model::NcaConfig;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn placements_keep_their_spacing() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..20 {
            let s = place_objects(20, 4, Spacing::Apart { gap: 2 }, &mut rng).unwrap();
            for (i, a) in s.objects.iter().enumerate() {
                for b in &s.objects[i + 1..] {
                    assert!(distance(&a.cells, &b.cells) > 2);
                }
            }
            let t = place_objects(20, 3, Spacing::Touching, &mut rng).unwrap();
            for (i, a) in t.objects.iter().enumerate().skip(1) {
                assert!(t.objects[..i].iter().any(|b| distance(&a.cells, &b.cells) == 1));
                assert!(t.objects[..i].iter().all(|b| distance(&a.cells, &b.cells) >= 1));
            }
        }
        assert_eq!(place_objects(4, 5, Spacing::Apart { gap: 3 }, &mut rng), None, "five do not fit on 4x4");
    }

    /// Objects far apart are independent for the relative variant: each region's estimate is
    /// the one the object gets alone on the board.
    #[test]
    fn separate_objects_get_their_single_object_estimate() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut model = NcaModel::random(NcaConfig::paper_relative(), 0.2, &mut rng);
        model.config.fire_rate = 1.0; // no random masks: runs comparable
        let scene = place_objects(20, 3, Spacing::Apart { gap: 2 }, &mut rng).unwrap();
        let together = run_scene(&model, &scene, 10, &mut rng).unwrap();
        assert_eq!(together.estimates.len(), 3);
        assert!(together.objects.iter().all(|o| !o.merged && o.merged_error_tiles.is_none()));
        for (o, r) in scene.objects.iter().zip(&together.objects) {
            let alone = Scene { size: 20, objects: vec![o.clone()] };
            let a = run_scene(&model, &alone, 10, &mut rng).unwrap();
            assert!((a.objects[0].error_tiles - r.error_tiles).abs() < 1e-4, "{a:?} vs {r:?}");
        }
        let mut reading = vec![0.0f32; 400];
        for o in &scene.objects {
            o.cells.iter().for_each(|&(r, c)| reading[r * 20 + c] = 1.0);
        }
        let inference = Inference::new(&model, 20, 20).unwrap();
        let state = inference.run_masked(&reading, 10, |_, _, _| true).unwrap();
        let agents = inference.estimate(&state, 10).agents;
        let objects = object_estimates(&model, &reading, &agents, 20, 20);
        assert_eq!(objects.len(), 3);
        for (o, r) in scene.objects.iter().zip(&together.objects) {
            let e = objects.iter().map(|p| dist(*p, o.centre)).fold(f64::INFINITY, f64::min);
            assert!((e - r.error_tiles).abs() < 1e-4, "{e} vs {r:?}");
        }
        let touching = place_objects(20, 2, Spacing::Touching, &mut rng).unwrap();
        let t = run_scene(&model, &touching, 10, &mut rng).unwrap();
        assert_eq!(t.estimates.len(), 1, "touching objects form one region");
        assert!(t.objects.iter().all(|o| o.merged && o.merged_error_tiles.is_some()));
        let p = several_point(&model, 20, 2, Spacing::Touching, 3, 10, &mut rng).unwrap();
        assert_eq!((p.scenes, p.merged_share, p.separate_error_tiles), (3, 1.0, None));
        let table = markdown_table(&[p]);
        assert!(table.lines().nth(2).unwrap().starts_with("| 20x20 | 2 | touching | 3 | - |"), "{table}");
    }

    /// `eval`'s per-region figures: each sample's regions, its centre against the nearest one.
    #[test]
    fn a_data_set_is_scored_per_contact_region() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut model = NcaModel::random(NcaConfig::paper_relative(), 0.2, &mut rng);
        model.config.fire_rate = 1.0;
        // 8x8, two samples: two separate contacts, then one contact; no contact in a third.
        let mut readings = vec![0.0f32; 3 * 64];
        for k in [0usize, 1, 9, 54, 63] {
            readings[k] = 1.0;
        }
        readings[64 + 27] = 1.0;
        let targets = vec![[-3.0, -3.0], [0.0, 0.0], [1.0, 1.0]];
        let set = TrainingData::new(8, 8, readings, targets).unwrap();
        let d = dataset_objects(&model, &set, &(0..10).collect::<Vec<_>>(), 5, 1).unwrap();
        assert_eq!(d.objects.iter().map(Vec::len).collect::<Vec<_>>(), [2, 1, 0]);
        assert_eq!((d.mean_regions, d.found_within, d.nearest_error.n), (1.0, 0.5, 2));
        // The same as running the sample alone and taking the nearest region.
        let inference = Inference::new(&model, 8, 8).unwrap();
        let state = inference.run_masked(&set.readings[..64], 5, |_, _, _| true).unwrap();
        let agents = inference.estimate(&state, 5).agents;
        let alone = object_estimates(&model, &set.readings[..64], &agents, 8, 8);
        assert_eq!(alone, d.objects[0]);
        let nearest = alone.iter().map(|&p| dist(p, [-3.0, -3.0])).fold(f64::INFINITY, f64::min);
        let one = dist(d.objects[1][0], [0.0, 0.0]);
        assert!((d.nearest_error.mean - (nearest + one) / 2.0).abs() < 1e-9, "{d:?}");
        let found = [nearest, one].iter().filter(|&&e| e <= 0.5).count() as f64 / 3.0;
        assert_eq!(d.found_share, found);
        assert!(
            scores_regions(&model, 4, 4)
                && !scores_regions(&NcaModel::random(NcaConfig::paper_absolute(), 0.1, &mut rng), 4, 4)
        );
        let ev = super::super::evaluate::evaluate(&model, &set, None, &Default::default()).unwrap();
        let json = serde_json::to_value(&ev).unwrap();
        assert_eq!(json["objects"].as_array().map(Vec::len), Some(3), "{json}");
        assert!(ev.to_text().contains("per contact region: 1.00 regions per sample"), "{}", ev.to_text());
    }
}

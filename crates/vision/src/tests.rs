//! End-to-end tests of the vision chain on rendered photos with exact truth.

use super::render::{render, PinholeCamera, Scene, SceneObject};
use super::*;
use image::RgbImage;

const W: u32 = 640;
const H: u32 = 480;

/// The tested cameras: top-down, tilted 20°, tilted 30° from the other side with an offset target.
fn cameras() -> Vec<PinholeCamera> {
    vec![
        PinholeCamera::orbit(W, H, 900.0, 520.0, 0.0, 0.0, [0.0, 0.0]),
        PinholeCamera::orbit(W, H, 880.0, 500.0, 20.0, 30.0, [4.0, -6.0]),
        PinholeCamera::orbit(W, H, 820.0, 480.0, 30.0, 215.0, [-8.0, 5.0]),
    ]
}

/// Object poses (centre x, y in mm, rotation in degrees) across the board.
const POSES: [([f64; 2], f64); 3] = [([0.0, 0.0], 0.0), ([-36.0, 24.0], 37.0), ([31.0, -33.0], 121.0)];

/// The footprint moved so that its own area centroid is at the origin.
fn centred(f: &Footprint) -> Footprint {
    let (_, c) = f.area_centroid();
    f.placed([-c[0], -c[1]], 0.0)
}

fn scene_with(camera: PinholeCamera, objects: Vec<Footprint>, seed: u64) -> Scene {
    let mut s = Scene::kit(camera);
    s.seed = seed;
    let colours = [[235, 205, 70], [240, 240, 235], [250, 150, 60]];
    s.objects = objects
        .into_iter()
        .enumerate()
        .map(|(i, footprint)| SceneObject { footprint, colour: colours[(i + seed as usize) % 3] })
        .collect();
    s
}

/// The markers' true pixel centres, checked to be well inside the image.
fn true_marker_pixels(scene: &Scene) -> Vec<[f64; 2]> {
    let h = scene.camera.board_to_image().unwrap();
    let half = scene.marker_side_mm / 2.0 + 2.0;
    for m in &scene.markers {
        for d in [[-half, -half], [half, -half], [half, half], [-half, half]] {
            let p = h.apply([m[0] + d[0], m[1] + d[1]]).unwrap();
            assert!(
                p[0] > 3.0 && p[1] > 3.0 && p[0] < W as f64 - 4.0 && p[1] < H as f64 - 4.0,
                "marker out of view: {p:?}"
            );
        }
    }
    scene.markers.iter().map(|m| h.apply(*m).unwrap()).collect()
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

struct Measured {
    detected: Location,
    given: Location,
    registration: Registration,
}

/// Locates the object with detected markers and with the true marker pixels given.
fn measure(scene: &Scene, img: &RgbImage, opts: &LocateOptions) -> Measured {
    let (reg, markers) = detect_markers(img, &scene.markers, &MarkerOptions::default()).unwrap();
    assert_eq!(markers.len(), 4);
    let detected = locate(img, &reg, opts).unwrap();
    let mut given_reg = Registration::from_points(&true_marker_pixels(scene), &scene.markers).unwrap();
    assert_eq!(mark_markers_at_points(img, &mut given_reg, &MarkerOptions::default()), 4);
    let given = locate(img, &given_reg, opts).unwrap();
    Measured { detected, given, registration: reg }
}

fn check_object(name: &str, shape: Footprint, object_index: usize) {
    let cams = cameras();
    let mut worst = 0.0f64;
    for (k, (pos, angle)) in POSES.iter().enumerate() {
        let cam = cams[(k + object_index) % cams.len()];
        let placed = centred(&shape).placed(*pos, *angle);
        let (area, truth) = placed.area_centroid();
        let scene = scene_with(cam, vec![placed], (object_index * 7 + k) as u64);
        let img = render(&scene).unwrap();
        let opts = LocateOptions { expect_area_mm2: Some(area), ..LocateOptions::default() };
        let m = measure(&scene, &img, &opts);
        for (mode, loc) in [("detected markers", &m.detected), ("given points", &m.given)] {
            let err = dist(loc.centre_mm, truth);
            worst = worst.max(err);
            assert!(
                err < 0.5,
                "{name} pose {k} ({mode}): centre {:?} vs truth {truth:?}: {err:.3} mm (registration rms {:.3} px)",
                loc.centre_mm,
                m.registration.rms_error_px
            );
            assert!((loc.area_mm2 / area - 1.0).abs() < 0.03, "{name} pose {k}: area {} vs {area}", loc.area_mm2);
            assert!(loc.confident, "{name} pose {k} ({mode}): flags {:?}", loc.flags);
        }
    }
    eprintln!("{name}: worst centre error {worst:.3} mm");
}

#[test]
fn disc_a() {
    check_object("A", Footprint::kit_object('A').unwrap(), 0);
}

#[test]
fn square_b() {
    check_object("B", Footprint::kit_object('B').unwrap(), 1);
}

#[test]
fn hexagon_h() {
    check_object("H", Footprint::kit_object('H').unwrap(), 2);
}

#[test]
fn tetrominoes_j_l_s() {
    for (i, n) in ['J', 'L', 'S'].into_iter().enumerate() {
        check_object(&n.to_string(), Footprint::kit_object(n).unwrap(), 3 + i);
    }
}

#[test]
fn tetrominoes_t_z_and_pentomino_x() {
    for (i, n) in ['T', 'Z', 'X'].into_iter().enumerate() {
        check_object(&n.to_string(), Footprint::kit_object(n).unwrap(), 6 + i);
    }
}

#[test]
fn concentric_ring_keeps_its_hole() {
    check_object("ring", Footprint::ring(37.5, 18.75, [0.0, 0.0]), 9);
}

#[test]
fn off_centre_hole_is_not_filled_and_moves_the_centroid() {
    let ring = Footprint::ring(37.5, 18.75, [12.0, 0.0]);
    for (k, cam) in cameras().into_iter().enumerate() {
        let placed = ring.placed([-10.0 + 10.0 * k as f64, 8.0], 60.0 * k as f64 + 15.0);
        let (area, truth) = placed.area_centroid();
        let outer_centre = placed.without_holes().area_centroid().1;
        assert!(dist(truth, outer_centre) > 3.9, "the test needs a hole that moves the centroid");
        let scene = scene_with(cam, vec![placed.clone()], 40 + k as u64);
        let img = render(&scene).unwrap();
        let m = measure(&scene, &img, &LocateOptions::default());
        for loc in [&m.detected, &m.given] {
            assert!(dist(loc.centre_mm, truth) < 0.5, "cam {k}: {:?} vs {truth:?}", loc.centre_mm);
            assert!((loc.area_mm2 / area - 1.0).abs() < 0.03, "cam {k}: area {} vs {area}", loc.area_mm2);
        }
        // Filling on request gives the outer disc instead.
        let mut opts = LocateOptions::default();
        opts.segment.fill_holes = true;
        let (reg, _) = detect_markers(&img, &scene.markers, &MarkerOptions::default()).unwrap();
        let filled = locate(&img, &reg, &opts).unwrap();
        assert!(filled.holes_filled);
        assert!(dist(filled.centre_mm, outer_centre) < 0.5, "filled: {:?} vs {outer_centre:?}", filled.centre_mm);
        let disc_area = placed.without_holes().area_centroid().0;
        assert!((filled.area_mm2 / disc_area - 1.0).abs() < 0.03);
    }
}

#[test]
fn perspective_correction_beats_the_mapped_image_centroid() {
    // A strongly tilted camera: the image centroid mapped as a point is pulled toward the camera.
    let cam = PinholeCamera::orbit(W, H, 700.0, 420.0, 40.0, 90.0, [0.0, 0.0]);
    let placed = Footprint::kit_object('B').unwrap().placed([0.0, 0.0], 10.0);
    let (_, truth) = placed.area_centroid();
    let scene = scene_with(cam, vec![placed], 77);
    let img = render(&scene).unwrap();
    let reg = Registration::from_points(&true_marker_pixels(&scene), &scene.markers).unwrap();
    let loc = locate(&img, &reg, &LocateOptions::default()).unwrap();
    let (good, naive) = (dist(loc.centre_mm, truth), dist(loc.naive_centre_mm, truth));
    eprintln!("tilt 40°: perspective-correct error {good:.3} mm, naive mapped centroid {naive:.3} mm");
    assert!(good < 0.5 && naive > 4.0 * good && naive > 0.5, "correct {good}, naive {naive}");
}

#[test]
fn flags_border_second_object_and_area() {
    let cam = cameras()[1];
    // Two similar objects: several large regions.
    let a = Footprint::kit_object('A').unwrap().placed([-40.0, 0.0], 0.0);
    let h = Footprint::kit_object('H').unwrap().placed([40.0, 10.0], 0.0);
    let scene = scene_with(cam, vec![a.clone(), h], 5);
    let img = render(&scene).unwrap();
    let (reg, _) = detect_markers(&img, &scene.markers, &MarkerOptions::default()).unwrap();
    let loc = locate(&img, &reg, &LocateOptions { expect_area_mm2: Some(1000.0), ..LocateOptions::default() }).unwrap();
    assert!(loc.flags.several_large_regions && loc.flags.area_off_expected && !loc.confident, "{:?}", loc.flags);
    assert_eq!(loc.regions, 2);
    // The disc is the larger one.
    assert!(dist(loc.centre_mm, a.area_centroid().1) < 0.5);
    // Cut the photo so that the disc touches its left edge.
    let scene = scene_with(cam, vec![a.clone()], 6);
    let img = render(&scene).unwrap();
    let given = true_marker_pixels(&scene);
    let disc_px = scene.camera.board_to_image().unwrap().apply(a.area_centroid().1).unwrap();
    let x0 = disc_px[0].round() as u32 - 20;
    let cropped = image::imageops::crop_imm(&img, x0, 0, W - x0, H).to_image();
    let shifted: Vec<[f64; 2]> = given.iter().map(|p| [p[0] - x0 as f64, p[1]]).collect();
    let reg = Registration::from_points(&shifted, &scene.markers).unwrap();
    let loc = locate(&cropped, &reg, &LocateOptions::default()).unwrap();
    assert!(loc.flags.touches_border && !loc.confident, "{:?}", loc.flags);
}

#[test]
fn no_object_and_bad_points_are_errors_not_centres() {
    let cam = cameras()[0];
    let scene = scene_with(cam, vec![], 9);
    let img = render(&scene).unwrap();
    // Markers only: they are excluded, nothing else is bright.
    let (reg, _) = detect_markers(&img, &scene.markers, &MarkerOptions::default()).unwrap();
    let err = locate(&img, &reg, &LocateOptions::default()).unwrap_err();
    assert!(matches!(err, VisionError::NoObject { .. }), "{err}");
    // No markers, points given: only the faint coils, too little contrast for an object.
    let mut bare = scene_with(cam, vec![], 10);
    let given = true_marker_pixels(&bare);
    bare.markers.clear();
    let img = render(&bare).unwrap();
    let reg = Registration::from_points(&given, &scene.markers).unwrap();
    let err = locate(&img, &reg, &LocateOptions::default()).unwrap_err();
    assert!(matches!(err, VisionError::NoContrast { .. }), "{err}");
    // And no markers to detect.
    let err = detect_markers(&img, &scene.markers, &MarkerOptions::default()).unwrap_err();
    assert!(matches!(err, VisionError::MarkersNotFound { found: 0, expected: 4 }), "{err}");
    // Collinear board points.
    let line = [[-95.0, -95.0], [0.0, 0.0], [95.0, 95.0], [-95.0, 95.0]];
    let err = Registration::from_points(&given, &line).unwrap_err();
    assert!(matches!(err, VisionError::DegeneratePoints { which: "board", .. }), "{err}");
}

#[test]
fn coloured_object_on_a_grey_board_with_the_chroma_channel() {
    let cam = cameras()[2];
    let placed = Footprint::kit_object('T').unwrap().placed([5.0, 10.0], 200.0);
    let (_, truth) = placed.area_centroid();
    let mut scene = scene_with(cam, vec![placed], 12);
    scene.board_colour = [120, 120, 118];
    scene.coil_colour = Some([128, 126, 124]);
    scene.table_colour = [90, 90, 90];
    scene.objects[0].colour = [200, 60, 50];
    let img = render(&scene).unwrap();
    let (reg, _) = detect_markers(&img, &scene.markers, &MarkerOptions::default()).unwrap();
    let mut opts = LocateOptions::default();
    opts.segment.channel = Channel::Chroma;
    let loc = locate(&img, &reg, &opts).unwrap();
    assert!(dist(loc.centre_mm, truth) < 0.5, "{:?} vs {truth:?}", loc.centre_mm);
}

#[test]
fn label_writes_the_kit_csv_for_each_placement() {
    let root = std::env::temp_dir().join(format!("ncasense-vision-label-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let cam = cameras()[1];
    let mut truths = Vec::new();
    for (i, (name, pos)) in [("A", [10.0, -20.0]), ("L", [-25.0, 15.0])].into_iter().enumerate() {
        // Kit layout: the 4th character from the end of the folder path names the object.
        let folder = root.join(format!("{name}_00{i}"));
        std::fs::create_dir_all(&folder).unwrap();
        let placed = centred(&Footprint::kit_object(name.chars().next().unwrap()).unwrap()).placed(pos, 20.0);
        truths.push((folder.clone(), placed.area_centroid().1));
        let file = if i == 0 { "photo.png" } else { "photo.jpg" };
        render(&scene_with(cam, vec![placed], 20 + i as u64)).unwrap().save(folder.join(file)).unwrap();
    }
    let empty = root.join("Z_009");
    std::fs::create_dir_all(&empty).unwrap();
    std::fs::write(empty.join("photo.png"), b"broken").unwrap();
    let overlays = root.join("overlays");
    let opts = LabelOptions {
        board_points: Scene::kit(cam).markers,
        pixel_points: None,
        markers: MarkerOptions::default(),
        locate: LocateOptions::default(),
        image_name: None,
        overwrite: false,
        strict: false,
        overlay_dir: Some(overlays.clone()),
    };
    let out = label_folder(&root, &opts).unwrap();
    assert_eq!(out.len(), 3);
    for (folder, truth) in &truths {
        let o = out.iter().find(|o| &o.folder == folder).unwrap();
        assert_eq!(o.status, LabelStatus::Written, "{:?}", o.error);
        let text = std::fs::read_to_string(folder.join(CENTRE_CSV)).unwrap();
        let vals: Vec<f64> = text.lines().skip(1).map(|l| l.split(',').nth(1).unwrap().parse().unwrap()).collect();
        assert_eq!(text.lines().next(), Some(",CAMERA"));
        assert!(dist([vals[0], vals[1]], *truth) < 0.5, "{vals:?} vs {truth:?}");
        assert!(o.overlay.as_ref().unwrap().exists());
    }
    let bad = out.iter().find(|o| o.folder == empty).unwrap();
    assert_eq!(bad.status, LabelStatus::Failed);
    assert!(bad.error.as_ref().unwrap().contains("photo.png"), "{:?}", bad.error);
    assert!(!empty.join(CENTRE_CSV).exists());
    // A second run skips what is written; overlays are not taken for placements.
    let again = label_folder(&root, &opts).unwrap();
    assert_eq!(again.len(), 3);
    assert_eq!(again.iter().filter(|o| o.status == LabelStatus::Skipped).count(), 2);
    std::fs::remove_dir_all(&root).unwrap();
}

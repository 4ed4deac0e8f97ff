//! `ncasense vision`: render a photo with known truth, locate it, label a folder, refuse bad input.

mod common;

use std::path::Path;

use common::{ncasense, temp_dir};

fn render(path: &Path, object: &str, at: &str) -> serde_json::Value {
    let (ok, out, err) = ncasense(&[
        "vision",
        "render",
        path.to_str().unwrap(),
        "--object",
        object,
        &format!("--at={at}"),
        "--angle",
        "25",
    ]);
    assert!(ok, "{err}");
    serde_json::from_str(&out).unwrap()
}

fn centre(v: &serde_json::Value) -> [f64; 2] {
    [v["centre_mm"][0].as_f64().unwrap(), v["centre_mm"][1].as_f64().unwrap()]
}

#[test]
fn locate_with_detected_markers_and_with_given_pixels() {
    let dir = temp_dir("locate");
    let photo = dir.join("photo.png");
    let truth = render(&photo, "T", "12,-18");
    let overlay = dir.join("overlay.png");
    let (ok, out, err) = ncasense(&[
        "vision",
        "locate",
        photo.to_str().unwrap(),
        "--board-points",
        "kit-markers",
        "--expect-area",
        "2500",
        "--overlay",
        overlay.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let (c, t) = (centre(&v), centre(&truth));
    assert!((c[0] - t[0]).hypot(c[1] - t[1]) < 0.5, "{c:?} vs {t:?}");
    assert_eq!(v["confident"], true);
    assert!(overlay.exists());
    // The same with the truth's pixel points given by hand.
    let (ok, out, err) = ncasense(&[
        "vision",
        "locate",
        photo.to_str().unwrap(),
        "--board-points",
        truth["board_points"].as_str().unwrap(),
        "--pixel-points",
        truth["pixel_points"].as_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let c = centre(&serde_json::from_str(&out).unwrap());
    assert!((c[0] - t[0]).hypot(c[1] - t[1]) < 0.5, "{c:?} vs {t:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_input_gives_clear_errors() {
    let dir = temp_dir("bad");
    let photo = dir.join("photo.png");
    render(&photo, "A", "0,0");
    let (ok, _, err) =
        ncasense(&["vision", "locate", photo.to_str().unwrap(), "--board-points", "-95,-95;0,0;95,95;-95,95"]);
    assert!(!ok && err.contains("degenerate board points") && err.contains("collinear"), "{err}");
    let junk = dir.join("junk.png");
    std::fs::write(&junk, b"nope").unwrap();
    let (ok, _, err) = ncasense(&["vision", "locate", junk.to_str().unwrap(), "--board-points", "kit-markers"]);
    assert!(!ok && err.contains("junk.png"), "{err}");
    let (ok, _, err) = ncasense(&["vision", "locate", photo.to_str().unwrap(), "--board-points", "1,2;3,4;5"]);
    assert!(!ok && err.contains("point 3"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn label_writes_center_of_mass_estimate_csv() {
    let dir = temp_dir("label");
    let folder = dir.join("session").join("H_012");
    std::fs::create_dir_all(&folder).unwrap();
    let truth = centre(&render(&folder.join("photo.png"), "H", "-30,20"));
    let (ok, out, err) = ncasense(&["vision", "label", dir.to_str().unwrap(), "--board-points", "kit-markers"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["written"], 1);
    let text = std::fs::read_to_string(folder.join("center_of_mass_estimate.csv")).unwrap();
    let vals: Vec<f64> = text.lines().skip(1).map(|l| l.split(',').nth(1).unwrap().parse().unwrap()).collect();
    assert!((vals[0] - truth[0]).hypot(vals[1] - truth[1]) < 0.5, "{vals:?} vs {truth:?}");
    // A folder whose photo cannot be read makes the run fail, naming it.
    let bad = dir.join("session").join("A_001");
    std::fs::create_dir_all(&bad).unwrap();
    std::fs::write(bad.join("photo.jpg"), b"nope").unwrap();
    let (ok, _, err) = ncasense(&["vision", "label", dir.to_str().unwrap(), "--board-points", "kit-markers"]);
    assert!(!ok && err.contains("A_001") && err.contains("1 of 2"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

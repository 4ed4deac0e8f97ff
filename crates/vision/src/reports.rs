//! What the camera tool reports, as serializable records: one located photo
//! ([`LocateReport`]), a labelled folder ([`LabelSummary`]), and a synthetic kit photo with its
//! exact truth ([`render_kit_photo`], [`RenderReport`]).

use std::path::Path;

use image::RgbImage;
use serde::Serialize;

use crate::homography::Registration;
use crate::label::{LabelOutcome, LabelStatus, PhotoResult};
use crate::locate::{ConfidenceFlags, Location};
use crate::markers::DetectedMarker;
use crate::render::{render, PinholeCamera, Scene, SceneObject};
use crate::shapes::Footprint;
use crate::VisionError;

/// The colour of a rendered kit object (a bright yellow print).
pub const KIT_OBJECT_COLOUR: [u8; 3] = [235, 205, 70];

/// One photo located: the centre, area and flags up front, then the full location,
/// registration and detected markers.
#[derive(Debug, Clone, Serialize)]
pub struct LocateReport<'a> {
    /// The photo.
    pub image: &'a Path,
    /// Centre of the contact face, board mm.
    pub centre_mm: [f64; 2],
    /// Its area, mm².
    pub area_mm2: f64,
    /// No confidence flag raised.
    pub confident: bool,
    /// The confidence flags.
    pub flags: ConfidenceFlags,
    /// Everything measured about the region.
    pub location: &'a Location,
    /// The image-to-board mapping and its fit.
    pub registration: &'a Registration,
    /// The detected markers (empty when pixel points were given).
    pub markers: &'a [DetectedMarker],
    /// The overlay written, if any.
    pub overlay: Option<&'a Path>,
}

impl<'a> LocateReport<'a> {
    /// The report of `result`, measured from the photo `image`, with its `overlay` file.
    pub fn new(image: &'a Path, result: &'a PhotoResult, overlay: Option<&'a Path>) -> Self {
        let l = &result.location;
        LocateReport {
            image,
            centre_mm: l.centre_mm,
            area_mm2: l.area_mm2,
            confident: l.confident,
            flags: l.flags,
            location: l,
            registration: &result.registration,
            markers: &result.markers,
            overlay,
        }
    }
}

/// The counts of a labelled folder, with every placement's outcome.
#[derive(Debug, Clone, Serialize)]
pub struct LabelSummary<'a> {
    /// Centres written.
    pub written: usize,
    /// Of those, centres written with a confidence flag raised.
    pub written_flagged: usize,
    /// Placements whose CSV existed and was kept.
    pub skipped_existing: usize,
    /// Placements that could not be labelled.
    pub failed: usize,
    /// Every placement's outcome.
    pub placements: &'a [LabelOutcome],
}

impl<'a> LabelSummary<'a> {
    /// Count `outcomes`.
    pub fn of(outcomes: &'a [LabelOutcome]) -> Self {
        let count = |s: LabelStatus| outcomes.iter().filter(|o| o.status == s).count();
        let written_flagged = outcomes
            .iter()
            .filter(|o| o.status == LabelStatus::Written && o.flags.is_some_and(|f| !f.confident()))
            .count();
        LabelSummary {
            written: count(LabelStatus::Written),
            written_flagged,
            skipped_existing: count(LabelStatus::Skipped),
            failed: count(LabelStatus::Failed),
            placements: outcomes,
        }
    }

    /// The placements that failed.
    pub fn failures(&self) -> impl Iterator<Item = &'a LabelOutcome> {
        self.placements.iter().filter(|o| o.status == LabelStatus::Failed)
    }
}

/// The exact truth of a rendered photo.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PhotoTruth {
    /// The placed object's area centroid, board mm.
    pub centre_mm: [f64; 2],
    /// Its area, mm².
    pub area_mm2: f64,
    /// The markers' centres, board mm, as `x,y;x,y;...` (3 decimals; a `--board-points` value).
    pub board_points: String,
    /// The markers' centres in pixels, same order and form (a `--pixel-points` value).
    pub pixel_points: String,
    /// Every marker lies wholly inside the image (one pixel from its border).
    pub markers_in_view: bool,
}

/// A rendered kit photo with its truth.
#[derive(Debug, Clone)]
pub struct KitPhoto {
    /// The photo.
    pub image: RgbImage,
    /// What it shows.
    pub truth: PhotoTruth,
    /// Every marker centre projects into the image plane (in front of the camera).
    pub markers_projected: bool,
}

impl KitPhoto {
    /// Whether every marker can be found in the photo (projected and wholly in view).
    pub fn markers_usable(&self) -> bool {
        self.truth.markers_in_view && self.markers_projected
    }
}

/// Points as `x,y;x,y;...` with 3 decimals.
fn point_list(points: &[[f64; 2]]) -> String {
    points.iter().map(|p| format!("{:.3},{:.3}", p[0], p[1])).collect::<Vec<_>>().join(";")
}

/// Render `footprint` with its own area centroid moved to `at_mm` and rotated by `angle_deg`,
/// on the kit board ([`Scene::kit`]) seen by `camera`, with noise from `seed`.
pub fn render_kit_photo(
    footprint: &Footprint,
    at_mm: [f64; 2],
    angle_deg: f64,
    camera: PinholeCamera,
    seed: u64,
) -> Result<KitPhoto, VisionError> {
    let (_, c) = footprint.area_centroid();
    let placed = footprint.placed([-c[0], -c[1]], 0.0).placed(at_mm, angle_deg);
    let (area_mm2, centre_mm) = placed.area_centroid();
    let mut scene = Scene::kit(camera);
    scene.seed = seed;
    scene.objects.push(SceneObject { footprint: placed, colour: KIT_OBJECT_COLOUR });
    let image = render(&scene)?;
    let h = camera.board_to_image()?;
    let markers_px: Vec<[f64; 2]> = scene.markers.iter().filter_map(|m| h.apply(*m)).collect();
    let half = scene.marker_side_mm / 2.0;
    let (w, ht) = (camera.width as f64, camera.height as f64);
    let in_view =
        |p: Option<[f64; 2]>| p.is_some_and(|p| p[0] >= 1.0 && p[1] >= 1.0 && p[0] <= w - 2.0 && p[1] <= ht - 2.0);
    let markers_in_view = scene.markers.iter().all(|m| {
        [[-half, -half], [half, -half], [half, half], [-half, half]]
            .iter()
            .all(|d| in_view(h.apply([m[0] + d[0], m[1] + d[1]])))
    });
    Ok(KitPhoto {
        image,
        markers_projected: markers_px.len() == scene.markers.len(),
        truth: PhotoTruth {
            centre_mm,
            area_mm2,
            board_points: point_list(&scene.markers),
            pixel_points: point_list(&markers_px),
            markers_in_view,
        },
    })
}

/// What `render` prints: the file, the object's name and the photo's truth.
#[derive(Debug, Clone, Serialize)]
pub struct RenderReport<'a> {
    /// The photo written.
    pub image: &'a Path,
    /// The object as named.
    pub object: &'a str,
    /// What the photo shows.
    #[serde(flatten)]
    pub truth: &'a PhotoTruth,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::notation::PointList;

    fn camera(tilt: f64, distance: f64) -> PinholeCamera {
        PinholeCamera::orbit(320, 240, 440.0, distance, tilt, 30.0, [0.0, 0.0])
    }

    #[test]
    fn rendered_truth_is_the_placed_centroid_and_the_marker_points() {
        let square = Footprint::kit_object('B').unwrap();
        let photo = render_kit_photo(&square, [10.0, -20.0], 30.0, camera(20.0, 500.0), 1).unwrap();
        assert_eq!((photo.image.width(), photo.image.height()), (320, 240));
        let [x, y] = photo.truth.centre_mm;
        assert!((x - 10.0).abs() < 1e-9 && (y + 20.0).abs() < 1e-9, "{x} {y}");
        assert!((photo.truth.area_mm2 - 72.0 * 72.0).abs() < 1e-6);
        assert!(photo.markers_usable());
        let board: PointList = photo.truth.board_points.parse().unwrap();
        assert_eq!(board.0, crate::notation::KIT_MARKER_POINTS.to_vec());
        let pixels: PointList = photo.truth.pixel_points.parse().unwrap();
        assert!(pixels.0.iter().all(|p| p[0] > 0.0 && p[0] < 320.0 && p[1] > 0.0 && p[1] < 240.0));
        // Too close: the markers leave the picture.
        let close = render_kit_photo(&square, [0.0, 0.0], 0.0, camera(0.0, 150.0), 1).unwrap();
        assert!(!close.truth.markers_in_view && !close.markers_usable());
    }

    #[test]
    fn reports_serialize_with_their_documented_keys() {
        let disc = Footprint::kit_object('A').unwrap();
        let photo = render_kit_photo(&disc, [0.0, 0.0], 0.0, camera(0.0, 500.0), 2).unwrap();
        let report = RenderReport { image: Path::new("a.png"), object: "A", truth: &photo.truth };
        let v = serde_json::to_value(report).unwrap();
        for key in ["image", "object", "centre_mm", "area_mm2", "board_points", "pixel_points", "markers_in_view"] {
            assert!(v.get(key).is_some(), "{key} missing: {v}");
        }
        assert_eq!(v["object"], "A");
        let summary = LabelSummary::of(&[]);
        assert_eq!((summary.written, summary.failed, summary.failures().count()), (0, 0, 0));
    }
}

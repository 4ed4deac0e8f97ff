//! Locating the object in a registered photo: threshold, largest region, perspective-correct
//! centroid in board millimetres, and the confidence flags a human should look at.

use super::homography::Registration;
use super::moments::board_moments;
use super::segment::{
    channel_values, connected_components, fill_holes, histogram, otsu_split, threshold_mask, Mask, SegmentOptions,
    Threshold,
};
use super::VisionError;
use image::RgbImage;
use serde::Serialize;

/// Settings of [`locate`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LocateOptions {
    /// Segmentation settings.
    pub segment: SegmentOptions,
    /// The object's expected contact area in mm², if known.
    pub expect_area_mm2: Option<f64>,
    /// Relative deviation from `expect_area_mm2` above which the area is flagged (default 0.15).
    pub area_tolerance: f64,
    /// Only pixels whose board position lies in `[xmin, ymin, xmax, ymax]` (mm) are considered;
    /// the Otsu histogram is taken over them too.
    pub roi_mm: Option<[f64; 4]>,
    /// A second region at least this fraction of the largest one's pixel count raises the
    /// "several large regions" flag (default 0.2).
    pub large_region_fraction: f64,
    /// With Otsu's threshold: the least difference (grey levels) between the two classes' means
    /// for the split to count as object against background (default 40); below it the photo
    /// shows no object, only texture.
    pub min_contrast: f64,
}

impl Default for LocateOptions {
    fn default() -> Self {
        LocateOptions {
            segment: SegmentOptions::default(),
            expect_area_mm2: None,
            area_tolerance: 0.15,
            roi_mm: None,
            large_region_fraction: 0.2,
            min_contrast: 40.0,
        }
    }
}

/// Reasons to distrust a location; all false means confident.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
pub struct ConfidenceFlags {
    /// The region touches the image border: the object may be cut off.
    pub touches_border: bool,
    /// Another region is nearly as large: a second object, a reflection or a bad threshold.
    pub several_large_regions: bool,
    /// The area differs from the expected one by more than the tolerance.
    pub area_off_expected: bool,
}

impl ConfidenceFlags {
    /// Whether no flag is raised.
    pub fn confident(&self) -> bool {
        !(self.touches_border || self.several_large_regions || self.area_off_expected)
    }
}

/// The located object.
#[derive(Debug, Clone, Serialize)]
pub struct Location {
    /// Centre of the contact face (area centroid) in board mm.
    pub centre_mm: [f64; 2],
    /// Area in mm².
    pub area_mm2: f64,
    /// Area in pixels.
    pub area_px: usize,
    /// The threshold used (0..=255) on the chosen channel.
    pub threshold: u8,
    /// Whether holes were filled.
    pub holes_filled: bool,
    /// The image centroid in pixels (not perspective-corrected; for drawing and comparison).
    pub image_centroid_px: [f64; 2],
    /// The image centroid mapped as a point (biased under tilt; for comparison only).
    pub naive_centre_mm: [f64; 2],
    /// The region's inclusive pixel box `[x0, y0, x1, y1]`.
    pub bbox_px: [u32; 4],
    /// Number of regions of at least `min_region_px` pixels (markers excluded).
    pub regions: usize,
    /// Pixel count of the second largest region (0 when there is none).
    pub second_area_px: usize,
    /// The confidence flags.
    pub flags: ConfidenceFlags,
    /// `flags.confident()`.
    pub confident: bool,
    /// The region's pixels (after hole filling when asked).
    #[serde(skip)]
    pub region: Mask,
}

/// Finds the object in a registered photo (see the module docs).
///
/// Errors: a uniform image (no threshold), no region of at least `min_region_px` pixels on the
/// object's side, invalid options, or a region reaching the homography's horizon.
pub fn locate(img: &RgbImage, reg: &Registration, opts: &LocateOptions) -> Result<Location, VisionError> {
    if let Some(a) = opts.expect_area_mm2 {
        if !(a.is_finite() && a > 0.0) {
            return Err(VisionError::InvalidParameter {
                field: "expected area",
                value: a.to_string(),
                accepted: "a positive number of mm²",
            });
        }
    }
    if !(opts.area_tolerance.is_finite() && opts.area_tolerance > 0.0) {
        return Err(VisionError::InvalidParameter {
            field: "area tolerance",
            value: opts.area_tolerance.to_string(),
            accepted: "a positive fraction",
        });
    }
    if let Some(r) = opts.roi_mm {
        if !(r.iter().all(|v| v.is_finite()) && r[0] < r[2] && r[1] < r[3]) {
            return Err(VisionError::InvalidParameter {
                field: "region of interest",
                value: format!("{r:?}"),
                accepted: "finite [xmin, ymin, xmax, ymax] mm with xmin < xmax and ymin < ymax",
            });
        }
    }
    let (w, h) = img.dimensions();
    let seg = &opts.segment;
    let values = channel_values(img, seg.channel);
    let roi = opts.roi_mm.map(|r| roi_mask(w, h, reg, r));
    let t = match seg.threshold {
        Threshold::Fixed(t) => t,
        Threshold::Otsu => {
            let split = otsu_split(&histogram(&values, roi.as_ref()))
                .ok_or(VisionError::NoContrast { contrast: 0.0, needed: opts.min_contrast })?;
            let contrast = split.mean_high - split.mean_low;
            if contrast < opts.min_contrast {
                return Err(VisionError::NoContrast { contrast, needed: opts.min_contrast });
            }
            split.threshold
        }
    };
    let mut mask = threshold_mask(&values, w, h, t, seg.polarity);
    if let Some(roi) = &roi {
        mask.data.iter_mut().zip(&roi.data).for_each(|(m, r)| *m &= *r);
    }
    let comps = connected_components(&mask, seg.connectivity);
    let in_marker = |c: [f64; 2]| {
        reg.marker_boxes
            .iter()
            .any(|b| c[0] >= b[0] as f64 && c[0] <= b[2] as f64 && c[1] >= b[1] as f64 && c[1] <= b[3] as f64)
    };
    let mut candidates: Vec<_> =
        comps.regions.iter().filter(|r| r.area_px >= seg.min_region_px.max(1) && !in_marker(r.centroid_px)).collect();
    candidates.sort_by_key(|r| std::cmp::Reverse(r.area_px));
    let Some(best) = candidates.first() else {
        return Err(VisionError::NoObject {
            threshold: t,
            polarity: seg.polarity.name(),
            min_pixels: seg.min_region_px,
        });
    };
    let second_area_px = candidates.get(1).map_or(0, |r| r.area_px);
    let mut region = comps.mask_of(best.label);
    if seg.fill_holes {
        region = fill_holes(&region, seg.connectivity);
    }
    let m = board_moments(&region, &reg.image_to_board)?;
    let area_off_expected = opts.expect_area_mm2.is_some_and(|a| (m.area_mm2 / a - 1.0).abs() > opts.area_tolerance);
    let flags = ConfidenceFlags {
        touches_border: best.touches_border,
        several_large_regions: second_area_px as f64 >= opts.large_region_fraction * best.area_px as f64,
        area_off_expected,
    };
    Ok(Location {
        centre_mm: m.centroid_mm,
        area_mm2: m.area_mm2,
        area_px: m.area_px,
        threshold: t,
        holes_filled: seg.fill_holes,
        image_centroid_px: best.centroid_px,
        naive_centre_mm: m.naive_centroid_mm,
        bbox_px: best.bbox,
        regions: candidates.len(),
        second_area_px,
        flags,
        confident: flags.confident(),
        region,
    })
}

/// Pixels whose board position (through the registration) lies inside `[xmin, ymin, xmax, ymax]`.
fn roi_mask(w: u32, h: u32, reg: &Registration, r: [f64; 4]) -> Mask {
    let mut m = Mask::new(w, h);
    for y in 0..h {
        for x in 0..w {
            if let Some(q) = reg.image_to_board.apply([x as f64, y as f64]) {
                m.set(x, y, q[0] >= r[0] && q[0] <= r[2] && q[1] >= r[1] && q[1] <= r[3]);
            }
        }
    }
    m
}

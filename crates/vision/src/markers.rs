//! Automatic detection of the supported fiducial marker and registration from it.
//!
//! **The supported marker** is a white (bright) square with a concentric black square of half
//! its side (a quarter of its area) printed in it, placed on the dark board or its frame at a
//! position the user gives in board millimetres — its centre is the centre of both squares.
//! Typical: 15-20 mm markers just outside the board's corners, e.g. at (±95, ±95) mm. Markers
//! must be smaller than the objects (the largest similar-sized candidates are not taken for the
//! object) and be wholly inside the photo.
//!
//! Detection: the luma image is thresholded (Otsu), and a bright region is a candidate when it
//! has exactly one significant hole, the hole holds 10 % to 50 % of the filled area, and the
//! hole's centroid lies at the filled region's centroid (within 10 % of its size). Of the
//! candidates, the N of most similar size are kept (N = number of board points). They are
//! matched to the board points assuming the photo shows the board roughly upright: board +x to
//! the right and +y downward in the image, within about ±45° (the matching minimises the summed
//! distance between the two normalised point sets over all orderings). Each marker's centre is
//! then refined twice: the perspective-correct board centroid of its filled region is mapped
//! back into the image (a small square's pixel centroid is not the image of its centre under a
//! tilted camera).

use super::homography::{Homography, Registration};
use super::moments::board_moments;
use super::segment::{
    channel_values, connected_components, fill_holes, histogram, otsu_threshold, threshold_mask, Channel, Connectivity,
    Mask, Polarity, Threshold,
};
use super::VisionError;
use image::RgbImage;
use serde::Serialize;

/// Settings of marker detection.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MarkerOptions {
    /// How the luma threshold is chosen.
    pub threshold: Threshold,
    /// Smallest filled marker area in pixels.
    pub min_area_px: usize,
    /// Accepted hole fraction of the filled area, `[min, max]` (the marker's own is 0.25).
    pub hole_fraction: [f64; 2],
}

impl Default for MarkerOptions {
    fn default() -> Self {
        MarkerOptions { threshold: Threshold::Otsu, min_area_px: 40, hole_fraction: [0.1, 0.5] }
    }
}

/// One detected marker.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DetectedMarker {
    /// Its centre in pixels (refined for perspective once registered).
    pub centre_px: [f64; 2],
    /// Filled area in pixels (white square including its black centre).
    pub area_px: usize,
    /// Area of the black centre in pixels.
    pub hole_area_px: usize,
    /// Inclusive pixel box `[x0, y0, x1, y1]`.
    pub bbox: [u32; 4],
    /// Filled area in mm² once registered (equal for equal markers: a check by eye).
    pub area_mm2: Option<f64>,
    /// The board point it was matched to, once registered.
    pub board_point: Option<[f64; 2]>,
    #[serde(skip)]
    filled: Mask,
}

/// All marker-like regions of the photo, largest first (see the module docs for the criteria).
pub fn marker_candidates(img: &RgbImage, opts: &MarkerOptions) -> Vec<DetectedMarker> {
    let (w, h) = img.dimensions();
    let luma = channel_values(img, Channel::Luma);
    let t = match opts.threshold {
        Threshold::Otsu => match otsu_threshold(&histogram(&luma, None)) {
            Some(t) => t,
            None => return Vec::new(),
        },
        Threshold::Fixed(t) => t,
    };
    let bright = threshold_mask(&luma, w, h, t, Polarity::Bright);
    let comps = connected_components(&bright, Connectivity::Eight);
    let mut out = Vec::new();
    for r in &comps.regions {
        if r.touches_border || r.area_px < opts.min_area_px / 2 {
            continue;
        }
        let [x0, y0, x1, y1] = r.bbox;
        // Sub-mask with a one-pixel frame, so that the outside is connected around the region.
        let (sw, sh) = (x1 - x0 + 3, y1 - y0 + 3);
        let mut sub = Mask::new(sw, sh);
        for y in y0..=y1 {
            for x in x0..=x1 {
                if comps.labels[(y * w + x) as usize] == r.label {
                    sub.set(x - x0 + 1, y - y0 + 1, true);
                }
            }
        }
        let filled = fill_holes(&sub, Connectivity::Eight);
        let filled_area = filled.count();
        if filled_area < opts.min_area_px {
            continue;
        }
        let holes =
            Mask { width: sw, height: sh, data: filled.data.iter().zip(&sub.data).map(|(f, s)| *f && !*s).collect() };
        let hole_comps = connected_components(&holes, Connectivity::Four);
        let noise = (filled_area / 50).max(3);
        let big: Vec<_> = hole_comps.regions.iter().filter(|h| h.area_px > noise).collect();
        if big.len() != 1 {
            continue;
        }
        let hole = big[0];
        let fraction = hole.area_px as f64 / filled_area as f64;
        if fraction < opts.hole_fraction[0] || fraction > opts.hole_fraction[1] {
            continue;
        }
        let (mut fx, mut fy) = (0.0, 0.0);
        for y in 0..sh {
            for x in 0..sw {
                if filled.data[(y * sw + x) as usize] {
                    fx += x as f64;
                    fy += y as f64;
                }
            }
        }
        let fc = [fx / filled_area as f64, fy / filled_area as f64];
        let offset = ((fc[0] - hole.centroid_px[0]).powi(2) + (fc[1] - hole.centroid_px[1]).powi(2)).sqrt();
        if offset > 0.1 * (filled_area as f64).sqrt() {
            continue;
        }
        out.push(DetectedMarker {
            centre_px: [fc[0] + x0 as f64 - 1.0, fc[1] + y0 as f64 - 1.0],
            area_px: filled_area,
            hole_area_px: hole.area_px,
            bbox: r.bbox,
            area_mm2: None,
            board_point: None,
            filled,
        });
    }
    out.sort_by_key(|m| std::cmp::Reverse(m.area_px));
    out
}

/// Detects `board_points.len()` markers (4 to 8) and registers the photo from them; the
/// registration's `marker_boxes` hold the markers' pixel boxes. Also returns the markers in
/// board-point order.
pub fn detect_markers(
    img: &RgbImage,
    board_points: &[[f64; 2]],
    opts: &MarkerOptions,
) -> Result<(Registration, Vec<DetectedMarker>), VisionError> {
    let n = board_points.len();
    if !(4..=8).contains(&n) {
        return Err(VisionError::InvalidParameter {
            field: "board points",
            value: n.to_string(),
            accepted: "4 to 8 points for automatic marker detection",
        });
    }
    let candidates = marker_candidates(img, opts);
    if candidates.len() < n {
        return Err(VisionError::MarkersNotFound { found: candidates.len(), expected: n });
    }
    // The n candidates of most similar size (candidates are sorted by decreasing area).
    let mut best = (f64::INFINITY, 0usize);
    for start in 0..=candidates.len() - n {
        let spread = (candidates[start].area_px as f64 / candidates[start + n - 1].area_px as f64).ln();
        if spread < best.0 {
            best = (spread, start);
        }
    }
    let chosen: Vec<DetectedMarker> = candidates[best.1..best.1 + n].to_vec();
    let order = match_points(&chosen.iter().map(|m| m.centre_px).collect::<Vec<_>>(), board_points);
    let mut markers: Vec<DetectedMarker> = order.iter().map(|&k| chosen[k].clone()).collect();
    let mut reg = Registration::from_points(&markers.iter().map(|m| m.centre_px).collect::<Vec<_>>(), board_points)?;
    for _ in 0..2 {
        let mut refined = Vec::with_capacity(n);
        for m in &markers {
            let shift = translation(m.bbox[0] as f64 - 1.0, m.bbox[1] as f64 - 1.0);
            let local = reg.image_to_board.after(&shift);
            let bm = board_moments(&m.filled, &local)?;
            refined.push(reg.board_to_image.apply(bm.centroid_mm).ok_or(VisionError::BeyondHorizon)?);
        }
        for (m, p) in markers.iter_mut().zip(&refined) {
            m.centre_px = *p;
        }
        reg = Registration::from_points(&refined, board_points)?;
    }
    for (m, b) in markers.iter_mut().zip(board_points) {
        let shift = translation(m.bbox[0] as f64 - 1.0, m.bbox[1] as f64 - 1.0);
        m.area_mm2 = Some(board_moments(&m.filled, &reg.image_to_board.after(&shift))?.area_mm2);
        m.board_point = Some(*b);
    }
    reg.marker_boxes = markers.iter().map(|m| m.bbox).collect();
    Ok((reg, markers))
}

/// With pixel points given by hand: records in `reg.marker_boxes` the supported markers found at
/// those points (a candidate whose centre lies within its own box of a pixel point), so that
/// [`super::locate()`] does not count them as objects. Returns how many were found.
pub fn mark_markers_at_points(img: &RgbImage, reg: &mut Registration, opts: &MarkerOptions) -> usize {
    let mut boxes = Vec::new();
    for m in marker_candidates(img, opts) {
        let [x0, y0, x1, y1] = m.bbox.map(|v| v as f64);
        if reg.pixel_points.iter().any(|p| p[0] >= x0 && p[0] <= x1 && p[1] >= y0 && p[1] <= y1) {
            boxes.push(m.bbox);
        }
    }
    reg.marker_boxes = boxes;
    reg.marker_boxes.len()
}

fn translation(dx: f64, dy: f64) -> Homography {
    Homography { m: [[1.0, 0.0, dx], [0.0, 1.0, dy], [0.0, 0.0, 1.0]] }
}

/// For each board point, the index of the pixel point matched to it: the ordering minimising the
/// summed squared distance between the two sets after each is centred and scaled to unit RMS
/// radius (so a roughly upright photo matches whatever its scale and position).
fn match_points(pixel: &[[f64; 2]], board: &[[f64; 2]]) -> Vec<usize> {
    let norm = |pts: &[[f64; 2]]| -> Vec<[f64; 2]> {
        let n = pts.len() as f64;
        let cx = pts.iter().map(|p| p[0]).sum::<f64>() / n;
        let cy = pts.iter().map(|p| p[1]).sum::<f64>() / n;
        let r = (pts.iter().map(|p| (p[0] - cx).powi(2) + (p[1] - cy).powi(2)).sum::<f64>() / n).sqrt().max(1e-12);
        pts.iter().map(|p| [(p[0] - cx) / r, (p[1] - cy) / r]).collect()
    };
    let (p, b) = (norm(pixel), norm(board));
    let n = p.len();
    let mut perm: Vec<usize> = (0..n).collect();
    let mut best = (f64::INFINITY, perm.clone());
    permute(&mut perm, 0, &mut |perm| {
        let cost: f64 = perm
            .iter()
            .enumerate()
            .map(|(bi, &pi)| (p[pi][0] - b[bi][0]).powi(2) + (p[pi][1] - b[bi][1]).powi(2))
            .sum();
        if cost < best.0 {
            best = (cost, perm.to_vec());
        }
    });
    best.1
}

fn permute(v: &mut Vec<usize>, k: usize, f: &mut dyn FnMut(&[usize])) {
    if k == v.len() {
        f(v);
        return;
    }
    for i in k..v.len() {
        v.swap(k, i);
        permute(v, k + 1, f);
        v.swap(k, i);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matching_follows_the_upright_layout() {
        let board = [[-95.0, -95.0], [95.0, -95.0], [95.0, 95.0], [-95.0, 95.0]];
        // Pixel points listed in another order, shifted, scaled and slightly rotated.
        let pixel = [[530.0, 410.0], [110.0, 70.0], [95.0, 400.0], [540.0, 90.0]];
        assert_eq!(match_points(&pixel, &board), vec![1, 3, 0, 2]);
    }
}

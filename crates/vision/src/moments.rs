//! Perspective-correct area moments of an image region, in the board frame.
//!
//! A homography does not map centroids to centroids: under a tilted camera the near side of an
//! object covers more pixels per mm² than the far side, so the image centroid mapped as a point
//! is pulled toward the camera. Here each pixel of the region is taken as the small square it
//! covers, its four corners are mapped into the board frame, and the exact area and centroid of
//! each mapped quadrilateral are summed (shoelace formula). The result is the exact area centroid
//! of the pixel-union region in board millimetres.

use super::homography::Homography;
use super::segment::Mask;
use super::VisionError;
use serde::Serialize;

/// Area moments of a region in the board frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BoardMoments {
    /// Number of pixels in the region.
    pub area_px: usize,
    /// Area in mm².
    pub area_mm2: f64,
    /// Area centroid in board mm.
    pub centroid_mm: [f64; 2],
    /// The image centroid (pixels) mapped as a point: for comparison only, biased under tilt.
    pub naive_centroid_mm: [f64; 2],
}

/// The region's area and area centroid in the board frame (see the module docs).
///
/// Errors: an empty mask ([`VisionError::NoObject`] with threshold 0), or a region that reaches
/// the homography's horizon.
pub fn board_moments(mask: &Mask, image_to_board: &Homography) -> Result<BoardMoments, VisionError> {
    let (w, h) = (mask.width as usize, mask.height as usize);
    let mut bbox = [usize::MAX, usize::MAX, 0usize, 0usize];
    let (mut n, mut sx, mut sy) = (0usize, 0.0f64, 0.0f64);
    for y in 0..h {
        for x in 0..w {
            if mask.data[y * w + x] {
                bbox = [bbox[0].min(x), bbox[1].min(y), bbox[2].max(x), bbox[3].max(y)];
                n += 1;
                sx += x as f64;
                sy += y as f64;
            }
        }
    }
    if n == 0 {
        return Err(VisionError::NoObject { threshold: 0, polarity: "bright", min_pixels: 1 });
    }
    // Map the pixel-corner grid over the box once: corner (i, j) is at (x0 + i - 0.5, y0 + j - 0.5).
    let (gw, gh) = (bbox[2] - bbox[0] + 2, bbox[3] - bbox[1] + 2);
    let mut corners = Vec::with_capacity(gw * gh);
    let mut sign = 0.0f64;
    for j in 0..gh {
        for i in 0..gw {
            let p = [(bbox[0] + i) as f64 - 0.5, (bbox[1] + j) as f64 - 0.5];
            let [x, y, wz] = image_to_board.apply_homogeneous(p);
            if sign == 0.0 {
                sign = wz.signum();
            }
            if (wz * sign).is_nan() || wz * sign <= 0.0 {
                return Err(VisionError::BeyondHorizon);
            }
            corners.push([x / wz, y / wz]);
        }
    }
    let (mut area, mut mx, mut my) = (0.0f64, 0.0f64, 0.0f64);
    for y in bbox[1]..=bbox[3] {
        let row = &mask.data[y * w..(y + 1) * w];
        let j = y - bbox[1];
        for (x, &inside) in row.iter().enumerate().take(bbox[2] + 1).skip(bbox[0]) {
            if !inside {
                continue;
            }
            let i = x - bbox[0];
            let quad = [
                corners[j * gw + i],
                corners[j * gw + i + 1],
                corners[(j + 1) * gw + i + 1],
                corners[(j + 1) * gw + i],
            ];
            let (a, qx, qy) = quad_moments(&quad);
            area += a;
            mx += qx;
            my += qy;
        }
    }
    // The orientation of the map may flip the sign of every quad alike.
    let abs_area = area.abs();
    let centroid_mm = [mx / area, my / area];
    let naive = image_to_board.apply([sx / n as f64, sy / n as f64]).ok_or(VisionError::BeyondHorizon)?;
    Ok(BoardMoments { area_px: n, area_mm2: abs_area, centroid_mm, naive_centroid_mm: naive })
}

/// Signed area and first moments `(A, A·cx, A·cy)` of a quadrilateral.
fn quad_moments(q: &[[f64; 2]; 4]) -> (f64, f64, f64) {
    let (mut a, mut mx, mut my) = (0.0, 0.0, 0.0);
    for k in 0..4 {
        let p = q[k];
        let r = q[(k + 1) % 4];
        let cross = p[0] * r[1] - r[0] * p[1];
        a += cross;
        mx += (p[0] + r[0]) * cross;
        my += (p[1] + r[1]) * cross;
    }
    (a / 2.0, mx / 6.0, my / 6.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identity_map_gives_pixel_moments() {
        let mut m = Mask::new(20, 10);
        for y in 2..6 {
            for x in 3..11 {
                m.set(x, y, true);
            }
        }
        let b = board_moments(&m, &Homography::IDENTITY).unwrap();
        assert_eq!(b.area_px, 32);
        assert!((b.area_mm2 - 32.0).abs() < 1e-9);
        assert!((b.centroid_mm[0] - 6.5).abs() < 1e-9 && (b.centroid_mm[1] - 3.5).abs() < 1e-9);
    }

    #[test]
    fn scaled_map_scales_area_and_a_reflection_keeps_it_positive() {
        let mut m = Mask::new(8, 8);
        m.set(2, 2, true);
        m.set(3, 2, true);
        let h = Homography { m: [[-0.5, 0.0, 10.0], [0.0, 0.5, 0.0], [0.0, 0.0, 1.0]] };
        let b = board_moments(&m, &h).unwrap();
        assert!((b.area_mm2 - 0.5).abs() < 1e-12);
        assert!((b.centroid_mm[0] - (10.0 - 0.5 * 2.5)).abs() < 1e-12 && (b.centroid_mm[1] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn perspective_centroid_differs_from_the_mapped_image_centroid() {
        // A strong projective map: the naive centroid is biased, the quad sum is not.
        let h = Homography { m: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.004, 1.0]] };
        // Rasterise the board square [-20, 20]² + (0, 60) through the inverse map.
        let mut m = Mask::new(120, 120);
        for y in 0..120 {
            for x in 0..120 {
                let p = h.apply([x as f64, y as f64]).unwrap();
                m.set(x, y, (p[0] - 60.0).abs() < 20.0 && (p[1] - 60.0).abs() < 20.0);
            }
        }
        let b = board_moments(&m, &h).unwrap();
        let err = ((b.centroid_mm[0] - 60.0).powi(2) + (b.centroid_mm[1] - 60.0).powi(2)).sqrt();
        let naive = ((b.naive_centroid_mm[0] - 60.0).powi(2) + (b.naive_centroid_mm[1] - 60.0).powi(2)).sqrt();
        assert!(err < 0.1, "{err}");
        assert!(naive > 3.0 * err && naive > 0.2, "naive {naive} vs {err}");
    }

    #[test]
    fn empty_mask_is_an_error() {
        assert!(board_moments(&Mask::new(4, 4), &Homography::IDENTITY).is_err());
    }
}

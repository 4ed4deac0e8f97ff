//! Drawing the result on the photo for checking by eye: the board outline and its coils (SPEC
//! §1 geometry mapped through the registration), the registration points, the detected outline
//! and the centre.

use super::homography::Registration;
use super::locate::Location;
use super::VisionError;
use image::{Rgb, RgbImage};
use std::path::Path;

/// The board drawn by [`draw_overlay`]: a `rows` x `cols` grid of square coils.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardGrid {
    /// Coil rows.
    pub rows: usize,
    /// Coil columns.
    pub cols: usize,
    /// Centre-to-centre distance in mm.
    pub pitch_mm: f64,
    /// Coil side in mm.
    pub coil_mm: f64,
}

impl BoardGrid {
    /// The 4x4 board of SPEC §1: 30 mm coils at a 37.5 mm pitch.
    pub const KIT: BoardGrid = BoardGrid { rows: 4, cols: 4, pitch_mm: 37.5, coil_mm: 30.0 };
}

const GRID: Rgb<u8> = Rgb([0, 200, 255]);
const POINTS: Rgb<u8> = Rgb([255, 0, 255]);
const OUTLINE: Rgb<u8> = Rgb([255, 40, 40]);
const CENTRE: Rgb<u8> = Rgb([40, 255, 40]);

/// A copy of `img` with the board grid, the registration points and, when given, the object's
/// outline and centre drawn on it.
pub fn draw_overlay(img: &RgbImage, reg: &Registration, grid: &BoardGrid, loc: Option<&Location>) -> RgbImage {
    let mut out = img.clone();
    let line_mm = |out: &mut RgbImage, a: [f64; 2], b: [f64; 2], c: Rgb<u8>| {
        if let (Some(p), Some(q)) = (reg.board_to_image.apply(a), reg.board_to_image.apply(b)) {
            draw_line(out, p, q, c);
        }
    };
    let square = |out: &mut RgbImage, c: [f64; 2], half: f64, col: Rgb<u8>| {
        let k = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]].map(|d| [c[0] + d[0] * half, c[1] + d[1] * half]);
        for i in 0..4 {
            line_mm(out, k[i], k[(i + 1) % 4], col);
        }
    };
    let (w, h) = (grid.cols as f64 * grid.pitch_mm, grid.rows as f64 * grid.pitch_mm);
    let corners = [[-w / 2.0, -h / 2.0], [w / 2.0, -h / 2.0], [w / 2.0, h / 2.0], [-w / 2.0, h / 2.0]];
    for i in 0..4 {
        line_mm(&mut out, corners[i], corners[(i + 1) % 4], GRID);
    }
    for row in 0..grid.rows {
        for col in 0..grid.cols {
            let c = [-w / 2.0 + (col as f64 + 0.5) * grid.pitch_mm, -h / 2.0 + (row as f64 + 0.5) * grid.pitch_mm];
            square(&mut out, c, grid.coil_mm / 2.0, GRID);
        }
    }
    for p in &reg.pixel_points {
        draw_cross(&mut out, *p, 6.0, POINTS);
    }
    if let Some(loc) = loc {
        for (x, y) in loc.region.boundary() {
            if x < out.width() && y < out.height() {
                out.put_pixel(x, y, OUTLINE);
            }
        }
        let c = loc.centre_mm;
        for d in [-0.3, 0.0, 0.3] {
            line_mm(&mut out, [c[0] - 6.0, c[1] + d], [c[0] + 6.0, c[1] + d], CENTRE);
            line_mm(&mut out, [c[0] + d, c[1] - 6.0], [c[0] + d, c[1] + 6.0], CENTRE);
        }
    }
    out
}

/// Writes an image as PNG (or JPEG, by the file's extension).
pub fn save_image(img: &RgbImage, path: &Path) -> Result<(), VisionError> {
    img.save(path).map_err(|cause| VisionError::ImageWrite { path: path.to_path_buf(), cause })
}

fn draw_cross(img: &mut RgbImage, p: [f64; 2], r: f64, c: Rgb<u8>) {
    draw_line(img, [p[0] - r, p[1] - r], [p[0] + r, p[1] + r], c);
    draw_line(img, [p[0] - r, p[1] + r], [p[0] + r, p[1] - r], c);
}

/// A one-pixel line between two points (pixel-centre coordinates), clipped to the image.
pub fn draw_line(img: &mut RgbImage, a: [f64; 2], b: [f64; 2], c: Rgb<u8>) {
    let (w, h) = (img.width() as f64, img.height() as f64);
    let Some((a, b)) = clip(a, b, [0.0, 0.0, w - 1.0, h - 1.0]) else { return };
    let steps = (b[0] - a[0]).abs().max((b[1] - a[1]).abs()).ceil().max(1.0) as usize;
    for k in 0..=steps {
        let t = k as f64 / steps as f64;
        let (x, y) = ((a[0] + t * (b[0] - a[0])).round(), (a[1] + t * (b[1] - a[1])).round());
        if x >= 0.0 && y >= 0.0 && x < w && y < h {
            img.put_pixel(x as u32, y as u32, c);
        }
    }
}

/// Liang-Barsky clipping of segment `a`-`b` to the box `[x0, y0, x1, y1]`.
fn clip(a: [f64; 2], b: [f64; 2], r: [f64; 4]) -> Option<([f64; 2], [f64; 2])> {
    if !a.iter().chain(&b).all(|v| v.is_finite()) {
        return None;
    }
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [(-dx, a[0] - r[0]), (dx, r[2] - a[0]), (-dy, a[1] - r[1]), (dy, r[3] - a[1])] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
        }
    }
    if !(t0.is_finite() && t1.is_finite()) || t0 > t1 {
        return None;
    }
    Some(([a[0] + t0 * dx, a[1] + t0 * dy], [a[0] + t1 * dx, a[1] + t1 * dy]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_are_clipped_and_drawn() {
        let mut img = RgbImage::new(10, 10);
        draw_line(&mut img, [-100.0, 5.0], [1e9, 5.0], Rgb([255, 0, 0]));
        assert!((0..10).all(|x| img.get_pixel(x, 5).0 == [255, 0, 0]));
        assert!((0..10).all(|x| img.get_pixel(x, 4).0 == [0, 0, 0]));
        draw_line(&mut img, [-5.0, -5.0], [-1.0, 20.0], Rgb([0, 255, 0]));
        assert!(img.pixels().all(|p| p.0[1] == 0), "outside: nothing drawn");
        assert!(clip([f64::NAN, 0.0], [1.0, 1.0], [0.0, 0.0, 5.0, 5.0]).is_none());
    }

    #[test]
    fn overlay_draws_the_grid_where_the_board_is() {
        let px = [[20.0, 20.0], [180.0, 20.0], [180.0, 180.0], [20.0, 180.0]];
        let mm = [[-80.0, -80.0], [80.0, -80.0], [80.0, 80.0], [-80.0, 80.0]];
        let reg = Registration::from_points(&px, &mm).unwrap();
        let img = RgbImage::new(200, 200);
        let out = draw_overlay(&img, &reg, &BoardGrid::KIT, None);
        // Board edge x = -75 mm -> pixel 25; the board centre (between coils) stays dark.
        assert_eq!(out.get_pixel(25, 100).0, GRID.0);
        assert_eq!(out.get_pixel(100, 100).0, [0, 0, 0]);
    }
}

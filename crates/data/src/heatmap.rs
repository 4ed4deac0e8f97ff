//! The placement coverage map: a PNG heat map of where the true centres of a data set's
//! placements lie on the board, with the coils outlined, so gaps in coverage show at a glance.

use super::{Dataset, DatasetError};
use std::path::Path;

/// Pixels per millimetre of the map.
pub const PIXELS_PER_MM: f64 = 4.0;

/// A colour ramp from dark blue (few) through green to yellow (many); `t` in [0, 1].
fn ramp(t: f64) -> [u8; 3] {
    let stops = [[20.0, 20.0, 60.0], [40.0, 90.0, 160.0], [40.0, 170.0, 120.0], [250.0, 230.0, 40.0]];
    let x = t.clamp(0.0, 1.0) * (stops.len() - 1) as f64;
    let i = (x.floor() as usize).min(stops.len() - 2);
    let f = x - i as f64;
    let c = |k: usize| (stops[i][k] + f * (stops[i + 1][k] - stops[i][k])).round() as u8;
    [c(0), c(1), c(2)]
}

/// Count placement centres in square bins of `bin_mm` over the board's extent: (bins per
/// row, rows of bins, counts row-major from the board's smallest y).
pub fn coverage_counts(dataset: &Dataset, bin_mm: f64) -> (usize, usize, Vec<u32>) {
    let e = dataset.info.geometry.extent();
    let nx = ((e[2] - e[0]) / bin_mm).ceil().max(1.0) as usize;
    let ny = ((e[3] - e[1]) / bin_mm).ceil().max(1.0) as usize;
    let mut counts = vec![0u32; nx * ny];
    for p in &dataset.info.placements {
        let bx = ((p.x_mm as f64 - e[0]) / bin_mm).floor();
        let by = ((p.y_mm as f64 - e[1]) / bin_mm).floor();
        if bx >= 0.0 && by >= 0.0 && (bx as usize) < nx && (by as usize) < ny {
            counts[by as usize * nx + bx as usize] += 1;
        }
    }
    (nx, ny, counts)
}

/// Write the coverage map of `dataset` to `path` (bins of `bin_mm`, white coil outlines,
/// y growing upward as in the board frame).
pub fn write_coverage_png(dataset: &Dataset, path: &Path, bin_mm: f64) -> Result<(), DatasetError> {
    if !(bin_mm.is_finite() && bin_mm > 0.5) {
        return Err(DatasetError::Invalid(format!("bin size must be > 0.5 mm, got {bin_mm}")));
    }
    let g = dataset.info.geometry;
    let e = g.extent();
    let (nx, ny, counts) = coverage_counts(dataset, bin_mm);
    let max = counts.iter().copied().max().unwrap_or(0).max(1) as f64;
    let w = ((e[2] - e[0]) * PIXELS_PER_MM).round() as usize;
    let h = ((e[3] - e[1]) * PIXELS_PER_MM).round() as usize;
    if w * h > 64_000_000 {
        return Err(DatasetError::Invalid(format!("a {w} x {h} pixel map is too large")));
    }
    let mut px = vec![0u8; w * h * 3];
    let coils = g.coil_list();
    for py in 0..h {
        // Image rows run downward; the board's y runs upward.
        let y = e[3] - (py as f64 + 0.5) / PIXELS_PER_MM;
        for pxi in 0..w {
            let x = e[0] + (pxi as f64 + 0.5) / PIXELS_PER_MM;
            let bx = (((x - e[0]) / bin_mm) as usize).min(nx - 1);
            let by = (((y - e[1]) / bin_mm) as usize).min(ny - 1);
            let c = counts[by * nx + bx];
            let mut rgb = if c == 0 { [10, 10, 20] } else { ramp(c as f64 / max) };
            let edge = 0.6;
            let on_outline = coils.iter().any(|coil| {
                let r = coil.rect();
                let inside = x >= r[0] - edge && x <= r[2] + edge && y >= r[1] - edge && y <= r[3] + edge;
                let interior = x > r[0] + edge && x < r[2] - edge && y > r[1] + edge && y < r[3] - edge;
                inside && !interior
            });
            if on_outline {
                rgb = [230, 230, 230];
            }
            px[(py * w + pxi) * 3..(py * w + pxi) * 3 + 3].copy_from_slice(&rgb);
        }
    }
    let img = image::RgbImage::from_raw(w as u32, h as u32, px).expect("buffer is w * h * 3 bytes");
    img.save_with_format(path, image::ImageFormat::Png)
        .map_err(|e| DatasetError::Png { path: path.into(), message: e.to_string() })
}

#[cfg(test)]
mod tests {
    use super::super::generate::{generate, GenerateOptions};
    use super::*;
    use ncasense_board::testdir::TestDir;

    #[test]
    fn counts_and_png() {
        let g = generate(&GenerateOptions {
            placements_per_object: Some(4),
            samples_per_placement: 1,
            ..GenerateOptions::quick(8)
        })
        .unwrap();
        let (nx, ny, c) = coverage_counts(&g.dataset, 10.0);
        assert_eq!((nx, ny), (15, 15));
        assert_eq!(c.iter().sum::<u32>(), 36);
        let t = TestDir::new("heatmap");
        let p = t.path().join("cov.png");
        write_coverage_png(&g.dataset, &p, 10.0).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        let img = image::open(&p).unwrap();
        assert_eq!((img.width(), img.height()), (600, 600));
        assert!(write_coverage_png(&g.dataset, &p, 0.0).is_err());
    }
}

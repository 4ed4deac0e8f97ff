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
///
/// The bins are at most [`MAX_COVERAGE_PIXELS`] (the board extent and `bin_mm` are checked in
/// floating point before anything is sized; a non-finite or non-positive `bin_mm` is refused).
pub fn coverage_counts(dataset: &Dataset, bin_mm: f64) -> Result<(usize, usize, Vec<u32>), DatasetError> {
    let e = dataset.info.geometry.extent();
    if !(bin_mm.is_finite() && bin_mm > 0.0) {
        return Err(DatasetError::Invalid(format!("bin size {bin_mm} mm: accepted: a finite size > 0")));
    }
    let (nx, ny) = checked_grid((e[2] - e[0]) / bin_mm, (e[3] - e[1]) / bin_mm, "bins")?;
    let mut counts = vec![0u32; nx * ny];
    for p in &dataset.info.placements {
        let bx = ((p.x_mm as f64 - e[0]) / bin_mm).floor();
        let by = ((p.y_mm as f64 - e[1]) / bin_mm).floor();
        if bx >= 0.0 && by >= 0.0 && (bx as usize) < nx && (by as usize) < ny {
            counts[by as usize * nx + bx as usize] += 1;
        }
    }
    Ok((nx, ny, counts))
}

/// The most pixels (and bins) of a coverage map: 64 million (a board of 2000 mm x 2000 mm at
/// [`PIXELS_PER_MM`]); past it [`write_coverage_png`] refuses with a message naming the size.
pub const MAX_COVERAGE_PIXELS: usize = 64_000_000;

/// A `w x h` grid (rounded up, at least 1 x 1) from sizes in floating point, checked against
/// [`MAX_COVERAGE_PIXELS`] before any `usize` arithmetic.
fn checked_grid(w: f64, h: f64, what: &str) -> Result<(usize, usize), DatasetError> {
    let (w, h) = (w.ceil().max(1.0), h.ceil().max(1.0));
    if !(w.is_finite() && h.is_finite()) || w * h > MAX_COVERAGE_PIXELS as f64 {
        return Err(DatasetError::Invalid(format!(
            "a coverage map of {w} x {h} {what} is too large (the data set's board extent); the limit is \
             {MAX_COVERAGE_PIXELS} {what} (MAX_COVERAGE_PIXELS)"
        )));
    }
    Ok((w as usize, h as usize))
}

/// Write the coverage map of `dataset` to `path` (bins of `bin_mm`, white coil outlines,
/// y growing upward as in the board frame).
pub fn write_coverage_png(dataset: &Dataset, path: &Path, bin_mm: f64) -> Result<(), DatasetError> {
    if !(bin_mm.is_finite() && bin_mm > 0.5) {
        return Err(DatasetError::Invalid(format!("bin size must be > 0.5 mm, got {bin_mm}")));
    }
    let g = dataset.info.geometry;
    let e = g.extent();
    let (w, h) =
        checked_grid(((e[2] - e[0]) * PIXELS_PER_MM).round(), ((e[3] - e[1]) * PIXELS_PER_MM).round(), "pixels")?;
    let (nx, ny, counts) = coverage_counts(dataset, bin_mm)?;
    let max = counts.iter().copied().max().unwrap_or(0).max(1) as f64;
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
    // w, h <= MAX_COVERAGE_PIXELS < u32::MAX, and px is w * h * 3 bytes.
    let img = image::RgbImage::from_raw(w as u32, h as u32, px).ok_or_else(|| DatasetError::Png {
        path: path.into(),
        message: format!("{w} x {h} pixels do not form an image"),
    })?;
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
        let (nx, ny, c) = coverage_counts(&g.dataset, 10.0).unwrap();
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
        assert!(coverage_counts(&g.dataset, f64::NAN).is_err());
    }

    #[test]
    fn a_huge_board_extent_is_refused_before_anything_is_sized() {
        let mut g = generate(&GenerateOptions {
            placements_per_object: Some(1),
            samples_per_placement: 1,
            ..GenerateOptions::quick(8)
        })
        .unwrap();
        let t = TestDir::new("heatmap-huge");
        let p = t.path().join("cov.png");
        for pitch in [1e30, 1e300, f64::INFINITY] {
            g.dataset.info.geometry.pitch = pitch;
            let e = write_coverage_png(&g.dataset, &p, 10.0).unwrap_err();
            assert!(e.to_string().contains("MAX_COVERAGE_PIXELS"), "{e}");
            assert!(coverage_counts(&g.dataset, 1.0).is_err());
        }
        assert!(!p.exists());
    }
}

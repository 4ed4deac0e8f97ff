//! Segmentation: a brightness or colour channel, Otsu's threshold (or a given one), connected
//! regions and hole filling.
//!
//! Written here rather than taken from `imageproc`, which would bring `nalgebra` and `rayon` into
//! the build for four small routines. Foreground regions use 8-connectivity by default and the
//! background the complementary 4-connectivity, so that a one-pixel-wide diagonal ring still
//! encloses its hole.

use image::RgbImage;
use serde::Serialize;

/// Which per-pixel value is thresholded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Channel {
    /// Brightness, Rec. 601 luma `0.299 R + 0.587 G + 0.114 B`.
    #[default]
    Luma,
    /// The red channel.
    Red,
    /// The green channel.
    Green,
    /// The blue channel.
    Blue,
    /// Colourfulness `max(R, G, B) - min(R, G, B)`: a coloured object on a grey or black board.
    Chroma,
}

/// Which side of the threshold the object is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Polarity {
    /// Object brighter than the threshold (values `> t`): the paper's bright object on a dark board.
    #[default]
    Bright,
    /// Object darker than the threshold (values `<= t`).
    Dark,
}

impl Polarity {
    /// "bright" or "dark".
    pub fn name(self) -> &'static str {
        match self {
            Polarity::Bright => "bright",
            Polarity::Dark => "dark",
        }
    }
}

/// How the threshold is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Threshold {
    /// Otsu's method on the channel's histogram (over the region of interest).
    #[default]
    Otsu,
    /// A fixed level 0..=255; the object is `> t` (bright) or `<= t` (dark).
    Fixed(u8),
}

/// Pixel adjacency of foreground regions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Connectivity {
    /// Edge neighbours only.
    Four,
    /// Edge and corner neighbours.
    #[default]
    Eight,
}

/// Segmentation settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SegmentOptions {
    /// The thresholded channel.
    pub channel: Channel,
    /// Which side is the object.
    pub polarity: Polarity,
    /// How the level is chosen.
    pub threshold: Threshold,
    /// Fill the holes of the chosen region (off by default: a ring stays a ring).
    pub fill_holes: bool,
    /// Foreground adjacency.
    pub connectivity: Connectivity,
    /// Regions smaller than this many pixels are ignored (noise).
    pub min_region_px: usize,
}

impl Default for SegmentOptions {
    fn default() -> Self {
        SegmentOptions {
            channel: Channel::Luma,
            polarity: Polarity::Bright,
            threshold: Threshold::Otsu,
            fill_holes: false,
            connectivity: Connectivity::Eight,
            min_region_px: 50,
        }
    }
}

/// A binary image, row-major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mask {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height` flags, row-major.
    pub data: Vec<bool>,
}

impl Mask {
    /// An all-false mask.
    pub fn new(width: u32, height: u32) -> Mask {
        Mask { width, height, data: vec![false; width as usize * height as usize] }
    }

    /// The flag at `(x, y)`; false outside the image.
    pub fn get(&self, x: i64, y: i64) -> bool {
        x >= 0 && y >= 0 && x < self.width as i64 && y < self.height as i64 && self.data[self.index(x as u32, y as u32)]
    }

    /// Sets the flag at `(x, y)` (inside the image).
    pub fn set(&mut self, x: u32, y: u32, v: bool) {
        let i = self.index(x, y);
        self.data[i] = v;
    }

    fn index(&self, x: u32, y: u32) -> usize {
        y as usize * self.width as usize + x as usize
    }

    /// Number of set pixels.
    pub fn count(&self) -> usize {
        self.data.iter().filter(|v| **v).count()
    }

    /// Set pixels with at least one unset (or off-image) 4-neighbour: the region's outline.
    pub fn boundary(&self) -> Vec<(u32, u32)> {
        let mut out = Vec::new();
        for y in 0..self.height {
            for x in 0..self.width {
                let (xi, yi) = (x as i64, y as i64);
                if self.get(xi, yi)
                    && !(self.get(xi - 1, yi) && self.get(xi + 1, yi) && self.get(xi, yi - 1) && self.get(xi, yi + 1))
                {
                    out.push((x, y));
                }
            }
        }
        out
    }
}

/// The chosen channel's value of every pixel, row-major.
pub fn channel_values(img: &RgbImage, channel: Channel) -> Vec<u8> {
    img.pixels()
        .map(|p| {
            let [r, g, b] = p.0;
            match channel {
                Channel::Luma => ((299 * r as u32 + 587 * g as u32 + 114 * b as u32 + 500) / 1000) as u8,
                Channel::Red => r,
                Channel::Green => g,
                Channel::Blue => b,
                Channel::Chroma => r.max(g).max(b) - r.min(g).min(b),
            }
        })
        .collect()
}

/// The 256-bin histogram of `values`, counting only pixels set in `roi` when one is given.
pub fn histogram(values: &[u8], roi: Option<&Mask>) -> [u64; 256] {
    let mut h = [0u64; 256];
    match roi {
        Some(m) => values.iter().zip(&m.data).filter(|(_, inside)| **inside).for_each(|(v, _)| h[*v as usize] += 1),
        None => values.iter().for_each(|v| h[*v as usize] += 1),
    }
    h
}

/// Otsu's split of a histogram: the level and the two classes' mean values.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OtsuSplit {
    /// The threshold: the classes are `<= threshold` and `> threshold`.
    pub threshold: u8,
    /// Mean value of the low class.
    pub mean_low: f64,
    /// Mean value of the high class.
    pub mean_high: f64,
}

/// Otsu's threshold: the level `t` that maximises the between-class variance of the classes
/// `<= t` and `> t`. Where several levels tie (an empty gap between the two modes) the middle
/// of the tied run is returned. `None` when the histogram has fewer than two distinct values.
pub fn otsu_threshold(hist: &[u64; 256]) -> Option<u8> {
    otsu_split(hist).map(|s| s.threshold)
}

/// [`otsu_threshold`] with the two classes' means (their difference is the contrast found).
pub fn otsu_split(hist: &[u64; 256]) -> Option<OtsuSplit> {
    let total: f64 = hist.iter().sum::<u64>() as f64;
    let sum_all: f64 = hist.iter().enumerate().map(|(i, c)| i as f64 * *c as f64).sum();
    if hist.iter().filter(|c| **c > 0).count() < 2 {
        return None;
    }
    let (mut w0, mut sum0) = (0.0f64, 0.0f64);
    let mut best = -1.0f64;
    let (mut first, mut last) = (0usize, 0usize);
    for (t, &count) in hist.iter().enumerate().take(255) {
        w0 += count as f64;
        sum0 += t as f64 * count as f64;
        let w1 = total - w0;
        if w0 == 0.0 || w1 == 0.0 {
            continue;
        }
        let m0 = sum0 / w0;
        let m1 = (sum_all - sum0) / w1;
        let between = w0 * w1 * (m0 - m1) * (m0 - m1);
        if between > best * (1.0 + 1e-12) {
            best = between;
            first = t;
            last = t;
        } else if (between - best).abs() <= best * 1e-12 && last + 1 == t {
            last = t;
        }
    }
    let threshold = (first + last) / 2;
    let (mut n0, mut s0) = (0.0, 0.0);
    for (v, c) in hist.iter().enumerate().take(threshold + 1) {
        n0 += *c as f64;
        s0 += v as f64 * *c as f64;
    }
    Some(OtsuSplit { threshold: threshold as u8, mean_low: s0 / n0, mean_high: (sum_all - s0) / (total - n0) })
}

/// The pixels on the object's side of threshold `t`.
pub fn threshold_mask(values: &[u8], width: u32, height: u32, t: u8, polarity: Polarity) -> Mask {
    let data = values
        .iter()
        .map(|v| match polarity {
            Polarity::Bright => *v > t,
            Polarity::Dark => *v <= t,
        })
        .collect();
    Mask { width, height, data }
}

/// One connected region of a mask.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Region {
    /// Its label in [`Components::labels`] (1-based).
    pub label: u32,
    /// Number of pixels.
    pub area_px: usize,
    /// Inclusive pixel box `[x0, y0, x1, y1]`.
    pub bbox: [u32; 4],
    /// Whether a pixel lies on the image's outermost rows or columns.
    pub touches_border: bool,
    /// Mean pixel position (image frame, not perspective-corrected).
    pub centroid_px: [f64; 2],
}

/// A labelled mask: `labels[i]` is 0 for unset pixels, else the 1-based region number.
#[derive(Debug, Clone)]
pub struct Components {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Per pixel, row-major.
    pub labels: Vec<u32>,
    /// The regions, `regions[k].label == k + 1`.
    pub regions: Vec<Region>,
}

impl Components {
    /// The mask of one region.
    pub fn mask_of(&self, label: u32) -> Mask {
        Mask { width: self.width, height: self.height, data: self.labels.iter().map(|l| *l == label).collect() }
    }
}

/// Labels the connected regions of `mask` (flood fill with an explicit stack).
pub fn connected_components(mask: &Mask, connectivity: Connectivity) -> Components {
    let (w, h) = (mask.width as i64, mask.height as i64);
    let mut labels = vec![0u32; mask.data.len()];
    let mut regions = Vec::new();
    let offsets: &[(i64, i64)] = match connectivity {
        Connectivity::Four => &[(1, 0), (-1, 0), (0, 1), (0, -1)],
        Connectivity::Eight => &[(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)],
    };
    let mut stack = Vec::new();
    for start in 0..mask.data.len() {
        if !mask.data[start] || labels[start] != 0 {
            continue;
        }
        let label = regions.len() as u32 + 1;
        labels[start] = label;
        stack.push(start);
        let (mut n, mut sx, mut sy) = (0usize, 0.0f64, 0.0f64);
        let mut bbox = [u32::MAX, u32::MAX, 0, 0];
        let mut border = false;
        while let Some(i) = stack.pop() {
            let (x, y) = ((i as i64) % w, (i as i64) / w);
            n += 1;
            sx += x as f64;
            sy += y as f64;
            bbox = [bbox[0].min(x as u32), bbox[1].min(y as u32), bbox[2].max(x as u32), bbox[3].max(y as u32)];
            border |= x == 0 || y == 0 || x == w - 1 || y == h - 1;
            for (dx, dy) in offsets {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= w || ny >= h {
                    continue;
                }
                let j = (ny * w + nx) as usize;
                if mask.data[j] && labels[j] == 0 {
                    labels[j] = label;
                    stack.push(j);
                }
            }
        }
        regions.push(Region {
            label,
            area_px: n,
            bbox,
            touches_border: border,
            centroid_px: [sx / n as f64, sy / n as f64],
        });
    }
    Components { width: mask.width, height: mask.height, labels, regions }
}

/// The mask with its holes filled: every unset pixel not connected (with the connectivity
/// complementary to `foreground`) to the image border becomes set.
pub fn fill_holes(mask: &Mask, foreground: Connectivity) -> Mask {
    let background = match foreground {
        Connectivity::Eight => Connectivity::Four,
        Connectivity::Four => Connectivity::Eight,
    };
    let inverse = Mask { width: mask.width, height: mask.height, data: mask.data.iter().map(|v| !v).collect() };
    let comps = connected_components(&inverse, background);
    let mut out = mask.clone();
    for (i, l) in comps.labels.iter().enumerate() {
        if *l != 0 && !comps.regions[*l as usize - 1].touches_border {
            out.data[i] = true;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn disc_mask(w: u32, h: u32, c: (f64, f64), r: f64, hole: Option<((f64, f64), f64)>) -> Mask {
        let mut m = Mask::new(w, h);
        for y in 0..h {
            for x in 0..w {
                let d = ((x as f64 - c.0).powi(2) + (y as f64 - c.1).powi(2)).sqrt();
                let in_hole =
                    hole.is_some_and(|(hc, hr)| ((x as f64 - hc.0).powi(2) + (y as f64 - hc.1).powi(2)).sqrt() < hr);
                m.set(x, y, d < r && !in_hole);
            }
        }
        m
    }

    #[test]
    fn otsu_splits_two_modes_in_the_middle_of_the_gap() {
        let mut h = [0u64; 256];
        h[30..40].fill(100);
        h[200..210].fill(20);
        let t = otsu_threshold(&h).unwrap();
        assert!((110..=130).contains(&t), "{t}");
        let mut flat = [0u64; 256];
        flat[7] = 10;
        assert_eq!(otsu_threshold(&flat), None);
    }

    #[test]
    fn otsu_on_overlapping_modes_lies_between_them() {
        let mut h = [0u64; 256];
        for (v, count) in h.iter_mut().enumerate() {
            let a = (-((v as f64 - 60.0) / 15.0).powi(2) / 2.0).exp() * 1000.0;
            let b = (-((v as f64 - 170.0) / 20.0).powi(2) / 2.0).exp() * 300.0;
            *count = (a + b) as u64;
        }
        let t = otsu_threshold(&h).unwrap();
        assert!((95..=135).contains(&t), "{t}");
    }

    #[test]
    fn components_count_and_describe_regions() {
        let mut m = disc_mask(60, 40, (15.0, 20.0), 8.0, None);
        for y in 0..5 {
            for x in 50..60 {
                m.set(x, y, true);
            }
        }
        let c = connected_components(&m, Connectivity::Eight);
        assert_eq!(c.regions.len(), 2);
        // Raster order: the corner block (row 0) is found first.
        let (block, disc) = (&c.regions[0], &c.regions[1]);
        assert!((disc.centroid_px[0] - 15.0).abs() < 1e-9 && (disc.centroid_px[1] - 20.0).abs() < 1e-9);
        assert!(!disc.touches_border && block.touches_border);
        assert_eq!(block.area_px, 50);
        assert_eq!(block.bbox, [50, 0, 59, 4]);
        // Diagonal neighbours join under 8- but not under 4-connectivity.
        let mut d = Mask::new(3, 3);
        d.set(0, 0, true);
        d.set(1, 1, true);
        assert_eq!(connected_components(&d, Connectivity::Eight).regions.len(), 1);
        assert_eq!(connected_components(&d, Connectivity::Four).regions.len(), 2);
    }

    #[test]
    fn holes_fill_only_when_enclosed() {
        let ring = disc_mask(50, 50, (25.0, 25.0), 15.0, Some(((28.0, 25.0), 6.0)));
        let filled = fill_holes(&ring, Connectivity::Eight);
        assert_eq!(filled, disc_mask(50, 50, (25.0, 25.0), 15.0, None));
        // A C shape open to the outside keeps its notch.
        let mut c = disc_mask(50, 50, (25.0, 25.0), 15.0, Some(((25.0, 25.0), 6.0)));
        for x in 25..50 {
            for y in 23..27 {
                c.set(x, y, false);
            }
        }
        // Only pixels not reachable from the border get filled: none here.
        assert_eq!(fill_holes(&c, Connectivity::Eight), c);
        assert!(ring.boundary().len() > 50);
    }

    #[test]
    fn channels_and_thresholds() {
        let mut img = RgbImage::new(2, 1);
        img.put_pixel(0, 0, image::Rgb([200, 180, 40]));
        img.put_pixel(1, 0, image::Rgb([30, 30, 30]));
        assert_eq!(channel_values(&img, Channel::Chroma), vec![160, 0]);
        assert_eq!(channel_values(&img, Channel::Blue), vec![40, 30]);
        let luma = channel_values(&img, Channel::Luma);
        assert_eq!(luma[1], 30);
        let m = threshold_mask(&luma, 2, 1, 100, Polarity::Bright);
        assert_eq!(m.data, vec![true, false]);
        let m = threshold_mask(&luma, 2, 1, 100, Polarity::Dark);
        assert_eq!(m.data, vec![false, true]);
    }
}

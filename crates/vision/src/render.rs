//! Synthetic photos of the board: the twin's objects at known poses under a known pinhole camera,
//! with a lighting gradient, blur and noise, anti-aliased by supersampling.
//!
//! The vision chain is tested against these: the truth (each footprint's area centroid, each
//! marker's projected centre) is exact, and the camera can be tilted so that perspective matters.
//!
//! Frames: the board lies in the plane z = 0 of the board frame (SPEC §1: x to the right, y
//! along the rows), with z = x × y pointing *into* the board, so a camera above the board has
//! z < 0. The camera frame is OpenCV's (x right, y down, z forward); image coordinates put pixel
//! (i, j)'s centre at (i, j).

use super::homography::Homography;
use super::shapes::Footprint;
use super::VisionError;
use image::{Rgb, RgbImage};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

/// A pinhole camera without lens distortion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PinholeCamera {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length in pixels (square pixels).
    pub focal_px: f64,
    /// Principal point in pixels.
    pub principal: [f64; 2],
    /// Centre of projection in board mm (z < 0 is above the board).
    pub position: [f64; 3],
    /// The board point on the optical axis.
    pub target: [f64; 3],
}

impl PinholeCamera {
    /// A camera at `distance_mm` from `target` (on the board), its axis tilted by `tilt_deg` from
    /// the board's normal toward the direction `azimuth_deg` (0 = from +x, 90 = from +y), and
    /// oriented so that board +y points down the image. Principal point at the image centre.
    pub fn orbit(
        width: u32,
        height: u32,
        focal_px: f64,
        distance_mm: f64,
        tilt_deg: f64,
        azimuth_deg: f64,
        target: [f64; 2],
    ) -> Self {
        let (st, ct) = tilt_deg.to_radians().sin_cos();
        let (sa, ca) = azimuth_deg.to_radians().sin_cos();
        let position = [target[0] + distance_mm * st * ca, target[1] + distance_mm * st * sa, -distance_mm * ct];
        PinholeCamera {
            width,
            height,
            focal_px,
            principal: [(width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0],
            position,
            target: [target[0], target[1], 0.0],
        }
    }

    /// Rows of the world-to-camera rotation: camera x, y, z axes in board coordinates.
    fn axes(&self) -> Result<[[f64; 3]; 3], VisionError> {
        let d = sub(self.target, self.position);
        let z = normalise(d).ok_or(VisionError::InvalidParameter {
            field: "camera target",
            value: format!("{:?}", self.target),
            accepted: "a point other than the camera position",
        })?;
        let hint = [0.0, 1.0, 0.0];
        let y = normalise(sub(hint, scale(z, dot(hint, z)))).ok_or(VisionError::InvalidParameter {
            field: "camera axis",
            value: format!("{z:?}"),
            accepted: "not parallel to the board's y axis",
        })?;
        let x = cross(y, z);
        Ok([x, y, z])
    }

    /// Projects a board-frame point (mm) to pixels; `None` behind the camera.
    pub fn project(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        let r = self.axes().ok()?;
        let d = sub(p, self.position);
        let c = [dot(r[0], d), dot(r[1], d), dot(r[2], d)];
        (c[2] > 1e-9)
            .then(|| [self.focal_px * c[0] / c[2] + self.principal[0], self.focal_px * c[1] / c[2] + self.principal[1]])
    }

    /// The homography from board mm (plane z = 0) to image pixels.
    pub fn board_to_image(&self) -> Result<Homography, VisionError> {
        let r = self.axes()?;
        let t = [-dot(r[0], self.position), -dot(r[1], self.position), -dot(r[2], self.position)];
        let (f, [cx, cy]) = (self.focal_px, self.principal);
        // K [r1 r2 t], with r1, r2 the rotation's first two columns.
        let col = |k: usize| [r[0][k], r[1][k], r[2][k]];
        let (r1, r2) = (col(0), col(1));
        let row = |i: usize| [r1[i], r2[i], t[i]];
        let (a, b, c) = (row(0), row(1), row(2));
        Ok(Homography {
            m: [
                [f * a[0] + cx * c[0], f * a[1] + cx * c[1], f * a[2] + cx * c[2]],
                [f * b[0] + cy * c[0], f * b[1] + cy * c[1], f * b[2] + cy * c[2]],
                c,
            ],
        })
    }
}

/// One object on the board.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneObject {
    /// Its footprint, already placed in board mm.
    pub footprint: Footprint,
    /// Its colour.
    pub colour: [u8; 3],
}

/// What to draw and how to degrade it.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// The camera.
    pub camera: PinholeCamera,
    /// Half the board's side in mm (75 for the 4x4 board of SPEC §1).
    pub board_half_mm: f64,
    /// Board surface colour.
    pub board_colour: [u8; 3],
    /// Colour of the coils' squares seen through the foam (30 mm, pitch 37.5 mm); `None` hides them.
    pub coil_colour: Option<[u8; 3]>,
    /// Everything outside the board.
    pub table_colour: [u8; 3],
    /// Fiducial marker centres in board mm (white square with a black square of half the side).
    pub markers: Vec<[f64; 2]>,
    /// Marker side in mm.
    pub marker_side_mm: f64,
    /// Objects, later ones drawn over earlier ones.
    pub objects: Vec<SceneObject>,
    /// Illumination gain at the image centre.
    pub light_gain: f64,
    /// Gain change across the image width and height (e.g. `[0.3, -0.2]`: 30 % brighter at the
    /// right edge than at the left).
    pub light_gradient: [f64; 2],
    /// Gaussian blur sigma in pixels (0 = none).
    pub blur_sigma_px: f64,
    /// Gaussian noise sigma in grey levels (0 = none).
    pub noise_sigma: f64,
    /// Noise seed.
    pub seed: u64,
    /// Samples per pixel along each axis (anti-aliasing), at least 1.
    pub supersample: u32,
}

impl Scene {
    /// The kit board (150 mm square, dark, with faint coils) on a dark table with four 18 mm
    /// markers at (±95, ±95) mm, a 25 % lighting gradient, blur 0.8 px, noise 3 levels, 3x3 AA.
    pub fn kit(camera: PinholeCamera) -> Scene {
        Scene {
            camera,
            board_half_mm: 75.0,
            board_colour: [38, 40, 44],
            coil_colour: Some([52, 48, 46]),
            table_colour: [22, 22, 24],
            markers: vec![[-95.0, -95.0], [95.0, -95.0], [95.0, 95.0], [-95.0, 95.0]],
            marker_side_mm: 18.0,
            objects: Vec::new(),
            light_gain: 1.0,
            light_gradient: [0.25, -0.15],
            blur_sigma_px: 0.8,
            noise_sigma: 3.0,
            seed: 1,
            supersample: 3,
        }
    }

    /// The colour of the scene at a board point.
    fn colour_at(&self, q: [f64; 2], boxes: &[[f64; 4]]) -> [u8; 3] {
        for (o, b) in self.objects.iter().zip(boxes).rev() {
            if q[0] >= b[0] && q[0] <= b[2] && q[1] >= b[1] && q[1] <= b[3] && o.footprint.contains(q) {
                return o.colour;
            }
        }
        let half = self.marker_side_mm / 2.0;
        for m in &self.markers {
            let (dx, dy) = ((q[0] - m[0]).abs(), (q[1] - m[1]).abs());
            if dx <= half && dy <= half {
                return if dx <= half / 2.0 && dy <= half / 2.0 { [15, 15, 15] } else { [245, 245, 240] };
            }
        }
        let h = self.board_half_mm;
        if q[0].abs() > h || q[1].abs() > h {
            return self.table_colour;
        }
        if let Some(coil) = self.coil_colour {
            let pitch = 37.5;
            let (u, v) = ((q[0] + h).rem_euclid(pitch), (q[1] + h).rem_euclid(pitch));
            if (u - pitch / 2.0).abs() <= 15.0 && (v - pitch / 2.0).abs() <= 15.0 {
                return coil;
            }
        }
        self.board_colour
    }
}

/// The most pixels a rendered photo may have (`width * height`, 2^24 = 16,777,216: 4096 x 4096;
/// the buffer holds 12 bytes a pixel).
pub const MAX_RENDER_PIXELS: u64 = 1 << 24;

/// The most sub-pixel samples per pixel side ([`Scene::supersample`]).
pub const MAX_SUPERSAMPLE: u32 = 16;

/// Renders the scene (deterministic for a given seed). The image is at most
/// [`MAX_RENDER_PIXELS`] and the supersampling at most [`MAX_SUPERSAMPLE`], checked before
/// anything is allocated.
pub fn render(scene: &Scene) -> Result<RgbImage, VisionError> {
    let cam = &scene.camera;
    if cam.width == 0 || cam.height == 0 || scene.supersample == 0 {
        return Err(VisionError::InvalidParameter {
            field: "image size / supersample",
            value: format!("{}x{} / {}", cam.width, cam.height, scene.supersample),
            accepted: "at least 1",
        });
    }
    if cam.width as u64 * cam.height as u64 > MAX_RENDER_PIXELS {
        return Err(VisionError::InvalidParameter {
            field: "image size (--width x --height)",
            value: format!("{}x{}", cam.width, cam.height),
            accepted: "width * height <= 16777216 pixels (MAX_RENDER_PIXELS, e.g. 4096x4096)",
        });
    }
    if scene.supersample > MAX_SUPERSAMPLE {
        return Err(VisionError::InvalidParameter {
            field: "supersample",
            value: scene.supersample.to_string(),
            accepted: "1..=16 (MAX_SUPERSAMPLE)",
        });
    }
    let to_board = cam.board_to_image()?.inverse()?;
    let boxes: Vec<[f64; 4]> = scene.objects.iter().map(|o| o.footprint.bounds()).collect();
    let (w, h, ss) = (cam.width as usize, cam.height as usize, scene.supersample as usize);
    let mut buf = vec![[0.0f32; 3]; w * h];
    let inv = 1.0 / (ss * ss) as f32;
    for y in 0..h {
        for x in 0..w {
            let mut acc = [0.0f32; 3];
            for sy in 0..ss {
                for sx in 0..ss {
                    let p = [
                        x as f64 - 0.5 + (sx as f64 + 0.5) / ss as f64,
                        y as f64 - 0.5 + (sy as f64 + 0.5) / ss as f64,
                    ];
                    let [bx, by, bw] = to_board.apply_homogeneous(p);
                    let c =
                        if bw.abs() < 1e-12 { scene.table_colour } else { scene.colour_at([bx / bw, by / bw], &boxes) };
                    for k in 0..3 {
                        acc[k] += c[k] as f32;
                    }
                }
            }
            let gain = scene.light_gain
                + scene.light_gradient[0] * (x as f64 / w as f64 - 0.5)
                + scene.light_gradient[1] * (y as f64 / h as f64 - 0.5);
            buf[y * w + x] = acc.map(|v| v * inv * gain as f32);
        }
    }
    if scene.blur_sigma_px > 0.0 {
        gaussian_blur(&mut buf, w, h, scene.blur_sigma_px);
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(scene.seed);
    let noise = Normal::new(0.0f32, scene.noise_sigma.max(0.0) as f32).map_err(|_| VisionError::InvalidParameter {
        field: "noise sigma",
        value: scene.noise_sigma.to_string(),
        accepted: "a finite number >= 0",
    })?;
    let mut img = RgbImage::new(cam.width, cam.height);
    for (i, px) in buf.iter().enumerate() {
        let v = px.map(|c| {
            let n = if scene.noise_sigma > 0.0 { noise.sample(&mut rng) } else { 0.0 };
            (c + n).round().clamp(0.0, 255.0) as u8
        });
        img.put_pixel((i % w) as u32, (i / w) as u32, Rgb(v));
    }
    Ok(img)
}

/// Separable Gaussian blur with clamped edges.
fn gaussian_blur(buf: &mut [[f32; 3]], w: usize, h: usize, sigma: f64) {
    let r = (3.0 * sigma).ceil() as i64;
    let mut k: Vec<f32> = (-r..=r).map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp() as f32).collect();
    let s: f32 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= s);
    let mut tmp = vec![[0.0f32; 3]; w * h];
    blur_pass(buf, &mut tmp, w, h, &k, true);
    blur_pass(&tmp, buf, w, h, &k, false);
}

/// One separable pass of the kernel `k` (odd length) from `src` into `dst`: along the rows
/// (`horizontal`) or the columns, edges clamped.
fn blur_pass(src: &[[f32; 3]], dst: &mut [[f32; 3]], w: usize, h: usize, k: &[f32], horizontal: bool) {
    let r = (k.len() / 2) as i64;
    for y in 0..h {
        for x in 0..w {
            let mut acc = [0.0f32; 3];
            for (j, kv) in k.iter().enumerate() {
                let d = j as i64 - r;
                let p = if horizontal {
                    src[y * w + (x as i64 + d).clamp(0, w as i64 - 1) as usize]
                } else {
                    src[(y as i64 + d).clamp(0, h as i64 - 1) as usize * w + x]
                };
                for c in 0..3 {
                    acc[c] += kv * p[c];
                }
            }
            dst[y * w + x] = acc;
        }
    }
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn scale(a: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
fn normalise(a: [f64; 3]) -> Option<[f64; 3]> {
    let n = dot(a, a).sqrt();
    (n > 1e-12).then(|| scale(a, 1.0 / n))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn images_past_the_pixel_limit_are_refused_before_allocating() {
        let big = Scene::kit(PinholeCamera::orbit(65535, 65535, 880.0, 500.0, 20.0, 30.0, [0.0, 0.0]));
        let e = render(&big).unwrap_err().to_string();
        assert!(e.contains("65535x65535") && e.contains("MAX_RENDER_PIXELS"), "{e}");
        let mut fine = Scene::kit(PinholeCamera::orbit(8, 8, 880.0, 500.0, 20.0, 30.0, [0.0, 0.0]));
        fine.supersample = 1000;
        assert!(render(&fine).unwrap_err().to_string().contains("MAX_SUPERSAMPLE"));
        fine.supersample = 2;
        assert_eq!(render(&fine).unwrap().dimensions(), (8, 8));
    }

    #[test]
    fn homography_agrees_with_projection() {
        let cam = PinholeCamera::orbit(640, 480, 900.0, 500.0, 25.0, 40.0, [5.0, -3.0]);
        let h = cam.board_to_image().unwrap();
        for p in [[0.0, 0.0], [70.0, -60.0], [-95.0, 95.0]] {
            let a = h.apply(p).unwrap();
            let b = cam.project([p[0], p[1], 0.0]).unwrap();
            assert!((a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9, "{a:?} {b:?}");
        }
        // Top-down: board +x right, +y down, target at the principal point.
        let top = PinholeCamera::orbit(640, 480, 900.0, 500.0, 0.0, 0.0, [0.0, 0.0]);
        let c = top.project([0.0, 0.0, 0.0]).unwrap();
        assert!((c[0] - 319.5).abs() < 1e-9 && (c[1] - 239.5).abs() < 1e-9);
        let px = top.project([10.0, 0.0, 0.0]).unwrap();
        let py = top.project([0.0, 10.0, 0.0]).unwrap();
        assert!((px[0] - 319.5 - 18.0).abs() < 1e-9 && (py[1] - 239.5 - 18.0).abs() < 1e-9);
    }

    #[test]
    fn render_draws_object_markers_and_board() {
        let cam = PinholeCamera::orbit(160, 120, 220.0, 500.0, 0.0, 0.0, [0.0, 0.0]);
        let mut scene = Scene::kit(cam);
        scene.noise_sigma = 0.0;
        scene.light_gradient = [0.0, 0.0];
        scene.blur_sigma_px = 0.0;
        scene.objects.push(SceneObject { footprint: Footprint::disc(25.0), colour: [230, 200, 60] });
        let img = render(&scene).unwrap();
        let at = |p: [f64; 2]| {
            let q = cam.project([p[0], p[1], 0.0]).unwrap();
            img.get_pixel(q[0].round() as u32, q[1].round() as u32).0
        };
        assert_eq!(at([0.0, 0.0]), [230, 200, 60]);
        assert!(at([-95.0 + 7.0, -95.0])[0] > 200, "marker white ring");
        assert!(at([-95.0, -95.0])[0] < 40, "marker black centre");
        assert!(at([56.0, 0.0])[0] < 60, "board");
    }
}

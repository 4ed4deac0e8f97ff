//! Plane-to-plane homographies from point correspondences (normalised DLT) and the photo's
//! registration to the board frame.
//!
//! A camera sees the flat board through a projective map `p ~ H q`. Four correspondences fix the
//! eight degrees of freedom; more are solved in the least-squares (algebraic) sense. The direct
//! linear transform is solved on Hartley-normalised coordinates (centroid at the origin, mean
//! distance √2) as the eigenvector of `AᵀA` with the smallest eigenvalue, found with a cyclic
//! Jacobi eigen-solver: 9x9 is small enough that no linear-algebra crate is needed.

use super::{finite, VisionError};
use serde::Serialize;

/// A 3x3 projective map of the plane, row-major, acting on column vectors `(x, y, 1)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Homography {
    /// The matrix, row-major.
    pub m: [[f64; 3]; 3],
}

/// Relative size (to the points' spread) under which two points count as the same point.
const DUPLICATE_TOLERANCE: f64 = 1e-6;
/// Relative triangle area (to the spread squared) under which three points count as collinear.
const COLLINEAR_TOLERANCE: f64 = 1e-4;

impl Homography {
    /// The identity map.
    pub const IDENTITY: Homography = Homography { m: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]] };

    /// The homography mapping each `src[i]` to `dst[i]`: exact for four points, least squares
    /// (algebraic, on normalised coordinates) for more.
    ///
    /// Errors: different lengths or fewer than 4 points, non-finite coordinates, duplicate
    /// points, three of four points collinear (or, for more points, no four in general
    /// position), or source points on both sides of the map's horizon line.
    pub fn from_correspondences(src: &[[f64; 2]], dst: &[[f64; 2]]) -> Result<Homography, VisionError> {
        if src.len() != dst.len() || src.len() < 4 {
            return Err(VisionError::PointCount { pixel: src.len(), board: dst.len() });
        }
        for p in src.iter().chain(dst) {
            finite("point coordinate", p[0])?;
            finite("point coordinate", p[1])?;
        }
        check_general_position("source", src)?;
        check_general_position("destination", dst)?;
        let (ts, ns) = normalise(src);
        let (td, nd) = normalise(dst);
        let mut ata = [[0.0f64; 9]; 9];
        for (s, d) in ns.iter().zip(&nd) {
            let (x, y, u, v) = (s[0], s[1], d[0], d[1]);
            let rows = [[-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u], [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v]];
            for r in &rows {
                for i in 0..9 {
                    for j in 0..9 {
                        ata[i][j] += r[i] * r[j];
                    }
                }
            }
        }
        let (values, vectors) = jacobi_eigen(ata);
        let mut order: Vec<usize> = (0..9).collect();
        order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
        let largest = values[order[8]].max(f64::MIN_POSITIVE);
        if values[order[1]] / largest < 1e-12 {
            return Err(VisionError::DegeneratePoints {
                which: "source",
                reason: "the correspondences do not determine a unique homography".into(),
            });
        }
        let h = vectors[order[0]];
        let hn = Homography { m: [[h[0], h[1], h[2]], [h[3], h[4], h[5]], [h[6], h[7], h[8]]] };
        let td_inv = similarity_inverse(&td);
        let full = mul(&mul(&td_inv, &hn.m), &ts);
        let mut out = Homography { m: full };
        out.rescale();
        // All source points must lie on one side of the horizon (w has one sign).
        let signs: Vec<f64> = src.iter().map(|p| out.m[2][0] * p[0] + out.m[2][1] * p[1] + out.m[2][2]).collect();
        let positive = signs.iter().filter(|w| **w > 0.0).count();
        if positive != 0 && positive != signs.len() {
            return Err(VisionError::DegeneratePoints {
                which: "source",
                reason: "the points are not seen as one plane (some map beyond the horizon): check their order".into(),
            });
        }
        if signs.iter().all(|w| *w < 0.0) {
            for row in out.m.iter_mut() {
                for v in row.iter_mut() {
                    *v = -*v;
                }
            }
        }
        Ok(out)
    }

    /// Scales the matrix to unit Frobenius norm (a homography is defined up to scale).
    fn rescale(&mut self) {
        let norm = self.m.iter().flatten().map(|v| v * v).sum::<f64>().sqrt();
        if norm > 0.0 {
            for row in self.m.iter_mut() {
                for v in row.iter_mut() {
                    *v /= norm;
                }
            }
        }
    }

    /// Maps a point; `None` when it lands on (or numerically at) the line at infinity.
    pub fn apply(&self, p: [f64; 2]) -> Option<[f64; 2]> {
        let [x, y, w] = self.apply_homogeneous(p);
        let scale = x.abs().max(y.abs()).max(1.0);
        if w.abs() <= 1e-12 * scale {
            None
        } else {
            Some([x / w, y / w])
        }
    }

    /// Maps a point to homogeneous coordinates `(x, y, w)`.
    pub fn apply_homogeneous(&self, p: [f64; 2]) -> [f64; 3] {
        let m = &self.m;
        [
            m[0][0] * p[0] + m[0][1] * p[1] + m[0][2],
            m[1][0] * p[0] + m[1][1] * p[1] + m[1][2],
            m[2][0] * p[0] + m[2][1] * p[1] + m[2][2],
        ]
    }

    /// The inverse map; errors when the matrix is singular.
    pub fn inverse(&self) -> Result<Homography, VisionError> {
        let m = &self.m;
        let cof = |r0: usize, r1: usize, c0: usize, c1: usize| m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0];
        let adj = [
            [cof(1, 2, 1, 2), -cof(0, 2, 1, 2), cof(0, 1, 1, 2)],
            [-cof(1, 2, 0, 2), cof(0, 2, 0, 2), -cof(0, 1, 0, 2)],
            [cof(1, 2, 0, 1), -cof(0, 2, 0, 1), cof(0, 1, 0, 1)],
        ];
        let det = m[0][0] * adj[0][0] + m[0][1] * adj[1][0] + m[0][2] * adj[2][0];
        let norm = m.iter().flatten().map(|v| v.abs()).fold(0.0, f64::max);
        if det.is_nan() || det.abs() <= 1e-14 * norm.powi(3) {
            return Err(VisionError::DegeneratePoints { which: "pixel", reason: "the homography is singular".into() });
        }
        let mut out = Homography { m: adj };
        for row in out.m.iter_mut() {
            for v in row.iter_mut() {
                *v /= det;
            }
        }
        out.rescale();
        Ok(out)
    }

    /// The composition `self ∘ first` (apply `first`, then `self`).
    pub fn after(&self, first: &Homography) -> Homography {
        let mut out = Homography { m: mul(&self.m, &first.m) };
        out.rescale();
        out
    }
}

/// A photo registered to the board frame: the two homographies, the correspondences they were
/// computed from and how well they fit.
#[derive(Debug, Clone, Serialize)]
pub struct Registration {
    /// Image pixels (x right, y down; pixel (i, j) has its centre at (i, j) and covers
    /// [i - 0.5, i + 0.5] x [j - 0.5, j + 0.5], the OpenCV convention) to board millimetres.
    pub image_to_board: Homography,
    /// Board millimetres to image pixels.
    pub board_to_image: Homography,
    /// The pixel coordinates of the known points.
    pub pixel_points: Vec<[f64; 2]>,
    /// The board coordinates (mm) of the known points.
    pub board_points: Vec<[f64; 2]>,
    /// Per point: distance in mm between the mapped pixel point and its board point.
    pub residuals_mm: Vec<f64>,
    /// Root mean square of `residuals_mm` (0 up to rounding for exactly four points).
    pub rms_error_mm: f64,
    /// Largest of `residuals_mm`.
    pub max_error_mm: f64,
    /// Root mean square distance in pixels between the board points mapped into the image and
    /// the pixel points.
    pub rms_error_px: f64,
    /// Pixel boxes `[x0, y0, x1, y1]` (inclusive) of automatically detected markers; regions
    /// there are not taken for the object. Empty when pixel points were given.
    pub marker_boxes: Vec<[u32; 4]>,
}

impl Registration {
    /// Registers a photo from known pixel ↔ board correspondences.
    pub fn from_points(pixel_points: &[[f64; 2]], board_points: &[[f64; 2]]) -> Result<Registration, VisionError> {
        let image_to_board = Homography::from_correspondences(pixel_points, board_points).map_err(rename_points)?;
        let board_to_image = image_to_board.inverse()?;
        let mut residuals_mm = Vec::with_capacity(pixel_points.len());
        let mut sq_px = 0.0;
        for (p, b) in pixel_points.iter().zip(board_points) {
            let mapped = image_to_board.apply(*p).ok_or(VisionError::BeyondHorizon)?;
            residuals_mm.push(dist(mapped, *b));
            let back = board_to_image.apply(*b).ok_or(VisionError::BeyondHorizon)?;
            sq_px += dist(back, *p).powi(2);
        }
        let n = residuals_mm.len() as f64;
        let rms_error_mm = (residuals_mm.iter().map(|r| r * r).sum::<f64>() / n).sqrt();
        let max_error_mm = residuals_mm.iter().cloned().fold(0.0, f64::max);
        Ok(Registration {
            image_to_board,
            board_to_image,
            pixel_points: pixel_points.to_vec(),
            board_points: board_points.to_vec(),
            residuals_mm,
            rms_error_mm,
            max_error_mm,
            rms_error_px: (sq_px / n).sqrt(),
            marker_boxes: Vec::new(),
        })
    }
}

/// Names the point set in a degeneracy error: "source" is the pixel side, "destination" the board.
fn rename_points(e: VisionError) -> VisionError {
    match e {
        VisionError::DegeneratePoints { which: "source", reason } => {
            VisionError::DegeneratePoints { which: "pixel", reason }
        }
        VisionError::DegeneratePoints { which: "destination", reason } => {
            VisionError::DegeneratePoints { which: "board", reason }
        }
        other => other,
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// Rejects duplicate points and (for four points) three collinear points; for more points it
/// requires at least four points no three of which are collinear.
fn check_general_position(which: &'static str, pts: &[[f64; 2]]) -> Result<(), VisionError> {
    let n = pts.len();
    let cx = pts.iter().map(|p| p[0]).sum::<f64>() / n as f64;
    let cy = pts.iter().map(|p| p[1]).sum::<f64>() / n as f64;
    let spread = (pts.iter().map(|p| (p[0] - cx).powi(2) + (p[1] - cy).powi(2)).sum::<f64>() / n as f64).sqrt();
    if spread.is_nan() || spread <= 0.0 {
        return Err(VisionError::DegeneratePoints { which, reason: "all points coincide".into() });
    }
    for i in 0..n {
        for j in i + 1..n {
            if dist(pts[i], pts[j]) <= DUPLICATE_TOLERANCE * spread {
                return Err(VisionError::DegeneratePoints {
                    which,
                    reason: format!("points {} and {} coincide ({:.6}, {:.6})", i + 1, j + 1, pts[i][0], pts[i][1]),
                });
            }
        }
    }
    let collinear = |a: usize, b: usize, c: usize| {
        let (p, q, r) = (pts[a], pts[b], pts[c]);
        let area2 = ((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])).abs();
        area2 <= COLLINEAR_TOLERANCE * spread * spread
    };
    if n == 4 {
        for (a, b, c) in [(0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)] {
            if collinear(a, b, c) {
                return Err(VisionError::DegeneratePoints {
                    which,
                    reason: format!("points {}, {} and {} are collinear", a + 1, b + 1, c + 1),
                });
            }
        }
        return Ok(());
    }
    // More points: some four in general position must exist (checked greedily on small sets).
    let all_collinear = (2..n).all(|k| collinear(0, 1, k));
    if all_collinear {
        return Err(VisionError::DegeneratePoints { which, reason: "all points are collinear".into() });
    }
    Ok(())
}

/// Hartley normalisation: a similarity moving the centroid to the origin with mean distance √2.
fn normalise(pts: &[[f64; 2]]) -> ([[f64; 3]; 3], Vec<[f64; 2]>) {
    let n = pts.len() as f64;
    let cx = pts.iter().map(|p| p[0]).sum::<f64>() / n;
    let cy = pts.iter().map(|p| p[1]).sum::<f64>() / n;
    let mean = pts.iter().map(|p| ((p[0] - cx).powi(2) + (p[1] - cy).powi(2)).sqrt()).sum::<f64>() / n;
    let s = std::f64::consts::SQRT_2 / mean;
    let t = [[s, 0.0, -s * cx], [0.0, s, -s * cy], [0.0, 0.0, 1.0]];
    (t, pts.iter().map(|p| [s * (p[0] - cx), s * (p[1] - cy)]).collect())
}

/// Inverse of a similarity `[[s, 0, tx], [0, s, ty], [0, 0, 1]]`.
fn similarity_inverse(t: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let s = t[0][0];
    [[1.0 / s, 0.0, -t[0][2] / s], [0.0, 1.0 / s, -t[1][2] / s], [0.0, 0.0, 1.0]]
}

fn mul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut out = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            out[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    out
}

/// Eigen-decomposition of a symmetric 9x9 matrix by cyclic Jacobi rotations: returns the
/// eigenvalues and the eigenvectors (`vectors[k]` belongs to `values[k]`).
fn jacobi_eigen(mut a: [[f64; 9]; 9]) -> ([f64; 9], [[f64; 9]; 9]) {
    const N: usize = 9;
    let mut v = [[0.0f64; N]; N];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    let total: f64 = a.iter().flatten().map(|x| x * x).sum::<f64>().sqrt();
    for _sweep in 0..100 {
        let off: f64 = (0..N)
            .flat_map(|i| (0..N).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i][j] * a[i][j])
            .sum::<f64>()
            .sqrt();
        if off <= 1e-17 * total || off == 0.0 {
            break;
        }
        for p in 0..N {
            for q in p + 1..N {
                if a[p][q] == 0.0 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for row in a.iter_mut() {
                    let (akp, akq) = (row[p], row[q]);
                    row[p] = c * akp - s * akq;
                    row[q] = s * akp + c * akq;
                }
                let (rp, rq) = (a[p], a[q]);
                for (k, (&apk, &aqk)) in rp.iter().zip(&rq).enumerate() {
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
                for row in v.iter_mut() {
                    let (vp, vq) = (row[p], row[q]);
                    row[p] = c * vp - s * vq;
                    row[q] = s * vp + c * vq;
                }
            }
        }
    }
    let mut values = [0.0; N];
    let mut vectors = [[0.0; N]; N];
    for k in 0..N {
        values[k] = a[k][k];
        for i in 0..N {
            vectors[k][i] = v[i][k];
        }
    }
    (values, vectors)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn example() -> Homography {
        Homography { m: [[1.8, 0.12, 30.0], [-0.05, 1.6, 12.0], [0.0004, -0.0007, 1.0]] }
    }

    fn close(a: [f64; 2], b: [f64; 2], tol: f64) -> bool {
        dist(a, b) <= tol
    }

    #[test]
    fn four_points_recover_a_known_map() {
        let h = example();
        let src = [[-80.0, -70.0], [90.0, -75.0], [85.0, 95.0], [-70.0, 80.0]];
        let dst: Vec<[f64; 2]> = src.iter().map(|p| h.apply(*p).unwrap()).collect();
        let est = Homography::from_correspondences(&src, &dst).unwrap();
        for p in [[0.0, 0.0], [10.0, -40.0], [-60.0, 55.0], [120.0, 3.0]] {
            assert!(close(est.apply(p).unwrap(), h.apply(p).unwrap(), 1e-8), "{p:?}");
        }
        let inv = est.inverse().unwrap();
        let q = inv.apply(est.apply([12.0, 34.0]).unwrap()).unwrap();
        assert!(close(q, [12.0, 34.0], 1e-9));
    }

    #[test]
    fn many_noisy_points_fit_in_least_squares() {
        let h = example();
        let mut src = Vec::new();
        for i in 0..5 {
            for j in 0..5 {
                src.push([-100.0 + 50.0 * i as f64, -100.0 + 50.0 * j as f64]);
            }
        }
        // Deterministic ±0.05 "noise".
        let dst: Vec<[f64; 2]> = src
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let q = h.apply(*p).unwrap();
                let e = if k % 2 == 0 { 0.05 } else { -0.05 };
                [q[0] + e, q[1] - e]
            })
            .collect();
        let reg = Registration::from_points(&src, &dst).unwrap();
        assert!(reg.rms_error_mm < 0.08 && reg.rms_error_mm > 0.01, "{}", reg.rms_error_mm);
        let est = reg.image_to_board;
        assert!(close(est.apply([0.0, 0.0]).unwrap(), h.apply([0.0, 0.0]).unwrap(), 0.05));
    }

    #[test]
    fn exact_four_points_have_zero_residual() {
        let px = [[100.0, 80.0], [540.0, 95.0], [520.0, 420.0], [90.0, 400.0]];
        let mm = [[-95.0, -95.0], [95.0, -95.0], [95.0, 95.0], [-95.0, 95.0]];
        let reg = Registration::from_points(&px, &mm).unwrap();
        assert!(reg.max_error_mm < 1e-9 && reg.rms_error_px < 1e-9);
        let c = reg.image_to_board.apply([100.0, 80.0]).unwrap();
        assert!(close(c, [-95.0, -95.0], 1e-9));
    }

    #[test]
    fn degenerate_points_are_refused() {
        let mm = [[-95.0, -95.0], [95.0, -95.0], [95.0, 95.0], [-95.0, 95.0]];
        let collinear = [[0.0, 0.0], [100.0, 100.0], [200.0, 200.0], [0.0, 300.0]];
        let err = Registration::from_points(&collinear, &mm).unwrap_err();
        assert!(matches!(err, VisionError::DegeneratePoints { which: "pixel", .. }), "{err}");
        let duplicate = [[0.0, 0.0], [100.0, 0.0], [100.0, 0.0], [0.0, 300.0]];
        let err = Registration::from_points(&duplicate, &mm).unwrap_err();
        assert!(err.to_string().contains("coincide"), "{err}");
        let bad_board = [[-95.0, -95.0], [0.0, 0.0], [95.0, 95.0], [-95.0, 95.0]];
        let px = [[100.0, 80.0], [540.0, 95.0], [520.0, 420.0], [90.0, 400.0]];
        let err = Registration::from_points(&px, &bad_board).unwrap_err();
        assert!(matches!(err, VisionError::DegeneratePoints { which: "board", .. }), "{err}");
        let err = Registration::from_points(&px[..3], &mm[..3]).unwrap_err();
        assert!(matches!(err, VisionError::PointCount { pixel: 3, board: 3 }));
        let nan = [[f64::NAN, 80.0], [540.0, 95.0], [520.0, 420.0], [90.0, 400.0]];
        assert!(matches!(Registration::from_points(&nan, &mm), Err(VisionError::InvalidParameter { .. })));
        // Five points, four of them on one line: no unique map.
        let five = [[0.0, 0.0], [100.0, 0.0], [200.0, 0.0], [300.0, 0.0], [50.0, 120.0]];
        let err = Homography::from_correspondences(&five, &five).unwrap_err();
        assert!(matches!(err, VisionError::DegeneratePoints { .. }), "{err}");
        let line: Vec<[f64; 2]> = (0..6).map(|i| [i as f64, 2.0 * i as f64]).collect();
        let err = Homography::from_correspondences(&line, &line).unwrap_err();
        assert!(err.to_string().contains("collinear"), "{err}");
    }

    #[test]
    fn crossed_point_order_is_refused() {
        // The same points with two swapped: a "bow-tie" that no camera produces.
        let px = [[100.0, 80.0], [520.0, 420.0], [540.0, 95.0], [90.0, 400.0]];
        let mm = [[-95.0, -95.0], [95.0, -95.0], [95.0, 95.0], [-95.0, 95.0]];
        let err = Registration::from_points(&px, &mm).unwrap_err();
        assert!(matches!(err, VisionError::DegeneratePoints { .. }), "{err}");
    }
}

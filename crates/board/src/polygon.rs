//! Polygons with holes: validation (simple rings, non-zero area), area, area centroid, rigid
//! motion, and the exact overlap area with an axis-aligned rectangle (a coil's square).
//!
//! The overlap is exact for any simple polygon: each ring is clipped against the rectangle
//! with Sutherland–Hodgman (the clip window is convex, so the clipped ring's signed area is
//! the true overlap even when the ring is concave) and the holes' overlaps are subtracted.

use serde::{Deserialize, Serialize};

/// A point or vector in the plane, mm.
pub type Point = [f64; 2];

/// The largest |coordinate| of a vertex [`Polygon::new`] accepts, mm: 10 m, some 70 times the
/// paper's 150 mm board. Within it every area (at most `(2e4)^2` mm²), centroid and overlap is
/// a finite number; a square of side 1e200 mm once overflowed its area and centred to NaN.
pub const MAX_COORDINATE_MM: f64 = 10_000.0;

/// A polygon face: one outer ring and zero or more holes. Rings are vertex lists without the
/// closing vertex repeated. After [`Polygon::new`] the outer ring runs counter-clockwise and
/// the holes clockwise.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Polygon {
    /// Outer boundary.
    pub outer: Vec<Point>,
    /// Holes, each inside the outer ring and disjoint from each other.
    #[serde(default)]
    pub holes: Vec<Vec<Point>>,
}

/// Signed area of a ring (shoelace): positive when counter-clockwise.
pub fn ring_signed_area(ring: &[Point]) -> f64 {
    let n = ring.len();
    if n < 3 {
        return 0.0;
    }
    let mut s = 0.0;
    for i in 0..n {
        let (a, b) = (ring[i], ring[(i + 1) % n]);
        s += a[0] * b[1] - b[0] * a[1];
    }
    s / 2.0
}

/// Area centroid of a ring with its signed area (`None` when the area is zero).
fn ring_centroid(ring: &[Point]) -> Option<(Point, f64)> {
    let a = ring_signed_area(ring);
    if a == 0.0 {
        return None;
    }
    let n = ring.len();
    let (mut cx, mut cy) = (0.0, 0.0);
    for i in 0..n {
        let (p, q) = (ring[i], ring[(i + 1) % n]);
        let cross = p[0] * q[1] - q[0] * p[1];
        cx += (p[0] + q[0]) * cross;
        cy += (p[1] + q[1]) * cross;
    }
    Some(([cx / (6.0 * a), cy / (6.0 * a)], a))
}

fn orient(p: Point, q: Point, r: Point) -> f64 {
    (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])
}

fn on_segment(p: Point, q: Point, r: Point) -> bool {
    r[0] >= p[0].min(q[0]) && r[0] <= p[0].max(q[0]) && r[1] >= p[1].min(q[1]) && r[1] <= p[1].max(q[1])
}

/// Whether closed segments `ab` and `cd` touch or cross.
fn segments_intersect(a: Point, b: Point, c: Point, d: Point) -> bool {
    let (d1, d2, d3, d4) = (orient(c, d, a), orient(c, d, b), orient(a, b, c), orient(a, b, d));
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0)) && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0)) {
        return true;
    }
    (d1 == 0.0 && on_segment(c, d, a))
        || (d2 == 0.0 && on_segment(c, d, b))
        || (d3 == 0.0 && on_segment(a, b, c))
        || (d4 == 0.0 && on_segment(a, b, d))
}

/// Whether `p` lies strictly inside `ring` (even–odd rule; points on the boundary may go
/// either way).
pub fn point_in_ring(ring: &[Point], p: Point) -> bool {
    let n = ring.len();
    let mut inside = false;
    let mut j = n - 1;
    for i in 0..n {
        let (a, b) = (ring[i], ring[j]);
        if (a[1] > p[1]) != (b[1] > p[1]) && p[0] < (b[0] - a[0]) * (p[1] - a[1]) / (b[1] - a[1]) + a[0] {
            inside = !inside;
        }
        j = i;
    }
    inside
}

/// Bounding box `[x_min, y_min, x_max, y_max]` of a ring (infinite, inverted, when empty).
pub fn ring_bbox(ring: &[Point]) -> [f64; 4] {
    let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
    for p in ring {
        b[0] = b[0].min(p[0]);
        b[1] = b[1].min(p[1]);
        b[2] = b[2].max(p[0]);
        b[3] = b[3].max(p[1]);
    }
    b
}

/// Why rings of points are not a polygon; `ring` is "outer ring" or "hole k".
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PolygonError {
    /// Fewer than 3 vertices.
    #[error("{ring} has {vertices} vertices; a polygon needs at least 3")]
    TooFewVertices {
        /// Which ring.
        ring: String,
        /// Its vertex count.
        vertices: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("{ring} vertex {vertex} is not a finite number")]
    NotFinite {
        /// Which ring.
        ring: String,
        /// The vertex index.
        vertex: usize,
    },
    /// A coordinate's magnitude is past [`MAX_COORDINATE_MM`].
    #[error("{ring} vertex {vertex} has coordinate {value:?} mm: accepted range is -{max}..={max} mm", max = MAX_COORDINATE_MM)]
    CoordinateOutOfRange {
        /// Which ring.
        ring: String,
        /// The vertex index.
        vertex: usize,
        /// The coordinate past the bound.
        value: f64,
    },
    /// The same vertex twice in a row.
    #[error("{ring} repeats vertex {vertex} ({point:?}) consecutively")]
    RepeatedVertex {
        /// Which ring.
        ring: String,
        /// The vertex index.
        vertex: usize,
        /// The vertex.
        point: Point,
    },
    /// Two adjacent edges fold back onto each other.
    #[error("{ring} folds back on itself at edges {} and {}", edges.0, edges.1)]
    FoldsBack {
        /// Which ring.
        ring: String,
        /// The two edges.
        edges: (usize, usize),
    },
    /// Two non-adjacent edges meet.
    #[error("{ring} is not simple: edge {} meets edge {}", edges.0, edges.1)]
    NotSimple {
        /// Which ring.
        ring: String,
        /// The two edges.
        edges: (usize, usize),
    },
    /// The ring encloses no area.
    #[error("{ring} has zero area")]
    ZeroArea {
        /// Which ring.
        ring: String,
    },
    /// Two rings touch or cross.
    #[error("rings {} and {} touch or cross (0 = outer, k = hole k-1)", rings.0, rings.1)]
    RingsTouch {
        /// The two rings (0 = outer, k = hole k-1).
        rings: (usize, usize),
    },
    /// A hole outside the outer ring.
    #[error("hole {hole} lies outside the outer ring")]
    HoleOutside {
        /// The hole's index.
        hole: usize,
    },
    /// The holes leave no area.
    #[error("the face has zero area (the holes cover it)")]
    HolesCoverFace,
    /// A hole inside another hole.
    #[error("hole {hole} lies inside hole {other}")]
    HoleInHole {
        /// The hole's index.
        hole: usize,
        /// The hole that holds it.
        other: usize,
    },
}

/// Check that a ring is simple: at least 3 vertices, finite and within
/// [`MAX_COORDINATE_MM`], no repeated consecutive vertex,
/// no two non-adjacent edges touching, and a non-zero area.
fn check_ring(ring: &[Point], what: &str) -> Result<(), PolygonError> {
    let n = ring.len();
    if n < 3 {
        return Err(PolygonError::TooFewVertices { ring: what.into(), vertices: n });
    }
    if let Some(i) = ring.iter().position(|p| !(p[0].is_finite() && p[1].is_finite())) {
        return Err(PolygonError::NotFinite { ring: what.into(), vertex: i });
    }
    for (vertex, p) in ring.iter().enumerate() {
        if let Some(&value) = p.iter().find(|v| v.abs() > MAX_COORDINATE_MM) {
            return Err(PolygonError::CoordinateOutOfRange { ring: what.into(), vertex, value });
        }
    }
    for i in 0..n {
        if ring[i] == ring[(i + 1) % n] {
            return Err(PolygonError::RepeatedVertex { ring: what.into(), vertex: i, point: ring[i] });
        }
    }
    for i in 0..n {
        let (a, b) = (ring[i], ring[(i + 1) % n]);
        for j in i + 1..n {
            // Adjacent edges share a vertex; they only fail if they fold back onto each other.
            let adjacent = j == i + 1 || (i == 0 && j == n - 1);
            let (c, d) = (ring[j], ring[(j + 1) % n]);
            if adjacent {
                let (shared, other_a, other_b) = if j == i + 1 { (b, a, d) } else { (a, b, c) };
                if orient(shared, other_a, other_b) == 0.0
                    && (other_a[0] - shared[0]) * (other_b[0] - shared[0])
                        + (other_a[1] - shared[1]) * (other_b[1] - shared[1])
                        > 0.0
                {
                    return Err(PolygonError::FoldsBack { ring: what.into(), edges: (i, j) });
                }
            } else if segments_intersect(a, b, c, d) {
                return Err(PolygonError::NotSimple { ring: what.into(), edges: (i, j) });
            }
        }
    }
    if ring_signed_area(ring).abs() < 1e-9 {
        return Err(PolygonError::ZeroArea { ring: what.into() });
    }
    Ok(())
}

impl Polygon {
    /// Build and validate a polygon: every vertex within [`MAX_COORDINATE_MM`], every ring
    /// simple with non-zero area, holes inside the outer ring, rings not touching each other,
    /// a positive face area. Orients the outer ring counter-clockwise
    /// and the holes clockwise.
    pub fn new(outer: Vec<Point>, holes: Vec<Vec<Point>>) -> Result<Self, PolygonError> {
        check_ring(&outer, "outer ring")?;
        for (h, hole) in holes.iter().enumerate() {
            check_ring(hole, &format!("hole {h}"))?;
        }
        let mut rings: Vec<&[Point]> = vec![&outer];
        rings.extend(holes.iter().map(|h| h.as_slice()));
        for i in 0..rings.len() {
            for j in i + 1..rings.len() {
                let (r, s) = (rings[i], rings[j]);
                for a in 0..r.len() {
                    for c in 0..s.len() {
                        if segments_intersect(r[a], r[(a + 1) % r.len()], s[c], s[(c + 1) % s.len()]) {
                            return Err(PolygonError::RingsTouch { rings: (i, j) });
                        }
                    }
                }
            }
        }
        for (h, hole) in holes.iter().enumerate() {
            if !point_in_ring(&outer, hole[0]) {
                return Err(PolygonError::HoleOutside { hole: h });
            }
            for (g, other) in holes.iter().enumerate() {
                if g != h && point_in_ring(other, hole[0]) {
                    return Err(PolygonError::HoleInHole { hole: h, other: g });
                }
            }
        }
        let mut outer = outer;
        if ring_signed_area(&outer) < 0.0 {
            outer.reverse();
        }
        let holes = holes
            .into_iter()
            .map(|mut h| {
                if ring_signed_area(&h) > 0.0 {
                    h.reverse();
                }
                h
            })
            .collect();
        let p = Polygon { outer, holes };
        if p.area().is_nan() || p.area() < 1e-9 {
            return Err(PolygonError::HolesCoverFace);
        }
        Ok(p)
    }

    /// Face area (outer minus holes), mm².
    pub fn area(&self) -> f64 {
        ring_signed_area(&self.outer).abs() - self.holes.iter().map(|h| ring_signed_area(h).abs()).sum::<f64>()
    }

    /// Area centroid of the face with the holes taken out: the geometric centre that is the
    /// ground truth of the data sets.
    pub fn centroid(&self) -> Point {
        let mut sx = 0.0;
        let mut sy = 0.0;
        let mut sa = 0.0;
        for ring in std::iter::once(&self.outer).chain(self.holes.iter()) {
            if let Some((c, a)) = ring_centroid(ring) {
                // Outer is CCW (a > 0), holes CW (a < 0): signed areas subtract the holes.
                sx += c[0] * a;
                sy += c[1] * a;
                sa += a;
            }
        }
        [sx / sa, sy / sa]
    }

    /// Apply `p -> R(theta) p + offset` to every vertex (theta in radians, counter-clockwise).
    pub fn transformed(&self, theta: f64, offset: Point) -> Polygon {
        let (s, c) = theta.sin_cos();
        let f = |p: &Point| [c * p[0] - s * p[1] + offset[0], s * p[0] + c * p[1] + offset[1]];
        Polygon {
            outer: self.outer.iter().map(f).collect(),
            holes: self.holes.iter().map(|h| h.iter().map(f).collect()).collect(),
        }
    }

    /// The same polygon moved so that its centroid is at the origin.
    pub fn centred(&self) -> Polygon {
        let c = self.centroid();
        self.transformed(0.0, [-c[0], -c[1]])
    }

    /// Bounding box `[x_min, y_min, x_max, y_max]` of the outer ring.
    pub fn bbox(&self) -> [f64; 4] {
        ring_bbox(&self.outer)
    }

    /// Exact area of the face inside the axis-aligned rectangle `[x_min, y_min, x_max, y_max]`.
    pub fn overlap_with_rect(&self, rect: [f64; 4]) -> f64 {
        let b = self.bbox();
        if b[2] <= rect[0] || b[0] >= rect[2] || b[3] <= rect[1] || b[1] >= rect[3] {
            return 0.0;
        }
        let mut scratch = (Vec::with_capacity(self.outer.len() + 8), Vec::with_capacity(self.outer.len() + 8));
        let outer = clip_ring_area(&self.outer, rect, &mut scratch);
        let holes: f64 = self.holes.iter().map(|h| clip_ring_area(h, rect, &mut scratch)).sum();
        (outer - holes).max(0.0)
    }
}

/// |area| of `ring` clipped to `rect` by Sutherland–Hodgman against the four half-planes.
fn clip_ring_area(ring: &[Point], rect: [f64; 4], scratch: &mut (Vec<Point>, Vec<Point>)) -> f64 {
    let (cur, next) = scratch;
    cur.clear();
    cur.extend_from_slice(ring);
    // (axis, bound, keep when coordinate >= bound?)
    let planes = [(0usize, rect[0], true), (0, rect[2], false), (1, rect[1], true), (1, rect[3], false)];
    for &(axis, bound, keep_above) in &planes {
        next.clear();
        let n = cur.len();
        if n == 0 {
            return 0.0;
        }
        let inside = |p: &Point| if keep_above { p[axis] >= bound } else { p[axis] <= bound };
        for i in 0..n {
            let (p, q) = (cur[i], cur[(i + 1) % n]);
            let (pin, qin) = (inside(&p), inside(&q));
            if pin {
                next.push(p);
            }
            if pin != qin {
                let t = (bound - p[axis]) / (q[axis] - p[axis]);
                let mut x = [p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])];
                x[axis] = bound;
                next.push(x);
            }
        }
        std::mem::swap(cur, next);
    }
    ring_signed_area(cur).abs()
}

/// A regular `n`-gon of circumradius `r` centred at the origin, first vertex at angle
/// `phase` (radians).
pub fn regular_polygon(n: usize, r: f64, phase: f64) -> Vec<Point> {
    (0..n)
        .map(|i| {
            let a = phase + std::f64::consts::TAU * i as f64 / n as f64;
            [r * a.cos(), r * a.sin()]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(x0: f64, y0: f64, s: f64) -> Vec<Point> {
        vec![[x0, y0], [x0 + s, y0], [x0 + s, y0 + s], [x0, y0 + s]]
    }

    #[test]
    fn area_and_centroid_with_hole() {
        let p = Polygon::new(square(0.0, 0.0, 10.0), vec![square(1.0, 1.0, 2.0)]).unwrap();
        assert!((p.area() - 96.0).abs() < 1e-12);
        // Hand: (100*(5,5) - 4*(2,2)) / 96 = (492/96, 492/96).
        let c = p.centroid();
        assert!((c[0] - 492.0 / 96.0).abs() < 1e-12 && (c[1] - 492.0 / 96.0).abs() < 1e-12);
    }

    #[test]
    fn clockwise_input_is_reoriented() {
        let mut r = square(0.0, 0.0, 2.0);
        r.reverse();
        let p = Polygon::new(r, vec![]).unwrap();
        assert!(ring_signed_area(&p.outer) > 0.0);
        assert_eq!(p.area(), 4.0);
    }

    #[test]
    fn refuses_bad_polygons() {
        let bowtie = vec![[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]];
        assert!(Polygon::new(bowtie, vec![]).unwrap_err().to_string().contains("not simple"));
        let flat = vec![[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]];
        assert!(Polygon::new(flat, vec![]).is_err());
        assert!(Polygon::new(vec![[0.0, 0.0], [1.0, 0.0]], vec![]).is_err());
        let outside = Polygon::new(square(0.0, 0.0, 1.0), vec![square(5.0, 5.0, 1.0)]);
        assert_eq!(outside.unwrap_err().to_string(), "hole 0 lies outside the outer ring");
        let crossing = Polygon::new(square(0.0, 0.0, 2.0), vec![square(1.0, 1.0, 2.0)]);
        assert!(crossing.is_err());
    }

    #[test]
    fn coordinates_past_ten_metres_are_refused() {
        let huge = Polygon::new(square(0.0, 0.0, 1e200), vec![]).unwrap_err();
        assert_eq!(
            huge.to_string(),
            "outer ring vertex 1 has coordinate 1e200 mm: accepted range is -10000..=10000 mm"
        );
        assert!(matches!(huge, PolygonError::CoordinateOutOfRange { vertex: 1, .. }));
        let hole = Polygon::new(square(0.0, 0.0, 10.0), vec![vec![[1.0, 1.0], [2.0, 1.0], [1.0, -10_000.5]]]);
        assert!(
            matches!(hole, Err(PolygonError::CoordinateOutOfRange { ref ring, vertex: 2, value }) if ring == "hole 0" && value == -10_000.5)
        );
        // The largest accepted square: area, centroid and centring stay finite.
        let p = Polygon::new(square(-MAX_COORDINATE_MM, -MAX_COORDINATE_MM, 2.0 * MAX_COORDINATE_MM), vec![]).unwrap();
        assert_eq!(p.area(), 4e8);
        let c = p.centred();
        assert!(c.outer.iter().flatten().all(|v| v.is_finite()) && c.centroid() == [0.0, 0.0]);
    }

    #[test]
    fn overlap_exact_cases() {
        let p = Polygon::new(square(0.0, 0.0, 10.0), vec![]).unwrap();
        assert!((p.overlap_with_rect([5.0, 5.0, 20.0, 20.0]) - 25.0).abs() < 1e-12);
        assert_eq!(p.overlap_with_rect([20.0, 20.0, 30.0, 30.0]), 0.0);
        assert!((p.overlap_with_rect([-5.0, -5.0, 15.0, 15.0]) - 100.0).abs() < 1e-12);
        // Concave L of unit squares (3 squares), rect covering the corner square and half the arms.
        let l =
            Polygon::new(vec![[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, 1.0], [1.0, 2.0], [0.0, 2.0]], vec![]).unwrap();
        assert!((l.overlap_with_rect([0.5, 0.5, 2.0, 2.0]) - 1.25).abs() < 1e-12);
        // Hole in the rect subtracts.
        let h = Polygon::new(square(0.0, 0.0, 10.0), vec![square(4.0, 4.0, 2.0)]).unwrap();
        assert!((h.overlap_with_rect([3.0, 3.0, 7.0, 7.0]) - 12.0).abs() < 1e-12);
    }

    #[test]
    fn rotation_keeps_area_and_moves_centroid() {
        let p = Polygon::new(square(-1.0, -1.0, 2.0), vec![]).unwrap();
        let q = p.transformed(0.3, [5.0, -2.0]);
        assert!((q.area() - 4.0).abs() < 1e-12);
        let c = q.centroid();
        assert!((c[0] - 5.0).abs() < 1e-12 && (c[1] + 2.0).abs() < 1e-12);
    }
}

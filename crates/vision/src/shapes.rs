//! Contact footprints as polygons with holes, in board millimetres: the objects of SPEC §2 (and a
//! ring), drawn by [`super::render`] and used as exact truth (area centroid by the shoelace
//! formula) in the tests of the vision chain.
//!
//! The kit's polyomino outlines come from the board twin ([`ncasense_board::objects::outlines`]),
//! so the camera and the twin draw the same objects, and so do the regular polygons, the
//! even-odd inside test and the bounding box ([`ncasense_board::polygon`]); the area and centroid
//! of rings with holes of either orientation stay local.

use ncasense_board::objects::{outlines, UNIT_MM};
use ncasense_board::polygon::{point_in_ring, regular_polygon, ring_bbox};

/// A flat shape: one outer ring and any number of holes (each a closed vertex list, either
/// orientation). A point is inside when it is inside the outer ring and inside no hole.
#[derive(Debug, Clone, PartialEq)]
pub struct Footprint {
    /// The outer boundary.
    pub outer: Vec<[f64; 2]>,
    /// The holes.
    pub holes: Vec<Vec<[f64; 2]>>,
}

/// Vertices used for a disc's polygon (the truth is the polygon's own centroid, so the exact
/// count only has to make the outline look round).
const DISC_VERTICES: usize = 180;

impl Footprint {
    /// A polygon without holes.
    pub fn polygon(outer: Vec<[f64; 2]>) -> Footprint {
        Footprint { outer, holes: Vec::new() }
    }

    /// A disc of `radius` mm centred at the origin.
    pub fn disc(radius: f64) -> Footprint {
        Footprint::polygon(circle([0.0, 0.0], radius))
    }

    /// A ring: outer disc of `outer` mm radius at the origin, with a hole of radius `inner`
    /// centred at `hole_centre` (at the origin for a concentric ring).
    pub fn ring(outer: f64, inner: f64, hole_centre: [f64; 2]) -> Footprint {
        Footprint { outer: circle([0.0, 0.0], outer), holes: vec![circle(hole_centre, inner)] }
    }

    /// A square of side `side` mm centred at the origin.
    pub fn square(side: f64) -> Footprint {
        let h = side / 2.0;
        Footprint::polygon(vec![[-h, -h], [h, -h], [h, h], [-h, h]])
    }

    /// A regular hexagon of circumradius `r` mm centred at the origin.
    pub fn hexagon(r: f64) -> Footprint {
        Footprint::polygon(regular_polygon(6, r, 0.0))
    }

    /// A polyomino outline given in unit squares, scaled by `unit` mm.
    pub fn polyomino(outline: &[[f64; 2]], unit: f64) -> Footprint {
        Footprint::polygon(outline.iter().map(|p| [p[0] * unit, p[1] * unit]).collect())
    }

    /// The objects of SPEC §2 by name (A, B, H, J, L, S, T, Z, X, O, I), with 25 mm unit squares.
    ///
    /// The polyomino outlines are the board twin's ([`outlines`]), in the same units and vertex
    /// order but not re-centred: a polyomino's unit-square origin stays at the origin here,
    /// while the twin's [`ObjectShape`](ncasense_board::objects::ObjectShape) moves its face's
    /// centroid there. The disc, square and hexagon are centred on the origin in both.
    pub fn kit_object(name: char) -> Option<Footprint> {
        let outline: &[[f64; 2]] = match name.to_ascii_uppercase() {
            'A' => return Some(Footprint::disc(25.0)),
            'B' => return Some(Footprint::square(72.0)),
            'H' => return Some(Footprint::hexagon(25.0)),
            'L' => &outlines::L,
            'J' => &outlines::J,
            'S' => &outlines::S,
            'Z' => &outlines::Z,
            'T' => &outlines::T,
            'O' => &outlines::O,
            'I' => &outlines::I,
            'X' => &outlines::X,
            _ => return None,
        };
        Some(Footprint::polyomino(outline, UNIT_MM))
    }

    /// The shape rotated by `angle_deg` about the origin, then moved by `offset` mm.
    pub fn placed(&self, offset: [f64; 2], angle_deg: f64) -> Footprint {
        let (s, c) = angle_deg.to_radians().sin_cos();
        let map = |p: &[f64; 2]| [c * p[0] - s * p[1] + offset[0], s * p[0] + c * p[1] + offset[1]];
        Footprint {
            outer: self.outer.iter().map(map).collect(),
            holes: self.holes.iter().map(|h| h.iter().map(map).collect()).collect(),
        }
    }

    /// The shape with its holes filled.
    pub fn without_holes(&self) -> Footprint {
        Footprint::polygon(self.outer.clone())
    }

    /// Area (mm²) and area centroid (mm) of the shape, holes subtracted.
    pub fn area_centroid(&self) -> (f64, [f64; 2]) {
        let (a, cx, cy) = ring_moments(&self.outer);
        let (mut area, mut mx, mut my) = (a.abs(), cx * a.signum(), cy * a.signum());
        for h in &self.holes {
            let (a, cx, cy) = ring_moments(h);
            area -= a.abs();
            mx -= cx * a.signum();
            my -= cy * a.signum();
        }
        (area, [mx / area, my / area])
    }

    /// Whether a point is inside (outer ring, no hole), by the even-odd rule.
    pub fn contains(&self, p: [f64; 2]) -> bool {
        point_in_ring(&self.outer, p) && !self.holes.iter().any(|h| point_in_ring(h, p))
    }

    /// Axis-aligned bounding box `[xmin, ymin, xmax, ymax]` of the outer ring.
    pub fn bounds(&self) -> [f64; 4] {
        ring_bbox(&self.outer)
    }
}

fn circle(c: [f64; 2], r: f64) -> Vec<[f64; 2]> {
    regular_polygon(DISC_VERTICES, r, 0.0).into_iter().map(|p| [c[0] + p[0], c[1] + p[1]]).collect()
}

/// Signed area and first moments (already divided: `(A, Mx, My)` with `Mx = A·cx`) of a ring.
fn ring_moments(ring: &[[f64; 2]]) -> (f64, f64, f64) {
    let (mut a, mut mx, mut my) = (0.0, 0.0, 0.0);
    for i in 0..ring.len() {
        let p = ring[i];
        let q = ring[(i + 1) % ring.len()];
        let cross = p[0] * q[1] - q[0] * p[1];
        a += cross;
        mx += (p[0] + q[0]) * cross;
        my += (p[1] + q[1]) * cross;
    }
    (a / 2.0, mx / 6.0, my / 6.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kit_areas_and_centroids() {
        let (a, c) = Footprint::kit_object('B').unwrap().placed([10.0, -5.0], 33.0).area_centroid();
        assert!((a - 72.0 * 72.0).abs() < 1e-9 && (c[0] - 10.0).abs() < 1e-9 && (c[1] + 5.0).abs() < 1e-9);
        let (a, c) = Footprint::kit_object('L').unwrap().area_centroid();
        // L: squares at (0.5,0.5),(0.5,1.5),(0.5,2.5),(1.5,0.5) units.
        assert!((a - 4.0 * 625.0).abs() < 1e-9);
        assert!((c[0] - 25.0 * 0.75).abs() < 1e-9 && (c[1] - 25.0 * 1.25).abs() < 1e-9);
        let (a, _) = Footprint::kit_object('X').unwrap().area_centroid();
        assert!((a - 5.0 * 625.0).abs() < 1e-9);
        assert!(Footprint::kit_object('q').is_none());
    }

    /// The camera's kit objects are the twin's: same mm units, same vertices in the same order
    /// once both are oriented and centred the same way, and the same sense of rotation.
    #[test]
    fn kit_objects_are_the_board_twins_outlines() {
        use ncasense_board::objects::catalogue_object;
        use ncasense_board::{Placement, Polygon};
        let as_polygon = |f: &Footprint| Polygon::new(f.outer.clone(), f.holes.clone()).unwrap().centred();
        let close = |a: &[[f64; 2]], b: &[[f64; 2]], what: &str| {
            assert_eq!(a.len(), b.len(), "{what}: vertex count");
            for (p, q) in a.iter().zip(b) {
                assert!((p[0] - q[0]).abs() < 1e-9 && (p[1] - q[1]).abs() < 1e-9, "{what}: {p:?} vs {q:?}");
            }
        };
        for name in ['B', 'H', 'J', 'L', 'S', 'T', 'Z', 'X', 'O', 'I'] {
            let vision = as_polygon(&Footprint::kit_object(name).unwrap());
            let board = catalogue_object(&name.to_string()).unwrap();
            close(&vision.outer, &board.face.outer, &name.to_string());
            assert!((vision.area() - board.area()).abs() < 1e-9, "{name}: area");
            // Rotated and moved: both frames turn counter-clockwise about the centre.
            let (_, c) = Footprint::kit_object(name).unwrap().area_centroid();
            let placed = Footprint::kit_object(name).unwrap().placed([-c[0], -c[1]], 0.0).placed([12.0, -7.0], 33.0);
            let twin = board.placed(&Placement::new(12.0, -7.0, 33.0));
            close(&Polygon::new(placed.outer, vec![]).unwrap().outer, &twin.outer, &format!("{name} placed"));
        }
        // The disc differs only in its vertex count: same radius, centre and (nearly) area.
        let (a, c) = Footprint::kit_object('A').unwrap().area_centroid();
        let board = catalogue_object("A").unwrap();
        assert!((a / board.area() - 1.0).abs() < 1e-3 && c[0].abs() < 1e-9 && c[1].abs() < 1e-9);
        for p in Footprint::kit_object('A').unwrap().outer.iter().chain(&board.face.outer) {
            assert!(((p[0] * p[0] + p[1] * p[1]).sqrt() - 25.0).abs() < 1e-9);
        }
    }

    #[test]
    fn off_centre_hole_moves_the_centroid_away_from_it() {
        let ring = Footprint::ring(37.5, 18.75, [12.0, 0.0]);
        let (a, c) = ring.area_centroid();
        let outer = std::f64::consts::PI * 37.5f64.powi(2);
        let inner = std::f64::consts::PI * 18.75f64.powi(2);
        assert!((a - (outer - inner)).abs() / a < 1e-3);
        let expect = -12.0 * inner / (outer - inner);
        assert!((c[0] - expect).abs() < 0.01, "{c:?} vs {expect}");
        assert!(ring.contains([-30.0, 0.0]) && !ring.contains([12.0, 0.0]) && !ring.contains([40.0, 0.0]));
    }
}

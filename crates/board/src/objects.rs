//! The objects pressed on the board: contact faces as polygons (centred on their geometric
//! centre) with masses, the catalogue of SPEC §2, user objects from JSON, and placements.
//!
//! Lengths are mm. The polyomino shapes use a 25 mm unit square (SPEC §2). The shapes the
//! paper never trains on (disc, ring, triangle, pentagon, U, 3-armed L) are given in the same
//! 25 mm unit: the ring's "outer 1.5, inner 0.75" are radii of 1.5 and 0.75 units (37.5 mm
//! and 18.75 mm). Their masses follow the tetrominoes' areal density (72 g over 2500 mm²,
//! 0.0288 g/mm²), as if printed at the same thickness.

use super::polygon::{regular_polygon, Point, Polygon};
use super::BoardError;
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The polyomino unit square, mm.
pub const UNIT_MM: f64 = 25.0;
/// Vertices used for a disc's outline (the area error of a 128-gon is 0.04 %).
pub const DISC_VERTICES: usize = 128;
/// Areal density of the tetrominoes, g/mm² (72 g over four 25 mm squares).
pub const TETROMINO_DENSITY: f64 = 72.0 / (4.0 * UNIT_MM * UNIT_MM);

/// The heaviest object [`ObjectShape::new`] accepts, g: one tonne, ten times the largest load
/// the CLI's indentation flags take (100 kg), so the contact pressure `m g / A` stays finite
/// even over the smallest face a polygon may have.
pub const MAX_OBJECT_MASS_G: f64 = 1e6;

/// An object: a named contact face with a mass. The face is stored with its area centroid at
/// the origin, so a placement's position is the object's true geometric centre.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectShape {
    /// Name (one letter for the reference kit's objects, e.g. "A", "T").
    pub name: String,
    /// Mass, g.
    pub mass_g: f64,
    /// Contact face, centroid at the origin.
    pub face: Polygon,
}

/// A user object as written in JSON: vertices in mm (any origin; the face is re-centred),
/// optional holes, mass in grams.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ObjectSpec {
    /// Name.
    pub name: String,
    /// Mass, g.
    pub mass_g: f64,
    /// Outer ring vertices, mm.
    pub outer: Vec<Point>,
    /// Hole rings, mm.
    #[serde(default)]
    pub holes: Vec<Vec<Point>>,
}

impl ObjectShape {
    /// Build an object from a face in any position: validates the polygon (simple rings,
    /// vertices within [`super::polygon::MAX_COORDINATE_MM`], non-zero area) and the mass
    /// (0 < m <= [`MAX_OBJECT_MASS_G`]) and re-centres the face on its centroid (refused if
    /// that is not a finite point).
    pub fn new(name: &str, mass_g: f64, outer: Vec<Point>, holes: Vec<Vec<Point>>) -> Result<Self, BoardError> {
        let face = Polygon::new(outer, holes)
            .map_err(|e| BoardError::InvalidObject { name: name.to_string(), reason: e.to_string() })?;
        if !(mass_g > 0.0 && mass_g <= MAX_OBJECT_MASS_G) {
            return Err(BoardError::InvalidObject {
                name: name.to_string(),
                reason: format!(
                    "mass must be a positive number of grams, got {mass_g:?}: accepted range is 0 < mass_g <= {MAX_OBJECT_MASS_G:?} g"
                ),
            });
        }
        let face = face.centred();
        if !face.outer.iter().chain(face.holes.iter().flatten()).flatten().all(|v| v.is_finite()) {
            return Err(BoardError::InvalidObject {
                name: name.to_string(),
                reason: "the face's centroid is not a finite point".into(),
            });
        }
        Ok(ObjectShape { name: name.to_string(), mass_g, face })
    }

    /// A polyomino from an outline in unit squares (scaled by [`UNIT_MM`]).
    pub fn polyomino(name: &str, mass_g: f64, units: &[[f64; 2]]) -> Result<Self, BoardError> {
        Self::new(name, mass_g, units.iter().map(|p| [p[0] * UNIT_MM, p[1] * UNIT_MM]).collect(), vec![])
    }

    /// Face area, mm².
    pub fn area(&self) -> f64 {
        self.face.area()
    }

    /// The face moved to `placement` (rotated about its centre, then translated).
    pub fn placed(&self, placement: &Placement) -> Polygon {
        self.face.transformed(placement.rotation_deg.to_radians(), [placement.x_mm, placement.y_mm])
    }

    /// Read user objects from a JSON file holding one [`ObjectSpec`] or an array of them.
    pub fn from_json_file(path: &Path) -> Result<Vec<ObjectShape>, BoardError> {
        let text = ncasense_fsio::limits::OBJECTS.read_to_string(path)?;
        Self::from_json_str(&text).map_err(|e| match e {
            BoardError::Json { message, .. } => BoardError::Json { path: path.into(), message },
            BoardError::InvalidObject { name, reason } => {
                BoardError::InvalidObject { name, reason: format!("{reason} (in {})", path.display()) }
            }
            other => other,
        })
    }

    /// Parse user objects from JSON text (one object or an array).
    pub fn from_json_str(text: &str) -> Result<Vec<ObjectShape>, BoardError> {
        let value: serde_json::Value = serde_json::from_str(text)
            .map_err(|e| BoardError::Json { path: "<text>".into(), message: e.to_string() })?;
        let specs: Vec<ObjectSpec> = if value.is_array() {
            serde_json::from_value(value)
        } else {
            serde_json::from_value(value).map(|s| vec![s])
        }
        .map_err(|e| BoardError::Json {
            path: "<text>".into(),
            message: format!("{e} (expected {{\"name\", \"mass_g\", \"outer\": [[x,y],...], \"holes\"?}})"),
        })?;
        specs.into_iter().map(|s| ObjectShape::new(&s.name, s.mass_g, s.outer, s.holes)).collect()
    }
}

/// Where and how an object lies: its geometric centre in the board frame and a rotation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Placement {
    /// Centre x, mm.
    pub x_mm: f64,
    /// Centre y, mm.
    pub y_mm: f64,
    /// Rotation about the centre, degrees counter-clockwise.
    pub rotation_deg: f64,
}

impl Placement {
    /// A placement at (`x`, `y`) mm with rotation `deg`.
    pub fn new(x: f64, y: f64, deg: f64) -> Self {
        Placement { x_mm: x, y_mm: y, rotation_deg: deg }
    }

    /// A random placement of `object` on a surface `extent` (`[x_min, y_min, x_max, y_max]`):
    /// a uniform rotation, then a centre uniform over the positions where the rotated face's
    /// bounding box stays on the surface (or anywhere on the surface when the face is larger).
    pub fn random<R: Rng + ?Sized>(object: &ObjectShape, extent: [f64; 4], rng: &mut R) -> Placement {
        let rotation_deg: f64 = rng.gen_range(0.0..360.0);
        let b = object.face.transformed(rotation_deg.to_radians(), [0.0, 0.0]).bbox();
        let range = |lo: f64, hi: f64, blo: f64, bhi: f64, rng: &mut R| {
            let (a, z) = (lo - blo, hi - bhi);
            if a < z {
                rng.gen_range(a..z)
            } else {
                rng.gen_range(lo..hi)
            }
        };
        let x_mm = range(extent[0], extent[2], b[0], b[2], rng);
        let y_mm = range(extent[1], extent[3], b[1], b[3], rng);
        Placement { x_mm, y_mm, rotation_deg }
    }

    /// [`Placement::random`] from a seed.
    pub fn random_seeded(object: &ObjectShape, extent: [f64; 4], seed: u64) -> Placement {
        use rand::SeedableRng;
        Self::random(object, extent, &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed))
    }
}

fn disc(r: f64) -> Vec<Point> {
    regular_polygon(DISC_VERTICES, r, 0.0)
}

/// Polyomino outlines of SPEC §2 in unit squares.
pub mod outlines {
    /// L tetromino.
    pub const L: [[f64; 2]; 6] = [[0., 0.], [0., 3.], [1., 3.], [1., 1.], [2., 1.], [2., 0.]];
    /// J tetromino.
    pub const J: [[f64; 2]; 6] = [[0., 0.], [0., 1.], [1., 1.], [1., 3.], [2., 3.], [2., 0.]];
    /// S tetromino.
    pub const S: [[f64; 2]; 8] = [[0., 0.], [0., 1.], [1., 1.], [1., 2.], [3., 2.], [3., 1.], [2., 1.], [2., 0.]];
    /// Z tetromino.
    pub const Z: [[f64; 2]; 8] = [[0., 2.], [2., 2.], [2., 1.], [3., 1.], [3., 0.], [1., 0.], [1., 1.], [0., 1.]];
    /// T tetromino.
    pub const T: [[f64; 2]; 8] = [[0., 0.], [0., 1.], [1., 1.], [1., 2.], [2., 2.], [2., 1.], [3., 1.], [3., 0.]];
    /// O tetromino.
    pub const O: [[f64; 2]; 4] = [[0., 0.], [0., 2.], [2., 2.], [2., 0.]];
    /// I tetromino.
    pub const I: [[f64; 2]; 4] = [[0., 0.], [0., 1.], [4., 1.], [4., 0.]];
    /// X (plus) pentomino.
    pub const X: [[f64; 2]; 12] = [
        [1., 0.],
        [2., 0.],
        [2., 1.],
        [3., 1.],
        [3., 2.],
        [2., 2.],
        [2., 3.],
        [1., 3.],
        [1., 2.],
        [0., 2.],
        [0., 1.],
        [1., 1.],
    ];
    /// U pentomino (an unseen shape).
    pub const U: [[f64; 2]; 8] = [[0., 0.], [3., 0.], [3., 2.], [2., 2.], [2., 1.], [1., 1.], [1., 2.], [0., 2.]];
    /// "3-armed L": an L whose two arms are 3 units long (V pentomino, an unseen shape).
    pub const L3: [[f64; 2]; 6] = [[0., 0.], [3., 0.], [3., 1.], [1., 1.], [1., 3.], [0., 3.]];
}

/// Look up a catalogue object by name (kit objects and unseen shapes).
pub fn catalogue_object(name: &str) -> Option<ObjectShape> {
    all_catalogue().into_iter().find(|o| o.name == name)
}

/// The nine objects of the paper's data set, in the kit's order: A B H J L S T Z X.
pub fn paper_objects() -> Vec<ObjectShape> {
    let p = |n: &str, m: f64, u: &[[f64; 2]]| ObjectShape::polyomino(n, m, u).expect("catalogue polyomino is valid");
    vec![
        ObjectShape::new("A", 150.0, disc(25.0), vec![]).expect("disc is valid"),
        ObjectShape::new("B", 500.0, vec![[0., 0.], [72., 0.], [72., 72.], [0., 72.]], vec![]).expect("square"),
        ObjectShape::new("H", 100.0, regular_polygon(6, 25.0, 0.0), vec![]).expect("hexagon is valid"),
        p("J", 72.0, &outlines::J),
        p("L", 72.0, &outlines::L),
        p("S", 72.0, &outlines::S),
        p("T", 72.0, &outlines::T),
        p("Z", 72.0, &outlines::Z),
        p("X", 72.0, &outlines::X),
    ]
}

/// The shapes never used in training (names: disc, ring, triangle, pentagon, U, L3), masses
/// at the tetrominoes' areal density.
pub fn unseen_objects() -> Vec<ObjectShape> {
    let d = TETROMINO_DENSITY;
    let tri_r = 2.0 * UNIT_MM / 3f64.sqrt(); // equilateral, side 2 units
    let ring_area = std::f64::consts::PI * ((1.5 * UNIT_MM).powi(2) - (0.75 * UNIT_MM).powi(2));
    let mut inner = disc(0.75 * UNIT_MM);
    inner.reverse();
    let shape = |n: &str, outer: Vec<Point>, holes: Vec<Vec<Point>>| {
        let area = Polygon::new(outer.clone(), holes.clone()).expect("catalogue shape is valid").area();
        ObjectShape::new(n, area * d, outer, holes).expect("catalogue shape is valid")
    };
    vec![
        shape("disc", disc(UNIT_MM), vec![]),
        ObjectShape::new("ring", ring_area * d, disc(1.5 * UNIT_MM), vec![inner]).expect("ring is valid"),
        shape("triangle", regular_polygon(3, tri_r, std::f64::consts::FRAC_PI_2), vec![]),
        shape("pentagon", regular_polygon(5, UNIT_MM, std::f64::consts::FRAC_PI_2), vec![]),
        shape("U", outlines::U.iter().map(|p| [p[0] * UNIT_MM, p[1] * UNIT_MM]).collect(), vec![]),
        shape("L3", outlines::L3.iter().map(|p| [p[0] * UNIT_MM, p[1] * UNIT_MM]).collect(), vec![]),
    ]
}

/// The O and I tetrominoes (72 g each), in the catalogue but not in the paper's data set.
pub fn extra_tetrominoes() -> Vec<ObjectShape> {
    vec![
        ObjectShape::polyomino("O", 72.0, &outlines::O).expect("O is valid"),
        ObjectShape::polyomino("I", 72.0, &outlines::I).expect("I is valid"),
    ]
}

/// Every catalogue object: the paper's nine, O and I, and the unseen shapes.
pub fn all_catalogue() -> Vec<ObjectShape> {
    let mut v = paper_objects();
    v.extend(extra_tetrominoes());
    v.extend(unseen_objects());
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn catalogue_areas_and_centres() {
        let a = catalogue_object("A").unwrap();
        let exact = std::f64::consts::PI * 625.0;
        assert!((a.area() - exact).abs() / exact < 1e-3);
        assert_eq!(catalogue_object("B").unwrap().area(), 5184.0);
        let h = catalogue_object("H").unwrap();
        assert!((h.area() - 1.5 * 3f64.sqrt() * 625.0).abs() < 1e-9);
        for n in ["J", "L", "S", "T", "Z", "O", "I"] {
            let o = catalogue_object(n).unwrap();
            assert!((o.area() - 2500.0).abs() < 1e-9, "{n}");
            let c = o.face.centroid();
            assert!(c[0].abs() < 1e-9 && c[1].abs() < 1e-9, "{n} centred");
        }
        assert!((catalogue_object("X").unwrap().area() - 3125.0).abs() < 1e-9);
        let ring = catalogue_object("ring").unwrap();
        assert!(ring.area() > 3000.0 && ring.area() < 3400.0);
        assert_eq!(all_catalogue().len(), 17);
    }

    #[test]
    fn l_centroid_by_hand() {
        // L of unit squares (0,0),(0,1),(0,2),(1,0): centre = mean of the squares' centres
        // = (0.75, 1.25) units; after centring, placing at (10, 20) puts the centroid there.
        let l = catalogue_object("L").unwrap();
        let placed = l.placed(&Placement::new(10.0, 20.0, 37.0));
        let c = placed.centroid();
        assert!((c[0] - 10.0).abs() < 1e-9 && (c[1] - 20.0).abs() < 1e-9);
        let raw = Polygon::new(outlines::L.iter().map(|p| [p[0] * UNIT_MM, p[1] * UNIT_MM]).collect(), vec![]).unwrap();
        let rc = raw.centroid();
        assert!((rc[0] - 0.75 * UNIT_MM).abs() < 1e-9 && (rc[1] - 1.25 * UNIT_MM).abs() < 1e-9);
    }

    #[test]
    fn user_objects_from_json() {
        let ok = r#"[{"name":"wedge","mass_g":40,"outer":[[0,0],[40,0],[0,30]]}]"#;
        let v = ObjectShape::from_json_str(ok).unwrap();
        assert_eq!(v[0].name, "wedge");
        assert!((v[0].area() - 600.0).abs() < 1e-9);
        let bad = r#"{"name":"bow","mass_g":40,"outer":[[0,0],[1,1],[1,0],[0,1]]}"#;
        let e = ObjectShape::from_json_str(bad).unwrap_err().to_string();
        assert!(e.contains("bow") && e.contains("not simple"), "{e}");
        let zero_mass = r#"{"name":"z","mass_g":0,"outer":[[0,0],[1,0],[0,1]]}"#;
        assert!(ObjectShape::from_json_str(zero_mass).is_err());
        assert!(ObjectShape::from_json_str("{").is_err());
    }

    #[test]
    fn huge_faces_and_masses_are_refused() {
        // A square of side 1e200 mm: its area overflowed and the centred face held NaN.
        let huge = r#"{"name": "sq", "mass_g": 1e308, "outer": [[0,0],[1e200,0],[1e200,1e200],[0,1e200]]}"#;
        let e = ObjectShape::from_json_str(huge).unwrap_err().to_string();
        assert!(e.contains("\"sq\"") && e.contains("coordinate 1e200 mm: accepted range is -10000..=10000 mm"), "{e}");
        let heavy = r#"{"name": "h", "mass_g": 1e308, "outer": [[0,0],[30,0],[30,30],[0,30]]}"#;
        let e = ObjectShape::from_json_str(heavy).unwrap_err().to_string();
        assert!(e.contains("got 1e308: accepted range is 0 < mass_g <= 1000000.0 g"), "{e}");
        let square = vec![[0., 0.], [30., 0.], [30., 30.], [0., 30.]];
        assert!(ObjectShape::new("t", MAX_OBJECT_MASS_G, square.clone(), vec![]).is_ok());
        assert!(ObjectShape::new("t", f64::NAN, square, vec![]).is_err());
    }

    #[test]
    fn random_placements_stay_on_the_board() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let ext = [-75.0, -75.0, 75.0, 75.0];
        for o in paper_objects() {
            for _ in 0..50 {
                let p = Placement::random(&o, ext, &mut rng);
                let b = o.placed(&p).bbox();
                assert!(b[0] >= -75.0 - 1e-9 && b[2] <= 75.0 + 1e-9 && b[1] >= -75.0 - 1e-9 && b[3] <= 75.0 + 1e-9);
            }
        }
    }
}

//! Occluders: the opaque objects between the wall and the scene plane whose shadows make the
//! light field recoverable. Each is described in the rig file and compiled into primitive
//! [`Shape`]s that know how to cast their shadow from one scene point onto the wall grid.

use std::path::{Path, PathBuf};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

pub use super::mesh::project_to_wall;
use super::facets::ConvexPolygon;
use super::mesh::{self, Triangle};
use super::raster::MAX_VERTICES;
use super::plant::{self, PlantSpec};
use super::{box_corners, for_cells_in_rect, Grid};

/// A circular hole in an opaque screen, centre (x, y) and radius in rig units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Hole {
    /// Lateral centre (x, y).
    pub center: [f64; 2],
    /// Radius.
    pub radius: f64,
}

/// One occluder as written in a rig file (`"type": "sphere"`, ...). Lengths in rig units,
/// z measured from the wall towards the scene plane.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Occluder {
    /// An opaque ball.
    Sphere {
        /// Centre (x, y, z).
        center: [f64; 3],
        /// Radius.
        radius: f64,
    },
    /// `count` balls of one radius at seeded random centres inside a box ("many spheres").
    SphereCloud {
        /// How many balls.
        count: usize,
        /// Radius of each.
        radius: f64,
        /// Box corner with the smallest coordinates the centres may take.
        min: [f64; 3],
        /// Box corner with the largest coordinates the centres may take.
        max: [f64; 3],
        /// Random seed.
        #[serde(default)]
        seed: u64,
    },
    /// A pinspeck: an opaque disc parallel to the planes.
    Pinspeck {
        /// Centre (x, y, z).
        center: [f64; 3],
        /// Radius.
        radius: f64,
    },
    /// An opaque screen parallel to the planes at height `z`, pierced by circular holes
    /// (a pinhole camera when there is one). `extent` = [xmin, xmax, ymin, ymax] bounds the
    /// screen; without it the screen is unbounded.
    Pinholes {
        /// Height of the screen above the wall.
        z: f64,
        /// The holes.
        holes: Vec<Hole>,
        /// Optional lateral bounds of the screen.
        #[serde(default)]
        extent: Option<[f64; 4]>,
    },
    /// An axis-aligned box.
    Box {
        /// Corner with the smallest coordinates.
        min: [f64; 3],
        /// Corner with the largest coordinates.
        max: [f64; 3],
    },
    /// A planar polygon, convex or not (vertices in order, not closed).
    Polygon {
        /// Vertices (x, y, z), all in one plane.
        vertices: Vec<[f64; 3]>,
    },
    /// A triangle mesh read from a Wavefront OBJ or an STL (binary or ASCII) file (path
    /// relative to the rig file), placed in the rig as [`mesh::Placement`] describes:
    /// `p_rig = R(rotate_deg) (A (scale p_file) - c) + c + translate`, with A the `axes` map
    /// and c the centroid of the mapped, scaled vertices.
    Mesh {
        /// The mesh file (`.obj` or `.stl`); `file` is accepted for it too.
        #[serde(alias = "file")]
        obj: PathBuf,
        /// Uniform scale applied first.
        #[serde(default = "unit_scale")]
        scale: f64,
        /// Which mesh-file axis becomes rig x, y and z, each one of "x", "y", "z", "-x", "-y",
        /// "-z" (a signed permutation), e.g. `["x", "z", "-y"]`; absent: the file's axes.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        axes: Option<[String; 3]>,
        /// Rotation in degrees about rig x, then y, then z, about the centroid of the mapped
        /// and scaled vertices, applied before `translate`.
        #[serde(default, skip_serializing_if = "is_zero3")]
        rotate_deg: [f64; 3],
        /// Translation applied last.
        #[serde(default)]
        translate: [f64; 3],
    },
    /// A procedural plant: stems and many leaves at seeded random orientations and depths
    /// (a complex occluder like the paper's Fig. 5(f)).
    Plant(PlantSpec),
}

fn unit_scale() -> f64 {
    1.0
}

fn is_zero3(v: &[f64; 3]) -> bool {
    *v == [0.0; 3]
}

/// A primitive that casts a shadow from a scene point onto the wall.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// Ball: centre, radius.
    Ball([f64; 3], f64),
    /// Disc parallel to the planes: centre, radius.
    Disc([f64; 3], f64),
    /// Opaque screen at height z with holes and optional bounds.
    Screen { z: f64, holes: Vec<Hole>, extent: Option<[f64; 4]> },
    /// Axis-aligned box: min, max corners.
    Aabb([f64; 3], [f64; 3]),
    /// A triangle.
    Tri(Triangle),
    /// A planar convex polygon (coplanar triangles merged: `facets`).
    Convex(ConvexPolygon),
}

impl Occluder {
    /// The primitives this occluder is made of. `base_dir` resolves relative mesh paths.
    pub fn shapes(&self, base_dir: &Path) -> Result<Vec<Shape>, String> {
        Ok(match self {
            Occluder::Sphere { center, radius } => vec![Shape::Ball(*center, *radius)],
            Occluder::SphereCloud { count, radius, min, max, seed } => {
                if *count > 100_000 {
                    return Err(format!("count {count} is more than 100000 spheres"));
                }
                let mut rng = ChaCha8Rng::seed_from_u64(*seed);
                (0..*count)
                    .map(|_| {
                        let c = std::array::from_fn(|k| min[k] + (max[k] - min[k]) * rng.random::<f64>());
                        Shape::Ball(c, *radius)
                    })
                    .collect()
            }
            Occluder::Pinspeck { center, radius } => vec![Shape::Disc(*center, *radius)],
            Occluder::Pinholes { z, holes, extent } => {
                vec![Shape::Screen { z: *z, holes: holes.clone(), extent: *extent }]
            }
            Occluder::Box { min, max } => vec![Shape::Aabb(*min, *max)],
            Occluder::Polygon { vertices } => mesh::triangulate_polygon(vertices)?.into_iter().map(Shape::Tri).collect(),
            Occluder::Mesh { obj, scale, axes, rotate_deg, translate } => {
                let placement = mesh::Placement::new(*scale, axes.as_ref(), *rotate_deg, *translate)?;
                let path = if obj.is_absolute() { obj.clone() } else { base_dir.join(obj) };
                mesh::load_mesh(&path, &placement)?.into_iter().map(Shape::Tri).collect()
            }
            Occluder::Plant(spec) => plant::grow(spec)?.into_iter().map(Shape::Tri).collect(),
        })
    }

    /// Checks sizes and that every part lies strictly between the wall (z = 0) and the scene
    /// plane (z = `distance`). Returns a message saying what to fix.
    pub fn validate(&self, distance: f64, base_dir: &Path) -> Result<(), String> {
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 { Ok(()) } else { Err(format!("{name} must be positive, got {v}")) }
        };
        match self {
            Occluder::Sphere { radius, .. } | Occluder::Pinspeck { radius, .. } => positive("radius", *radius)?,
            Occluder::SphereCloud { radius, min, max, .. } => {
                positive("radius", *radius)?;
                if (0..3).any(|k| !(min[k] <= max[k])) {
                    return Err("min must not exceed max on any axis".into());
                }
            }
            Occluder::Pinholes { holes, extent, .. } => {
                for (i, h) in holes.iter().enumerate() {
                    positive(&format!("holes[{i}].radius"), h.radius)?;
                }
                if let Some(e) = extent {
                    if !(e[0] < e[1] && e[2] < e[3]) {
                        return Err("extent must be [xmin, xmax, ymin, ymax] with min < max".into());
                    }
                }
            }
            Occluder::Box { min, max } => {
                if (0..3).any(|k| !(min[k] < max[k])) {
                    return Err("box min must be below max on every axis".into());
                }
            }
            Occluder::Mesh { scale, axes, rotate_deg, translate, .. } => {
                positive("scale", *scale)?;
                mesh::Placement::new(*scale, axes.as_ref(), *rotate_deg, *translate)?;
            }
            Occluder::Polygon { .. } | Occluder::Plant(_) => {}
        }
        let shapes = self.shapes(base_dir)?;
        if shapes.is_empty() {
            return Err("occluder has no geometry".into());
        }
        for s in &shapes {
            let (lo, hi) = s.z_span();
            if !(lo > 0.0 && hi < distance) || !lo.is_finite() || !hi.is_finite() {
                return Err(format!(
                    "occluder spans z in [{lo:.4}, {hi:.4}] but must lie strictly between the wall (z = 0) and the scene plane (z = {distance}); move it"
                ));
            }
        }
        Ok(())
    }
}


impl Shape {
    /// The range of heights z this primitive occupies.
    pub fn z_span(&self) -> (f64, f64) {
        match self {
            Shape::Ball(c, r) => (c[2] - r, c[2] + r),
            Shape::Disc(c, _) => (c[2], c[2]),
            Shape::Screen { z, .. } => (*z, *z),
            Shape::Aabb(lo, hi) => (lo[2], hi[2]),
            Shape::Tri(t) => t.z_span(),
            Shape::Convex(p) => p.z_span(),
        }
    }

    /// The axis-aligned box holding the primitive ([min, max] corners), None where it is
    /// unbounded (a screen without an extent).
    pub fn bounds(&self) -> Option<([f64; 3], [f64; 3])> {
        match self {
            Shape::Ball(c, r) => Some(([c[0] - r, c[1] - r, c[2] - r], [c[0] + r, c[1] + r, c[2] + r])),
            Shape::Disc(c, r) => Some(([c[0] - r, c[1] - r, c[2]], [c[0] + r, c[1] + r, c[2]])),
            Shape::Screen { z, extent, .. } => extent.map(|e| ([e[0], e[2], *z], [e[1], e[3], *z])),
            Shape::Aabb(lo, hi) => Some((*lo, *hi)),
            Shape::Tri(t) => Some(super::bounds_of(&t.0)),
            Shape::Convex(p) => Some(p.bounds()),
        }
    }

    /// Marks (sets to true) the wall cells that this primitive hides from scene point `x`
    /// (lateral position, at height `d`). Cells are tested at their centres.
    pub fn cast_shadow(&self, x: [f64; 2], d: f64, wall: &Grid, mask: &mut [bool]) {
        match self {
            Shape::Ball(c, r) => {
                let corners = box_corners([c[0] - r, c[1] - r, c[2] - r], [c[0] + r, c[1] + r, c[2] + r]);
                let q = [x[0], x[1], d];
                for_cells_in_shadow_box(&corners, x, d, wall, mask, |u| {
                    let dir = [q[0] - u[0], q[1] - u[1], d];
                    let pc = [c[0] - u[0], c[1] - u[1], c[2]];
                    let t = ((pc[0] * dir[0] + pc[1] * dir[1] + pc[2] * dir[2]) / (dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2])).clamp(0.0, 1.0);
                    let e = [pc[0] - t * dir[0], pc[1] - t * dir[1], pc[2] - t * dir[2]];
                    e[0] * e[0] + e[1] * e[1] + e[2] * e[2] <= r * r
                });
            }
            Shape::Disc(c, r) => {
                let pc = project_to_wall(x, d, *c);
                let pr = r * d / (d - c[2]);
                for_cells_in_rect(wall, [pc[0] - pr, pc[0] + pr, pc[1] - pr, pc[1] + pr], mask, |u| {
                    (u[0] - pc[0]).powi(2) + (u[1] - pc[1]).powi(2) <= pr * pr
                });
            }
            Shape::Screen { z, holes, extent } => {
                let rect = match extent {
                    Some(e) => {
                        let a = project_to_wall(x, d, [e[0], e[2], *z]);
                        let b = project_to_wall(x, d, [e[1], e[3], *z]);
                        [a[0].min(b[0]), a[0].max(b[0]), a[1].min(b[1]), a[1].max(b[1])]
                    }
                    None => [f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY],
                };
                let f = z / d;
                for_cells_in_rect(wall, rect, mask, |u| {
                    let p = [u[0] + (x[0] - u[0]) * f, u[1] + (x[1] - u[1]) * f];
                    !holes.iter().any(|h| (p[0] - h.center[0]).powi(2) + (p[1] - h.center[1]).powi(2) <= h.radius * h.radius)
                });
            }
            Shape::Aabb(lo, hi) => {
                let corners = box_corners(*lo, *hi);
                for_cells_in_shadow_box(&corners, x, d, wall, mask, |u| segment_hits_box(u, [x[0], x[1], d], *lo, *hi));
            }
            Shape::Tri(t) => t.cast_shadow(x, d, wall, mask),
            Shape::Convex(p) => p.cast_shadow(x, d, wall, mask),
        }
    }
}

/// A primitive made ready to cast shadows onto the wall from many scene points at one
/// scene-to-wall distance d (a transport's sub-samples): a triangle's or convex facet's
/// vertices with each one's central-projection magnification d / (d - z) formed once, where
/// [`Shape::cast_shadow`] divides per vertex and scene point. The same products, so the same
/// cells bit for bit; every other primitive (and a facet of more than [`MAX_VERTICES`]
/// vertices, cast as its fan of triangles) casts as its `Shape` does.
pub enum ShadowCaster<'a> {
    /// Vertices (x, y, d / (d - z)) in order, the first `len` of them.
    Polygon { vertices: [[f64; 3]; MAX_VERTICES], len: usize },
    /// Cast by the shape itself, at this distance.
    Shape(&'a Shape, f64),
}

impl<'a> ShadowCaster<'a> {
    /// `shape` made ready for distance `d`.
    pub fn new(shape: &'a Shape, d: f64) -> ShadowCaster<'a> {
        let corners: &[[f64; 3]] = match shape {
            Shape::Tri(t) => &t.0,
            Shape::Convex(p) if p.0.len() <= MAX_VERTICES => &p.0,
            _ => return ShadowCaster::Shape(shape, d),
        };
        let mut vertices = [[0.0; 3]; MAX_VERTICES];
        for (v, p) in vertices.iter_mut().zip(corners) {
            *v = [p[0], p[1], mesh::magnification(d, p[2])];
        }
        ShadowCaster::Polygon { vertices, len: corners.len() }
    }

    /// Marks the wall cells this primitive hides from scene point `x` (at the distance it was
    /// made for), as [`Shape::cast_shadow`] does.
    #[inline]
    pub fn cast_shadow(&self, x: [f64; 2], wall: &Grid, mask: &mut [bool]) {
        match self {
            ShadowCaster::Polygon { vertices, len } => {
                let mut projected = [[0.0; 2]; MAX_VERTICES];
                for (q, v) in projected.iter_mut().zip(&vertices[..*len]) {
                    *q = mesh::project_magnified(x, [v[0], v[1]], v[2]);
                }
                super::raster::fill_convex(&projected[..*len], wall, mask);
            }
            ShadowCaster::Shape(shape, d) => shape.cast_shadow(x, *d, wall, mask),
        }
    }
}

/// Runs `test` on the wall cells inside the bounding box of the shadow of `corners` (a convex
/// hull containing the primitive), marking those for which it returns true.
fn for_cells_in_shadow_box(corners: &[[f64; 3]], x: [f64; 2], d: f64, wall: &Grid, mask: &mut [bool], test: impl Fn([f64; 2]) -> bool) {
    let mut rect = [f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY];
    for &c in corners {
        let p = project_to_wall(x, d, c);
        rect = [rect[0].min(p[0]), rect[1].max(p[0]), rect[2].min(p[1]), rect[3].max(p[1])];
    }
    for_cells_in_rect(wall, rect, mask, test);
}

/// Slab test: does the segment from wall point (u, 0) to `q` meet the box [lo, hi]?
fn segment_hits_box(u: [f64; 2], q: [f64; 3], lo: [f64; 3], hi: [f64; 3]) -> bool {
    let p = [u[0], u[1], 0.0];
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for k in 0..3 {
        let dk = q[k] - p[k];
        if dk.abs() < 1e-300 {
            if p[k] < lo[k] || p[k] > hi[k] {
                return false;
            }
        } else {
            let (a, b) = ((lo[k] - p[k]) / dk, (hi[k] - p[k]) / dk);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
            if t0 > t1 {
                return false;
            }
        }
    }
    true
}

/// `shapes` with their triangles merged into convex facets where they form them
/// ([`super::facets::convex_facets`]), a triangle listed twice kept once; the other
/// primitives as they were, first.
pub fn merged(shapes: Vec<Shape>) -> Vec<Shape> {
    let (mut tris, mut out) = (Vec::new(), Vec::new());
    for s in shapes {
        match s {
            Shape::Tri(t) => tris.push(t),
            other => out.push(other),
        }
    }
    // A mesh file may list a triangle twice (the real case's 336 hold 70 twice): the copy casts
    // the same shadow, so it is cast once.
    let mut seen = std::collections::HashSet::new();
    tris.retain(|t: &super::mesh::Triangle| {
        let mut key = t.0.map(|p| p.map(f64::to_bits));
        key.sort_unstable();
        seen.insert(key)
    });
    let (polygons, rest) = super::facets::convex_facets(tris);
    out.extend(polygons.into_iter().map(Shape::Convex));
    out.extend(rest.into_iter().map(Shape::Tri));
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::PlaneSpec;

    fn wall() -> Grid {
        Grid::from_spec(&PlaneSpec { width: 8.0, height: 8.0, center: [0.0, 0.0], cells: [64, 64] })
    }

    /// Brute-force reference: sample the segment densely and test membership.
    fn brute(shape: &Shape, x: [f64; 2], d: f64, u: [f64; 2]) -> bool {
        let n = 20000;
        (0..=n).any(|k| {
            let t = k as f64 / n as f64;
            let p = [u[0] + (x[0] - u[0]) * t, u[1] + (x[1] - u[1]) * t, d * t];
            match shape {
                Shape::Ball(c, r) => (p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2) <= r * r,
                Shape::Aabb(lo, hi) => (0..3).all(|i| p[i] >= lo[i] && p[i] <= hi[i]),
                _ => unreachable!(),
            }
        })
    }

    #[test]
    fn analytic_shadows_match_brute_force_sampling() {
        let w = wall();
        let d = 10.0;
        for shape in [Shape::Ball([0.5, -0.3, 4.0], 1.0), Shape::Aabb([-1.013, -0.487, 3.07], [0.519, 1.031, 6.02])] {
            for x in [[0.0, 0.0], [2.0, -1.5]] {
                let mut mask = vec![false; w.len()];
                shape.cast_shadow(x, d, &w, &mut mask);
                let mut disagree = 0;
                for j in 0..w.ny {
                    for i in 0..w.nx {
                        if mask[j * w.nx + i] != brute(&shape, x, d, w.center(i, j)) {
                            disagree += 1;
                        }
                    }
                }
                // Brute sampling can miss grazing rays only: allow a handful on the boundary.
                assert!(disagree <= 4, "{shape:?} from {x:?}: {disagree} cells disagree");
                assert!(mask.iter().filter(|&&m| m).count() > 20);
            }
        }
    }

    #[test]
    fn a_caster_marks_the_cells_its_shape_marks() {
        // A triangle, a convex facet (a tilted pentagon), one with more vertices than a shadow
        // polygon may have (cast as its fan) and a ball, from scene points on and off the
        // axis: the masks equal, cell for cell.
        let w = wall();
        let d = 10.0;
        let ring = |n: usize, r: f64| -> Vec<[f64; 3]> { (0..n).map(|k| { let a = std::f64::consts::TAU * k as f64 / n as f64; [0.3 + r * a.cos(), -0.2 + r * a.sin(), 4.0 + 0.3 * r * a.cos()] }).collect() };
        let shapes = [
            Shape::Tri(Triangle([[-1.0, -0.5, 3.0], [1.2, -0.3, 3.5], [0.1, 1.4, 6.0]])),
            Shape::Convex(ConvexPolygon(ring(5, 0.9))),
            Shape::Convex(ConvexPolygon(ring(MAX_VERTICES + 3, 1.1))),
            Shape::Ball([0.5, -0.3, 4.0], 1.0),
        ];
        for shape in &shapes {
            let caster = ShadowCaster::new(shape, d);
            for x in [[0.0, 0.0], [2.0, -1.5], [-0.37, 0.91]] {
                let (mut by_shape, mut by_caster) = (vec![false; w.len()], vec![false; w.len()]);
                shape.cast_shadow(x, d, &w, &mut by_shape);
                caster.cast_shadow(x, &w, &mut by_caster);
                assert!(by_shape.iter().filter(|&&m| m).count() > 20, "{shape:?} from {x:?} casts a shadow");
                assert!(by_shape == by_caster, "{shape:?} from {x:?}: the caster's cells differ");
            }
        }
    }

    #[test]
    fn pinspeck_shadow_is_the_projected_disc() {
        let w = wall();
        let mut mask = vec![false; w.len()];
        // Disc at half height, radius 1: shadow of radius 2 centred at 2c - x.
        Shape::Disc([0.5, 0.0, 5.0], 1.0).cast_shadow([1.0, 0.0], 10.0, &w, &mut mask);
        let area = mask.iter().filter(|&&m| m).count() as f64 * w.cell_area();
        assert!((area - std::f64::consts::PI * 4.0).abs() < 0.3, "area {area}");
        let centre = w.center(32, 32); // (0.0625, 0.0625) close to (0, 0) = 2 * 0.5 - 1
        assert!(mask[32 * 64 + 32], "{centre:?}");
    }

    #[test]
    fn pinhole_screen_lets_light_through_the_hole_only() {
        let w = wall();
        let screen = Shape::Screen { z: 5.0, holes: vec![Hole { center: [0.0, 0.0], radius: 0.5 }], extent: None };
        let mut mask = vec![false; w.len()];
        screen.cast_shadow([0.0, 0.0], 10.0, &w, &mut mask);
        let lit = mask.iter().filter(|&&m| !m).count() as f64 * w.cell_area();
        // The hole projects to a disc of radius 1 on the wall.
        assert!((lit - std::f64::consts::PI).abs() < 0.2, "lit area {lit}");
    }

    /// Mesh occluders: `obj` (older rigs) or `file`, optional `axes` and `rotate_deg` (absent
    /// from the serialised form when unset, so old rigs round-trip unchanged); the real
    /// dataset's STL, mapped into its rig, validates when the dataset is present.
    #[test]
    fn mesh_occluder_fields() {
        let old: Occluder = serde_json::from_str(r#"{"type": "mesh", "obj": "leaf.obj", "scale": 0.5, "translate": [0, 0, 5]}"#).unwrap();
        let Occluder::Mesh { ref obj, axes: None, rotate_deg: [0.0, 0.0, 0.0], .. } = old else { panic!("{old:?}") };
        assert_eq!(obj, &PathBuf::from("leaf.obj"));
        assert_eq!(serde_json::to_string(&old).unwrap(), r#"{"type":"mesh","obj":"leaf.obj","scale":0.5,"translate":[0.0,0.0,5.0]}"#);

        let dir = std::env::temp_dir().join(format!("penumbra-mesh-occluder-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("tri.stl"), "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 0 1\nendloop\nendfacet\nendsolid t\n").unwrap();
        // The triangle stands in the file's x-z plane; axes lay it in the rig's x-y plane at z = 2.
        let new: Occluder = serde_json::from_str(r#"{"type": "mesh", "file": "tri.stl", "axes": ["x", "z", "-y"], "rotate_deg": [0, 0, 180], "translate": [0, 0, 2]}"#).unwrap();
        let tris: Vec<[[f64; 3]; 3]> = new.shapes(&dir).unwrap().into_iter().map(|s| match s { Shape::Tri(t) => t.0, _ => unreachable!() }).collect();
        let c = 1.0 / 3.0;
        let want = [[2.0 * c, 2.0 * c, 2.0], [-c, 2.0 * c, 2.0], [2.0 * c, -c, 2.0]];
        assert!(tris[0].iter().zip(&want).all(|(g, w)| (0..3).all(|k| (g[k] - w[k]).abs() < 1e-12)), "{tris:?}");
        assert!(new.validate(4.0, &dir).is_ok());
        assert!(new.validate(2.0, &dir).unwrap_err().contains("must lie strictly between"));
        let bad: Occluder = serde_json::from_str(r#"{"type": "mesh", "file": "tri.stl", "axes": ["x", "x", "y"]}"#).unwrap();
        assert!(bad.validate(4.0, &dir).unwrap_err().contains("mesh-file axis"));
        assert!(serde_json::from_str::<Occluder>(r#"{"type": "mesh", "file": "a.stl", "axes": ["x", "y"]}"#).is_err());
        std::fs::remove_dir_all(&dir).ok();

        let Some(real) = crate::shared_data("real/snlls") else { return };
        let occ: Occluder = serde_json::from_str(r#"{"type": "mesh", "file": "True_occluder_real_mesh.stl", "axes": ["x", "z", "-y"], "translate": [0, 0, 1.076]}"#).unwrap();
        assert!(occ.validate(1.076, &real).is_ok());
    }
}

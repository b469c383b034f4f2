//! Planar convex facets: a mesh's coplanar neighbouring triangles merged into one convex
//! polygon where together they are one (a leaf's fan, a box face's two triangles, a convex
//! polygon occluder), so that its shadow is scan-converted once instead of once per triangle.
//!
//! The shadow of a planar convex polygon from a scene point is the convex polygon of its
//! vertices' projections, so a wall cell centre is in the facet's shadow exactly when it is in
//! one of its triangles' shadows: the visibility is unchanged (up to the rounding of centres
//! on the triangles' inner edges, which either may hold), and a leaf of the plant (8 triangles
//! of a fan, each spanning about half the leaf's rows) is cast as one polygon over its rows.

use std::collections::HashMap;

use super::mesh::{project_to_wall, Triangle};
use super::raster::{convex_hull, fill_convex, turn, MAX_VERTICES};
use super::vec3::{cross, dot, norm, sub};
use super::Grid;

/// A planar convex polygon in rig coordinates (x, y, z), vertices in order around it, 3 to
/// [`MAX_VERTICES`] of them.
#[derive(Debug, Clone, PartialEq)]
pub struct ConvexPolygon(pub Vec<[f64; 3]>);

impl ConvexPolygon {
    /// Range of heights the polygon spans.
    pub fn z_span(&self) -> (f64, f64) {
        self.0.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| (lo.min(p[2]), hi.max(p[2])))
    }

    /// The axis-aligned box holding it ([min, max] corners).
    pub fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        super::bounds_of(&self.0)
    }

    /// The polygon with every vertex moved by `map` (a rigid motion keeps it planar and convex).
    pub fn mapped(&self, map: impl Fn([f64; 3]) -> [f64; 3]) -> ConvexPolygon {
        ConvexPolygon(self.0.iter().map(|&p| map(p)).collect())
    }

    /// Marks the wall cells whose centres fall inside the polygon's shadow from scene point `x`.
    #[inline]
    pub fn cast_shadow(&self, x: [f64; 2], d: f64, wall: &Grid, mask: &mut [bool]) {
        let n = self.0.len();
        if n > MAX_VERTICES {
            // Not made by `convex_facets`: its fan of triangles (the same cells, it being convex).
            (1..n - 1).for_each(|k| Triangle([self.0[0], self.0[k], self.0[k + 1]]).cast_shadow(x, d, wall, mask));
            return;
        }
        let mut projected = [[0.0; 2]; MAX_VERTICES];
        for (q, &p) in projected.iter_mut().zip(&self.0) {
            *q = project_to_wall(x, d, p);
        }
        fill_convex(&projected[..n], wall, mask);
    }
}

/// Relative tolerance of the merge: a triangle joins a facet when its vertices lie within this
/// fraction of the seed triangle's longest edge from the seed's plane (a mesh file's float32
/// coordinates round at 6e-8 of their size), a facet's boundary edges lie that close to its
/// hull's, and its hull's area may exceed its triangles' by this fraction. A facet off by that
/// much casts a shadow whose edges move by about that fraction of its size: beyond rounding,
/// far within any rig's tolerances.
const TOLERANCE: f64 = 1e-6;
/// Triangles a convex piece of a non-convex coplanar region takes at most.
const PIECE_TRIANGLES: usize = 64;

/// A mesh's triangles as facets: each set of coplanar triangles joined edge to edge (their
/// third vertices on either side of the shared edge) whose
/// union is a convex polygon of at most [`MAX_VERTICES`] vertices becomes that polygon; every
/// other triangle stays as it is. Returns the polygons, then the triangles left.
pub fn convex_facets(tris: Vec<Triangle>) -> (Vec<ConvexPolygon>, Vec<Triangle>) {
    let mut ids: HashMap<[u64; 3], usize> = HashMap::new();
    let mut points: Vec<[f64; 3]> = Vec::new();
    let corners: Vec<[usize; 3]> = tris
        .iter()
        .map(|t| {
            t.0.map(|p| {
                *ids.entry(p.map(f64::to_bits)).or_insert_with(|| {
                    points.push(p);
                    points.len() - 1
                })
            })
        })
        .collect();
    let mut edges: HashMap<(usize, usize), Vec<usize>> = HashMap::new();
    for (t, c) in corners.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (c[k], c[(k + 1) % 3]);
            edges.entry((a.min(b), a.max(b))).or_default().push(t);
        }
    }
    let normal = |t: usize| {
        let [a, b, c] = tris[t].0;
        cross(sub(b, a), sub(c, a))
    };
    // The triangles sharing an edge with t, with the edge's ends and t's third vertex.
    let across = |t: usize| -> Vec<(usize, usize, usize, usize)> {
        let mut out = Vec::new();
        for e in 0..3 {
            let (a, b, mine) = (corners[t][e], corners[t][(e + 1) % 3], corners[t][(e + 2) % 3]);
            for &o in edges.get(&(a.min(b), a.max(b))).into_iter().flatten() {
                if o != t {
                    out.push((o, a, b, mine));
                }
            }
        }
        out
    };
    let mut taken = vec![false; tris.len()];
    let (mut polygons, mut rest) = (Vec::new(), Vec::new());
    for seed in 0..tris.len() {
        if taken[seed] {
            continue;
        }
        taken[seed] = true;
        let n = normal(seed);
        let area2 = norm(n);
        let size = (0..3).map(|k| norm(sub(tris[seed].0[k], tris[seed].0[(k + 1) % 3]))).fold(0.0, f64::max);
        if !(area2 > 0.0 && area2.is_finite()) {
            rest.push(tris[seed]);
            continue;
        }
        let unit = n.map(|v| v / area2);
        let origin = tris[seed].0[0];
        // The coplanar region: triangles joined edge to edge (two boxes that touch share edges
        // among more than two triangles), each in the seed's plane and on the other side of the
        // shared edge from its neighbour (not overlapping it).
        let mut region = vec![seed];
        let mut k = 0;
        while k < region.len() {
            let t = region[k];
            k += 1;
            for (other, a, b, mine) in across(t) {
                if taken[other] {
                    continue;
                }
                let Some(theirs) = corners[other].into_iter().find(|&v| v != a && v != b) else { continue };
                let side = |p: [f64; 3]| dot(cross(sub(points[b], points[a]), sub(p, points[a])), unit);
                if dot(unit, sub(points[theirs], origin)).abs() > TOLERANCE * size || side(points[mine]) * side(points[theirs]) >= 0.0 {
                    continue;
                }
                taken[other] = true;
                region.push(other);
            }
        }
        let outline = |members: &[usize]| convex_outline(members, &corners, &points, unit, origin, size);
        if let Some(o) = (region.len() > 1).then(|| outline(&region)).flatten() {
            polygons.push(ConvexPolygon(o));
            continue;
        }
        // A region whose union is not convex (or has too many corners): convex pieces grown
        // greedily, a neighbour joining a piece where the piece stays convex, at most
        // PIECE_TRIANGLES to a piece (each try forms the piece's hull again: the cap keeps a
        // finely meshed plane linear in its triangles).
        let mut free: HashMap<usize, bool> = region.iter().map(|&t| (t, true)).collect();
        for &start in &region {
            if !free[&start] {
                continue;
            }
            free.insert(start, false);
            let (mut piece, mut shape) = (vec![start], None);
            let mut k = 0;
            while k < piece.len() {
                let t = piece[k];
                k += 1;
                for (other, ..) in across(t) {
                    if free.get(&other) != Some(&true) || piece.len() == PIECE_TRIANGLES {
                        continue;
                    }
                    piece.push(other);
                    match outline(&piece) {
                        Some(o) => {
                            free.insert(other, false);
                            shape = Some(o);
                        }
                        None => {
                            piece.pop();
                        }
                    }
                }
            }
            match shape {
                Some(o) => polygons.push(ConvexPolygon(o)),
                None => rest.push(tris[start]),
            }
        }
    }
    (polygons, rest)
}

/// The convex outline (3-D vertices in order) of the coplanar triangles `members` (indices
/// into `corners`, vertex indices into `points`) where their union is one convex polygon of at
/// most [`MAX_VERTICES`] corners: their vertices' convex hull in the plane (unit normal `unit`
/// through `origin`), accepted where the triangles cover it in one layer. That takes three
/// conditions, to [`TOLERANCE`] of `size`: every edge two members share has their third
/// vertices on either side (no fold), no edge is shared by more, and every edge only one
/// member has lies on the hull's boundary; then the triangles cover the hull a whole number of
/// times, and their total area equal to the hull's makes it once. None otherwise.
fn convex_outline(members: &[usize], corners: &[[usize; 3]], points: &[[f64; 3]], unit: [f64; 3], origin: [f64; 3], size: f64) -> Option<Vec<[f64; 3]>> {
    // In-plane axes: e1 along the first edge, e2 = unit x e1.
    let c0 = corners[*members.first()?];
    let first = sub(points[c0[1]], points[c0[0]]);
    let e1 = first.map(|v| v / norm(first));
    if !e1.iter().all(|v| v.is_finite()) {
        return None;
    }
    let e2 = cross(unit, e1);
    let plane = |v: usize| {
        let d = sub(points[v], origin);
        [dot(d, e1), dot(d, e2)]
    };
    let mut ids: Vec<usize> = members.iter().flat_map(|&t| corners[t]).collect();
    ids.sort_unstable();
    ids.dedup();
    let hull = convex_hull(ids.iter().map(|&v| (plane(v), v)).collect());
    if hull.len() < 3 || hull.len() > MAX_VERTICES {
        return None;
    }
    // One layer: the members' edges, each with the third vertices of the members that have it.
    let mut uses: HashMap<(usize, usize), Vec<usize>> = HashMap::new();
    for &t in members {
        for e in 0..3 {
            let (a, b) = (corners[t][e], corners[t][(e + 1) % 3]);
            uses.entry((a.min(b), a.max(b))).or_default().push(corners[t][(e + 2) % 3]);
        }
    }
    let tol = TOLERANCE * size;
    let to_boundary = |q: [f64; 2]| {
        (0..hull.len())
            .map(|k| {
                let (a, b) = (hull[k].0, hull[(k + 1) % hull.len()].0);
                turn(a, b, q).abs() / ((b[0] - a[0]).hypot(b[1] - a[1]))
            })
            .fold(f64::INFINITY, f64::min)
    };
    for (&(a, b), thirds) in &uses {
        let (pa, pb) = (plane(a), plane(b));
        let layered = match thirds[..] {
            [_] => [pa, pb, [(pa[0] + pb[0]) / 2.0, (pa[1] + pb[1]) / 2.0]].into_iter().all(|q| to_boundary(q) <= tol),
            [u, w] => turn(pa, pb, plane(u)) * turn(pa, pb, plane(w)) < 0.0,
            _ => false,
        };
        if !layered {
            return None;
        }
    }
    let hull_area = (1..hull.len() - 1).map(|k| turn(hull[0].0, hull[k].0, hull[k + 1].0)).sum::<f64>() / 2.0;
    let total: f64 = members.iter().map(|&t| {
        let [a, b, c] = corners[t].map(|v| points[v]);
        norm(cross(sub(b, a), sub(c, a))) / 2.0
    }).sum();
    ((hull_area - total).abs() <= TOLERANCE * total).then(|| hull.into_iter().map(|(_, v)| points[v]).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::occluder::{merged, Shape};
    use crate::rig::plant::{grow, PlantSpec};
    use crate::rig::PlaneSpec;

    fn wall() -> Grid {
        Grid::from_spec(&PlaneSpec { width: 36.0, height: 24.0, center: [0.0, 0.0], cells: [180, 120] })
    }

    /// A 5 x 5 grid of scene points about `c`, `step` apart.
    fn points(c: [f64; 2], step: f64) -> Vec<[f64; 2]> {
        (0..25).map(|k| [c[0] + ((k % 5) as f64 - 2.0) * step, c[1] + ((k / 5) as f64 - 2.0) * step * 0.93]).collect()
    }

    /// The cells the shapes hide from each scene point of `xs` (at height `d`): (cells hidden
    /// in all, cells where the two sets of shapes disagree).
    fn compare(a: &[Shape], b: &[Shape], d: f64, w: &Grid, xs: &[[f64; 2]]) -> (usize, usize) {
        let (mut hidden, mut differ) = (0, 0);
        for &x in xs {
            let mut masks = [vec![false; w.len()], vec![false; w.len()]];
            for (set, mask) in [a, b].iter().zip(&mut masks) {
                set.iter().for_each(|s| s.cast_shadow(x, d, w, mask));
            }
            hidden += masks[0].iter().filter(|h| **h).count();
            differ += masks[0].iter().zip(&masks[1]).filter(|(p, q)| p != q).count();
        }
        (hidden, differ)
    }

    /// The small rig's plant (120 leaves, each a fan of 8 triangles and a stem of 2) becomes 240
    /// facets, an octagon per leaf and a quadrilateral per stem, and casts the same shadows.
    #[test]
    fn a_plants_leaves_and_stems_become_one_facet_each_with_the_same_shadows() {
        let spec = PlantSpec { center: [0.0, 0.0, 22.5], radius: 10.0, depth: 4.0, leaves: 120, leaf_length: 2.4, leaf_width: 1.1, stem_width: 0.15, seed: 5 };
        let tris = grow(&spec).unwrap();
        assert_eq!(tris.len(), 1200);
        let (polygons, rest) = convex_facets(tris.clone());
        assert!(rest.is_empty(), "{} triangles left", rest.len());
        let mut sizes: Vec<usize> = polygons.iter().map(|p| p.0.len()).collect();
        sizes.sort();
        assert_eq!(sizes, [vec![4; 120], vec![8; 120]].concat());
        let before: Vec<Shape> = tris.into_iter().map(Shape::Tri).collect();
        let after = merged(before.clone());
        let (hidden, differ) = compare(&before, &after, 45.0, &wall(), &points([0.0, 0.0], 3.1));
        assert!(hidden > 50_000, "{hidden}");
        assert_eq!(differ, 0, "of {hidden} hidden cells");
    }

    /// A rotated box's twelve triangles become its six faces; the shadows agree.
    #[test]
    fn a_rotated_box_becomes_six_faces() {
        let rig = |rotate: &str| {
            let text = format!(r#"{{"units":"inches","distance":45,"wall":{{"width":36,"height":24,"cells":[180,120]}},
                "scene":{{"width":14,"height":14,"cells":[14,14]}},"depth_range":[0,0.5],"visibility_supersample":1,
                "occluders":[{{"type":"box","min":[-3,-2,18],"max":[2,3,26]}}],"occluder_pose":{{"translate":[0,0,0],"rotate_deg":{rotate}}}}}"#);
            crate::rig::Rig::from_json(&text, std::path::Path::new("r.json")).unwrap()
        };
        let shapes = rig("[10, 20, 30]").occluder_shapes().unwrap();
        assert_eq!(shapes.len(), 6);
        assert!(shapes.iter().all(|s| matches!(s, Shape::Convex(p) if p.0.len() == 4)), "{shapes:?}");
        let tris: Vec<Shape> = crate::rig::pose::Pose { translate: [0.0; 3], rotate_deg: [10.0, 20.0, 30.0] }.apply(vec![Shape::Aabb([-3.0, -2.0, 18.0], [2.0, 3.0, 26.0])]).unwrap();
        assert_eq!(tris.len(), 12);
        let (hidden, differ) = compare(&tris, &shapes, 45.0, &wall(), &points([0.0, 0.0], 3.1));
        assert!(hidden > 50_000, "{hidden}");
        assert_eq!(differ, 0, "of {hidden} hidden cells");
    }

    /// Coplanar triangles whose union is not convex, that overlap, or whose outline has more
    /// than MAX_VERTICES corners stay triangles; a convex quadrilateral's two merge.
    #[test]
    fn only_convex_unions_are_merged() {
        let z = 5.0;
        // A dart: (0,0), (4,0), (1,1), (0,4), split along (0,0)-(1,1).
        let dart = vec![Triangle([[0.0, 0.0, z], [4.0, 0.0, z], [1.0, 1.0, z]]), Triangle([[0.0, 0.0, z], [1.0, 1.0, z], [0.0, 4.0, z]])];
        assert_eq!(convex_facets(dart).0.len(), 0);
        // Two triangles on the same side of their shared edge.
        let overlap = vec![Triangle([[0.0, 0.0, z], [4.0, 0.0, z], [1.0, 2.0, z]]), Triangle([[0.0, 0.0, z], [4.0, 0.0, z], [2.0, 3.0, z]])];
        assert_eq!(convex_facets(overlap).0.len(), 0);
        // The dart with its inner corner at (4/3, 4/3) and its first triangle twice (a face
        // duplicated, as STL files have): the three triangles' area is the hull's, but they
        // cover it twice on one side and not the notch: no facet covers the notch.
        let t = 4.0 / 3.0;
        let twice = vec![Triangle([[0.0, 0.0, z], [4.0, 0.0, z], [t, t, z]]), Triangle([[0.0, 0.0, z], [t, t, z], [0.0, 4.0, z]]), Triangle([[0.0, 0.0, z], [4.0, 0.0, z], [t, t, z]])];
        let before: Vec<Shape> = twice.iter().map(|&t| Shape::Tri(t)).collect();
        let w = Grid::from_spec(&PlaneSpec { width: 12.0, height: 12.0, center: [2.0, 2.0], cells: [240, 240] });
        let once = merged(before.clone());
        // The repeated triangle is cast once: the dart's two triangles stay.
        assert_eq!(once.len(), 2, "{once:?}");
        let (hidden, differ) = compare(&before, &once, 10.0, &w, &points([1.0, 1.0], 0.5));
        assert!(hidden > 10_000 && differ == 0, "{differ} of {hidden} hidden cells differ");
        // A quadrilateral folded along its diagonal (not coplanar).
        let folded = vec![Triangle([[0.0, 0.0, z], [4.0, 0.0, z], [4.0, 4.0, z]]), Triangle([[0.0, 0.0, z], [4.0, 4.0, z], [0.0, 4.0, z + 0.5]])];
        assert_eq!(convex_facets(folded).0.len(), 0);
        // A convex quadrilateral.
        let quad = vec![Triangle([[0.0, 0.0, z], [4.0, 0.0, z], [5.0, 3.0, z]]), Triangle([[0.0, 0.0, z], [5.0, 3.0, z], [0.5, 4.0, z]])];
        let (polygons, rest) = convex_facets(quad);
        assert_eq!((polygons.len(), polygons[0].0.len(), rest.len()), (1, 4, 0));
        // A fan of 20 about a centre (a 20-gon, beyond MAX_VERTICES): two convex halves.
        let rim = |k: usize| { let a = std::f64::consts::TAU * k as f64 / 20.0; [a.cos(), a.sin(), z] };
        let fan: Vec<Triangle> = (0..20).map(|k| Triangle([[0.0, 0.0, z], rim(k), rim(k + 1)])).collect();
        let (polygons, rest) = convex_facets(fan.clone());
        assert_eq!((polygons.len(), rest.len()), (2, 0));
        // An L of three unit squares (six triangles): convex pieces, the same shadows.
        let sq = |x: f64, y: f64| [Triangle([[x, y, z], [x + 1.0, y, z], [x + 1.0, y + 1.0, z]]), Triangle([[x, y, z], [x + 1.0, y + 1.0, z], [x, y + 1.0, z]])];
        let ell: Vec<Triangle> = [sq(0.0, 0.0), sq(1.0, 0.0), sq(0.0, 1.0)].concat();
        let (polygons, rest) = convex_facets(ell.clone());
        assert_eq!((polygons.len(), rest.len()), (2, 0));
        let w = Grid::from_spec(&PlaneSpec { width: 6.0, height: 6.0, center: [1.0, 1.0], cells: [240, 240] });
        for tris in [fan, ell] {
            let before: Vec<Shape> = tris.into_iter().map(Shape::Tri).collect();
            let (hidden, differ) = compare(&before, &merged(before.clone()), 10.0, &w, &points([0.0, 0.0], 0.7));
            assert!(hidden > 10_000 && differ == 0, "{differ} of {hidden} hidden cells differ");
        }
    }

    /// The real dataset's STL (boxes, 336 triangles) mapped into its rig: its faces merge and
    /// cast the same shadows as its triangles (skips without ../shared).
    #[test]
    fn the_real_meshs_faces_cast_its_triangles_shadows() {
        let Some(dir) = crate::shared_data("real/snlls") else { return };
        let placement = crate::rig::mesh::Placement::new(1.0, Some(&["x".into(), "-z".into(), "-y".into()]), [0.0; 3], [0.0, 0.0, 1.076]).unwrap();
        let tris = crate::rig::mesh::load_mesh(&dir.join("True_occluder_real_mesh.stl"), &placement).unwrap();
        let before: Vec<Shape> = tris.into_iter().map(Shape::Tri).collect();
        let after = merged(before.clone());
        // Measured: 36 facets (the boxes' faces, joined where they touch; 55 while the 70
        // triangles the file lists twice were cast twice).
        assert!(after.len() <= 40, "{} triangles -> {} primitives", before.len(), after.len());
        let w = Grid::from_spec(&PlaneSpec { width: 0.939, height: 0.939, center: [1.2775, -0.5195], cells: [128, 128] });
        let (hidden, differ) = compare(&before, &after, 1.076, &w, &points([0.354, -0.233], 0.15));
        assert!(hidden > 10_000, "{hidden}");
        assert_eq!(differ, 0, "of {hidden} hidden cells");
    }
}

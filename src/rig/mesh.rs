//! Triangles as occluder primitives: shadow rasterisation onto the wall grid, polygon
//! triangulation and Wavefront OBJ loading.
//!
//! The shadow of a triangle seen from a scene point is the triangle of its three vertices
//! centrally projected onto the wall (every vertex lies strictly between the planes), so the
//! visibility test per wall cell is an exact point-in-triangle test at the cell centre.

use std::path::Path;

use super::occluder::project_to_wall;
use super::Grid;

/// A triangle in rig coordinates (x, y, z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Triangle(pub [[f64; 3]; 3]);

impl Triangle {
    /// Range of heights the triangle spans.
    pub fn z_span(&self) -> (f64, f64) {
        let z = self.0.map(|p| p[2]);
        (z[0].min(z[1]).min(z[2]), z[0].max(z[1]).max(z[2]))
    }

    /// Marks the wall cells whose centres fall inside the triangle's shadow from scene point `x`.
    pub fn cast_shadow(&self, x: [f64; 2], d: f64, wall: &Grid, mask: &mut [bool]) {
        let [a, b, c] = self.0.map(|p| project_to_wall(x, d, p));
        let area2 = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
        if area2 == 0.0 || !area2.is_finite() {
            return; // seen edge-on: no area
        }
        let s = area2.signum();
        let edge = |p: [f64; 2], q: [f64; 2], u: [f64; 2]| s * ((q[0] - p[0]) * (u[1] - p[1]) - (q[1] - p[1]) * (u[0] - p[0]));
        let inside = |u: [f64; 2]| edge(a, b, u) >= 0.0 && edge(b, c, u) >= 0.0 && edge(c, a, u) >= 0.0;
        let rect = [a[0].min(b[0]).min(c[0]), a[0].max(b[0]).max(c[0]), a[1].min(b[1]).min(c[1]), a[1].max(b[1]).max(c[1])];
        let cols = wall.cols_within(rect[0], rect[1]);
        if cols.is_empty() {
            return;
        }
        // A wall row's cells inside the triangle are one run: bound it from the three edges (each
        // linear in u along the row, its bound linear in v), one cell of slack each side, then
        // settle both ends with the exact test (what testing every cell of the bounding
        // rectangle gives, at a few tests a row). The bounds need only be conservative: cell
        // indices are rounded outwards by truncation, and the exact test trims them.
        // Per edge, edge(p, q, (u, v)) = alpha(v) + beta u with alpha(v) = a0 + a1 v: a bound
        // u >= -alpha / beta (beta > 0) or u <= (beta < 0), linear in v: c0 + c1 v. An edge
        // along the row (beta = 0) keeps the row or not by the sign of alpha, computed as the
        // exact test computes it: s (q_u - p_u) (v - p_v), held as (c0, c1) = (p_v, s (q_u - p_u)).
        let lines = [(a, b), (b, c), (c, a)].map(|(p, q)| {
            let beta = -s * (q[1] - p[1]);
            let (a1, a0) = (s * (q[0] - p[0]), s * ((q[1] - p[1]) * p[0] - (q[0] - p[0]) * p[1]));
            if beta == 0.0 { (beta, p[1], a1) } else { (beta, -a0 / beta, -a1 / beta) }
        });
        let inv_dx = 1.0 / wall.dx;
        for j in wall.rows_within(rect[2], rect[3]) {
            let v = wall.center(cols.start, j)[1];
            let (mut lo, mut hi) = (rect[0], rect[1]);
            for &(beta, c0, c1) in &lines {
                if beta > 0.0 {
                    lo = lo.max(c0 + c1 * v);
                } else if beta < 0.0 {
                    hi = hi.min(c0 + c1 * v);
                } else if c1 * (v - c0) < 0.0 {
                    lo = f64::INFINITY;
                }
            }
            // Truncation toward zero of a non-negative index is its floor: at or below the
            // first centre >= lo - dx, and (plus one) past the last centre <= hi + dx.
            let first = (lo - wall.dx - wall.x0) * inv_dx;
            let last = (hi + wall.dx - wall.x0) * inv_dx;
            let run = (if first > 0.0 { first as usize } else { 0 })..(if last >= 0.0 { (last as usize).saturating_add(1) } else { 0 });
            let (mut i0, mut i1) = (run.start.max(cols.start), run.end.min(cols.end));
            while i0 < i1 && !inside(wall.center(i0, j)) {
                i0 += 1;
            }
            while i1 > i0 && !inside(wall.center(i1 - 1, j)) {
                i1 -= 1;
            }
            if i0 < i1 {
                mask[j * wall.nx + i0..j * wall.nx + i1].fill(true);
            }
        }
    }
}

/// Splits a planar polygon (convex or not, vertices in order) into triangles by ear clipping.
pub fn triangulate_polygon(vertices: &[[f64; 3]]) -> Result<Vec<Triangle>, String> {
    if vertices.len() < 3 {
        return Err(format!("a polygon needs at least 3 vertices, got {}", vertices.len()));
    }
    if vertices.iter().flatten().any(|v| !v.is_finite()) {
        return Err("polygon vertices must be finite".into());
    }
    // Newell's normal, then drop the axis it points along most.
    let mut n = [0.0f64; 3];
    for (i, p) in vertices.iter().enumerate() {
        let q = vertices[(i + 1) % vertices.len()];
        n[0] += (p[1] - q[1]) * (p[2] + q[2]);
        n[1] += (p[2] - q[2]) * (p[0] + q[0]);
        n[2] += (p[0] - q[0]) * (p[1] + q[1]);
    }
    let norm = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if norm == 0.0 {
        return Err("polygon has zero area (collinear vertices)".into());
    }
    let unit = n.map(|c| c / norm);
    let offset = unit[0] * vertices[0][0] + unit[1] * vertices[0][1] + unit[2] * vertices[0][2];
    let scale = vertices.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-300);
    if let Some(p) = vertices.iter().find(|p| (unit[0] * p[0] + unit[1] * p[1] + unit[2] * p[2] - offset).abs() > 1e-6 * scale) {
        return Err(format!("polygon is not planar: vertex {p:?} lies off the plane of the first vertices"));
    }
    let drop = (0..3).max_by(|&i, &j| unit[i].abs().total_cmp(&unit[j].abs())).unwrap_or(2);
    let keep: Vec<usize> = (0..3).filter(|&k| k != drop).collect();
    let flat: Vec<f64> = vertices.iter().flat_map(|p| [p[keep[0]], p[keep[1]]]).collect();
    let idx = earcutr::earcut(&flat, &[], 2).map_err(|e| format!("polygon could not be triangulated: {e:?}"))?;
    if idx.is_empty() {
        return Err("polygon could not be triangulated (self-intersecting?)".into());
    }
    Ok(idx.chunks(3).map(|t| Triangle([vertices[t[0]], vertices[t[1]], vertices[t[2]]])).collect())
}

/// Reads the triangles of every model in an OBJ file, scaled by `scale` about the origin and then
/// translated by `translate` (rig units).
pub fn load_obj(path: &Path, scale: f64, translate: [f64; 3]) -> Result<Vec<Triangle>, String> {
    let opts = tobj::LoadOptions { triangulate: true, single_index: true, ..Default::default() };
    let (models, _) = tobj::load_obj(path, &opts).map_err(|e| format!("{}: cannot read the OBJ mesh: {e}", path.display()))?;
    let mut tris = Vec::new();
    for m in &models {
        let pos = &m.mesh.positions;
        let vertex = |i: u32| -> Result<[f64; 3], String> {
            let i = i as usize * 3;
            pos.get(i..i + 3)
                .map(|p| std::array::from_fn(|k| p[k] as f64 * scale + translate[k]))
                .ok_or_else(|| format!("{}: face refers to a missing vertex", path.display()))
        };
        for f in m.mesh.indices.chunks_exact(3) {
            tris.push(Triangle([vertex(f[0])?, vertex(f[1])?, vertex(f[2])?]));
        }
    }
    if tris.is_empty() {
        return Err(format!("{}: the OBJ file holds no triangles", path.display()));
    }
    Ok(tris)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::PlaneSpec;

    /// The run-per-row rasterisation marks exactly the cells whose centres pass the three edge
    /// tests (every cell of the bounding rectangle tested), for triangles of all orientations,
    /// slivers, ones reaching past the wall and ones seen from off-axis scene points.
    #[test]
    fn shadow_runs_match_testing_every_cell() {
        let w = Grid::from_spec(&PlaneSpec { width: 8.0, height: 6.0, center: [0.3, -0.2], cells: [97, 71] });
        let mut seed = 7u64;
        let mut next = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for case in 0..400 {
            let span = if case % 4 == 0 { 12.0 } else { 3.0 };
            let p = |r: &mut dyn FnMut() -> f64| [(r() - 0.5) * span, (r() - 0.5) * span, 1.0 + 7.0 * r()];
            let mut tri = Triangle([p(&mut next), p(&mut next), p(&mut next)]);
            if case % 7 == 0 {
                tri.0[2] = [tri.0[0][0] + 1e-3 * next(), tri.0[0][1] + 2.0, tri.0[0][2]];
            }
            let x = [(next() - 0.5) * 4.0, (next() - 0.5) * 4.0];
            let mut fast = vec![false; w.len()];
            tri.cast_shadow(x, 10.0, &w, &mut fast);
            let [a, b, c] = tri.0.map(|q| project_to_wall(x, 10.0, q));
            let s = ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])).signum();
            let edge = |p: [f64; 2], q: [f64; 2], u: [f64; 2]| s * ((q[0] - p[0]) * (u[1] - p[1]) - (q[1] - p[1]) * (u[0] - p[0]));
            let slow: Vec<bool> = (0..w.len()).map(|n| {
                let u = w.center(n % w.nx, n / w.nx);
                s != 0.0 && edge(a, b, u) >= 0.0 && edge(b, c, u) >= 0.0 && edge(c, a, u) >= 0.0
            }).collect();
            assert_eq!(fast, slow, "case {case}: {tri:?} from {x:?}");
        }
    }

    fn shadow_area(tris: &[Triangle], x: [f64; 2], d: f64) -> f64 {
        let w = Grid::from_spec(&PlaneSpec { width: 8.0, height: 8.0, center: [0.0, 0.0], cells: [160, 160] });
        let mut mask = vec![false; w.len()];
        for t in tris {
            t.cast_shadow(x, d, &w, &mut mask);
        }
        mask.iter().filter(|&&m| m).count() as f64 * w.cell_area()
    }

    #[test]
    fn non_convex_polygon_shadow_has_the_projected_area() {
        // An L-shape of area 3 at half height: its shadow is magnified 2x per axis (area 12).
        let l = [[0.0, 0.0, 5.0], [2.0, 0.0, 5.0], [2.0, 1.0, 5.0], [1.0, 1.0, 5.0], [1.0, 2.0, 5.0], [0.0, 2.0, 5.0]];
        let tris = triangulate_polygon(&l).unwrap();
        assert_eq!(tris.len(), 4);
        let area = shadow_area(&tris, [0.0, 0.0], 10.0);
        assert!((area - 12.0).abs() < 0.25, "area {area}");
    }

    #[test]
    fn bad_polygons_are_refused() {
        assert!(triangulate_polygon(&[[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]]).is_err());
        assert!(triangulate_polygon(&[[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [2.0, 0.0, 1.0]]).is_err());
        let warped = [[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [1.0, 1.0, 2.0], [0.0, 1.0, 1.0]];
        assert!(triangulate_polygon(&warped).unwrap_err().contains("not planar"));
    }

    #[test]
    fn obj_tetrahedron_loads_and_casts_a_shadow() {
        let dir = std::env::temp_dir().join(format!("penumbra-obj-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("square.obj");
        std::fs::write(&path, "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nf 1 2 3 4\n").unwrap();
        let tris = load_obj(&path, 0.5, [0.0, 0.0, 5.0]).unwrap();
        assert_eq!(tris.len(), 2);
        // A 1 x 1 square at half height casts a 2 x 2 shadow.
        let area = shadow_area(&tris, [0.3, 0.0], 10.0);
        assert!((area - 4.0).abs() < 0.1, "area {area}");
        assert!(load_obj(&dir.join("missing.obj"), 1.0, [0.0; 3]).unwrap_err().contains("missing.obj"));
        std::fs::remove_dir_all(&dir).ok();
    }
}

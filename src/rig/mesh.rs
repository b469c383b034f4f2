//! Triangles as occluder primitives: their shadows, polygon triangulation and mesh loading
//! (Wavefront OBJ through tobj, binary and ASCII STL through stl_io), placed into the rig by a
//! [`Placement`].
//!
//! The shadow of a triangle seen from a scene point is the triangle of its three vertices
//! centrally projected onto the wall (every vertex lies strictly between the planes), so the
//! visibility test per wall cell is an exact point-in-triangle test at the cell centre
//! (`raster::fill_convex`). Coplanar neighbours are cast together as convex facets (`facets`).

use std::path::Path;

use super::Grid;

/// Where the ray from scene point `x` (at height `d`) through point `p` (height p[2] < d) meets the wall.
#[inline]
pub fn project_to_wall(x: [f64; 2], d: f64, p: [f64; 3]) -> [f64; 2] {
    project_magnified(x, [p[0], p[1]], magnification(d, p[2]))
}

/// [`project_to_wall`] of a point at lateral position `p` whose [`magnification`] `m` is known.
#[inline]
pub fn project_magnified(x: [f64; 2], p: [f64; 2], m: f64) -> [f64; 2] {
    [x[0] + (p[0] - x[0]) * m, x[1] + (p[1] - x[1]) * m]
}

/// The central projection's magnification from a scene point (height d) onto the wall of a
/// point at height z: the wall point is x + (p - x) d / (d - z).
#[inline]
pub fn magnification(d: f64, z: f64) -> f64 {
    d / (d - z)
}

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
    #[inline]
    pub fn cast_shadow(&self, x: [f64; 2], d: f64, wall: &Grid, mask: &mut [bool]) {
        // (Written out: `array::map` is not inlined here, a call per triangle and scene point.)
        let projected = [project_to_wall(x, d, self.0[0]), project_to_wall(x, d, self.0[1]), project_to_wall(x, d, self.0[2])];
        super::raster::fill_convex(&projected, wall, mask);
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

/// How a mesh file's coordinates become rig coordinates. A file point p becomes
///
/// `p_rig = R(rotate_deg) (A (scale p) - c) + c + translate`
///
/// where A is the axes map ([`parse_axes`]), c the centroid of the mapped and scaled vertices
/// A (scale p) (the mean of the mesh's distinct vertex positions) and R the rotation about rig
/// x, then y, then z by `rotate_deg` degrees (right-handed: +90 about z takes x to y), so the
/// rotation turns the mesh in place before `translate` moves it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    /// Uniform scale, applied first (about the file's origin).
    pub scale: f64,
    /// Axes map A: rig coordinate i = sum over k of `axes[i][k]` * file coordinate k.
    pub axes: [[f64; 3]; 3],
    /// Rotation angles (degrees) about rig x, y, z, applied in that order about the centroid.
    pub rotate_deg: [f64; 3],
    /// Translation, applied last.
    pub translate: [f64; 3],
}

impl Placement {
    /// A placement from a rig file's mesh fields (`axes` as there, `None`: the file's axes are
    /// the rig's), checked: a positive finite scale, finite angles and translation.
    pub fn new(scale: f64, axes: Option<&[String; 3]>, rotate_deg: [f64; 3], translate: [f64; 3]) -> Result<Placement, String> {
        if !(scale.is_finite() && scale > 0.0) {
            return Err(format!("scale must be positive, got {scale}"));
        }
        if rotate_deg.iter().chain(&translate).any(|v| !v.is_finite()) {
            return Err("rotate_deg and translate must be finite".into());
        }
        let axes = match axes {
            Some(a) => parse_axes(a)?,
            None => [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        };
        Ok(Placement { scale, axes, rotate_deg, translate })
    }

    /// Places file triangles (see the type's notes).
    pub fn apply(&self, file_triangles: &[[[f64; 3]; 3]]) -> Vec<Triangle> {
        let map = |p: [f64; 3]| -> [f64; 3] { std::array::from_fn(|i| (0..3).map(|k| self.axes[i][k] * self.scale * p[k]).sum()) };
        let t = self.translate;
        if self.rotate_deg == [0.0; 3] {
            return file_triangles.iter().map(|tri| Triangle(tri.map(|p| {
                let q = map(p);
                [q[0] + t[0], q[1] + t[1], q[2] + t[2]]
            }))).collect();
        }
        let mut seen = std::collections::HashSet::new();
        let (mut sum, mut n) = ([0.0f64; 3], 0usize);
        for p in file_triangles.iter().flatten() {
            if seen.insert(p.map(f64::to_bits)) {
                let q = map(*p);
                (0..3).for_each(|k| sum[k] += q[k]);
                n += 1;
            }
        }
        let c = sum.map(|v| v / n.max(1) as f64);
        let r = rotation(self.rotate_deg);
        file_triangles.iter().map(|tri| Triangle(tri.map(|p| {
            let q = map(p);
            let d = [q[0] - c[0], q[1] - c[1], q[2] - c[2]];
            std::array::from_fn(|i| r[i][0] * d[0] + r[i][1] * d[1] + r[i][2] * d[2] + c[i] + t[i])
        }))).collect()
    }
}

/// The axes map of a rig file's `axes`: entry i names the mesh-file axis that becomes rig axis
/// i (x, y, z), one of "x", "y", "z", "-x", "-y", "-z"; together a signed permutation. E.g.
/// `["x", "z", "-y"]`: rig x = file x, rig y = file z, rig z = -file y.
pub fn parse_axes(axes: &[String; 3]) -> Result<[[f64; 3]; 3], String> {
    let bad = || format!("axes {axes:?} must name, for rig x, y and z in turn, the mesh-file axis that becomes it: each of \"x\", \"y\", \"z\" once, each optionally negated with \"-\" (e.g. [\"x\", \"z\", \"-y\"])");
    let mut a = [[0.0; 3]; 3];
    let mut used = [false; 3];
    for (i, name) in axes.iter().enumerate() {
        let (sign, axis) = match name.trim().strip_prefix('-') {
            Some(rest) => (-1.0, rest),
            None => (1.0, name.trim().strip_prefix('+').unwrap_or(name.trim())),
        };
        let k = match axis {
            "x" | "X" => 0,
            "y" | "Y" => 1,
            "z" | "Z" => 2,
            _ => return Err(bad()),
        };
        if std::mem::replace(&mut used[k], true) {
            return Err(bad());
        }
        a[i][k] = sign;
    }
    Ok(a)
}

/// The rotation by `deg` degrees about x, then y, then z (fixed rig axes): Rz Ry Rx.
pub fn rotation(deg: [f64; 3]) -> [[f64; 3]; 3] {
    let [(sx, cx), (sy, cy), (sz, cz)] = deg.map(|d| {
        // Exact quarter turns, so that 90 degrees maps axes onto axes without rounding.
        let d = d.rem_euclid(360.0);
        match d {
            0.0 => (0.0, 1.0),
            90.0 => (1.0, 0.0),
            180.0 => (0.0, -1.0),
            270.0 => (-1.0, 0.0),
            _ => d.to_radians().sin_cos(),
        }
    });
    let rx = [[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]];
    let ry = [[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]];
    let rz = [[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]];
    let mul = |a: [[f64; 3]; 3], b: [[f64; 3]; 3]| -> [[f64; 3]; 3] { std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum())) };
    mul(rz, mul(ry, rx))
}

/// Reads a mesh file's triangles in file coordinates, by extension: `.obj` (Wavefront, every
/// model, polygons triangulated) or `.stl` (binary or ASCII). Errors name the file.
pub fn read_mesh_file(path: &Path) -> Result<Vec<[[f64; 3]; 3]>, String> {
    let tris = match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
        Some("obj") => read_obj(path)?,
        Some("stl") => read_stl(path)?,
        _ => return Err(format!("{}: unsupported mesh file type; use a Wavefront .obj or an .stl (binary or ASCII) file", path.display())),
    };
    if tris.is_empty() {
        return Err(format!("{}: the mesh file holds no triangles", path.display()));
    }
    if tris.iter().flatten().flatten().any(|v| !v.is_finite()) {
        return Err(format!("{}: the mesh has a vertex that is not finite (NaN or Inf)", path.display()));
    }
    Ok(tris)
}

/// Reads a mesh file ([`read_mesh_file`]) and places it in the rig.
pub fn load_mesh(path: &Path, placement: &Placement) -> Result<Vec<Triangle>, String> {
    Ok(placement.apply(&read_mesh_file(path)?))
}

/// Reads the triangles of every model in an OBJ file, scaled by `scale` about the origin and then
/// translated by `translate` (rig units).
pub fn load_obj(path: &Path, scale: f64, translate: [f64; 3]) -> Result<Vec<Triangle>, String> {
    load_mesh(path, &Placement::new(scale, None, [0.0; 3], translate)?)
}

fn read_obj(path: &Path) -> Result<Vec<[[f64; 3]; 3]>, String> {
    let opts = tobj::LoadOptions { triangulate: true, single_index: true, ..Default::default() };
    let bytes = crate::input::read(path).map_err(|e| format!("{}: cannot read the OBJ mesh: {e}", path.display()))?;
    // Materials (`mtllib`) are never opened: penumbra does not use them, and the file they
    // name could be anything (a device).
    let (models, _) = tobj::load_obj_buf(&mut std::io::Cursor::new(bytes), &opts, |_| Err(tobj::LoadError::OpenFileFailed)).map_err(|e| format!("{}: cannot read the OBJ mesh: {e}", path.display()))?;
    let mut tris = Vec::new();
    for m in &models {
        let pos = &m.mesh.positions;
        let vertex = |i: u32| -> Result<[f64; 3], String> {
            let i = i as usize * 3;
            pos.get(i..i + 3)
                .map(|p| std::array::from_fn(|k| p[k] as f64))
                .ok_or_else(|| format!("{}: face refers to a missing vertex", path.display()))
        };
        for f in m.mesh.indices.chunks_exact(3) {
            tris.push([vertex(f[0])?, vertex(f[1])?, vertex(f[2])?]);
        }
    }
    Ok(tris)
}

/// Reads a binary or ASCII STL file. A file whose size is exactly that of a binary STL of the
/// triangle count in its header (84 + 50 n bytes) is binary, even when its free-text header
/// starts with `solid` as some exporters write; otherwise it must be ASCII (`solid name`,
/// `facet normal ...`, ...).
fn read_stl(path: &Path) -> Result<Vec<[[f64; 3]; 3]>, String> {
    let mut bytes = crate::input::read(path).map_err(|e| format!("{}: cannot read the STL mesh: {e}", path.display()))?;
    let count = bytes.get(80..84).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as u64);
    let binary_len = count.map(|n| 84 + 50 * n);
    let as_binary = match (count, binary_len) {
        (Some(n), Some(need)) => format!("; read as a binary STL its header says {n} triangles, which need {need} bytes, but the file has {}", bytes.len()),
        _ => format!("; it is too short ({} bytes) for a binary STL", bytes.len()),
    };
    let binary = binary_len == Some(bytes.len() as u64);
    if binary {
        if bytes.starts_with(b"solid") {
            bytes[0] = b'_'; // free text in a binary header: keep stl_io from reading it as ASCII
        }
    } else if bytes.starts_with(b"solid") {
        if bytes.get(5) != Some(&b' ') {
            bytes.insert(5, b' '); // stl_io wants "solid " even when the solid has no name
        }
    } else {
        return Err(format!("{}: not an STL mesh: an ASCII STL starts with `solid`{as_binary}; the file may be truncated", path.display()));
    }
    let mut cursor = std::io::Cursor::new(bytes);
    let read = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| -> std::io::Result<Vec<[[f64; 3]; 3]>> {
        let mut tris = Vec::new();
        for t in stl_io::create_stl_reader(&mut cursor)? {
            tris.push(t?.vertices.map(|v| v.0.map(f64::from)));
        }
        Ok(tris)
    }));
    match read {
        Ok(Ok(tris)) => Ok(tris),
        Ok(Err(e)) if binary => Err(format!("{}: cannot read the binary STL mesh: {e}", path.display())),
        Ok(Err(e)) => Err(format!("{}: cannot read the ASCII STL mesh: {e}{as_binary}", path.display())),
        Err(_) => Err(format!("{}: cannot read the STL mesh: the reader failed on it (corrupt file)", path.display())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::PlaneSpec;

    /// Every cell centre's exact test of the triangle's shadow from `x`, for comparison.
    fn tested_every_cell(tri: &Triangle, x: [f64; 2], d: f64, w: &Grid) -> Vec<bool> {
        crate::rig::raster::tests::tested_every_cell(&tri.0.map(|q| project_to_wall(x, d, q)), w)
    }

    /// An edge whose slope across the rows is subnormal (1 / beta overflows, its bound is NaN)
    /// along a row of cell centres: the runs are settled by the exact test, not by the bounds
    /// left (found by review: the skip of the exact test had marked the row).
    #[test]
    fn a_bound_that_is_not_finite_leaves_the_runs_to_the_exact_test() {
        // Centres at multiples of 0.5 from -1.75 (columns) and -2 (rows): row 4 is v = 0.
        let w = Grid::from_spec(&PlaneSpec { width: 4.0, height: 4.5, center: [0.0, 0.0], cells: [8, 9] });
        assert_eq!(w.center(0, 4), [-1.75, 0.0]);
        // From the origin at d = 10, height 5 projects at twice the coordinates: (0, 0),
        // (1, 1e-310), (0, 1); the row v = 0 lies just below the first edge.
        let tri = Triangle([[0.0, 0.0, 5.0], [0.5, 0.5e-310, 5.0], [0.0, 0.5, 5.0]]);
        let mut mask = vec![false; w.len()];
        tri.cast_shadow([0.0, 0.0], 10.0, &w, &mut mask);
        assert_eq!(mask, tested_every_cell(&tri, [0.0, 0.0], 10.0, &w));
        assert!(!mask[4 * 8 + 4] && !mask[4 * 8 + 5], "row v = 0 is outside");
    }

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
            if case % 5 == 0 {
                // An edge all but along the wall's rows (beta near zero: the bound's terms are
                // huge and cancel), at the height of its first vertex.
                tri.0[1] = [tri.0[0][0] + 2.0 + next(), tri.0[0][1] + 1e-9 * (next() - 0.5), tri.0[0][2]];
            }
            if case % 11 == 0 {
                // A vertex whose shadow from the origin falls on a row of cell centres.
                tri.0[0][1] = w.center(0, 35)[1] * (10.0 - tri.0[0][2]) / 10.0;
            }
            if case % 13 == 0 {
                // An edge along a column of cell centres seen from the origin (two vertices at
                // one height projecting onto column 20's centres): the runs' ends fall on the
                // edge, where only the exact test can settle them.
                let z = tri.0[0][2];
                let u = w.center(20, 0)[0] * (10.0 - z) / 10.0;
                tri.0[0] = [u, tri.0[0][1], z];
                tri.0[1] = [u, tri.0[0][1] + 2.5, z];
            }
            let x = [(next() - 0.5) * 4.0, (next() - 0.5) * 4.0];
            // Seen from the origin, case 11's first vertex projects onto row 35's centres, and
            // case 13's edge onto column 20's.
            let x = if case % 11 == 0 || case % 13 == 0 { [0.0, 0.0] } else { x };
            let mut fast = vec![false; w.len()];
            tri.cast_shadow(x, 10.0, &w, &mut fast);
            assert_eq!(fast, tested_every_cell(&tri, x, 10.0, &w), "case {case}: {tri:?} from {x:?}");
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
        // A material library is never opened (this one would read forever).
        let with_mtl = dir.join("mtl.obj");
        std::fs::write(&with_mtl, "mtllib /dev/zero\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nf 1 2 3\n").unwrap();
        assert_eq!(load_obj(&with_mtl, 1.0, [0.0; 3]).unwrap().len(), 1);
        std::fs::remove_dir_all(&dir).ok();
    }

    /// The real dataset's occluder (binary STL, world metres: x lateral, y depth from the
    /// monitor, z height) mapped into a rig with the wall at z = 0 and the monitor at z = 1.076,
    /// as `calibration/snlls-rig.json` maps it (rig y = -world z).
    #[test]
    fn real_stl_mesh_maps_into_the_rig() {
        let Some(dir) = crate::shared_data("real/snlls") else { return };
        let axes = ["x", "-z", "-y"].map(String::from);
        let placement = Placement::new(1.0, Some(&axes), [0.0; 3], [0.0, 0.0, 1.076]).unwrap();
        let tris = load_mesh(&dir.join("True_occluder_real_mesh.stl"), &placement).unwrap();
        assert_eq!(tris.len(), 336);
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for p in tris.iter().flat_map(|t| t.0) {
            (0..3).for_each(|k| (lo[k], hi[k]) = (lo[k].min(p[k]), hi[k].max(p[k])));
        }
        let want = [(0.553, 0.806), (-0.386, -0.08), (0.478, 0.5135)];
        for k in 0..3 {
            assert!((lo[k] - want[k].0).abs() < 1e-3 && (hi[k] - want[k].1).abs() < 1e-3, "axis {k}: {} .. {}", lo[k], hi[k]);
        }
    }

    /// An ASCII STL (also one whose `solid` has no name) loads; a binary STL whose free-text
    /// header starts with `solid` is still read as binary; truncated and garbage files are
    /// errors naming the file.
    #[test]
    fn ascii_and_binary_stl_load_and_bad_ones_are_refused() {
        let dir = std::env::temp_dir().join(format!("penumbra-stl-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let facet = |v: [[f32; 3]; 3]| {
            let mut s = "  facet normal 0 0 1\n    outer loop\n".to_string();
            v.iter().for_each(|p| s += &format!("      vertex {} {} {}\n", p[0], p[1], p[2]));
            s + "    endloop\n  endfacet\n"
        };
        let square = [[[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0]], [[-1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]]];
        let ascii = format!("solid square\n{}{}endsolid square\n", facet(square[0]), facet(square[1]));
        let path = dir.join("square.stl");
        std::fs::write(&path, &ascii).unwrap();
        let tris = load_obj(&path, 0.5, [0.0, 0.0, 5.0]).unwrap(); // load_obj dispatches by extension too
        assert_eq!(tris.len(), 2);
        assert_eq!(tris[1].0[2], [-0.5, 0.5, 5.0]);
        let area = shadow_area(&tris, [0.3, 0.0], 10.0);
        assert!((area - 4.0).abs() < 0.1, "area {area}");
        std::fs::write(&path, ascii.replacen("solid square", "solid", 1)).unwrap();
        assert_eq!(read_mesh_file(&path).unwrap().len(), 2);

        let mut binary = format!("{:<80}", "solid exported by some CAD tool").into_bytes();
        binary.extend(2u32.to_le_bytes());
        for t in square {
            binary.extend([0.0f32, 0.0, 1.0].iter().flat_map(|v| v.to_le_bytes()));
            binary.extend(t.iter().flatten().flat_map(|&v: &f32| v.to_le_bytes()));
            binary.extend([0u8; 2]);
        }
        let bin = dir.join("square-binary.STL");
        std::fs::write(&bin, &binary).unwrap();
        let raw = read_mesh_file(&bin).unwrap();
        assert_eq!(raw.len(), 2);
        assert_eq!(raw[0][1], [1.0, -1.0, 0.0]);

        let refused = |bytes: &[u8]| {
            std::fs::write(&bin, bytes).unwrap();
            let e = read_mesh_file(&bin).unwrap_err();
            assert!(e.starts_with(&format!("{}: ", bin.display())), "{e}");
            e
        };
        let e = refused(&binary[..binary.len() - 7]);
        assert!(e.contains("header says 2 triangles, which need 184 bytes, but the file has 177"), "{e}");
        binary[0] = b'x';
        refused(&binary[..binary.len() - 7]);
        refused(b"");
        refused(&[0xff; 300]);
        refused(b"solid x\n  facet normal 0 0 1\n    outer loop\n      vertex 0 0 nan\n");
        refused(b"solid x\n  facet normal 0 0\n");
        let e = refused(b"solid x\nendsolid x\n");
        assert!(e.contains("holds no triangles"), "{e}");
        let mut nan = binary.clone();
        nan[0] = b'x';
        nan[96..100].copy_from_slice(&f32::NAN.to_le_bytes());
        assert!(refused(&nan).contains("not finite"));
        let e = read_mesh_file(&dir.join("mesh.ply")).unwrap_err();
        assert!(e.contains("mesh.ply") && e.contains(".stl"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    /// rotate_deg turns the mapped, scaled mesh about its centroid before translate; the
    /// rotations are right-handed and applied about x, then y, then z.
    #[test]
    fn rotation_is_about_the_centroid_before_translation() {
        let tri = [[1.0, 0.0, 5.0], [3.0, 0.0, 5.0], [1.0, 3.0, 5.0]]; // centroid (5/3, 1, 5)
        let p = Placement::new(1.0, None, [0.0, 0.0, 90.0], [0.5, 0.0, 1.0]).unwrap();
        let got = p.apply(&[tri])[0].0;
        let want = [[8.0 / 3.0 + 0.5, 1.0 / 3.0, 6.0], [8.0 / 3.0 + 0.5, 7.0 / 3.0, 6.0], [-1.0 / 3.0 + 0.5, 1.0 / 3.0, 6.0]];
        for (g, w) in got.iter().zip(&want) {
            assert!((0..3).all(|k| (g[k] - w[k]).abs() < 1e-12), "{got:?} vs {want:?}");
        }
        // Scale and axes come first: the centroid is that of the mapped mesh.
        let axes = ["y", "-x", "z"].map(String::from);
        let q = Placement::new(2.0, Some(&axes), [0.0, 0.0, -90.0], [0.0; 3]).unwrap().apply(&[tri])[0].0;
        // Mapped: (y, -x, z) * 2 = (0, -2, 10), (0, -6, 10), (6, -2, 10); centroid (2, -10/3, 10);
        // -90 about z: (dx, dy) -> (dy, -dx).
        let want = [[2.0 + 4.0 / 3.0, -10.0 / 3.0 + 2.0, 10.0], [2.0 - 8.0 / 3.0, -10.0 / 3.0 + 2.0, 10.0], [2.0 + 4.0 / 3.0, -10.0 / 3.0 - 4.0, 10.0]];
        for (g, w) in q.iter().zip(&want) {
            assert!((0..3).all(|k| (g[k] - w[k]).abs() < 1e-12), "{q:?} vs {want:?}");
        }
        let apply = |r: [[f64; 3]; 3], v: [f64; 3]| -> [f64; 3] { std::array::from_fn(|i| (0..3).map(|k| r[i][k] * v[k]).sum()) };
        assert_eq!(apply(rotation([90.0, 0.0, 0.0]), [0.0, 1.0, 0.0]), [0.0, 0.0, 1.0]);
        assert_eq!(apply(rotation([0.0, 90.0, 0.0]), [0.0, 0.0, 1.0]), [1.0, 0.0, 0.0]);
        // x first, then z: z -> -y -> x (the other order would give -y).
        assert_eq!(apply(rotation([90.0, 0.0, 90.0]), [0.0, 0.0, 1.0]), [1.0, 0.0, 0.0]);
        let r = rotation([30.0, -45.0, 200.0]);
        let v = apply(r, [0.3, -1.2, 2.0]);
        assert!(((v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) - (0.09 + 1.44 + 4.0)).abs() < 1e-12);
    }

    #[test]
    fn axes_must_be_a_signed_permutation() {
        let parse = |a: [&str; 3]| parse_axes(&a.map(String::from));
        assert_eq!(parse(["x", "z", "-y"]).unwrap(), [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]);
        for bad in [["x", "x", "z"], ["x", "y", "w"], ["x", "-", "z"], ["x", "y", "--z"]] {
            let e = parse(bad).unwrap_err();
            assert!(e.contains("each of \"x\", \"y\", \"z\" once"), "{e}");
        }
    }
}

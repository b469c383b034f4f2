//! Light transport from the scene plane to the wall: visibility v(x, u) through the occluders and
//! the weights W(x, u) = v * cos^2(theta) / r^2 * dA_x (times an optional emitter directivity
//! cos^p). The N x MN transfer matrix A is never built: W is stored as an N x M array, one row of
//! M scene cells per wall cell, and `y(u) = sum_x W(x, u) l(x, u)`.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::rig::occluder::{ShadowCaster, Shape};
use crate::rig::{Grid, Rig};

/// The transport weights of a rig: wall-major, `weights[n * M + m]` for wall cell n = j * Nu + i and
/// scene cell m = l * Mx + k. Units: 1 / (rig unit)^2 times the scene cell area (dimensionless).
/// Held in f32 (computed in f64): a relative rounding of 6e-8 against the 1e-3 to 1e-5 of the
/// observations' noise, at half the memory (1.9 GB instead of 3.9 at 4x the paper's grids).
#[derive(Debug, Clone)]
pub struct Transport {
    /// The wall grid (u, v).
    pub wall: Grid,
    /// The scene grid (x, y).
    pub scene: Grid,
    /// Distance D between the planes, rig units.
    pub distance: f64,
    /// W(x, u), wall-major.
    pub weights: Vec<f32>,
    /// False when the rig has no occluder (only the mean of the light field is recoverable).
    pub occluded: bool,
}

impl Transport {
    /// Number of wall cells N.
    pub fn n_wall(&self) -> usize {
        self.wall.len()
    }

    /// Number of scene cells M.
    pub fn n_scene(&self) -> usize {
        self.scene.len()
    }

    /// The weights seen by wall cell `n`: one value per scene cell.
    pub fn row(&self, n: usize) -> &[f32] {
        let m = self.n_scene();
        &self.weights[n * m..(n + 1) * m]
    }

    /// The transport with wall cell n's row scaled by `scale[n]` (a weighted least-squares fit
    /// through the same operator).
    pub fn scaled_rows(&self, scale: &[f64]) -> Transport {
        assert_eq!(scale.len(), self.n_wall(), "one scale per wall cell");
        let m = self.n_scene();
        let mut t = self.clone();
        t.weights.par_chunks_mut(m).zip(scale).for_each(|(row, &s)| row.iter_mut().for_each(|v| *v = (*v as f64 * s) as f32));
        t
    }

    /// Fraction of (scene cell, wall cell) pairs that are at least partly visible.
    pub fn visible_fraction(&self) -> f64 {
        self.weights.iter().filter(|&&w| w > 0.0).count() as f64 / self.weights.len() as f64
    }

    /// The forward model A: the wall image of one colour channel of a light field stored
    /// wall-major like the weights (`lf[n * M + m]` = radiance of the ray from scene cell m to wall cell n).
    pub fn apply(&self, lf: &[f64]) -> Vec<f64> {
        let m = self.n_scene();
        assert_eq!(lf.len(), self.weights.len(), "light field does not match the transport");
        lf.par_chunks(m).enumerate().map(|(n, l)| self.observe_cell(n, l)).collect()
    }

    /// y(u) = sum_x W(x, u) l(x, u) at wall cell n, for the view `l` from it (one value per scene cell).
    pub fn observe_cell(&self, n: usize, l: &[f64]) -> f64 {
        self.row(n).iter().zip(l).map(|(&a, b)| a as f64 * b).sum()
    }

    /// Builds the transport from a measured visibility (from calibration), `visibility[n * M + m]`
    /// in [0, 1], with the weights taken from geometry.
    pub fn from_visibility(rig: &Rig, visibility: &[f64]) -> Result<Transport> {
        let (wall, scene) = (rig.wall_grid(), rig.scene_grid());
        if visibility.len() != wall.len() * scene.len() {
            return Err(Error::Refused(format!(
                "visibility has {} entries, the rig needs {} (wall {} x {} by scene {} x {})",
                visibility.len(), wall.len() * scene.len(), wall.nx, wall.ny, scene.nx, scene.ny
            )));
        }
        if let Some(i) = visibility.iter().position(|v| !v.is_finite()) {
            return Err(Error::numerical("transport", format!("visibility holds a non-finite value at pair {i} (wall cell {}, scene cell {})", i / scene.len(), i % scene.len())));
        }
        let geometry = geometric_weights(rig, &wall, &scene);
        let weights = geometry.iter().zip(visibility).map(|(&g, v)| (g as f64 * v.clamp(0.0, 1.0)) as f32).collect();
        let occluded = visibility.iter().any(|&v| v < 1.0);
        let mut t = Transport { wall, scene, distance: rig.distance, weights, occluded };
        t.blur_by_camera(rig.camera_blur);
        Ok(t)
    }

    /// Every scene cell's wall image blurred by the camera's Gaussian of standard deviation
    /// `sigma` rig units (the rig's `camera_blur`; nothing for 0).
    pub fn blur_by_camera(&mut self, sigma: f64) {
        if sigma > 0.0 {
            let m = self.n_scene();
            blur_wall_major(&mut self.weights, &self.wall, m, [sigma / self.wall.dx, sigma / self.wall.dy]);
        }
    }
}

/// cos^2(theta)/r^2 * dA_x * cos^p(theta) for every pair, wall-major, ignoring occlusion.
fn geometric_weights(rig: &Rig, wall: &Grid, scene: &Grid) -> Vec<f32> {
    let m = scene.len();
    let mut out = vec![0.0f32; wall.len() * m];
    let geometry = Geometry::new(rig, scene);
    out.par_chunks_mut(m).enumerate().for_each(|(n, row)| geometry.row(wall.center(n % wall.nx, n / wall.nx), row));
    out
}

/// What the geometric weights of one wall cell need: the scene cell centres and the constants.
struct Geometry {
    xs: Vec<f64>,
    ys: Vec<f64>,
    d: f64,
    directivity: f64,
    area: f64,
    emitter: Option<crate::rig::emitter::EmitterProfile>,
}

impl Geometry {
    fn new(rig: &Rig, scene: &Grid) -> Geometry {
        Geometry::of_cells(rig, scene, 0..scene.len())
    }

    /// The geometry of the scene cells `cells` only.
    fn of_cells(rig: &Rig, scene: &Grid, cells: impl Iterator<Item = usize>) -> Geometry {
        let centres = cells.map(|k| scene.center(k % scene.nx, k / scene.nx));
        let (xs, ys) = centres.map(|c| (c[0], c[1])).unzip();
        let emitter = rig.emitter.clone().filter(|e| !e.is_uniform());
        Geometry { xs, ys, d: rig.distance, directivity: rig.emitter_directivity, area: scene.cell_area(), emitter }
    }

    /// The weights seen from wall point u, one per scene cell. cos(theta) = D / r, so a
    /// Lambertian emitter's cos^2 / r^2 is D^2 / r^4 (no square root: the loop vectorises).
    fn row(&self, u: [f64; 2], row: &mut [f32]) {
        let (d2, p) = (self.d * self.d, self.directivity);
        let r2 = |x: f64, y: f64| (x - u[0]) * (x - u[0]) + (y - u[1]) * (y - u[1]) + d2;
        if p == 0.0 {
            let c = d2 * self.area;
            for ((w, &x), &y) in row.iter_mut().zip(&self.xs).zip(&self.ys) {
                let r2 = r2(x, y);
                *w = (c / (r2 * r2)) as f32;
            }
        } else {
            for ((w, &x), &y) in row.iter_mut().zip(&self.xs).zip(&self.ys) {
                let r2 = r2(x, y);
                *w = (d2 / (r2 * r2) * self.area * (d2 / r2).powf(p / 2.0)) as f32;
            }
        }
        if let Some(e) = &self.emitter {
            for ((w, &x), &y) in row.iter_mut().zip(&self.xs).zip(&self.ys) {
                *w = (*w as f64 * e.factor(u[0] - x, u[1] - y, self.d)) as f32;
            }
        }
    }
}

/// One column of the weights before occlusion: cos^2(theta)/r^2 dA (times the rig's emitter
/// profile) from scene cell `cell` to every wall cell (wall-major), as [`compute`] forms them.
pub fn geometric_column(rig: &Rig, cell: usize) -> Vec<f64> {
    let (wall, scene) = (rig.wall_grid(), rig.scene_grid());
    let geometry = Geometry::of_cells(rig, &scene, std::iter::once(cell));
    let mut w = [0.0f32];
    (0..wall.len())
        .map(|n| {
            geometry.row(wall.center(n % wall.nx, n / wall.nx), &mut w);
            w[0] as f64
        })
        .collect()
}

/// The visible fraction of every wall cell's area (wall-major) from the area of scene cell
/// `cell`: `scene_samples`^2 points over the scene cell, each casting `shapes`' shadows on a
/// wall grid `wall_samples` times finer per axis than `wall`. This is what an impulse frame of
/// the cell shows once divided by its geometry, since a photo integrates over the wall cell as
/// the LCD cell's light integrates over its area; unlike [`compute`]'s cell-centre visibility
/// it moves smoothly with the occluder (to within 1 / (scene_samples wall_samples)^2).
pub fn area_visibility(shapes: &[Shape], distance: f64, wall: &Grid, scene: &Grid, cell: usize, scene_samples: usize, wall_samples: usize) -> Vec<f64> {
    let (s, w) = (scene_samples.max(1), wall_samples.max(1));
    let fine = Grid { nx: wall.nx * w, ny: wall.ny * w, dx: wall.dx / w as f64, dy: wall.dy / w as f64, x0: wall.x0 - 0.5 * wall.dx + 0.5 * wall.dx / w as f64, y0: wall.y0 - 0.5 * wall.dy + 0.5 * wall.dy / w as f64 };
    let c = scene.center(cell % scene.nx, cell / scene.nx);
    let mut seen = vec![0u32; wall.len()];
    let mut mask = vec![false; fine.len()];
    let casters: Vec<ShadowCaster> = shapes.iter().map(|sh| ShadowCaster::new(sh, distance)).collect();
    for a in 0..s {
        for b in 0..s {
            let x = scene.sub_sample(c, a, b, s);
            mask.fill(false);
            for sh in &casters {
                sh.cast_shadow(x, &fine, &mut mask);
            }
            for (j, fine_row) in mask.chunks_exact(fine.nx).enumerate() {
                let row = &mut seen[j / w * wall.nx..(j / w + 1) * wall.nx];
                for (v, block) in row.iter_mut().zip(fine_row.chunks_exact(w)) {
                    *v += block.iter().filter(|h| !**h).count() as u32;
                }
            }
        }
    }
    let share = 1.0 / (s * s * w * w) as f64;
    seen.iter().map(|&v| v as f64 * share).collect()
}

/// Computes visibility by casting every occluder's shadow from every scene cell (sub-sampled
/// `rig.visibility_supersample` times per axis for fractional penumbra visibility), then the weights.
pub fn compute(rig: &Rig) -> Result<Transport> {
    let shapes: Vec<Shape> = rig.occluder_shapes().map_err(|m| Error::invalid("<rig>", "occluders", m))?;
    compute_with_shapes(rig, &shapes)
}

/// [`compute`] with the rig's occluder primitives already formed (`Rig::occluder_shapes`), for
/// callers that hold them (a pose fit checks them before each transport).
pub fn compute_with_shapes(rig: &Rig, shapes: &[Shape]) -> Result<Transport> {
    let (wall, scene) = (rig.wall_grid(), rig.scene_grid());
    let (n, m) = (wall.len(), scene.len());
    let s = rig.visibility_supersample.max(1);
    // Scene-major counts of the sub-samples that see each wall cell (at most 16^2), one scene
    // cell per task: s^2 less the sub-samples whose shadows cover it. A shadow lies within the
    // shadow of the occluders' bounding box, so only those wall rows (`shadowed_rows`) are
    // counted and cleared per sub-sample, not the whole wall.
    let bounds = occluder_bounds(shapes);
    let full = (s * s) as u16;
    let casters: Vec<ShadowCaster> = shapes.iter().map(|sh| ShadowCaster::new(sh, rig.distance)).collect();
    let mut seen_scene_major = vec![0u16; m * n];
    seen_scene_major.par_chunks_mut(n).enumerate().for_each_init(
        || vec![false; n],
        |mask, (k, seen)| {
            let c = scene.center(k % scene.nx, k / scene.nx);
            // The first write fills the counts without reading them: a fresh zeroed page that
            // is read first is mapped to the zero page, and the write after that costs a
            // copy-on-write fault with a TLB shootdown across the threads.
            seen.fill(full);
            for a in 0..s {
                for b in 0..s {
                    let x = scene.sub_sample(c, a, b, s);
                    for sh in &casters {
                        sh.cast_shadow(x, &wall, mask);
                    }
                    let rows = shadowed_rows(bounds, x, rig.distance, &wall);
                    let cells = rows.start * wall.nx..rows.end * wall.nx;
                    seen[cells.clone()].iter_mut().zip(&mask[cells.clone()]).for_each(|(v, &hidden)| *v -= hidden as u16);
                    mask[cells].fill(false);
                }
            }
        },
    );
    // The weights a tile of wall cells at a time: the geometry row by row, then the
    // visibility transposed in (each scene cell's run of counts over the tile is contiguous).
    const TILE: usize = 64;
    const TRANSPOSE_CELLS: usize = 8;
    let share = 1.0 / (s * s) as f32;
    let geometry = Geometry::new(rig, &scene);
    let mut weights = vec![0.0f32; n * m];
    weights.par_chunks_mut(m * TILE).enumerate().for_each(|(tile, rows)| {
        let n0 = tile * TILE;
        for (r, row) in rows.chunks_exact_mut(m).enumerate() {
            geometry.row(wall.center((n0 + r) % wall.nx, (n0 + r) / wall.nx), row);
        }
        // A few scene cells at a time across the tile's rows: one cache line of each row per
        // pass. (Cell by cell, the writes strode a whole row apart, 4 KB on a 1024-cell scene:
        // every one in the same cache set, a quarter of the real case's transport.)
        for k0 in (0..m).step_by(TRANSPOSE_CELLS) {
            let k1 = (k0 + TRANSPOSE_CELLS).min(m);
            for (r, row) in rows.chunks_exact_mut(m).enumerate() {
                for (k, w) in (k0..k1).zip(&mut row[k0..k1]) {
                    *w *= (seen_scene_major[k * n + n0 + r] as f32 * share).min(1.0);
                }
            }
        }
    });
    if let Some(bad) = weights.iter().position(|w| !w.is_finite()) {
        return Err(Error::numerical("transport", format!("non-finite weight at pair {bad}")));
    }
    let occluded = !shapes.is_empty();
    let mut t = Transport { wall, scene, distance: rig.distance, weights, occluded };
    t.blur_by_camera(rig.camera_blur);
    Ok(t)
}

/// The box holding every occluder primitive, None where one is unbounded (or there are none).
fn occluder_bounds(shapes: &[Shape]) -> Option<([f64; 3], [f64; 3])> {
    let mut all = shapes.iter().map(Shape::bounds);
    let first = all.next()??;
    all.try_fold(first, |(lo, hi), b| b.map(|(l, h)| (std::array::from_fn(|k| lo[k].min(l[k])), std::array::from_fn(|k| hi[k].max(h[k])))))
}

/// The wall rows the occluders' shadows from scene point `x` can cover: those whose centres
/// lie within the shadow of their bounding box widened by a row each side (each primitive
/// bounds its own shadow by the same projection of its own box's corners, which the whole
/// box's contain up to rounding); every row where the box is unbounded or straddles the
/// scene plane's height.
fn shadowed_rows(bounds: Option<([f64; 3], [f64; 3])>, x: [f64; 2], d: f64, wall: &Grid) -> std::ops::Range<usize> {
    let Some((lo, hi)) = bounds.filter(|(lo, hi)| lo[2] > 0.0 && hi[2] < d && lo.iter().chain(hi).all(|v| v.is_finite())) else { return 0..wall.ny };
    let (mut v0, mut v1) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in crate::rig::box_corners(lo, hi) {
        let v = crate::rig::mesh::project_to_wall(x, d, p)[1];
        (v0, v1) = (v0.min(v), v1.max(v));
    }
    wall.rows_within(v0 - wall.dy, v1 + wall.dy)
}

/// Values a wall image may hold for `blur_wall_major` (the f32 weights, f64 observations).
pub trait WallValue: Copy + Send + Sync {
    /// As f64.
    fn get(self) -> f64;
    /// From f64.
    fn put(v: f64) -> Self;
}

impl WallValue for f32 {
    fn get(self) -> f64 {
        self as f64
    }
    fn put(v: f64) -> f32 {
        v as f32
    }
}

impl WallValue for f64 {
    fn get(self) -> f64 {
        self
    }
    fn put(v: f64) -> f64 {
        v
    }
}

/// A normalised Gaussian's taps for standard deviation `sigma` (in cells), truncated at 3 sigma.
fn gaussian_taps(sigma: f64) -> Vec<f64> {
    let half = (3.0 * sigma).ceil() as isize;
    (-half..=half).map(|d| (-(d as f64).powi(2) / (2.0 * sigma * sigma)).exp()).collect()
}

/// Blurs `m` interleaved wall images stored wall-major (`data[n * m + k]`, n = j * Nu + i) by a
/// separable Gaussian of `sigma_cells` [x, y] wall cells, renormalised where the kernel leaves
/// the wall (what the camera saw beyond the wall's edge is not known).
pub fn blur_wall_major<T: WallValue>(data: &mut [T], wall: &Grid, m: usize, sigma_cells: [f64; 2]) {
    let (nx, ny) = (wall.nx, wall.ny);
    assert_eq!(data.len(), nx * ny * m, "wall-major images of the wall");
    // One pass along x (stride m between neighbours) then one along y (stride nx m).
    for (axis, sigma) in sigma_cells.iter().enumerate() {
        if *sigma <= 0.0 {
            continue;
        }
        let taps = gaussian_taps(*sigma);
        let half = (taps.len() / 2) as isize;
        let (len, stride) = if axis == 0 { (nx, 1) } else { (ny, nx) };
        let src: Vec<T> = data.to_vec();
        data.par_chunks_mut(m).enumerate().for_each_init(|| vec![0.0; m], |acc, (n, out)| {
            let pos = if axis == 0 { n % nx } else { n / nx };
            acc.fill(0.0);
            let mut norm = 0.0;
            for (t, k) in taps.iter().enumerate() {
                let p = pos as isize + t as isize - half;
                if p < 0 || p as usize >= len {
                    continue;
                }
                let at = (n as isize + (p - pos as isize) * stride as isize) as usize * m;
                for (a, v) in acc.iter_mut().zip(&src[at..at + m]) {
                    *a += k * v.get();
                }
                norm += k;
            }
            for (o, a) in out.iter_mut().zip(acc.iter()) {
                *o = T::put(a / norm);
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::Rig;
    use std::path::Path;

    fn rig(occluders: &str) -> Rig {
        let text = format!(
            r#"{{"units":"inches","distance":10,"wall":{{"width":8,"height":6,"cells":[16,12]}},
            "scene":{{"width":4,"height":4,"cells":[4,4]}},"depth_range":[0,0.5],"visibility_supersample":1,"occluders":[{occluders}]}}"#
        );
        Rig::from_json(&text, Path::new("t.json")).unwrap()
    }

    /// Every cell a primitive shades from a scene point lies in the rows `shadowed_rows` counts
    /// (what lets the transport clear and count only those): the small rig's plant (240 convex
    /// facets of 1200 triangles), balls, discs, boxes and a bounded screen, from points across and beyond the
    /// scene; an unbounded screen counts every row.
    #[test]
    fn shadows_lie_within_the_rows_the_transport_counts() {
        let rig = Rig::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("calibration/small-rig.json")).unwrap();
        let wall = rig.wall_grid();
        let plant = rig.occluder_shapes().unwrap();
        let hole = crate::rig::occluder::Hole { center: [0.5, 0.0], radius: 1.0 };
        let others = vec![
            Shape::Ball([3.0, -2.0, 20.0], 2.5),
            Shape::Disc([-6.0, 4.0, 30.0], 3.0),
            Shape::Aabb([-1.0, -9.0, 5.0], [2.0, -7.5, 40.0]),
            Shape::Screen { z: 12.0, holes: vec![hole.clone()], extent: Some([-4.0, 4.0, 1.0, 2.5]) },
        ];
        let small = vec![Shape::Ball([1.0, 0.5, 22.5], 1.0)];
        for shapes in [plant, others, small] {
            let bounds = occluder_bounds(&shapes);
            assert!(bounds.is_some());
            let (mut counted, mut shaded) = (0, 0);
            for k in 0..25 {
                let x = [-14.0 + 7.0 * (k % 5) as f64, -14.0 + 7.0 * (k / 5) as f64];
                let mut mask = vec![false; wall.len()];
                shapes.iter().for_each(|sh| sh.cast_shadow(x, rig.distance, &wall, &mut mask));
                let rows = shadowed_rows(bounds, x, rig.distance, &wall);
                let outside = mask.iter().enumerate().filter(|&(n, &m)| m && !rows.contains(&(n / wall.nx))).count();
                let inside = mask.iter().filter(|&&m| m).count();
                assert_eq!(outside, 0, "from {x:?}: {outside} of {inside} shaded cells outside rows {rows:?}");
                (counted, shaded) = (counted + rows.len(), shaded + inside);
            }
            assert!(shaded > 0, "the shapes shade the wall");
            if shapes.len() == 1 {
                // The small ball's shadow spans a few of the 40 rows: most are left out.
                assert!(counted < 25 * wall.ny / 3, "{counted} rows counted over 25 points");
            }
        }
        let open = [Shape::Screen { z: 12.0, holes: vec![hole], extent: None }];
        assert_eq!(shadowed_rows(occluder_bounds(&open), [0.0, 0.0], rig.distance, &wall), 0..wall.ny);
    }

    #[test]
    fn open_rig_weights_are_cos2_over_r2() {
        let t = compute(&rig("")).unwrap();
        assert!(!t.occluded);
        // Wall cell (0,0) centre (-3.75, -2.75); scene cell (0,0) centre (-1.5, -1.5).
        let r2: f64 = 2.25f64.powi(2) + 1.25f64.powi(2) + 100.0;
        let expect = 100.0 / (r2 * r2) * 1.0;
        assert!((t.row(0)[0] as f64 - expect).abs() < 1e-7 * expect, "{} vs {expect}", t.row(0)[0]);
        assert_eq!(t.visible_fraction(), 1.0);
    }

    #[test]
    fn columns_match_the_transport() {
        let mut r = rig(r#"{"type":"sphere","center":[0.3,-0.2,5],"radius":1.2}"#);
        r.emitter = Some(crate::rig::emitter::EmitterProfile { exponent_x: 1.0, exponent_y: 6.0, table: None });
        r.visibility_supersample = 3;
        let t = compute(&r).unwrap();
        let shapes = r.occluder_shapes().unwrap();
        let (wall, scene) = (r.wall_grid(), r.scene_grid());
        for cell in [0, 5, 15] {
            let g = geometric_column(&r, cell);
            // One wall sample per cell: the transport's own visibility.
            let v = area_visibility(&shapes, r.distance, &wall, &scene, cell, 3, 1);
            for n in 0..wall.len() {
                let w = t.row(n)[cell] as f64;
                assert!((g[n] * v[n] - w).abs() <= 1e-6 * w.abs().max(1e-12), "cell {cell} wall {n}: {} vs {w}", g[n] * v[n]);
            }
            // Finer wall sampling: fractions in [0, 1], the same total shadow area to within the
            // sampling's resolution.
            let fine = area_visibility(&shapes, r.distance, &wall, &scene, cell, 3, 4);
            assert!(fine.iter().all(|f| (0.0..=1.0).contains(f)));
            let (a, b): (f64, f64) = (v.iter().map(|x| 1.0 - x).sum(), fine.iter().map(|x| 1.0 - x).sum());
            assert!(a > 1.0 && (a - b).abs() < 0.1 * a, "shadow area {a} vs {b} wall cells");
        }
    }

    #[test]
    fn area_visibility_moves_smoothly_with_the_occluder() {
        // A disc's shadow slid across the wall by a fifth of a wall cell at a time: the total
        // visible area changes by about the same amount at every step (no jumps).
        let mut totals = Vec::new();
        for k in 0..6 {
            let r = rig(&format!(r#"{{"type":"sphere","center":[{},0,5],"radius":1.0}}"#, 0.05 * k as f64));
            let shapes = r.occluder_shapes().unwrap();
            let v = area_visibility(&shapes, r.distance, &r.wall_grid(), &r.scene_grid(), 5, 4, 4);
            // The visible area left of x = 0, in wall cells.
            let wall = r.wall_grid();
            totals.push((0..wall.len()).filter(|n| wall.center(n % wall.nx, n / wall.nx)[0] < 0.0).map(|n| v[n]).sum::<f64>());
        }
        let steps: Vec<f64> = totals.windows(2).map(|p| p[1] - p[0]).collect();
        let mean = steps.iter().sum::<f64>() / steps.len() as f64;
        assert!(mean.abs() > 0.01, "{totals:?}");
        assert!(steps.iter().all(|s| (s - mean).abs() < 0.35 * mean.abs()), "steps {steps:?}");
    }

    #[test]
    fn emitter_profile_multiplies_the_weights() {
        let mut r = rig("");
        r.emitter = Some(crate::rig::emitter::EmitterProfile { exponent_x: 2.0, exponent_y: 18.0, table: None });
        let (plain, directed) = (compute(&rig("")).unwrap(), compute(&r).unwrap());
        // Wall cell (0,0) centre (-3.75, -2.75), scene cell (0,0) centre (-1.5, -1.5): offsets
        // (-2.25, -1.25) across D = 10.
        let expect = (100.0 / (100.0 + 2.25f64 * 2.25)) * (100.0 / (100.0f64 + 1.25 * 1.25)).powi(9);
        let ratio = directed.row(0)[0] as f64 / plain.row(0)[0] as f64;
        assert!((ratio / expect - 1.0).abs() < 1e-6, "{ratio} vs {expect}");
    }

    #[test]
    fn occluder_removes_pairs_and_supersampling_gives_penumbra() {
        let occ = r#"{"type":"sphere","center":[0,0,5],"radius":1}"#;
        let hard = compute(&rig(occ)).unwrap();
        let f = hard.visible_fraction();
        assert!(f > 0.5 && f < 0.99, "visible fraction {f}");
        let mut soft_rig = rig(occ);
        soft_rig.visibility_supersample = 4;
        let soft = compute(&soft_rig).unwrap();
        let open = compute(&rig("")).unwrap();
        let fractional = soft.weights.iter().zip(&open.weights).filter(|(s, o)| **s > 1e-3 * **o && **s < 0.999 * **o).count();
        assert!(fractional > 10, "{fractional} fractional pairs");
        // Mean visibility agrees between the hard and soft estimates to within a few percent.
        let mean = |t: &Transport| t.weights.iter().map(|&w| w as f64).sum::<f64>();
        assert!((mean(&soft) / mean(&hard) - 1.0).abs() < 0.05);
    }

    #[test]
    fn forward_model_sums_weighted_radiance() {
        let t = compute(&rig(r#"{"type":"pinspeck","center":[0,0,5],"radius":1}"#)).unwrap();
        let ones = vec![1.0; t.weights.len()];
        let y = t.apply(&ones);
        for (n, yn) in y.iter().enumerate() {
            assert!((yn - t.row(n).iter().map(|&w| w as f64).sum::<f64>()).abs() < 1e-15);
        }
        let vis: Vec<f64> = t.weights.iter().map(|&w| if w > 0.0 { 1.0 } else { 0.0 }).collect();
        let again = Transport::from_visibility(&rig(""), &vis).unwrap();
        let mut bad = vis.clone();
        bad[3] = f64::NAN;
        assert!(Transport::from_visibility(&rig(""), &bad).is_err());
        assert!(again.weights.iter().zip(&t.weights).all(|(a, b)| (a - b).abs() <= 1e-18));
    }

    #[test]
    fn blurring_the_transport_blurs_what_it_observes() {
        // G (A l) = (G A) l for a scene whose radiance does not change across the blur's width
        // (here: none of its rays' radiance depends on the wall cell): the camera's blur stated
        // in the rig is the blur of the photo.
        let r = rig(r#"{"type":"sphere","center":[0.3,-0.2,5],"radius":1.2}"#);
        let t = compute(&r).unwrap();
        let m = t.n_scene();
        let l: Vec<f64> = (0..t.weights.len()).map(|i| (((i % m) * 7919) % 101) as f64 / 100.0).collect();
        let sigma = 1.3 * t.wall.dx;
        let mut photo = t.apply(&l);
        blur_wall_major(&mut photo, &t.wall, 1, [sigma / t.wall.dx, sigma / t.wall.dy]);
        let blurred = compute(&Rig { camera_blur: sigma, ..r.clone() }).unwrap();
        let model = blurred.apply(&l);
        let peak = photo.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let worst = photo.iter().zip(&model).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-5 * peak, "worst {worst} of {peak}");
        // And it did blur: the sharp and blurred models differ.
        let sharp = t.apply(&l);
        assert!(sharp.iter().zip(&model).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max) > 1e-3 * peak);
    }
}

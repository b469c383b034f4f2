//! The rig: the wall (observation plane, z = 0) and the scene plane (z = D) as parallel sampled
//! rectangles, the depth range of the hidden scene and the occluders between them.
//!
//! Coordinates: lateral (x, y) shared by both planes, z the height above the wall, all in the
//! rig's `units` (inches or metres). The wall is sampled on Nu x Nv cell centres, the scene plane on
//! Mx x My; cell (i, j) of a grid has centre `origin + ((i + 0.5) dx, (j + 0.5) dy)`.

pub mod emitter;
pub mod facets;
pub mod occluder;
pub mod mesh;
pub mod plant;
pub mod pose;
pub mod raster;
pub mod vec3;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
pub use occluder::Occluder;

/// Length units of every number in a rig or scene file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Units {
    /// Inches (the paper's lab rig).
    Inches,
    /// Metres.
    Metres,
}

impl Units {
    /// The name as rig files spell it ("inches", "metres").
    pub fn name(self) -> &'static str {
        match self {
            Units::Inches => "inches",
            Units::Metres => "metres",
        }
    }
}

/// A sampled rectangle parallel to the wall: its size, lateral centre and number of cells.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlaneSpec {
    /// Extent along x (columns), in the rig's units.
    pub width: f64,
    /// Extent along y (rows), in the rig's units.
    pub height: f64,
    /// Lateral centre (x, y), in the rig's units.
    #[serde(default)]
    pub center: [f64; 2],
    /// Number of cells [columns, rows].
    pub cells: [usize; 2],
}

/// A regular grid of cell centres on a plane parallel to the wall.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// Cells along x (columns).
    pub nx: usize,
    /// Cells along y (rows).
    pub ny: usize,
    /// Cell pitch along x, rig units.
    pub dx: f64,
    /// Cell pitch along y, rig units.
    pub dy: f64,
    /// x of the centre of cell column 0, rig units.
    pub x0: f64,
    /// y of the centre of cell row 0, rig units.
    pub y0: f64,
}

impl Grid {
    /// The grid of a plane description.
    pub fn from_spec(spec: &PlaneSpec) -> Grid {
        let (nx, ny) = (spec.cells[0], spec.cells[1]);
        let dx = spec.width / nx as f64;
        let dy = spec.height / ny as f64;
        Grid {
            nx,
            ny,
            dx,
            dy,
            x0: spec.center[0] - spec.width / 2.0 + dx / 2.0,
            y0: spec.center[1] - spec.height / 2.0 + dy / 2.0,
        }
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.nx * self.ny
    }

    /// True for a grid of zero cells (refused by validation).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Centre of cell (column i, row j).
    pub fn center(&self, i: usize, j: usize) -> [f64; 2] {
        [self.x0 + i as f64 * self.dx, self.y0 + j as f64 * self.dy]
    }

    /// Sub-sample (a, b) of an s x s grid inside the cell centred at `c` (for supersampling).
    pub fn sub_sample(&self, c: [f64; 2], a: usize, b: usize, s: usize) -> [f64; 2] {
        let f = |k: usize| (k as f64 + 0.5) / s as f64 - 0.5;
        [c[0] + self.dx * f(a), c[1] + self.dy * f(b)]
    }

    /// Area of one cell, rig units squared.
    pub fn cell_area(&self) -> f64 {
        self.dx * self.dy
    }

    /// Index range of cell columns whose centres lie in [lo, hi] (empty when none).
    pub fn cols_within(&self, lo: f64, hi: f64) -> std::ops::Range<usize> {
        span(self.x0, self.dx, self.nx, lo, hi)
    }

    /// Index range of cell rows whose centres lie in [lo, hi] (empty when none).
    pub fn rows_within(&self, lo: f64, hi: f64) -> std::ops::Range<usize> {
        span(self.y0, self.dy, self.ny, lo, hi)
    }
}

fn span(origin: f64, pitch: f64, n: usize, lo: f64, hi: f64) -> std::ops::Range<usize> {
    if !(lo <= hi) {
        return 0..0;
    }
    // ceil(a) at least 0 and floor(b) + 1 at most n, by truncation of non-negative values (no
    // library call: this runs per primitive and scene point in the shadow casting).
    let (a, b) = ((lo - origin) / pitch, (hi - origin) / pitch);
    if !(b >= 0.0) || a >= n as f64 {
        return 0..0;
    }
    let start = if a > 0.0 { let t = a as usize; if (t as f64) < a { t + 1 } else { t } } else { 0 };
    let end = if b >= n as f64 { n } else { b as usize + 1 };
    if end <= start { 0..0 } else { start..end }
}

/// Runs `test` on the wall cells whose centres lie in `rect` = [xmin, xmax, ymin, ymax],
/// marking those for which it returns true (and skipping those already marked).
pub(crate) fn for_cells_in_rect(wall: &Grid, rect: [f64; 4], mask: &mut [bool], test: impl Fn([f64; 2]) -> bool) {
    let cols = wall.cols_within(rect[0], rect[1]);
    for j in wall.rows_within(rect[2], rect[3]) {
        let row = &mut mask[j * wall.nx..(j + 1) * wall.nx];
        for i in cols.clone() {
            if !row[i] && test(wall.center(i, j)) {
                row[i] = true;
            }
        }
    }
}

/// The axis-aligned box [min, max] holding `points` (an empty box, +inf to -inf, for none).
pub(crate) fn bounds_of(points: &[[f64; 3]]) -> ([f64; 3], [f64; 3]) {
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for p in points {
        for k in 0..3 {
            (lo[k], hi[k]) = (lo[k].min(p[k]), hi[k].max(p[k]));
        }
    }
    (lo, hi)
}

/// The eight corners of the axis-aligned box [lo, hi] (bit k of the index picks hi on axis k).
pub(crate) fn box_corners(lo: [f64; 3], hi: [f64; 3]) -> [[f64; 3]; 8] {
    std::array::from_fn(|k| [if k & 1 == 0 { lo[0] } else { hi[0] }, if k & 2 == 0 { lo[1] } else { hi[1] }, if k & 4 == 0 { lo[2] } else { hi[2] }])
}

/// Checks a depth range [a0, a1]: 0 <= a0 <= a1, finite. Returns what is wrong otherwise.
pub fn check_depth_range([a0, a1]: [f64; 2]) -> Result<(), String> {
    if a0.is_finite() && a1.is_finite() && a0 >= 0.0 && a1 >= a0 {
        Ok(())
    } else {
        Err(format!("need 0 <= a0 <= a1 (depth z = (1 + a) D), got [{a0}, {a1}]"))
    }
}

/// A complete rig description (the JSON files under `calibration/`).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rig {
    /// A short name for reports.
    #[serde(default)]
    pub name: String,
    /// Units of every length in this file.
    pub units: Units,
    /// Distance D from the wall (z = 0) to the scene plane, rig units.
    pub distance: f64,
    /// The wall: the observation plane, photographed by the camera.
    pub wall: PlaneSpec,
    /// The scene plane at z = D where the light field's spatial coordinate lives.
    pub scene: PlaneSpec,
    /// Depth range [a0, a1] of the hidden scene: textures at z = (1 + a) D.
    pub depth_range: [f64; 2],
    /// Occluders strictly between the planes (0 < z < D). Empty: an open rig.
    #[serde(default)]
    pub occluders: Vec<Occluder>,
    /// Emitter directivity exponent p: weights gain a factor cos^p(theta) (0 = Lambertian).
    #[serde(default)]
    pub emitter_directivity: f64,
    /// The scene plane's anisotropic emission profile (per-axis exponents, a tabulated
    /// profile); none: uniform. See `rig::emitter`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub emitter: Option<emitter::EmitterProfile>,
    /// A rigid motion of all occluders together, applied after each is placed (what
    /// `fit-occluder` writes); none: the occluders as given. See `rig::pose`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub occluder_pose: Option<pose::Pose>,
    /// Sub-samples per scene-cell axis for fractional (penumbra) visibility; 1 = cell centres.
    /// Omitted from a rig file (or 0): chosen from the geometry when the rig is loaded
    /// ([`Rig::resolved_supersample`]), so that an LCD cell's area is integrated over.
    #[serde(default)]
    pub visibility_supersample: usize,
    /// The camera's blur on the wall: a Gaussian's standard deviation, rig units (measured from
    /// a knife-edge or a thin line in a rectified photo; 0: a sharp camera). The transport
    /// blurs every scene cell's wall image by it.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub camera_blur: f64,
    /// Folder that relative paths inside the rig (mesh files) are resolved against; not serialised.
    #[serde(skip)]
    pub base_dir: PathBuf,
}

/// Most sub-samples per LCD-cell axis a rig may ask for (`visibility_supersample`): 256
/// shadows cast per scene cell.
pub const MAX_SUPERSAMPLE: usize = 16;

/// Largest sub-sampling chosen automatically (16 shadows cast per scene cell): the score of a
/// rendered session levels off there (small rig: 15.09, 19.50, 20.19, 20.37, 20.33 dB at 1, 2, 3,
/// 4, 6 sub-samples per axis).
pub const AUTO_SUPERSAMPLE_MAX: usize = 4;

/// Wall cells a shadow edge may move between neighbouring sub-samples of a scene cell when the
/// sub-sampling is chosen automatically.
const AUTO_SHADOW_STEP_CELLS: f64 = 0.5;

impl Rig {
    /// Reads and validates a rig file.
    pub fn load(path: &Path) -> Result<Rig> {
        let text = crate::input::read_to_string(path).map_err(|e| Error::io(path, "reading the rig", e))?;
        Rig::from_json(&text, path)
    }

    /// Parses and validates a rig from JSON text; `origin` names it in error messages and its
    /// folder resolves relative mesh paths.
    pub fn from_json(text: &str, origin: &Path) -> Result<Rig> {
        let mut rig: Rig = serde_json::from_str(text)
            .map_err(|e| Error::Json { path: origin.into(), what: "rig", message: e.to_string() })?;
        rig.base_dir = origin.parent().map(Path::to_path_buf).unwrap_or_default();
        rig.validate(origin)?;
        if rig.visibility_supersample == 0 {
            rig.visibility_supersample = rig.resolved_supersample().map_err(|m| Error::invalid(origin, "occluders", m))?;
        }
        Ok(rig)
    }

    /// Refuses rigs that cannot describe a real set-up: non-positive sizes, zero-cell grids,
    /// a bad depth range, occluders not strictly between the planes.
    pub fn validate(&self, path: &Path) -> Result<()> {
        let bad = |field: &str, msg: String| Err(Error::invalid(path, field, msg));
        if !(self.distance.is_finite() && self.distance > 0.0) {
            return bad("distance", format!("must be a positive length, got {}", self.distance));
        }
        for (name, p) in [("wall", &self.wall), ("scene", &self.scene)] {
            if !(p.width.is_finite() && p.width > 0.0 && p.height.is_finite() && p.height > 0.0) {
                return bad(&format!("{name}.width/height"), format!("sizes must be positive, got {} x {}", p.width, p.height));
            }
            if p.cells[0] == 0 || p.cells[1] == 0 {
                return bad(&format!("{name}.cells"), format!("grid of zero cells ({} x {}); give at least 1 x 1", p.cells[0], p.cells[1]));
            }
            if p.cells[0].saturating_mul(p.cells[1]) > 4_000_000 {
                return bad(&format!("{name}.cells"), format!("{} x {} cells is more than 4 million", p.cells[0], p.cells[1]));
            }
            if !(p.center[0].is_finite() && p.center[1].is_finite()) {
                return bad(&format!("{name}.center"), "must be finite".into());
            }
        }
        if let Err(msg) = check_depth_range(self.depth_range) {
            return bad("depth_range", msg);
        }
        if !(self.emitter_directivity.is_finite() && self.emitter_directivity >= 0.0) {
            return bad("emitter_directivity", "must be a finite exponent >= 0".into());
        }
        if let Some(e) = &self.emitter {
            e.check().map_err(|m| Error::invalid(path, "emitter", m))?;
        }
        if !(self.camera_blur.is_finite() && self.camera_blur >= 0.0) {
            return bad("camera_blur", "must be a finite standard deviation >= 0 (rig units)".into());
        }
        if self.visibility_supersample > MAX_SUPERSAMPLE {
            return bad("visibility_supersample", format!("must be between 1 and {MAX_SUPERSAMPLE} (or 0 / omitted: chosen from the geometry)"));
        }
        for (i, occ) in self.occluders.iter().enumerate() {
            occ.validate(self.distance, &self.base_dir)
                .map_err(|msg| Error::invalid(path, format!("occluders[{i}]"), msg))?;
        }
        if let Some(pose) = &self.occluder_pose {
            pose.check().map_err(|m| Error::invalid(path, "occluder_pose", m))?;
            let shapes = self.occluder_shapes().map_err(|m| Error::invalid(path, "occluder_pose", m))?;
            for s in &shapes {
                let (lo, hi) = s.z_span();
                if !(lo > 0.0 && hi < self.distance) {
                    return Err(Error::invalid(path, "occluder_pose", format!(
                        "the posed occluders span z in [{lo:.4}, {hi:.4}] but must lie strictly between the wall (z = 0) and the scene plane (z = {}); reduce the translation or rotation",
                        self.distance
                    )));
                }
            }
        }
        Ok(())
    }

    /// Every occluder's primitives, posed by `occluder_pose`: what casts the shadows. Errors say
    /// which occluder could not be built.
    pub fn occluder_shapes(&self) -> Result<Vec<occluder::Shape>, String> {
        let mut shapes = Vec::new();
        for (i, occ) in self.occluders.iter().enumerate() {
            shapes.extend(occ.shapes(&self.base_dir).map_err(|m| format!("occluders[{i}]: {m}"))?);
        }
        let posed = match &self.occluder_pose {
            Some(p) => p.apply(shapes)?,
            None => shapes,
        };
        // Merged after the pose (whose centroid counts the triangles' vertices).
        Ok(occluder::merged(posed))
    }

    /// This rig with `extra` applied after its own occluder pose (`Pose::after`).
    pub fn with_extra_pose(&self, extra: &pose::Pose) -> Rig {
        let pose = extra.after(&self.occluder_pose.unwrap_or_default());
        Rig { occluder_pose: (!pose.is_identity()).then_some(pose), ..self.clone() }
    }

    /// The sub-sampling a rig without `visibility_supersample` gets: a real LCD cell lights
    /// its whole area, and across one scene cell an occluder's shadow edge at height h moves
    /// cell x h / (D - h) on the wall; sub-samples are added until the edge moves at most
    /// `AUTO_SHADOW_STEP_CELLS` wall cells between neighbours (the highest occluder point, the
    /// larger ratio of the two axes), at most `AUTO_SUPERSAMPLE_MAX`. An open rig takes 1.
    pub fn resolved_supersample(&self) -> Result<usize, String> {
        let top = self.occluder_shapes()?.iter().map(|s| s.z_span().1).fold(f64::NEG_INFINITY, f64::max);
        if !(top.is_finite() && top > 0.0 && top < self.distance) {
            return Ok(1);
        }
        let (wall, scene) = (self.wall_grid(), self.scene_grid());
        let reach = top / (self.distance - top);
        let moved = (scene.dx * reach / wall.dx).max(scene.dy * reach / wall.dy);
        Ok(((moved / AUTO_SHADOW_STEP_CELLS).ceil() as usize).clamp(1, AUTO_SUPERSAMPLE_MAX))
    }

    /// The wall's sampling grid (u, v).
    pub fn wall_grid(&self) -> Grid {
        Grid::from_spec(&self.wall)
    }

    /// The scene plane's sampling grid (x, y).
    pub fn scene_grid(&self) -> Grid {
        Grid::from_spec(&self.scene)
    }

    /// True when the scene lies at one known depth (a0 = a1): a 2-D reconstruction.
    pub fn single_depth(&self) -> bool {
        self.depth_range[0] == self.depth_range[1]
    }
}

/// True when a prior's depth range is the scene plane itself (a0 = a1 = 0): every view of the
/// light field is then one picture (at another single depth the views are shifted copies).
pub fn is_scene_plane(depth_range: [f64; 2]) -> bool {
    depth_range == [0.0, 0.0]
}

/// Whether a value is zero (fields left out of a written rig when they are).
fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The spans by truncation are the ceiling and floor formulas they replaced, at cell
    /// centres, between them, off both ends and at infinities.
    #[test]
    fn spans_by_truncation_are_the_ceiling_and_floor_ones() {
        let reference = |origin: f64, pitch: f64, n: usize, lo: f64, hi: f64| -> std::ops::Range<usize> {
            if !(lo <= hi) {
                return 0..0;
            }
            let a = ((lo - origin) / pitch).ceil().max(0.0);
            let b = (((hi - origin) / pitch).floor() + 1.0).min(n as f64);
            if b <= a { 0..0 } else { a as usize..b as usize }
        };
        let (origin, pitch, n) = (-1.25, 0.5, 7);
        let mut values: Vec<f64> = (-12..=12).map(|k| origin + 0.25 * k as f64).collect();
        values.extend([f64::NEG_INFINITY, f64::INFINITY, -1e300, 1e300, origin + 1e-17, origin - 1e-17, 0.0]);
        for &lo in &values {
            for &hi in &values {
                assert_eq!(span(origin, pitch, n, lo, hi), reference(origin, pitch, n, lo, hi), "[{lo}, {hi}]");
            }
        }
    }

    #[test]
    fn grid_centres_and_spans() {
        let g = Grid::from_spec(&PlaneSpec { width: 4.0, height: 2.0, center: [1.0, 0.0], cells: [4, 2] });
        assert_eq!(g.center(0, 0), [-0.5, -0.5]);
        assert_eq!(g.center(3, 1), [2.5, 0.5]);
        assert_eq!(g.cols_within(0.0, 1.6), 1..3);
        assert_eq!(g.cols_within(-10.0, 10.0), 0..4);
        assert_eq!(g.cols_within(3.0, 4.0), 0..0);
        assert_eq!(g.rows_within(0.0, 0.0), 0..0);
        assert_eq!(g.rows_within(f64::NAN, 1.0), 0..0);
    }

    #[test]
    fn refuses_bad_rigs() {
        let good = r#"{"units":"inches","distance":10,"wall":{"width":4,"height":4,"cells":[4,4]},
            "scene":{"width":2,"height":2,"cells":[2,2]},"depth_range":[0,0.5],
            "occluders":[{"type":"sphere","center":[0,0,5],"radius":1}]}"#;
        assert!(Rig::from_json(good, Path::new("r.json")).is_ok());
        for (from, to, field) in [
            ("\"distance\":10", "\"distance\":-1", "distance"),
            ("\"cells\":[4,4]", "\"cells\":[0,4]", "wall.cells"),
            ("\"width\":2", "\"width\":0", "scene.width"),
            ("[0,0,5]", "[0,0,12]", "occluders[0]"),
            ("[0,0.5]", "[0.5,0.1]", "depth_range"),
        ] {
            let err = Rig::from_json(&good.replace(from, to), Path::new("r.json")).unwrap_err().to_string();
            assert!(err.contains(field) && err.starts_with("r.json"), "{err}");
        }
        let err = Rig::from_json(&good.replace("inches", "furlongs"), Path::new("r.json")).unwrap_err().to_string();
        assert!(err.contains("unknown variant"), "{err}");
    }

    /// A rig without `visibility_supersample` gets enough sub-samples for a shadow edge to move
    /// at most half a wall cell between them; a stated value is kept; an open rig takes 1.
    #[test]
    fn visibility_supersample_is_chosen_from_the_geometry_when_omitted() {
        // Sphere top at z = 6 of D = 10: reach 6 / 4 = 1.5; scene cells 1 wide, wall cells 1:
        // the edge moves 1.5 wall cells across a scene cell, 3 sub-samples of 0.5.
        let rig = |extra: &str, occluders: &str| {
            let text = format!(
                r#"{{"units":"inches","distance":10,"wall":{{"width":4,"height":4,"cells":[4,4]}},
                "scene":{{"width":2,"height":2,"cells":[2,2]}},"depth_range":[0,0.5]{extra},"occluders":[{occluders}]}}"#
            );
            Rig::from_json(&text, Path::new("r.json")).unwrap().visibility_supersample
        };
        let sphere = r#"{"type":"sphere","center":[0,0,5],"radius":1}"#;
        assert_eq!(rig("", sphere), 3);
        assert_eq!(rig(r#","visibility_supersample":0"#, sphere), 3);
        assert_eq!(rig(r#","visibility_supersample":2"#, sphere), 2);
        // Near the scene plane the edge sweeps the wall: capped.
        assert_eq!(rig("", r#"{"type":"sphere","center":[0,0,8.5],"radius":1}"#), AUTO_SUPERSAMPLE_MAX);
        // Near the wall it hardly moves: cell centres do.
        assert_eq!(rig("", r#"{"type":"sphere","center":[0,0,1.05],"radius":1}"#), 1);
        assert_eq!(rig("", ""), 1);
        let shipped = Rig::load(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/calibration/small-rig.json"))).unwrap();
        assert_eq!(shipped.visibility_supersample, 1, "the simulation rigs state the paper's cell-centre model");
    }
}

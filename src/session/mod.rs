//! Recorded lab sessions (docs/dataset.md): the `session.json` manifest that names the rig, the
//! camera, the wall's four corners in camera pixels, the LCD impulse grid, an ignore region and
//! every frame with its role; and the machinery that captures (or replays) and processes them.

pub mod corner_fit;
pub mod devices;
pub mod frames;
pub mod homography;
pub mod journal;
pub mod robust;
pub mod runner;
pub mod emitter_fit;
pub mod threshold;
#[cfg(feature = "window")]
pub mod window;
#[cfg(feature = "camera")]
pub mod webcam;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::rig::Rig;

/// The manifest's format tag.
pub const FORMAT: &str = "penumbra-session/1";

/// Either a path to a rig file (relative to the manifest) or the rig itself.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(untagged)]
pub enum RigRef {
    /// A rig file, relative to the manifest's folder.
    Path(PathBuf),
    /// The rig written inline.
    Inline(Box<serde_json::Value>),
}

/// How the frames were (or are to be) taken.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// "command" (live: run `command`), "nokhwa" (live: a V4L2 camera, cargo feature `camera`),
    /// or a descriptive name for recorded data ("simulator", "gphoto2", ...), which can only be
    /// replayed.
    pub backend: String,
    /// Command template for live capture, `{path}` replaced by the file to write.
    #[serde(default)]
    pub command: Option<String>,
    /// For "nokhwa": the camera, an index ("0") or a V4L2 device path ("/dev/video0"); default 0.
    #[serde(default)]
    pub device: Option<String>,
    /// For "nokhwa": the requested frame size [width, height] (default: the camera's largest).
    #[serde(default)]
    pub resolution: Option<[u32; 2]>,
    /// For "nokhwa": frames dropped before each kept one (queued before the display changed).
    #[serde(default = "two")]
    pub discard_frames: usize,
    /// Exposure time of the captures, seconds (informational; frames carry their own).
    #[serde(default)]
    pub exposure_s: Option<f64>,
    /// Frames taken per position (captures and backgrounds averaged).
    #[serde(default = "one")]
    pub frames_per_position: usize,
}

fn one() -> usize {
    1
}

fn two() -> usize {
    2
}

/// The LCD display that lights one scene cell at a time.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DisplaySpec {
    /// "command" (live: run `command`), "window" (live: a borderless window on an X11 monitor,
    /// cargo feature `window`), or a descriptive name for recorded data.
    pub backend: String,
    /// Template run to light a cell: `{row} {col} {x} {y} {w} {h}` replaced.
    #[serde(default)]
    pub command: Option<String>,
    /// Template run to blank the display (dark frames).
    #[serde(default)]
    pub blank_command: Option<String>,
    /// For "window": index of the monitor the LCD is (RandR order, default 0).
    #[serde(default)]
    pub monitor: usize,
    /// For "window": cover the whole monitor (default true); false, or a server that cannot list
    /// monitors, opens a window of `window_size` at the screen's origin.
    #[serde(default = "yes")]
    pub fullscreen: bool,
    /// For "window": the window size [width, height] when not fullscreen (default: the LCD size).
    #[serde(default)]
    pub window_size: Option<[usize; 2]>,
    /// For "window": wait after each change for the panel to settle, milliseconds (default 100).
    #[serde(default = "settle_default")]
    pub settle_ms: u64,
}

fn settle_default() -> u64 {
    100
}

/// Which LCD pixels form each scene cell: cell (row, col) lights the rectangle of `cell` pixels
/// whose top-left pixel is `origin + (col, row) * pitch`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImpulseGrid {
    /// LCD size in pixels [width, height].
    pub lcd: [usize; 2],
    /// LCD pixel [x, y] of the top-left corner of cell (0, 0).
    pub origin: [usize; 2],
    /// Offset [x, y] between neighbouring cells, LCD pixels.
    pub pitch: [usize; 2],
    /// Size [width, height] of each lit rectangle, LCD pixels.
    pub cell: [usize; 2],
}

impl ImpulseGrid {
    /// The lit LCD rectangle [x, y, w, h] of cell (row, col).
    pub fn rect(&self, row: usize, col: usize) -> [usize; 4] {
        [self.origin[0] + col * self.pitch[0], self.origin[1] + row * self.pitch[1], self.cell[0], self.cell[1]]
    }

    /// The LCD rectangle [x, y, w, h] that covers every cell of a `rows` x `cols` scene grid
    /// (what a flat-field frame lights).
    pub fn rect_all(&self, rows: usize, cols: usize) -> [usize; 4] {
        let last = self.rect(rows.saturating_sub(1), cols.saturating_sub(1));
        [self.origin[0], self.origin[1], last[0] + last[2] - self.origin[0], last[1] + last[3] - self.origin[1]]
    }
}

/// How impulse frames become visibility (docs/dataset.md, "Thresholding"): by default the
/// visible fraction of each wall cell (a shadow's penumbra kept), or a binary mask.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThresholdSpec {
    /// "fraction" (the default: no threshold), "relative" (a fraction of the cell's unoccluded
    /// level; the paper's binary mask), or "otsu".
    #[serde(default = "fraction")]
    pub method: ThresholdMethod,
    /// For "relative": visible when the geometry-normalised response exceeds this fraction of the
    /// unoccluded level.
    #[serde(default = "half")]
    pub level: f64,
    /// Remove isolated wall cells that disagree with all 8 neighbours.
    #[serde(default = "yes")]
    pub despeckle: bool,
}

impl Default for ThresholdSpec {
    fn default() -> Self {
        ThresholdSpec { method: ThresholdMethod::Fraction, level: 0.5, despeckle: true }
    }
}

/// Thresholding methods.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ThresholdMethod {
    /// A fraction of the unoccluded level.
    Relative,
    /// Otsu's threshold on the geometry-normalised response.
    Otsu,
    /// No threshold: the geometry-normalised response as a fraction of the unoccluded level,
    /// clamped to [0, 1] (fractional visibility of each wall cell's area).
    Fraction,
}

/// Measured on simulated per-cell sessions (small rig, seeds 2-4, PNG and DNG frames): 19.8-19.9 dB
/// against 16.3-16.8 dB for the binary "relative" mask, whose fully visible penumbra cells
/// over-state the light the wall gets.
fn fraction() -> ThresholdMethod {
    ThresholdMethod::Fraction
}
fn half() -> f64 {
    0.5
}
fn yes() -> bool {
    true
}

/// What a frame shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(tag = "role", rename_all = "lowercase")]
pub enum Role {
    /// Display blank, hidden scene absent: the sensor's offset and the room's light.
    Dark,
    /// One LCD scene cell lit.
    Impulse {
        /// Scene cell row (y index, 0 at the smallest y).
        row: usize,
        /// Scene cell column (x index, 0 at the smallest x).
        col: usize,
    },
    /// The wall with the hidden scene removed.
    Background,
    /// The wall with the hidden scene present.
    Capture,
    /// Every LCD scene cell lit at once, hidden scene absent: the wall's gain per cell (albedo,
    /// vignetting) against the model's prediction (`"role": "flat-field"`).
    #[serde(rename = "flat-field")]
    FlatField,
}

/// One frame of the session (unknown keys are ignored here: serde cannot deny them next to a
/// flattened role).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameEntry {
    /// The frame's role (flattened: `"role": "impulse", "row": 3, "col": 4`).
    #[serde(flatten)]
    pub role: Role,
    /// File name, relative to the session folder (or the replay folder).
    pub file: PathBuf,
    /// Exposure, seconds: captures and backgrounds are divided by it (default 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub exposure_s: Option<f64>,
    /// The variable to read from a MATLAB .mat frame file (default: its only numeric one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub variable: Option<String>,
}

/// What `calibrate` does with a session's impulse frames (docs/dataset.md, "Calibration modes").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CalibrationMode {
    /// One impulse frame per scene cell, each thresholded into that cell's visibility: works for
    /// any occluder, modelled or not.
    #[default]
    PerCell,
    /// A few impulse frames (the scene's corners and centre, say): the occluders' pose and the
    /// emitter profile are fitted to them and the visibility is cast from the rig's occluder
    /// model (`fit::impulses`). Needs an occluder in the rig.
    Fit,
}

impl CalibrationMode {
    /// True for the default, per-cell calibration.
    pub fn is_per_cell(&self) -> bool {
        *self == CalibrationMode::PerCell
    }
}

/// The `session.json` manifest.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Always [`FORMAT`].
    pub format: String,
    /// The rig (file or inline).
    pub rig: RigRef,
    /// The camera.
    pub camera: CameraSpec,
    /// The LCD display (optional for replay).
    #[serde(default)]
    pub display: Option<DisplaySpec>,
    /// Camera pixel [x, y] of the wall's corners, in the order (u_min, v_min), (u_max, v_min),
    /// (u_max, v_max), (u_min, v_max). Pixel (i, j) covers [i, i+1) x [j, j+1), y down.
    pub wall_corners: [[f64; 2]; 4],
    /// The LCD impulse grid.
    pub impulse_grid: ImpulseGrid,
    /// Camera-pixel rectangles [x0, y0, x1, y1] to ignore (glare, fixtures).
    #[serde(default)]
    pub ignore: Vec<[f64; 4]>,
    /// Thresholding of impulse frames.
    #[serde(default)]
    pub threshold: ThresholdSpec,
    /// What `calibrate` does with the impulse frames (default: one per scene cell, thresholded).
    #[serde(default, skip_serializing_if = "CalibrationMode::is_per_cell")]
    pub calibration: CalibrationMode,
    /// With `"calibration": "fit"`: fit a rotation of the occluders about each axis as well as
    /// their translation.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub fit_rotation: bool,
    /// With `"calibration": "fit"`: correct the wall's corners in the camera frame against the
    /// impulse frames too (`session::corner_fit`; off by default: a corner error that moves the
    /// whole wall is the same, in the shadows, as moving the occluder, which the pose fit takes).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub fit_corners: bool,
    /// Divide the impulse frames by the wall's gain the flat-field frames show and put it into
    /// the model for the captures (default true; false: the gain is measured and written, not
    /// applied). Simulated per-cell sessions (10 % albedo, 30 % vignetting): 19.20-19.24 dB
    /// applied against 18.30-18.40 left out, an ideal wall 19.91 (docs/dataset.md).
    #[serde(default = "yes")]
    pub apply_flat_field: bool,
    /// Every frame.
    pub frames: Vec<FrameEntry>,
}

/// A loaded, validated session: the manifest, its folder and the rig.
#[derive(Debug, Clone)]
pub struct Session {
    /// The manifest file.
    pub path: PathBuf,
    /// Folder that frame names are relative to.
    pub dir: PathBuf,
    /// The manifest.
    pub manifest: Manifest,
    /// The rig it names.
    pub rig: Rig,
    /// A fingerprint of the manifest's bytes (journals refuse another session's frames).
    pub fingerprint: String,
}

/// FNV-1a 64-bit hash, as 16 hex digits (fingerprints of manifests and frames).
pub fn fnv64(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf29ce484222325;
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    format!("{h:016x}")
}

impl Session {
    /// Loads `path` (a session.json, or a folder holding one) and validates it.
    pub fn load(path: &Path) -> Result<Session> {
        let path = if path.is_dir() { path.join("session.json") } else { path.to_path_buf() };
        let bytes = crate::input::read(&path).map_err(|e| Error::io(&path, "reading the session manifest", e))?;
        Session::from_bytes(bytes, &path)
    }

    /// [`Session::load`] on the bytes of a manifest already in memory; `path` names it in error
    /// messages and its folder is the session folder (where a rig path and the frames are found).
    pub fn from_bytes(bytes: Vec<u8>, path: &Path) -> Result<Session> {
        let path = path.to_path_buf();
        let text = String::from_utf8(bytes.clone()).map_err(|_| Error::invalid(&path, "<file>", "not UTF-8 text"))?;
        let manifest: Manifest = serde_json::from_str(&text).map_err(|e| Error::Json { path: path.clone(), what: "session", message: e.to_string() })?;
        let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new(".")).to_path_buf();
        let rig = match &manifest.rig {
            RigRef::Path(p) => Rig::load(&dir.join(p))?,
            RigRef::Inline(v) => Rig::from_json(&v.to_string(), &path)?,
        };
        let s = Session { fingerprint: fnv64(&bytes), path, dir, manifest, rig };
        s.validate()?;
        Ok(s)
    }

    fn bad(&self, field: impl Into<String>, msg: impl Into<String>) -> Error {
        Error::invalid(&self.path, field, msg)
    }

    /// Checks the manifest against itself and the rig.
    fn validate(&self) -> Result<()> {
        let m = &self.manifest;
        if m.format != FORMAT {
            return Err(self.bad("format", format!("expected \"{FORMAT}\", got {:?}", m.format)));
        }
        if m.camera.frames_per_position == 0 {
            return Err(self.bad("camera.frames_per_position", "must be at least 1"));
        }
        if m.wall_corners.iter().flatten().any(|v| !v.is_finite()) {
            return Err(self.bad("wall_corners", "corners must be finite numbers"));
        }
        homography::Homography::from_wall_corners(&self.rig.wall_grid(), &m.wall_corners).map_err(|msg| self.bad("wall_corners", msg))?;
        let g = &m.impulse_grid;
        let scene = self.rig.scene_grid();
        // The far edge of the last cell on axis k; None when it does not fit in usize (fuzzing
        // found the unchecked sum overflowing on huge origins, pitches or cell sizes).
        let far = |k: usize, n: usize| (n - 1).checked_mul(g.pitch[k]).and_then(|v| v.checked_add(g.origin[k])).and_then(|v| v.checked_add(g.cell[k]));
        let (far_x, far_y) = (far(0, scene.nx), far(1, scene.ny));
        let fits = |far: Option<usize>, lcd: usize| far.is_some_and(|f| f <= lcd);
        if g.cell[0] == 0 || g.cell[1] == 0 || !fits(far_x, g.lcd[0]) || !fits(far_y, g.lcd[1]) {
            let show = |f: Option<usize>| f.map_or_else(|| "beyond 2^64".to_string(), |f| f.to_string());
            return Err(self.bad("impulse_grid", format!(
                "the {} x {} scene cells need LCD pixels up to ({}, {}) but the LCD is {} x {} (and cells must be non-empty)",
                scene.nx, scene.ny, show(far_x), show(far_y), g.lcd[0], g.lcd[1]
            )));
        }
        for (i, r) in m.ignore.iter().enumerate() {
            if r.iter().any(|v| !v.is_finite()) || r[2] < r[0] || r[3] < r[1] {
                return Err(self.bad(format!("ignore[{i}]"), "expected [x0, y0, x1, y1] with x0 <= x1, y0 <= y1"));
            }
        }
        if m.calibration == CalibrationMode::Fit && self.rig.occluders.is_empty() {
            return Err(self.bad("calibration", "\"fit\" fits the pose of the rig's occluder model, and this rig has no occluder; use \"per-cell\" (one impulse frame per scene cell)"));
        }
        if m.fit_rotation && m.calibration != CalibrationMode::Fit {
            return Err(self.bad("fit_rotation", "only applies with \"calibration\": \"fit\""));
        }
        if m.fit_corners && m.calibration != CalibrationMode::Fit {
            return Err(self.bad("fit_corners", "only applies with \"calibration\": \"fit\""));
        }
        let t = &m.threshold;
        if !(t.level > 0.0 && t.level < 1.0) {
            return Err(self.bad("threshold.level", "must lie strictly between 0 and 1"));
        }
        let mut seen = std::collections::HashSet::new();
        for (i, f) in m.frames.iter().enumerate() {
            let field = format!("frames[{i}]");
            if f.file.as_os_str().is_empty() || f.file.is_absolute() || f.file.components().any(|c| !matches!(c, std::path::Component::Normal(_))) {
                return Err(self.bad(format!("{field}.file"), "must be a relative path inside the session folder (no .., no leading /)"));
            }
            if !seen.insert(f.file.clone()) {
                return Err(self.bad(format!("{field}.file"), format!("{} is listed twice", f.file.display())));
            }
            if let Some(e) = f.exposure_s.filter(|e| !(e.is_finite() && *e > 0.0)) {
                return Err(self.bad(format!("{field}.exposure_s"), format!("must be a positive number of seconds, got {e}")));
            }
            match f.role {
                Role::Impulse { row, col } if row >= scene.ny || col >= scene.nx => {
                    return Err(self.bad(format!("{field}.row"), format!("cell ({row}, {col}) is outside the rig's {} x {} scene grid", scene.ny, scene.nx)));
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// Indices of the frames with a role accepted by `keep`, in manifest order.
    pub fn frames_where(&self, keep: impl Fn(&Role) -> bool) -> Vec<usize> {
        self.manifest.frames.iter().enumerate().filter(|(_, f)| keep(&f.role)).map(|(i, _)| i).collect()
    }

    /// The impulse frames the session holds, as (scene cell m = row * Mx + col, frame index) in
    /// manifest order, or an error naming a cell with two.
    pub fn impulse_cells(&self) -> Result<Vec<(usize, usize)>> {
        let scene = self.rig.scene_grid();
        let mut by_cell = vec![None; scene.len()];
        let mut cells = Vec::new();
        for (i, f) in self.manifest.frames.iter().enumerate() {
            if let Role::Impulse { row, col } = f.role {
                let m = row * scene.nx + col;
                if by_cell[m].is_some() {
                    return Err(self.bad(format!("frames[{i}]"), format!("scene cell ({row}, {col}) has two impulse frames")));
                }
                by_cell[m] = Some(i);
                cells.push((m, i));
            }
        }
        Ok(cells)
    }

    /// The impulse frame of every scene cell (m = row * Mx + col), or an error naming a missing one.
    pub fn impulse_frames(&self) -> Result<Vec<usize>> {
        let scene = self.rig.scene_grid();
        let mut by_cell = vec![None; scene.len()];
        for (m, i) in self.impulse_cells()? {
            by_cell[m] = Some(i);
        }
        by_cell.iter().enumerate().map(|(m, f)| f.ok_or_else(|| self.bad("frames", format!("no impulse frame for scene cell (row {}, col {}); a session with only a few impulse frames needs \"calibration\": \"fit\"", m / scene.nx, m % scene.nx)))).collect()
    }

    /// The homography from wall coordinates to camera pixels.
    pub fn homography(&self) -> homography::Homography {
        homography::Homography::from_wall_corners(&self.rig.wall_grid(), &self.manifest.wall_corners).expect("validated on load")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const RIG: &str = r#"{"units":"inches","distance":45,"wall":{"width":36,"height":24,"cells":[6,4]},
      "scene":{"width":14,"height":14,"cells":[2,2]},"depth_range":[0,0.5],"visibility_supersample":1,
      "occluders":[{"type":"sphere","center":[0,0,20],"radius":3}]}"#;

    fn manifest(impulse_grid: &str) -> Vec<u8> {
        format!(
            r#"{{"format":"penumbra-session/1","rig":{RIG},"camera":{{"backend":"recorded"}},
              "wall_corners":[[4,27],[36,28],[37,2],[3,3]],"impulse_grid":{impulse_grid},
              "frames":[{{"role":"impulse","row":1,"col":1,"file":"a.npy"}}]}}"#
        )
        .into_bytes()
    }

    /// A frame entry may name the variable of its .mat file; others leave it out.
    #[test]
    fn a_frame_entry_names_its_mat_variable() {
        let text = String::from_utf8(manifest(r#"{"lcd":[20,20],"origin":[0,0],"pitch":[10,10],"cell":[10,10]}"#)).unwrap().replace(r#""file":"a.npy""#, r#""file":"a.mat","variable":"img""#);
        let s = Session::from_bytes(text.into_bytes(), Path::new("s.json")).unwrap();
        assert_eq!(s.manifest.frames[0].variable.as_deref(), Some("img"));
        let plain = Session::from_bytes(manifest(r#"{"lcd":[20,20],"origin":[0,0],"pitch":[10,10],"cell":[10,10]}"#), Path::new("s.json")).unwrap();
        assert_eq!(plain.manifest.frames[0].variable, None);
    }

    /// Regression (the session fuzz target): an impulse grid whose far edge overflows usize
    /// panicked ("attempt to multiply with overflow"); it is an error naming the field.
    #[test]
    fn impulse_grid_overflow_is_an_error() {
        let p = Path::new("s.json");
        assert!(Session::from_bytes(manifest(r#"{"lcd":[20,20],"origin":[0,0],"pitch":[10,10],"cell":[10,10]}"#), p).is_ok());
        for grid in [
            r#"{"lcd":[20,20],"origin":[0,0],"pitch":[18446744073709551615,10],"cell":[10,10]}"#,
            r#"{"lcd":[20,20],"origin":[18446744073709551615,0],"pitch":[10,10],"cell":[10,10]}"#,
            r#"{"lcd":[20,20],"origin":[0,0],"pitch":[10,10],"cell":[10,18446744073709551615]}"#,
        ] {
            let e = Session::from_bytes(manifest(grid), p).unwrap_err().to_string();
            assert!(e.starts_with("s.json: field `impulse_grid`") && e.contains("beyond 2^64"), "{e}");
        }
    }
}

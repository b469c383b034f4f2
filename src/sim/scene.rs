//! Scene files: textured planar rectangles parallel to the planes at depths a, each with a uniform
//! colour or an image texture (values taken as linear radiance in [0, 1] per channel).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// One textured rectangle of the hidden scene. Lengths in the rig's units, lateral positions
/// measured on the rectangle's own plane at z = (1 + depth) D.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TexturedPlane {
    /// Depth parameter a: the plane lies at z = (1 + a) D.
    pub depth: f64,
    /// Lateral centre (x, y) of the rectangle.
    #[serde(default)]
    pub center: [f64; 2],
    /// Width and height of the rectangle.
    pub size: [f64; 2],
    /// Uniform colour (linear RGB); used when no texture is given.
    #[serde(default)]
    pub color: Option<[f64; 3]>,
    /// An image file stretched over the rectangle (path relative to the scene file).
    #[serde(default)]
    pub texture: Option<PathBuf>,
    /// Multiplies the colour or texture.
    #[serde(default = "one")]
    pub brightness: f64,
}

fn one() -> f64 {
    1.0
}

/// A hidden scene (the JSON files under `fixtures/`).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// A short name for reports.
    #[serde(default)]
    pub name: String,
    /// Radiance of rays that hit no plane (linear RGB).
    #[serde(default)]
    pub background: [f64; 3],
    /// The planes, in any order.
    pub planes: Vec<TexturedPlane>,
    /// Loaded textures, nearest plane first (not serialised).
    #[serde(skip)]
    loaded: Vec<(TexturedPlane, Option<Texture>)>,
}

/// An RGB image in linear [0, 1] values, row 0 at the rectangle's smallest y.
#[derive(Debug, Clone)]
struct Texture {
    width: usize,
    height: usize,
    rgb: Vec<[f64; 3]>,
}

impl Texture {
    fn load(path: &Path) -> Result<Texture> {
        crate::input::check_regular(path).map_err(|e| Error::io(path, "reading the texture image", e))?;
        let img = image::open(path).map_err(|e| Error::bad_array(path, format!("cannot read the texture image: {e}")))?;
        let rgb = img.to_rgb32f();
        let (w, h) = (rgb.width() as usize, rgb.height() as usize);
        if w == 0 || h == 0 {
            return Err(Error::bad_array(path, "texture image is empty"));
        }
        // Image rows run top to bottom; the rectangle's y grows upwards.
        let data = (0..h).flat_map(|j| (0..w).map(move |i| (i, h - 1 - j))).map(|(i, j)| {
            let p = rgb.get_pixel(i as u32, j as u32).0;
            [p[0] as f64, p[1] as f64, p[2] as f64]
        });
        Ok(Texture { width: w, height: h, rgb: data.collect() })
    }

    /// Bilinear sample at texture coordinates (s, t) in [0, 1].
    fn sample(&self, s: f64, t: f64) -> [f64; 3] {
        let x = (s * self.width as f64 - 0.5).clamp(0.0, (self.width - 1) as f64);
        let y = (t * self.height as f64 - 0.5).clamp(0.0, (self.height - 1) as f64);
        let (i, j) = (x.floor() as usize, y.floor() as usize);
        let (i1, j1) = ((i + 1).min(self.width - 1), (j + 1).min(self.height - 1));
        let (fx, fy) = (x - i as f64, y - j as f64);
        let p = |a: usize, b: usize| self.rgb[b * self.width + a];
        std::array::from_fn(|c| {
            let top = p(i, j)[c] * (1.0 - fx) + p(i1, j)[c] * fx;
            let bot = p(i, j1)[c] * (1.0 - fx) + p(i1, j1)[c] * fx;
            top * (1.0 - fy) + bot * fy
        })
    }
}

impl Scene {
    /// Reads a scene file, validates it and loads its textures.
    pub fn load(path: &Path) -> Result<Scene> {
        let text = crate::input::read_to_string(path).map_err(|e| Error::io(path, "reading the scene", e))?;
        Scene::parse(&text, path)?.prepare(path, path.parent().unwrap_or(Path::new(".")))
    }

    /// Parses scene JSON text (not yet validated: see [`Scene::prepare`]); `origin` names it in
    /// error messages.
    pub fn parse(text: &str, origin: &Path) -> Result<Scene> {
        serde_json::from_str(text).map_err(|e| Error::Json { path: origin.into(), what: "scene", message: e.to_string() })
    }

    /// Validates a parsed scene and loads its textures (relative to `base_dir`).
    pub fn prepare(mut self, origin: &Path, base_dir: &Path) -> Result<Scene> {
        if self.planes.is_empty() {
            return Err(Error::invalid(origin, "planes", "a scene needs at least one plane"));
        }
        if self.background.iter().any(|v| !v.is_finite()) {
            return Err(Error::invalid(origin, "background", "must be finite"));
        }
        let mut loaded = Vec::new();
        for (i, p) in self.planes.iter().enumerate() {
            let field = |f: &str| format!("planes[{i}].{f}");
            if !(p.depth.is_finite() && p.depth >= 0.0) {
                return Err(Error::invalid(origin, field("depth"), format!("depth a must be >= 0 (z = (1 + a) D), got {}", p.depth)));
            }
            if !(p.size[0] > 0.0 && p.size[1] > 0.0 && p.size.iter().all(|v| v.is_finite())) {
                return Err(Error::invalid(origin, field("size"), "width and height must be positive"));
            }
            // The product too: 1e300 x 1e300 is inf radiance (found with the scene fuzz target).
            if !p.brightness.is_finite() || p.color.is_some_and(|c| c.iter().any(|v| !v.is_finite() || !(v * p.brightness).is_finite())) {
                return Err(Error::invalid(origin, field("color"), "colour and brightness must be finite, and so must colour x brightness"));
            }
            let tex = match (&p.texture, &p.color) {
                (Some(t), _) => Some(Texture::load(&if t.is_absolute() { t.clone() } else { base_dir.join(t) })?),
                (None, Some(_)) => None,
                (None, None) => return Err(Error::invalid(origin, field("color"), "give a colour or a texture")),
            };
            loaded.push((p.clone(), tex));
        }
        loaded.sort_by(|a, b| a.0.depth.total_cmp(&b.0.depth));
        self.loaded = loaded;
        Ok(self)
    }

    /// True when every plane lies at depth `a` (at a = 0, on the scene plane, every view of the
    /// light field is the same picture, which `simulate` writes as `scene.npy`).
    pub fn lies_at_depth(&self, a: f64) -> bool {
        self.planes.iter().all(|p| (p.depth - a).abs() <= 1e-12 * a.abs().max(1.0))
    }

    /// Radiance (linear RGB) of the ray from wall point u through scene-plane point x.
    pub fn radiance(&self, x: [f64; 2], u: [f64; 2]) -> [f64; 3] {
        for (p, tex) in &self.loaded {
            let a = p.depth;
            let q = [(1.0 + a) * x[0] - a * u[0], (1.0 + a) * x[1] - a * u[1]];
            let s = (q[0] - p.center[0]) / p.size[0] + 0.5;
            let t = (q[1] - p.center[1]) / p.size[1] + 0.5;
            if (0.0..1.0).contains(&s) && (0.0..1.0).contains(&t) {
                let c = match tex {
                    Some(tex) => tex.sample(s, t),
                    None => p.color.unwrap_or([0.0; 3]),
                };
                return c.map(|v| v * p.brightness);
            }
        }
        self.background
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_squares() -> Scene {
        let s: Scene = serde_json::from_str(
            r#"{"planes":[{"depth":0.3,"center":[1,0],"size":[2,2],"color":[1,0,0]},
                          {"depth":0.0,"center":[0,0],"size":[1,1],"color":[0,1,0]}]}"#,
        )
        .unwrap();
        s.prepare(Path::new("s.json"), Path::new(".")).unwrap()
    }

    #[test]
    fn nearer_planes_hide_farther_ones_and_parallax_follows_depth() {
        let s = two_squares();
        assert_eq!(s.radiance([0.0, 0.0], [0.0, 0.0]), [0.0, 1.0, 0.0]);
        // Plane at a = 0 does not move with u; the plane at a = 0.3 does: q = 1.3 x - 0.3 u.
        assert_eq!(s.radiance([0.0, 0.0], [5.0, 0.0]), [0.0, 1.0, 0.0]);
        assert_eq!(s.radiance([0.9, 0.0], [0.0, 0.0]), [1.0, 0.0, 0.0]);
        // From u = 10 the red square (x in [0, 2] on its plane) is seen at x = (q + 3) / 1.3.
        assert_eq!(s.radiance([0.9, 0.0], [10.0, 0.0]), [0.0, 0.0, 0.0]);
        assert_eq!(s.radiance([3.0, 0.0], [10.0, 0.0]), [1.0, 0.0, 0.0]);
    }

    #[test]
    fn bad_scenes_name_the_field() {
        let s: Scene = serde_json::from_str(r#"{"planes":[{"depth":-1,"size":[1,1],"color":[1,1,1]}]}"#).unwrap();
        let e = s.prepare(Path::new("s.json"), Path::new(".")).unwrap_err().to_string();
        assert!(e.contains("planes[0].depth"), "{e}");
        let s: Scene = serde_json::from_str(r#"{"planes":[{"depth":0,"size":[1,1],"texture":"nope.png"}]}"#).unwrap();
        let e = s.prepare(Path::new("s.json"), Path::new("/nonexistent")).unwrap_err().to_string();
        assert!(e.contains("nope.png"), "{e}");
        // Each finite, the product not: refused rather than inf radiance.
        let s = Scene::parse(r#"{"planes":[{"depth":0,"size":[1,1],"color":[1e300,1,1],"brightness":1e300}]}"#, Path::new("s.json")).unwrap();
        let e = s.prepare(Path::new("s.json"), Path::new(".")).unwrap_err().to_string();
        assert!(e.starts_with("s.json: field `planes[0].color`"), "{e}");
    }
}

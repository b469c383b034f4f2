//! The hidden scene of Fig. 7: a photo cut into vertical strips at stepped depths (a folded,
//! non-planar subject), a textured foreground patch and a textured background, each a
//! `TexturedPlane` of a scene file. Built from the photos in `../shared/data/textures` when they
//! are there, from procedural textures (with a note) when they are not.

use std::path::{Path, PathBuf};

use image::{Rgb, RgbImage};

use crate::error::{Error, Result};
use crate::io::output::OutputDir;
use crate::io::picture;
use crate::rig::Rig;
use crate::sim::Scene;

/// Photos used: the subject, the background and the foreground patch.
const SUBJECT: &str = "chelsea.png";
const BACKGROUND: &str = "brick.png";
const FOREGROUND: &str = "grass.png";
/// Depths of the subject's strips, left to right (the surface recedes to the right).
const STRIP_DEPTHS: [f64; 3] = [0.1, 0.2, 0.3];
/// Depth of the background plane (the far end of the paper's range).
const BACKGROUND_DEPTH: f64 = 0.5;
/// Width in pixels of each texture written (small: the scene grid has tens of cells).
const TEXTURE_PX: u32 = 96;

/// Where the scene's textures came from.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SceneSource {
    /// The folder of photos, or None for procedural textures.
    pub photos: Option<PathBuf>,
    /// One line for the report.
    pub note: String,
}

/// The folder of photos: `given`, else `$PENUMBRA_TEXTURES`, else `../shared/data/textures`
/// (relative to the working folder, then to the source tree). None when none holds the photos.
pub fn find_textures(given: Option<&Path>) -> Option<PathBuf> {
    let mut candidates: Vec<PathBuf> = given.map(Path::to_path_buf).into_iter().collect();
    if let Some(env) = std::env::var_os("PENUMBRA_TEXTURES") {
        candidates.push(env.into());
    }
    candidates.push(PathBuf::from("../shared/data/textures"));
    candidates.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/textures"));
    candidates.into_iter().find(|d| [SUBJECT, BACKGROUND, FOREGROUND].iter().all(|f| d.join(f).is_file()))
}

/// A procedural stand-in for a photo: smooth colour gradients, rings and stripes (broadband).
fn procedural(kind: u32, w: u32, h: u32) -> RgbImage {
    RgbImage::from_fn(w, h, |x, y| {
        let (s, t) = (x as f64 / w as f64, y as f64 / h as f64);
        let r = ((s - 0.5).powi(2) + (t - 0.4).powi(2)).sqrt();
        let v = match kind {
            0 => [0.5 + 0.4 * (18.0 * r).cos(), 0.35 + 0.3 * s, 0.3 + 0.4 * t],
            1 => {
                let brick = ((y / 8) % 2 == 0) ^ (((x + 8 * ((y / 8) % 2)) / 16) % 2 == 0);
                if brick { [0.6, 0.25, 0.2] } else { [0.35, 0.3, 0.3] }
            }
            _ => [0.15, 0.4 + 0.3 * (40.0 * s + 7.0 * t).sin().abs(), 0.1],
        };
        Rgb(v.map(|c| (c.clamp(0.0, 1.0) * 255.0) as u8))
    })
}

fn load(dir: Option<&Path>, name: &str, kind: u32) -> Result<RgbImage> {
    match dir {
        Some(d) => {
            let p = d.join(name);
            crate::input::check_regular(&p).map_err(|e| Error::io(&p, "reading the photo", e))?;
            Ok(image::open(&p).map_err(|e| Error::bad_array(&p, format!("cannot read the photo: {e}")))?.to_rgb8())
        }
        None => Ok(procedural(kind, 4 * TEXTURE_PX, 4 * TEXTURE_PX)),
    }
}

fn shrink(img: &RgbImage, w: u32) -> RgbImage {
    let h = ((img.height() as f64 * w as f64 / img.width() as f64).round() as u32).max(1);
    image::imageops::resize(img, w, h, image::imageops::FilterType::Triangle)
}

/// Builds the scene for `rig`, writing its textures and `fig7.scene.json` into `out`, and loads it.
pub fn build(out: &OutputDir, rig: &Rig, photos: Option<&Path>) -> Result<(Scene, SceneSource)> {
    let source = match photos {
        Some(d) => SceneSource { photos: Some(d.into()), note: format!("photos {SUBJECT} (subject), {BACKGROUND} (background), {FOREGROUND} (foreground) from {}", d.display()) },
        None => SceneSource { photos: None, note: "the photo folder ../shared/data/textures was not found: procedural textures stand in for the photos (rings, bricks, stripes); the numbers differ from a run with the photos".into() },
    };
    let subject = load(photos, SUBJECT, 0)?;
    let back = shrink(&load(photos, BACKGROUND, 1)?, TEXTURE_PX);
    let fore = shrink(&load(photos, FOREGROUND, 2)?, TEXTURE_PX / 2);
    let (half_w, half_h) = (rig.scene.width / 2.0, rig.scene.height / 2.0);
    let (wall_w, wall_h) = (rig.wall.width / 2.0, rig.wall.height / 2.0);
    let mut planes = Vec::new();
    // The subject spans 70% of the scene's smaller side as seen from the wall's centre; strip k
    // sits at depth a_k, so its size and centre on its own plane are (1 + a_k) times the apparent.
    let side = 1.4 * half_w.min(half_h);
    let n = STRIP_DEPTHS.len() as u32;
    let strip_px = subject.width() / n;
    for (k, &a) in STRIP_DEPTHS.iter().enumerate() {
        let crop = image::imageops::crop_imm(&subject, k as u32 * strip_px, 0, strip_px, subject.height()).to_image();
        let name = format!("fig7-strip-{k}.png");
        picture::save(&out.file(&name), &shrink(&crop, TEXTURE_PX / n))?;
        let apparent_w = side / n as f64;
        let cx = rig.scene.center[0] - side / 2.0 + (k as f64 + 0.5) * apparent_w;
        let height = side * subject.height() as f64 / subject.width() as f64;
        planes.push(serde_json::json!({"depth": a, "center": [(1.0 + a) * cx, (1.0 + a) * rig.scene.center[1]], "size": [(1.0 + a) * apparent_w, (1.0 + a) * height], "texture": name}));
    }
    // The foreground patch: lower left, at the near end of the range.
    picture::save(&out.file("fig7-foreground.png"), &fore)?;
    planes.push(serde_json::json!({"depth": 0.0, "center": [rig.scene.center[0] - 0.55 * half_w, rig.scene.center[1] - 0.6 * half_h], "size": [0.6 * half_w, 0.45 * half_h], "texture": "fig7-foreground.png"}));
    // The background fills every ray: its extent on its plane covers (1 + a) x - a u over the rig.
    let a = BACKGROUND_DEPTH;
    picture::save(&out.file("fig7-background.png"), &back)?;
    let size = [2.0 * ((1.0 + a) * half_w + a * wall_w) * 1.05, 2.0 * ((1.0 + a) * half_h + a * wall_h) * 1.05];
    planes.push(serde_json::json!({"depth": a, "center": [(1.0 + a) * rig.scene.center[0], (1.0 + a) * rig.scene.center[1]], "size": size, "texture": "fig7-background.png", "brightness": 0.6}));
    let json = serde_json::json!({"name": "fig7-complex", "background": [0.0, 0.0, 0.0], "planes": planes});
    let path = out.file("fig7.scene.json");
    crate::io::output::write_atomic(&path, serde_json::to_string_pretty(&json).expect("scene serialises").as_bytes())?;
    let scene = Scene::load(&path)?;
    Ok((scene, source))
}

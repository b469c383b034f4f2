//! `penumbra demo`: the paper's Fig. 5 scene (a green square at a = 0, a red square at a = 0.3)
//! behind the built-in plant occluder, simulated at 20 dB and reconstructed, in well under a minute.

use std::path::{Path, PathBuf};

use crate::error::Result;
use crate::io::output::OutputDir;
use crate::pipeline::{white_of, write_lightfield_products, ReconstructOptions};
use crate::rig::Rig;
use crate::sim::Scene;
use crate::solve::NoiseSpec;

/// The demo's rig (calibration/small-rig.json, built in).
pub const DEMO_RIG: &str = include_str!("../../calibration/small-rig.json");
/// The demo's scene (fixtures/two-squares.scene.json, built in).
pub const DEMO_SCENE: &str = include_str!("../../fixtures/two-squares.scene.json");

/// The built-in rig.
pub fn demo_rig() -> Result<Rig> {
    Rig::from_json(DEMO_RIG, Path::new("<built-in small-rig.json>"))
}

/// The paper's rig (calibration/paper-rig.json, built in): wall 225 x 150, scene 30 x 30.
pub fn paper_rig() -> Result<Rig> {
    Rig::from_json(PAPER_RIG, Path::new("<built-in paper-rig.json>"))
}

/// calibration/paper-rig.json, built in.
pub const PAPER_RIG: &str = include_str!("../../calibration/paper-rig.json");

/// The built-in scene.
pub fn demo_scene() -> Result<Scene> {
    let origin = Path::new("<built-in two-squares.scene.json>");
    let scene: Scene = serde_json::from_str(DEMO_SCENE).map_err(|e| crate::Error::Json { path: origin.into(), what: "scene", message: e.to_string() })?;
    scene.prepare(origin, Path::new("."))
}

/// Runs the demo into `out`.
pub fn run(out_dir: &Path, force: bool) -> Result<PathBuf> {
    let p = super::progress("demo");
    let rig = demo_rig()?;
    let scene = demo_scene()?;
    let out = OutputDir::create(out_dir, force)?;
    p("simulating the two-squares scene (green at a = 0, red at a = 0.3) behind the plant occluder, obs PSNR 20 dB");
    let s = super::simulate::simulate_in_memory(&rig, &scene, 20.0, 1, &p)?;
    super::simulate::write_observation(&out, &s.transport.wall, &s.observation)?;
    write_lightfield_products(&out, "truth-", &s.truth, white_of(&s.truth))?;
    let opts = ReconstructOptions::new(super::reconstruct::DEFAULT_COMPONENTS, rig.depth_range, NoiseSpec::Auto, 2.0);
    super::reconstruct::reconstruct_into(&out, "demo", format!("{} (built in)", rig.name), &s.transport, s.timings.transport, &s.observation.noisy, &opts, &crate::pipeline::ViewSelection::All, Some(&crate::views::ReferenceViews::montage_of(&s.truth)), |_| {}, &p)?;
    let dir = out.commit()?;
    p(&format!("wrote {} (views.png: reconstruction, truth-views.png: ground truth)", dir.display()));
    Ok(dir)
}

//! Scene JSON: `Scene::parse` then `Scene::prepare` (validation) must return Ok or Err, never
//! panic; an Err is one line naming the file. Textures are image files on disk: the target drops
//! them (a plane with only a texture then fails validation, as it should). A scene that prepares
//! is sampled for radiance along a few rays, as the simulator does.
#![no_main]

use libfuzzer_sys::fuzz_target;
use penumbra::sim::scene::Scene;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let path = common::origin("scene.json");
    let mut scene = match Scene::parse(text, &path) {
        Ok(s) => s,
        Err(e) => return common::check_error(&e, &path),
    };
    for p in &mut scene.planes {
        p.texture = None;
    }
    let scene = match scene.prepare(&path, std::path::Path::new(common::NOWHERE)) {
        Ok(s) => s,
        Err(e) => return common::check_error(&e, &path),
    };
    for (x, u) in [([0.0, 0.0], [0.0, 0.0]), ([0.3, -0.2], [5.0, 1.0]), ([-2.0, 7.5], [-1.0, -3.0])] {
        let c = scene.radiance(x, u);
        assert!(c.iter().all(|v| v.is_finite()), "radiance {c:?} along ray {x:?} {u:?}");
    }
});

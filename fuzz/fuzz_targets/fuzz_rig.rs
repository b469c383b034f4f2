//! Rig JSON: `Rig::from_json` (parse + validate) must return Ok or Err, never panic, and an Err
//! is one line naming the file. A rig that loads is then compiled to shapes and cast from a few
//! scene points onto its wall, as the transport would (only when that is cheap).
#![no_main]

use libfuzzer_sys::fuzz_target;
use penumbra::rig::{Occluder, Rig};

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let path = common::origin("rig.json");
    // A mesh occluder names an OBJ file: keep those inside the (missing) folder of the rig, so a
    // fuzzed input cannot make the target read /dev/zero or any other real file.
    if let Ok(parsed) = serde_json::from_str::<Rig>(text) {
        if parsed.occluders.iter().any(|o| matches!(o, Occluder::Mesh { obj, .. } if !common::stays_inside(obj))) {
            return;
        }
    }
    let rig = match Rig::from_json(text, &path) {
        Ok(rig) => rig,
        Err(e) => return common::check_error(&e, &path),
    };
    rig.validate(&path).expect("a rig that loaded validates again");
    let (wall, scene) = (rig.wall_grid(), rig.scene_grid());
    assert!(!wall.is_empty() && !scene.is_empty());
    let shapes: Vec<_> = rig.occluders.iter().flat_map(|o| o.shapes(&rig.base_dir).expect("validated occluder has shapes")).collect();
    if wall.len() > 64 * 64 || shapes.len() > 2_000 {
        return;
    }
    let mut mask = vec![false; wall.len()];
    for (i, j) in [(0, 0), (scene.nx / 2, scene.ny / 2), (scene.nx - 1, scene.ny - 1)] {
        let x = scene.center(i, j);
        for s in &shapes {
            s.cast_shadow(x, rig.distance, &wall, &mut mask);
        }
    }
});

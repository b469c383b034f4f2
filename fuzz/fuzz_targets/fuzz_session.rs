//! Session manifests: `Session::from_bytes` (parse, inline rig, validation against the rig) must
//! return Ok or Err, never panic; an Err is one line naming the manifest. A session that loads is
//! taken through what `calibrate` does before it reads any frame: the impulse frame of every
//! scene cell, the homography and (for small walls) the pixel-to-wall resampler of a small frame.
#![no_main]

use libfuzzer_sys::fuzz_target;
use penumbra::session::homography::Resampler;
use penumbra::session::{Manifest, RigRef, Session};

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let path = common::origin("session.json");
    // A rig given as a path is read from disk: keep it inside the (missing) session folder.
    if let Ok(m) = serde_json::from_slice::<Manifest>(data) {
        if matches!(&m.rig, RigRef::Path(p) if !common::stays_inside(p)) {
            return;
        }
    }
    let session = match Session::from_bytes(data.to_vec(), &path) {
        Ok(s) => s,
        Err(e) => return common::check_error(&e, &path),
    };
    if let Err(e) = session.impulse_frames() {
        common::check_error(&e, &path);
    }
    let h = session.homography();
    let wall = session.rig.wall_grid();
    if wall.len() <= 64 * 64 {
        let r = Resampler::new(&h, 16, 12, 1.0, &wall, &session.manifest.ignore);
        let _ = r.rectify(&vec![[0.5; 3]; 16 * 12], &vec![true; 16 * 12]);
    }
});

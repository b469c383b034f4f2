//! `penumbra capture`: the observation of a session's hidden scene. The capture frames are
//! averaged (each divided by its exposure), the averaged background frames (or, without any, the
//! mean dark frame) subtracted, saturated pixels (in any averaged frame) and the ignore region
//! masked, and the wall rectified to the wall grid by area averaging. Colour comes from 2 x 2
//! Bayer binning of RAW frames (docs/dataset.md).
//!
//! Products: `observation.npy` (float64, (Nv, Nu, 3), what `reconstruct` takes), `wall-mask.npy`
//! ((Nv, Nu), 1 = valid), `observation.png` and `capture.json`. Wall cells without valid data are
//! filled with the mean of their valid neighbours (so `reconstruct --observation` can use the
//! file, with a warning); `reconstruct --session` drops them instead.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::io::output::write_atomic;
use crate::io::{npy, picture};
use crate::rig::Grid;
use crate::session::frames::FrameImage;
use crate::session::homography::Resampler;
use crate::session::journal::Entry;
use crate::session::runner::{devices, run_frames, Store};
use crate::session::{Role, Session};

/// A processed capture.
pub struct Captured {
    /// Per channel, per wall cell (filled where invalid).
    pub observation: Vec<Vec<f64>>,
    /// Per wall cell: valid data.
    pub wall_valid: Vec<bool>,
    /// Seconds spent.
    pub seconds: f64,
}

/// The `capture.json` report.
#[derive(Debug, Serialize)]
struct CaptureReport {
    captures: usize,
    backgrounds: usize,
    subtracted: &'static str,
    saturated_pixels: usize,
    invalid_wall_cells: usize,
    seconds: f64,
}

/// Fills invalid wall cells with the mean of their valid 8-neighbours, growing inwards until
/// every cell has a value (all zero when nothing is valid).
pub fn fill_invalid(wall: &Grid, values: &mut [[f64; 3]], valid: &[bool]) {
    let mut known = valid.to_vec();
    let (nx, ny) = (wall.nx as isize, wall.ny as isize);
    while known.iter().any(|k| !k) && known.iter().any(|k| *k) {
        let before = known.clone();
        for n in (0..values.len()).filter(|&n| !before[n]) {
            let (i, j) = ((n % wall.nx) as isize, (n / wall.nx) as isize);
            let (mut acc, mut count) = ([0.0; 3], 0.0);
            for (di, dj) in (-1..=1).flat_map(|a| (-1..=1).map(move |b| (a, b))) {
                let (a, b) = (i + di, j + dj);
                if a >= 0 && b >= 0 && a < nx && b < ny && before[(b * nx + a) as usize] {
                    let v = values[(b * nx + a) as usize];
                    (0..3).for_each(|c| acc[c] += v[c]);
                    count += 1.0;
                }
            }
            if count > 0.0 {
                values[n] = acc.map(|a| a / count);
                known[n] = true;
            }
        }
    }
}

/// Runs (or resumes) the capture in `out`; a finished capture there is loaded and left as it is.
pub fn capture(session: &Session, out: &Path, replay: Option<&Path>, force: bool, progress: &dyn Fn(&str)) -> Result<Captured> {
    let t0 = Instant::now();
    let wall = session.rig.wall_grid();
    let caps = session.frames_where(|r| *r == Role::Capture);
    let bgs = session.frames_where(|r| *r == Role::Background);
    if caps.is_empty() {
        return Err(Error::invalid(&session.path, "frames", "no capture frames (role \"capture\") to average"));
    }
    let mut store = Store::open(out, session, "capture", force, progress)?;
    if store.journal.complete {
        progress(&format!("{} holds a finished capture of this session: nothing to do (pass --force to capture again)", out.display()));
        return load(out, &wall);
    }
    let (mut display, mut camera) = devices(session, replay)?;
    let dark = if bgs.is_empty() { super::calibrate::mean_dark(session, &mut store, display.as_mut(), camera.as_mut(), progress)? } else { None };
    let all: Vec<usize> = caps.iter().chain(&bgs).copied().collect();
    let loaded = run_frames(session, &mut store, &all, display.as_mut(), camera.as_mut(), &super::calibrate::load_frame, "capture frames", progress)?;
    let first_capture = loaded[0].1.clone();
    let loaded = super::calibrate::load_same_size(session, loaded)?;
    let (cap_frames, bg_frames) = loaded.split_at(caps.len());
    let mut mean = FrameImage::mean(cap_frames);
    let subtracted = if !bg_frames.is_empty() {
        mean.subtract(&FrameImage::mean(bg_frames));
        "mean background"
    } else if let Some(d) = &dark {
        d.check_like(&first_capture, mean.shape())?;
        mean.subtract(d);
        "mean dark (no background frames)"
    } else {
        progress("warning: no background or dark frames: nothing subtracted");
        "nothing"
    };
    let resampler = Resampler::new(&session.homography(), mean.width, mean.height, mean.scale, &wall, &session.manifest.ignore);
    let valid: Vec<bool> = mean.saturated.iter().map(|s| !s).collect();
    let (mut rgb, ok) = resampler.rectify(&mean.rgb, &valid);
    super::calibrate::check_coverage(session, &ok)?;
    let invalid = ok.iter().filter(|v| !**v).count();
    if invalid > 0 {
        eprintln!("warning: {invalid} wall cells have no valid data (saturated or ignored); observation.npy fills them from their neighbours, reconstruct --session drops them");
    }
    fill_invalid(&wall, &mut rgb, &ok);
    let observation: Vec<Vec<f64>> = (0..3).map(|c| rgb.iter().map(|p| p[c]).collect()).collect();
    let report = CaptureReport {
        captures: caps.len(),
        backgrounds: bgs.len(),
        subtracted,
        saturated_pixels: mean.saturated.iter().filter(|s| **s).count(),
        invalid_wall_cells: invalid,
        seconds: t0.elapsed().as_secs_f64(),
    };
    npy::write_f64(&out.join("observation.npy"), &[wall.ny, wall.nx, 3], &super::simulate::interleave(&observation))?;
    npy::write_f64(&out.join("wall-mask.npy"), &[wall.ny, wall.nx], &ok.iter().map(|&v| v as u8 as f64).collect::<Vec<_>>())?;
    let refs: Vec<&[f64]> = observation.iter().map(|c| c.as_slice()).collect();
    let white = picture::white_level(observation.iter().flatten().copied(), 0.999);
    picture::Picture::from_channels(wall.nx, wall.ny, &refs).save_png(&out.join("observation.png"), white, picture::zoom_for(wall.nx, wall.ny, wall.dx, wall.dy, 480))?;
    write_atomic(&out.join("capture.json"), serde_json::to_string_pretty(&report).expect("reports serialise").as_bytes())?;
    store.journal.append(&Entry::Complete)?;
    progress(&format!("observation from {} captures and {} backgrounds; {invalid} wall cells without data", caps.len(), bgs.len()));
    Ok(Captured { observation, wall_valid: ok, seconds: report.seconds })
}

fn load(out: &Path, wall: &Grid) -> Result<Captured> {
    let observation = super::arrays::read_observation(&out.join("observation.npy"), wall)?;
    let mask = npy::read(&out.join("wall-mask.npy"))?;
    if mask.data.len() != wall.len() {
        return Err(Error::bad_array(out.join("wall-mask.npy"), "does not match the session's wall; pass --force to capture again"));
    }
    Ok(Captured { observation, wall_valid: mask.data.iter().map(|&v| v > 0.5).collect(), seconds: 0.0 })
}

/// Runs `capture`.
pub fn run(args: &super::SessionRunArgs) -> Result<PathBuf> {
    let p = super::progress("capture");
    let session = Session::load(&args.session)?;
    let c = capture(&session, &args.out, args.replay.as_deref(), args.force, &p)?;
    p(&format!("wrote {} in {:.2} s", args.out.display(), c.seconds));
    Ok(args.out.clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn invalid_cells_take_their_neighbours_mean_growing_inwards() {
        let wall = Grid { nx: 4, ny: 3, dx: 1.0, dy: 1.0, x0: 0.5, y0: 0.5 };
        let mut v: Vec<[f64; 3]> = (0..12).map(|n| [n as f64; 3]).collect();
        let mut valid = vec![true; 12];
        for n in [0, 1, 4, 5] {
            valid[n] = false;
            v[n] = [f64::NAN; 3];
        }
        fill_invalid(&wall, &mut v, &valid);
        // Cell 5 (col 1, row 1) sees valid 2, 6, 8, 9, 10 first.
        assert_eq!(v[5][0], (2.0 + 6.0 + 8.0 + 9.0 + 10.0) / 5.0);
        assert!(v.iter().all(|p| p[0].is_finite()));
        let mut none = vec![[1.0; 3]; 12];
        fill_invalid(&wall, &mut none, &[false; 12]);
        assert_eq!(none[0], [1.0; 3]);
    }
}

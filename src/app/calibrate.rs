//! `penumbra calibrate`: the transfer weights of a rig measured with LCD impulses. For every scene
//! cell the impulse frame is captured (or replayed), the mean dark frame subtracted, the photo
//! rectified to the wall grid by area averaging and thresholded into a visibility row; then
//! W = v * cos^2(theta)/r^2 * dA from geometry. Resumable (see `session::runner`).
//!
//! Products in the session folder: `transfer.npy` (float64, (Nv, Nu, My, Mx), the weights
//! W(x, u); rows of wall cells without valid data are 0), `visibility.npy` (same shape, 0/1),
//! `wall-mask.npy` ((Nv, Nu), 1 = valid data in every impulse frame), `masks.png` (one tile per
//! scene cell, placed like the cells, y up; red = no data) and `calibration.json`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::io::output::write_atomic;
use crate::io::{npy, picture};
use crate::session::frames::{self, FrameImage};
use crate::session::homography::Resampler;
use crate::session::journal::Entry;
use crate::session::runner::{devices, run_frames, Store};
use crate::session::threshold::{dark_cells, visibility_row, CellVisibility};
use crate::session::{Role, Session};
use crate::transport::{self, Transport};

/// A finished calibration.
pub struct Calibration {
    /// The transport built from the measured visibility.
    pub transport: Transport,
    /// Per wall cell: valid data in every impulse frame.
    pub wall_valid: Vec<bool>,
    /// Seconds spent.
    pub seconds: f64,
}

/// The `calibration.json` report.
#[derive(Debug, Serialize)]
pub struct CalibrationReport {
    /// Scene cells (impulse frames).
    pub scene_cells: usize,
    /// Wall cells.
    pub wall_cells: usize,
    /// Wall cells without valid data in some impulse frame (their rows are dropped).
    pub invalid_wall_cells: usize,
    /// Scene cells taken as hidden from the whole wall.
    pub dark_scene_cells: Vec<usize>,
    /// Threshold settings.
    pub threshold: crate::session::ThresholdSpec,
    /// Fraction of (scene, wall) pairs found visible.
    pub visible_fraction: f64,
    /// Agreement with the visibility the rig's occluder model predicts, over valid wall cells.
    pub agreement_with_rig_model: f64,
    /// Unoccluded level per scene cell (response / geometry).
    pub levels: Vec<f64>,
    /// Seconds.
    pub seconds: f64,
}

/// Fraction of pairs where `visibility` (n * M + m, 0/1) agrees with the rig model's (weights > 0),
/// over the wall cells with `valid`.
pub fn agreement(model: &Transport, visibility: &[f64], valid: &[bool]) -> f64 {
    let m = model.n_scene();
    let (mut same, mut total) = (0usize, 0usize);
    for n in (0..model.n_wall()).filter(|&n| valid[n]) {
        for k in 0..m {
            total += 1;
            same += ((model.weights[n * m + k] > 0.0) == (visibility[n * m + k] > 0.5)) as usize;
        }
    }
    same as f64 / total.max(1) as f64
}

/// Checks that loaded frames all have one shape; returns them with their exposures.
pub fn load_same_size(session: &Session, items: Vec<(usize, FrameImage)>) -> Result<Vec<(FrameImage, f64)>> {
    let shape = items[0].1.shape();
    items
        .into_iter()
        .map(|(i, f)| {
            f.check_like(&session.dir.join(&session.manifest.frames[i].file), shape)?;
            Ok((f, session.manifest.frames[i].exposure_s.unwrap_or(1.0)))
        })
        .collect()
}

/// The mean dark frame of a session (taking the dark frames first), for `command`'s store.
pub fn mean_dark(session: &Session, store: &mut Store, display: &mut dyn crate::session::devices::Display, camera: &mut dyn crate::session::devices::Camera, progress: &dyn Fn(&str)) -> Result<Option<FrameImage>> {
    let darks = session.frames_where(|r| *r == Role::Dark);
    if darks.is_empty() {
        return Ok(None);
    }
    let loaded = run_frames(session, store, &darks, display, camera, &|i, p| Ok((i, frames::load(p)?)), "dark frames", progress)?;
    let darks: Vec<(FrameImage, f64)> = load_same_size(session, loaded)?.into_iter().map(|(f, _)| (f, 1.0)).collect();
    Ok(Some(FrameImage::mean(&darks)))
}

/// Runs (or resumes) the calibration in `out`; a finished calibration there is loaded and left
/// as it is (the same command run again after a kill at any moment, even after the last write,
/// has nothing left to do).
pub fn calibrate(session: &Session, out: &Path, replay: Option<&Path>, force: bool, progress: &dyn Fn(&str)) -> Result<Calibration> {
    let t0 = Instant::now();
    let rig = &session.rig;
    let (wall, grid) = (rig.wall_grid(), rig.scene_grid());
    let impulses = session.impulse_frames()?;
    let mut store = Store::open(out, session, "calibrate", force)?;
    if store.journal.complete {
        progress(&format!("{} holds a finished calibration of this session: nothing to do (pass --force to calibrate again)", out.display()));
        return load(session, out);
    }
    let (mut display, mut camera) = devices(session, replay)?;
    let dark = mean_dark(session, &mut store, display.as_mut(), camera.as_mut(), progress)?
        .ok_or_else(|| Error::invalid(&session.path, "frames", "calibration needs at least one dark frame (role \"dark\")"))?;
    let resampler = Resampler::new(&session.homography(), dark.width, dark.height, dark.scale, &wall, &session.manifest.ignore);
    let ones = vec![1.0; wall.len() * grid.len()];
    let geometry = Transport::from_visibility(rig, &ones)?.weights;
    let m = grid.len();
    let spec = session.manifest.threshold;
    let process = |i: usize, path: &Path| -> Result<(CellVisibility, Vec<bool>)> {
        let mut f = frames::load(path)?;
        f.check_like(&session.dir.join(&session.manifest.frames[i].file), dark.shape())?;
        f.subtract(&dark);
        let valid: Vec<bool> = f.saturated.iter().map(|s| !s).collect();
        let (rgb, ok) = resampler.rectify(&f.rgb, &valid);
        let response: Vec<f64> = rgb.iter().map(|p| (p[0] + p[1] + p[2]) / 3.0).collect();
        let Role::Impulse { row, col } = session.manifest.frames[i].role else { unreachable!("impulse frames only") };
        let cell = row * grid.nx + col;
        let g: Vec<f64> = (0..wall.len()).map(|n| geometry[n * m + cell] as f64).collect();
        Ok((visibility_row(&wall, &response, &ok, &g, &spec), ok))
    };
    progress(&format!("impulse frames: {} scene cells, camera {} x {} (after binning)", m, dark.width, dark.height));
    let rows = run_frames(session, &mut store, &impulses, display.as_mut(), camera.as_mut(), &process, "impulse frames", progress)?;
    let levels: Vec<f64> = rows.iter().map(|(r, _)| r.level).collect();
    let dark_cell = dark_cells(&levels, 0.25);
    let wall_valid: Vec<bool> = (0..wall.len()).map(|n| rows.iter().all(|(_, ok)| ok[n])).collect();
    check_coverage(session, &wall_valid)?;
    if dark_cell.iter().all(|d| *d) || !levels.iter().any(|l| *l > 0.0) {
        return Err(Error::invalid(&session.path, "frames", "the impulse frames show no light above the dark frame; check the display, the exposure and the dark frames"));
    }
    let mut visibility = vec![0.0; wall.len() * m];
    for (cell, (row, _)) in rows.iter().enumerate() {
        for n in 0..wall.len() {
            if wall_valid[n] && !dark_cell[cell] {
                visibility[n * m + cell] = if row.fraction.is_empty() { row.visible[n] as u8 as f64 } else { row.fraction[n] };
            }
        }
    }
    let transport = Transport::from_visibility(rig, &visibility)?;
    let model = transport::compute(rig)?;
    let agree = agreement(&model, &visibility, &wall_valid);
    let seconds = t0.elapsed().as_secs_f64();
    let report = CalibrationReport {
        scene_cells: m,
        wall_cells: wall.len(),
        invalid_wall_cells: wall_valid.iter().filter(|v| !**v).count(),
        dark_scene_cells: (0..m).filter(|&c| dark_cell[c]).collect(),
        threshold: spec,
        visible_fraction: visibility.iter().sum::<f64>() / visibility.len() as f64,
        agreement_with_rig_model: agree,
        levels,
        seconds,
    };
    progress(&format!("visibility agrees with the rig's occluder model on {:.2}% of pairs; {} wall cells without data", 100.0 * agree, report.invalid_wall_cells));
    write_products(out, &transport, &visibility, &wall_valid, &report)?;
    store.journal.append(&Entry::Complete)?;
    Ok(Calibration { transport, wall_valid, seconds })
}

/// Refuses a wall that no frame pixel covers (corners outside the frame, everything ignored).
pub fn check_coverage(session: &Session, wall_valid: &[bool]) -> Result<()> {
    if wall_valid.iter().any(|v| *v) {
        return Ok(());
    }
    Err(Error::invalid(&session.path, "wall_corners", "no wall cell has valid pixels: check that the corners lie inside the frame (pixels of the frame file) and that `ignore` and saturation leave some of the wall"))
}

fn write_products(out: &Path, t: &Transport, visibility: &[f64], valid: &[bool], report: &CalibrationReport) -> Result<()> {
    let (w, s) = (t.wall, t.scene);
    let shape = [w.ny, w.nx, s.ny, s.nx];
    npy::write_f64(&out.join("transfer.npy"), &shape, &t.weights.iter().map(|&w| w as f64).collect::<Vec<_>>())?;
    npy::write_f32(&out.join("visibility.npy"), &shape, visibility.iter().map(|&v| v as f32))?;
    npy::write_f64(&out.join("wall-mask.npy"), &[w.ny, w.nx], &valid.iter().map(|&v| v as u8 as f64).collect::<Vec<_>>())?;
    let m = s.len();
    let tiles: Vec<picture::Picture> = (0..m)
        .map(|k| {
            let v: Vec<f64> = (0..w.len()).map(|n| visibility[n * m + k]).collect();
            let red: Vec<f64> = (0..w.len()).map(|n| if valid[n] { v[n] } else { 1.0 }).collect();
            picture::Picture::from_channels(w.nx, w.ny, &[&red, &v, &v])
        })
        .collect();
    let zoom = picture::zoom_for(w.nx, w.ny, w.dx, w.dy, w.nx.max(w.ny).max(32));
    picture::save(&out.join("masks.png"), &picture::montage(&tiles, s.nx, 1.0, zoom, 2))?;
    write_atomic(&out.join("calibration.json"), serde_json::to_string_pretty(report).expect("reports serialise").as_bytes())
}

/// Loads a finished calibration's products.
fn load(session: &Session, out: &Path) -> Result<Calibration> {
    let rig = &session.rig;
    let (wall, grid) = (rig.wall_grid(), rig.scene_grid());
    let vis = npy::read(&out.join("visibility.npy"))?;
    let mask = npy::read(&out.join("wall-mask.npy"))?;
    if vis.data.len() != wall.len() * grid.len() || mask.data.len() != wall.len() {
        return Err(Error::bad_array(out.join("visibility.npy"), "does not match the session's rig; pass --force to calibrate again"));
    }
    let transport = Transport::from_visibility(rig, &vis.data)?;
    Ok(Calibration { transport, wall_valid: mask.data.iter().map(|&v| v > 0.5).collect(), seconds: 0.0 })
}

/// Runs `calibrate`.
pub fn run(args: &super::SessionRunArgs) -> Result<PathBuf> {
    let p = super::progress("calibrate");
    let session = Session::load(&args.session)?;
    let c = calibrate(&session, &args.out, args.replay.as_deref(), args.force, &p)?;
    p(&format!("wrote {} in {:.2} s", args.out.display(), c.seconds));
    Ok(args.out.clone())
}

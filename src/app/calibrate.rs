//! `penumbra calibrate`: the transfer weights of a rig measured with LCD impulses. For every scene
//! cell the impulse frame is captured (or replayed), the mean dark frame subtracted, the photo
//! rectified to the wall grid by area averaging and turned into a visibility row (by default the
//! visible fraction of each wall cell, or a binary threshold: `session::threshold`); then
//! W = v * cos^2(theta)/r^2 * dA from geometry. Resumable (see `session::runner`).
//!
//! A session whose manifest says `"calibration": "fit"` holds only a few impulse frames (the
//! scene's corners and centre, say): the emitter profile is measured from them as above, the
//! rig's occluder model is moved to the pose the frames show (`fit::impulses`; calibration.json's
//! `pose`) and the visibility is cast from it, for every scene cell.
//!
//! Products in the session folder: `transfer.npy` (float64, (Nv, Nu, My, Mx), the weights
//! W(x, u); rows of wall cells without valid data are 0), `visibility.npy` (same shape, the
//! visible fractions, 0/1 with a binary threshold; the model's visible fractions in mode "fit"),
//! `wall-mask.npy` ((Nv, Nu), 1 = valid data in every impulse frame), `masks.png` (one tile per
//! scene cell, placed like the cells, y up; red = no data) and `calibration.json`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::io::output::write_atomic;
use crate::io::{npy, picture};
use crate::session::frames::FrameImage;
use crate::session::homography::Resampler;
use crate::session::journal::Entry;
use crate::session::runner::{devices, run_frames, Store, StoredFrame};
use crate::rig::Rig;
use crate::session::emitter_fit::{self, CellSums, EmitterFit};
use crate::session::threshold::{dark_cells, visibility_row, CellVisibility};
use crate::fit::impulses::{fit_pose_to_impulses, model_columns, ImpulsePoseFit, ImpulseResponse, SCENE_SAMPLES, WALL_SAMPLES};
use crate::session::corner_fit::{fit_corners, rectified, resampler_for, CornerFit, FrameAndModel};
use crate::fit::PoseFitOptions;
use crate::session::{CalibrationMode, Role, Session};
use crate::transport::{self, Transport};

/// A finished calibration.
pub struct Calibration {
    /// The transport built from the measured visibility.
    pub transport: Transport,
    /// Per wall cell: valid data in every impulse frame.
    pub wall_valid: Vec<bool>,
    /// Mode "fit": the wall's corners in the camera frame as corrected against the impulse
    /// frames (captures of the session rectify with them).
    pub wall_corners: Option<[[f64; 2]; 4]>,
    /// The wall's gain per cell (albedo, vignetting) from the session's flat-field frames,
    /// mean 1: impulse frames and captures are divided by it. None without flat-field frames.
    pub wall_gain: Option<Vec<f64>>,
    /// Seconds spent.
    pub seconds: f64,
}

/// The `calibration.json` report.
#[derive(Debug, Serialize)]
pub struct CalibrationReport {
    /// Per-cell thresholding or a pose fit to a few impulse frames.
    pub mode: CalibrationMode,
    /// Scene cells.
    pub scene_cells: usize,
    /// Impulse frames used (every scene cell's in per-cell mode).
    pub impulse_frames: usize,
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
    /// Unoccluded level per impulse frame (response / geometry).
    pub levels: Vec<f64>,
    /// The emitter profile and per-cell gains measured from the impulse frames (the weights
    /// use them); null when the frames do not pin them.
    pub emitter: Option<EmitterFit>,
    /// Mode "fit": the occluders' pose fitted to the impulse frames, relative to the rig's.
    pub pose: Option<ImpulsePoseFit>,
    /// Mode "fit": the wall's corners in the camera frame, corrected against the frames.
    pub wall_corners: Option<CornerFit>,
    /// Flat-field frames averaged into the wall's gain (wall-gain.npy), and its range.
    pub flat_field: Option<FlatFieldReport>,
    /// Seconds.
    pub seconds: f64,
}

/// What the flat-field frames gave (calibration.json `flat_field`).
#[derive(Debug, Clone, Serialize)]
pub struct FlatFieldReport {
    /// Frames averaged.
    pub frames: usize,
    /// Smallest and largest gain of a wall cell.
    pub gain_range: [f64; 2],
    /// Fraction of the gain's detail (around its smooth part) kept against the frames' scatter.
    pub detail_kept: f64,
    /// Whether the impulse frames and captures use it (the manifest's `apply_flat_field`).
    pub applied: bool,
}

/// Sub-samples per scene-cell axis the flat-field frame's prediction is cast with, at least.
const FLAT_SCENE_SAMPLES: usize = 4;

/// The wall's gain from the session's flat-field frames (dark-subtracted, rectified, averaged,
/// over the rig model's prediction of them), or None when the session has none.
fn wall_gain(session: &Session, store: &mut Store, display: &mut dyn crate::session::devices::Display, camera: &mut dyn crate::session::devices::Camera, dark: &FrameImage, resampler: &Resampler, progress: &dyn Fn(&str)) -> Result<Option<(Vec<f64>, FlatFieldReport)>> {
    let flats = session.frames_where(|r| *r == Role::FlatField);
    if flats.is_empty() {
        return Ok(None);
    }
    let process = |_: usize, frame: &StoredFrame| -> Result<(Vec<f64>, Vec<bool>)> { Ok(rectified(&dark_subtracted(frame, dark)?, resampler)) };
    let rectified_flats = run_frames(session, store, &flats, display, camera, &process, "flat-field frames", progress)?;
    // One gain per frame (NaN where the frame did not see the cell: filled from neighbours),
    // then their mean with the frames' scatter shrunk away.
    // The prediction integrates each LCD cell's area (at least FLAT_SCENE_SAMPLES per axis):
    // cast at cell centres the model's penumbrae pass into the gain as if they were the wall's
    // (an ideal simulated wall measured 5.5 % RMS at centres, 0.4 % at 4 x 4).
    let model = transport::compute(&Rig { visibility_supersample: session.rig.visibility_supersample.max(FLAT_SCENE_SAMPLES), ..session.rig.clone() })?;
    let per_frame: Vec<Vec<f64>> = rectified_flats.iter().map(|(r, ok)| r.iter().zip(ok).map(|(v, ok)| if *ok { *v } else { f64::NAN }).collect()).collect();
    let gains = crate::pipeline::wall_model::flat_field_gain(&model, &per_frame, &session.path.display().to_string())?;
    let (gain, kept) = crate::pipeline::wall_model::denoised_gain(&model.wall, &gains);
    let range = [gain.iter().copied().fold(f64::INFINITY, f64::min), gain.iter().copied().fold(0.0, f64::max)];
    progress(&format!("flat field: {} frames, wall gain {:.3} to {:.3} ({:.0} % of its detail kept against the frames' scatter)", flats.len(), range[0], range[1], 100.0 * kept));
    Ok(Some((gain, FlatFieldReport { frames: flats.len(), gain_range: range, detail_kept: kept, applied: session.manifest.apply_flat_field })))
}

/// A stored frame loaded, checked against the dark frame's shape, and with the dark subtracted.
fn dark_subtracted(frame: &StoredFrame, dark: &FrameImage) -> Result<FrameImage> {
    let mut f = frame.load()?;
    f.check_like(&frame.shown, dark.shape())?;
    f.subtract(dark);
    Ok(f)
}

/// `response` divided by the wall's gain, where there is one.
fn gain_corrected(mut response: Vec<f64>, gain: Option<&[f64]>) -> Vec<f64> {
    if let Some(g) = gain {
        response.iter_mut().zip(g).for_each(|(r, g)| *r /= g);
    }
    response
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

/// Loads a stored frame for [`load_same_size`]: its index, the path messages name, the image.
pub fn load_frame(i: usize, f: &StoredFrame) -> Result<(usize, PathBuf, FrameImage)> {
    Ok((i, f.shown.clone(), f.load()?))
}

/// Checks that loaded frames ([`load_frame`]) all have one shape, naming the first that has
/// not; returns them with their exposures.
pub fn load_same_size(session: &Session, items: Vec<(usize, PathBuf, FrameImage)>) -> Result<Vec<(FrameImage, f64)>> {
    let shape = items[0].2.shape();
    items
        .into_iter()
        .map(|(i, shown, f)| {
            f.check_like(&shown, shape)?;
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
    let loaded = run_frames(session, store, &darks, display, camera, &load_frame, "dark frames", progress)?;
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
    let mode = session.manifest.calibration;
    // (scene cell, frame): every cell's for per-cell calibration, those the session holds to fit.
    let cells: Vec<(usize, usize)> = match mode {
        CalibrationMode::PerCell => session.impulse_frames()?.into_iter().enumerate().collect(),
        CalibrationMode::Fit => session.impulse_cells()?,
    };
    if cells.is_empty() {
        return Err(Error::invalid(&session.path, "frames", "calibration needs impulse frames (role \"impulse\"); this session has none"));
    }
    let mut store = Store::open(out, session, "calibrate", force, progress)?;
    if store.journal.complete {
        progress(&format!("{} holds a finished calibration of this session: nothing to do (pass --force to calibrate again)", out.display()));
        return load(session, out);
    }
    let (mut display, mut camera) = devices(session, replay)?;
    let dark = mean_dark(session, &mut store, display.as_mut(), camera.as_mut(), progress)?
        .ok_or_else(|| Error::invalid(&session.path, "frames", "calibration needs at least one dark frame (role \"dark\")"))?;
    let resampler = Resampler::new(&session.homography(), dark.width, dark.height, dark.scale, &wall, &session.manifest.ignore);
    let m = grid.len();
    let spec = session.manifest.threshold;
    // The dark-subtracted photos are kept only where the corners are fitted to them (a few).
    let keep_photos = mode == CalibrationMode::Fit && session.manifest.fit_corners;
    let flat = wall_gain(session, &mut store, display.as_mut(), camera.as_mut(), &dark, &resampler, progress)?;
    let applied = session.manifest.apply_flat_field;
    if flat.is_some() && !applied {
        progress("flat field: measured and written (wall-gain.npy), not applied (the manifest's apply_flat_field is false)");
    }
    let gain = flat.as_ref().filter(|_| applied).map(|(g, _)| g.as_slice());
    let process = |_: usize, frame: &StoredFrame| -> Result<(Vec<f64>, Vec<bool>, Option<FrameImage>)> {
        let f = dark_subtracted(frame, &dark)?;
        let (response, ok) = rectified(&f, &resampler);
        Ok((gain_corrected(response, gain), ok, keep_photos.then_some(f)))
    };
    progress(&format!("impulse frames: {} of {} scene cells, camera {} x {} (after binning)", cells.len(), m, dark.width, dark.height));
    let frames: Vec<usize> = cells.iter().map(|c| c.1).collect();
    let processed = run_frames(session, &mut store, &frames, display.as_mut(), camera.as_mut(), &process, "impulse frames", progress)?;
    let (mut responses, mut photos) = (Vec::with_capacity(processed.len()), Vec::new());
    for (response, ok, photo) in processed {
        responses.push((response, ok));
        photos.extend(photo);
    }
    // Thresholding against the rig's geometry, then against the emitter profile the frames show
    // (measured three times: the first fit sees only the pairs the rig's geometry let through;
    // the later ones leave out the pairs that stray from the earlier fit, partly shadowed ones).
    let threshold_all = |geometry: &[f32], gains: Option<&[f64]>| -> Vec<(CellVisibility, Vec<bool>)> {
        responses
            .iter()
            .zip(&cells)
            .enumerate()
            .map(|(i, ((response, ok), &(cell, _)))| {
                let gain = gains.map_or(1.0, |g| g[i]);
                let g: Vec<f64> = (0..wall.len()).map(|n| geometry[n * m + cell] as f64 * gain).collect();
                (visibility_row(&wall, response, ok, &g, &spec), ok.clone())
            })
            .collect()
    };
    let mut rows = threshold_all(&geometric_weights(rig)?, None);
    let lambertian = geometric_weights(&without_emitter(rig))?;
    let mut emitter: Option<EmitterFit> = None;
    for _ in 0..EMITTER_PASSES {
        let sums: Vec<CellSums> = rows
            .iter()
            .zip(&responses)
            .zip(&cells)
            .map(|(((vis, ok), (response, _)), &(cell, _))| {
                let g: Vec<f64> = (0..wall.len()).map(|n| lambertian[n * m + cell] as f64).collect();
                let interior = emitter_fit::interior(&wall, |n| ok[n] && vis.visible[n]);
                CellSums::of(&wall, grid.center(cell % grid.nx, cell / grid.nx), rig.distance, response, &g, interior, emitter.as_ref().map(|f| &f.profile))
            })
            .collect();
        let Some(fit) = emitter_fit::fit(&sums) else { break };
        rows = threshold_all(&geometric_weights(&with_emitter(rig, &fit))?, Some(&fit.gains));
        emitter = Some(fit);
    }
    match &emitter {
        Some(f) => progress(&format!("emitter profile measured: cos^{:.2} along x, cos^{:.2} along y, cell gains {:.3} to {:.3} (log residual {:.3} over {} pairs)", f.profile.exponent_x, f.profile.exponent_y, f.gains.iter().copied().fold(f64::INFINITY, f64::min), f.gains.iter().copied().fold(0.0, f64::max), f.rms_log_residual, f.pairs)),
        None => progress("emitter profile: the impulse frames do not pin it (too few visible pairs or angles); the rig's is kept"),
    }
    let levels: Vec<f64> = rows.iter().map(|(r, _)| r.level).collect();
    let dark_cell = dark_cells(&levels, 0.25);
    let mut wall_valid: Vec<bool> = (0..wall.len()).map(|n| rows.iter().all(|(_, ok)| ok[n])).collect();
    check_coverage(session, &wall_valid)?;
    if dark_cell.iter().all(|d| *d) || !levels.iter().any(|l| *l > 0.0) {
        return Err(Error::invalid(&session.path, "frames", "the impulse frames show no light above the dark frame; check the display, the exposure and the dark frames"));
    }
    let mut corners: Option<CornerFit> = None;
    let (transport, visibility, emitter, pose) = match mode {
        CalibrationMode::PerCell => {
            let mut visibility = vec![0.0; wall.len() * m];
            for (cell, (row, _)) in rows.iter().enumerate() {
                for n in 0..wall.len() {
                    if wall_valid[n] && !dark_cell[cell] {
                        visibility[n * m + cell] = if row.fraction.is_empty() { row.visible[n] as u8 as f64 } else { row.fraction[n] };
                    }
                }
            }
            (measured_transport(rig, &visibility, emitter.as_ref())?, visibility, emitter, None)
        }
        CalibrationMode::Fit => {
            let frames: Vec<ImpulseResponse> = responses.into_iter().zip(&cells).map(|((response, valid), &(cell, _))| ImpulseResponse { cell, response, valid }).collect();
            // The fitted cells' own gains do not carry to the others: the profile only.
            let emitter = emitter.map(|f| EmitterFit { gains: vec![1.0; m], ..f });
            let profiled = emitter.as_ref().map_or_else(|| rig.clone(), |f| with_emitter(rig, f));
            let opts = PoseFitOptions::for_rig(rig, session.manifest.fit_rotation);
            let mut pose = fit_pose_to_impulses(&profiled, &frames, &opts, progress)?;
            // With fit_corners: the wall's corners against the model at that pose, then the pose
            // again from frames rectified with the corrected corners.
            if session.manifest.fit_corners {
                let models = model_columns(&profiled, &pose.pose(), &cells.iter().map(|c| c.0).collect::<Vec<_>>(), (SCENE_SAMPLES, WALL_SAMPLES))?;
                let pairs: Vec<FrameAndModel> = photos.iter().zip(&models).map(|(frame, model)| FrameAndModel { frame, model }).collect();
                let fit = fit_corners(&pairs, &session.manifest.wall_corners, &wall, &session.manifest.ignore)?;
                let shift = fit.shift_px.iter().flatten().fold(0.0f64, |a, b| a.max(b.abs()));
                progress(&format!("wall corners: corrected by up to {shift:.2} px (score {:.2} against {:.2} with the manifest's; {} corrections scored)", fit.score, fit.start_score, fit.evaluations));
                if let Some(resampler) = photos.first().filter(|_| fit.score < fit.start_score).and_then(|p| resampler_for(p, &fit.corners, &wall, &session.manifest.ignore)) {
                    let refit: Vec<ImpulseResponse> = photos
                        .iter()
                        .zip(&cells)
                        .map(|(photo, &(cell, _))| {
                            let (response, valid) = rectified(photo, &resampler);
                            ImpulseResponse { cell, response: gain_corrected(response, gain), valid }
                        })
                        .collect();
                    wall_valid = (0..wall.len()).map(|n| refit.iter().all(|f| f.valid[n])).collect();
                    check_coverage(session, &wall_valid)?;
                    pose = fit_pose_to_impulses(&profiled, &refit, &opts, progress)?;
                }
                corners = Some(fit);
            }
            let (transport, visibility) = fitted_transport(rig, &pose, emitter.as_ref())?;
            (transport, visibility, emitter, Some(pose))
        }
    };
    let model = transport::compute(rig)?;
    let agree = agreement(&model, &visibility, &wall_valid);
    let seconds = t0.elapsed().as_secs_f64();
    let report = CalibrationReport {
        mode,
        scene_cells: m,
        impulse_frames: cells.len(),
        wall_cells: wall.len(),
        invalid_wall_cells: wall_valid.iter().filter(|v| !**v).count(),
        dark_scene_cells: (0..cells.len()).filter(|&i| dark_cell[i]).map(|i| cells[i].0).collect(),
        threshold: spec,
        visible_fraction: visibility.iter().sum::<f64>() / visibility.len() as f64,
        agreement_with_rig_model: agree,
        levels,
        emitter,
        pose,
        wall_corners: corners.clone(),
        flat_field: flat.as_ref().map(|(_, r)| r.clone()),
        seconds,
    };
    progress(&format!("visibility agrees with the rig's occluder model on {:.2}% of pairs; {} wall cells without data", 100.0 * agree, report.invalid_wall_cells));
    if let Some((g, _)) = &flat {
        npy::write_f64(&out.join("wall-gain.npy"), &[wall.ny, wall.nx], g)?;
    }
    write_products(out, &transport, &visibility, &wall_valid, &report)?;
    store.journal.append(&Entry::Complete)?;
    Ok(Calibration { transport, wall_valid, wall_corners: corners.map(|c| c.corners), wall_gain: flat.filter(|_| applied).map(|(g, _)| g), seconds })
}

/// The transport of a few-impulse calibration: the rig's occluder model moved by the fitted
/// pose, with the measured emitter profile; and its visible fraction per pair (weights over
/// geometry) for visibility.npy.
fn fitted_transport(rig: &Rig, pose: &ImpulsePoseFit, emitter: Option<&EmitterFit>) -> Result<(Transport, Vec<f64>)> {
    let profiled = emitter.map_or_else(|| rig.clone(), |f| with_emitter(rig, f));
    let posed = profiled.with_extra_pose(&pose.pose());
    let transport = transport::compute(&posed)?;
    let geometry = geometric_weights(&posed)?;
    let visibility = transport.weights.iter().zip(&geometry).map(|(&w, &g)| if g > 0.0 { (w / g).clamp(0.0, 1.0) as f64 } else { 0.0 }).collect();
    Ok((transport, visibility))
}

/// The rig without any emitter factor: the Lambertian cos^2 / r^2 the fit measures against.
fn without_emitter(rig: &Rig) -> Rig {
    Rig { emitter: None, emitter_directivity: 0.0, ..rig.clone() }
}

/// Emitter fits of a calibration: the first on every visible pair, the later ones trimmed
/// against the one before (`emitter_fit::CellSums::of`); measured on an ideal simulated wall
/// (small rig, per-cell session): cos^-0.14 x cos^0.24 and gains 0.94 to 1.04 untrimmed, cos^-0.02
/// x cos^0.01 and 0.999 to 1.001 trimmed.
const EMITTER_PASSES: usize = 3;

/// The rig with the measured emitter profile in place of its own.
fn with_emitter(rig: &Rig, fit: &EmitterFit) -> Rig {
    Rig { emitter: Some(fit.profile.clone()), emitter_directivity: 0.0, ..rig.clone() }
}

/// The geometric weights of a rig, occlusion ignored (wall-major, like the transport's).
fn geometric_weights(rig: &Rig) -> Result<Vec<f32>> {
    Ok(Transport::from_visibility(rig, &vec![1.0; rig.wall_grid().len() * rig.scene_grid().len()])?.weights)
}

/// The transport of a measured visibility: geometry with the measured emitter profile, each
/// scene cell's weights times its measured gain (the rig's own geometry without a fit).
pub(crate) fn measured_transport(rig: &Rig, visibility: &[f64], fit: Option<&EmitterFit>) -> Result<Transport> {
    let Some(fit) = fit else { return Transport::from_visibility(rig, visibility) };
    let mut t = Transport::from_visibility(&with_emitter(rig, fit), visibility)?;
    let m = t.n_scene();
    for row in t.weights.chunks_mut(m) {
        row.iter_mut().zip(&fit.gains).for_each(|(w, g)| *w = (*w as f64 * g) as f32);
    }
    Ok(t)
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
    let report = out.join("calibration.json");
    let text = crate::input::read_to_string(&report).map_err(|e| Error::io(&report, "reading the calibration report", e))?;
    let value: serde_json::Value = serde_json::from_str(&text).map_err(|e| Error::Json { path: report.clone(), what: "calibration report", message: e.to_string() })?;
    let emitter: Option<EmitterFit> = serde_json::from_value(value["emitter"].clone()).map_err(|e| Error::Json { path: report.clone(), what: "calibration report's emitter", message: e.to_string() })?;
    if emitter.as_ref().is_some_and(|f| f.gains.len() != grid.len() || f.profile.check().is_err()) {
        return Err(Error::bad_array(&report, "its emitter fit does not match the session's rig; pass --force to calibrate again"));
    }
    let pose: Option<ImpulsePoseFit> = serde_json::from_value(value["pose"].clone()).map_err(|e| Error::Json { path: report.clone(), what: "calibration report's pose", message: e.to_string() })?;
    let corners: Option<CornerFit> = serde_json::from_value(value["wall_corners"].clone()).map_err(|e| Error::Json { path: report.clone(), what: "calibration report's wall corners", message: e.to_string() })?;
    let transport = match (&pose, session.manifest.calibration) {
        (Some(pose), CalibrationMode::Fit) => fitted_transport(rig, pose, emitter.as_ref())?.0,
        (None, CalibrationMode::PerCell) => measured_transport(rig, &vis.data, emitter.as_ref())?,
        _ => return Err(Error::bad_array(&report, "was made in another calibration mode than the session's; pass --force to calibrate again")),
    };
    let gain_file = out.join("wall-gain.npy");
    let wall_gain = match value["flat_field"]["applied"].as_bool() == Some(true) {
        true => {
            let g = npy::read(&gain_file)?;
            if g.data.len() != wall.len() || g.data.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
                return Err(Error::bad_array(&gain_file, "does not match the session's rig (or holds a gain that is not positive); pass --force to calibrate again"));
            }
            Some(g.data)
        }
        false => None,
    };
    Ok(Calibration { transport, wall_valid: mask.data.iter().map(|&v| v > 0.5).collect(), wall_corners: corners.map(|c| c.corners), wall_gain, seconds: 0.0 })
}

/// Runs `calibrate`.
pub fn run(args: &super::SessionRunArgs) -> Result<PathBuf> {
    let p = super::progress("calibrate");
    let session = Session::load(&args.session)?;
    let c = calibrate(&session, &args.out, args.replay.as_deref(), args.force, &p)?;
    p(&format!("wrote {} in {:.2} s", args.out.display(), c.seconds));
    Ok(args.out.clone())
}

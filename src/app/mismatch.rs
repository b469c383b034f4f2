//! `penumbra check-mismatch`: what a real rig's departures from its rig file cost, measured with
//! the simulator, and how much each mitigation wins back. For every mismatch the observation is
//! simulated with the true set-up and reconstructed three ways: with the true model (matched),
//! with the rig file's model and no mitigation, and with the mitigation; the table gives the view
//! PSNR of each and the fraction of the loss won back. Printed, and written as `mismatch.json`.
//!
//! Mismatches (demo rig and scene, 30 dB, K = 600):
//! - ambient light: a constant of 20 % of the mean observation plus a gradient of 10 % across the
//!   wall, per channel; mitigation: the jointly estimated background (`--background auto`).
//! - emitter: a display emitting cos^1 along x and cos^18 along y, the rig file Lambertian;
//!   mitigation: the profile and cell gains `calibrate` measures from impulse frames (simulated
//!   here as the true transfer's columns with 2 % noise).
//! - regularisation under model error: a well-averaged capture (50 dB) whose misfit is model
//!   error, not noise (the camera's blur of 1 wall cell and the cos^18 display left unmodelled);
//!   the noise level by the marginal likelihood (no mitigation) or by block cross-validation
//!   (mitigation), against the best level in hindsight (the row's "matched": no level choice
//!   can do better under that model error).
//! - occluder pose: the occluder 1 cm (0.39 in) off laterally; mitigation: the pose fitted to
//!   the capture (`fit-occluder`, translation only).
//! - wall gain: an albedo texture (10 % RMS) and vignetting (30 % at the corners); mitigation:
//!   the gain a flat-field frame shows (`reconstruct --flat-field`).
//! - photon noise: Poisson-Gaussian noise (200 photons at the peak) fitted as white;
//!   mitigation: wall cells weighted by the variance fitted to the capture (`--noise-model`).
//! - blur: the camera's blur (1.5 wall cells) and a sharp rig file; mitigation: the blur fitted
//!   to the capture (`reconstruct --fit-blur`).
//! - LCD cell area: the display lights each cell's whole area, the rig file casts shadows from
//!   cell centres; mitigation: the sub-sampling chosen from the geometry.

use std::path::{Path, PathBuf};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;

use crate::error::Result;
use crate::io::output::{write_atomic, OutputDir};
use crate::pipeline::wall_model::{self, NoiseModel};
use crate::pipeline::{reconstruct, BackgroundChoice, ReconstructOptions};
use crate::sim::camera::WallCamera;
use crate::rig::emitter::EmitterProfile;
use crate::rig::{Occluder, Rig};
use crate::session::emitter_fit::{self, CellSums};
use crate::solve::NoiseSpec;
use crate::transport::{self, Transport};
use crate::views::ReferenceViews;

/// Observation PSNR of every case, dB.
pub const OBS_PSNR_DB: f64 = 30.0;
/// Real components K of every reconstruction.
pub const COMPONENTS: usize = 600;

/// One row of the table.
#[derive(Debug, Clone, Serialize)]
pub struct MismatchRow {
    /// Short name.
    pub name: String,
    /// What differs between the set-up and the rig file.
    pub mismatch: String,
    /// What wins it back ("none" when nothing does yet).
    pub mitigation: String,
    /// View PSNR with the true model, dB.
    pub matched_db: f64,
    /// View PSNR with the rig file's model, unmitigated, dB.
    pub mismatched_db: f64,
    /// View PSNR with the mitigation, dB (None without one).
    pub mitigated_db: Option<f64>,
    /// Fraction of the loss (matched - mismatched) the mitigation wins back.
    pub recovered_fraction: Option<f64>,
}

/// The view PSNR (montage mean) of a reconstruction with `opts` on `transport`.
fn psnr(transport: &Transport, observation: &[Vec<f64>], truth: &ReferenceViews, opts: &ReconstructOptions) -> Result<f64> {
    psnr_and_level(transport, observation, truth, opts).map(|(p, _)| p)
}

/// `psnr`, and the regularisation level (relative) the reconstruction chose.
fn psnr_and_level(transport: &Transport, observation: &[Vec<f64>], truth: &ReferenceViews, opts: &ReconstructOptions) -> Result<(f64, f64)> {
    let rec = reconstruct(transport, observation, opts, &|_| {})?;
    let v = truth.psnr_db(&rec.lightfield);
    Ok((v.iter().sum::<f64>() / v.len() as f64, rec.solution.lambda_relative))
}

fn row(name: &str, mismatch: &str, mitigation: &str, matched: f64, mismatched: f64, mitigated: Option<f64>) -> MismatchRow {
    let loss = matched - mismatched;
    MismatchRow {
        name: name.into(),
        mismatch: mismatch.into(),
        mitigation: mitigation.into(),
        matched_db: matched,
        mismatched_db: mismatched,
        mitigated_db: mitigated,
        recovered_fraction: mitigated.map(|m| if loss > 0.0 { (m - mismatched) / loss } else { 1.0 }),
    }
}

/// The emitter profile and gains measured from simulated impulse frames of the true rig: its
/// transfer's columns with `noise` relative Gaussian noise, against the rig file's geometry.
fn measured_emitter(truth: &Transport, model: &Rig, noise: f64, seed: u64) -> Result<Option<emitter_fit::EmitterFit>> {
    let lambert = Transport::from_visibility(&Rig { emitter: None, emitter_directivity: 0.0, ..model.clone() }, &vec![1.0; truth.weights.len()])?;
    let (wall, scene, m) = (truth.wall, truth.scene, truth.n_scene());
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let gauss = Normal::new(0.0, noise).expect("a finite noise level");
    let sums: Vec<CellSums> = (0..m)
        .map(|cell| {
            let response: Vec<f64> = (0..wall.len()).map(|n| truth.weights[n * m + cell] as f64 * (1.0 + gauss.sample(&mut rng))).collect();
            let g: Vec<f64> = (0..wall.len()).map(|n| lambert.weights[n * m + cell] as f64).collect();
            let interior = emitter_fit::interior(&wall, |n| truth.weights[n * m + cell] > 0.0);
            CellSums::of(&wall, scene.center(cell % scene.nx, cell / scene.nx), model.distance, &response, &g, interior, None)
        })
        .collect();
    Ok(emitter_fit::fit(&sums))
}

/// Runs every case (progress: one line each).
pub fn cases(progress: &dyn Fn(&str)) -> Result<Vec<MismatchRow>> {
    let rig = super::demo::demo_rig()?;
    let scene = super::demo::demo_scene()?;
    let defaults = ReconstructOptions::new(COMPONENTS, rig.depth_range, NoiseSpec::Auto, 2.0);
    let plain = ReconstructOptions { background: BackgroundChoice::None, ..defaults.clone() };
    let mut rows = Vec::new();

    // Ambient light.
    let s = super::simulate::simulate_in_memory(&rig, &scene, OBS_PSNR_DB, 1, &|_| {})?;
    let truth = ReferenceViews::montage_of(&s.truth);
    let wall = s.transport.wall;
    let lit: Vec<Vec<f64>> = s.observation.noisy.iter().map(|y| {
        let mean = y.iter().sum::<f64>() / y.len() as f64;
        (0..y.len()).map(|n| y[n] + mean * (0.2 + 0.1 * ((n % wall.nx) as f64 / wall.nx as f64 - 0.5))).collect()
    }).collect();
    let matched = psnr(&s.transport, &s.observation.noisy, &truth, &defaults)?;
    let mismatched = psnr(&s.transport, &lit, &truth, &plain)?;
    let mitigated = psnr(&s.transport, &lit, &truth, &defaults)?;
    rows.push(row("ambient", "ambient light: 20 % of the mean + a 10 % gradient, per channel", "background estimated with the scene (--background auto)", matched, mismatched, Some(mitigated)));
    progress(&format!("ambient: matched {matched:.2} dB, unmitigated {mismatched:.2}, mitigated {mitigated:.2}"));

    // A directional display the rig file calls Lambertian.
    let directed = Rig { emitter: Some(EmitterProfile { exponent_x: 1.0, exponent_y: 18.0, table: None }), ..rig.clone() };
    let s = super::simulate::simulate_in_memory(&directed, &scene, OBS_PSNR_DB, 2, &|_| {})?;
    let truth = ReferenceViews::montage_of(&s.truth);
    let model = transport::compute(&rig)?;
    let matched = psnr(&s.transport, &s.observation.noisy, &truth, &defaults)?;
    let mismatched = psnr(&model, &s.observation.noisy, &truth, &defaults)?;
    let fit = measured_emitter(&s.transport, &rig, 0.02, 3)?;
    let mitigated = match &fit {
        Some(f) => {
            let geometry = Transport::from_visibility(&rig, &vec![1.0; model.weights.len()])?;
            let visibility: Vec<f64> = model.weights.iter().zip(&geometry.weights).map(|(w, g)| if *g > 0.0 { (*w / *g) as f64 } else { 0.0 }).collect();
            let measured = super::calibrate::measured_transport(&rig, &visibility, Some(f))?;
            Some(psnr(&measured, &s.observation.noisy, &truth, &defaults)?)
        }
        None => None,
    };
    let what = fit.as_ref().map_or("the emitter fit from impulse frames (it failed)".to_string(), |f| format!("emitter profile measured from impulse frames (cos^{:.2} x, cos^{:.2} y)", f.profile.exponent_x, f.profile.exponent_y));
    rows.push(row("emitter", "display cos^1 along x, cos^18 along y; rig file Lambertian", &what, matched, mismatched, mitigated));
    progress(&format!("emitter: matched {matched:.2} dB, unmitigated {mismatched:.2}, mitigated {:.2}", mitigated.unwrap_or(f64::NAN)));

    // The same display fitted from the capture alone (no impulse frames).
    let fit = crate::fit::emitter::fit_emitter(&rig, &s.observation.noisy, crate::fit::FIT_COMPONENTS, defaults.background, &|_| {})?;
    let fitted = Rig { emitter: Some(fit.profile(&rig)), ..rig.clone() };
    let from_capture = psnr(&transport::compute(&fitted)?, &s.observation.noisy, &truth, &defaults)?;
    let what = format!("emitter profile fitted to the capture alone (reconstruct --fit-emitter): cos^{:.2} x, cos^{:.2} y", fit.exponent_x, fit.exponent_y);
    rows.push(row("emitter (capture)", "display cos^1 along x, cos^18 along y; rig file Lambertian; no impulse frames", &what, matched, mismatched, Some(from_capture)));
    progress(&format!("emitter (capture): mitigated {from_capture:.2} dB"));

    rows.push(regularisation_row(&rig, &directed, &scene, &plain)?);
    progress(&format!("regularisation: {}", brief(rows.last().expect("a row"))));

    // The occluder 1 cm off.
    let mut moved = rig.clone();
    for occ in &mut moved.occluders {
        if let Occluder::Plant(p) = occ {
            p.center[0] += 0.3937;
        }
    }
    let s = super::simulate::simulate_in_memory(&moved, &scene, OBS_PSNR_DB, 4, &|_| {})?;
    let truth = ReferenceViews::montage_of(&s.truth);
    let matched = psnr(&s.transport, &s.observation.noisy, &truth, &defaults)?;
    let mismatched = psnr(&transport::compute(&rig)?, &s.observation.noisy, &truth, &defaults)?;
    let fitted = crate::fit::fit_pose(&rig, &s.observation.noisy, &crate::fit::PoseFitOptions::for_rig(&rig, false), &|_| {})?;
    let mitigated = psnr(&transport::compute(&rig.with_extra_pose(&fitted.pose()))?, &s.observation.noisy, &truth, &defaults)?;
    let t = fitted.translate;
    let what = format!("pose fitted to the capture (fit-occluder): [{:+.3}, {:+.3}, {:+.3}] in against [+0.394, 0, 0]", t[0], t[1], t[2]);
    rows.push(row("pose", "occluder 1 cm (0.39 in) off laterally", &what, matched, mismatched, Some(mitigated)));
    progress(&format!("pose: matched {matched:.2} dB, unmitigated {mismatched:.2}, fitted {mitigated:.2} ({what})"));

    rows.push(wall_gain_row(&rig, &scene, &defaults)?);
    progress(&format!("wall gain: {}", brief(rows.last().expect("a row"))));
    rows.push(photon_noise_row(&rig, &scene, &plain)?);
    progress(&format!("photon noise: {}", brief(rows.last().expect("a row"))));
    rows.push(blur_row(&rig, &scene, &defaults)?);
    progress(&format!("blur: {}", brief(rows.last().expect("a row"))));
    rows.push(cell_area_row(&rig, &scene, &defaults)?);
    progress(&format!("LCD cell area: {}", brief(rows.last().expect("a row"))));
    Ok(rows)
}

/// A row's three figures in one line.
fn brief(r: &MismatchRow) -> String {
    format!("matched {:.2} dB, unmitigated {:.2}, mitigated {:.2}", r.matched_db, r.mismatched_db, r.mitigated_db.unwrap_or(f64::NAN))
}

/// The view PSNR (montage mean) at the best regularisation level in hindsight, and that level
/// (relative): half-decades from 1e-7 to 1e2, then quarter-decades beside the best.
fn best_level_in_hindsight(transport: &Transport, observation: &[Vec<f64>], truth: &ReferenceViews, opts: &ReconstructOptions) -> Result<(f64, f64)> {
    let at = |exponent: f64| -> Result<(f64, f64)> {
        let lambda = 10f64.powf(exponent);
        Ok((psnr(transport, observation, truth, &ReconstructOptions { noise: NoiseSpec::Lambda(lambda), ..opts.clone() })?, lambda))
    };
    let mut best = (f64::NEG_INFINITY, f64::NAN);
    for i in -14..=4 {
        let p = at(i as f64 / 2.0)?;
        if p.0 > best.0 {
            best = p;
        }
    }
    for step in [-0.25, 0.25] {
        let p = at(best.1.log10() + step)?;
        if p.0 > best.0 {
            best = p;
        }
    }
    Ok(best)
}

/// The noise level under model error: a 50 dB capture through a camera blurring 1 wall cell
/// from a cos^1 x cos^18 display, both left out of the model, so its misfit is mostly model
/// error (as on a real, well-averaged photo); the evidence's level against block
/// cross-validation's, and the best level in hindsight as the reference.
fn regularisation_row(rig: &Rig, directed: &Rig, scene: &crate::sim::Scene, plain: &ReconstructOptions) -> Result<MismatchRow> {
    let cam = WallCamera { blur_cells: 1.0, ..Default::default() };
    let s = super::simulate::simulate_with_camera(directed, scene, 50.0, 8, &cam, &|_| {})?;
    let truth = ReferenceViews::montage_of(&s.truth);
    let model = transport::compute(rig)?;
    let level = |noise: NoiseSpec| psnr_and_level(&model, &s.observation.noisy, &truth, &ReconstructOptions { noise, ..plain.clone() });
    let (by_evidence, evidence_lambda) = level(NoiseSpec::Evidence)?;
    let (by_cv, cv_lambda) = level(NoiseSpec::CrossValidation)?;
    let (best, best_lambda) = best_level_in_hindsight(&model, &s.observation.noisy, &truth, plain)?;
    let what = format!("noise level by block cross-validation (lambda {cv_lambda:.1e}) instead of the marginal likelihood ({evidence_lambda:.1e}); matched = the best level in hindsight ({best_lambda:.1e})");
    Ok(row("regularisation", "50 dB capture whose misfit is model error: camera blur of 1 wall cell and a cos^18 display, both unmodelled", &what, best, by_evidence, Some(by_cv)))
}

/// Albedo texture (10 % RMS) and vignetting (30 % at the corners): matched divides the capture
/// by the true gain, the mitigation by the gain a simulated flat-field frame shows.
fn wall_gain_row(rig: &Rig, scene: &crate::sim::Scene, opts: &ReconstructOptions) -> Result<MismatchRow> {
    let cam = WallCamera { albedo: 0.1, vignetting: 0.3, ..Default::default() };
    let seed = 5;
    let s = super::simulate::simulate_with_camera(rig, scene, OBS_PSNR_DB, seed, &cam, &|_| {})?;
    let truth = ReferenceViews::montage_of(&s.truth);
    let gain = vec![cam.gain(&s.transport.wall, seed); 3];
    let (model, observed) = wall_model::with_flat_field(&s.transport, &s.observation.noisy, &gain);
    let matched = psnr(&model, &observed, &truth, opts)?;
    let mismatched = psnr(&s.transport, &s.observation.noisy, &truth, opts)?;
    let flat = super::simulate::flat_field(&s.transport, &cam, seed);
    let measured = wall_model::flat_field_gain(&s.transport, &flat, "<simulated flat field>")?;
    let (model, observed) = wall_model::with_flat_field(&s.transport, &s.observation.noisy, &measured);
    let mitigated = psnr(&model, &observed, &truth, opts)?;
    Ok(row("wall gain", "wall albedo texture (10 % RMS) and vignetting (30 % at the corners)", "divided by the gain of a flat-field frame (reconstruct --flat-field; simulated at 40 dB)", matched, mismatched, Some(mitigated)))
}

/// Poisson-Gaussian noise (200 photons at the peak, read noise at 40 dB): matched weights the
/// wall cells by the true variances, the mitigation by the variance fitted to the capture.
fn photon_noise_row(rig: &Rig, scene: &crate::sim::Scene, plain: &ReconstructOptions) -> Result<MismatchRow> {
    let cam = WallCamera { peak_photons: Some(200.0), ..Default::default() };
    let s = super::simulate::simulate_with_camera(rig, scene, 40.0, 6, &cam, &|_| {})?;
    let truth = ReferenceViews::montage_of(&s.truth);
    let white = ReconstructOptions { noise_model: NoiseModel::White, ..plain.clone() };
    // True variances: v peak / photons + sigma_read^2.
    let peak = s.observation.clean.iter().flatten().fold(0.0f64, |a, &v| a.max(v));
    let scale: Vec<f64> = (0..s.transport.n_wall())
        .map(|n| {
            let var = s.observation.clean.iter().map(|y| y[n].max(0.0) * peak / 200.0 + s.observation.sigma.powi(2)).sum::<f64>() / 3.0;
            var.powf(-0.5)
        })
        .collect();
    let weighted: Vec<Vec<f64>> = s.observation.noisy.iter().map(|y| y.iter().zip(&scale).map(|(a, b)| a * b).collect()).collect();
    let matched = psnr(&s.transport.scaled_rows(&scale), &weighted, &truth, &white)?;
    let mismatched = psnr(&s.transport, &s.observation.noisy, &truth, &white)?;
    let mitigated = psnr(&s.transport, &s.observation.noisy, &truth, &ReconstructOptions { noise_model: NoiseModel::Auto, ..plain.clone() })?;
    Ok(row("photon noise", "Poisson-Gaussian noise (200 photons at the peak, read noise at 40 dB) fitted as white", "wall cells weighted by the variance a mu + b fitted to the capture (--noise-model auto)", matched, mismatched, Some(mitigated)))
}

/// The camera's blur (1.5 wall cells): matched states it in the rig, the mitigation fits it.
fn blur_row(rig: &Rig, scene: &crate::sim::Scene, opts: &ReconstructOptions) -> Result<MismatchRow> {
    let cells = 1.5;
    let cam = WallCamera { blur_cells: cells, ..Default::default() };
    let s = super::simulate::simulate_with_camera(rig, scene, OBS_PSNR_DB, 7, &cam, &|_| {})?;
    let truth = ReferenceViews::montage_of(&s.truth);
    let blurred = |sigma: f64| transport::compute(&Rig { camera_blur: sigma, ..rig.clone() });
    let matched = psnr(&blurred(cells * s.transport.wall.dx)?, &s.observation.noisy, &truth, opts)?;
    let mismatched = psnr(&s.transport, &s.observation.noisy, &truth, opts)?;
    let fit = crate::fit::blur::fit_camera_blur(rig, &s.observation.noisy, crate::fit::FIT_COMPONENTS, opts.background, &|_| {})?;
    let mitigated = psnr(&blurred(fit.camera_blur)?, &s.observation.noisy, &truth, opts)?;
    let what = format!("blur fitted to the capture (reconstruct --fit-blur): {:.2} wall cells", fit.camera_blur_cells);
    Ok(row("blur", "camera blur of 1.5 wall cells (Gaussian sigma), the rig file sharp", &what, matched, mismatched, Some(mitigated)))
}

/// Sub-samples per axis of the true LCD cells' area (finer than any automatic choice).
const TRUE_CELL_SAMPLES: usize = 6;

/// The LCD cells' area: the display lights each cell's whole area (rendered with 6 x 6 points
/// per cell), the rig file casts shadows from cell centres (`visibility_supersample` 1, the
/// paper's model); mitigation: the sub-sampling a rig without the field gets from its geometry
/// (`Rig::resolved_supersample`).
fn cell_area_row(rig: &Rig, scene: &crate::sim::Scene, opts: &ReconstructOptions) -> Result<MismatchRow> {
    let area = Rig { visibility_supersample: TRUE_CELL_SAMPLES, ..rig.clone() };
    let s = super::simulate::simulate_in_memory(&area, scene, OBS_PSNR_DB, 9, &|_| {})?;
    let truth = ReferenceViews::montage_of(&s.truth);
    let matched = psnr(&s.transport, &s.observation.noisy, &truth, opts)?;
    let centres = Rig { visibility_supersample: 1, ..rig.clone() };
    let mismatched = psnr(&transport::compute(&centres)?, &s.observation.noisy, &truth, opts)?;
    let chosen = rig.resolved_supersample().map_err(|m| crate::error::Error::invalid("<demo rig>", "occluders", m))?;
    let mitigated = psnr(&transport::compute(&Rig { visibility_supersample: chosen, ..rig.clone() })?, &s.observation.noisy, &truth, opts)?;
    let what = format!("LCD cells sub-sampled {chosen} x {chosen}, chosen from the geometry (a rig without visibility_supersample)");
    Ok(row("LCD cell area", "each LCD cell lights its whole area (6 x 6 points), the rig file casts shadows from cell centres", &what, matched, mismatched, Some(mitigated)))
}

/// Runs `check-mismatch` into `out`: prints the table, writes mismatch.json.
pub fn run(out_dir: &Path, force: bool) -> Result<PathBuf> {
    let p = super::progress("check-mismatch");
    let out = OutputDir::create(out_dir, force)?;
    let rows = cases(&p)?;
    println!("{:<18} {:>9} {:>11} {:>10} {:>10}  mitigation", "mismatch", "matched", "mismatched", "mitigated", "won back");
    for r in &rows {
        println!(
            "{:<18} {:>9.2} {:>11.2} {:>10} {:>10}  {}",
            r.name, r.matched_db, r.mismatched_db,
            r.mitigated_db.map_or("-".into(), |v| format!("{v:.2}")),
            r.recovered_fraction.map_or("-".into(), |v| format!("{:.0} %", 100.0 * v)),
            r.mitigation
        );
    }
    write_atomic(&out.file("mismatch.json"), serde_json::to_string_pretty(&rows).expect("rows serialise").as_bytes())?;
    let dir = out.commit()?;
    p(&format!("wrote {}", dir.display()));
    Ok(dir)
}

//! `penumbra check-pose`: how well `fit-occluder` finds a displaced occluder, measured with the
//! simulator. Every trial moves the rig's occluders by a random offset (1 to 2 cm in a random
//! direction, and with `--rotate` up to 5 degrees about each axis), simulates a capture of the
//! demo scene through the moved rig (penumbrae cast from 16 x 16 points per LCD cell, the most
//! the transport takes: converged to about 0.2 %), fits the pose starting from the rig file
//! with its LCD cells sub-sampled as their geometry asks (`Rig::resolved_supersample`), and reconstructs with the
//! fitted and with the true pose. With `--from impulses` the pose is fitted instead to
//! five simulated impulse frames (corner cells and centre; few-impulse calibration), sampled
//! 6 x 6 per LCD cell and per wall cell, at the same PSNR below each frame's peak. Printed as a table and written as `check-pose.json`
//! with the error distribution (median, 90th percentile, largest).

use std::path::PathBuf;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::fit::impulses::{fit_pose_to_impulses, model_columns, ImpulseResponse};
use crate::fit::{self, PoseFitOptions};
use crate::io::output::{write_atomic, OutputDir};
use crate::pipeline::{reconstruct, ReconstructOptions};
use crate::rig::pose::Pose;
use crate::rig::{Occluder, Rig, Units};
use crate::solve::NoiseSpec;
use crate::transport;
use crate::views::ReferenceViews;

/// Arguments of `check-pose`.
#[derive(Debug, Clone)]
pub struct CheckPoseArgs {
    /// "small" (the demo rig) or "paper".
    pub scale: String,
    /// "plant" (the rig's) or "spheres" (a cloud of 12 balls in its place).
    pub occluder: String,
    /// Random offsets tried.
    pub trials: usize,
    /// Observation PSNRs, dB.
    pub obs_psnr_db: Vec<f64>,
    /// Fit (and displace by) rotations too.
    pub rotate: bool,
    /// Seed of the offsets.
    pub seed: u64,
    /// What the pose is fitted to.
    pub from: FitSource,
    /// Output folder.
    pub out: PathBuf,
    /// Replace an existing output folder.
    pub force: bool,
}

/// What a trial fits the pose to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FitSource {
    /// One capture of the demo scene (`fit-occluder`).
    Capture,
    /// Five impulse frames, the scene's corner cells and centre one (few-impulse calibration).
    Impulses,
}

/// Points per axis over the LCD cell and the wall cell of simulated impulse frames: finer than
/// the fit's model (`fit::impulses::SCENE_SAMPLES`, `WALL_SAMPLES`), as a real photo is.
const IMPULSE_TRUTH_SAMPLES: usize = 6;

/// Five impulse frames (corners and centre) of the occluders moved by `truth_pose`, with a gain,
/// an offset and Gaussian noise `obs_psnr_db` below each frame's peak.
pub fn simulated_impulses(rig: &Rig, truth_pose: &Pose, obs_psnr_db: f64, seed: u64) -> Result<Vec<ImpulseResponse>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let cells = super::simulate_session::ImpulseSet::Corners.cells(&rig.scene_grid());
    let columns = model_columns(rig, truth_pose, &cells, (IMPULSE_TRUTH_SAMPLES, IMPULSE_TRUTH_SAMPLES))?;
    Ok(cells
        .into_iter()
        .zip(columns)
        .map(|(cell, clean)| {
            let peak = clean.iter().fold(0.0f64, |a, &b| a.max(b));
            let sigma = peak * 10f64.powf(-obs_psnr_db / 20.0);
            let response = clean.iter().map(|c| 2.0 * c + 1e-3 * peak + 2.0 * sigma * rng.sample::<f64, _>(StandardNormal)).collect();
            ImpulseResponse { cell, response, valid: vec![true; clean.len()] }
        })
        .collect())
}

/// One trial.
#[derive(Debug, Clone, Serialize)]
pub struct PoseTrial {
    /// Observation PSNR, dB.
    pub obs_psnr_db: f64,
    /// The true offset: translation (rig units) and rotation (degrees).
    pub true_pose: Pose,
    /// The fitted one.
    pub fitted_pose: Pose,
    /// Distance between them, millimetres.
    pub translation_error_mm: f64,
    /// Largest angle difference, degrees.
    pub rotation_error_deg: f64,
    /// View PSNR with the fitted pose, dB.
    pub fitted_psnr_db: f64,
    /// View PSNR with the true pose, dB.
    pub true_psnr_db: f64,
    /// View PSNR with the rig file's pose, dB.
    pub unfitted_psnr_db: f64,
    /// The fit's own standard deviation of the translation, millimetres: the root sum of squares
    /// of its three `sigma`s (None where an axis's curve was not convex), to set beside the
    /// error.
    pub sigma_mm: Option<f64>,
    /// Seconds of the fit, and poses it scored.
    pub fit_seconds: f64,
    /// Poses scored.
    pub evaluations: usize,
    /// How much better the fitted pose scores than the rig file's (the score at the stated pose
    /// less the optimum's, the score's units: -2 ln L up to a constant); None for impulse fits.
    pub score_gain: Option<f64>,
    /// The residual's N / N_eff at the optimum (`fit::residual`). `score_gain` counts every
    /// wall cell as independent; divided by this it is the gain corrected for the residual's
    /// correlation between neighbouring cells.
    pub variance_inflation: Option<f64>,
}

/// The distribution of one figure over the trials.
#[derive(Debug, Clone, Serialize)]
pub struct Spread {
    /// Median.
    pub median: f64,
    /// 90th percentile.
    pub p90: f64,
    /// Largest.
    pub max: f64,
}

impl Spread {
    fn of(mut v: Vec<f64>) -> Spread {
        v.sort_by(f64::total_cmp);
        let at = |q: f64| v.get(((v.len() as f64 - 1.0) * q).round() as usize).copied().unwrap_or(f64::NAN);
        Spread { median: at(0.5), p90: at(0.9), max: v.last().copied().unwrap_or(f64::NAN) }
    }
}

/// What `check-pose` writes.
#[derive(Debug, Clone, Serialize)]
pub struct CheckPoseReport {
    /// Rig, occluder, whether rotations were fitted.
    pub case: String,
    /// Every trial.
    pub trials: Vec<PoseTrial>,
    /// Translation error, mm.
    pub translation_error_mm: Spread,
    /// Rotation error, degrees.
    pub rotation_error_deg: Spread,
    /// True-pose PSNR minus fitted-pose PSNR, dB.
    pub psnr_loss_db: Spread,
    /// Fit seconds.
    pub fit_seconds: Spread,
}

/// Millimetres per rig unit.
pub(crate) fn mm_per_unit(units: Units) -> f64 {
    match units {
        Units::Inches => 25.4,
        Units::Metres => 1000.0,
    }
}

/// Components K of a trial's reconstructions: 600 at the small scale, 2000 at the paper's.
pub(crate) fn trial_components(small: bool) -> usize {
    if small { 600 } else { 2000 }
}

/// The rig of a scale, with the occluder asked for.
pub fn rig_of(scale: &str, occluder: &str) -> Result<Rig> {
    let mut rig = match scale {
        "small" => super::demo::demo_rig()?,
        "paper" => super::demo::paper_rig()?,
        _ => return Err(Error::invalid("<command line>", "--scale", format!("expected small or paper, got {scale:?}"))),
    };
    match occluder {
        "plant" => {}
        "spheres" => {
            let d = rig.distance;
            rig.occluders = vec![Occluder::SphereCloud { count: 12, radius: 0.04 * d, min: [-0.12 * d, -0.08 * d, 0.4 * d], max: [0.12 * d, 0.08 * d, 0.6 * d], seed: 3 }];
        }
        _ => return Err(Error::invalid("<command line>", "--occluder", format!("expected plant or spheres, got {occluder:?}"))),
    }
    Ok(rig)
}

/// The view PSNR of the default reconstruction of `observation` through `rig`.
fn psnr(rig: &Rig, observation: &[Vec<f64>], truth: &ReferenceViews, components: usize) -> Result<f64> {
    let t = transport::compute(rig)?;
    let rec = reconstruct(&t, observation, &ReconstructOptions::new(components, rig.depth_range, NoiseSpec::Auto, 2.0), &|_| {})?;
    let v = truth.psnr_db(&rec.lightfield);
    Ok(v.iter().sum::<f64>() / v.len() as f64)
}

/// Sub-samples per LCD-cell axis a trial's capture casts its penumbrae from: the most the
/// transport takes, standing for a real display's whole cells. Measured on the small rig (two
/// squares, noise-free): the capture from 4 x 4, 8 x 8 and 12 x 12 points differs from the one
/// from 16 x 16 by 1.04 %, 0.37 % and 0.22 % RMS. Until session 27 the capture took twice the
/// model's points (8 x 8 against the small rig's 4 x 4), a sampling error of its own that a
/// real display does not have (on the same twenty offsets and noise the fitted poses' median
/// error 3.62 mm then, 3.10 mm now; docs/pose.md).
const CAPTURE_SUPERSAMPLE: usize = crate::rig::MAX_SUPERSAMPLE;

/// Runs one trial with the offset `truth_pose`.
pub fn trial(rig: &Rig, truth_pose: &Pose, obs_psnr_db: f64, rotate: bool, from: FitSource, seed: u64, components: usize, progress: &dyn Fn(&str)) -> Result<PoseTrial> {
    let scene = super::demo::demo_scene()?;
    // The model: the rig with its LCD cells sub-sampled as their geometry asks (what a rig file
    // that leaves visibility_supersample out gets); the capture: the moved occluder, its
    // penumbrae cast from the most points per axis the transport takes (CAPTURE_SUPERSAMPLE),
    // as a real display's whole cells cast them.
    let resolved = rig.resolved_supersample().map_err(|m| Error::invalid("<check-pose rig>", "occluders", m))?;
    let rig = &Rig { visibility_supersample: rig.visibility_supersample.max(resolved), ..rig.clone() };
    let moved = Rig { visibility_supersample: CAPTURE_SUPERSAMPLE, ..rig.with_extra_pose(truth_pose) };
    let s = super::simulate::simulate_in_memory(&moved, &scene, obs_psnr_db, seed, &|_| {})?;
    let truth = ReferenceViews::montage_of(&s.truth);
    let y = &s.observation.noisy;
    let opts = PoseFitOptions::for_rig(rig, rotate);
    let (f, fit_seconds, evaluations, sigma, score_gain, variance_inflation) = match from {
        FitSource::Capture => {
            let fitted = fit::fit_pose(rig, y, &opts, progress)?;
            let inflation = fitted.residual_correlation.as_ref().map(|c| c.variance_inflation);
            (fitted.pose(), fitted.seconds, fitted.evaluations, fitted.sigma, Some(fitted.start_score - fitted.score).filter(|g| g.is_finite()), inflation)
        }
        FitSource::Impulses => {
            let frames = simulated_impulses(rig, truth_pose, obs_psnr_db, seed ^ 0x5EED)?;
            let fitted = fit_pose_to_impulses(rig, &frames, &opts, progress)?;
            (fitted.pose(), fitted.seconds, fitted.evaluations, fitted.sigma, None, None)
        }
    };
    let mm = mm_per_unit(rig.units);
    let sigma_mm = sigma.iter().take(3).try_fold(0.0, |acc, s| s.map(|v| acc + v * v)).map(|v: f64| v.sqrt() * mm);
    let translation_error_mm = (0..3).map(|i| (f.translate[i] - truth_pose.translate[i]).powi(2)).sum::<f64>().sqrt() * mm;
    let rotation_error_deg = (0..3).map(|i| (f.rotate_deg[i] - truth_pose.rotate_deg[i]).abs()).fold(0.0, f64::max);
    Ok(PoseTrial {
        obs_psnr_db,
        true_pose: *truth_pose,
        fitted_pose: f,
        translation_error_mm,
        rotation_error_deg,
        fitted_psnr_db: psnr(&rig.with_extra_pose(&f), y, &truth, components)?,
        true_psnr_db: psnr(&rig.with_extra_pose(truth_pose), y, &truth, components)?,
        unfitted_psnr_db: psnr(rig, y, &truth, components)?,
        sigma_mm,
        fit_seconds,
        evaluations,
        score_gain,
        variance_inflation,
    })
}

/// A random offset: 1 to 2 cm in a random direction, and up to 5 degrees about each axis.
pub fn random_offset(rng: &mut ChaCha8Rng, units: Units, rotate: bool) -> Pose {
    let cm = 10.0 / mm_per_unit(units);
    let dir: [f64; 3] = loop {
        let v: [f64; 3] = std::array::from_fn(|_| 2.0 * rng.random::<f64>() - 1.0);
        let n = v.iter().map(|a| a * a).sum::<f64>().sqrt();
        if n > 0.1 && n <= 1.0 {
            break v.map(|a| a / n);
        }
    };
    let r = cm * (1.0 + rng.random::<f64>());
    let rotate_deg = if rotate { std::array::from_fn(|_| 10.0 * rng.random::<f64>() - 5.0) } else { [0.0; 3] };
    Pose { translate: dir.map(|a| a * r), rotate_deg }
}

/// Runs `check-pose`.
pub fn run(args: &CheckPoseArgs) -> Result<PathBuf> {
    let p = super::progress("check-pose");
    let rig = rig_of(&args.scale, &args.occluder)?;
    if args.trials == 0 {
        return Err(Error::invalid("<command line>", "--trials", "need at least one trial"));
    }
    let out = OutputDir::create(&args.out, args.force)?;
    let components = trial_components(args.scale == "small");
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
    let mut trials = Vec::new();
    println!("{:>6} {:>28} {:>10} {:>9} {:>9} {:>9} {:>9} {:>9} {:>7}", "obs dB", "true offset (mm)", "err mm", "sigma mm", "err deg", "fitted", "true", "unfitted", "fit s");
    for k in 0..args.trials {
        for &db in &args.obs_psnr_db {
            let pose = random_offset(&mut rng, rig.units, args.rotate);
            let t = trial(&rig, &pose, db, args.rotate, args.from, args.seed * 1000 + k as u64, components, &p)?;
            let mm = mm_per_unit(rig.units);
            println!(
                "{:>6.0} {:>28} {:>10.2} {:>9} {:>9.2} {:>9.2} {:>9.2} {:>9.2} {:>7.1}",
                db, format!("[{:+.1}, {:+.1}, {:+.1}]", pose.translate[0] * mm, pose.translate[1] * mm, pose.translate[2] * mm),
                t.translation_error_mm, t.sigma_mm.map_or("-".to_string(), |v| format!("{v:.2}")), t.rotation_error_deg, t.fitted_psnr_db, t.true_psnr_db, t.unfitted_psnr_db, t.fit_seconds
            );
            trials.push(t);
        }
    }
    let report = CheckPoseReport {
        case: format!("{} rig, {} occluder, fitted to {}{}", args.scale, args.occluder, match args.from { FitSource::Capture => "a capture", FitSource::Impulses => "five impulse frames" }, if args.rotate { ", rotations fitted" } else { "" }),
        translation_error_mm: Spread::of(trials.iter().map(|t| t.translation_error_mm).collect()),
        rotation_error_deg: Spread::of(trials.iter().map(|t| t.rotation_error_deg).collect()),
        psnr_loss_db: Spread::of(trials.iter().map(|t| t.true_psnr_db - t.fitted_psnr_db).collect()),
        fit_seconds: Spread::of(trials.iter().map(|t| t.fit_seconds).collect()),
        trials,
    };
    let s = |x: &Spread| format!("median {:.2}, 90 % {:.2}, max {:.2}", x.median, x.p90, x.max);
    println!("translation error mm: {}", s(&report.translation_error_mm));
    println!("rotation error deg:   {}", s(&report.rotation_error_deg));
    println!("PSNR loss dB:         {}", s(&report.psnr_loss_db));
    println!("fit seconds:          {}", s(&report.fit_seconds));
    write_atomic(&out.file("check-pose.json"), serde_json::to_string_pretty(&report).expect("report serialises").as_bytes())?;
    let dir = out.commit()?;
    p(&format!("wrote {}", dir.display()));
    Ok(dir)
}


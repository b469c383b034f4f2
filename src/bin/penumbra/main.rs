//! The `penumbra` command line: a thin layer over `penumbra::app` that parses arguments, runs one
//! command and turns any error into one line on standard error and a non-zero exit.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Result};
use clap::Parser;
use penumbra::app;
use penumbra::pipeline::{BackgroundChoice, SolverChoice};
use penumbra::solve::cg::CgOptions;
use penumbra::solve::NoiseSpec;

mod cli;
use cli::{Cli, Command};


fn parse_size(s: &str) -> Result<[usize; 2]> {
    match s.split_once(['x', 'X']).map(|(a, b)| (a.parse::<usize>(), b.parse::<usize>())) {
        Some((Ok(w), Ok(h))) => Ok([w, h]),
        _ => bail!("--camera: expected WIDTHxHEIGHT in pixels, e.g. 320x240, got {s:?}"),
    }
}

fn parse_noise(s: &str) -> Result<NoiseSpec> {
    match s {
        "auto" => return Ok(NoiseSpec::Auto),
        "cv" => return Ok(NoiseSpec::CrossValidation),
        "evidence" => return Ok(NoiseSpec::Evidence),
        _ => {}
    }
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(NoiseSpec::Sigma(v)),
        _ => bail!("--noise: expected \"auto\", \"cv\", \"evidence\" or a standard deviation >= 0, got {s:?}"),
    }
}

/// The `--emitter` values: two exponents X,Y >= 0.
fn parse_emitter(v: Option<&[f64]>) -> Result<Option<[f64; 2]>> {
    match v {
        None => Ok(None),
        Some([x, y]) if x.is_finite() && y.is_finite() && *x >= 0.0 && *y >= 0.0 => Ok(Some([*x, *y])),
        Some(v) => bail!("--emitter: expected two exponents X,Y >= 0 (e.g. 1,18), got {v:?}"),
    }
}

/// The `--pose-error` values: X,Y,Z or X,Y,Z,RX,RY,RZ.
fn parse_pose_error(v: Option<&[f64]>) -> Result<Option<penumbra::rig::pose::Pose>> {
    match v {
        None => Ok(None),
        Some(v) if (v.len() == 3 || v.len() == 6) && v.iter().all(|x| x.is_finite()) => Ok(Some(penumbra::rig::pose::Pose::from_params(v))),
        Some(v) => bail!("--pose-error: expected X,Y,Z or X,Y,Z,RX,RY,RZ (finite numbers), got {v:?}"),
    }
}


/// The `--noise-model` value (clap has checked it is one of the three).
fn parse_noise_model(s: &str) -> penumbra::pipeline::wall_model::NoiseModel {
    use penumbra::pipeline::wall_model::NoiseModel;
    match s {
        "white" => NoiseModel::White,
        "poisson-gaussian" => NoiseModel::PoissonGaussian,
        _ => NoiseModel::Auto,
    }
}

fn parse_background(s: &str) -> Result<BackgroundChoice> {
    match s {
        "auto" => Ok(BackgroundChoice::Auto),
        "none" => Ok(BackgroundChoice::None),
        _ => match s.parse::<usize>() {
            Ok(d) if d <= penumbra::solve::background::MAX_ORDER => Ok(BackgroundChoice::Degree(d)),
            _ => bail!("--background: expected \"auto\", \"none\" or a polynomial degree 0 to {}, got {s:?}", penumbra::solve::background::MAX_ORDER),
        },
    }
}

fn parse_components(s: &str) -> Result<usize> {
    match s {
        "all" => Ok(usize::MAX),
        _ => match s.parse::<usize>() {
            Ok(k) if k >= 1 => Ok(k),
            _ => bail!("--components: expected a number of components K >= 1 or \"all\", got {s:?}"),
        },
    }
}

/// `--views`: all, none or wall cells U,V;U,V...
fn parse_views(text: &str) -> Result<penumbra::pipeline::ViewSelection> {
    penumbra::pipeline::ViewSelection::parse(text).map_err(|m| anyhow::anyhow!("--views: {m} (give all, none or wall cells U,V;U,V...)"))
}

fn parse_solver(s: &str) -> SolverChoice {
    match s {
        "dense" => SolverChoice::Dense,
        "cg" => SolverChoice::Iterative,
        _ => SolverChoice::Auto,
    }
}

fn run(cli: Cli) -> Result<PathBuf> {
    match cli.command {
        Command::Demo { out, force } => Ok(app::demo::run(&out, force)?),
        Command::Score { scene, truth, truth_variable, truth_orientation } => {
            app::score::run(&app::score::ScoreArgs { scene, truth, truth_variable, truth_rows_up: truth_orientation == "rig" })?;
            Ok(PathBuf::new())
        }
        Command::Bench { scale, components, tolerances, dense_max, repeats, baseline, pose_fit, out, force } => {
            let scale = app::bench::Scale::parse(&scale).expect("clap checked the scale");
            if let Some(t) = tolerances.iter().flatten().find(|t| !(t.is_finite() && **t > 0.0 && **t < 1.0)) {
                bail!("--tolerances: expected relative residuals between 0 and 1, got {t}");
            }
            if components.iter().flatten().any(|&k| k == 0) {
                bail!("--components: K must be at least 1");
            }
            Ok(app::bench::run(&app::bench::BenchArgs { scale, components, tolerances, dense_max, repeats, baseline, pose_fit, out, force })?)
        }
        Command::BenchRun { config, export } => {
            let cfg: app::bench::RunConfig = serde_json::from_str(&config).map_err(|e| anyhow::anyhow!("bench-run: bad configuration: {e}"))?;
            let record = app::bench::run_one(&cfg, export.as_deref())?;
            println!("{}", serde_json::to_string(&record)?);
            Ok(PathBuf::new())
        }
        Command::Reproduce { scale, textures, out, force } => {
            let scale = app::reproduce::Scale::parse(&scale).expect("clap checked the scale");
            Ok(app::reproduce::run(&app::reproduce::ReproduceArgs { scale, textures, out, force })?)
        }
        Command::CheckMismatch { out, force } => Ok(app::mismatch::run(&out, force)?),
        Command::CheckPose { scale, occluder, trials, obs_psnr, rotate, seed, from, out, force } => {
            let from = if from == "impulses" { app::check_pose::FitSource::Impulses } else { app::check_pose::FitSource::Capture };
            if let Some(v) = obs_psnr.iter().find(|v| !(v.is_finite() || **v == f64::INFINITY)) {
                bail!("--obs-psnr: expected numbers of dB, got {v}");
            }
            Ok(app::check_pose::run(&app::check_pose::CheckPoseArgs { scale, occluder, trials, obs_psnr_db: obs_psnr, rotate, seed, from, out, force })?)
        }
        Command::FitOccluder { rig, observation, format, fit, depth_range, background, out, force } => {
            let format = format.format()?;
            let depth_range = match depth_range.as_deref() {
                None => None,
                Some([a0, a1]) => Some(app::reconstruct::check_depth_range([*a0, *a1])?),
                Some(v) => bail!("--depth-range: expected two numbers a0,a1, got {} values", v.len()),
            };
            let fit = fit.choice(depth_range, parse_background(&background)?)?;
            Ok(app::fit_occluder::run(&app::fit_occluder::FitOccluderArgs { rig, observation, format, fit, out, force })?)
        }
        Command::CheckStability { out, force } => {
            penumbra::stability::run(&out, force)?;
            Ok(out)
        }
        Command::Simulate { rig, scene, obs_psnr, seed, camera, emitter, pose_error, views, out, force } => {
            if obs_psnr.is_nan() || obs_psnr == f64::NEG_INFINITY {
                bail!("--obs-psnr: expected a number of dB, or inf for no noise");
            }
            let emitter = parse_emitter(emitter.as_deref())?;
            let pose_error = parse_pose_error(pose_error.as_deref())?;
            let camera = camera.camera()?;
            Ok(app::simulate::run(&app::simulate::SimulateArgs { rig, scene, obs_psnr_db: obs_psnr, seed, camera, emitter, pose_error, views: parse_views(&views)?, out, force })?)
        }
        Command::Reconstruct { rig, observation, sequence, batch, session, replay, out, components, depth_range, noise, background, gamma, noise_model, flat_field, fit_blur, fit_emitter, format, fit_occluder, prior, no_error_bars, fit, ground_truth, solver, cg_tolerance, cg_max_iterations, cg_leading, views, force } => {
            if !(cg_tolerance.is_finite() && cg_tolerance > 0.0 && cg_tolerance < 1.0) {
                bail!("--cg-tolerance: expected a relative residual between 0 and 1 (e.g. 1e-4), got {cg_tolerance}");
            }
            if cg_max_iterations == 0 {
                bail!("--cg-max-iterations: expected at least 1");
            }
            let cg = CgOptions { tolerance: cg_tolerance, max_iterations: cg_max_iterations, leading: cg_leading };
            let solver = parse_solver(&solver);
            let noise = parse_noise(&noise)?;
            let background = parse_background(&background)?;
            let components = parse_components(&components)?;
            let format = format.format()?;
            if !(gamma.is_finite() && (0.0..=8.0).contains(&gamma)) {
                bail!("--gamma: expected an exponent between 0 and 8 (natural images: about 2)");
            }
            let depth_range = match depth_range.as_deref() {
                None => None,
                Some([a0, a1]) => Some([*a0, *a1]),
                Some(v) => bail!("--depth-range: expected two numbers a0,a1, got {} values", v.len()),
            };
            let noise_model = parse_noise_model(&noise_model);
            let Some(prior) = penumbra::pipeline::edge_prior::PriorChoice::from_flag(&prior) else { bail!("--prior: expected gaussian, nonneg or tv, got {prior:?}") };
            let solve = app::reconstruct::SolveArgs { components, depth_range, noise, background, gamma, ground_truth, solver, cg, noise_model, error_bars: !no_error_bars, views: parse_views(&views)?, prior };
            if let Some(session) = session {
                let args = app::session_reconstruct::SessionReconstructArgs { session, replay, out, solve, force };
                return Ok(app::session_reconstruct::run(&args)?);
            }
            if let (Some(rig), Some(frames)) = (&rig, sequence) {
                if batch == 0 {
                    bail!("--batch: expected at least 1 frame");
                }
                let args = app::sequence::SequenceArgs { rig: rig.clone(), frames, format, out, solve, batch, force };
                return Ok(app::sequence::run(&args)?);
            }
            let (Some(rig), Some(observation)) = (rig, observation) else { bail!("give --rig and --observation, or --session") };
            if !fit_occluder && (fit.search.is_some() || fit.rotate) {
                bail!("--search and --rotate choose what --fit-occluder searches; add --fit-occluder");
            }
            let fit_occluder = if fit_occluder { Some(fit.choice(depth_range, background)?) } else { None };
            let args = app::reconstruct::ReconstructArgs { rig, observation, format, out, solve, flat_field, fit_blur, fit_emitter, fit_occluder, force };
            Ok(app::reconstruct::run(&args)?)
        }
        Command::SimulateSession { rig, scene, out, raw, camera, seed, wall_supersample, impulses, pose_error, photo, emitter, force } => {
            let photo = photo.camera()?;
            let impulses = if impulses == "corners" { app::simulate_session::ImpulseSet::Corners } else { app::simulate_session::ImpulseSet::All };
            let pose_error = parse_pose_error(pose_error.as_deref())?;
            let format = if raw == "png" { app::simulate_session::FrameFormat::Png } else { app::simulate_session::FrameFormat::Dng };
            let args = app::simulate_session::SimulateSessionArgs { rig, scene, out, format, camera: parse_size(&camera)?, seed, wall_supersample, impulses, pose_error, photo, emitter: parse_emitter(emitter.as_deref())?, force };
            Ok(app::simulate_session::run(&args)?)
        }
        Command::Calibrate(a) => Ok(app::calibrate::run(&a.args())?),
        Command::Capture(a) => Ok(app::capture::run(&a.args())?),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

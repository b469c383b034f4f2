//! The `penumbra` command line: a thin layer over `penumbra::app` that parses arguments, runs one
//! command and turns any error into one line on standard error and a non-zero exit.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Result};
use clap::{Parser, Subcommand};
use penumbra::app;
use penumbra::solve::NoiseSpec;

#[derive(Parser)]
#[command(name = "penumbra", version, about = "Recover the light field of a hidden scene from the shadows a known occluder casts on a wall")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate and reconstruct the paper's two-squares scene behind a plant occluder (built in).
    Demo {
        /// Output folder.
        #[arg(long, default_value = "penumbra-demo")]
        out: PathBuf,
        /// Replace the output folder if it exists.
        #[arg(long)]
        force: bool,
    },
    /// Run the stiff and extreme numerical cases and print a table (stability.json in --out).
    CheckStability {
        /// Output folder.
        #[arg(long, default_value = "penumbra-stability")]
        out: PathBuf,
        /// Replace the output folder if it exists.
        #[arg(long)]
        force: bool,
    },
    /// Render a scene's ground-truth light field and its (noisy) observation through a rig.
    Simulate {
        /// Rig description (JSON).
        #[arg(long)]
        rig: PathBuf,
        /// Scene description (JSON).
        #[arg(long)]
        scene: PathBuf,
        /// Observation PSNR in dB, 20 log10((max - min) / s); "inf" for no noise.
        #[arg(long = "obs-psnr", default_value = "20")]
        obs_psnr: f64,
        /// Noise seed.
        #[arg(long, default_value = "1")]
        seed: u64,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Replace the output folder if it exists.
        #[arg(long)]
        force: bool,
    },
    /// Reconstruct the light field from an observation (.npy, shape (Nv, Nu[, 3])).
    Reconstruct {
        /// Rig description (JSON).
        #[arg(long)]
        rig: PathBuf,
        /// Observation (.npy).
        #[arg(long)]
        observation: PathBuf,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Real unknowns K (the K highest-variance components).
        #[arg(long, default_value_t = app::reconstruct::DEFAULT_COMPONENTS)]
        components: usize,
        /// Depth range a0,a1 of the prior (a0 = a1: one known depth, a 2-D reconstruction).
        #[arg(long = "depth-range", value_delimiter = ',', allow_hyphen_values = true)]
        depth_range: Option<Vec<f64>>,
        /// Noise standard deviation in observation units, or "auto" to estimate it.
        #[arg(long, default_value = "auto")]
        noise: String,
        /// Texture exponent gamma of the prior (power ~ 1/f^gamma).
        #[arg(long, default_value = "2")]
        gamma: f64,
        /// Ground-truth light field (.npy, (Nv, Nu, My, Mx, C)) for the view PSNR.
        #[arg(long = "ground-truth")]
        ground_truth: Option<PathBuf>,
        /// Replace the output folder if it exists.
        #[arg(long)]
        force: bool,
    },
}

fn parse_noise(s: &str) -> Result<NoiseSpec> {
    if s == "auto" {
        return Ok(NoiseSpec::Auto);
    }
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(NoiseSpec::Sigma(v)),
        _ => bail!("--noise: expected \"auto\" or a standard deviation >= 0, got {s:?}"),
    }
}

fn run(cli: Cli) -> Result<PathBuf> {
    match cli.command {
        Command::Demo { out, force } => Ok(app::demo::run(&out, force)?),
        Command::CheckStability { out, force } => {
            penumbra::stability::run(&out, force)?;
            Ok(out)
        }
        Command::Simulate { rig, scene, obs_psnr, seed, out, force } => {
            if obs_psnr.is_nan() || obs_psnr == f64::NEG_INFINITY {
                bail!("--obs-psnr: expected a number of dB, or inf for no noise");
            }
            Ok(app::simulate::run(&app::simulate::SimulateArgs { rig, scene, obs_psnr_db: obs_psnr, seed, out, force })?)
        }
        Command::Reconstruct { rig, observation, out, components, depth_range, noise, gamma, ground_truth, force } => {
            let noise = parse_noise(&noise)?;
            if components == 0 {
                bail!("--components: K must be at least 1");
            }
            if !(gamma.is_finite() && (0.0..=8.0).contains(&gamma)) {
                bail!("--gamma: expected an exponent between 0 and 8 (natural images: about 2)");
            }
            let depth_range = match depth_range.as_deref() {
                None => None,
                Some([a0, a1]) => Some([*a0, *a1]),
                Some(v) => bail!("--depth-range: expected two numbers a0,a1, got {} values", v.len()),
            };
            let args = app::reconstruct::ReconstructArgs { rig, observation, out, components, depth_range, noise, gamma, ground_truth, force };
            Ok(app::reconstruct::run(&args)?)
        }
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

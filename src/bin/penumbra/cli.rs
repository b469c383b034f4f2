//! The command line's definitions: every command and its flags, as clap derives them, with the
//! checks of flag values that need more than clap's parsers.

use std::path::PathBuf;

use anyhow::{bail, Result};
use clap::{Parser, Subcommand};
use penumbra::app;
use penumbra::pipeline::BackgroundChoice;
use penumbra::solve::cg::CgOptions;

#[derive(Parser)]
#[command(name = "penumbra", version, about = "Recover the light field of a hidden scene from the shadows a known occluder casts on a wall")]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub(crate) command: Command,
}

/// The arguments `calibrate` and `capture` share.
#[derive(clap::Args)]
pub(crate) struct SessionRun {
    /// Session manifest (session.json or its folder).
    #[arg(long)]
    pub(crate) session: PathBuf,
    /// Working folder: frames, journal and products.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Replay this recorded session folder instead of driving the devices.
    #[arg(long)]
    pub(crate) replay: Option<PathBuf>,
    /// Discard an existing working folder and start over.
    #[arg(long)]
    pub(crate) force: bool,
}

impl SessionRun {
    pub(crate) fn args(self) -> app::SessionRunArgs {
        app::SessionRunArgs { session: self.session, out: self.out, replay: self.replay, force: self.force }
    }
}

/// What a pose fit searches (`fit-occluder`, `reconstruct --fit-occluder`).
#[derive(clap::Args)]
pub(crate) struct FitFlags {
    /// Half-widths X,Y,Z (or one for all) of the coarse search grid, rig units (default: 5 % of
    /// the wall-to-scene distance).
    #[arg(long, value_delimiter = ',')]
    pub(crate) search: Option<Vec<f64>>,
    /// Fit a rotation about each axis too (+-5 degrees coarse grid).
    #[arg(long)]
    pub(crate) rotate: bool,
    /// What a pose is scored by: "map" (the MAP objective at the cross-validated level) or
    /// "cv" (the block cross-validated held-out error).
    #[arg(long = "pose-score", default_value = "map", value_parser = ["map", "cv"])]
    pub(crate) pose_score: String,
}

impl FitFlags {
    pub(crate) fn choice(&self, depth_range: Option<[f64; 2]>, background: BackgroundChoice) -> Result<app::fit_occluder::FitChoice> {
        let search = match &self.search {
            Some(v) => Some(app::fit_occluder::parse_search(v, std::path::Path::new("<command line>"))?),
            None => None,
        };
        let score = if self.pose_score == "cv" { penumbra::fit::PoseScore::HeldOut } else { penumbra::fit::PoseScore::Map };
        Ok(app::fit_occluder::FitChoice { search, rotate: self.rotate, depth_range, background: Some(background), score: Some(score) })
    }
}

#[derive(Subcommand)]
pub(crate) enum Command {
    /// Simulate and reconstruct the paper's two-squares scene behind a plant occluder (built in).
    Demo {
        /// Output folder.
        #[arg(long, default_value = "penumbra-demo")]
        out: PathBuf,
        /// Replace the output folder if it exists.
        #[arg(long)]
        force: bool,
    },
    /// Regenerate the paper's simulated experiments (Figs. 3/4, 5, 6, 7): report.md with its PNG figures.
    Reproduce {
        /// Problem size: small (the demo's rig, K = 1000, about a minute) or paper (wall 225 x 150, K = 10000).
        #[arg(long, default_value = "small", value_parser = ["small", "paper"])]
        scale: String,
        /// Folder of photos for Fig. 7 (default: ../shared/data/textures; procedural textures when absent).
        #[arg(long)]
        textures: Option<PathBuf>,
        /// Output folder.
        #[arg(long, default_value = "penumbra-reproduce")]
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
    /// What a real rig's departures from its rig file cost, with the simulator: ambient light,
    /// a directional display, the noise level under model error, the occluder's pose; the PSNR
    /// lost and what each mitigation wins back (a table and mismatch.json).
    CheckMismatch {
        /// Output folder.
        #[arg(long, default_value = "penumbra-mismatch")]
        out: PathBuf,
        /// Replace the output folder if it exists.
        #[arg(long)]
        force: bool,
    },
    /// How well fit-occluder finds a displaced occluder, with the simulator: random offsets of
    /// 1-2 cm (and up to 5 degrees with --rotate), the pose error and the PSNR with the fitted
    /// against the true pose (a table and check-pose.json).
    CheckPose {
        /// Rig: small (the demo's) or paper.
        #[arg(long, default_value = "small", value_parser = ["small", "paper"])]
        scale: String,
        /// Occluder: the rig's plant, or a cloud of 12 spheres.
        #[arg(long, default_value = "plant", value_parser = ["plant", "spheres"])]
        occluder: String,
        /// Random offsets per observation PSNR.
        #[arg(long, default_value = "20")]
        trials: usize,
        /// Observation PSNRs in dB.
        #[arg(long = "obs-psnr", value_delimiter = ',', default_value = "20,30")]
        obs_psnr: Vec<f64>,
        /// Displace and fit rotations too.
        #[arg(long)]
        rotate: bool,
        /// Seed of the offsets.
        #[arg(long, default_value = "1")]
        seed: u64,
        /// What the pose is fitted to: capture (one capture of the demo scene, as fit-occluder)
        /// or impulses (five impulse frames, as a few-impulse calibration).
        #[arg(long, default_value = "capture", value_parser = ["capture", "impulses"])]
        from: String,
        /// Output folder.
        #[arg(long, default_value = "penumbra-check-pose")]
        out: PathBuf,
        /// Replace the output folder if it exists.
        #[arg(long)]
        force: bool,
    },
    /// Estimate the rigid pose of the rig's occluders from one capture by block cross-validation
    /// over the wall: fitted-rig.json, pose.json (translation, rotation, score, uncertainty) and
    /// score-curves.png.
    FitOccluder {
        /// Rig description (JSON).
        #[arg(long)]
        rig: PathBuf,
        /// Observation (.npy or .mat).
        #[arg(long)]
        observation: PathBuf,
        #[command(flatten)]
        format: ObservationFlags,
        #[command(flatten)]
        fit: FitFlags,
        /// Depth range a0,a1 of the prior (default: the rig's).
        #[arg(long = "depth-range", value_delimiter = ',', allow_hyphen_values = true)]
        depth_range: Option<Vec<f64>>,
        /// Wall background: "auto", "none" or a degree 0-3 (as for reconstruct).
        #[arg(long, default_value = "auto")]
        background: String,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Replace the output folder if it exists.
        #[arg(long)]
        force: bool,
    },
    /// Error against run time: a sweep of K and solvers on one simulated scene (bench.json, error_vs_time.png).
    Bench {
        /// Problem size: small (the demo's rig), paper (wall 225 x 150, scene 30 x 30), 4x or 8x (refused
        /// where the memory is short, with its estimate).
        #[arg(long, default_value = "small", value_parser = ["small", "paper", "4x", "8x"])]
        scale: String,
        /// K values to sweep (default: the scale's).
        #[arg(long, value_delimiter = ',')]
        components: Option<Vec<usize>>,
        /// Conjugate-gradient tolerances (default: 1e-2,1e-3,1e-4).
        #[arg(long, value_delimiter = ',')]
        tolerances: Option<Vec<f64>>,
        /// Largest K also solved densely (default: the scale's).
        #[arg(long = "dense-max")]
        dense_max: Option<usize>,
        /// Runs per configuration; medians are reported.
        #[arg(long)]
        repeats: Option<usize>,
        /// Also run the NumPy baseline (benches/baseline_numpy.py) on the largest dense K.
        #[arg(long)]
        baseline: bool,
        /// Also time one occluder pose fit (fit-occluder, translation only) to a capture with the
        /// occluder 1 cm off (small: about a minute; paper: several minutes).
        #[arg(long = "pose-fit")]
        pose_fit: bool,
        /// Output folder.
        #[arg(long, default_value = "penumbra-bench")]
        out: PathBuf,
        /// Replace the output folder if it exists.
        #[arg(long)]
        force: bool,
    },
    /// One benchmark run (used by `bench`, which runs each in its own process).
    #[command(hide = true)]
    BenchRun {
        /// The run's configuration (JSON).
        config: String,
        /// Folder to export the problem into for the NumPy baseline.
        export: Option<PathBuf>,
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
        #[command(flatten)]
        camera: CameraFlags,
        /// The display's true emission cos^X along x, cos^Y along y (the rig file's model is
        /// left as it is: a mismatch to reconstruct against).
        #[arg(long, value_delimiter = ',')]
        emitter: Option<Vec<f64>>,
        /// The occluders truly moved by X,Y,Z rig units (and rotated RX,RY,RZ degrees about
        /// their centroid) from where the rig file states them.
        #[arg(long = "pose-error", value_delimiter = ',', allow_hyphen_values = true)]
        pose_error: Option<Vec<f64>>,
        /// Which views of the ground truth are written as arrays: all (lightfield.npy; for a scene
        /// on the scene plane through a rig of depth range 0,0, scene.npy (My, Mx, C) instead),
        /// none (pictures only), or wall cells U,V;U,V... (views.npy, shape (V, My, Mx, C)).
        #[arg(long, default_value = "all")]
        views: String,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Replace the output folder if it exists.
        #[arg(long)]
        force: bool,
    },
    /// Reconstruct the light field from an observation (.npy, shape (Nv, Nu[, 3])), from a
    /// recorded lab session (--session: calibration, capture and solve in one go), or every
    /// capture of a folder (--sequence).
    Reconstruct {
        /// Rig description (JSON).
        #[arg(long, required_unless_present = "session", conflicts_with = "session")]
        rig: Option<PathBuf>,
        /// Observation (.npy).
        #[arg(long, required_unless_present_any = ["session", "sequence"], conflicts_with_all = ["session", "sequence"])]
        observation: Option<PathBuf>,
        /// A folder of captures (.npy or .mat, one observation each, in file-name order): the
        /// first solved in full, the others at its noise level with its factor or search
        /// directions; writes sequence.npy (the centre view per frame), sequence.gif and
        /// sequence.json.
        #[arg(long, conflicts_with_all = ["session", "flat_field", "fit_blur", "fit_emitter", "fit_occluder", "ground_truth"])]
        sequence: Option<PathBuf>,
        /// With --sequence: frames re-solved together (their channels one matrix).
        #[arg(long, requires = "sequence", default_value_t = penumbra::pipeline::sequence::DEFAULT_BATCH)]
        batch: usize,
        /// A session manifest (session.json or its folder) instead of --rig and --observation.
        #[arg(long)]
        session: Option<PathBuf>,
        /// With --session: replay this recorded session folder.
        #[arg(long, requires = "session")]
        replay: Option<PathBuf>,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Real unknowns K (the K highest-variance components), or "all": every component the
        /// grids allow.
        #[arg(long, default_value_t = app::reconstruct::DEFAULT_COMPONENTS.to_string())]
        components: String,
        /// Depth range a0,a1 of the prior (a0 = a1: one known depth, a 2-D reconstruction).
        #[arg(long = "depth-range", value_delimiter = ',', allow_hyphen_values = true)]
        depth_range: Option<Vec<f64>>,
        /// Noise level: "auto" (block cross-validation over the wall where it is affordable on
        /// the dense path, the marginal likelihood otherwise), "cv" (cross-validation; on the
        /// iterative path over its leading 2000 components), "evidence", or a standard
        /// deviation in observation units.
        #[arg(long, default_value = "auto")]
        noise: String,
        /// Wall background estimated with the scene, per channel: "auto" (chosen by block
        /// cross-validation among none and degrees 0-3; where nothing cross-validates, none or a
        /// plane by the information criterion),
        /// "none", or a polynomial degree 0-3.
        #[arg(long, default_value = "auto")]
        background: String,
        /// Texture exponent gamma of the prior (power ~ 1/f^gamma).
        #[arg(long, default_value = "2")]
        gamma: f64,
        /// The wall cells' noise: "auto" (Poisson-Gaussian weights where the capture shows a
        /// clear photon term, white otherwise), "white", or "poisson-gaussian" (variance
        /// a mu + b estimated from the capture, cells weighted by its inverse).
        #[arg(long = "noise-model", default_value = "auto", value_parser = ["auto", "white", "poisson-gaussian"])]
        noise_model: String,
        /// Flat-field frame: the wall photographed with the whole display lit at one level,
        /// background-subtracted, in the observation's format and orientation; the observation
        /// is divided by the wall's gain it shows (albedo texture, vignetting).
        #[arg(long = "flat-field", conflicts_with = "session")]
        flat_field: Option<PathBuf>,
        /// Fit the camera's blur to the observation (a Gaussian, by the held-out error of the
        /// blurred transport) and reconstruct with it; report.json `camera_blur_fit`.
        #[arg(long = "fit-blur", conflicts_with = "session")]
        fit_blur: bool,
        /// Fit the display's angular emission (the exponents of cos^px along x, cos^py along y)
        /// to the observation, by the held-out error of the transport with it, and reconstruct
        /// with it; for captures without impulse frames; report.json `emitter_fit`.
        #[arg(long = "fit-emitter", conflicts_with = "session")]
        fit_emitter: bool,
        #[command(flatten)]
        format: ObservationFlags,
        /// Fit the occluders' pose to the observation first (as fit-occluder; fitted-rig.json
        /// and pose.json are written beside the reconstruction).
        #[arg(long = "fit-occluder", conflicts_with = "session")]
        fit_occluder: bool,
        /// Prior: "gaussian" (the paper's: linear, fast), "nonneg" (the same with the views kept
        /// non-negative, as radiance is; nothing to tune) or "tv" (plus total variation of the
        /// views, weight by the discrepancy principle). With conjugate gradients those two refine
        /// the leading block CG solves exactly (--cg-leading, or the larger one a stiff system
        /// grows to) around the CG solution.
        #[arg(long, default_value = "gaussian", value_parser = ["gaussian", "nonneg", "tv"])]
        prior: String,
        /// Leave out the posterior's error bars (stddev.npy, its picture and report.json's
        /// predicted_psnr_db).
        #[arg(long = "no-error-bars")]
        no_error_bars: bool,
        #[command(flatten)]
        fit: FitFlags,
        /// Ground-truth light field (.npy, (Nv, Nu, My, Mx, C)) for the view PSNR; with the depth
        /// range 0,0 (the scene plane), also the scene's picture (My, Mx, C), as simulate's scene.npy.
        #[arg(long = "ground-truth")]
        ground_truth: Option<PathBuf>,
        /// Solver: dense (Cholesky), cg (conjugate gradients), or auto (dense while cheap).
        #[arg(long, default_value = "auto", value_parser = ["auto", "dense", "cg"])]
        solver: String,
        /// Relative residual at which conjugate gradients stop.
        #[arg(long = "cg-tolerance", default_value_t = CgOptions::default().tolerance)]
        cg_tolerance: f64,
        /// Iterations after which conjugate gradients stop whatever the residual.
        #[arg(long = "cg-max-iterations", default_value_t = CgOptions::default().max_iterations)]
        cg_max_iterations: usize,
        /// Leading components inverted exactly in the preconditioner and on which the noise level
        /// is chosen (0: 0.3 K between 2000 and 4000).
        #[arg(long = "cg-leading", default_value_t = 0)]
        cg_leading: usize,
        /// Which views are written as arrays: all (lightfield.npy, every wall cell), none
        /// (pictures only), or wall cells U,V;U,V... (views.npy, shape (V, My, Mx, C); U the
        /// column, V the row, row 0 at the smallest v).
        #[arg(long, default_value = "all", conflicts_with = "sequence")]
        views: String,
        /// Replace the output folder if it exists.
        #[arg(long)]
        force: bool,
    },
    /// Score a 2-D reconstruction (scene.npy) against a displayed picture of unknown radiometry:
    /// correlation and PSNR after a per-channel affine fit (JSON on standard output).
    Score {
        /// The reconstruction's scene.npy, shape (My, Mx, 3).
        #[arg(long)]
        scene: PathBuf,
        /// The picture that was displayed (PNG, JPEG, ...), or an array of it (.npy or .mat, (H,
        /// W) or (H, W, 3); uint8 and uint16 as 8- and 16-bit levels, other types' levels above 1
        /// as 8- or 16-bit), resized to the scene grid.
        #[arg(long)]
        truth: PathBuf,
        /// Variable of a MATLAB .mat picture (needed when it holds several arrays).
        #[arg(long = "truth-variable")]
        truth_variable: Option<String>,
        /// How the picture's rows lie on the scene plane: "image" (row 0 at the top, largest y)
        /// or "rig" (row 0 at the smallest y).
        #[arg(long = "truth-orientation", default_value = "image", value_parser = ["image", "rig"])]
        truth_orientation: String,
    },
    /// Write a simulated recorded lab session (docs/dataset.md): impulse, dark, background and capture frames.
    SimulateSession {
        /// Rig description (JSON).
        #[arg(long)]
        rig: PathBuf,
        /// Scene description (JSON).
        #[arg(long)]
        scene: PathBuf,
        /// Output folder (the session).
        #[arg(long)]
        out: PathBuf,
        /// Frame format: dng (16-bit CFA) or png (16-bit RGB).
        #[arg(long, default_value = "dng", value_parser = ["dng", "png"])]
        raw: String,
        /// Sensor size WxH in pixels.
        #[arg(long, default_value = "320x240")]
        camera: String,
        /// Noise seed.
        #[arg(long, default_value = "1")]
        seed: u64,
        /// Render the photographed wall this many times finer per axis than the rig's grid.
        #[arg(long = "wall-supersample", default_value = "3")]
        wall_supersample: usize,
        /// Impulse frames: all (one per scene cell, per-cell calibration) or corners (the four
        /// corner cells and the centre; the session asks calibrate to fit the occluder's pose).
        #[arg(long, default_value = "all", value_parser = ["all", "corners"])]
        impulses: String,
        /// Photograph the occluders moved by X,Y,Z rig units (and rotated RX,RY,RZ degrees about
        /// their centroid) from where the session's rig states them.
        #[arg(long = "pose-error", value_delimiter = ',', allow_hyphen_values = true)]
        pose_error: Option<Vec<f64>>,
        #[command(flatten)]
        photo: CameraFlags,
        /// The display's true emission, cos^X along x and cos^Y along y, in every photo (the
        /// session's rig states its own profile: a mismatch for calibrate to measure).
        #[arg(long, value_delimiter = ',')]
        emitter: Option<Vec<f64>>,
        /// Replace the output folder if it exists.
        #[arg(long)]
        force: bool,
    },
    /// Measure the transfer weights with LCD impulses (live, or --replay a recorded session); resumable.
    Calibrate(SessionRun),
    /// Average the capture frames into the observation .npy that reconstruct takes; resumable.
    Capture(SessionRun),
}

/// How an observation file's array becomes the rig's wall cells (`reconstruct`, `fit-occluder`).
#[derive(clap::Args, Debug, Clone)]
pub(crate) struct ObservationFlags {
    /// Variable of a MATLAB .mat observation (needed when it holds several arrays).
    #[arg(long)]
    pub(crate) variable: Option<String>,
    /// How the observation's rows and columns lie on the wall: "rig" (row 0 at the wall's
    /// smallest y, column 0 at its smallest x: the rig's own grid), "image" (row 0 at the
    /// top, as cameras and image files store it), or either followed by "-transposed"
    /// (rows and columns swapped first), "-mirrored" (columns reversed).
    #[arg(long, default_value = "rig")]
    pub(crate) orientation: String,
    /// The observation is a camera's colour filter mosaic (H, W) of this 2 x 2 pattern, read
    /// from its first row (rggb, bggr, grbg, gbrg): each quad becomes one RGB wall cell (red,
    /// the mean of the greens, blue), as a RAW frame's 2 x 2 binning does.
    #[arg(long)]
    pub(crate) cfa: Option<String>,
    /// Average blocks of N x N cells of the observation (after --cfa) down to the wall grid.
    #[arg(long, default_value = "1")]
    pub(crate) bin: usize,
}

impl ObservationFlags {
    /// The format, each value checked.
    pub(crate) fn format(&self) -> Result<app::arrays::ObservationFormat> {
        let orientation = self.orientation.parse().map_err(|m: String| anyhow::anyhow!("--orientation: {m}"))?;
        let cfa = self.cfa.as_deref().map(str::parse).transpose().map_err(|m: String| anyhow::anyhow!("--cfa: {m}"))?;
        if self.bin == 0 || self.bin > 1024 {
            bail!("--bin: expected a block size of 1 to 1024 cells, got {}", self.bin);
        }
        Ok(app::arrays::ObservationFormat { variable: self.variable.clone(), binning: penumbra::io::mosaic::Binning { cfa, bin: self.bin }, orientation })
    }
}

/// What the photographed wall adds to the ideal one (`simulate`, `simulate-session`).
#[derive(clap::Args, Debug, Clone)]
pub(crate) struct CameraFlags {
    /// Ambient light: a constant of this fraction of the mean observation plus a left-to-right
    /// gradient of half of it, per channel (in a session: in the captures, not the backgrounds).
    #[arg(long, default_value = "0")]
    pub(crate) ambient: f64,
    /// Wall albedo texture: relative RMS of a smooth random texture (e.g. 0.1); also writes
    /// flat-field.npy (a session: flat-field frames).
    #[arg(long, default_value = "0")]
    pub(crate) albedo: f64,
    /// Vignetting: the image darkened by this fraction at the wall's corners (e.g. 0.3); also
    /// writes flat-field.npy (a session: flat-field frames).
    #[arg(long, default_value = "0")]
    pub(crate) vignetting: f64,
    /// Camera blur: Gaussian standard deviation in wall cells.
    #[arg(long, default_value = "0")]
    pub(crate) blur: f64,
    /// Poisson-Gaussian noise: photons counted where the observation peaks (the read noise is
    /// --obs-psnr's white noise; a session's sensor counts 6000 unless told).
    #[arg(long = "peak-photons")]
    pub(crate) peak_photons: Option<f64>,
}

impl CameraFlags {
    /// The camera, with each value checked.
    pub(crate) fn camera(&self) -> Result<penumbra::sim::camera::WallCamera> {
        for (name, v, max) in [("--ambient", self.ambient, 10.0), ("--albedo", self.albedo, 0.5), ("--vignetting", self.vignetting, 0.9), ("--blur", self.blur, 20.0)] {
            if !(v.is_finite() && (0.0..=max).contains(&v)) {
                bail!("{name}: expected a number from 0 to {max}, got {v}");
            }
        }
        if let Some(p) = self.peak_photons {
            if !(p.is_finite() && p >= 1.0) {
                bail!("--peak-photons: expected a photon count of at least 1 (e.g. 1000), got {p}");
            }
        }
        Ok(penumbra::sim::camera::WallCamera { ambient: self.ambient, albedo: self.albedo, vignetting: self.vignetting, blur_cells: self.blur, peak_photons: self.peak_photons })
    }
}

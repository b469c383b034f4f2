//! `report.json`: what every run writes beside its outputs (figures, timings, memory, warnings).

use serde::Serialize;

use crate::pipeline::Timings;

/// Peak resident memory of this process so far, bytes (VmHWM; 0 where /proc is absent).
pub fn peak_rss_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| s.lines().find(|l| l.starts_with("VmHWM:")).and_then(|l| l.split_whitespace().nth(1)).and_then(|k| k.parse::<u64>().ok()))
        .map(|kb| kb * 1024)
        .unwrap_or(0)
}

/// The run report.
#[derive(Debug, Clone, Serialize, Default)]
pub struct Report {
    /// The subcommand that ran.
    pub command: String,
    /// Rig name and file.
    pub rig: String,
    /// Scene name (simulations).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scene: Option<String>,
    /// Mean PSNR over the output views, dB (ground truth known).
    pub psnr_db: Option<f64>,
    /// PSNR of each view of the montage grid, dB.
    pub views_psnr_db: Vec<f64>,
    /// Wall cells (n = row * Nu + col) of those views.
    pub view_cells: Vec<usize>,
    /// Which views were written as arrays (`--views`: all, none, or the wall cells U,V; "scene"
    /// where scene.npy stands in place of the light field).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub views_written: Option<String>,
    /// Real unknowns K kept.
    pub components: usize,
    /// Kept components with a free angular frequency (0 in 2-D mode).
    pub components_angular: usize,
    /// Depth range of the prior.
    pub depth_range: [f64; 2],
    /// Solver path taken.
    pub solver: String,
    /// How the iterative solve ended (iterations, residuals), on that path.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub iterative: Option<crate::solve::cg::CgOutcome>,
    /// Noise standard deviation per channel, observation units.
    pub noise_sigma: Vec<f64>,
    /// How the noise level was set.
    pub noise_mode: String,
    /// Prior scale sigma_p per channel.
    pub prior_scale: Vec<f64>,
    /// lambda = s^2 / sigma_p^2 relative to trace(M) / K.
    pub lambda_relative: f64,
    /// Condition estimate of the factorised system.
    pub condition_estimate: f64,
    /// Factorisations of the K x K system spent choosing lambda and solving.
    pub factorisations: usize,
    /// Fallback taken by the solver, if any.
    pub fallback: Option<String>,
    /// Total degree of the wall background estimated with the scene (null: none).
    pub background_order: Option<usize>,
    /// Its polynomial coefficients per channel (u^i v^j on the wall's normalised coordinates,
    /// by total degree; observation units).
    pub background: Vec<Vec<f64>>,
    /// How block cross-validation chose the noise level and background, when it did: folds,
    /// blocks, every candidate with its best level, held-out score and error.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cross_validation: Option<crate::solve::CvReport>,

    /// The capture's fitted noise model (variance a mu + b) and whether the wall cells were
    /// weighted by it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub noise_model: Option<crate::pipeline::wall_model::NoiseFit>,
    /// The camera's blur fitted to the capture (`reconstruct --fit-blur`), when fitted.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub camera_blur_fit: Option<crate::fit::blur::BlurFit>,
    /// The display's emission profile fitted to the capture (`reconstruct --fit-emitter`), when fitted.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub emitter_fit: Option<crate::fit::emitter::EmitterFit>,
    /// The flat-field frame the observation was divided by (albedo and vignetting), when given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub flat_field: Option<String>,
    /// What `simulate` put between the ideal wall and the photographed one (ambient light,
    /// albedo, vignetting, blur, photon noise), when anything.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub simulated_camera: Option<crate::sim::camera::WallCamera>,

    /// The view PSNR (dB) the Gaussian posterior predicts (its expected squared error against
    /// the estimate's range): what a run without ground truth can say of its own error.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub predicted_psnr_db: Option<f64>,
    /// The edge-preserving refinement (`--prior tv`): its weight per channel, residuals, ADMM figures.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tv: Option<crate::solve::tv::TvReport>,
    /// How the error bars were computed, per view predictions, their cost.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<crate::pipeline::uncertainty::UncertaintyReport>,

    /// Observation PSNR of a simulated observation, dB.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub observation_psnr_db: Option<f64>,
    /// Noise level used by the simulator.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub simulated_noise_sigma: Option<f64>,
    /// Seconds per stage.
    pub timings_s: Timings,
    /// Peak resident memory, bytes.
    pub peak_rss_bytes: u64,
    /// Things to read.
    pub warnings: Vec<String>,
}

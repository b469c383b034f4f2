//! `penumbra reconstruct`: the light field from an observation and a rig, with the figures in
//! `report.json` (and the view PSNR when a ground truth is given).

use std::path::PathBuf;
use std::time::Instant;

use crate::error::{Error, Result};
use crate::io::output::OutputDir;
use crate::pipeline::report::{peak_rss_bytes, Report};
use crate::io::orientation::Orientation;
use crate::pipeline::{self, write_lightfield_products, BackgroundChoice, ReconstructOptions, Reconstruction, SolverChoice, MONTAGE_VIEWS};
use crate::solve::cg::CgOptions;
use crate::views::ReferenceViews;
use crate::rig::Rig;
use crate::solve::NoiseSpec;
use crate::transport::{self, Transport};
use crate::views;

/// The solve's choices, shared by `reconstruct` and `reconstruct --session`.
#[derive(Debug, Clone)]
pub struct SolveArgs {
    /// Real components K.
    pub components: usize,
    /// Depth range override (the rig's when None).
    pub depth_range: Option<[f64; 2]>,
    /// Noise level.
    pub noise: NoiseSpec,
    /// Wall background estimated with the scene.
    pub background: BackgroundChoice,
    /// Prior texture exponent.
    pub gamma: f64,
    /// Ground-truth light field .npy, for PSNR.
    pub ground_truth: Option<PathBuf>,
    /// Solver choice.
    pub solver: SolverChoice,
    /// Stopping rule of the iterative solver.
    pub cg: CgOptions,
}

impl SolveArgs {
    /// The reconstruction options on `rig` (its depth range unless overridden), checking that
    /// the run fits in memory.
    pub fn options(&self, rig: &Rig) -> Result<ReconstructOptions> {
        let depth_range = check_depth_range(self.depth_range.unwrap_or(rig.depth_range))?;
        crate::pipeline::check_memory(rig, self.components, self.solver)?;
        Ok(ReconstructOptions { solver: self.solver, cg: self.cg, background: self.background, ..ReconstructOptions::new(self.components, depth_range, self.noise, self.gamma) })
    }
}

/// Arguments of `reconstruct`.
#[derive(Debug, Clone)]
pub struct ReconstructArgs {
    /// Rig file.
    pub rig: PathBuf,
    /// Observation (.npy or .mat).
    pub observation: PathBuf,
    /// The .mat variable holding it (None: the only numeric one).
    pub variable: Option<String>,
    /// How its rows and columns lie on the wall.
    pub orientation: Orientation,
    /// Output folder.
    pub out: PathBuf,
    /// The solve's choices.
    pub solve: SolveArgs,
    /// Fit the occluders' pose to the observation first (`reconstruct --fit-occluder`).
    pub fit_occluder: Option<super::fit_occluder::FitChoice>,
    /// Replace an existing output folder.
    pub force: bool,
}

/// Default number of real components.
pub const DEFAULT_COMPONENTS: usize = 2000;

/// Checks a depth range given on the command line.
pub fn check_depth_range(r: [f64; 2]) -> Result<[f64; 2]> {
    crate::rig::check_depth_range(r).map(|()| r).map_err(|m| Error::invalid("<command line>", "--depth-range", m))
}

/// Fills a report from a reconstruction (and a ground truth, when known).
pub fn report_of(command: &str, rig_label: String, opts: &ReconstructOptions, rec: &Reconstruction, truth: Option<&ReferenceViews>) -> Report {
    let cells = truth.map(|t| t.cells.clone()).unwrap_or_else(|| views::view_cells(&rec.lightfield.wall, MONTAGE_VIEWS));
    let views_psnr = truth.map(|t| t.psnr_db(&rec.lightfield)).unwrap_or_default();
    let s = &rec.solution;
    Report {
        command: command.into(),
        rig: rig_label,
        psnr_db: (!views_psnr.is_empty()).then(|| views_psnr.iter().sum::<f64>() / views_psnr.len() as f64),
        views_psnr_db: views_psnr,
        view_cells: cells,
        components: rec.basis.n_real,
        components_angular: rec.basis.free_angular,
        depth_range: opts.depth_range,
        solver: s.solver.clone(),
        iterative: s.iterative.clone(),
        noise_sigma: s.noise_sigma.clone(),
        noise_mode: s.noise_mode.clone(),
        prior_scale: s.prior_scale.clone(),
        lambda_relative: s.lambda_relative,
        condition_estimate: s.condition_estimate,
        factorisations: s.factorisations,
        fallback: s.fallback.clone(),
        background_order: s.background_order,
        background: s.background.clone(),
        cross_validation: s.cross_validation.clone(),
        timings_s: rec.timings.clone(),
        peak_rss_bytes: peak_rss_bytes(),
        warnings: rec.warnings.clone(),
        ..Default::default()
    }
}

/// Reconstructs and writes the products and the report into `out`. Returns the report.
pub fn reconstruct_into(out: &OutputDir, command: &str, rig_label: String, transport: &Transport, t_transport: f64, observation: &[Vec<f64>], opts: &ReconstructOptions, truth: Option<&ReferenceViews>, progress: &dyn Fn(&str)) -> Result<Report> {
    let t0 = Instant::now();
    let mut rec = pipeline::reconstruct(transport, observation, opts, progress)?;
    for w in &rec.warnings {
        eprintln!("warning: {w}");
    }
    let t_write = Instant::now();
    let white = truth.map(ReferenceViews::white).unwrap_or_else(|| pipeline::white_of(&rec.lightfield));
    if rec.basis.single_depth {
        pipeline::write_scene_products(out, &rec.lightfield, white)?;
    } else {
        write_lightfield_products(out, "", &rec.lightfield, white)?;
    }
    rec.timings.synthesis += t_write.elapsed().as_secs_f64();
    rec.timings.transport = t_transport;
    rec.timings.total = t_transport + t0.elapsed().as_secs_f64();
    let report = report_of(command, rig_label, opts, &rec, truth);
    super::write_report(out, &report)?;
    if let Some(p) = report.psnr_db {
        progress(&format!("view PSNR {p:.2} dB (mean of {} views)", report.views_psnr_db.len()));
    }
    progress(&format!("K = {}, noise sigma {:.3e} ({}), total {:.2} s, peak RSS {:.0} MB", report.components, report.noise_sigma[0], report.noise_mode, report.timings_s.total, report.peak_rss_bytes as f64 / 1e6));
    Ok(report)
}

/// Runs `reconstruct`.
pub fn run(args: &ReconstructArgs) -> Result<PathBuf> {
    let p = super::progress("reconstruct");
    let rig = Rig::load(&args.rig)?;
    let opts = args.solve.options(&rig)?;
    let observation = super::arrays::read_observation_oriented(&args.observation, args.variable.as_deref(), args.orientation, &rig.wall_grid())?;
    let truth = match &args.solve.ground_truth {
        Some(g) => {
            let t = super::arrays::read_lightfield(g, &rig.wall_grid(), &rig.scene_grid())?;
            if t.channels.len() != observation.len() {
                return Err(Error::bad_array(g, format!(
                    "ground truth has {} channels but the observation {} has {}; give matching files",
                    t.channels.len(), args.observation.display(), observation.len()
                )));
            }
            // Only the montage views are kept: the whole truth need not be held while solving.
            Some(ReferenceViews::montage_of(&t))
        }
        None => None,
    };
    let out = OutputDir::create(&args.out, args.force)?;
    let rig = match &args.fit_occluder {
        Some(choice) => {
            let (fitted, moved) = super::fit_occluder::fit(&rig, &observation, choice, &p)?;
            super::fit_occluder::write_fit(&out, &fitted, &moved)?;
            moved
        }
        None => rig,
    };
    let t0 = Instant::now();
    p("transport: visibility and weights");
    let transport = transport::compute(&rig)?;
    let t_transport = t0.elapsed().as_secs_f64();
    let label = format!("{} ({})", rig.name, args.rig.display());
    reconstruct_into(&out, "reconstruct", label, &transport, t_transport, &observation, &opts, truth.as_ref(), &p)?;
    let dir = out.commit()?;
    p(&format!("wrote {}", dir.display()));
    Ok(dir)
}

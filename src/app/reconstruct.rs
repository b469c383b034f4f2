//! `penumbra reconstruct`: the light field from an observation and a rig, with the figures in
//! `report.json` (and the view PSNR when a ground truth is given).

use std::path::PathBuf;
use std::time::Instant;

use crate::error::{Error, Result};
use crate::io::output::OutputDir;
use crate::pipeline::report::{peak_rss_bytes, Report};
use super::arrays::ObservationFormat;
use crate::pipeline::wall_model::{self, NoiseModel};
use crate::pipeline::{self, BackgroundChoice, LightFieldWriter, ReconstructOptions, Reconstruction, SolverChoice, ViewSelection, MONTAGE_VIEWS};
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
    /// The wall cells' noise model.
    pub noise_model: NoiseModel,
    /// Compute and write the posterior's error bars.
    pub error_bars: bool,
    /// The prior.
    pub prior: crate::pipeline::edge_prior::PriorChoice,
    /// Which views are written as arrays (an output choice, carried with the solve's).
    pub views: ViewSelection,
}

impl SolveArgs {
    /// The reconstruction options on `rig` (its depth range unless overridden), checking that
    /// the run fits in memory.
    pub fn options(&self, rig: &Rig) -> Result<ReconstructOptions> {
        let depth_range = check_depth_range(self.depth_range.unwrap_or(rig.depth_range))?;
        // A bad --views is refused here, before any file is read or anything is computed.
        self.views.cells_on(&rig.wall_grid()).map_err(|m| Error::invalid("<command line>", "--views", m))?;
        let path = crate::pipeline::check_memory_written(rig, self.components, self.solver, self.error_bars)?;
        if self.prior.is_constrained() {
            crate::pipeline::check_constrained_memory(rig, self.components, path, self.cg.leading, self.error_bars, self.prior)?;
        }
        Ok(ReconstructOptions { solver: self.solver, cg: self.cg, background: self.background, noise_model: self.noise_model, error_bars: self.error_bars, prior: self.prior, ..ReconstructOptions::new(self.components, depth_range, self.noise, self.gamma) })
    }
}

/// Arguments of `reconstruct`.
#[derive(Debug, Clone)]
pub struct ReconstructArgs {
    /// Rig file.
    pub rig: PathBuf,
    /// Observation (.npy or .mat).
    pub observation: PathBuf,
    /// How its array becomes wall cells (variable, binning, orientation).
    pub format: ObservationFormat,
    /// Output folder.
    pub out: PathBuf,
    /// The solve's choices.
    pub solve: SolveArgs,
    /// A flat-field frame (the wall under the whole display lit at one level, in the
    /// observation's format and orientation): the observation is divided by the wall's gain.
    pub flat_field: Option<PathBuf>,
    /// Fit the camera's blur to the observation (after the pose and the emitter, when those are fitted too).
    pub fit_blur: bool,
    /// Fit the display's emission exponents to the observation (after the pose).
    pub fit_emitter: bool,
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
pub fn report_of(command: &str, rig_label: String, opts: &ReconstructOptions, rec: &Reconstruction<impl views::ViewSource>, truth: Option<&ReferenceViews>) -> Report {
    let cells = truth.map(|t| t.cells.clone()).unwrap_or_else(|| views::view_cells(&rec.lightfield.wall(), MONTAGE_VIEWS));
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
        noise_model: rec.noise_fit.clone(),
        predicted_psnr_db: rec.uncertainty.as_ref().and_then(|u| u.report.predicted_psnr_db),
        uncertainty: rec.uncertainty.as_ref().map(|u| u.report.clone()),
        tv: s.tv.clone(),
        ..Default::default()
    }
}

/// Reconstructs and writes the products and the report into `out`: the light field streams to
/// disk (`views`: which of its views become arrays) and only the views the pictures and the
/// report need are kept. Returns the report. `annotate` adds what only the caller knows to the
/// report before it is written.
#[allow(clippy::too_many_arguments)]
pub fn reconstruct_into(out: &OutputDir, command: &str, rig_label: String, transport: &Transport, t_transport: f64, observation: &[Vec<f64>], opts: &ReconstructOptions, views: &ViewSelection, truth: Option<&ReferenceViews>, annotate: impl FnOnce(&mut Report), progress: &dyn Fn(&str)) -> Result<Report> {
    let t0 = Instant::now();
    let (wall, scene) = (transport.wall, transport.scene);
    let chosen = views.cells_on(&wall).map_err(|m| Error::invalid("<command line>", "--views", m))?;
    let truth_cells = truth.map(|t| t.cells.clone()).unwrap_or_default();
    let writer = |basis: &crate::prior::Basis| LightFieldWriter::new(out, "", wall, scene, observation.len(), views, &chosen, !basis.single_depth, &truth_cells);
    let mut rec = pipeline::reconstruct_streamed(transport, observation, opts, writer, progress)?;
    for w in &rec.warnings {
        eprintln!("warning: {w}");
    }
    let t_write = Instant::now();
    let white = truth.map(ReferenceViews::white).unwrap_or_else(|| pipeline::white_of(&rec.lightfield));
    if rec.basis.single_depth {
        pipeline::write_scene_products(out, &rec.lightfield, white)?;
    } else {
        pipeline::write_lightfield_pictures(out, "", &rec.lightfield, white)?;
    }
    if let Some(u) = &rec.uncertainty {
        pipeline::write_stddev_products(out, wall, scene, u, rec.basis.single_depth)?;
    }
    rec.timings.synthesis += t_write.elapsed().as_secs_f64();
    rec.timings.transport = t_transport;
    rec.timings.total = t_transport + t0.elapsed().as_secs_f64();
    let mut report = report_of(command, rig_label, opts, &rec, truth);
    report.views_written = Some(views.describe_for(!rec.basis.single_depth));
    annotate(&mut report);
    super::write_report(out, &report)?;
    if let Some(p) = report.psnr_db {
        progress(&format!("view PSNR {p:.2} dB (mean of {} views)", report.views_psnr_db.len()));
    }
    if let Some(p) = report.predicted_psnr_db {
        progress(&format!("predicted view PSNR {p:.2} dB (the posterior's expected error; stddev.npy)"));
    }
    progress(&format!("K = {}, noise sigma {:.3e} ({}), total {:.2} s, peak RSS {:.0} MB", report.components, report.noise_sigma[0], report.noise_mode, report.timings_s.total, report.peak_rss_bytes as f64 / 1e6));
    Ok(report)
}

/// Runs `reconstruct`.
pub fn run(args: &ReconstructArgs) -> Result<PathBuf> {
    let p = super::progress("reconstruct");
    let rig = Rig::load(&args.rig)?;
    let opts = args.solve.options(&rig)?;
    let observation = args.format.read(&args.observation, &rig.wall_grid())?;
    let truth = match &args.solve.ground_truth {
        Some(g) => {
            // Only the montage views are read: the whole truth need not be held while solving.
            let (channels, t) = super::arrays::read_lightfield_views(g, &rig.wall_grid(), &rig.scene_grid(), &views::view_cells(&rig.wall_grid(), MONTAGE_VIEWS), crate::rig::is_scene_plane(opts.depth_range))?;
            if channels != observation.len() {
                return Err(Error::bad_array(g, format!(
                    "ground truth has {channels} channels but the observation {} has {}; give matching files",
                    args.observation.display(), observation.len()
                )));
            }
            Some(t)
        }
        None => None,
    };
    // The flat-field frame with its file's name (for errors).
    let flat = match &args.flat_field {
        Some(f) => {
            let frame = args.format.read(f, &rig.wall_grid())?;
            if frame.len() != observation.len() {
                return Err(Error::bad_array(f, format!("the flat-field frame has {} channels, the observation {} has {}; give matching files", frame.len(), args.observation.display(), observation.len())));
            }
            Some((frame, f.display().to_string()))
        }
        None => None,
    };
    let out = OutputDir::create(&args.out, args.force)?;
    let t0 = Instant::now();
    p("transport: visibility and weights");
    let mut transport = transport::compute(&rig)?;
    let mut t_transport = t0.elapsed().as_secs_f64();
    // The wall's gain against the current transport (the stated rig's, then the fitted ones'):
    // the pose and blur fits see the observation divided by it, the solve has it in the model.
    let gain_of = |t: &Transport| -> Result<Option<Vec<Vec<f64>>>> { flat.as_ref().map(|(f, name)| wall_model::flat_field_gain(t, f, name)).transpose() };
    let divided = |gain: &Option<Vec<Vec<f64>>>| gain.as_ref().map_or_else(|| observation.clone(), |g| wall_model::flat_field_corrected(&observation, g));
    let mut gain = gain_of(&transport)?;
    let rig = match &args.fit_occluder {
        Some(choice) => {
            let (fitted, moved) = super::fit_occluder::fit(&rig, &divided(&gain), choice, &p)?;
            super::fit_occluder::write_fit(&out, &fitted, &moved)?;
            let t1 = Instant::now();
            transport = transport::compute(&moved)?;
            t_transport += t1.elapsed().as_secs_f64();
            gain = gain_of(&transport)?;
            moved
        }
        None => rig,
    };
    let (rig, emitter_fit) = if args.fit_emitter {
        p("fitting the display's emission profile (held-out error of the transport with it)");
        let fit = crate::fit::emitter::fit_emitter(&rig, &divided(&gain), crate::fit::FIT_COMPONENTS.min(opts.components), opts.background, &p)?;
        p(&format!("emitter: cos^{:.2} along x, cos^{:.2} along y", fit.exponent_x, fit.exponent_y));
        let fitted = Rig { emitter: Some(fit.profile(&rig)), ..rig.clone() };
        let t1 = Instant::now();
        transport = transport::compute(&fitted)?;
        t_transport += t1.elapsed().as_secs_f64();
        gain = gain_of(&transport)?;
        (fitted, Some(fit))
    } else {
        (rig, None)
    };
    let blur_fit = if args.fit_blur {
        p("fitting the camera's blur (held-out error of the blurred transport)");
        let fit = crate::fit::blur::fit_camera_blur(&rig, &divided(&gain), crate::fit::FIT_COMPONENTS.min(opts.components), opts.background, &p)?;
        p(&format!("camera blur: {:.3} {} ({:.2} wall cells)", fit.camera_blur, rig.units.name(), fit.camera_blur_cells));
        let t1 = Instant::now();
        transport = transport::compute(&Rig { camera_blur: fit.camera_blur, ..rig.clone() })?;
        t_transport += t1.elapsed().as_secs_f64();
        gain = gain_of(&transport)?;
        Some(fit)
    } else {
        None
    };
    // The solve puts the gain into the model (the noise stays white).
    let (transport, observed) = match &gain {
        Some(g) => wall_model::with_flat_field(&transport, &observation, g),
        None => (transport, observation),
    };
    let label = format!("{} ({})", rig.name, args.rig.display());
    let annotate = |r: &mut Report| {
        r.flat_field = flat.as_ref().map(|(_, name)| name.clone());
        r.camera_blur_fit = blur_fit;
        r.emitter_fit = emitter_fit;
    };
    reconstruct_into(&out, "reconstruct", label, &transport, t_transport, &observed, &opts, &args.solve.views, truth.as_ref(), annotate, &p)?;
    let dir = out.commit()?;
    p(&format!("wrote {}", dir.display()));
    Ok(dir)
}

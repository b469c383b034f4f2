//! `penumbra bench`: error against run time. A sweep of K and solvers (dense; conjugate gradients
//! at several tolerances) on one simulated scene (the two squares behind the rig's plant), each
//! run in its own process so that its peak memory is its own, written to `bench.json` with
//! `error_vs_time.png`. With `--baseline`, the NumPy script in benches/ solves the same problem
//! the way the paper's code does and the time ratio is printed.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::pipeline::edge_prior::PriorChoice;
use crate::error::{Error, Result};
use crate::io::output::{write_atomic, OutputDir};
use crate::io::plot::{self, Series};
use crate::pipeline::{self, report::peak_rss_bytes, ReconstructOptions, SolverChoice, Timings};
use crate::rig::Rig;
use crate::solve::cg::CgOptions;
use crate::solve::NoiseSpec;
use crate::views::{self, ReferenceViews};

/// Problem sizes of the benchmark.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Scale {
    /// The demo's rig: wall 60 x 40, scene 14 x 14.
    Small,
    /// The paper's: wall 225 x 150, scene 30 x 30, K up to 10^4.
    Paper,
    /// Four times the paper's cells (wall 450 x 300, scene 60 x 60), K up to 10^5.
    #[serde(rename = "4x")]
    Four,
    /// Eight times the paper's cells (wall 900 x 600, scene 120 x 120), K = 4 x 10^5: refused
    /// on a machine without the memory, with the estimate (docs/performance.md has the plan).
    #[serde(rename = "8x")]
    Eight,
}

impl Scale {
    /// Parses `small`, `paper`, `4x` or `8x`.
    pub fn parse(s: &str) -> Option<Scale> {
        match s {
            "small" => Some(Scale::Small),
            "paper" => Some(Scale::Paper),
            "4x" => Some(Scale::Four),
            "8x" => Some(Scale::Eight),
            _ => None,
        }
    }

    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Scale::Small => "small",
            Scale::Paper => "paper",
            Scale::Four => "4x",
            Scale::Eight => "8x",
        }
    }

    /// The rig of this scale.
    pub fn rig(self) -> Result<Rig> {
        match self {
            Scale::Small => super::demo::demo_rig(),
            Scale::Paper => super::demo::paper_rig(),
            Scale::Four | Scale::Eight => {
                let f = if self == Scale::Four { 2 } else { 4 };
                let mut rig = super::demo::paper_rig()?;
                rig.name = format!("paper-rig at {}", self.name());
                rig.wall.cells = [rig.wall.cells[0] * f, rig.wall.cells[1] * f];
                rig.scene.cells = [rig.scene.cells[0] * f, rig.scene.cells[1] * f];
                Ok(rig)
            }
        }
    }

    /// The default sweep: K values, the largest K solved densely, CG tolerances, repeats.
    fn sweep(self) -> (Vec<usize>, usize, Vec<f64>, usize) {
        match self {
            Scale::Small => (vec![500, 1000, 2000, 4000], 4000, vec![1e-2, 1e-3, 1e-4], 3),
            Scale::Paper => (vec![1000, 2000, 5000, 10000, 20000], 10000, vec![1e-2, 1e-3, 1e-4], 1),
            Scale::Four => (vec![25000, 100000], 0, vec![1e-3, 1e-4], 1),
            Scale::Eight => (vec![400000], 0, vec![1e-4], 1),
        }
    }

    /// Largest K also solved with `--prior nonneg` and `--prior tv` (dense path, ADMM on the
    /// dense system: tv 7 s at K = 1000 on the small rig, where the Gaussian solve takes 3.7 s).
    fn tv_max(self) -> usize {
        match self {
            Scale::Small => 1000,
            Scale::Paper => 2000,
            Scale::Four | Scale::Eight => 0,
        }
    }

    /// K also solved on the iterative path with `--prior nonneg` and `--prior tv` (the leading
    /// block refined around the CG MAP; at the tightest tolerance): issue 15's paper-scale TV.
    fn cg_tv_k(self) -> Option<usize> {
        match self {
            Scale::Paper => Some(10000),
            _ => None,
        }
    }
}

/// One configuration of the sweep.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunConfig {
    /// Problem size.
    pub scale: Scale,
    /// Real unknowns K.
    pub components: usize,
    /// "dense", "cg", "nonneg" or "tv" (dense with `--prior nonneg` or `--prior tv`), "cg-nonneg"
    /// or "cg-tv" (conjugate gradients with those priors on the leading block).
    pub solver: String,
    /// CG tolerance (cg, cg-nonneg and cg-tv).
    pub tolerance: Option<f64>,
    /// Noise seed of the capture.
    pub seed: u64,
    /// Also time a re-solve of a second capture with the same calibration (cg only).
    pub resolve: bool,
}

/// What one run measured.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunRecord {
    /// The configuration.
    pub config: RunConfig,
    /// Iterations (cg) or factorisations (dense).
    pub iterations: usize,
    /// Seconds of the CG iterations within the solve stage (cg only; the rest is the leading
    /// block and the choice of the noise level).
    #[serde(default)]
    pub iterating_seconds: f64,
    /// Seconds per stage (transport, basis, solve, synthesis, total = the four).
    pub seconds: Timings,
    /// Peak resident memory of the run's process, bytes.
    pub peak_rss_bytes: u64,
    /// Mean view PSNR over the montage views, dB.
    pub psnr_db: f64,
    /// lambda relative to trace(M) / K.
    pub lambda_relative: f64,
    /// Re-solve of a second capture: seconds (solve only), iterations, its PSNR, and the PSNR of
    /// a full solve of that capture.
    pub resolve: Option<ResolveRecord>,
    /// Why the run was refused, if it was.
    pub refused: Option<String>,
}

impl RunRecord {
    /// The record of a run that was refused or failed, with why.
    fn refused(cfg: &RunConfig, why: String) -> RunRecord {
        RunRecord { config: cfg.clone(), iterations: 0, iterating_seconds: 0.0, seconds: Timings::default(), peak_rss_bytes: 0, psnr_db: 0.0, lambda_relative: 0.0, resolve: None, refused: Some(why) }
    }
}

/// A re-solve's figures.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ResolveRecord {
    /// Seconds of the re-solve (right-hand side, warm start, iterations).
    pub seconds: f64,
    /// CG iterations after the warm start (0 on the dense path: two triangular solves).
    pub iterations: usize,
    /// View PSNR of the re-solved capture, dB.
    pub psnr_db: f64,
    /// View PSNR of a full solve of the same capture, dB.
    pub full_psnr_db: f64,
    /// Captures re-solved per second as a sequence: SEQUENCE_FRAMES noise draws in one batch
    /// (their channels one matrix), as `reconstruct --sequence` does.
    #[serde(default)]
    pub sequence_fps: f64,
}

/// Captures in the bench's sequence batch.
pub const SEQUENCE_FRAMES: usize = 8;

/// Runs one configuration in this process (the `bench-run` child). `export` writes the problem
/// for the NumPy baseline. Nothing of the size of a light field is held: the observation is
/// simulated view by view, the ground truth rendered at the montage's cells only, and the
/// synthesis makes every view but keeps only those (its time is that of all of them).
pub fn run_one(cfg: &RunConfig, export: Option<&Path>) -> Result<RunRecord> {
    let rig = cfg.scale.rig()?;
    let solver = if cfg.solver == "cg" || cfg.solver.starts_with("cg-") { SolverChoice::Iterative } else { SolverChoice::Dense };
    // "dense" and "cg" are the Gaussian prior's solvers; "nonneg" and "tv" name their priors
    // (dense), "cg-nonneg" and "cg-tv" the same priors on the iterative path.
    let prior = PriorChoice::from_flag(cfg.solver.trim_start_matches("cg-")).unwrap_or(PriorChoice::Gaussian);
    if let Err(e) = pipeline::check_memory_streaming(&rig, cfg.components, solver) {
        return Ok(RunRecord::refused(cfg, e.to_string()));
    }
    let scene = super::demo::demo_scene()?;
    let t0 = Instant::now();
    let transport = crate::transport::compute(&rig)?;
    let t_transport = t0.elapsed().as_secs_f64();
    let cells = views::view_cells(&transport.wall, pipeline::MONTAGE_VIEWS);
    let refs = ReferenceViews::render(&scene, &transport.wall, &transport.scene, &cells, super::simulate::TRUTH_SUPERSAMPLE);
    let clean = crate::sim::observe_scene(&transport, &scene, super::simulate::TRUTH_SUPERSAMPLE);
    let second = cfg.resolve.then(|| crate::sim::with_noise(clean.clone(), 20.0, cfg.seed + 1000).noisy);
    let sequence: Vec<Vec<f64>> = if cfg.resolve { (0..SEQUENCE_FRAMES as u64).flat_map(|i| crate::sim::with_noise(clean.clone(), 20.0, cfg.seed + 2000 + i).noisy).collect() } else { Vec::new() };
    let observation = crate::sim::with_noise(clean, 20.0, cfg.seed).noisy;
    let cg = CgOptions { tolerance: cfg.tolerance.unwrap_or(1e-4), max_iterations: 1000, ..CgOptions::default() };
    let opts = ReconstructOptions { solver, cg, prior, ..ReconstructOptions::new(cfg.components, rig.depth_range, NoiseSpec::Auto, 2.0) };
    let solved = pipeline::solve_observation(&transport, &observation, &opts, 0, &|_| {})?;
    let t_synthesis = Instant::now();
    let op = crate::basis::Operator::new(&transport, &solved.basis);
    let views = views::synthesize_streaming(&op, &solved.solution.coef, &cells)?;
    let psnr = mean(&refs.psnr_of_views(&views));
    let mut timings = solved.timings.clone();
    timings.synthesis = t_synthesis.elapsed().as_secs_f64();
    timings.transport = t_transport;
    timings.total = timings.transport + timings.basis + timings.solve + timings.synthesis;
    let peak = peak_rss_bytes();
    let s = &solved.solution;
    let iterations = s.iterative.as_ref().map_or(s.factorisations, |o| o.iterations);
    if let Some(dir) = export {
        super::baseline::export(dir, &transport, &solved.basis, &observation, &refs, s.lambda_absolute)?;
    }
    let resolve = match (&second, solver) {
        (Some(y2), SolverChoice::Iterative) => Some(time_resolve(&transport, &solved.basis, &observation, y2, &sequence, &refs, &opts)?),
        (Some(y2), SolverChoice::Dense) if prior == PriorChoice::Gaussian => Some(time_dense_resolve(&transport, &solved, y2, &sequence, &refs, &opts)?),
        _ => None,
    };
    let iterating_seconds = s.iterative.as_ref().map_or(0.0, |o| o.seconds);
    Ok(RunRecord { config: cfg.clone(), iterations, iterating_seconds, seconds: timings, peak_rss_bytes: peak, psnr_db: psnr, lambda_relative: s.lambda_relative, resolve, refused: None })
}

/// The dense path's re-solve: the second capture by the first's factor (timed), its views
/// against a full dense solve of it, and the `sequence`'s captures (channels one after the
/// other) re-solved in one batch, as `reconstruct --sequence` does on the dense path.
fn time_dense_resolve(transport: &crate::transport::Transport, solved: &pipeline::Solved, y2: &[Vec<f64>], sequence: &[Vec<f64>], refs: &ReferenceViews, opts: &ReconstructOptions) -> Result<ResolveRecord> {
    let op = crate::basis::Operator::new(transport, &solved.basis);
    let frames: Vec<Vec<Vec<f64>>> = sequence.chunks(y2.len().max(1)).map(<[Vec<f64>]>::to_vec).collect();
    let second = [y2.to_vec()];
    let resolved = pipeline::sequence::resolve_by_factor(transport, solved, &[&second, &frames])?;
    let ((coefs, seconds), batch_seconds) = (&resolved[0], resolved[1].1);
    let psnr = mean(&refs.psnr_of_views(&views::synthesize_streaming(&op, &coefs[0], &refs.cells)?));
    let full = pipeline::solve_observation(transport, y2, opts, 0, &|_| {})?;
    let full_psnr = mean(&refs.psnr_of_views(&views::synthesize_streaming(&op, &full.solution.coef, &refs.cells)?));
    Ok(ResolveRecord { seconds: *seconds, iterations: 0, psnr_db: psnr, full_psnr_db: full_psnr, sequence_fps: frames.len() as f64 / batch_seconds })
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Solves the first capture (untimed), then times the re-solve of the second with the same
/// calibration (B, the preconditioner, lambda and the search directions kept), and of the
/// `sequence`'s captures (their channels, one after the other) in one batch.
#[allow(clippy::too_many_arguments)]
fn time_resolve(transport: &crate::transport::Transport, basis: &crate::prior::Basis, y1: &[Vec<f64>], y2: &[Vec<f64>], sequence: &[Vec<f64>], refs: &ReferenceViews, opts: &ReconstructOptions) -> Result<ResolveRecord> {
    let op = crate::basis::Operator::new(transport, basis);
    let b = crate::basis::factored::FactoredB::build(&op);
    let prepared = crate::solve::Prepared::new(&b, &basis.column_variances(), opts.cg.leading);
    let (_, recycled) = prepared.solve(y1, opts.noise, opts.cg)?;
    let t = Instant::now();
    let sol = recycled.resolve(y2, opts.cg)?;
    let seconds = t.elapsed().as_secs_f64();
    let psnr = mean(&refs.psnr_of_views(&views::synthesize_streaming(&op, &sol.coef, &refs.cells)?));
    let t = Instant::now();
    recycled.resolve(sequence, opts.cg)?;
    let sequence_fps = (sequence.len() / y2.len().max(1)) as f64 / t.elapsed().as_secs_f64();
    let (full, _) = prepared.solve(y2, opts.noise, opts.cg)?;
    let full_psnr = mean(&refs.psnr_of_views(&views::synthesize_streaming(&op, &full.coef, &refs.cells)?));
    Ok(ResolveRecord { seconds, iterations: sol.iterative.as_ref().map_or(0, |o| o.iterations), psnr_db: psnr, full_psnr_db: full_psnr, sequence_fps })
}

/// Arguments of `bench`.
#[derive(Debug, Clone)]
pub struct BenchArgs {
    /// Problem size.
    pub scale: Scale,
    /// K values (default: the scale's sweep).
    pub components: Option<Vec<usize>>,
    /// CG tolerances (default: the scale's).
    pub tolerances: Option<Vec<f64>>,
    /// Largest K solved densely (default: the scale's).
    pub dense_max: Option<usize>,
    /// Runs per configuration (the median is reported).
    pub repeats: Option<usize>,
    /// Also run the NumPy baseline at the largest densely solved K.
    pub baseline: bool,
    /// Also time one occluder pose fit (`pose_fit_record`).
    pub pose_fit: bool,
    /// Output folder.
    pub out: PathBuf,
    /// Replace an existing output folder.
    pub force: bool,
}

/// The figures `bench.json` holds.
#[derive(Debug, Serialize)]
struct BenchReport {
    machine: String,
    scale: Scale,
    repeats: usize,
    /// Median over repeats per configuration.
    runs: Vec<RunRecord>,
    /// Every run, in order.
    all_runs: Vec<RunRecord>,
    baseline: Option<super::baseline::BaselineRecord>,
    /// The timed pose fit (`--pose-fit`).
    pose_fit: Option<PoseFitRecord>,
    summary: Vec<String>,
}

/// What `bench --pose-fit` measures: one `fit-occluder` run (translation only, the MAP score)
/// on a 30 dB capture of the scale's rig with its occluder moved 1 cm along x (the capture's
/// penumbrae cast from 16 x 16 points per LCD cell, as `check-pose` casts them), and what the
/// fitted pose reconstructs.
#[derive(Debug, Clone, Serialize)]
pub struct PoseFitRecord {
    /// The trial: offsets, errors, view PSNRs with the fitted, true and stated poses, seconds.
    pub trial: super::check_pose::PoseTrial,
    /// Mean seconds of one pose evaluation (the whole fit over its evaluations).
    pub seconds_per_evaluation: f64,
}

/// Offset of the timed pose fit, millimetres along x.
const POSE_FIT_OFFSET_MM: f64 = 10.0;

/// Runs the timed pose fit of `scale` (`PoseFitRecord`).
fn pose_fit_record(scale: Scale, progress: &dyn Fn(&str)) -> Result<PoseFitRecord> {
    let rig = scale.rig()?;
    let offset = crate::rig::pose::Pose { translate: [POSE_FIT_OFFSET_MM / super::check_pose::mm_per_unit(rig.units), 0.0, 0.0], rotate_deg: [0.0; 3] };
    let components = super::check_pose::trial_components(scale == Scale::Small);
    let trial = super::check_pose::trial(&rig, &offset, 30.0, false, super::check_pose::FitSource::Capture, 1, components, progress)?;
    Ok(PoseFitRecord { seconds_per_evaluation: trial.fit_seconds / trial.evaluations.max(1) as f64, trial })
}

/// Runs one configuration in a child process and parses its record.
fn run_child(cfg: &RunConfig, export: Option<&Path>) -> Result<RunRecord> {
    let exe = std::env::current_exe().map_err(|e| Error::io("<penumbra executable>", "locating", e))?;
    let mut cmd = Command::new(exe);
    cmd.arg("bench-run").arg(serde_json::to_string(cfg).expect("config serialises"));
    if let Some(d) = export {
        cmd.arg(d);
    }
    let out = cmd.output().map_err(|e| Error::io("<penumbra bench-run>", "running", e))?;
    let text = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() {
        return Err(Error::Refused(format!("bench run {} K = {} failed: {}", cfg.solver, cfg.components, String::from_utf8_lossy(&out.stderr).trim())));
    }
    serde_json::from_str(text.trim()).map_err(|e| Error::Refused(format!("bench run printed no record ({e}): {text}")))
}

fn median_record(runs: &[RunRecord]) -> RunRecord {
    let mut by_total: Vec<&RunRecord> = runs.iter().collect();
    by_total.sort_by(|a, b| a.seconds.total.total_cmp(&b.seconds.total));
    let mid = by_total[by_total.len() / 2].clone();
    let med = |f: &dyn Fn(&RunRecord) -> f64| {
        let mut v: Vec<f64> = runs.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let seconds = Timings {
        transport: med(&|r| r.seconds.transport),
        basis: med(&|r| r.seconds.basis),
        solve: med(&|r| r.seconds.solve),
        synthesis: med(&|r| r.seconds.synthesis),
        uncertainty: med(&|r| r.seconds.uncertainty),
        total: med(&|r| r.seconds.total),
    };
    RunRecord { seconds, peak_rss_bytes: med(&|r| r.peak_rss_bytes as f64) as u64, ..mid }
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo").ok().and_then(|s| s.lines().find(|l| l.starts_with("model name")).map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())).unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let mem = std::fs::read_to_string("/proc/meminfo").ok().and_then(|s| s.lines().next().and_then(|l| l.split_whitespace().nth(1)).and_then(|k| k.parse::<f64>().ok())).map(|kb| kb / 1048576.0).unwrap_or(0.0);
    format!("{cpu}, {cores} cores, {mem:.0} GiB")
}

fn label(r: &RunRecord) -> String {
    match r.config.tolerance {
        Some(t) if r.config.solver == "cg" => format!("cg tol {t:.0e}"),
        _ => r.config.solver.clone(),
    }
}

/// Runs `bench`.
pub fn run(args: &BenchArgs) -> Result<PathBuf> {
    let p = super::progress("bench");
    let (ks, dense_max, tols, repeats) = args.scale.sweep();
    let ks = args.components.clone().unwrap_or(ks);
    let tols = args.tolerances.clone().unwrap_or(tols);
    let dense_max = args.dense_max.unwrap_or(dense_max);
    let repeats = args.repeats.unwrap_or(repeats).max(1);
    let out = OutputDir::create(&args.out, args.force)?;
    let mut configs = Vec::new();
    for &k in &ks {
        if k <= dense_max {
            // The dense re-solve is timed at the largest K solved densely.
            let resolve = Some(&k) == ks.iter().filter(|&&k| k <= dense_max).max();
            configs.push(RunConfig { scale: args.scale, components: k, solver: "dense".into(), tolerance: None, seed: 1, resolve });
        }
        if k <= dense_max.min(args.scale.tv_max()) {
            for prior in ["nonneg", "tv"] {
                configs.push(RunConfig { scale: args.scale, components: k, solver: prior.into(), tolerance: None, seed: 1, resolve: false });
            }
        }
        for &t in &tols {
            // The re-solve is timed once: at the largest K and the tightest tolerance.
            let resolve = Some(&k) == ks.iter().max() && t == tols[tols.len() - 1];
            configs.push(RunConfig { scale: args.scale, components: k, solver: "cg".into(), tolerance: Some(t), seed: 1, resolve });
        }
        if Some(k) == args.scale.cg_tv_k() && !tols.is_empty() {
            for prior in ["cg-nonneg", "cg-tv"] {
                configs.push(RunConfig { scale: args.scale, components: k, solver: prior.into(), tolerance: Some(tols[tols.len() - 1]), seed: 1, resolve: false });
            }
        }
    }
    p(&format!("{} configurations x {repeats} on {} ({})", configs.len(), args.scale.name(), machine()));
    let (mut all, mut medians) = (Vec::new(), Vec::new());
    for cfg in &configs {
        // A run that fails (killed for memory, say) is recorded as such and the sweep goes on.
        let runs: Vec<RunRecord> = (0..repeats).map(|_| run_child(cfg, None).unwrap_or_else(|e| RunRecord::refused(cfg, e.to_string()))).collect();
        let m = median_record(&runs);
        match &m.refused {
            Some(why) => p(&format!("{:<12} K = {:>6}: refused: {why}", label(&m), cfg.components)),
            None => p(&format!(
                "{:<12} K = {:>6}: {:>7.2} s (transport {:.2}, basis {:.2}, solve {:.2} [iterating {:.2}], synthesis {:.2}), {:>4} it, {:>6.0} MB, PSNR {:.2} dB{}",
                label(&m), cfg.components, m.seconds.total, m.seconds.transport, m.seconds.basis, m.seconds.solve, m.iterating_seconds, m.seconds.synthesis, m.iterations, m.peak_rss_bytes as f64 / 1e6, m.psnr_db,
                m.resolve.as_ref().map(|r| format!("; re-solve {:.3} s, {} it, PSNR {:.2} (full solve {:.2}); a sequence of {SEQUENCE_FRAMES} re-solved at {:.1} captures/s", r.seconds, r.iterations, r.psnr_db, r.full_psnr_db, r.sequence_fps)).unwrap_or_default()
            )),
        }
        all.extend(runs);
        medians.push(m);
    }
    let mut summary = Vec::new();
    for &k in &ks {
        let dense = medians.iter().find(|r| r.config.components == k && r.config.solver == "dense" && r.refused.is_none());
        for prior in ["nonneg", "tv"] {
            if let (Some(d), Some(c)) = (dense, medians.iter().find(|r| r.config.components == k && r.config.solver == prior && r.refused.is_none())) {
                summary.push(format!("K = {k}: {prior} takes {:.1}x dense's time ({:.2} s vs {:.2} s), PSNR {:+.2} dB ({:.2} vs {:.2})", c.seconds.total / d.seconds.total, c.seconds.total, d.seconds.total, c.psnr_db - d.psnr_db, c.psnr_db, d.psnr_db));
            }
        }
        for prior in ["cg-nonneg", "cg-tv"] {
            let constrained = medians.iter().find(|r| r.config.components == k && r.config.solver == prior && r.refused.is_none());
            // Against CG at the same K and tolerance, the Gaussian MAP it refines.
            let gaussian = constrained.and_then(|c| medians.iter().find(|r| r.config.components == k && r.config.solver == "cg" && r.config.tolerance == c.config.tolerance && r.refused.is_none()));
            if let (Some(g), Some(c)) = (gaussian, constrained) {
                summary.push(format!("K = {k}: {prior} takes {:.1}x {}'s time ({:.2} s vs {:.2} s), PSNR {:+.2} dB ({:.2} vs {:.2})", c.seconds.total / g.seconds.total, label(g), c.seconds.total, g.seconds.total, c.psnr_db - g.psnr_db, c.psnr_db, g.psnr_db));
            }
        }
        for cg in medians.iter().filter(|r| r.config.components == k && r.config.solver == "cg" && r.refused.is_none()) {
            if let Some(d) = dense {
                summary.push(format!("K = {k}: {} is {:.1}x faster than dense ({:.2} s vs {:.2} s), PSNR {:+.2} dB ({:.2} vs {:.2})", label(cg), d.seconds.total / cg.seconds.total, cg.seconds.total, d.seconds.total, cg.psnr_db - d.psnr_db, cg.psnr_db, d.psnr_db));
            }
        }
    }
    let baseline = if args.baseline {
        let k = ks.iter().copied().filter(|&k| k <= dense_max).max().unwrap_or(ks[0]);
        let cfg = RunConfig { scale: args.scale, components: k, solver: "cg".into(), tolerance: Some(tols[tols.len() - 1]), seed: 1, resolve: false };
        let dir = out.file("baseline-problem");
        std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, "creating", e))?;
        p(&format!("baseline: exporting the K = {k} problem and running benches/baseline_numpy.py"));
        let ours = run_child(&cfg, Some(&dir))?;
        let b = super::baseline::run_numpy(&dir)?;
        let _ = std::fs::remove_dir_all(&dir);
        let dense = medians.iter().find(|r| r.config.components == k && r.config.solver == "dense" && r.refused.is_none());
        summary.push(format!(
            "baseline (NumPy, dense complex B, explicit inverse) K = {k}: {:.2} s, PSNR {:.2} dB; penumbra cg {:.2} s ({:.1}x faster), PSNR {:.2} dB{}",
            b.seconds, b.psnr_db, ours.seconds.total, b.seconds / ours.seconds.total, ours.psnr_db,
            dense.map(|d| format!("; penumbra dense {:.2} s ({:.1}x faster), PSNR {:.2} dB", d.seconds.total, b.seconds / d.seconds.total, d.psnr_db)).unwrap_or_default()
        ));
        Some(b)
    } else {
        None
    };
    let pose_fit = if args.pose_fit {
        p(&format!("pose fit: the occluder {POSE_FIT_OFFSET_MM} mm off along x, 30 dB"));
        let r = pose_fit_record(args.scale, &|_| {})?;
        let t = &r.trial;
        summary.push(format!(
            "pose fit (1 cm off, 30 dB): {:.1} s, {} poses, {:.3} s a pose; error {:.2} mm; view PSNR {:.2} dB fitted, {:.2} true pose, {:.2} stated",
            t.fit_seconds, t.evaluations, r.seconds_per_evaluation, t.translation_error_mm, t.fitted_psnr_db, t.true_psnr_db, t.unfitted_psnr_db
        ));
        Some(r)
    } else {
        None
    };
    for s in &summary {
        p(s);
    }
    let mut series: Vec<Series> = Vec::new();
    for r in medians.iter().filter(|r| r.refused.is_none()) {
        let name = label(r);
        match series.iter_mut().find(|s| s.label == name) {
            Some(s) => s.points.push((r.seconds.total, r.psnr_db)),
            None => series.push(Series { label: name, points: vec![(r.seconds.total, r.psnr_db)] }),
        }
    }
    if !series.is_empty() {
        let title = format!("view PSNR against run time, {} scale (points: K = {})", args.scale.name(), ks.iter().map(|k| k.to_string()).collect::<Vec<_>>().join(", "));
        plot::save_line_plot(&out.file("error_vs_time.png"), &title, "seconds (end to end, log)", "view PSNR (dB)", &series)?;
    }
    let report = BenchReport { machine: machine(), scale: args.scale, repeats, runs: medians, all_runs: all, baseline, pose_fit, summary };
    write_atomic(&out.file("bench.json"), serde_json::to_string_pretty(&report).expect("report serialises").as_bytes())?;
    let dir = out.commit()?;
    p(&format!("wrote {}", dir.display()));
    Ok(dir)
}

//! The reconstruction stage end to end: choose the components, form the normal equations through
//! the FFT-structured B, solve once for every colour channel, and synthesise the light field.
//! Also the products written for people (arrays and pictures) and the run report.

pub mod edge_prior;
pub mod iterative;
pub mod orientation_check;
pub mod products;
pub mod report;
pub mod sequence;
pub mod systems;
pub mod uncertainty;
pub mod wall_model;

use std::time::Instant;

use crate::basis::factored::FactoredB;
use crate::basis::Operator;
use crate::error::{Error, Result};
use crate::prior::{self, Basis, PriorParams};
use crate::sim::LightField;
use crate::solve::cg::CgOptions;
use crate::solve::{self, background, NoiseSpec, Solution};
use crate::rig::Grid;
use crate::transport::Transport;
use crate::views::stream::{self, ViewSink};

pub use crate::memory::memory_budget_bytes;
pub use crate::solve::background::BackgroundChoice;
pub use crate::views::MONTAGE_VIEWS;
pub use products::{white_of, write_lightfield_pictures, write_lightfield_products, write_scene_products, write_stddev_products, LightFieldWriter, ViewSelection};

/// What the user chose for a reconstruction.
#[derive(Debug, Clone)]
pub struct ReconstructOptions {
    /// Real unknowns K to keep (the K highest-variance components).
    pub components: usize,
    /// Depth range [a0, a1] of the prior; a0 = a1 gives a 2-D reconstruction.
    pub depth_range: [f64; 2],
    /// Noise level: estimated or given.
    pub noise: NoiseSpec,
    /// Texture exponent gamma of the prior.
    pub gamma: f64,
    /// Which solver: dense Cholesky, conjugate gradients, or chosen by size and memory.
    pub solver: SolverChoice,
    /// Stopping rule of the iterative solver.
    pub cg: CgOptions,
    /// The wall background estimated with the scene.
    pub background: BackgroundChoice,
    /// The wall cells' noise model: white, or Poisson-Gaussian weights estimated from the capture.
    pub noise_model: wall_model::NoiseModel,
    /// Compute the posterior's error bars (standard deviation of every ray, predicted PSNR).
    pub error_bars: bool,
    /// The prior: Gaussian, or Gaussian plus total variation with non-negativity.
    pub prior: edge_prior::PriorChoice,
}

impl ReconstructOptions {
    /// Options with the solver chosen automatically and the default stopping rule.
    pub fn new(components: usize, depth_range: [f64; 2], noise: NoiseSpec, gamma: f64) -> ReconstructOptions {
        ReconstructOptions { components, depth_range, noise, gamma, solver: SolverChoice::Auto, cg: CgOptions::default(), background: BackgroundChoice::Auto, noise_model: wall_model::NoiseModel::Auto, error_bars: false, prior: edge_prior::PriorChoice::Gaussian }
    }

    /// The options a conjugate-gradient solve of K unknowns runs with: `--prior nonneg|tv`
    /// without `--cg-leading` takes the block a stiff system grows to (`solve::grown_leading`:
    /// 6000 at the paper's scale against the Gaussian prior's 3000), since the refinement moves
    /// that block's unknowns alone. Paper rig, two squares at 20 dB, K = 10^4: `nonneg` 20.93 dB
    /// on 3000 (the Gaussian MAP 20.72) and 22.31 dB on 6000 (its Gaussian MAP 20.76), `tv`
    /// 19.62 and 21.15 dB; 21 and 52 s, 23 and 58 s (docs/performance.md, session 33).
    pub fn for_iterative(&self, k: usize) -> ReconstructOptions {
        let mut opts = self.clone();
        if opts.cg.leading == 0 && opts.prior.is_constrained() {
            opts.cg.leading = solve::grown_leading(solve::leading_for(k), k);
        }
        opts
    }
}

/// Multiply-adds the cross-validated choice may spend (folds x levels x candidates x K^3 / 3)
/// before `--noise auto` falls back to the marginal likelihood: about 20 s on 2 cores (K = 2000
/// with the five background candidates; measured 19.6 s on the real 2-D case of
/// docs/real-data.md when it searched the Fourier coefficients; a 2-D scene now searches its
/// span's r unknowns: 3.7 s there).
const CV_WORK_LIMIT: f64 = 1.5e12;

/// Whether `--noise auto` cross-validates on a dense problem of `k` unknowns with `candidates`
/// background models to compare (12 levels per candidate is what the search takes).
pub fn cv_affordable(k: usize, candidates: usize) -> bool {
    let kf = (k + crate::solve::background::count(crate::solve::background::MAX_ORDER)) as f64;
    crate::solve::folds::FOLDS as f64 * 12.0 * candidates.max(1) as f64 * kf * kf * kf / 3.0 <= CV_WORK_LIMIT
}

/// The user's choice of solver (`--solver`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolverChoice {
    /// Dense when it is cheap (a few seconds) and fits, conjugate gradients otherwise.
    Auto,
    /// Dense Cholesky of B^T B (exact; O(N K^2 + K^3) time, 16 K^2 bytes).
    Dense,
    /// Conjugate gradients on the factored f32 B (scene spectra of the kept bins and wall phases).
    Iterative,
}

/// The solver path a problem of N observations and K unknowns takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolverPath {
    /// Dense Cholesky.
    Dense,
    /// Conjugate gradients.
    Iterative,
}

/// Multiply-adds below which the dense path is chosen automatically (about 3 s on 2 cores).
const DENSE_WORK_LIMIT: f64 = 1.0e11;

/// The unknowns a dense solve's normal equations and level search take: for a scene on the
/// scene plane (2-D) at most its M scene cells (the span of `basis::reduction`, r <= min(K, M)),
/// all K otherwise.
pub fn searched_unknowns(basis: &Basis, scene_cells: usize) -> usize {
    if basis.on_scene_plane() { basis.n_real.min(scene_cells) } else { basis.n_real }
}

impl SolverChoice {
    /// The path for N observations and K unknowns: `Auto` takes the dense path while forming
    /// B^T B (N K^2 / 2) and 13 factorisations (13 K^3 / 3; the noise-level search takes 5 to
    /// 8, the budget keeps the rule where it was) stay under DENSE_WORK_LIMIT and its memory
    /// fits, the iterative path otherwise. A 2-D scene (`searched_unknowns` r < K) forms its
    /// rows and searches its level in its span (N M r + N r^2 / 2 + 13 r^3 / 3), then lifts the
    /// system and solves it once in the K coefficients (K^2 r + K^3 / 3).
    pub fn path(self, wall: &Grid, scene_cells: usize, basis: &Basis, fixed: u128) -> SolverPath {
        match self {
            SolverChoice::Dense => SolverPath::Dense,
            SolverChoice::Iterative => SolverPath::Iterative,
            SolverChoice::Auto => {
                if dense_work(wall, scene_cells, basis) <= DENSE_WORK_LIMIT && dense_fits(wall, scene_cells, basis, fixed) { SolverPath::Dense } else { SolverPath::Iterative }
            }
        }
    }
}

/// Multiply-adds of a dense solve (`SolverChoice::path`'s model): B^T B and 13 factorisations,
/// or for a 2-D scene its rows and level search in its span and one lifted solve.
pub(crate) fn dense_work(wall: &Grid, scene_cells: usize, basis: &Basis) -> f64 {
    let (nf, kf) = (wall.len() as f64, basis.n_real as f64);
    let r = searched_unknowns(basis, scene_cells);
    if r < basis.n_real {
        let (mf, rf) = (scene_cells as f64, r as f64);
        nf * mf * rf + nf * rf * rf / 2.0 + 13.0 * rf * rf * rf / 3.0 + kf * kf * rf + kf * kf * kf / 3.0
    } else {
        nf * kf * kf / 2.0 + 13.0 * kf * kf * kf / 3.0
    }
}

/// Whether the dense path's matrices fit in memory beside `fixed` bytes.
pub(crate) fn dense_fits(wall: &Grid, scene_cells: usize, basis: &Basis, fixed: u128) -> bool {
    fixed + solver_bytes(SolverPath::Dense, wall, scene_cells, basis) <= memory_budget_bytes() as u128
}

/// Bytes the solver itself holds: two K x K f64 matrices (dense), and where `--noise auto`
/// cross-validates, each fold's normal equations, the kept copy for the orientation check and a
/// candidate's standardised system with its work buffer (FOLDS + 4 more, K + 10 columns), where
/// it does not, one more for the background's information criterion; or
/// the factored B plus the leading blocks' matrices (iterative; the grown block a stiff system
/// may take), or the cross-validated search on its leading components before it if that is more.
pub fn solver_bytes(path: SolverPath, wall: &Grid, scene_cells: usize, basis: &Basis) -> u128 {
    let k = basis.n_real as u128;
    match path {
        SolverPath::Dense => {
            // A 2-D scene's folds are formed in its span (`searched_unknowns`).
            let searched = searched_unknowns(basis, scene_cells);
            let kb = searched as u128 + background::count(background::MAX_ORDER) as u128;
            let cv = if cv_affordable(searched, background::AUTO_BACKGROUNDS.len()) { (crate::solve::folds::FOLDS as u128 + 4) * 8 * kb * kb } else { 0 };
            // Without cross-validation the background's information criterion holds one
            // truncated copy of the normal equations beside them.
            let bic = if cv == 0 { 8 * kb * kb } else { 0 };
            16 * k * k + cv + bic
        }
        SolverPath::Iterative => {
            // The first leading block stays held while a stiff system's grown one is made.
            let l = solve::leading_for(basis.n_real) as u128;
            let grown = solve::grown_leading(l as usize, basis.n_real) as u128;
            let solve = FactoredB::bytes_for(wall, basis, l as usize) + 8 * l * l + 32 * grown * grown + 64 * k;
            // `--noise cv`: the level cross-validated on the leading components, before B is factored.
            let cv = iterative::cv_leading(basis.n_real, background::AUTO_BACKGROUNDS.len()).map_or(0, |lc| {
                let lb = (lc + background::count(background::MAX_ORDER)) as u128;
                (crate::solve::folds::FOLDS as u128 + 6) * 8 * lb * lb
            });
            solve.max(cv)
        }
    }
}

/// Seconds spent per stage.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct Timings {
    /// Visibility and weights.
    pub transport: f64,
    /// Choosing the components and forming B^T B, B^T y.
    pub basis: f64,
    /// Choosing the noise level and factorising.
    pub solve: f64,
    /// Light field synthesis and pictures.
    pub synthesis: f64,
    /// The posterior's error bars (0 when not computed).
    #[serde(default)]
    pub uncertainty: f64,
    /// Whole run.
    pub total: f64,
}

/// A finished reconstruction: `V` is what is held of its light field (the whole of it, or the
/// views kept of it as it streamed to disk).
pub struct Reconstruction<V = LightField> {
    /// The kept components.
    pub basis: Basis,
    /// The solve's result and figures.
    pub solution: Solution,
    /// The light field at every wall cell, or the views kept of it.
    pub lightfield: V,
    /// Seconds per stage (transport left for the caller to fill).
    pub timings: Timings,
    /// Things the user should know (open rig, clamped K, ...).
    pub warnings: Vec<String>,
    /// The capture's fitted noise model (None for `--noise-model white`).
    pub noise_fit: Option<wall_model::NoiseFit>,
    /// The posterior's error bars, when asked for.
    pub uncertainty: Option<uncertainty::Uncertainty>,
}

/// Bytes held whatever the solver: the transport (f32 W and, while it is computed, the f32
/// visibility: 8 bytes a pair) and a light field of 3 channels (24 bytes a pair, twice when a
/// whole ground truth is held; `fixed_bytes_streaming` for runs that hold none).
fn fixed_bytes(wall_cells: usize, scene_cells: usize) -> u128 {
    wall_cells as u128 * scene_cells as u128 * (8 + 48)
}

/// `fixed_bytes` of a run that holds no light field (the benchmark's).
fn fixed_bytes_streaming(wall_cells: usize, scene_cells: usize) -> u128 {
    wall_cells as u128 * scene_cells as u128 * 8
}

/// `fixed_bytes` of a run that streams its light field ([`reconstruct_streamed`]): the
/// transport, a block of views (f64) with its f32 copy and bytes on the way to disk, the kept
/// views (the middle wall row's, 3 channels), and the 4-D error bars' light fields (32 bytes a
/// pair).
fn fixed_bytes_written(wall: &Grid, scene_cells: usize, error_bars: bool) -> u128 {
    let pairs = wall.len() as u128 * scene_cells as u128;
    let block = (stream::block_rows(wall, scene_cells, 3) * wall.nx * scene_cells * 3) as u128 * 16;
    let kept = (wall.nx + 12) as u128 * scene_cells as u128 * 24;
    pairs * if error_bars { 40 } else { 8 } + block + kept
}

/// The basis a run on `rig` with K = `components` would choose (default prior settings).
fn expected_basis(rig: &crate::rig::Rig, components: usize) -> Basis {
    let (wall, scene) = (rig.wall_grid(), rig.scene_grid());
    let params = PriorParams::for_depths(rig.depth_range);
    if components == 0 { Basis::mean_only(&scene, &params) } else { prior::select(&scene, &wall, &params, components) }
}

/// The solver path a run on `rig` takes, refusing up front, with the estimate, a configuration
/// that would not fit in memory.
pub fn check_memory(rig: &crate::rig::Rig, components: usize, solver: SolverChoice) -> Result<SolverPath> {
    check_memory_with(rig, components, solver, fixed_bytes(rig.wall_grid().len(), rig.scene_grid().len()), None)
}

/// `check_memory` for a run that streams its light field to disk ([`reconstruct_streamed`]),
/// holding a whole light field only for 4-D error bars.
pub fn check_memory_written(rig: &crate::rig::Rig, components: usize, solver: SolverChoice, error_bars: bool) -> Result<SolverPath> {
    let (wall, m) = (rig.wall_grid(), rig.scene_grid().len());
    let checked = check_memory_with(rig, components, solver, fixed_bytes_written(&wall, m, error_bars), None);
    if error_bars && checked.is_err() && check_memory_with(rig, components, solver, fixed_bytes_written(&wall, m, false), None).is_ok() {
        let bars = (fixed_bytes_written(&wall, m, true) - fixed_bytes_written(&wall, m, false)) as f64 / 1e9;
        return Err(Error::Refused(format!(
            "this run's error bars (the posterior's standard deviation of each of its {} rays, held whole) would need about {bars:.1} GB more, which does not fit in the {:.1} GB available; add --no-error-bars, or give the rig coarser wall or scene cells",
            wall.len() * m, memory_budget_bytes() as f64 / 1e9
        )));
    }
    checked
}

/// `check_memory` for a command that simulates `rig` (its transport, and its ground-truth
/// light field when `holds_lightfield`, else streamed) and solves nothing: the refusal's advice
/// is `advice` (what that command can change).
pub fn check_simulation_memory(rig: &crate::rig::Rig, holds_lightfield: bool, advice: &str) -> Result<()> {
    let (wall, m) = (rig.wall_grid(), rig.scene_grid().len());
    let fixed = if holds_lightfield { fixed_bytes(wall.len(), m) } else { fixed_bytes_written(&wall, m, false) };
    check_memory_with(rig, 0, SolverChoice::Dense, fixed, Some(advice)).map(|_| ())
}

/// `check_memory` for a run that holds no light field (simulated view by view, synthesised
/// without keeping the views: the benchmark).
pub fn check_memory_streaming(rig: &crate::rig::Rig, components: usize, solver: SolverChoice) -> Result<SolverPath> {
    check_memory_with(rig, components, solver, fixed_bytes_streaming(rig.wall_grid().len(), rig.scene_grid().len()), None)
}

/// Bytes `--prior nonneg|tv` holds beside the solve (`edge_prior`) for the T unknowns it
/// refines (the dense path's whole system; the iterative path's leading block, `leading` as
/// `--cg-leading` asks, 0 for the default) on V views of M scene cells: about seven T x T f64
/// (the posterior's block, H, the Gram, K, its factor and their copies); where the ADMM reads
/// the views' dense maps (a 2-D scene's span, or where it projects: `solve::tv::needs_view_matrices`)
/// those, A, D A and A + D^T D A (5 V M T f64); where it projects, P (f32, and f64 while it
/// forms). In Fourier coordinates the Gram comes in closed form and the products by FFTs, so no
/// V M x T matrix is formed. On the iterative path T is the block a stiff system grows to
/// (`solve::grown_leading`), the most it can be.
pub fn constrained_bytes(path: SolverPath, scene_cells: usize, basis: &Basis, leading: usize) -> u128 {
    let views = if basis.single_depth { 1 } else { MONTAGE_VIEWS * MONTAGE_VIEWS };
    let vm = views * scene_cells;
    let t = constrained_unknowns(path, scene_cells, basis, leading);
    // A 2-D scene may be solved in its span, whose views have no FFT products.
    let fast = !basis.single_depth;
    let dense = if crate::solve::tv::needs_view_matrices(vm, t, fast) { 5 * vm as u128 * t as u128 } else { 0 };
    let projected = if crate::solve::tv::projects(vm, t, fast) { 12 * (vm as u128).pow(2) } else { 0 };
    8 * (dense + 7 * (t as u128).pow(2)) + projected
}

/// The unknowns `--prior nonneg|tv` refines at most (`constrained_bytes`).
fn constrained_unknowns(path: SolverPath, scene_cells: usize, basis: &Basis, leading: usize) -> usize {
    match path {
        SolverPath::Dense => searched_unknowns(basis, scene_cells) + background::count(background::MAX_ORDER),
        SolverPath::Iterative => solve::grown_leading(solve::leading_size(leading, basis.n_real), basis.n_real),
    }
}

/// Refuses up front a `--prior nonneg|tv` run (`prior`) whose ADMM would not fit beside its
/// solve on `path` (what `check_memory_written` chose).
pub fn check_constrained_memory(rig: &crate::rig::Rig, components: usize, path: SolverPath, leading: usize, error_bars: bool, prior: edge_prior::PriorChoice) -> Result<()> {
    let (wall, m) = (rig.wall_grid(), rig.scene_grid().len());
    let basis = expected_basis(rig, components);
    let extra = constrained_bytes(path, m, &basis, leading);
    let need = fixed_bytes_written(&wall, m, error_bars) + solver_bytes(path, &wall, m, &basis) + extra;
    let have = memory_budget_bytes() as u128;
    if need > have {
        return Err(Error::Refused(format!(
            "--prior {} would need about {:.1} GB beside the solve ({:.1} GB in all) but {:.1} GB is available; use --prior gaussian, a smaller --components{} or a coarser grid",
            prior.flag(), extra as f64 / 1e9, need as f64 / 1e9, have as f64 / 1e9, if path == SolverPath::Iterative { " or --cg-leading" } else { "" }
        )));
    }
    Ok(())
}

/// The memory check; `advice` replaces the solver's own (for commands without solver options).
fn check_memory_with(rig: &crate::rig::Rig, components: usize, solver: SolverChoice, fixed: u128, advice: Option<&str>) -> Result<SolverPath> {
    let (wall, scene_cells) = (rig.wall_grid(), rig.scene_grid().len());
    let basis = expected_basis(rig, components);
    let path = solver.path(&wall, scene_cells, &basis, fixed);
    let need = fixed + solver_bytes(path, &wall, scene_cells, &basis);
    let have = memory_budget_bytes() as u128;
    if need > have {
        if let Some(advice) = advice {
            return Err(Error::Refused(format!(
                "this simulation would need about {:.1} GB (wall {} x {}, scene {} x {}: the transport and the light field) but {:.1} GB is available; {advice}",
                need as f64 / 1e9, rig.wall.cells[0], rig.wall.cells[1], rig.scene.cells[0], rig.scene.cells[1], have as f64 / 1e9
            )));
        }
        let hint = if path == SolverPath::Dense { "try --solver cg, a smaller --components or a coarser grid" } else { "use a smaller --components or a coarser grid" };
        return Err(Error::Refused(format!(
            "this run would need about {:.1} GB (wall {} x {}, scene {} x {}, K = {components}, {} solver) but {:.1} GB is available; {hint}",
            need as f64 / 1e9, rig.wall.cells[0], rig.wall.cells[1], rig.scene.cells[0], rig.scene.cells[1],
            if path == SolverPath::Dense { "dense" } else { "iterative" }, have as f64 / 1e9
        )));
    }
    Ok(path)
}

pub use crate::error::check_finite;

/// Reconstructs the light field from an observation (`observation[c][n]`, one row per channel),
/// held whole. `progress` receives one line per stage.
pub fn reconstruct(transport: &Transport, observation: &[Vec<f64>], opts: &ReconstructOptions, progress: &dyn Fn(&str)) -> Result<Reconstruction> {
    let fixed = fixed_bytes(transport.n_wall(), transport.n_scene());
    reconstruct_with(transport, observation, opts, fixed, |_| Ok(stream::Collector::new(transport.wall, transport.scene, observation.len())), progress)
}

/// Reconstructs like [`reconstruct`], streaming the light field into the sink `make_sink`
/// gives for the chosen basis (whether the scene lies at one depth decides what a sink keeps):
/// no light field is held whole unless the sink holds it.
pub fn reconstruct_streamed<S: ViewSink>(transport: &Transport, observation: &[Vec<f64>], opts: &ReconstructOptions, make_sink: impl FnOnce(&Basis) -> Result<S>, progress: &dyn Fn(&str)) -> Result<Reconstruction<S::Output>> {
    let fixed = fixed_bytes_written(&transport.wall, transport.n_scene(), opts.error_bars);
    reconstruct_with(transport, observation, opts, fixed, make_sink, progress)
}

fn reconstruct_with<S: ViewSink>(transport: &Transport, observation: &[Vec<f64>], opts: &ReconstructOptions, fixed: u128, make_sink: impl FnOnce(&Basis) -> Result<S>, progress: &dyn Fn(&str)) -> Result<Reconstruction<S::Output>> {
    let Solved { basis, solution, mut timings, warnings, noise_fit } = solve_observation(transport, observation, opts, fixed, progress)?;
    let sink = make_sink(&basis)?;
    let rows = sink.rows_needed().len();
    progress(&format!("synthesis: the views of {} of {} wall rows ({:.2} s so far)", rows, transport.wall.ny, timings.basis + timings.solve));
    let t2 = Instant::now();
    let op = Operator::new(transport, &basis);
    let lightfield = stream::synthesize_into(&op, &solution.coef, sink)?;
    timings.synthesis = t2.elapsed().as_secs_f64();
    let uncertainty = if opts.error_bars {
        progress("uncertainty: the posterior's standard deviation of every ray");
        let u = uncertainty::error_bars(&op, &solution, &lightfield, basis.single_depth)?;
        timings.uncertainty = u.report.seconds;
        Some(u)
    } else {
        None
    };
    Ok(Reconstruction { basis, solution, lightfield, timings, warnings, noise_fit, uncertainty })
}

/// The solve of a reconstruction without its synthesis: the kept components and their
/// coefficients, the basis and solve timings, and the warnings.
pub struct Solved {
    /// The kept components.
    pub basis: Basis,
    /// The solve's result and figures.
    pub solution: Solution,
    /// Seconds of the basis and solve stages.
    pub timings: Timings,
    /// Things the user should know.
    pub warnings: Vec<String>,
    /// The capture's fitted noise model (None for `--noise-model white`).
    pub noise_fit: Option<wall_model::NoiseFit>,
}

/// The kept components of a run on `transport` (the mean alone without an occluder), with the
/// warnings the choice raises.
pub fn choose_basis(transport: &Transport, opts: &ReconstructOptions, warnings: &mut Vec<String>) -> Basis {
    let mut params = PriorParams::for_depths(opts.depth_range);
    params.gamma = opts.gamma;
    let basis = if transport.occluded {
        prior::select(&transport.scene, &transport.wall, &params, opts.components)
    } else {
        warnings.push("the rig has no occluder: only the mean of the light field can be recovered; reconstructing the mean (DC term) alone".into());
        Basis::mean_only(&transport.scene, &params)
    };
    if basis.n_real + 1 < opts.components && transport.occluded && opts.components != usize::MAX {
        warnings.push(format!("only {} components have non-zero prior variance; using them (asked for {})", basis.n_real, opts.components));
    } else if basis.n_real != opts.components && opts.components != usize::MAX && transport.occluded {
        warnings.push(format!("K = {} rounded to {}: a frequency's cosine and sine come as a pair", opts.components, basis.n_real));
    }
    if basis.n_real > transport.n_wall() {
        warnings.push(format!("K = {} exceeds the {} observations: the prior alone fixes the remaining directions", basis.n_real, transport.n_wall()));
    }
    basis
}

/// Chooses the components and solves for their coefficients (`reconstruct` up to the
/// synthesis). `fixed` is the memory held besides the solver's, for the automatic choice of solver.
pub fn solve_observation(transport: &Transport, observation: &[Vec<f64>], opts: &ReconstructOptions, fixed: u128, progress: &dyn Fn(&str)) -> Result<Solved> {
    for ch in observation {
        check_finite("observation", "the observation", ch)?;
        if ch.len() != transport.n_wall() {
            return Err(Error::Refused(format!("observation has {} wall cells, the rig has {}", ch.len(), transport.n_wall())));
        }
    }
    let mut warnings = Vec::new();
    let t0 = Instant::now();
    // Poisson-Gaussian noise: every wall cell's row of B and its observation scaled by the
    // square root of its weight (weighted least squares; the background columns likewise).
    let noise = wall_model::fit_noise(&transport.wall, observation, opts.noise_model);
    let row_scale: Option<Vec<f64>> = noise.as_ref().filter(|(_, w)| !w.is_empty()).map(|(_, w)| w.iter().map(|v| v.sqrt()).collect());
    let weighted = row_scale.as_ref().map(|s| (transport.scaled_rows(s), observation.iter().map(|y| y.iter().zip(s).map(|(a, b)| a * b).collect::<Vec<f64>>()).collect::<Vec<_>>()));
    let (transport, observation) = weighted.as_ref().map_or((transport, observation), |(t, y)| (t, y.as_slice()));
    let noise_fit = noise.map(|(f, _)| f);
    let basis = choose_basis(transport, opts, &mut warnings);
    // The same choice as `check_memory` made for the rig (the same fixed bytes).
    let path = opts.solver.path(&transport.wall, transport.n_scene(), &basis, fixed);
    progress(&format!(
        "basis: {} real components ({} with free angular frequency{}), {} over {} wall cells",
        basis.n_real,
        basis.free_angular,
        if basis.single_depth { "; single depth: 2-D reconstruction" } else { "" },
        if path == SolverPath::Dense { "forming B^T B" } else { "building the factored B (f32 scene spectra) for conjugate gradients" },
        transport.n_wall()
    ));
    let op = Operator::new(transport, &basis);
    let variances = basis.column_variances();
    let (mut solution, t_basis, mut t_solve) = match path {
        SolverPath::Dense => {
            let (system, how, alternatives) = systems::dense_system(&op, observation, &variances, opts, row_scale.as_deref(), true, &mut warnings)?;
            let t_basis = t0.elapsed().as_secs_f64();
            progress(&format!("solve: choosing the noise level{how} and factorising ({t_basis:.2} s so far)"));
            let t1 = Instant::now();
            // The orientation check runs where cross-validation does (its cost is of that order).
            let kept = alternatives.map(|a| (system.normal.clone(), system.reduction.clone(), a));
            let solution = solve::solve_system(system, &variances, opts.noise)?;
            if let Some(w) = kept.and_then(|(normal, span, a)| orientation_check::warning(&normal, span.as_deref(), &variances, &solution, &a)) {
                warnings.push(w);
            }
            (solution, t_basis, t1.elapsed().as_secs_f64())
        }
        SolverPath::Iterative => {
            let opts = &opts.for_iterative(basis.n_real);
            let problem = iterative::prepare(&op, &basis, observation, opts, row_scale.as_deref(), &mut warnings, progress)?;
            let t_basis = t0.elapsed().as_secs_f64();
            progress(&format!("solve: conjugate gradients{} ({:.2} s so far)", if problem.choice.is_some() { " at the cross-validated level" } else { ", the noise level on the leading components" }, t_basis));
            let t1 = Instant::now();
            let prepared = problem.prepared(&variances, opts.cg.leading);
            let (mut solution, recycled) = problem.solve(&prepared, observation, opts.noise, opts.cg)?;
            if opts.prior.is_constrained() {
                progress(constrained_stage(opts.prior));
                let lead = problem.leading_system(&recycled, &solution, observation).ok_or_else(|| Error::Refused(format!("--prior {}: this conjugate-gradient solve kept no leading block to refine (the transfer is zero: the prior mean alone); check the rig's occluder and the observation", opts.prior.flag())))?;
                edge_prior::apply_tv_leading(&op, &mut solution, &lead, basis.single_depth, opts.prior)?;
                problem.refit_background(&mut solution, observation);
            }
            (solution, t_basis, t1.elapsed().as_secs_f64())
        }
    };
    if opts.prior.is_constrained() && path == SolverPath::Dense {
        progress(constrained_stage(opts.prior));
        let t1 = Instant::now();
        edge_prior::apply_tv(&op, &mut solution, basis.single_depth, opts.prior)?;
        t_solve += t1.elapsed().as_secs_f64();
    }
    for c in &solution.coef {
        check_finite("solve", "the coefficients", c)?;
    }
    warnings.extend(solution.warnings.iter().cloned());
    let timings = Timings { basis: t_basis, solve: t_solve, ..Timings::default() };
    Ok(Solved { basis, solution, timings, warnings, noise_fit })
}

/// The progress line of `--prior nonneg|tv`'s stage.
fn constrained_stage(prior: edge_prior::PriorChoice) -> &'static str {
    if prior == edge_prior::PriorChoice::Tv {
        "solve: total variation with non-negativity (ADMM), weight by the discrepancy principle"
    } else {
        "solve: the Gaussian MAP kept non-negative (ADMM)"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::PlaneSpec;

    /// `--prior nonneg|tv`'s estimate: at the paper's scale on the iterative path (K = 10^4, the
    /// block of 5998 a stiff system grows to, which these priors refine by default) it is at
    /// least the 0.47 GB the peak RSS rose by with `--cg-leading 3000` (session 33: 0.62 -> 1.09
    /// GB, the Gram in closed form, no dense view maps), and for 3000 within a factor 1.6 of it.
    #[test]
    fn the_constrained_priors_memory_is_estimated() {
        let rig = crate::app::bench::Scale::Paper.rig().unwrap();
        let (m, basis) = (rig.scene_grid().len(), expected_basis(&rig, 10000));
        // K = 9999 (a cosine and sine come as a pair): 2999 leading, grown to twice that.
        assert_eq!(constrained_unknowns(SolverPath::Iterative, m, &basis, 0), 2 * solve::leading_for(basis.n_real));
        let paper = constrained_bytes(SolverPath::Iterative, m, &basis, 0) as f64;
        let (vm, t) = (9 * m, 3000);
        assert!(!crate::solve::tv::needs_view_matrices(vm, t, true), "the paper's views are read by FFTs alone");
        let block_3000 = 8.0 * 7.0 * (t as f64).powi(2);
        assert!((0.47e9..0.47e9 * 1.6).contains(&block_3000) && paper > block_3000, "{block_3000:e} {paper:e}");
        // The grown block (5998) does not project (P's formation would cost more than it
        // saves): the estimate is its seven T x T.
        assert!(!crate::solve::tv::needs_view_matrices(vm, 5998, true) && paper == 8.0 * 7.0 * 5998f64.powi(2), "{paper:e}");
        // A 2-D scene's span has no FFT products: its dense map is counted, and its P (M <= 2 T).
        let flat = Basis { single_depth: true, ..basis.clone() };
        let one_view = constrained_bytes(SolverPath::Iterative, m, &flat, 0) as f64;
        assert_eq!(one_view - paper, 8.0 * 5.0 * (m * 5998) as f64 + 12.0 * (m as f64).powi(2), "{one_view:e} against {paper:e}");
    }

    /// The constrained priors refine the grown block by default on the CG path (K = 10^4: 2999
    /// leading, 5998 refined); an explicit `--cg-leading` and the Gaussian prior keep theirs.
    #[test]
    fn the_constrained_priors_take_the_grown_block_by_default() {
        let base = ReconstructOptions::new(10000, [0.0, 0.5], NoiseSpec::Auto, 2.0);
        let k = 9999;
        assert_eq!(base.for_iterative(k).cg.leading, 0);
        for prior in [edge_prior::PriorChoice::NonNegative, edge_prior::PriorChoice::Tv] {
            let opts = ReconstructOptions { prior, ..base.clone() };
            assert_eq!(opts.for_iterative(k).cg.leading, 5998);
            assert_eq!(solve::leading_size(opts.for_iterative(k).cg.leading, k), 2 * solve::leading_size(0, k));
            let asked = ReconstructOptions { cg: CgOptions { leading: 1500, ..opts.cg }, ..opts.clone() };
            assert_eq!(asked.for_iterative(k).cg.leading, 1500);
            // A small K is refined whole either way.
            assert_eq!(solve::leading_size(opts.for_iterative(800).cg.leading, 800), 800);
        }
    }

    #[test]
    fn a_two_d_scene_takes_the_dense_path_at_a_k_the_fourier_system_could_not_afford() {
        // The real case's grids (wall 128 x 128, scene 32 x 32) at every component the padded
        // grid allows (K = 3969): in 2-D the search runs on at most the 1024 scene cells' span.
        let wall = Grid::from_spec(&PlaneSpec { width: 0.94, height: 0.94, center: [1.28, -0.52], cells: [128, 128] });
        let scene = Grid::from_spec(&PlaneSpec { width: 0.708, height: 0.406, center: [0.354, -0.233], cells: [32, 32] });
        let flat = prior::select(&scene, &wall, &PriorParams::for_depths([0.0, 0.0]), 3969);
        assert!(flat.on_scene_plane() && flat.n_real > 3000, "K = {}", flat.n_real);
        assert_eq!(searched_unknowns(&flat, scene.len()), 1024);
        assert_eq!(SolverChoice::Auto.path(&wall, scene.len(), &flat, 0), SolverPath::Dense);
        // The same K over a depth range keeps every Fourier unknown: N K^2 / 2 = 1.3e11 multiply-adds.
        let deep = prior::select(&scene, &wall, &PriorParams::for_depths([0.1, 0.3]), 3969);
        assert!(!deep.on_scene_plane());
        assert_eq!(searched_unknowns(&deep, scene.len()), deep.n_real);
        assert_eq!(SolverChoice::Auto.path(&wall, scene.len(), &deep, 0), SolverPath::Iterative);
    }
}

//! Fitting the rig's uncertain geometry to the data: the rigid pose of the occluders from one
//! capture (`fit-occluder`, `reconstruct --fit-occluder`).
//!
//! A pose is scored by what issue "Real measurements" made the default model-selection
//! criterion: block cross-validation over the wall. For a candidate pose the transport is
//! recomputed (visibility moves with the occluder; the prior's components and the wall folds
//! do not) and the held-out score sum_c N ln(err_c / N) of the MAP reconstruction at a fixed
//! level and background model is returned: a pose that casts the shadows where the photo has
//! them predicts the left-out wall blocks better. The level and background are chosen by cross-
//! validation at the starting pose and chosen again before the refinement. The held-out score is
//! -2 ln L of the held-out residuals up to a constant (their variance profiled out), so its
//! curvature gives each parameter's standard deviation, sqrt(2 / S''): conditional on the other
//! parameters, and optimistic where neighbouring wall cells share the misfit.
//!
//! The search (`search`): coordinate sweeps over a coarse grid with a coarse model (K =
//! COARSE_COMPONENTS, the LCD cells sampled half as finely per axis and, where that is 2 x 2
//! points or more, every other wall cell centre of the refinement's on both axes), then the
//! rig's own model at the
//! coarse search's best points, trust-region rounds of a quadratic fitted to a design of poses
//! about the estimate (`search::quadratic_rounds`), then a sweep along every axis for the
//! curvature and the plot.
//!
//! The refinement scores poses with the rig's own visibility model (`visibility_supersample`):
//! measured on the small rig, a capture formed with the same sampling as the model is fitted to
//! 0.04 mm (1 cm lateral offset, 30 dB), while one formed with finer penumbrae (3 x 3 sub-samples
//! against the model's 1 or 2) biased the fit by 3 to 17 mm, mostly in depth, and the cell-centre
//! model 83 mm against 3 x 3 penumbrae: the penumbrae's width moves with the depth. Sample
//! penumbrae in the rig as finely as the data show them (a rig file that leaves
//! `visibility_supersample` out gets it from its geometry). The coarse search samples the cells
//! half as finely per axis (1/4 of the rig's shadow casting); its depth is biased by that, so the
//! refinement starts its depth at the stated pose. The sampled model's score is rough at the
//! scale of its sampling, which the quadratic rounds average over (docs/pose.md: a 4 x 4 model against 8 x 8 penumbrae,
//! three offsets: 2.2 to 3.1 mm off, views within 0.07 dB of the true pose's; a simplex
//! refinement after a coarse search with the 4 x 4 model throughout, 2.9 to 10.1 mm).
//!
//! Cost: an evaluation is one transport (shadow casting) and one pass over the wall forming the
//! folds' normal equations at K_fit components, plus FOLDS + 1 factorisations of K_fit. K_fit is
//! at most FIT_COMPONENTS and walls of more than FIT_WALL_CELLS cells are subsampled (every s-th
//! cell centre on both axes, so the kept cells see exactly the observation's values).

pub mod blur;
pub mod emitter;
pub mod held_out;
pub mod impulses;
pub mod residual;
pub mod search;

use std::cell::{Cell, RefCell};
use std::collections::HashMap;
use std::time::Instant;

use faer::Mat;
use serde::Serialize;

use crate::basis::reduction::SceneSpan;
use crate::basis::Operator;
use crate::error::{Error, Result};
use crate::solve::background::BackgroundChoice;
use crate::prior::{self, Basis, PriorParams};
use crate::rig::pose::Pose;
use crate::rig::{Grid, PlaneSpec, Rig};
use crate::solve::{self, background, System, WallFolds};
use crate::transport;

/// Components the refinement keeps at most: the pose shows in the shadows' edges on the wall,
/// which every component's pattern carries; more components sharpen the scene, not the pose,
/// and cost K^3 per factorisation.
pub const FIT_COMPONENTS: usize = 400;
/// Components of the coarse search: a coarser scene makes the score smoother in the pose (its
/// basin wider), which is what a coarse grid needs.
pub const COARSE_COMPONENTS: usize = 100;
/// Wall cells above which the fit subsamples the wall.
pub const FIT_WALL_CELLS: usize = 10_000;
/// The coarse search's wall subsampling step, in steps of the refinement's, where it samples
/// the LCD cells by 2 x 2 points or more (see `fit_pose`).
pub const COARSE_WALL_STEP: usize = 2;

/// What the user chose for a pose fit.
#[derive(Debug, Clone)]
pub struct PoseFitOptions {
    /// Half-widths of the coarse grid along x, y, z, rig units.
    pub search: [f64; 3],
    /// Fit a rotation about each axis too.
    pub rotate: bool,
    /// Half-width of the coarse grid of each angle, degrees.
    pub rotate_search_deg: f64,
    /// Components of the reconstruction the fit scores (capped at FIT_COMPONENTS).
    pub components: usize,
    /// Depth range of the prior.
    pub depth_range: [f64; 2],
    /// Texture exponent of the prior.
    pub gamma: f64,
    /// Wall background estimated with the scene.
    pub background: BackgroundChoice,
    /// What poses are scored by.
    pub score: PoseScore,
}

impl PoseFitOptions {
    /// The defaults for `rig`: a coarse grid of +-5 % of the wall-to-scene distance on every
    /// axis (5.7 cm on the paper's 45-inch rig), +-5 degrees where rotations are fitted.
    pub fn for_rig(rig: &Rig, rotate: bool) -> PoseFitOptions {
        let h = 0.05 * rig.distance;
        PoseFitOptions { search: [h; 3], rotate, rotate_search_deg: 5.0, components: FIT_COMPONENTS, depth_range: rig.depth_range, gamma: 2.0, background: BackgroundChoice::Auto, score: PoseScore::Map }
    }
}

/// The score along one parameter's axis through the optimum (the others held there).
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct AxisCurve {
    /// "x", "y", "z" (rig units) or "rx", "ry", "rz" (degrees).
    pub parameter: String,
    /// Offsets from the optimum.
    pub offsets: Vec<f64>,
    /// Held-out score at each offset (lower is better).
    pub scores: Vec<f64>,
}

/// What a pose fit found (`pose.json`).
#[derive(Debug, Clone, Serialize)]
pub struct PoseFit {
    /// Translation, rig units, relative to the input rig's occluders.
    pub translate: [f64; 3],
    /// Rotation, degrees, about the occluders' centroid, relative to the input rig.
    pub rotate_deg: [f64; 3],
    /// Units of `translate`.
    pub units: String,
    /// Held-out score at the optimum (sum over channels of N ln(err_c / N); lower is better).
    pub score: f64,
    /// The same score at the input rig's pose, at the optimum's level and background.
    pub start_score: f64,
    /// Standard deviation per parameter from the score's curvature (x, y, z in rig units, then
    /// the angles in degrees when fitted), scaled by sqrt(`residual_correlation`'s inflation);
    /// None where the curve is not convex there.
    pub sigma: Vec<Option<f64>>,
    /// The residual's correlation at the optimum and the variance inflation it gave the
    /// curvature's error bars (`residual`); None where the residual could not be formed.
    pub residual_correlation: Option<residual::ResidualCorrelation>,
    /// The score along every parameter's axis through the optimum.
    pub curves: Vec<AxisCurve>,
    /// Level (relative to trace(M)/K) and background degree the scores were taken at.
    pub lambda_relative: f64,
    /// Background degree (None: no background).
    pub background_order: Option<usize>,
    /// What the poses were scored by.
    pub scored_by: PoseScore,
    /// Components of the refinement's evaluations (the coarse search's: COARSE_COMPONENTS).
    pub components: usize,
    /// Wall cells [columns, rows] each evaluation used (every `wall_step`-th of the rig's).
    pub wall_cells: [usize; 2],
    /// Wall subsampling step.
    pub wall_step: usize,
    /// Poses scored (coarse search and refinement).
    pub evaluations: usize,
    /// Median seconds of one evaluation of the refinement.
    pub seconds_per_evaluation: f64,
    /// Median seconds of one evaluation of the coarse search.
    pub coarse_seconds_per_evaluation: f64,
    /// Seconds of the whole fit.
    pub seconds: f64,
    /// Warnings about the fit (e.g. a pose beyond the search range).
    pub warnings: Vec<String>,
}

impl PoseFit {
    /// The fitted pose, relative to the input rig.
    pub fn pose(&self) -> Pose {
        Pose { translate: self.translate, rotate_deg: self.rotate_deg }
    }
}

/// Scores candidate poses of one rig against one observation.
pub struct PoseScorer {
    rig: Rig,
    observation: Vec<Vec<f64>>,
    basis: Basis,
    variances: Vec<f64>,
    folds: WallFolds,
    nuisance: Option<Mat<f64>>,
    candidates: Vec<Option<usize>>,
    /// A 2-D basis's scene span (`basis::reduction`): every pose's system is formed and scored
    /// in its reduced unknowns (the rows from the transport by one product, no FFT), whatever
    /// its rank. None for a 4-D basis (or one too small to reduce: `SceneSpan::of_basis`).
    span: Option<std::sync::Arc<SceneSpan>>,
    /// Background model and level scores are taken at.
    chosen: Cell<(Option<usize>, f64)>,
    cache: RefCell<HashMap<Vec<u64>, f64>>,
    seconds: RefCell<Vec<f64>>,
    /// Wall subsampling step.
    pub wall_step: usize,
    kind: PoseScore,
}

/// What a pose is scored by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum PoseScore {
    /// The MAP objective |y - B g|^2 + lambda |g|^2 at its minimum over the scene (the joint MAP
    /// of pose and scene under a flat prior on the pose), as sum_c N ln(q_c / N), at the level
    /// block cross-validation chose: every wall cell counts, so it is the smoother of the two.
    Map,
    /// The block cross-validated held-out score at that level.
    HeldOut,
}

/// The rig's wall subsampled to every `step`-th cell centre on both axes (the kept centres are
/// the rig's own) and the observation at those cells.
pub fn subsample_wall(rig: &Rig, observation: &[Vec<f64>], step: usize) -> (Rig, Vec<Vec<f64>>) {
    if step <= 1 {
        return (rig.clone(), observation.to_vec());
    }
    let g = rig.wall_grid();
    let (nx, ny) = (g.nx.div_ceil(step), g.ny.div_ceil(step));
    let (dx, dy) = (g.dx * step as f64, g.dy * step as f64);
    let (width, height) = (nx as f64 * dx, ny as f64 * dy);
    let wall = PlaneSpec { width, height, center: [g.x0 - dx / 2.0 + width / 2.0, g.y0 - dy / 2.0 + height / 2.0], cells: [nx, ny] };
    let obs = observation.iter().map(|y| (0..nx * ny).map(|k| y[(k / nx) * step * g.nx + (k % nx) * step]).collect()).collect();
    (Rig { wall, ..rig.clone() }, obs)
}

impl PoseScorer {
    /// A scorer for `rig` and `observation` (`observation[c][n]`, the rig's wall cells). Refuses
    /// a rig without occluders (nothing to fit) or a wall too small to cut into folds.
    pub fn new(rig: &Rig, observation: &[Vec<f64>], opts: &PoseFitOptions, components: usize, kind: PoseScore) -> Result<PoseScorer> {
        PoseScorer::with_wall_step(rig, observation, opts, components, kind, 1)
    }

    /// As `new`, with `factor` times the wall subsampling step `new` takes (every s-th cell
    /// centre on both axes, s the least that leaves at most FIT_WALL_CELLS cells).
    pub fn with_wall_step(rig: &Rig, observation: &[Vec<f64>], opts: &PoseFitOptions, components: usize, kind: PoseScore, factor: usize) -> Result<PoseScorer> {
        if rig.occluders.is_empty() {
            return Err(Error::Refused("the rig has no occluder: there is no pose to fit".into()));
        }
        let n = rig.wall_grid().len();
        for ch in observation {
            crate::error::check_finite("observation", "the observation", ch)?;
            if ch.len() != n {
                return Err(Error::Refused(format!("observation has {} wall cells, the rig has {n}", ch.len())));
            }
        }
        let step = (n as f64 / FIT_WALL_CELLS as f64).sqrt().ceil().max(1.0) as usize * factor.max(1);
        let (rig, observation) = subsample_wall(rig, observation, step);
        let (wall, scene) = (rig.wall_grid(), rig.scene_grid());
        let folds = WallFolds::new(&wall).ok_or_else(|| Error::Refused(format!("a wall of {} x {} cells is too small to cut into cross-validation blocks; the pose cannot be scored", wall.nx, wall.ny)))?;
        let mut params = PriorParams::for_depths(opts.depth_range);
        params.gamma = opts.gamma;
        let basis = prior::select(&scene, &wall, &params, components.clamp(2, opts.components.max(2)));
        let variances = basis.column_variances();
        let candidates = opts.background.candidates();
        let nuisance = candidates.iter().flatten().copied().max().map(|o| background::columns(&wall, o));
        // Every pose's rows are formed in it: worth it whatever its rank (the coarse search's
        // K = 100 keeps all 100 on the real case's 1044 cells, whose FFTs were a fifth of that
        // fit).
        let span = SceneSpan::of_basis(&basis, &scene, &variances, 1.0).map(std::sync::Arc::new);
        Ok(PoseScorer {
            rig, observation, basis, variances, folds, nuisance, candidates, kind, span,
            chosen: Cell::new((None, 1.0)), cache: RefCell::new(HashMap::new()), seconds: RefCell::new(Vec::new()),
            wall_step: step,
        })
    }

    /// The (subsampled) rig the scores are taken on.
    pub fn rig(&self) -> &Rig {
        &self.rig
    }

    /// Components each evaluation uses.
    pub fn components(&self) -> usize {
        self.basis.n_real
    }

    /// The wall grid each evaluation uses.
    pub fn wall(&self) -> Grid {
        self.rig.wall_grid()
    }

    /// The background model and level the scores are taken at.
    pub fn chosen(&self) -> (Option<usize>, f64) {
        self.chosen.get()
    }

    /// Poses scored so far.
    pub fn evaluations(&self) -> usize {
        self.seconds.borrow().len()
    }

    /// Median seconds of one evaluation so far.
    pub fn median_seconds(&self) -> f64 {
        let mut s = self.seconds.borrow().clone();
        s.sort_by(f64::total_cmp);
        s.get(s.len() / 2).copied().unwrap_or(0.0)
    }

    /// The system (with folds) of the rig moved by `pose`; None when the pose puts an occluder
    /// outside the space between the planes (or its shadows cannot be cast).
    /// `with_folds`: also each fold's normal equations (cross-validation needs them; the MAP
    /// objective does not).
    fn system(&self, pose: &Pose, with_folds: bool) -> Result<Option<System>> {
        let Some(t) = self.transport_at(pose)? else { return Ok(None) };
        let op = Operator::new(&t, &self.basis);
        let (normal, folds) = solve::normal_equations_with(&op, &self.observation, self.nuisance.as_ref(), with_folds.then_some(&self.folds), self.span.as_deref())?;
        Ok(Some(System { normal, folds, wall_folds: None, candidates: self.candidates.clone(), reduction: self.span.clone() }))
    }

    /// The transport of the rig moved by `pose`; None when the pose puts an occluder outside
    /// the space between the planes (or its shadows cannot be cast).
    fn transport_at(&self, pose: &Pose) -> Result<Option<transport::Transport>> {
        let rig = self.rig.with_extra_pose(pose);
        let Ok(shapes) = rig.occluder_shapes() else { return Ok(None) };
        if shapes.iter().any(|s| { let (lo, hi) = s.z_span(); !(lo > 0.0 && hi < rig.distance) }) {
            return Ok(None);
        }
        Ok(Some(transport::compute_with_shapes(&rig, &shapes)?))
    }

    /// The residual y - B f - background of every channel over the scorer's wall cells at the
    /// pose with parameters `params`, solved at the chosen level and background; None where
    /// the pose is not admissible.
    pub fn residual(&self, params: &[f64]) -> Result<Option<Vec<Vec<f64>>>> {
        let Some(t) = self.transport_at(&Pose::from_params(params))? else { return Ok(None) };
        let op = Operator::new(&t, &self.basis);
        let (cand, lambda) = self.chosen.get();
        let wall = self.rig.wall_grid();
        let nuisance = cand.map(|o| background::columns(&wall, o));
        let (normal, _) = solve::normal_equations_with(&op, &self.observation, nuisance.as_ref(), None, None)?;
        let sol = solve::solve(normal, &self.variances, solve::NoiseSpec::Lambda(lambda))?;
        Ok(Some(
            self.observation
                .iter()
                .zip(sol.coef.iter().zip(&sol.background))
                .map(|(y, (coef, ambient))| {
                    let (scene, ambient) = (op.apply(coef), background::image(&wall, ambient));
                    y.iter().zip(scene).zip(ambient).map(|((y, s), a)| y - s - a).collect()
                })
                .collect(),
        ))
    }

    /// Chooses the background model and level by cross-validation at `pose` (what later scores
    /// are taken at) and returns the score there. Clears the score cache.
    pub fn choose_at(&self, pose: &Pose) -> Result<f64> {
        let sys = self.system(pose, true)?.ok_or_else(|| Error::Refused("the starting pose puts an occluder outside the space between the wall and the scene plane".into()))?;
        let (tried, chosen, _) = solve::choose_by_cross_validation(sys, &self.variances)?
            .ok_or_else(|| Error::Refused("the transfer is zero at the starting pose (a fully opaque occluder?): there is no pose to fit".into()))?;
        self.chosen.set((tried[chosen].background_order, tried[chosen].lambda_relative));
        self.cache.borrow_mut().clear();
        self.score(&pose_params(pose, 6))
    }

    /// The held-out score of the pose with parameters (tx, ty, tz[, rx, ry, rz]) relative to the
    /// rig; +inf where the pose is not admissible. Cached by the exact parameters.
    pub fn score(&self, params: &[f64]) -> Result<f64> {
        let key: Vec<u64> = params.iter().map(|v| v.to_bits()).collect();
        if let Some(&s) = self.cache.borrow().get(&key) {
            return Ok(s);
        }
        let t0 = Instant::now();
        let (cand, lambda) = self.chosen.get();
        let value = match self.system(&Pose::from_params(params), self.kind == PoseScore::HeldOut)? {
            Some(sys) => match self.kind {
                PoseScore::Map => solve::map_score_of(&sys, &self.variances, cand, lambda),
                PoseScore::HeldOut => solve::held_out_score(sys, &self.variances, cand, lambda),
            }
            .unwrap_or(f64::INFINITY),
            None => f64::INFINITY,
        };
        self.seconds.borrow_mut().push(t0.elapsed().as_secs_f64());
        self.cache.borrow_mut().insert(key, value);
        Ok(value)
    }
}

/// The parameters (tx, ty, tz, rx, ry, rz) of a pose, the first `dims` of them.
pub fn pose_params(pose: &Pose, dims: usize) -> Vec<f64> {
    pose.translate.iter().chain(&pose.rotate_deg).copied().take(dims).collect()
}

/// Fits the pose of the rig's occluders to one observation (`observation[c][n]`). `progress`
/// gets a line per stage.
pub fn fit_pose(rig: &Rig, observation: &[Vec<f64>], opts: &PoseFitOptions, progress: &dyn Fn(&str)) -> Result<PoseFit> {
    let t0 = Instant::now();
    // The coarse search samples the LCD cells half as finely per axis as the rig (a quarter of
    // the shadow casting): it finds the basin; its depth is biased where the rig's model is
    // finer (the penumbrae's width moves with the depth), which the refinement corrects
    // (`search::run`). Not coarser: a model of s x s points per cell is periodic in the
    // occluder's position with a period of cell / s x h / D (moved by that, every sub-sample's
    // shadow lands where its neighbour's was), and from cell centres alone the real case's score
    // alternated by 15 000 units with a period of 1 cm, against a trend of about 2 000 over 8 cm;
    // at 2 x 2 no alternation showed at 5 mm steps.
    let coarse_samples = rig.visibility_supersample.div_ceil(2).max(1);
    // Where it samples the cells by 2 x 2 points or more, the coarse search also sees only
    // every other wall cell centre of the refinement's on both axes (a quarter of the casting's
    // rows and cells and of the normal equations' rows). Measured on 20 random offsets (small
    // rig, 4 x 4 model, 20 and 30 dB; docs/pose.md, session 23): the fits as accurate or more
    // (median 4.84 -> 4.06 mm; at 30 dB 4.4 -> 2.2 mm, none of the ten worse), a fit 1.2x
    // faster, at the paper's scale 185 -> 152 s. Not from cell centres alone: the score is then
    // rough with the kept cells' period (a sharp shadow edge jumps from one kept centre to the
    // next as the occluder moves by a coarse cell x (D - h) / D), and on tests/pose.rs's
    // capture the coarse search settled 12 mm off in a neighbouring dip; sub-sampled cells
    // spread each edge over a penumbra of several sub-edges.
    let wall_step = if coarse_samples >= 2 { COARSE_WALL_STEP } else { 1 };
    let coarse = PoseScorer::with_wall_step(&Rig { visibility_supersample: coarse_samples, ..rig.clone() }, observation, opts, COARSE_COMPONENTS, opts.score, wall_step)?;
    let fine = PoseScorer::new(rig, observation, opts, FIT_COMPONENTS, opts.score)?;
    let w = fine.wall();
    progress(&format!(
        "pose fit: K = {} (coarse search {}), wall {} x {} cells (every {} of the rig's), {} parameters, scored by the {}",
        fine.components(), coarse.components(), w.nx, w.ny, fine.wall_step, if opts.rotate { 6 } else { 3 },
        if opts.score == PoseScore::Map { "MAP objective at the cross-validated level" } else { "block cross-validated held-out error" }
    ));
    let result = search::run(&coarse, &fine, opts, progress)?;
    Ok(PoseFit { seconds: t0.elapsed().as_secs_f64(), ..result })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subsampled_walls_keep_the_rigs_cell_centres() {
        let text = r#"{"units":"inches","distance":10,"wall":{"width":9,"height":6,"center":[1,0],"cells":[9,6]},
            "scene":{"width":2,"height":2,"cells":[2,2]},"depth_range":[0,0]}"#;
        let rig = Rig::from_json(text, std::path::Path::new("r.json")).unwrap();
        let obs = vec![(0..54).map(|n| n as f64).collect::<Vec<f64>>()];
        let (sub, o) = subsample_wall(&rig, &obs, 2);
        let (g, s) = (rig.wall_grid(), sub.wall_grid());
        assert_eq!((s.nx, s.ny), (5, 3));
        for k in 0..s.len() {
            let (i, j) = (k % s.nx, k / s.nx);
            let (a, b) = (s.center(i, j), g.center(2 * i, 2 * j));
            assert!((a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12, "{a:?} vs {b:?}");
            assert_eq!(o[0][k], (2 * j * 9 + 2 * i) as f64);
        }
    }

    #[test]
    fn a_two_d_scorer_scores_in_the_scene_span_as_in_the_fourier_coefficients() {
        // One depth on the scene plane: the scorer forms every pose's system in the span,
        // whatever its rank.
        let text = r#"{"units":"inches","distance":10,"wall":{"width":8,"height":6,"cells":[24,18]},
            "scene":{"width":4,"height":3,"center":[0.5,0],"cells":[7,5]},"depth_range":[0,0],"visibility_supersample":2,
            "occluders":[{"type":"sphere","center":[0.2,0.1,5],"radius":1}]}"#;
        let rig = Rig::from_json(text, std::path::Path::new("t.json")).unwrap();
        let t = transport::compute(&rig).unwrap();
        let scene: Vec<f64> = (0..t.n_scene()).map(|k| 1.0 + ((k * 7) % 5) as f64).collect();
        let observation = vec![(0..t.n_wall()).map(|n| t.observe_cell(n, &scene)).enumerate().map(|(n, v)| v + 0.01 * ((n * 13 % 7) as f64 - 3.0)).collect::<Vec<f64>>()];
        let opts = PoseFitOptions { components: 60, ..PoseFitOptions::for_rig(&rig, false) };
        // 60 components on 35 cells reduce; 12 keep every one (a change of basis alone, taken
        // for its cheaper rows).
        for (kind, k) in [(PoseScore::Map, 60), (PoseScore::HeldOut, 60), (PoseScore::HeldOut, 12)] {
            let spanned = PoseScorer::new(&rig, &observation, &opts, k, kind).unwrap();
            let kept = spanned.span.as_ref().map(|sp| (sp.rank(), sp.components()));
            assert!(kept.is_some_and(|(r, kk)| if k == 60 { r < kk } else { r == kk }), "{kind:?}, K = {k}: span (r, K) {kept:?}");
            let mut fourier = PoseScorer::new(&rig, &observation, &opts, k, kind).unwrap();
            fourier.span = None;
            let (a, b) = (spanned.choose_at(&Pose::default()).unwrap(), fourier.choose_at(&Pose::default()).unwrap());
            assert!((a - b).abs() <= 1e-6 * b.abs(), "{kind:?} at the stated pose: {a} against {b}");
            // The same background; the level to the refinement's rounding.
            let ((oa, la), (ob, lb)) = (spanned.chosen(), fourier.chosen());
            assert!(oa == ob && (la - lb).abs() <= 1e-5 * lb, "{kind:?}: {oa:?} at {la} against {ob:?} at {lb}");
            for params in [[0.05, 0.0, 0.0], [0.0, -0.08, 0.3], [0.1, 0.05, -0.2]] {
                let (a, b) = (spanned.score(&params).unwrap(), fourier.score(&params).unwrap());
                assert!((a - b).abs() <= 1e-6 * b.abs(), "{kind:?} at {params:?}: {a} against {b}");
            }
        }
    }
}

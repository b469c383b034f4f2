//! The MAP estimate f = (B^T B / s^2 + C^-1)^-1 B^T y / s^2 for every colour channel with one
//! factorisation, and the choice of the noise level s and prior scale from the data.
//!
//! With the prior covariance C = sigma_p^2 D (D the relative variances of the basis), the system in
//! standardised unknowns g = D^-1/2 f is (M + lambda I) g = D^1/2 B^T y with M = D^1/2 B^T B D^1/2 and
//! lambda = s^2 / sigma_p^2. `--noise auto` picks lambda by maximising the marginal likelihood
//! (type-II ML), with s^2 profiled out per channel: s_c^2 = (|y_c - B f_c|^2 + lambda |g_c|^2) / N.
//! Truncating to K components is model error; the evidence counts it as noise, which is what keeps
//! the reconstruction from getting worse as the observation gets cleaner.

use faer::linalg::matmul::triangular::BlockStructure;
use faer::{Accum, Mat, Par};
use serde::Serialize;

pub mod background;
pub mod cg;
pub mod crossval;
pub mod folds;
pub mod iterative;
mod level;
mod normal;
pub mod posterior;
pub mod spectral;
pub mod tv;

use crate::basis::reduction::SceneSpan;
pub use crossval::{choose_by_cross_validation, cross_validate, held_out_score, CvReport};
pub use folds::WallFolds;
use level::choose_lambda;
pub(crate) use level::{refine_log_lambda, walk_log_lambda};
pub use normal::{adjoint_with, normal_equations, normal_equations_with, squared_norms, Normal};
pub use iterative::{grown_leading, leading_for, leading_size, Prepared, Recycled, LEADING_COMPONENTS};
use spectral::Spectral;
use crate::error::{Error, Result};

/// How the noise level is set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NoiseSpec {
    /// Chosen from the data: block cross-validation over the wall where the system carries its
    /// folds (it survives model error), the marginal likelihood otherwise.
    Auto,
    /// The marginal likelihood (type-II ML), whatever the system carries.
    Evidence,
    /// Block cross-validation over the wall (the system must carry its folds).
    CrossValidation,
    /// Given by the user: the standard deviation of the observation noise, observation units.
    Sigma(f64),
    /// A fixed regularisation lambda = s^2 / sigma_p^2 relative to trace(M) / K (no search).
    Lambda(f64),
}

/// The MAP objective at its minimum, |y - B g|^2 + lambda |g|^2 (standardised g), of
/// observations given only by B^T y and y^T y, each solved at the relative level
/// `lambda_relative` on the normal equations' first `cols` columns (`variances` covering the
/// penalised ones; tau, the level's unit, over `tau_columns` of them: `System::unknowns`). None
/// when the system is not positive definite.
pub fn misfits_at(normal: &Normal, cols: usize, variances: &[f64], tau_columns: usize, lambda_relative: f64, bty: &Mat<f64>, yty: &[f64]) -> Option<Vec<f64>> {
    let s = standardise_over(truncated(normal, cols), variances, tau_columns);
    let rhs = Mat::from_fn(cols, bty.ncols(), |i, c| s.sd[i] * bty[(i, c)]);
    let s = Standardised { rhs, yty: yty.to_vec(), ..s };
    factor_and_solve(&s, lambda_relative * s.tau).map(|e| e.q)
}

/// The MAP objective at its minimum, |y - B g|^2 + lambda |g|^2, of one candidate model at one
/// level (relative to trace(M)/K), as sum over channels of N ln(q_c / N): a score of the whole
/// fit (lower is better). None when the system is not positive definite.
pub fn map_score(normal: &Normal, variances: &[f64], cand: Option<usize>, lambda_relative: f64) -> Option<f64> {
    map_score_over(normal, variances, variances.len(), cand, lambda_relative)
}

/// [`map_score`] of a system, in the unknowns it is formed in (a 2-D scene's span, with the
/// Fourier K's level unit: `System::unknowns`).
pub fn map_score_of(sys: &System, variances: &[f64], cand: Option<usize>, lambda_relative: f64) -> Option<f64> {
    let (unknowns, tau_columns) = sys.unknowns(variances);
    map_score_over(&sys.normal, &unknowns, tau_columns, cand, lambda_relative)
}

/// [`map_score`] with the level's unit tau taken over `tau_columns` columns.
fn map_score_over(normal: &Normal, variances: &[f64], tau_columns: usize, cand: Option<usize>, lambda_relative: f64) -> Option<f64> {
    let cols = variances.len() + cand.map_or(0, background::count);
    let q = misfits_at(normal, cols, variances, tau_columns, lambda_relative, &normal.bty, &normal.yty)?;
    Some(crossval::score_of(&q, normal.n_obs))
}

/// A system to solve: the normal equations of B (K penalised columns, then `nuisance`
/// unpenalised background columns) and, for cross-validation, each fold's (empty without).
pub struct System {
    /// The whole system's normal equations.
    pub normal: Normal,
    /// Each fold's normal equations (same columns), or none.
    pub folds: Vec<Normal>,
    /// How the folds were cut (reported).
    pub wall_folds: Option<WallFolds>,
    /// Total degree of the background of each candidate model to compare by cross-validation
    /// (None: no background), simplest first; the system's nuisance columns hold the largest's
    /// (`background::columns` of that degree). One candidate: the system as it is.
    pub candidates: Vec<Option<usize>>,
    /// The 2-D change of unknowns `normal` and `folds` are formed in (`normal_equations_with`'s
    /// `span`), or None for the Fourier coefficients themselves. The level is searched in the
    /// reduced unknowns (same posterior, r^3 instead of K^3 a factorisation) and the chosen
    /// level solved on the lifted Fourier system.
    pub reduction: Option<std::sync::Arc<SceneSpan>>,
}

impl System {
    /// The whole system's normal equations in the Fourier coefficients (lifted from the reduced
    /// unknowns where the system is reduced: B^T B = P M_z P^T, B^T y = P B_z^T y).
    pub fn fourier_normal(&self) -> Normal {
        let Some(sp) = &self.reduction else { return self.normal.clone() };
        let (r, k) = (sp.rank(), sp.components());
        let z = &self.normal;
        let e = z.btb.nrows() - r;
        let full = Mat::from_fn(r + e, r + e, |i, j| if i >= j { z.btb[(i, j)] } else { z.btb[(j, i)] });
        let mut btb = Mat::<f64>::zeros(k + e, k + e);
        let p = sp.p();
        let pm = &p * full.as_ref().submatrix(0, 0, r, r);
        faer::linalg::matmul::triangular::matmul(btb.as_mut().submatrix_mut(0, 0, k, k), BlockStructure::TriangularLower, Accum::Replace, pm.as_ref(), BlockStructure::Rectangular, p.transpose(), BlockStructure::Rectangular, 1.0, Par::rayon(0));
        let cross = full.as_ref().submatrix(r, 0, e, r) * p.transpose();
        btb.as_mut().submatrix_mut(k, 0, e, k).copy_from(&cross);
        btb.as_mut().submatrix_mut(k, k, e, e).copy_from(full.as_ref().submatrix(r, r, e, e));
        let c = z.bty.ncols();
        let mut bty = Mat::<f64>::zeros(k + e, c);
        bty.as_mut().subrows_mut(0, k).copy_from(&p * z.bty.as_ref().subrows(0, r));
        bty.as_mut().subrows_mut(k, e).copy_from(z.bty.as_ref().subrows(r, e));
        Normal { btb, bty, yty: z.yty.clone(), n_obs: z.n_obs }
    }

    /// The prior variances of the unknowns the system is formed in, and the number of columns
    /// tau (the level's unit, trace(M)/K) is taken over: the reduced unknowns' are 1 with the
    /// Fourier K, so that a relative level means the same absolute one either way.
    pub fn unknowns<'a>(&self, variances: &'a [f64]) -> (std::borrow::Cow<'a, [f64]>, usize) {
        unknowns_of(self.reduction.as_deref(), variances)
    }
}

/// `System::unknowns` of a system formed in `span` (None: the Fourier coefficients).
pub fn unknowns_of<'a>(span: Option<&SceneSpan>, variances: &'a [f64]) -> (std::borrow::Cow<'a, [f64]>, usize) {
    match span {
        Some(sp) => (std::borrow::Cow::Owned(vec![1.0; sp.rank()]), variances.len()),
        None => (std::borrow::Cow::Borrowed(variances), variances.len()),
    }
}

/// What the solve found, with the figures that report.json carries.
#[derive(Debug, Clone, Serialize)]
pub struct Solution {
    /// Real coefficients per channel, in the basis's column order.
    #[serde(skip)]
    pub coef: Vec<Vec<f64>>,
    /// lambda = s^2 / sigma_p^2 in standardised units (relative to trace(M)/K).
    pub lambda_relative: f64,
    /// The same lambda, absolute (standardised units, independent of K).
    pub lambda_absolute: f64,
    /// Which path solved the system: "dense Cholesky" or "conjugate gradients".
    pub solver: String,
    /// How the iterative solve ended (iterative path only).
    pub iterative: Option<cg::CgOutcome>,
    /// Noise standard deviation per channel, observation units (estimated or as given).
    pub noise_sigma: Vec<f64>,
    /// Prior scale sigma_p per channel (multiplies the basis's relative standard deviations).
    pub prior_scale: Vec<f64>,
    /// Condition estimate of the factorised system, (max L_ii / min L_ii)^2.
    pub condition_estimate: f64,
    /// How the noise level was set: "auto (marginal likelihood)", "given", "noise-free".
    pub noise_mode: String,
    /// Number of factorisations tried while choosing lambda.
    pub factorisations: usize,
    /// A fallback that was needed, if any (jitter added to a factorisation that failed).
    pub fallback: Option<String>,
    /// Warnings the user should read (e.g. a zero observation).
    pub warnings: Vec<String>,
    /// Total degree of the wall background estimated with the scene (None: no background).
    pub background_order: Option<usize>,
    /// The background's polynomial coefficients per channel, observation units
    /// (`solve::background`: u^i v^j on the wall's normalised coordinates).
    pub background: Vec<Vec<f64>>,
    /// How block cross-validation chose the noise level, when it did.
    pub cross_validation: Option<CvReport>,
    /// The Gaussian posterior (error bars; the start of an edge-preserving solve), where the
    /// solve holds it.
    #[serde(skip)]
    pub posterior: Option<std::sync::Arc<posterior::Posterior>>,
    /// How the edge-preserving refinement chose its weight, when `--prior tv` ran.
    #[serde(skip)]
    pub tv: Option<tv::TvReport>,
}

struct Eval {
    g: Mat<f64>,
    logdet: f64,
    q: Vec<f64>,
    cond: f64,
}

pub(crate) struct Standardised {
    /// M = D^1/2 B^T B D^1/2, lower triangle (the upper one is not read).
    m: Mat<f64>,
    /// Columns 0..pen are penalised by lambda; the rest (background nuisance) get a ridge of
    /// NUISANCE_RIDGE tau only.
    pen: usize,
    /// The one K x K buffer every factorisation reuses.
    work: std::cell::RefCell<Mat<f64>>,
    /// The absolute lambda whose factor `work` holds (NaN: none).
    factored_at: std::cell::Cell<f64>,
    rhs: Mat<f64>,
    sd: Vec<f64>,
    tau: f64,
    yty: Vec<f64>,
    n_obs: usize,
}

/// Ridge on the unpenalised (nuisance) columns, relative to tau: enough to keep the factor
/// positive definite, far below any lambda the search visits (1e-12 .. 1e4).
const NUISANCE_RIDGE: f64 = 1e-10;

/// The scaling of every column: the prior standard deviations of the K penalised columns, then
/// for each nuisance column the one that puts its diagonal at tau (trace/K of the penalised
/// block), so that the factorisation sees one scale. Also returns tau.
fn column_scales(btb: &Mat<f64>, variances: &[f64], tau_columns: usize) -> (Vec<f64>, f64) {
    let (k, total) = (variances.len(), btb.nrows());
    let mut sd: Vec<f64> = variances.iter().map(|v| v.sqrt()).collect();
    let tau = (0..k).map(|i| btb[(i, i)] * variances[i]).sum::<f64>() / tau_columns.max(1) as f64;
    for j in k..total {
        let d = btb[(j, j)];
        sd.push(if d > 0.0 && tau > 0.0 { (tau / d).sqrt() } else { 1.0 });
    }
    (sd, tau)
}

/// Applies column scales to normal equations (B^T B becomes M, lower triangle).
fn scaled(normal: Normal, sd: &[f64]) -> (Mat<f64>, Mat<f64>, Vec<f64>, usize) {
    let k = sd.len();
    let mut m = normal.btb;
    for j in 0..k {
        for i in j..k {
            m[(i, j)] *= sd[i] * sd[j];
        }
    }
    let rhs = Mat::from_fn(k, normal.bty.ncols(), |i, c| sd[i] * normal.bty[(i, c)]);
    (m, rhs, normal.yty, normal.n_obs)
}

/// Standardises the normal equations in place (B^T B becomes M, lower triangle). `variances`
/// covers the penalised columns; any further columns of `normal` are unpenalised nuisances.
fn standardise(normal: Normal, variances: &[f64]) -> Standardised {
    standardise_over(normal, variances, variances.len())
}

/// `standardise` with tau taken over `tau_columns` columns (`System::unknowns`).
fn standardise_over(normal: Normal, variances: &[f64], tau_columns: usize) -> Standardised {
    let (sd, tau) = column_scales(&normal.btb, variances, tau_columns);
    let total = sd.len();
    let (m, rhs, yty, n_obs) = scaled(normal, &sd);
    Standardised { m, pen: variances.len(), work: std::cell::RefCell::new(Mat::zeros(total, total)), factored_at: std::cell::Cell::new(f64::NAN), rhs, sd, tau, yty, n_obs }
}

/// Cholesky-factorises `a` in place (its lower triangle); false when it is not positive definite
/// or the factor is not finite.
pub(crate) fn cholesky_factor_in_place(a: faer::MatMut<'_, f64>) -> bool {
    cholesky_factor_in_place_with(a, Par::rayon(0))
}

/// `cholesky_factor_in_place` with the given parallelism (`Par::Seq` where the caller already
/// runs one factorisation per thread).
pub(crate) fn cholesky_factor_in_place_with(mut a: faer::MatMut<'_, f64>, par: Par) -> bool {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::cholesky::llt;
    let k = a.nrows();
    let mut buf = MemBuffer::new(llt::factor::cholesky_in_place_scratch::<f64>(k, par, Default::default()));
    llt::factor::cholesky_in_place(a.as_mut(), Default::default(), par, MemStack::new(&mut buf), Default::default()).is_ok() && (0..k).all(|i| a[(i, i)].is_finite() && a[(i, i)] > 0.0)
}

/// Cholesky-factorises `a` in place (its lower triangle) and solves a x = rhs for every column.
/// Returns x with (log det a, max L_ii, min L_ii); None when `a` is not positive definite or the
/// result is not finite.
pub(crate) fn cholesky_solve(mut a: faer::MatMut<'_, f64>, rhs: Mat<f64>) -> Option<(Mat<f64>, (f64, f64, f64))> {
    if !cholesky_factor_in_place(a.as_mut()) {
        return None;
    }
    let (mut logdet, mut dmax, mut dmin) = (0.0, 0.0f64, f64::INFINITY);
    for i in 0..a.nrows() {
        let d = a[(i, i)];
        logdet += 2.0 * d.ln();
        dmax = dmax.max(d);
        dmin = dmin.min(d);
    }
    let mut g = rhs;
    posterior::cholesky_solve_in_place(a.as_ref(), g.as_mut());
    if !logdet.is_finite() || !(0..g.nrows()).all(|i| (0..g.ncols()).all(|c| g[(i, c)].is_finite())) {
        return None;
    }
    Some((g, (logdet, dmax, dmin)))
}

/// Factorises M + lambda I in the work buffer (Cholesky, in place) and solves for every channel.
fn factor_and_solve(s: &Standardised, lambda: f64) -> Option<Eval> {
    let k = s.sd.len();
    let mut a = s.work.borrow_mut();
    for j in 0..k {
        for i in j..k {
            a[(i, j)] = s.m[(i, j)];
        }
        a[(j, j)] += if j < s.pen { lambda } else { NUISANCE_RIDGE * s.tau };
    }
    s.factored_at.set(f64::NAN);
    let (g, (logdet, dmax, dmin)) = cholesky_solve(a.as_mut(), s.rhs.clone())?;
    s.factored_at.set(lambda);
    let q = (0..s.rhs.ncols())
        .map(|c| {
            let fit: f64 = (0..k).map(|i| g[(i, c)] * s.rhs[(i, c)]).sum();
            (s.yty[c] - fit).max(s.yty[c] * 1e-15).max(f64::MIN_POSITIVE)
        })
        .collect();
    Some(Eval { g, logdet, q, cond: (dmax / dmin).powi(2) })
}

/// The dense path's name in reports.
pub const DENSE: &str = "dense Cholesky (faer), one factorisation for all channels";
/// The iterative path's name in reports.
pub const ITERATIVE: &str = "conjugate gradients on factored f32 B, prior + Jacobi preconditioner, all channels per product";

/// Scores of regularisation levels (relative to trace(M)/K): (lambda, -2 log evidence, GCV) each,
/// for diagnostics and the error-against-regularisation studies.
pub fn scan(normal: Normal, variances: &[f64], lambdas_relative: &[f64]) -> Option<Vec<(f64, f64, f64)>> {
    let s = standardise(normal, variances);
    let sp = Spectral::new(&s.m, &s.rhs, &s.yty, s.n_obs)?;
    Some(lambdas_relative.iter().map(|&l| (l, sp.neg_log_evidence(l * s.tau), sp.gcv(l * s.tau))).collect())
}

/// Solves for every channel with the noise level as specified.
pub fn solve(normal: Normal, variances: &[f64], noise: NoiseSpec) -> Result<Solution> {
    solve_over(normal, variances, variances.len(), noise)
}

/// `solve` with the level's unit tau taken over `tau_columns` columns (`System::unknowns`: a
/// 2-D scene's span is solved with the Fourier K's unit, so that a relative level means the same).
fn solve_over(normal: Normal, variances: &[f64], tau_columns: usize, noise: NoiseSpec) -> Result<Solution> {
    let k = variances.len();
    let channels = normal.bty.ncols();
    let s = standardise_over(normal, variances, tau_columns);
    let mut warnings = Vec::new();
    if !(s.tau > 0.0) || !s.tau.is_finite() {
        warnings.push("the transfer is zero (fully opaque occluder?): returning the prior mean".to_string());
        return Ok(Solution {
            coef: vec![vec![0.0; k]; channels],
            lambda_relative: f64::INFINITY,
            lambda_absolute: f64::INFINITY,
            solver: "none".into(),
            iterative: None,
            noise_sigma: s.yty.iter().map(|y| (y / s.n_obs as f64).sqrt()).collect(),
            prior_scale: vec![0.0; channels],
            condition_estimate: 1.0,
            noise_mode: "none: zero transfer".into(),
            factorisations: 0,
            fallback: None,
            warnings,
            background_order: None,
            background: vec![Vec::new(); channels],
            cross_validation: None,
            posterior: None,
            tv: None,
        });
    }
    if s.yty.iter().all(|&y| y == 0.0) {
        warnings.push("the observation is zero everywhere: the estimate is the prior mean".to_string());
    }
    let n = s.n_obs as f64;
    let mut tries = 0usize;
    let mut used_floor = false;
    // The chosen lambda, how it was chosen, and the factorisation already made there (if any).
    let (lam_rel, mode, chosen) = match noise {
        NoiseSpec::Lambda(l) => (l, "fixed regularisation".to_string(), None),
        NoiseSpec::Auto | NoiseSpec::Evidence | NoiseSpec::CrossValidation => {
            let (x, e) = choose_lambda(&s, NoiseSpec::Auto, &mut tries)?;
            (10f64.powf(x), "auto (marginal likelihood)".to_string(), Some(e))
        }
        NoiseSpec::Sigma(sig) => {
            // Truncation to K components is model error that acts as noise: a given s below the
            // floor the data show would overfit (and s = 0 would interpolate), so the floor wins.
            let (x, e) = choose_lambda(&s, NoiseSpec::Auto, &mut tries)?;
            let floor = e.q.iter().map(|q| (q / n).sqrt()).fold(0.0, f64::max);
            if sig < floor {
                used_floor = true;
                warnings.push(format!("the given noise s = {sig:.3e} is below the data's noise floor {floor:.3e} (model error of the K-component fit); using the floor"));
                (10f64.powf(x), format!("given s = {sig:.3e} below the noise floor: marginal likelihood"), Some(e))
            } else {
                let (x, e) = choose_lambda(&s, noise, &mut tries)?;
                (10f64.powf(x), "given; prior scale by marginal likelihood".to_string(), Some(e))
            }
        }
    };
    let mut eval = |lam_rel: f64| {
        tries += 1;
        factor_and_solve(&s, lam_rel * s.tau)
    };
    // Final factorisation, with jitter if it is not positive definite.
    let mut lam = lam_rel;
    let mut fallback = None;
    let mut found = chosen.or_else(|| eval(lam));
    let mut jitters = 0;
    while found.is_none() && jitters < 16 {
        lam = (lam * 10.0).max(1e-12);
        jitters += 1;
        found = eval(lam);
    }
    let Some(e) = found else {
        return Err(Error::numerical("solve", "the system stayed singular after 16 decades of added jitter"));
    };
    if jitters > 0 {
        fallback = Some(format!("Cholesky failed at lambda = {lam_rel:.3e}; succeeded with jitter, lambda = {lam:.3e} (relative)"));
    }
    let coef: Vec<Vec<f64>> = (0..channels).map(|c| (0..k).map(|i| s.sd[i] * e.g[(i, c)]).collect()).collect();
    let noise_sigma: Vec<f64> = match noise {
        NoiseSpec::Sigma(sig) if !used_floor => vec![sig; channels],
        _ => e.q.iter().map(|q| (q / n).sqrt()).collect(),
    };
    let prior_scale = noise_sigma.iter().zip(&e.q).map(|(sig, q)| {
        if *sig > 0.0 { sig / (lam * s.tau).sqrt() } else { (q / n).sqrt() / (lam * s.tau).sqrt() }
    }).collect();
    let total = s.sd.len();
    let tau = s.tau;
    let background: Vec<Vec<f64>> = (0..channels).map(|c| (k..total).map(|i| s.sd[i] * e.g[(i, c)]).collect()).collect();
    let background_order = (0..=background::MAX_ORDER).find(|&o| total > k && background::count(o) == total - k);
    let posterior = Some(std::sync::Arc::new(keep_posterior(s, e.g, lam, noise_sigma.clone())));
    Ok(Solution { coef, lambda_relative: lam, lambda_absolute: lam * tau, solver: DENSE.into(), iterative: None, noise_sigma, prior_scale, condition_estimate: e.cond, noise_mode: mode, factorisations: tries, fallback, warnings, background_order, background, cross_validation: None, posterior, tv: None })
}

/// A solution of a 2-D scene's span carried to the Fourier coefficients (f = Q z per channel),
/// its posterior marked as held in the span's coordinates.
fn lifted_from_span(mut sol: Solution, span: &std::sync::Arc<SceneSpan>) -> Result<Solution> {
    sol.coef = sol.coef.iter().map(|z| span.lift(z)).collect();
    if let Some(post) = sol.posterior.as_mut() {
        std::sync::Arc::get_mut(post).ok_or_else(|| Error::numerical("solve", "the span solve's posterior is shared"))?.set_span(span.clone());
    }
    Ok(sol)
}

/// The posterior a dense solve leaves: its standardised system at lambda (relative), the MAP
/// `g`, and the factor of H when the work buffer still holds it (the last factorisation was
/// at lambda; otherwise it is formed when first needed).
fn keep_posterior(s: Standardised, g: Mat<f64>, lambda_relative: f64, noise_sigma: Vec<f64>) -> posterior::Posterior {
    let lam = lambda_relative * s.tau;
    let total = s.sd.len();
    let current = s.factored_at.get() == lam;
    let ridge = (0..total).map(|j| if j < s.pen { lam } else { NUISANCE_RIDGE * s.tau }).collect();
    let Standardised { m, work, rhs, sd, yty, n_obs, pen, .. } = s;
    let factor = current.then(|| {
        let mut l = work.into_inner();
        for j in 0..total {
            for i in 0..j {
                l[(i, j)] = 0.0;
            }
        }
        l
    });
    let prior_sd = sd[..pen].to_vec();
    posterior::Posterior::exact(posterior::StandardisedSystem { m, rhs, yty, n_obs, ridge, sd }, g, factor, prior_sd, noise_sigma)
}

/// The normal equations restricted to their first `cols` columns.
fn truncated(n: &Normal, cols: usize) -> Normal {
    Normal { btb: n.btb.subrows(0, cols).subcols(0, cols).to_owned(), bty: n.bty.subrows(0, cols).to_owned(), yty: n.yty.clone(), n_obs: n.n_obs }
}

/// Solves a system, choosing the noise level (and, among the system's candidates, the
/// background's order) by block cross-validation when the noise is `Auto` or
/// `CrossValidation` and the system carries folds; as `solve` otherwise.
pub fn solve_system(mut sys: System, variances: &[f64], noise: NoiseSpec) -> Result<Solution> {
    let k = variances.len();
    let use_cv = matches!(noise, NoiseSpec::Auto | NoiseSpec::CrossValidation) && !sys.folds.is_empty();
    if !use_cv {
        let cross = noise == NoiseSpec::CrossValidation;
        let normal = if sys.reduction.is_some() { sys.fourier_normal() } else { sys.normal };
        // No folds to cross-validate the background with: the information criterion chooses
        // among the candidates, where there are several.
        let (normal, note) = if sys.candidates.len() > 1 {
            let (chosen, _) = background::choose_by_bic(&normal, variances, &sys.candidates)?;
            let order = sys.candidates[chosen];
            let cols = k + order.map_or(0, background::count);
            (if cols == normal.btb.ncols() { normal } else { truncated(&normal, cols) }, Some(background::bic_note(order)))
        } else {
            (normal, None)
        };
        let mut sol = solve(normal, variances, if cross { NoiseSpec::Evidence } else { noise })?;
        sol.noise_mode.push_str(note.as_deref().unwrap_or(""));
        if cross {
            sol.warnings.push("--noise cv needs wall folds, which this run does not carry (the iterative path, or a wall too small to cut into blocks): the marginal likelihood chose the noise level".into());
        }
        return Ok(sol);
    }
    // The folds are standardised in place (not copied): the solve goes on without them.
    let folds = std::mem::take(&mut sys.folds);
    let n_folds = folds.len();
    let Some((tried, chosen, tries)) = crossval::choose_with_folds(&sys, folds, variances)? else {
        return solve(sys.fourier_normal(), variances, NoiseSpec::Evidence);
    };
    let c = &tried[chosen];
    let mut sol = match &sys.reduction {
        // A 2-D scene: solved in its span (r unknowns, what the search factorised) and lifted to
        // the Fourier coefficients, f = Q z (exact: the data and the prior see f only through
        // the span); the posterior keeps the span's coordinates.
        Some(span) => {
            let (unknowns, tau_columns) = sys.unknowns(variances);
            let cols = unknowns.len() + c.background_order.map_or(0, background::count);
            let sol = solve_over(truncated(&sys.normal, cols), &unknowns, tau_columns, NoiseSpec::Lambda(c.lambda_relative))?;
            lifted_from_span(sol, span)?
        }
        None => {
            let cols = k + c.background_order.map_or(0, background::count);
            solve(truncated(&sys.normal, cols), variances, NoiseSpec::Lambda(c.lambda_relative))?
        }
    };
    let wf = sys.wall_folds.as_ref();
    sol.noise_mode = format!(
        "auto (block cross-validation: {} folds of {} x {} wall blocks; background {})",
        n_folds, wf.map_or(0, |f| f.blocks[0]), wf.map_or(0, |f| f.blocks[1]),
        c.background_order.map_or("none".to_string(), |o| format!("of degree {o}"))
    );
    sol.factorisations += tries;
    sol.cross_validation = Some(CvReport { folds: n_folds, blocks: wf.map_or([0, 0], |f| f.blocks), candidates: tried, chosen, unknowns: sys.reduction.as_ref().map_or(k, |sp| sp.rank()) });
    Ok(sol)
}

#[cfg(test)]
#[path = "mod_tests.rs"]
mod tests;

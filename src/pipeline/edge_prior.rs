//! `--prior tv` and `--prior nonneg`: the Gaussian MAP refined by total variation of views with
//! non-negativity, or by non-negativity alone (`solve::tv`): on the dense solve's whole system, or
//! on the iterative path's leading block around its MAP.

use serde::Serialize;

use faer::Mat;

use crate::basis::leading_views::LeadingViews;
use crate::basis::Operator;
use crate::error::{Error, Result};
use crate::solve::tv::{self, TvOptions};
use crate::solve::posterior::{cholesky_factor, cholesky_solve_in_place, StandardisedSystem};
use crate::solve::Solution;
use crate::views;

/// The prior of a reconstruction (`--prior`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum PriorChoice {
    /// The paper's Gaussian prior (dimensionality-gap manifold x 1/f^gamma texture): linear, fast.
    Gaussian,
    /// The Gaussian prior plus total variation of views and non-negativity.
    Tv,
    /// The Gaussian prior with the views kept non-negative (radiance is), no TV term: the
    /// Gaussian MAP constrained to the physical cone, with no weight to choose.
    NonNegative,
}

impl PriorChoice {
    /// Whether the prior refines the Gaussian MAP by ADMM (the dense path's whole system, or the
    /// iterative path's leading block).
    pub fn is_constrained(self) -> bool {
        self != PriorChoice::Gaussian
    }

    /// The prior the command line names `flag` (`--prior`), None for any other word.
    pub fn from_flag(flag: &str) -> Option<PriorChoice> {
        [PriorChoice::Gaussian, PriorChoice::NonNegative, PriorChoice::Tv].into_iter().find(|p| p.flag() == flag)
    }

    /// How the command line names it.
    pub fn flag(self) -> &'static str {
        match self {
            PriorChoice::Gaussian => "gaussian",
            PriorChoice::Tv => "tv",
            PriorChoice::NonNegative => "nonneg",
        }
    }
}

/// Replaces the Gaussian MAP of `solution` by the constrained one of `prior` (`Tv` or
/// `NonNegative`): TV and non-negativity act on the scene in 2-D (`single_depth`) and on the
/// montage's views in 4-D. The coefficients and the background are replaced, `solution.tv` says
/// how the weight was chosen (zero for `NonNegative`); the posterior (error bars) stays the
/// Gaussian one. The dense path's system (the posterior's) is refined whole.
pub fn apply_tv(op: &Operator<'_>, solution: &mut Solution, single_depth: bool, prior: PriorChoice) -> Result<()> {
    let Some((post, (sys, g0))) = solution.posterior.as_deref().and_then(|p| p.system.as_ref().map(|s| (p, s))) else {
        return Err(Error::Refused(format!("--prior {}: this solve kept no system to refine (the transfer is zero: the prior mean alone); check the rig's occluder and the observation", prior.flag())));
    };
    let cells = tv_cells(op, single_depth);
    let scene = op.transport.scene;
    // Fourier coordinates: the iterations' products by scene FFTs.
    let fast = post.span().is_none().then(|| LeadingViews::new(op, &cells, op.cols()));
    // The views' maps of the posterior's coordinates: in a 2-D scene's span its `scene`; in
    // Fourier coordinates only where the ADMM reads them.
    let views: Vec<_>;
    let maps = match post.span() {
        Some(sp) => std::slice::from_ref(&sp.scene),
        None if tv::needs_view_matrices(cells.len() * scene.len(), sys.m.nrows(), true) => {
            views = cells.iter().map(|&n| op.view_matrix(n)).collect();
            &views[..]
        }
        None => &[],
    };
    let set = tv::ViewSet { maps, cells, nx: scene.nx, ny: scene.ny, offset: None, fast: fast.as_ref() };
    let (g, report) = tv::solve_tv(sys, g0, set, post.prior_sd(), &solution.noise_sigma, options(prior))?;
    let k = post.prior_sd().len();
    for (c, coef) in solution.coef.iter_mut().enumerate() {
        let x: Vec<f64> = (0..k).map(|i| sys.sd[i] * g[(i, c)]).collect();
        *coef = post.coefficients(&x);
    }
    for (c, bg) in solution.background.iter_mut().enumerate() {
        for (j, v) in bg.iter_mut().enumerate() {
            *v = sys.sd[k + j] * g[(k + j, c)];
        }
    }
    finish(solution, report, prior);
    Ok(())
}

/// `apply_tv` on the iterative path: the leading block's unknowns refined around the
/// conjugate-gradient MAP, the others held at it. `lead` is the leading block's system around
/// that MAP (`solve::Recycled::leading_system`), whose Gaussian part is the exact posterior
/// precision of those unknowns; TV and non-negativity act on the whole views (the held
/// components' part is the views' offset). The caller refits a projected background.
pub fn apply_tv_leading(op: &Operator<'_>, solution: &mut Solution, lead: &StandardisedSystem, single_depth: bool, prior: PriorChoice) -> Result<()> {
    let (l, ch) = (lead.m.nrows(), solution.coef.len());
    let cells = tv_cells(op, single_depth);
    let scene = op.transport.scene;
    // The views of the whole MAP: the offset the block's change d adds to.
    let k = op.cols();
    let coef = Mat::from_fn(k, ch, |i, c| solution.coef[c][i]);
    let offset = LeadingViews::new(op, &cells, k).apply(coef.as_ref(), &vec![1.0; k]);
    drop(coef);
    let maps: Vec<Mat<f64>> = if tv::needs_view_matrices(cells.len() * scene.len(), l, true) { cells.iter().map(|&n| op.view_matrix_leading(n, l)).collect() } else { Vec::new() };
    let fast = LeadingViews::new(op, &cells, l);
    let set = tv::ViewSet { maps: &maps, cells, nx: scene.nx, ny: scene.ny, offset: Some(offset), fast: Some(&fast) };
    // The Gaussian part's own minimiser in the change: H d0 = rhs - lambda g, CG's residual in
    // the block's rows (zero where CG met its tolerance exactly).
    let mut d0 = Mat::from_fn(l, ch, |i, c| lead.rhs[(i, c)] - lead.ridge[i] * if lead.sd[i] > 0.0 { solution.coef[c][i] / lead.sd[i] } else { 0.0 });
    // H's factor: the posterior's where it holds one of this block (its error bars read it too).
    let own;
    let factor = match solution.posterior.as_deref().and_then(|p| p.factor()).filter(|f| f.nrows() == l) {
        Some(f) => f,
        None => {
            own = cholesky_factor(&lead.h()).ok_or_else(|| Error::numerical("tv", "the leading block's precision is not positive definite"))?;
            &own
        }
    };
    cholesky_solve_in_place(factor.as_ref(), d0.as_mut());
    let (d, report) = tv::solve_tv(lead, &d0, set, &lead.sd, &solution.noise_sigma, options(prior))?;
    for (c, coef) in solution.coef.iter_mut().enumerate() {
        for i in 0..l {
            coef[i] += lead.sd[i] * d[(i, c)];
        }
    }
    finish(solution, report, prior);
    Ok(())
}

/// The ADMM's options for `prior`: non-negativity alone is its first solve (weight zero), no
/// weight search.
fn options(prior: PriorChoice) -> TvOptions {
    match prior {
        PriorChoice::NonNegative => TvOptions { max_levels: 0, ..TvOptions::default() },
        _ => TvOptions::default(),
    }
}

/// The views TV acts on: the centre one in 2-D (the scene), the montage's in 4-D.
fn tv_cells(op: &Operator<'_>, single_depth: bool) -> Vec<usize> {
    views::view_cells(&op.transport.wall, if single_depth { 1 } else { super::MONTAGE_VIEWS })
}

/// The report and the warning of an ADMM that stopped at its cap.
fn finish(solution: &mut Solution, report: tv::TvReport, prior: PriorChoice) {
    if !report.converged {
        solution.warnings.push(format!("--prior {}: ADMM stopped after its iteration cap at relative residuals {:.1e} / {:.1e} (tolerance {:.0e})", prior.flag(), report.final_residuals[0], report.final_residuals[1], options(prior).tolerance));
    }
    solution.tv = Some(report);
}

//! `--prior tv` and `--prior nonneg`: the Gaussian MAP refined by total variation of views with
//! non-negativity, or by non-negativity alone (`solve::tv`), on the system the dense solve leaves.

use serde::Serialize;

use crate::basis::Operator;
use crate::error::{Error, Result};
use crate::solve::tv::{self, TvOptions};
use crate::solve::Solution;
use crate::views;

/// The prior of a reconstruction (`--prior`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum PriorChoice {
    /// The paper's Gaussian prior (dimensionality-gap manifold x 1/f^gamma texture): linear, fast.
    Gaussian,
    /// The Gaussian prior plus total variation of views and non-negativity (dense path).
    Tv,
    /// The Gaussian prior with the views kept non-negative (radiance is), no TV term: the
    /// Gaussian MAP constrained to the physical cone, with no weight to choose (dense path).
    NonNegative,
}

impl PriorChoice {
    /// Whether the prior refines the Gaussian MAP by ADMM (and so needs the dense path's system).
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
/// Gaussian one.
pub fn apply_tv(op: &Operator<'_>, solution: &mut Solution, single_depth: bool, prior: PriorChoice) -> Result<()> {
    let Some((post, (sys, g0))) = solution.posterior.as_deref().and_then(|p| p.system.as_ref().map(|s| (p, s))) else {
        return Err(Error::Refused(format!("--prior {} needs the dense solver's system (this run took conjugate gradients); use --solver dense or a smaller --components", prior.flag())));
    };
    // Non-negativity alone: the ADMM's first solve (weight zero), no weight search.
    let opts = match prior {
        PriorChoice::NonNegative => TvOptions { max_levels: 0, ..TvOptions::default() },
        _ => TvOptions::default(),
    };
    let wall = op.transport.wall;
    let cells = if single_depth { views::view_cells(&wall, 1) } else { views::view_cells(&wall, super::MONTAGE_VIEWS) };
    // The views' maps of the posterior's coordinates: in a 2-D scene's span its `scene`.
    let views: Vec<_>;
    let maps = match post.span() {
        Some(sp) => std::slice::from_ref(&sp.scene),
        None => {
            views = cells.iter().map(|&n| op.view_matrix(n)).collect();
            &views[..]
        }
    };
    let scene = op.transport.scene;
    let (g, report) = tv::solve_tv(sys, g0, maps, cells, scene.nx, scene.ny, post.prior_sd(), &solution.noise_sigma, opts)?;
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
    if !report.converged {
        solution.warnings.push(format!("--prior {}: ADMM stopped after its iteration cap at relative residuals {:.1e} / {:.1e} (tolerance {:.0e})", prior.flag(), report.final_residuals[0], report.final_residuals[1], opts.tolerance));
    }
    solution.tv = Some(report);
    Ok(())
}

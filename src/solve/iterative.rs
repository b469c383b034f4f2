//! The iterative path end to end: what is prepared once per calibration (B, the prior, the
//! leading block's B^T B), the choice of the noise level on the leading components, the
//! conjugate-gradient solve, and the re-solve of a new capture with the same calibration.

use faer::Mat;

use super::cg::{adjoint_of, CgOptions, CgSystem, Directions};
use super::posterior::{LeadingBlock, Posterior, StandardisedSystem};
use super::{solve, NoiseSpec, Solution, ITERATIVE};
use crate::basis::Products;
use crate::error::{Error, Result};

/// Unknowns of the leading subproblem on which the iterative path chooses the noise level, and
/// whose exact inverse is the leading block of the preconditioner (the least, see `leading_for`).
pub const LEADING_COMPONENTS: usize = 2000;

/// The leading block for K unknowns when none is given: 0.3 K between 2000 and 4000. Measured
/// (docs/performance.md): at the paper's scale, K = 10^4, 2000 leading components take 40
/// iterations and leave the views 0.18 dB below the dense solve, 3000 take 30 and 0.08 dB, for
/// 2 s more (the noise level chosen on more components is nearer the full problem's); at 4x,
/// K = 10^5, 4000 halve the iterations (114 -> 53) for 10 s more of Gram matrix and factorisations.
pub fn leading_for(k: usize) -> usize {
    (k * 3 / 10).clamp(LEADING_COMPONENTS, 2 * LEADING_COMPONENTS).min(k)
}

/// The leading block's size for K unknowns where `requested` were asked for (`--cg-leading`;
/// 0: `leading_for(K)`), between 1 and K.
pub fn leading_size(requested: usize, k: usize) -> usize {
    if requested == 0 { leading_for(k) } else { requested }.clamp(1, k.max(1))
}

/// The leading block on which a stiff system's noise level is chosen again (`Prepared::solve`):
/// twice the first, at most 6000 and K. The leading problem's lambda comes out low, more so the
/// cleaner the data (paper rig, 25 spheres, 40 dB, K = 10^4: 4.7e-5 on 3000 components, 7.8e-5
/// on 6000, 9.3e-5 dense; views 18.14, 19.17 and 19.59 dB), and a low lambda also means a stiff
/// system, which the larger block preconditions better: 185 iterations instead of 575 (with
/// `--cg-leading 6000` from the start, the same 36 s; choosing on 3000 first and then on 6000
/// costs 10 to 16 s more at the paper's scale).
pub fn grown_leading(l: usize, k: usize) -> usize {
    (2 * l).min(3 * LEADING_COMPONENTS).max(l).min(k)
}

/// Search directions kept per solve for re-solves (K x this many, twice, f64).
const KEPT_DIRECTIONS: usize = 240;

/// lambda (relative to trace(M) / K) below which the stopping tolerance is tightened.
const STIFF_LAMBDA: f64 = 1e-3;

/// The residual tolerance scaled for the system's stiffness: the error left in the unknowns is
/// up to |r| / lambda, so a clean observation (small lambda) needs a smaller residual for the
/// same view quality. Measured on the paper's rig with 25 spheres at 40 dB (lambda = 3.8e-5):
/// a residual of 1e-4 left the views at 12.0 dB against 19.5 dB dense; 1e-5 gave 19.4 dB. The
/// tolerance is multiplied by lambda / STIFF_LAMBDA, at most 1 and at least 1e-2 (f32 products
/// do not get much below a relative residual of 1e-6).
pub fn effective_tolerance(tolerance: f64, lambda_relative: f64) -> f64 {
    tolerance * (lambda_relative / STIFF_LAMBDA).clamp(1e-2, 1.0)
}

/// The iterative solver prepared for one calibration: everything that does not depend on the
/// capture.
pub struct Prepared<'a> {
    b: &'a dyn Products,
    variances: Vec<f64>,
    /// Diagonal of B^T B.
    norms: Vec<f64>,
    /// trace(M) / K, the unit of lambda_relative.
    tau: f64,
    /// B^T B of the leading components (f64, lower triangle used).
    lead_btb: Mat<f64>,
    /// The unit in which lambda's stiffness is judged (`STIFF_LAMBDA`, `effective_tolerance`):
    /// tau, or the unprojected B's trace / K where a background is projected out of B (the
    /// thresholds were measured in it; the projection removes B's smooth part, so its own tau
    /// is smaller and the same level would look less stiff).
    stiffness_unit: f64,
}

/// What a solve leaves for re-solving another capture with the same calibration: lambda, the
/// preconditioned system and the search directions.
pub struct Recycled<'p, 'a> {
    prepared: &'p Prepared<'a>,
    system: CgSystem<'a>,
    directions: Directions,
    noise: NoiseSpec,
}

impl<'a> Prepared<'a> {
    /// Prepares the solve for B and the prior variances of its columns, with a leading block of
    /// `leading` components (0: `leading_for(K)`).
    pub fn new(b: &'a dyn Products, variances: &[f64], leading: usize) -> Prepared<'a> {
        Prepared::with_leading_gram(b, variances, b.leading_gram(leading_size(leading, variances.len())))
    }

    /// `new` with B's leading block's B^T B already formed (its size is the leading block's;
    /// lower triangle used).
    pub fn with_leading_gram(b: &'a dyn Products, variances: &[f64], lead_btb: Mat<f64>) -> Prepared<'a> {
        let k = variances.len();
        let norms = b.column_norms_squared();
        let tau = variances.iter().zip(&norms).map(|(d, c)| d * c).sum::<f64>() / k as f64;
        Prepared { b, variances: variances.to_vec(), norms, tau, lead_btb, stiffness_unit: tau }
    }

    /// Judges lambda's stiffness against `unit` (the unprojected B's trace / K) instead of this
    /// B's own tau.
    pub fn with_stiffness_unit(mut self, unit: f64) -> Prepared<'a> {
        if unit > 0.0 && unit.is_finite() {
            self.stiffness_unit = unit;
        }
        self
    }

    /// trace(M) / K: the unit of `NoiseSpec::Lambda`'s relative level on this system.
    pub fn tau(&self) -> f64 {
        self.tau
    }

    /// The MAP estimate by preconditioned conjugate gradients. The noise level (lambda) is
    /// chosen by the marginal likelihood of the leading components, solved densely: lambda in
    /// standardised units is s^2 / sigma_p^2, which does not depend on K, so it carries over to
    /// the full problem (it comes out somewhat low, as the leading problem has fewer unknowns
    /// to explain the data with: measured in docs/performance.md).
    pub fn solve<'p>(&'p self, channels: &[Vec<f64>], noise: NoiseSpec, opts: CgOptions) -> Result<(Solution, Recycled<'p, 'a>)> {
        let k = self.variances.len();
        if !(self.tau > 0.0) || !self.tau.is_finite() {
            // A zero transfer: the dense path's answer (the prior mean, with its warning).
            let zero = super::Normal { btb: Mat::zeros(1, 1), bty: Mat::zeros(1, channels.len()), yty: super::squared_norms(channels), n_obs: self.b.rows() };
            let mut sol = solve(zero, &[1.0], noise)?;
            sol.coef = vec![vec![0.0; k]; channels.len()];
            let system = CgSystem::new(self.b, &self.variances, &self.norms, 1.0);
            return Ok((sol, Recycled { prepared: self, system, directions: Directions::new(k, 0), noise }));
        }
        let mut warnings = Vec::new();
        let mut tries = 0;
        let bty = adjoint_of(self.b, channels);
        let mut grown: Option<Mat<f64>> = None;
        let mut lead_posterior = None;
        let (lambda, mode) = match noise {
            NoiseSpec::Lambda(l) => (l * self.tau, "fixed regularisation".to_string()),
            NoiseSpec::Auto | NoiseSpec::Evidence | NoiseSpec::CrossValidation | NoiseSpec::Sigma(_) => {
                let choose = |btb: &Mat<f64>| {
                    let lead = btb.nrows();
                    let normal = super::Normal { btb: btb.clone(), bty: Mat::from_fn(lead, channels.len(), |i, c| bty[(i, c)] as f64), yty: super::squared_norms(channels), n_obs: self.b.rows() };
                    solve(normal, &self.variances[..lead], noise)
                };
                let mut sub = choose(&self.lead_btb)?;
                tries = sub.factorisations;
                let first = self.lead_btb.nrows();
                let grow_to = grown_leading(first, k);
                if sub.lambda_absolute / self.stiffness_unit < STIFF_LAMBDA && grow_to > first {
                    // A stiff system: its lambda again on a larger leading block (see `grown_leading`).
                    let btb = self.b.leading_gram(grow_to);
                    sub = choose(&btb)?;
                    tries += sub.factorisations;
                    grown = Some(btb);
                }
                lead_posterior = sub.posterior.clone();
                warnings.extend(sub.warnings.iter().cloned());
                let lead = grown.as_ref().map_or(first, |b| b.nrows());
                let on = if lead < k { format!(" on the leading {lead} of {k} components") } else if grown.is_some() { format!(" on all {k} components") } else { String::new() };
                let why = if grown.is_some() { format!(" (grown from {first}: a stiff system)") } else { String::new() };
                (sub.lambda_absolute, format!("{}{on}{why}", sub.noise_mode))
            }
        };
        if !(lambda > 0.0 && lambda.is_finite()) {
            return Err(Error::numerical("solve", "the transfer is zero or the regularisation is not finite; use --solver dense for this case"));
        }
        let (system, _) = CgSystem::new(self.b, &self.variances, &self.norms, lambda).with_leading_block(grown.as_ref().unwrap_or(&self.lead_btb));
        let rhs = system.rhs_from(&bty);
        let mut directions = Directions::new(k, KEPT_DIRECTIONS);
        let opts = CgOptions { tolerance: effective_tolerance(opts.tolerance, lambda / self.stiffness_unit), ..opts };
        let (g, outcome) = system.solve(&rhs, opts, Some(&mut directions));
        directions.seal();
        let recycled = Recycled { prepared: self, system, directions, noise };
        let mut sol = recycled.solution(&g, channels, outcome, opts, mode, tries, warnings);
        sol.posterior = Some(std::sync::Arc::new(self.posterior(grown.as_ref().unwrap_or(&self.lead_btb), lambda, &sol.noise_sigma, lead_posterior)));
        Ok((sol, recycled))
    }
}

impl Recycled<'_, '_> {
    /// Solves for a new capture at the same lambda: the Galerkin solution in the kept search
    /// directions as the start, then conjugate gradients to the tolerance.
    pub fn resolve(&self, channels: &[Vec<f64>], opts: CgOptions) -> Result<Solution> {
        let rhs = self.system.rhs(channels);
        let (x0, r0) = self.system.galerkin(&self.directions, &rhs);
        let (g, outcome) = self.system.solve_from(&rhs, x0, r0, opts, None);
        Ok(self.solution(&g, channels, outcome, opts, "re-solve at the calibration's lambda".into(), 0, Vec::new()))
    }

    /// The system of the leading `h_lead.nrows()` unknowns around the MAP `g` (standardised,
    /// K x C) of `channels` (as B's rows see them), the others held at g: in the leading
    /// block's change d, |y - B f|^2 = yty - 2 d^T r + d^T M d with yty the MAP's misfit, r the
    /// data term's gradient's leading rows and M their Gram; `h_lead` is the posterior's
    /// leading precision M + lambda I (lower triangle), turned into M in place. What an
    /// edge-preserving prior refines on the iterative path (`pipeline::edge_prior`). Three
    /// passes over B (B^T y, the normal product, the forward one).
    pub fn leading_system(&self, g: &Mat<f64>, channels: &[Vec<f64>], h_lead: Mat<f64>) -> StandardisedSystem {
        let (l, lambda) = (h_lead.nrows(), self.system.lambda());
        let gradient = self.system.data_gradient(&self.system.rhs(channels), g);
        // `misfit` adds lambda |g|^2 (the profiled noise's numerator): the data term alone here.
        let yty = self.system.misfit(g, channels).iter().enumerate().map(|(c, q)| q - lambda * (0..g.nrows()).map(|i| g[(i, c)].powi(2)).sum::<f64>()).collect();
        let mut m = h_lead;
        for j in 0..l {
            m[(j, j)] -= lambda;
            m.col_as_slice_mut(j)[..j].iter_mut().for_each(|v| *v = 0.0);
        }
        let sd = self.prepared.variances[..l].iter().map(|v| v.sqrt()).collect();
        StandardisedSystem { m, rhs: gradient.subrows(0, l).to_owned(), yty, n_obs: self.prepared.b.rows(), ridge: vec![lambda; l], sd }
    }

    /// Lambda (absolute) of this system.
    pub fn lambda(&self) -> f64 {
        self.system.lambda()
    }

    #[allow(clippy::too_many_arguments)]
    fn solution(&self, g: &Mat<f64>, channels: &[Vec<f64>], outcome: super::cg::CgOutcome, opts: CgOptions, mode: String, tries: usize, mut warnings: Vec<String>) -> Solution {
        let (p, lambda) = (self.prepared, self.system.lambda());
        let n = p.b.rows() as f64;
        if !outcome.converged {
            let worst = outcome.relative_residual.iter().fold(0.0f64, |a, &b| a.max(b));
            warnings.push(format!("conjugate gradients stopped after {} iterations at relative residual {worst:.2e} (tolerance {:.0e}); raise --cg-max-iterations or use --solver dense", outcome.iterations, opts.tolerance));
        }
        let misfit = self.system.misfit(g, channels);
        let noise_sigma: Vec<f64> = match self.noise {
            NoiseSpec::Sigma(sig) if misfit.iter().all(|q| sig >= (q / n).sqrt()) => vec![sig; channels.len()],
            _ => misfit.iter().map(|q| (q / n).sqrt()).collect(),
        };
        let prior_scale = noise_sigma.iter().map(|s| s / lambda.sqrt()).collect();
        // A lower bound on the condition number: the largest diagonal entry over lambda.
        let diag_max = p.variances.iter().zip(&p.norms).map(|(d, c)| d * c).fold(0.0, f64::max);
        Solution {
            coef: self.system.coefficients(g),
            lambda_relative: lambda / p.tau,
            lambda_absolute: lambda,
            solver: ITERATIVE.into(),
            noise_sigma,
            prior_scale,
            condition_estimate: (diag_max + lambda) / lambda,
            noise_mode: mode,
            factorisations: tries,
            fallback: None,
            warnings,
            iterative: Some(outcome),
            background_order: None,
            background: vec![Vec::new(); channels.len()],
            cross_validation: None,
            posterior: None,
            tv: None,
        }
    }
}

impl Prepared<'_> {
    /// The posterior the iterative path can afford: the leading block `btb` (L x L) exactly at
    /// `lambda` (absolute, standardised) — the dense posterior the noise-level search left there
    /// (`lead`) when it ran, else H formed from `btb` — and the diagonal estimate
    /// 1 / (M_ii + lambda) for the other components. Nothing is factorised until error bars are
    /// asked for.
    fn posterior(&self, btb: &Mat<f64>, lambda: f64, noise_sigma: &[f64], lead: Option<std::sync::Arc<Posterior>>) -> Posterior {
        let l = btb.nrows();
        let sd: Vec<f64> = self.variances.iter().map(|v| v.sqrt()).collect();
        let block = match lead {
            Some(p) => LeadingBlock::Solved(p),
            None => LeadingBlock::Precision(Mat::from_fn(l, l, |i, j| if i >= j { sd[i] * sd[j] * btb[(i, j)] + if i == j { lambda } else { 0.0 } } else { 0.0 })),
        };
        let rest = (l..sd.len()).map(|i| 1.0 / (self.norms[i] * self.variances[i] + lambda)).collect();
        Posterior::leading_and_diagonal(block, sd, rest, noise_sigma.to_vec())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::basis::factored::FactoredB;
    use crate::basis::Operator;
    use crate::prior::{select, PriorParams};

    /// The leading block's system around the CG MAP is the misfit of the whole with the other
    /// unknowns held: for a change d of the leading 200 of 600, yty - 2 d^T r + d^T M d is
    /// |y - B (g + [d; 0])|^2 to the f32 products' rounding, with the posterior's block from the
    /// noise-level search (`Solved`) and from a fixed level (`Precision`) alike.
    #[test]
    fn the_leading_system_is_the_misfit_with_the_rest_held() {
        let rig = crate::app::demo::demo_rig().unwrap();
        let t = crate::transport::compute(&rig).unwrap();
        let scene = crate::app::demo::demo_scene().unwrap();
        let y = crate::sim::with_noise(crate::sim::observe_scene(&t, &scene, 1), 20.0, 7).noisy;
        let basis = select(&t.scene, &t.wall, &PriorParams::for_depths(rig.depth_range), 600);
        let op = Operator::new(&t, &basis);
        let b = FactoredB::build(&op);
        let prepared = Prepared::new(&b, &basis.column_variances(), 200);
        for noise in [NoiseSpec::Auto, NoiseSpec::Lambda(1e-2)] {
            let (sol, recycled) = prepared.solve(&y, noise, CgOptions::default()).unwrap();
            let post = sol.posterior.as_ref().unwrap();
            let h = post.leading_precision().expect("a leading block");
            assert_eq!(h.nrows(), 200);
            let sd = post.prior_sd();
            let (k, ch) = (sd.len(), y.len());
            let g = Mat::from_fn(k, ch, |i, c| sol.coef[c][i] / sd[i]);
            let lead = recycled.leading_system(&g, &y, h);
            let lambda = recycled.lambda();
            let data = |g: &Mat<f64>| -> Vec<f64> { recycled.system.misfit(g, &y).iter().enumerate().map(|(c, q)| q - lambda * (0..k).map(|i| g[(i, c)].powi(2)).sum::<f64>()).collect() };
            let d = Mat::from_fn(200, ch, |i, c| if (i * 7 + c * 3) % 3 == 0 { -2.0 * g[(i, c)] } else { 2.0 * g[(i, c)] });
            let moved = Mat::from_fn(k, ch, |i, c| g[(i, c)] + if i < 200 { d[(i, c)] } else { 0.0 });
            let (predicted, actual, at_map) = (lead.misfit(d.as_ref()), data(&moved), data(&g));
            for c in 0..ch {
                assert!((lead.yty[c] - at_map[c]).abs() <= 1e-9 * at_map[c], "{noise:?}: {} vs {}", lead.yty[c], at_map[c]);
                assert!(actual[c] > 1.1 * at_map[c], "{noise:?}: the change moves the misfit: {} against {}", actual[c], at_map[c]);
                assert!((predicted[c] - actual[c]).abs() < 1e-3 * actual[c], "{noise:?} channel {c}: predicted {} against {}", predicted[c], actual[c]);
            }
        }
    }

    /// A clean (40 dB) capture on the paper's rig with K = 3000 is stiff on the first leading
    /// block (2000): its lambda is chosen again on all 3000 components, which then precondition
    /// exactly (CG converges in a few iterations), while a 20 dB capture keeps the first block.
    #[test]
    fn stiff_systems_choose_lambda_on_a_grown_block() {
        let rig = crate::app::bench::Scale::Paper.rig().unwrap();
        let t = crate::transport::compute(&rig).unwrap();
        let scene = crate::app::demo::demo_scene().unwrap();
        let clean = crate::sim::observe_scene(&t, &scene, 2);
        let basis = select(&t.scene, &t.wall, &PriorParams::for_depths(rig.depth_range), 3000);
        let op = Operator::new(&t, &basis);
        let b = FactoredB::build(&op);
        let prepared = Prepared::new(&b, &basis.column_variances(), 0);
        let k = basis.n_real;
        let y = crate::sim::with_noise(clean.clone(), 40.0, 3).noisy;
        let (stiff, _) = prepared.solve(&y, NoiseSpec::Auto, CgOptions::default()).unwrap();
        assert!(stiff.lambda_relative < STIFF_LAMBDA, "40 dB is stiff here: {:e}", stiff.lambda_relative);
        assert!(stiff.noise_mode.ends_with(&format!("on all {k} components (grown from 2000: a stiff system)")), "{}", stiff.noise_mode);
        let outcome = stiff.iterative.as_ref().unwrap();
        assert!(outcome.converged && outcome.iterations <= 3, "{outcome:?}");
        let y = crate::sim::with_noise(clean, 20.0, 3).noisy;
        let (plain, _) = prepared.solve(&y, NoiseSpec::Auto, CgOptions::default()).unwrap();
        assert!(plain.lambda_relative >= STIFF_LAMBDA && plain.noise_mode.ends_with(&format!("on the leading 2000 of {k} components")), "{} at {:e}", plain.noise_mode, plain.lambda_relative);
    }
}

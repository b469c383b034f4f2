//! The iterative path's choices of noise level and wall background, then conjugate gradients
//! on all K unknowns with the chosen background projected out of B (`basis::projected`: the
//! joint MAP of scene and background). With `--noise cv` the level and the background are
//! cross-validated over wall blocks as on the dense path, but on the leading components
//! (densely: the K unknowns are too many); with `--noise auto` the level is the leading
//! block's marginal likelihood (`solve::iterative`) and the background is the one
//! `--background D` names, or under `--background auto` none or a plane per channel, by the
//! information criterion of the leading block's fits (`plane_if_it_pays`; none where the rig
//! has no occluder). Measured at the paper's
//! scale (two squares, K = 10^4): cross-validation on 2000 leading components chose the
//! evidence's level at 20 dB (20.70 against 20.72 dB) and a larger, better one under 20 %
//! ambient light at 30 dB (22.14 against 21.54 with no background), but took 34-38 s against
//! 10-21 s (41-47 s before the candidates shared their factorisations); on 1000 components it
//! under-regularised (0.25-0.4 dB below the evidence). So `auto` stays the evidence here; the
//! plane the criterion keeps there (session 24) takes that case to 22.49 dB at the evidence's
//! cost, and without ambient light it keeps none (22.86 dB, as before).
//!
//! The level carries over from the leading problem because in standardised unknowns it is
//! s^2 / sigma_p^2, which does not depend on K (the same argument as the marginal likelihood's
//! on the leading block, `solve::iterative`).

use super::systems::{dense_system, scaled_background, NO_BACKGROUND_WITHOUT_OCCLUDER};
use super::{cv_affordable, BackgroundChoice, ReconstructOptions};
use crate::basis::factored::FactoredB;
use crate::basis::projected::Projected;
use crate::basis::{Operator, Products};
use faer::Mat;
use crate::error::Result;
use crate::prior::Basis;
use crate::solve::background::{UNCHOSEN_BACKGROUNDS, UNCHOSEN_BACKGROUND_DEGREE};
use crate::solve::posterior::StandardisedSystem;
use crate::solve::{self, NoiseSpec, Solution, WallFolds};

/// Most leading components the iterative path cross-validates on (see the module's note).
pub const CV_LEADING: usize = 2000;

/// The leading components to cross-validate on for K unknowns and `candidates` background
/// models: CV_LEADING (or K if fewer), less while the search would exceed the budget of
/// `cv_affordable`; None below 100.
pub fn cv_leading(k: usize, candidates: usize) -> Option<usize> {
    let mut l = CV_LEADING.min(k);
    while l >= 100 && !cv_affordable(l, candidates) {
        l = l * 4 / 5;
    }
    (l >= 100).then_some(l)
}

/// B for conjugate gradients (with the chosen background projected out) and what the level
/// search on the leading components chose, for one calibration and its first capture.
pub struct IterativeProblem {
    /// The factored B, with the background's span projected out where one is estimated.
    pub b: Projected<FactoredB>,
    /// The cross-validated choice on the leading components (its solution: the level, the
    /// background's order, the candidates' scores), when it ran.
    pub choice: Option<Solution>,
    /// Leading components it ran on.
    pub leading: usize,
    /// trace(B^T B D) / K of B before the projection (where one is made): the unit a relative
    /// level is given and reported in, as on the dense path (whose background columns stand
    /// beside B's instead of being projected out of them).
    tau_unprojected: Option<f64>,
    /// The leading block's B^T B of `b`, where the background's choice formed it already
    /// (taken by the first `prepared`).
    lead_gram: std::cell::Cell<Option<Mat<f64>>>,
    /// What the information criterion chose, where it chose (for the report's noise mode).
    bic_note: Option<String>,
}

/// Chooses the level and background as `--noise` and `--background` ask (cross-validated on the
/// leading components where `--noise cv` and the wall has folds; else the level from the
/// leading block's marginal likelihood and the background the user gave, or under `auto` the
/// information criterion's) and
/// builds the factored B with that background projected out. `row_scale`: the Poisson-Gaussian
/// weights' square roots the rows of the transport already carry.
pub fn prepare(op: &Operator<'_>, basis: &Basis, observation: &[Vec<f64>], opts: &ReconstructOptions, row_scale: Option<&[f64]>, warnings: &mut Vec<String>, progress: &dyn Fn(&str)) -> Result<IterativeProblem> {
    let transport = op.transport;
    let candidates = opts.background.candidates().len();
    let cv_wanted = opts.noise == NoiseSpec::CrossValidation;
    let lead = cv_leading(basis.n_real, candidates).filter(|_| cv_wanted && WallFolds::new(&transport.wall).is_some());
    if cv_wanted && lead.is_none() {
        warnings.push("--noise cv needs a wall large enough to cut into blocks: the marginal likelihood of the leading components chose the noise level".into());
    }
    let (choice, order, leading) = match lead {
        Some(l) => {
            let lead_basis = basis.leading(l);
            let lead_op = Operator::new(transport, &lead_basis);
            let variances = lead_basis.column_variances();
            let lead_opts = ReconstructOptions { noise: NoiseSpec::CrossValidation, ..opts.clone() };
            let (system, how, _) = dense_system(&lead_op, observation, &variances, &lead_opts, row_scale, false, warnings)?;
            progress(&format!("solve: choosing the noise level{how} on the leading {} of {} components", lead_basis.n_real, basis.n_real));
            let sol = solve::solve_system(system, &variances, NoiseSpec::CrossValidation)?;
            let order = sol.background_order;
            (Some(sol), order, lead_basis.n_real)
        }
        None => {
            let order = match opts.background {
                BackgroundChoice::Degree(d) if transport.occluded => Some(d),
                BackgroundChoice::Degree(_) => {
                    warnings.push(NO_BACKGROUND_WITHOUT_OCCLUDER.into());
                    None
                }
                _ => None,
            };
            (None, order, 0)
        }
    };
    let factored = FactoredB::build(op);
    let unchosen = choice.is_none() && opts.background == BackgroundChoice::Auto && transport.occluded && solve::background::unchosen_candidates(&transport.wall).len() > 1;
    let (b, lead_gram, bic_note) = if unchosen {
        let leading = solve::leading_size(opts.cg.leading, basis.n_real);
        let (b, gram, order) = plane_if_it_pays(factored, &transport.wall, basis, observation, leading, row_scale)?;
        (b, Some(gram), Some(solve::background::bic_note(order)))
    } else {
        let b = match order {
            Some(o) => Projected::new(factored, scaled_background(&transport.wall, o, row_scale)),
            None => Projected::plain(factored),
        };
        (b, None, None)
    };
    let tau_unprojected = b.unprojected_norms().map(|norms| basis.column_variances().iter().zip(norms).map(|(d, c)| d * c).sum::<f64>() / basis.n_real as f64);
    Ok(IterativeProblem { b, choice, leading, tau_unprojected, lead_gram: std::cell::Cell::new(lead_gram), bic_note })
}

/// `--background auto` where nothing cross-validates: the plane (`UNCHOSEN_BACKGROUND_DEGREE`)
/// projected out of B where the information criterion of the leading block's fit prefers it to
/// none (`solve::background::choose_by_bic`, on the normal equations of the leading `leading`
/// columns beside the plane's orthonormal basis). Returns B, its leading block's B^T B (formed
/// once for both candidates) and the order chosen.
fn plane_if_it_pays(factored: FactoredB, wall: &crate::rig::Grid, basis: &Basis, observation: &[Vec<f64>], leading: usize, row_scale: Option<&[f64]>) -> Result<(Projected<FactoredB>, Mat<f64>, Option<usize>)> {
    let b = Projected::new(factored, scaled_background(wall, UNCHOSEN_BACKGROUND_DEGREE, row_scale));
    let lead = b.leading_with_background(leading, observation).ok_or_else(|| crate::error::Error::numerical("solve", "the background's columns were not projected"))?;
    let (gram, cl, bty, qty) = (lead.gram, lead.c, lead.bty, lead.qty);
    let (l, p, c) = (gram.nrows(), cl.ncols(), observation.len());
    let btb = Mat::from_fn(l + p, l + p, |i, j| match (i < l, j < l) {
        (true, true) => gram[(i, j)],
        (false, true) => cl[(j, i - l)],
        (true, false) => cl[(i, j - l)],
        (false, false) => if i == j { 1.0 } else { 0.0 },
    });
    let rhs = Mat::from_fn(l + p, c, |i, ch| if i < l { bty[(i, ch)] } else { qty[(i - l, ch)] });
    let normal = solve::Normal { btb, bty: rhs, yty: solve::squared_norms(observation), n_obs: b.rows() };
    let variances = basis.column_variances();
    let (chosen, _) = solve::background::choose_by_bic(&normal, &variances[..l], &UNCHOSEN_BACKGROUNDS)?;
    Ok(match UNCHOSEN_BACKGROUNDS[chosen] {
        Some(o) => {
            // The projected leading Gram: B_L^T B_L - C_L C_L^T.
            let mut projected = gram;
            faer::linalg::matmul::matmul(projected.as_mut(), faer::Accum::Add, cl.as_ref(), cl.transpose(), -1.0, faer::Par::rayon(0));
            (b, projected, Some(o))
        }
        None => (Projected::plain(b.into_inner()), gram, None),
    })
}

impl IterativeProblem {
    /// The iterative solver prepared on this problem's B with a leading block of `leading`
    /// components (0: `solve::leading_for`), its stiffness judged in the unprojected B's unit
    /// (`Prepared::with_stiffness_unit`). The leading block's Gram that `prepare` formed for the
    /// background's choice (of the same size, from the same `opts.cg.leading`) is moved in, not
    /// formed again.
    pub fn prepared(&self, variances: &[f64], leading: usize) -> solve::Prepared<'_> {
        let prepared = match self.lead_gram.take() {
            Some(gram) => solve::Prepared::with_leading_gram(&self.b, variances, gram),
            None => solve::Prepared::new(&self.b, variances, leading),
        };
        match self.tau_unprojected {
            Some(unit) => prepared.with_stiffness_unit(unit),
            None => prepared,
        }
    }

    /// The first capture's solve on `prepared` (made from this problem's `b`): the observation
    /// projected, at the level chosen here or as `noise` asks, the solution annotated with what
    /// was chosen; and what a re-solve of later captures reuses.
    pub fn solve<'p, 'a>(&self, prepared: &'p solve::Prepared<'a>, observation: &[Vec<f64>], noise: NoiseSpec, cg: crate::solve::cg::CgOptions) -> Result<(Solution, solve::Recycled<'p, 'a>)> {
        let (mut solution, recycled) = prepared.solve(&self.b.project(observation), self.noise(prepared, noise), cg)?;
        self.annotate(&mut solution, observation);
        Ok((solution, recycled))
    }

    /// The leading block's system around `solution`'s MAP (`Recycled::leading_system`, the
    /// observation projected as B's rows see it): what `--prior nonneg|tv` refines on this
    /// path. None where the posterior holds no leading precision.
    pub fn leading_system(&self, recycled: &solve::Recycled<'_, '_>, solution: &Solution, observation: &[Vec<f64>]) -> Option<StandardisedSystem> {
        let post = solution.posterior.as_ref()?;
        let h = post.leading_precision()?;
        let sd = post.prior_sd();
        let g = Mat::from_fn(sd.len(), solution.coef.len(), |i, c| if sd[i] > 0.0 { solution.coef[c][i] / sd[i] } else { 0.0 });
        Some(recycled.leading_system(&g, &self.b.project(observation), h))
    }

    /// The background fitted again to `solution`'s coefficients (after `--prior` changed them).
    pub fn refit_background(&self, solution: &mut Solution, observation: &[Vec<f64>]) {
        if self.b.has_background() {
            solution.background = self.b.background(observation, &solution.coef);
        }
    }

    /// The noise level to solve at: the cross-validated one (absolute, as `prepared`'s tau
    /// measures it), a fixed relative level converted from the unprojected B's unit, or the
    /// user's `noise` where no choice was made here.
    fn noise(&self, prepared: &solve::Prepared<'_>, noise: NoiseSpec) -> NoiseSpec {
        match (&self.choice, noise, self.tau_unprojected) {
            (Some(c), _, _) => NoiseSpec::Lambda(c.lambda_absolute / prepared.tau()),
            (None, NoiseSpec::Lambda(l), Some(tau)) => NoiseSpec::Lambda(l * tau / prepared.tau()),
            (None, noise, _) => noise,
        }
    }

    /// Writes what was chosen here into the full solve's solution: the mode, the
    /// cross-validation report, the background's order and coefficients (from the observation
    /// and the coefficients, `observation` as the rows of B see it).
    fn annotate(&self, solution: &mut Solution, observation: &[Vec<f64>]) {
        if let Some(tau) = self.tau_unprojected {
            solution.lambda_relative = solution.lambda_absolute / tau;
        }
        if let Some(c) = &self.choice {
            solution.noise_mode = format!("{} on the leading {} of {} components", c.noise_mode, self.leading, solution.coef.first().map_or(0, Vec::len));
            solution.cross_validation = c.cross_validation.clone();
            // The candidates' levels in the full system's unit, as the solution's own: they were
            // relative to the leading block's trace / L (one unit for all of them).
            let (lead_tau, tau) = (c.lambda_absolute / c.lambda_relative, solution.lambda_absolute / solution.lambda_relative);
            if let Some(report) = solution.cross_validation.as_mut().filter(|_| lead_tau.is_finite() && tau.is_finite() && tau > 0.0) {
                report.candidates.iter_mut().for_each(|cand| cand.lambda_relative *= lead_tau / tau);
            }
            solution.factorisations += c.factorisations;
            solution.warnings.extend(c.warnings.iter().cloned());
        }
        if let Some(note) = &self.bic_note {
            solution.noise_mode.push_str(note);
        }
        if self.b.has_background() {
            solution.background = self.b.background(observation, &solution.coef);
            solution.background_order = self.choice.as_ref().and_then(|c| c.background_order).or_else(|| {
                let p = solution.background.first().map_or(0, Vec::len);
                (0..=solve::background::MAX_ORDER).find(|&o| solve::background::count(o) == p)
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::{solve_observation, SolverChoice};

    /// A constant ambient offset per channel on the demo rig: the iterative path with
    /// `--background 0` estimates it with the scene and reaches the dense path's joint MAP
    /// (background and coefficients) at the same relative level; `--noise cv` cross-validates on the leading
    /// components and finds a background by itself.
    #[test]
    fn the_iterative_path_estimates_a_background_with_the_scene() {
        let rig = crate::app::demo::demo_rig().unwrap();
        let t = crate::transport::compute(&rig).unwrap();
        let scene = crate::app::demo::demo_scene().unwrap();
        let clean = crate::sim::observe_scene(&t, &scene, 1);
        let offsets: Vec<f64> = clean.iter().enumerate().map(|(c, y)| (0.3 + 0.1 * c as f64) * y.iter().sum::<f64>() / y.len() as f64).collect();
        let lit: Vec<Vec<f64>> = clean.iter().zip(&offsets).map(|(y, o)| y.iter().map(|v| v + o).collect()).collect();
        let y = crate::sim::with_noise(lit, 40.0, 5).noisy;
        let base = ReconstructOptions { background: BackgroundChoice::Degree(0), ..ReconstructOptions::new(600, rig.depth_range, NoiseSpec::Lambda(1e-3), 2.0) };
        let cg = ReconstructOptions { solver: SolverChoice::Iterative, cg: crate::solve::cg::CgOptions { tolerance: 1e-7, ..Default::default() }, ..base.clone() };
        let dense = ReconstructOptions { solver: SolverChoice::Dense, ..base };
        let a = solve_observation(&t, &y, &cg, 0, &|_| {}).unwrap().solution;
        let d = solve_observation(&t, &y, &dense, 0, &|_| {}).unwrap().solution;
        assert_eq!(a.background_order, Some(0));
        for c in 0..3 {
            assert!((a.background[c][0] - d.background[c][0]).abs() < 1e-3 * offsets[c], "channel {c}: cg {} dense {}", a.background[c][0], d.background[c][0]);
            // (The offset and the scene's mean trade against each other at this level: both
            // paths put 81 % of the offset into the background.)
            assert!((a.background[c][0] - offsets[c]).abs() < 0.25 * offsets[c], "channel {c}: {} against {} (dense {})", a.background[c][0], offsets[c], d.background[c][0]);
            let scale = d.coef[c].iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let worst = a.coef[c].iter().zip(&d.coef[c]).fold(0.0f64, |m, (x, z)| m.max((x - z).abs()));
            // f32 products leave a relative residual near 1e-6, amplified up to 1 / lambda in
            // the unknowns: measured 6e-3 of the largest coefficient.
            assert!(worst < 2e-2 * scale, "channel {c}: coefficients differ by {worst:e} of {scale:e}");
        }
        // Without a background the same solve is far off (the offset leaks into the scene).
        let none = solve_observation(&t, &y, &ReconstructOptions { background: BackgroundChoice::None, ..cg.clone() }, 0, &|_| {}).unwrap().solution;
        assert!(none.background_order.is_none());
        assert!((0..3).all(|c| a.noise_sigma[c] < 0.98 * none.noise_sigma[c]), "the background explains part of the data (measured 3-16 % less misfit): {:?} against {:?}", a.noise_sigma, none.noise_sigma);
        // `--background auto` without cross-validation (the marginal likelihood's level) fits
        // the room's plane per channel.
        let auto = solve_observation(&t, &y, &ReconstructOptions { noise: NoiseSpec::Auto, background: BackgroundChoice::Auto, ..cg.clone() }, 0, &|_| {}).unwrap().solution;
        assert_eq!(auto.background_order, Some(UNCHOSEN_BACKGROUND_DEGREE), "{}", auto.noise_mode);
        assert!((0..3).all(|c| (auto.background[c][0] - offsets[c]).abs() < 0.25 * offsets[c]), "{:?} against {offsets:?}", auto.background);
        let cv = ReconstructOptions { noise: NoiseSpec::CrossValidation, background: BackgroundChoice::Auto, ..cg };
        let s = solve_observation(&t, &y, &cv, 0, &|_| {}).unwrap().solution;
        assert!(s.noise_mode.contains("block cross-validation") && s.noise_mode.ends_with("on the leading 599 of 599 components"), "{}", s.noise_mode);
        assert!(s.background_order.is_some() && s.cross_validation.is_some(), "{:?}", s.background_order);
        let report = s.cross_validation.as_ref().unwrap();
        let chosen = report.candidates[report.chosen].lambda_relative;
        assert!((chosen / s.lambda_relative - 1.0).abs() < 1e-9, "the report's level {chosen:e} is the solution's {:e}", s.lambda_relative);
        assert!((s.background[0][0] - offsets[0]).abs() < 0.25 * offsets[0], "{:?} against {}", s.background[0], offsets[0]);
    }
}

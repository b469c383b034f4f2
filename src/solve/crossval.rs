//! Block cross-validation over the wall: the regularisation level (and the background's order)
//! that best predicts wall blocks left out of the fit.
//!
//! When the misfit is model error (an emitter profile, the occluder's pose, ambient light)
//! rather than noise, the marginal likelihood reads it as signal and picks a far too small
//! noise level, and so does cross-validation over random wall cells, because neighbouring cells
//! share the misfit. Leaving out whole blocks of the wall does not: a level that fits the
//! misfit of the cells it sees predicts the unseen blocks badly. The wall is cut into
//! `folds::BLOCKS` x BLOCKS rectangles (fewer along an axis with fewer cells), dealt to
//! `folds::FOLDS` folds so that neighbouring blocks fall in different folds.
//!
//! Each fold's normal equations are accumulated beside the whole system's (B^T B = sum of the
//! folds'), so a level costs one factorisation of (M - M_f + lambda I) per fold, and the
//! held-out error |y_f - B_f g|^2 = y_f^T y_f - 2 g^T B_f^T y_f + g^T M_f g needs no row of B.

use faer::{Accum, Mat, Par};
use serde::Serialize;

use super::{background, refine_log_lambda, standardise_over, walk_log_lambda, truncated, Normal, Standardised, System, NUISANCE_RIDGE};
use crate::error::Result;

/// Width in decades of the bracket at which the cross-validation search stops refining.
pub const BRACKET_DECADES: f64 = 0.1;

/// What the cross-validation found for one candidate model (a background order).
#[derive(Debug, Clone, Serialize)]
pub struct CvCandidate {
    /// Total degree of the background polynomial; None for no background.
    pub background_order: Option<usize>,
    /// The lambda (relative to trace(M)/K) with the smallest held-out error.
    pub lambda_relative: f64,
    /// Held-out score there: sum over channels of N ln(error_c / N) (lower is better).
    pub score: f64,
    /// Root-mean-square held-out error per channel, observation units.
    pub rms_error: Vec<f64>,
    /// Whether its level was refined within a decade; false for a candidate left at the
    /// decade walk's best because it could not be chosen (`REFINE_WITHIN`).
    pub refined: bool,
    /// Held-out squared error per fold and channel there (for the one-standard-error rule).
    #[serde(skip)]
    pub fold_errors: Vec<Vec<f64>>,
}

/// How the noise level was chosen by cross-validation, for report.json.
#[derive(Debug, Clone, Serialize)]
pub struct CvReport {
    /// Folds used.
    pub folds: usize,
    /// Wall blocks along [u, v].
    pub blocks: [usize; 2],
    /// Every candidate model tried, with its best level.
    pub candidates: Vec<CvCandidate>,
    /// Index of the chosen candidate.
    pub chosen: usize,
    /// Unknowns (besides the background's) every factorisation of the search took: the scene
    /// span's r for a 2-D scene (`basis::reduction`), K otherwise.
    pub unknowns: usize,
}

/// One fold's normal equations, standardised like the whole system's, with the lower triangle
/// mirrored so that products with it are plain.
pub(crate) struct StdFold {
    m: Mat<f64>,
    rhs: Mat<f64>,
    yty: Vec<f64>,
}

/// Standardises the folds' normal equations with the whole system's column scales (in place:
/// a fold is copied only where it has more columns than `sd`, which it is then cut to; the
/// copies of nine 756 x 756 folds took 29 ms of the real 2-D case, most of it faulting fresh
/// pages in).
pub(crate) fn standardise_folds(folds: Vec<Normal>, sd: &[f64]) -> Vec<StdFold> {
    folds
        .into_iter()
        .map(|f| {
            let f = if f.btb.ncols() == sd.len() { f } else { super::truncated(&f, sd.len()) };
            let (mut m, rhs, yty, _) = super::scaled(f, sd);
            for j in 0..m.ncols() {
                for i in j + 1..m.nrows() {
                    m[(j, i)] = m[(i, j)];
                }
            }
            StdFold { m, rhs, yty }
        })
        .collect()
}

/// The held-out squared error of every fold and channel (`[fold][channel]`) at lambda
/// (absolute, standardised units); None when a training system is not positive definite.
pub(crate) fn held_out_error(s: &Standardised, folds: &[StdFold], lambda: f64) -> Option<Vec<Vec<f64>>> {
    held_out_errors_nested(s, folds, lambda, &[s.sd.len()]).pop().flatten()
}

/// The held-out squared errors (`[candidate][fold][channel]`) at lambda of nested candidate
/// models: candidate i keeps the first `sizes[i]` columns of `s` (its penalised columns and a
/// prefix of the background's, which are ordered by degree). One Cholesky factorisation per
/// fold, of the largest, serves them all, since the leading block of a Cholesky factor is the
/// factor of the leading block; where it fails (not positive definite), each candidate's own
/// block is factorised. None for a candidate whose training system is not positive definite.
///
/// The folds are independent: they are factorised side by side, one sequential factorisation
/// per thread, each in its own buffer (a 771 x 771 factor took 2.7 ms so against 3.6-4.8 ms
/// with both cores on one factorisation, session 16's machine; 6-7 ms so on session 20's).
pub(crate) fn held_out_errors_nested(s: &Standardised, folds: &[StdFold], lambda: f64, sizes: &[usize]) -> Vec<Option<Vec<Vec<f64>>>> {
    use rayon::prelude::*;
    let k = sizes.iter().copied().max().unwrap_or(0).min(s.sd.len());
    let (m, rhs, pen, ridge) = (&s.m, &s.rhs, s.pen, NUISANCE_RIDGE * s.tau);
    let training = |a: &mut Mat<f64>, f: &StdFold, k: usize| {
        for j in 0..k {
            let (whole, fold) = (&m.col_as_slice(j)[j..k], &f.m.col_as_slice(j)[j..k]);
            a.col_as_slice_mut(j)[j..k].iter_mut().zip(whole.iter().zip(fold)).for_each(|(v, (w, f))| *v = w - f);
            a[(j, j)] += if j < pen { lambda } else { ridge };
        }
    };
    // Per fold, every candidate's error (None where its training system failed).
    let per_fold: Vec<Vec<Option<Vec<f64>>>> = folds
        .par_iter()
        .map_init(
            || Mat::<f64>::zeros(k, k),
            |a, f| {
                training(a, f, k);
                let shared = super::cholesky_factor_in_place_with(a.as_mut(), Par::Seq);
                if shared && sizes.iter().all(|&kc| kc >= pen) {
                    return nested_fold_errors(a.as_ref().submatrix(0, 0, k, k), rhs, f, pen, sizes);
                }
                sizes
                    .iter()
                    .map(|&kc| {
                        let kc = kc.min(k);
                        if !shared {
                            // This candidate's own block (the shared factor is then overwritten,
                            // so the next candidate does the same).
                            training(a, f, kc);
                            if !super::cholesky_factor_in_place_with(a.as_mut().submatrix_mut(0, 0, kc, kc), Par::Seq) {
                                return None;
                            }
                        }
                        fold_error(a.as_ref().submatrix(0, 0, kc, kc), rhs, f)
                    })
                    .collect()
            },
        )
        .collect();
    (0..sizes.len()).map(|c| per_fold.iter().map(|fold| fold[c].clone()).collect()).collect()
}

/// One fold's held-out error per channel from the Cholesky factor `l` (kc x kc) of its training
/// system's leading block: g = (M - M_f + lambda I)^-1 (rhs - rhs_f), then
/// y_f^T y_f - 2 g^T rhs_f + g^T M_f g. None when g is not finite. Sequential: the folds run
/// side by side.
fn fold_error(l: faer::MatRef<'_, f64>, rhs: &Mat<f64>, f: &StdFold) -> Option<Vec<f64>> {
    let (kc, channels) = (l.nrows(), rhs.ncols());
    let mut g = Mat::from_fn(kc, channels, |i, c| rhs[(i, c)] - f.rhs[(i, c)]);
    super::posterior::cholesky_solve_in_place_with(l, g.as_mut(), Par::Seq);
    if !(0..kc).all(|i| (0..channels).all(|c| g[(i, c)].is_finite())) {
        return None;
    }
    let mut mg = Mat::<f64>::zeros(kc, channels);
    faer::linalg::matmul::matmul(mg.as_mut(), Accum::Replace, f.m.as_ref().submatrix(0, 0, kc, kc), g.as_ref(), 1.0, Par::Seq);
    Some(
        (0..channels)
            .map(|c| {
                let (mut gb, mut gmg) = (0.0, 0.0);
                for i in 0..kc {
                    gb += g[(i, c)] * f.rhs[(i, c)];
                    gmg += g[(i, c)] * mg[(i, c)];
                }
                (f.yty[c] - 2.0 * gb + gmg).max(0.0)
            })
            .collect(),
    )
}

/// `fold_error` of every nested candidate (the first `sizes[i]` columns, each at least the
/// `pen` penalised ones) from `l`, the Cholesky factor of the largest candidate's training
/// system: the candidates differ only in their last few (background) columns, so with
/// L = [L11 0; L21 L22] (L11 pen x pen) one forward solve y1 = L11^-1 b1 and one backward solve
/// Z = L11^-T [y1 | L21^T] serve them all, as does R = M_f[:, :pen] Z; a candidate's
/// background unknowns g2 then come from its own few rows (L21c, L22c) and g1 = Z_y - Z_Lc g2.
/// The same errors as each candidate's own solve (to rounding), reading the large matrices
/// three times per fold instead of three times per candidate.
fn nested_fold_errors(l: faer::MatRef<'_, f64>, rhs: &Mat<f64>, f: &StdFold, pen: usize, sizes: &[usize]) -> Vec<Option<Vec<f64>>> {
    use faer::linalg::triangular_solve::{solve_lower_triangular_in_place, solve_upper_triangular_in_place};
    let (k, ch, p) = (l.nrows(), rhs.ncols(), pen);
    let e = k - p;
    let b = Mat::from_fn(k, ch, |i, c| rhs[(i, c)] - f.rhs[(i, c)]);
    let (l11, l21, l22) = (l.submatrix(0, 0, p, p), l.submatrix(p, 0, e, p), l.submatrix(p, p, e, e));
    let mut z = Mat::<f64>::zeros(p, ch + e);
    z.as_mut().subcols_mut(0, ch).copy_from(b.as_ref().subrows(0, p));
    solve_lower_triangular_in_place(l11, z.as_mut().subcols_mut(0, ch), Par::Seq);
    let y1 = z.as_ref().subcols(0, ch).to_owned();
    z.as_mut().subcols_mut(ch, e).copy_from(l21.transpose());
    solve_upper_triangular_in_place(l11.transpose(), z.as_mut(), Par::Seq);
    let mut r = Mat::<f64>::zeros(k, ch + e);
    faer::linalg::matmul::matmul(r.as_mut(), Accum::Replace, f.m.as_ref().submatrix(0, 0, k, p), z.as_ref(), 1.0, Par::Seq);
    sizes
        .iter()
        .map(|&kc| {
            let ec = kc.min(k) - p;
            // g2 = L22c^-T L22c^-1 (b2 - L21c y1), by substitution (a few rows).
            let mut g2 = Mat::from_fn(ec, ch, |i, c| b[(p + i, c)] - (0..p).map(|t| l21[(i, t)] * y1[(t, c)]).sum::<f64>());
            for c in 0..ch {
                for i in 0..ec {
                    let v = (0..i).fold(g2[(i, c)], |acc, t| acc - l22[(i, t)] * g2[(t, c)]);
                    g2[(i, c)] = v / l22[(i, i)];
                }
                for i in (0..ec).rev() {
                    let v = (i + 1..ec).fold(g2[(i, c)], |acc, t| acc - l22[(t, i)] * g2[(t, c)]);
                    g2[(i, c)] = v / l22[(i, i)];
                }
            }
            let mut errors = Vec::with_capacity(ch);
            for c in 0..ch {
                let (mut gb, mut gmg) = (0.0, 0.0);
                // Rows 0..p: g1 = Z_y - Z_Lc g2 and (M_f g)_1 = R_y - R_Lc g2 + M_f[:p, p..kc] g2.
                for i in 0..p {
                    let (mut g1, mut mg) = (z[(i, c)], r[(i, c)]);
                    for t in 0..ec {
                        g1 -= z[(i, ch + t)] * g2[(t, c)];
                        mg += (f.m[(i, p + t)] - r[(i, ch + t)]) * g2[(t, c)];
                    }
                    gb += g1 * f.rhs[(i, c)];
                    gmg += g1 * mg;
                }
                // Rows p..kc: g2 and (M_f g)_2 = R2_y - R2_Lc g2 + M_f[p..kc, p..kc] g2.
                for i in 0..ec {
                    let mut mg = r[(p + i, c)];
                    for t in 0..ec {
                        mg += (f.m[(p + i, p + t)] - r[(p + i, ch + t)]) * g2[(t, c)];
                    }
                    gb += g2[(i, c)] * f.rhs[(p + i, c)];
                    gmg += g2[(i, c)] * mg;
                }
                if !(gb.is_finite() && gmg.is_finite()) {
                    return None;
                }
                errors.push((f.yty[c] - 2.0 * gb + gmg).max(0.0));
            }
            Some(errors)
        })
        .collect()
}

/// Per channel, the held-out error summed over the folds.
pub(crate) fn total_error(errors: &[Vec<f64>]) -> Vec<f64> {
    (0..errors.first().map_or(0, Vec::len)).map(|c| errors.iter().map(|f| f[c]).sum()).collect()
}

/// Relative improvement of the held-out error that a more complex background must bring, at
/// least, to be chosen over a simpler one (besides one standard error of the folds): smaller
/// differences are the folds' own scatter (measured on simulated rigs without any background:
/// 0.1 to 0.5 %; on a real photo with ambient light and an unmodelled emitter profile, degree 3
/// against none: 88 %).
pub const PARSIMONY: f64 = 0.02;

/// The candidate to choose (candidates ordered from the simplest), by the one-standard-error
/// rule on paired folds: the simplest whose held-out error exceeds the best candidate's by no
/// more than one standard error of the fold-by-fold difference (the mean over channels of
/// ln(err / best err) per fold), nor by more than the parsimony margin ln(1 + PARSIMONY).
pub(crate) fn parsimonious(tried: &[CvCandidate]) -> usize {
    let best = (0..tried.len()).min_by(|&a, &b| tried[a].score.total_cmp(&tried[b].score)).unwrap_or(0);
    let b = &tried[best].fold_errors;
    tried.iter().position(|c| excess_over(&c.fold_errors, b) <= 0.0).unwrap_or(best)
}

/// How far held-out errors `errors` (`[fold][channel]`) exceed the one-standard-error rule's
/// reach of the best candidate's `best`: the mean over folds of the mean over channels of
/// ln(err / best err), less the larger of its standard error and ln(1 + PARSIMONY). Not
/// positive: a candidate the rule would take over the best.
fn excess_over(errors: &[Vec<f64>], best: &[Vec<f64>]) -> f64 {
    let d: Vec<f64> = errors.iter().zip(best).map(|(f, g)| f.iter().zip(g).map(|(x, y)| (x.max(f64::MIN_POSITIVE) / y.max(f64::MIN_POSITIVE)).ln()).sum::<f64>() / f.len().max(1) as f64).collect();
    let n = d.len() as f64;
    let mean = d.iter().sum::<f64>() / n;
    let se = if d.len() > 1 { (d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0) / n).sqrt() } else { 0.0 };
    mean - se.max((1.0 + PARSIMONY).ln())
}

/// The score of held-out errors: sum over channels of N ln(error_c / N), which does not depend
/// on each channel's scale (the marginal likelihood's profiled form).
pub(crate) fn score_of(err: &[f64], n_obs: usize) -> f64 {
    let n = n_obs as f64;
    err.iter().map(|e| n * (e.max(f64::MIN_POSITIVE) / n).ln()).sum()
}

/// The level block cross-validation chooses for one candidate model (background `cand`, None
/// for none) of a system that carries folds, with the factorisations it took; None when the
/// transfer is zero (nothing to cross-validate).
pub fn cross_validate(mut sys: System, variances: &[f64], cand: Option<usize>) -> Result<Option<(CvCandidate, usize)>> {
    let folds = std::mem::take(&mut sys.folds);
    let Some((s, folds)) = standardised_with_folds(&sys, folds, variances, cand) else { return Ok(None) };
    let (mut tried, tries) = search_candidates(&s, &folds, &[cand], REFINE_WITHIN)?;
    Ok(tried.pop().map(|c| (c, tries)))
}

/// Every level the search has scored (log10 lambda) with each candidate's held-out errors
/// there (`[candidate][fold][channel]`, None where its training system failed).
type Evaluated = Vec<(f64, Vec<Option<Vec<Vec<f64>>>>)>;

/// Candidates whose best held-out error on the walk's decade grid is more than this fraction
/// above the best candidate's (the geometric mean over channels), and more than this beyond
/// the one-standard-error rule's reach of it (`parsimonious`), are not refined: refinement
/// within a decade lowered a candidate's held-out error by at most 5.4 % where measured (the
/// real photo's degree-1 background; at most 3 % on simulated rigs with ambient light and
/// blur; docs/performance.md), so such a candidate could neither become the best nor be
/// chosen over it. On the real photo this leaves 73 of 208 factorisations.
pub const REFINE_WITHIN: f64 = 0.25;

/// Each nested candidate's best level over its held-out score, on the system `s` standardised
/// with the largest candidate's columns: every candidate's walk by decades
/// (`walk_log_lambda`), then the parabolic refinement (`refine_log_lambda`) of those within
/// REFINE_WITHIN of the best. Every level evaluated serves all candidates from one
/// factorisation per fold (`held_out_errors_nested`), and a candidate's search looks up the
/// levels another's has visited. Also the factorisations taken.
pub(super) fn search_candidates(s: &Standardised, folds: &[StdFold], candidates: &[Option<usize>], refine_within: f64) -> Result<(Vec<CvCandidate>, usize)> {
    let sizes: Vec<usize> = candidates.iter().map(|c| s.pen + c.map_or(0, background::count)).collect();
    let mut evaluated: Evaluated = Vec::new();
    let mut tries = 0;
    // Per candidate, its lowest score so far: (score, log10 lambda, fold errors).
    let mut best: Vec<Option<(f64, f64, Vec<Vec<f64>>)>> = vec![None; candidates.len()];
    let score_at = |ci: usize, x: f64, best: &mut Option<(f64, f64, Vec<Vec<f64>>)>, evaluated: &mut Evaluated, tries: &mut usize| {
        let at = match evaluated.iter().position(|(seen, _)| (seen - x).abs() < 1e-12) {
            Some(i) => i,
            None => {
                *tries += folds.len();
                evaluated.push((x, held_out_errors_nested(s, folds, 10f64.powf(x) * s.tau, &sizes)));
                evaluated.len() - 1
            }
        };
        match &evaluated[at].1[ci] {
            Some(errors) => {
                let sc = score_of(&total_error(errors), s.n_obs);
                if best.as_ref().is_none_or(|b| sc < b.0) {
                    *best = Some((sc, x, errors.clone()));
                }
                sc
            }
            None => f64::INFINITY,
        }
    };
    let walks: Vec<Vec<(f64, f64)>> = (0..candidates.len()).map(|ci| walk_log_lambda(&mut |x| score_at(ci, x, &mut best[ci], &mut evaluated, &mut tries))).collect();
    // The walk's best candidate, and the margin in the mean log error per channel.
    let leader = best.iter().flatten().min_by(|a, b| a.0.total_cmp(&b.0)).cloned();
    let (per_log, margin) = ((s.n_obs * s.rhs.ncols().max(1)) as f64, (1.0 + refine_within).ln());
    let mut refined = vec![false; candidates.len()];
    for ci in 0..candidates.len() {
        // Refined unless, by more than the margin, it is neither near the best nor within the
        // parsimony rule's reach of it.
        let refine = match (&best[ci], &leader) {
            (Some(b), Some(l)) => (b.0 - l.0) / per_log <= margin || excess_over(&b.2, &l.2) <= margin,
            _ => true,
        };
        if refine {
            let mut own = best[ci].take();
            // Its walk and every level another candidate's refinement has scored (the nested
            // factorisations scored it for this candidate too), the best of them kept.
            let mut seen = walks[ci].clone();
            let levels: Vec<f64> = evaluated.iter().map(|(x, _)| *x).collect();
            for x in levels {
                // Already evaluated: scored from its errors, no factorisation.
                let sc = score_at(ci, x, &mut own, &mut evaluated, &mut tries);
                if sc.is_finite() && !seen.iter().any(|p| (p.0 - x).abs() < 1e-12) {
                    seen.push((x, sc));
                }
            }
            refine_log_lambda(&mut |x| score_at(ci, x, &mut own, &mut evaluated, &mut tries), &seen, BRACKET_DECADES)?;
            best[ci] = own;
            refined[ci] = true;
        }
    }
    let n = s.n_obs as f64;
    let tried = candidates
        .iter()
        .zip(best)
        .zip(refined)
        .map(|((&cand, b), refined)| {
            let (score, x, fold_errors) = b.expect("a finite score was seen");
            let rms_error = total_error(&fold_errors).iter().map(|e| (e / n).sqrt()).collect();
            CvCandidate { background_order: cand, lambda_relative: 10f64.powf(x), score, rms_error, refined, fold_errors }
        })
        .collect();
    Ok((tried, tries))
}

/// The whole system and its `folds` (taken out of it: standardised in place) restricted to
/// candidate `cand`'s columns and standardised with the whole system's scales; None when the
/// transfer is zero.
pub(super) fn standardised_with_folds(sys: &System, folds: Vec<Normal>, variances: &[f64], cand: Option<usize>) -> Option<(Standardised, Vec<StdFold>)> {
    let (variances, tau_columns) = sys.unknowns(variances);
    let cols = variances.len() + cand.map_or(0, background::count);
    let s = standardise_over(truncated(&sys.normal, cols), &variances, tau_columns);
    if !(s.tau > 0.0 && s.tau.is_finite()) {
        return None;
    }
    let folds = standardise_folds(folds, &s.sd);
    Some((s, folds))
}

/// The held-out score (sum over channels of N ln(error_c / N), lower is better) of one
/// candidate model at one level (relative to trace(M)/K): what a model-selection search over
/// something besides the level (the occluder's pose) compares. None when a training system is
/// not positive definite or the transfer is zero.
pub fn held_out_score(mut sys: System, variances: &[f64], cand: Option<usize>, lambda_relative: f64) -> Option<f64> {
    let folds = std::mem::take(&mut sys.folds);
    let (s, folds) = standardised_with_folds(&sys, folds, variances, cand)?;
    let errors = held_out_error(&s, &folds, lambda_relative * s.tau)?;
    Some(score_of(&total_error(&errors), s.n_obs))
}

/// Every candidate model of a system cross-validated at its best level, the index of the one
/// the one-standard-error rule chooses, and the factorisations it took; None when the transfer
/// is zero. The candidates are nested (none, then backgrounds of rising degree, whose columns
/// extend each other), so they share their factorisations (`search_candidates`).
pub fn choose_by_cross_validation(mut sys: System, variances: &[f64]) -> Result<Option<(Vec<CvCandidate>, usize, usize)>> {
    let folds = std::mem::take(&mut sys.folds);
    choose_with_folds(&sys, folds, variances)
}

/// [`choose_by_cross_validation`] of `sys` with its `folds` taken out of it (the solve goes on
/// with the rest of the system).
pub(super) fn choose_with_folds(sys: &System, folds: Vec<Normal>, variances: &[f64]) -> Result<Option<(Vec<CvCandidate>, usize, usize)>> {
    // No candidate listed: the system as it is, without a background.
    let candidates: &[Option<usize>] = if sys.candidates.is_empty() { &[None] } else { &sys.candidates };
    let Some((s, folds)) = standardised_with_folds(sys, folds, variances, candidates.iter().flatten().copied().max()) else { return Ok(None) };
    let (tried, tries) = search_candidates(&s, &folds, candidates, REFINE_WITHIN)?;
    let chosen = parsimonious(&tried);
    Ok(Some((tried, chosen, tries)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardUniform};

    #[test]
    fn the_nested_candidates_errors_match_each_candidates_own_solve() {
        // 40 penalised columns and 6 background ones; candidates keep 0, 1, 3 and 6 of them.
        let (pen, e, ch) = (40, 6, 3);
        let k = pen + e;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let u = |rng: &mut rand_chacha::ChaCha8Rng| -> f64 { StandardUniform.sample(rng) };
        let rows = |rng: &mut rand_chacha::ChaCha8Rng, n: usize| Mat::<f64>::from_fn(n, k, |_, _| u(&mut *rng) - 0.5);
        let (bf, bt) = (rows(&mut rng, 30), rows(&mut rng, 90));
        let mf = bf.transpose() * &bf;
        let mut a = bt.transpose() * &bt;
        for j in 0..k {
            a[(j, j)] += 0.3;
        }
        assert!(super::super::cholesky_factor_in_place_with(a.as_mut(), Par::Seq));
        let rhs = Mat::<f64>::from_fn(k, ch, |_, _| u(&mut rng));
        let f = StdFold { m: mf, rhs: Mat::from_fn(k, ch, |_, _| u(&mut rng) * 0.3), yty: vec![5.0, 7.0, 9.0] };
        let sizes = [pen, pen + 1, pen + 3, pen + 6];
        let nested = nested_fold_errors(a.as_ref(), &rhs, &f, pen, &sizes);
        for (&kc, got) in sizes.iter().zip(&nested) {
            let want = fold_error(a.as_ref().submatrix(0, 0, kc, kc), &rhs, &f).expect("finite");
            let got = got.as_ref().expect("finite");
            for c in 0..ch {
                assert!((got[c] - want[c]).abs() <= 1e-10 * want[c].abs().max(1.0), "{kc} columns, channel {c}: {} vs {}", got[c], want[c]);
            }
        }
    }
}

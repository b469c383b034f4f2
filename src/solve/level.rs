//! The search for the regularisation level lambda = s^2 / sigma_p^2: by the marginal
//! likelihood on one factorisation per level (`choose_lambda`), and the one-dimensional search
//! in log lambda every level-choosing score shares (`search_log_lambda`: the evidence here,
//! block cross-validation's held-out error in `crossval`).

use super::{factor_and_solve, Eval, NoiseSpec, Standardised};
use crate::error::{Error, Result};

/// Chooses lambda (relative to trace(M)/K) by the marginal likelihood: with s profiled out per
/// channel (`Auto`) or with s fixed (`Sigma`). Returns log10 of it with the factorisation made
/// there, so that the caller need not factorise again.
pub(super) fn choose_lambda(s: &Standardised, noise: NoiseSpec, tries: &mut usize) -> Result<(f64, Eval)> {
    let (n, cf, kf) = (s.n_obs as f64, s.rhs.ncols() as f64, s.pen as f64);
    let objective = |e: &Eval, lam_rel: f64| -> f64 {
        let ld = cf * (e.logdet - kf * (lam_rel * s.tau).ln());
        match noise {
            NoiseSpec::Sigma(sig) => e.q.iter().map(|q| q / (sig * sig)).sum::<f64>() + ld,
            _ => e.q.iter().map(|q| n * (q / n).ln()).sum::<f64>() + ld,
        }
    };
    // The lowest score seen, at which log10 lambda, with its factorisation.
    let mut best: Option<(f64, f64, Eval)> = None;
    let mut score = |log_l: f64| {
        *tries += 1;
        let lam = 10f64.powf(log_l);
        let Some(e) = factor_and_solve(s, lam * s.tau) else { return f64::INFINITY };
        let f = objective(&e, lam);
        if best.as_ref().is_none_or(|b| f < b.0) {
            best = Some((f, log_l, e));
        }
        f
    };
    search_log_lambda(&mut score, 0.04)?;
    let (_, x, e) = best.expect("a finite score was seen");
    Ok((x, e))
}

/// The search for the best log10 lambda (relative to trace(M)/K) of a score that is smooth and
/// unimodal in practice: a walk downhill by decades from 1e-2 within [1e-12, 1e4], then
/// safeguarded parabolic refinement until the bracket is narrower than `min_bracket` decades.
/// `score` keeps what it needs of its best evaluation; an infinite score marks a failure.
pub(crate) fn search_log_lambda(score: &mut dyn FnMut(f64) -> f64, min_bracket: f64) -> Result<()> {
    let seen = walk_log_lambda(score);
    refine_log_lambda(score, &seen, min_bracket)
}

/// The first phase of `search_log_lambda`: the levels (log10 lambda, score) of a walk downhill
/// by decades from lambda = 1e-2 trace/K (the scores are unimodal in log lambda in practice),
/// within [1e-12, 1e4], stopping once the score gets worse.
pub(crate) fn walk_log_lambda(score: &mut dyn FnMut(f64) -> f64) -> Vec<(f64, f64)> {
    let mut seen: Vec<(f64, f64)> = [-2.0, -3.0, -1.0].iter().map(|&x| (x, score(x))).collect();
    let step = if seen[1].1 < seen[0].1 { -1.0 } else if seen[2].1 < seen[0].1 || !seen[0].1.is_finite() { 1.0 } else { 0.0 };
    if step != 0.0 {
        let mut x = if step < 0.0 { -3.0 } else { -1.0 };
        let mut last = if step < 0.0 { seen[1].1 } else { seen[2].1 };
        while (-12.0..=4.0).contains(&(x + step)) {
            let f = score(x + step);
            seen.push((x + step, f));
            // Stop once it gets worse (or the system stops being positive definite).
            if last.is_finite() && !(f < last) {
                break;
            }
            x += step;
            last = f;
        }
    }
    seen
}

/// The second phase of `search_log_lambda`: safeguarded parabolic refinement around the best of
/// the levels `seen` (the walk's, and any others already scored), inside the bracket of the
/// seen levels nearest it on either side within a decade (a decade away where none was seen),
/// until the bracket is narrower than `min_bracket` decades. Fails when no level seen had a
/// finite score.
pub(crate) fn refine_log_lambda(score: &mut dyn FnMut(f64) -> f64, seen: &[(f64, f64)], min_bracket: f64) -> Result<()> {
    let (best_x, best_f) = seen.iter().copied().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap_or((-2.0, f64::INFINITY));
    if !best_f.is_finite() {
        return Err(Error::numerical("solve", "no regularisation level gave a positive definite system"));
    }
    // Refinement inside the neighbouring decades by successive parabolic interpolation in
    // log lambda (safeguarded: a golden-section step when the parabola is flat, points kept
    // inside the bracket and apart from its best). The score is smooth there: the search
    // takes 8 factorisations in all where golden section took 12 or 13, and lands within
    // 0.005 decade of the evidence's minimum (test below; docs/performance.md).
    let known = |x: f64| seen.iter().find(|p| (p.0 - x).abs() < 1e-9).map(|p| p.1);
    let mut at = |x: f64| known(x).unwrap_or_else(|| score(x));
    let nearest = |side: f64| {
        seen.iter().map(|p| p.0).filter(|&x| (x - best_x) * side > 1e-9 && (x - best_x).abs() <= 1.0 + 1e-9).min_by(|p, q| (p - best_x).abs().total_cmp(&(q - best_x).abs())).unwrap_or(best_x + side)
    };
    let (xa, xc) = (nearest(-1.0), nearest(1.0));
    let (mut a, mut b, mut c) = ((xa, at(xa)), (best_x, best_f), (xc, at(xc)));
    for _ in 0..8 {
        if c.0 - a.0 < min_bracket {
            break;
        }
        let (d1, d3) = (b.0 - a.0, b.0 - c.0);
        let (num, den) = (d1 * d1 * (b.1 - c.1) - d3 * d3 * (b.1 - a.1), d1 * (b.1 - c.1) - d3 * (b.1 - a.1));
        let parabola = b.0 - 0.5 * num / den;
        let golden = if b.0 - a.0 > c.0 - b.0 { b.0 - 0.382 * (b.0 - a.0) } else { b.0 + 0.382 * (c.0 - b.0) };
        let mut x = if parabola.is_finite() && parabola > a.0 && parabola < c.0 { parabola } else { golden };
        const APART: f64 = 0.01;
        x = x.clamp(a.0 + APART, c.0 - APART);
        if (x - b.0).abs() < APART {
            // The parabola says the best is where it is: one step either side settles it.
            x = if b.0 - a.0 > c.0 - b.0 { b.0 - APART } else { b.0 + APART };
        }
        let fx = at(x);
        let converged = (x - b.0).abs() <= APART * 1.5;
        if fx < b.1 {
            if x < b.0 { c = b } else { a = b }
            b = (x, fx);
        } else if x < b.0 {
            a = (x, fx);
        } else {
            c = (x, fx);
        }
        if converged {
            break;
        }
    }
    Ok(())
}


//! The pose search: coordinate sweeps over a coarse grid, trust-region rounds of a fitted
//! quadratic from the best grid point (`quadratic_rounds`), then a sweep along every axis
//! through the optimum for the curvature and the plot. Nelder-Mead (argmin) refines the
//! impulse frames' smooth misfit (`fit::impulses`, `session::corner_fit`).

use std::cell::RefCell;

use argmin::core::{CostFunction, Executor, State};
use argmin::solver::neldermead::NelderMead;

use super::{AxisCurve, PoseFit, PoseFitOptions, PoseScorer};
use crate::error::{Error, Result};
use crate::rig::pose::Pose;

/// The coarse sweeps: half-width (a fraction of the search range) and points along each axis
/// (odd: the centre is the current best). The full range is swept twice, an 18th of it apart
/// (the coarse score's basin on the plant rig is about +-0.3 in wide against a 2.25 in range;
/// at a 6th or a 9th apart the sweeps missed it in one of two cases), the second pass seeing
/// every axis with the others already moved; then a narrower sweep.
pub const SWEEPS: [(f64, usize); 3] = [(1.0, 37), (1.0, 37), (0.3, 7)];
/// The refinement's first design half-width h (`quadratic_rounds`) as a fraction of the range
/// ([lateral x and y, depth z, angles]): the depth's basin is wider than the lateral axes' (the
/// shadows' magnification changes slowly with it; the lateral basin is about 0.3 of the range
/// on the plant rig, see SWEEPS).
const REFINE_START: [f64; 3] = [0.3, 1.0, 0.6];
/// Halvings of the design at most, and rounds at most.
const REFINE_SHRINKS: u32 = 2;
const REFINE_MAX_ROUNDS: usize = 6;
/// Best points of the coarse search the finer model scores before refining.
const CANDIDATES: usize = 8;
/// Nelder-Mead iterations at most.
const MAX_ITERS: u64 = 80;
/// Nelder-Mead stops when the scores at the simplex's vertices spread less than this (the
/// held-out score is -2 ln L up to a constant: 0.05 is a likelihood ratio of 1.03).
const SD_TOLERANCE: f64 = 0.05;
/// Steps of the final sweep each side of the optimum along each axis (offsets -2..2 steps: the
/// five the curvature is taken from; the plot adds the refinement's poses on the axis).
pub const CURVE_REACH: i32 = 2;
/// Step of the final sweep as a fraction of the search range (translations) and in degrees.
const CURVE_STEP: f64 = 1.0 / 20.0;
const CURVE_STEP_DEG: f64 = 0.5;

/// A score to minimise over pose parameters (x, y, z in rig units, then rx, ry, rz in degrees
/// when rotations are fitted): the scene-capture score of [`PoseScorer`] or the impulse frames'
/// misfit of `fit::impulses`.
pub type ScoreFn<'a> = dyn Fn(&[f64]) -> Result<f64> + 'a;

/// The cost the optimiser sees: the score of the pose in grid-step units (parameter i is
/// `scale[i]` rig units or degrees per unit), with the first error kept for after the run.
struct Scaled<'a, 'b> {
    score: &'a ScoreFn<'b>,
    scale: Vec<f64>,
    error: &'a RefCell<Option<Error>>,
}

impl Scaled<'_, '_> {
    fn pose_of(&self, p: &[f64]) -> Vec<f64> {
        p.iter().zip(&self.scale).map(|(v, s)| v * s).collect()
    }
}

impl CostFunction for Scaled<'_, '_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, p: &Self::Param) -> std::result::Result<f64, argmin::core::Error> {
        match (self.score)(&self.pose_of(p)) {
            Ok(v) => Ok(v),
            Err(e) => {
                self.error.borrow_mut().get_or_insert(e);
                Ok(f64::INFINITY)
            }
        }
    }
}

/// Names of the parameters.
const NAMES: [&str; 6] = ["x", "y", "z", "rx", "ry", "rz"];

/// The search half-widths per parameter (translations, then angles when `rotate`), checked.
pub fn ranges(opts: &PoseFitOptions) -> Result<Vec<f64>> {
    let dims = if opts.rotate { 6 } else { 3 };
    let range: Vec<f64> = (0..dims).map(|i| if i < 3 { opts.search[i] } else { opts.rotate_search_deg }).collect();
    if range.iter().any(|r| !(r.is_finite() && *r > 0.0)) {
        return Err(Error::invalid("<command line>", "--search", format!("search half-widths must be positive, got {range:?}")));
    }
    Ok(range)
}

/// The best pose found so far and every pose scored on the way (score, parameters).
#[derive(Debug, Clone)]
pub struct Best {
    /// Parameters of the best pose.
    pub params: Vec<f64>,
    /// Its score.
    pub score: f64,
    /// Every pose scored.
    pub seen: Vec<(f64, Vec<f64>)>,
}

impl Best {
    /// Starts at `params`, scoring it.
    pub fn start(score: &ScoreFn, params: Vec<f64>) -> Result<Best> {
        let s = score(&params)?;
        Ok(Best { seen: vec![(s, params.clone())], params, score: s })
    }

    /// Scores `p`, keeping it if it is better.
    pub fn try_pose(&mut self, score: &ScoreFn, p: Vec<f64>) -> Result<f64> {
        let s = score(&p)?;
        self.seen.push((s, p.clone()));
        if s < self.score {
            (self.params, self.score) = (p, s);
        }
        Ok(s)
    }

    /// The `count` best distinct poses seen.
    pub fn leaders(&self, count: usize) -> Vec<Vec<f64>> {
        let mut seen = self.seen.clone();
        seen.sort_by(|a, b| a.0.total_cmp(&b.0));
        seen.dedup_by(|a, b| a.1 == b.1);
        seen.into_iter().take(count).map(|(_, p)| p).collect()
    }
}

/// Coordinate sweeps (`sweeps`: half-width as a fraction of `range`, odd number of points),
/// each axis in turn through the current best; `progress` after each sweep.
pub fn coordinate_sweeps(score: &ScoreFn, range: &[f64], sweeps: &[(f64, usize)], best: &mut Best, progress: &dyn Fn(f64, &Best)) -> Result<()> {
    for &(frac, points) in sweeps {
        for i in 0..range.len() {
            let half = range[i] * frac;
            let centre = best.params[i];
            for k in 0..points {
                let mut p = best.params.clone();
                p[i] = centre + half * (2.0 * k as f64 / (points - 1) as f64 - 1.0);
                best.try_pose(score, p)?;
            }
        }
        progress(frac, best);
    }
    Ok(())
}

/// Nelder-Mead (argmin) from `best`, the initial simplex `step` (per parameter) wide; keeps its
/// result if better.
pub fn nelder_mead(score: &ScoreFn, step: &[f64], best: &mut Best) -> Result<()> {
    let failure = RefCell::new(None);
    let cost = Scaled { score, scale: step.to_vec(), error: &failure };
    let start: Vec<f64> = best.params.iter().zip(step).map(|(v, s)| v / s).collect();
    let mut simplex = vec![start.clone()];
    for i in 0..start.len() {
        let mut v = start.clone();
        v[i] += 0.5;
        simplex.push(v);
    }
    let solver = NelderMead::new(simplex).with_sd_tolerance(SD_TOLERANCE).map_err(|e| Error::numerical("pose fit", e.to_string()))?;
    let res = Executor::new(cost, solver).configure(|s| s.max_iters(MAX_ITERS)).run().map_err(|e| Error::numerical("pose fit", e.to_string()))?;
    if let Some(e) = failure.borrow_mut().take() {
        return Err(e);
    }
    if let Some(p) = res.state().get_best_param() {
        best.try_pose(score, p.iter().zip(step).map(|(v, s)| v * s).collect())?;
    }
    Ok(())
}

/// A sweep of `2 reach + 1` points along every axis through the optimum, `steps[i]` apart:
/// each parameter's standard deviation from the curvature of its central five, and the curves
/// for the plot, which also take every pose in `seen` that lies on the axis (the other
/// parameters equal to the optimum's: the refinement's last design about it), at no cost.
pub fn axis_curves(score: &ScoreFn, best: &[f64], steps: &[f64], reach: i32, seen: &[(f64, Vec<f64>)]) -> Result<(Vec<AxisCurve>, Vec<Option<f64>>)> {
    let mut curves = Vec::with_capacity(best.len());
    let mut sigma = Vec::with_capacity(best.len());
    for (i, &h) in steps.iter().enumerate() {
        let mut points: Vec<(f64, f64)> = Vec::new();
        for k in -reach..=reach {
            let mut p = best.to_vec();
            p[i] += k as f64 * h;
            points.push((k as f64 * h, score(&p)?));
        }
        let (offsets, scores): (Vec<f64>, Vec<f64>) = points.iter().copied().unzip();
        sigma.push(curvature_sigma(&offsets, &scores));
        let on_axis = |p: &[f64]| p.len() == best.len() && (0..best.len()).all(|j| j == i || p[j] == best[j]);
        points.extend(seen.iter().filter(|(_, p)| on_axis(p)).map(|(s, p)| (p[i] - best[i], *s)));
        points.sort_by(|a, b| a.0.total_cmp(&b.0));
        points.dedup_by(|a, b| (a.0 - b.0).abs() <= 1e-9 * h.abs());
        let (offsets, scores) = points.into_iter().unzip();
        curves.push(AxisCurve { parameter: NAMES[i].into(), offsets, scores });
    }
    Ok((curves, sigma))
}

/// The steps of the final sweep: a 20th of the range (translations), half a degree (angles).
pub fn curve_steps(range: &[f64]) -> Vec<f64> {
    range.iter().enumerate().map(|(i, r)| if i < 3 { r * CURVE_STEP } else { CURVE_STEP_DEG }).collect()
}

/// Runs the search (see the module's notes).
pub fn run(coarse: &PoseScorer, scorer: &PoseScorer, opts: &PoseFitOptions, progress: &dyn Fn(&str)) -> Result<PoseFit> {
    let range = ranges(opts)?;
    let dims = range.len();
    let zero = Pose::default();
    coarse.choose_at(&zero)?;
    let (cand, lam) = coarse.chosen();
    progress(&format!("pose fit: coarse search at level {lam:.3e} with background {}", cand.map_or("none".into(), |o| format!("of degree {o}"))));

    // Coarse: coordinate sweeps.
    let coarse_score = |p: &[f64]| coarse.score(p);
    let mut best = Best::start(&coarse_score, vec![0.0; dims])?;
    coordinate_sweeps(&coarse_score, &range, &SWEEPS, &mut best, &|frac, b| {
        progress(&format!("pose fit: coarse sweep +-{:.0} % of the range: {} (score {:.2}, {} poses scored)", 100.0 * frac, show(&b.params), b.score, coarse.evaluations()))
    })?;

    // The level and background again at the coarse optimum; the finer model's score at the
    // coarse search's best few points (its basins can differ a little), then the quadratic
    // rounds from the best of them.
    scorer.choose_at(&Pose::from_params(&best.params))?;
    let fine_score = |p: &[f64]| scorer.score(p);
    let leaders = best.leaders(CANDIDATES);
    let mut fine = Best::start(&fine_score, leaders[0].clone())?;
    for p in leaders.into_iter().skip(1) {
        fine.try_pose(&fine_score, p)?;
    }
    // The stated pose's score, the fit's floor below. (Not a candidate of the refinement's
    // start: tried on the sphere cloud, seed 1, 30 dB, it moved the rounds' start and the
    // first two fits from 4.7 and 23.5 mm off to 10.6 and 14.7 mm.)
    let stated = vec![0.0; dims];
    let start_score = fine_score(&stated)?;
    let (cand, lam) = scorer.chosen();
    progress(&format!("pose fit: refining at level {lam:.3e} with background {}", cand.map_or("none".into(), |o| format!("of degree {o}"))));
    // Where the coarse search sampled the cells more coarsely than the rig, its depth is biased
    // (module notes of `fit`), by more than the range where the penumbrae are wide: the
    // refinement's first design is centred on the stated depth. (Sweeping only the lateral
    // axes in the coarse search, the depth left at the stated pose, lost accuracy: 20 random
    // offsets, median 4.84 -> 6.23 mm, the views' loss 90 % 0.73 -> 1.47 dB, session 23.)
    let biased_depth = coarse.rig().visibility_supersample != scorer.rig().visibility_supersample;
    let mut start = fine.params.clone();
    if biased_depth {
        start[2] = 0.0;
    }
    let refined = quadratic_rounds(&fine_score, &range, start, &mut fine, &|round, p| {
        progress(&format!("pose fit: refinement round {round}: {} ({} poses scored)", show(p), scorer.evaluations()))
    })?;
    // Never a pose the score likes less than the rig file's: where the rounds (started with the
    // depth at the stated pose, from the best lateral candidate) end above the stated pose's
    // score, the stated pose is the fit (not the lowest pose sampled: the rounds follow the
    // score's trend, and a lone low sample is its roughness as often as its minimum). Measured
    // on the sphere cloud (check-pose, seed 1, 10 offsets at 30 dB): 2 of 10 fits ended so,
    // 23.5 and 17.1 mm off with views 3.5 and 0.6 dB below the stated pose's.
    let mut warnings = Vec::new();
    let refined_score = fine_score(&refined.optimum)?;
    let (optimum, optimum_score, centred_design) = if refined_score > start_score {
        warnings.push(format!("warning: the refinement's estimate scores worse than the rig file's pose ({refined_score:.2} against {start_score:.2}; lower is better): the stated pose is kept, and this capture does not pin the occluder's pose (docs/pose.md)"));
        (stated, start_score, None)
    } else {
        (refined.optimum, refined_score, refined.centred_design)
    };

    // A sweep along every axis through the estimate: the curvature and the plot. Where the
    // last design was centred on the estimate, its axis poses are the sweep (steps h / 2, all
    // scored: the scorer's cache returns them); otherwise a sweep a 20th of the range apart.
    let steps = centred_design.map_or_else(|| curve_steps(&range), |h| h.iter().map(|v| 0.5 * v).collect());
    let (curves, sigma) = axis_curves(&fine_score, &optimum, &steps, CURVE_REACH, &fine.seen)?;
    // The curvature counts every wall cell as independent: scaled by the residual's correlation.
    let wall = scorer.wall();
    let residual_correlation = scorer.residual(&optimum)?.map(|r| super::residual::of(&r, wall.nx, wall.ny));
    let inflation = residual_correlation.map_or(1.0, |c| c.variance_inflation);
    let sigma: Vec<Option<f64>> = sigma.into_iter().map(|s| s.map(|v| v * inflation.sqrt())).collect();
    let pose = Pose::from_params(&optimum);
    Ok(PoseFit {
        translate: pose.translate,
        rotate_deg: pose.rotate_deg,
        units: scorer.rig().units.name().into(),
        score: optimum_score,
        start_score,
        sigma,
        residual_correlation,
        curves,
        lambda_relative: scorer.chosen().1,
        background_order: scorer.chosen().0,
        scored_by: opts.score,
        components: scorer.components(),
        wall_cells: [scorer.wall().nx, scorer.wall().ny],
        wall_step: scorer.wall_step,
        evaluations: coarse.evaluations() + scorer.evaluations(),
        seconds_per_evaluation: scorer.median_seconds(),
        coarse_seconds_per_evaluation: coarse.median_seconds(),
        seconds: 0.0,
        warnings,
    })
}

/// The refinement: trust-region rounds about the estimate. Each round scores a design of
/// poses within +-h of it (h starts at `REFINE_START` of each parameter's range): the centre,
/// +-h and +-h/2 along every axis and (+-h, +-h) in every pair of axes (25 poses for 3
/// parameters, 85 for 6); fits a full quadratic to their scores by least squares; and proposes
/// its vertex (clipped to the design's box) where it is convex, the design's best pose where it
/// is not. The proposal replaces the estimate where it scores better; the design halves where it
/// does not or where the vertex lay in the design's inner half, at most `REFINE_SHRINKS` times.
/// Why: the score of a sampled visibility model is rough at the scale of its sampling (the
/// shadows' edges jump from one wall cell centre to the next as the occluder moves). Measured on
/// the small rig with a 4 x 4 model against a capture cast from 8 x 8 points per cell, the
/// depth profile's best pose lay 6 mm from the truth and a simplex search from the coarse
/// search's (cell-centre) optimum stalled 20 mm off, while a parabola through the profile found
/// it to 1 mm: the fitted trend, not the roughness, is followed, and the cross terms follow the
/// lateral and depth offsets' coupling (the shadows' magnification). Where model and capture
/// agree the score's minimum is sharp, and the trust region keeps the coarse optimum when no
/// proposal beats it. Returns the estimate and, where the rounds ended by shrinking with the
/// last design centred on it, that design's h; every pose scored lands in `best`.
pub fn quadratic_rounds(score: &ScoreFn, range: &[f64], start: Vec<f64>, best: &mut Best, progress: &dyn Fn(usize, &[f64])) -> Result<Refined> {
    let n = range.len();
    let mut at = start;
    let mut at_score = best.try_pose(score, at.clone())?;
    let mut h: Vec<f64> = (0..n).map(|i| range[i] * REFINE_START[if i < 2 { 0 } else if i == 2 { 1 } else { 2 }]).collect();
    let design = quadratic_design(n);
    let mut shrinks = 0;
    let mut centred_design = None;
    for r in 0..REFINE_MAX_ROUNDS {
        let mut scores = Vec::with_capacity(design.len());
        for u in &design {
            let p: Vec<f64> = (0..n).map(|i| at[i] + u[i] * h[i]).collect();
            scores.push(best.try_pose(score, p)?);
        }
        let lowest = design.iter().zip(&scores).min_by(|a, b| a.1.total_cmp(b.1)).map(|(u, _)| u.clone()).unwrap_or_else(|| vec![0.0; n]);
        let step = quadratic_vertex(&design, &scores).unwrap_or(lowest);
        let proposal: Vec<f64> = (0..n).map(|i| at[i] + step[i] * h[i]).collect();
        let proposal_score = best.try_pose(score, proposal.clone())?;
        // A trust region: the proposal is taken where it scores better than the estimate; the
        // design shrinks where it does not or where the vertex lay in the design's inner half.
        let taken = proposal_score < at_score;
        if taken {
            (at, at_score) = (proposal, proposal_score);
        }
        progress(r + 1, &at);
        if !taken || step.iter().all(|s| s.abs() <= 0.5) {
            if shrinks == REFINE_SHRINKS {
                // The rounds end here; where this design's proposal was not taken, it is centred
                // on the estimate at the finest h.
                centred_design = (!taken).then(|| h.clone());
                break;
            }
            shrinks += 1;
            h.iter_mut().for_each(|v| *v *= 0.5);
        }
    }
    Ok(Refined { optimum: at, centred_design })
}

/// What the refinement found.
pub struct Refined {
    /// The estimate.
    pub optimum: Vec<f64>,
    /// The half-widths h of the last round's design where the rounds ended by shrinking (at
    /// the finest h, `REFINE_SHRINKS` halvings) and that design was centred on the estimate
    /// (its proposal not taken): its poses at -h, -h/2, h/2 and h along each axis are then
    /// already scored about the optimum. None otherwise (the rounds ran out, or moved last).
    pub centred_design: Option<Vec<f64>>,
}

/// The refinement's design in units of h (see `quadratic_rounds`).
fn quadratic_design(n: usize) -> Vec<Vec<f64>> {
    let mut d = vec![vec![0.0; n]];
    for i in 0..n {
        for v in [-1.0, -0.5, 0.5, 1.0] {
            let mut u = vec![0.0; n];
            u[i] = v;
            d.push(u);
        }
        for j in i + 1..n {
            for (a, b) in [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)] {
                let mut u = vec![0.0; n];
                (u[i], u[j]) = (a, b);
                d.push(u);
            }
        }
    }
    d
}

/// The vertex of the least-squares quadratic through `scores` at `design` (units of h),
/// scaled back into the box [-1, 1]^n; None where the fit is singular or not convex.
fn quadratic_vertex(design: &[Vec<f64>], scores: &[f64]) -> Option<Vec<f64>> {
    let n = design.first()?.len();
    let rows: Vec<(&Vec<f64>, f64)> = design.iter().zip(scores).filter(|(_, s)| s.is_finite()).map(|(u, &s)| (u, s)).collect();
    let terms = 1 + n + n * (n + 1) / 2;
    if rows.len() < terms {
        return None;
    }
    // Columns: 1, u_i, then u_i u_j (i <= j).
    let pairs: Vec<(usize, usize)> = (0..n).flat_map(|i| (i..n).map(move |j| (i, j))).collect();
    let x = faer::Mat::<f64>::from_fn(rows.len(), terms, |r, c| {
        let u = rows[r].0;
        if c == 0 { 1.0 } else if c <= n { u[c - 1] } else { let (i, j) = pairs[c - 1 - n]; u[i] * u[j] }
    });
    let y = faer::Mat::<f64>::from_fn(rows.len(), 1, |r, _| rows[r].1);
    let coef = faer::linalg::solvers::SolveLstsq::solve_lstsq(&x.qr(), &y);
    // s = a + g.u + u^T H u / 2: H_ii = 2 c_ii, H_ij = c_ij.
    let g = faer::Mat::<f64>::from_fn(n, 1, |i, _| -coef[(1 + i, 0)]);
    let mut hess = faer::Mat::<f64>::zeros(n, n);
    for (k, &(i, j)) in pairs.iter().enumerate() {
        let c = coef[(1 + n + k, 0)];
        if i == j {
            hess[(i, i)] = 2.0 * c;
        } else {
            hess[(i, j)] = c;
            hess[(j, i)] = c;
        }
    }
    let llt = hess.llt(faer::Side::Lower).ok()?;
    let v = faer::linalg::solvers::Solve::solve(&llt, &g);
    let v: Vec<f64> = (0..n).map(|i| v[(i, 0)]).collect();
    let reach = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    if !reach.is_finite() {
        return None;
    }
    Some(v.iter().map(|x| if reach > 1.0 { x / reach } else { *x }).collect())
}

/// sqrt(2 / S'') from a least-squares parabola through the central five points of a sweep
/// (offsets evenly spaced about 0); None where the parabola is not convex.
pub fn curvature_sigma(offsets: &[f64], scores: &[f64]) -> Option<f64> {
    let mid = offsets.len() / 2;
    let pts: Vec<(f64, f64)> = (mid.saturating_sub(2)..(mid + 3).min(offsets.len())).map(|k| (offsets[k], scores[k])).filter(|(_, s)| s.is_finite()).collect();
    if pts.len() < 3 {
        return None;
    }
    // Fit s = a + b x + c x^2 by the normal equations (3 x 3).
    let mut m = [[0.0f64; 4]; 3];
    for &(x, s) in &pts {
        let v = [1.0, x, x * x];
        for r in 0..3 {
            for c in 0..3 {
                m[r][c] += v[r] * v[c];
            }
            m[r][3] += v[r] * s;
        }
    }
    for col in 0..3 {
        let piv = (col..3).max_by(|&a, &b| m[a][col].abs().total_cmp(&m[b][col].abs()))?;
        m.swap(col, piv);
        if m[col][col].abs() < 1e-300 {
            return None;
        }
        for r in 0..3 {
            if r != col {
                let f = m[r][col] / m[col][col];
                for c in col..4 {
                    m[r][c] -= f * m[col][c];
                }
            }
        }
    }
    let c = m[2][3] / m[2][2];
    (c > 0.0 && c.is_finite()).then(|| (1.0 / c).sqrt()) // S'' = 2c, sigma = sqrt(2 / 2c)
}

/// The parameters in words, for progress lines.
pub fn show(p: &[f64]) -> String {
    let t = format!("translate [{:+.4}, {:+.4}, {:+.4}]", p[0], p[1], p[2]);
    if p.len() > 3 { format!("{t}, rotate [{:+.2}, {:+.2}, {:+.2}] deg", p[3], p[4], p[5]) } else { t }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_quadratic_fit_finds_a_coupled_vertex_and_the_rounds_follow_a_rough_trend() {
        // An exact quadratic with cross terms: the vertex of the fit is the function's.
        let centre = [0.2, -0.3, 0.1];
        let f = |u: &[f64]| {
            let d: Vec<f64> = u.iter().zip(&centre).map(|(a, b)| a - b).collect();
            3.0 + 2.0 * d[0] * d[0] + d[1] * d[1] + 0.5 * d[2] * d[2] + 0.8 * d[0] * d[2] - 0.3 * d[1] * d[2]
        };
        let design = quadratic_design(3);
        assert_eq!(design.len(), 25);
        let scores: Vec<f64> = design.iter().map(|u| f(u)).collect();
        let v = quadratic_vertex(&design, &scores).unwrap();
        for i in 0..3 {
            assert!((v[i] - centre[i]).abs() < 1e-9, "{v:?}");
        }
        assert!(quadratic_vertex(&design, &scores.iter().map(|s| -s).collect::<Vec<_>>()).is_none(), "a concave fit has no vertex");
        // A bowl 1 wide with roughness 0.05 wide on top: the rounds end near the bowl's centre,
        // where the roughest sample would not.
        let truth = [0.3, -0.2, 0.5];
        let rough = |p: &[f64]| -> Result<f64> {
            Ok(p.iter().zip(&truth).map(|(a, b)| 100.0 * (a - b).powi(2) + 4.0 * (a * 125.0).sin()).sum())
        };
        let mut best = Best::start(&rough, vec![0.0; 3]).unwrap();
        let got = quadratic_rounds(&rough, &[1.0; 3], vec![0.0; 3], &mut best, &|_, _| {}).unwrap().optimum;
        for i in 0..3 {
            assert!((got[i] - truth[i]).abs() < 0.06, "{got:?} against {truth:?}");
        }
        // A sharp minimum at the start (model and capture agree): the estimate stays.
        let sharp = |p: &[f64]| -> Result<f64> { Ok(p.iter().zip(&truth).map(|(a, b)| 50.0 * (a - b).abs()).sum()) };
        let mut best = Best::start(&sharp, truth.to_vec()).unwrap();
        let refined = quadratic_rounds(&sharp, &[1.0; 3], truth.to_vec(), &mut best, &|_, _| {}).unwrap();
        assert_eq!(refined.optimum, truth.to_vec());
        // Its last design was centred there: the final sweep's poses at steps h / 2 (as `run`
        // takes them) are, bit for bit, poses the design scored, so the scorer's cache holds them.
        let h = refined.centred_design.expect("the last design is centred on the estimate");
        for (i, step) in h.iter().map(|v| 0.5 * v).enumerate() {
            for k in [-2, -1, 1, 2] {
                let mut p = truth.to_vec();
                p[i] += k as f64 * step;
                assert!(best.seen.iter().any(|(_, q)| q.iter().zip(&p).all(|(a, b)| a.to_bits() == b.to_bits())), "axis {i}, {k} steps: {p:?} not scored");
            }
        }
    }

    #[test]
    fn the_curves_take_the_poses_seen_on_each_axis_and_the_sigma_only_the_sweep() -> Result<()> {
        let f = |p: &[f64]| -> Result<f64> { Ok(4.0 * p[0] * p[0] + p[1] * p[1]) };
        let seen = vec![(f(&[0.3, 0.0])?, vec![0.3, 0.0]), (f(&[0.0, -0.7])?, vec![0.0, -0.7]), (9.0, vec![0.2, 0.1])];
        let (curves, sigma) = axis_curves(&f, &[0.0, 0.0], &[0.1, 0.1], 2, &seen).unwrap();
        assert_eq!(curves[0].offsets.len(), 6, "{:?}", curves[0].offsets);
        assert!(curves[0].offsets.windows(2).all(|w| w[0] < w[1]));
        assert!(curves[0].offsets.iter().zip(&curves[0].scores).all(|(o, s)| (s - 4.0 * o * o).abs() < 1e-12));
        assert_eq!(curves[1].offsets[0], -0.7);
        assert_eq!(curves[1].offsets.len(), 6);
        // S = x^2 / sigma^2: 4 x^2 is sigma 0.5, y^2 sigma 1.
        assert!((sigma[0].unwrap() - 0.5).abs() < 1e-9 && (sigma[1].unwrap() - 1.0).abs() < 1e-9, "{sigma:?}");
        Ok(())
    }

    #[test]
    fn curvature_of_a_parabola_gives_its_sigma() {
        // S = (x - 0.1)^2 / sigma^2 * ... : S'' = 2 / sigma^2 for S = x^2 / sigma^2 (-2 ln L of a
        // Gaussian with standard deviation sigma).
        let sigma = 0.3;
        let offsets: Vec<f64> = (-4..=4).map(|k| k as f64 * 0.1).collect();
        let scores: Vec<f64> = offsets.iter().map(|x| 5.0 + (x - 0.02) * (x - 0.02) / (sigma * sigma)).collect();
        let got = curvature_sigma(&offsets, &scores).unwrap();
        assert!((got / sigma - 1.0).abs() < 1e-9, "{got}");
        let concave: Vec<f64> = scores.iter().map(|s| -s).collect();
        assert!(curvature_sigma(&offsets, &concave).is_none());
    }
}

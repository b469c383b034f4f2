//! The pose search: coordinate sweeps over a coarse grid, Nelder-Mead (argmin) from the best
//! grid point, then a sweep along every axis through the optimum for the curvature and the plot.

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
/// Best points of the coarse search the finer model scores before refining.
const CANDIDATES: usize = 8;
/// Nelder-Mead iterations at most.
const MAX_ITERS: u64 = 80;
/// Nelder-Mead stops when the scores at the simplex's vertices spread less than this (the
/// held-out score is -2 ln L up to a constant: 0.05 is a likelihood ratio of 1.03).
const SD_TOLERANCE: f64 = 0.05;
/// Points of the final sweep along each axis (offsets -4..4 steps).
const CURVE_POINTS: i32 = 4;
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

/// A sweep along every axis through the optimum, `steps[i]` apart: the curves for the plot and
/// each parameter's standard deviation from the curvature.
pub fn axis_curves(score: &ScoreFn, best: &[f64], steps: &[f64]) -> Result<(Vec<AxisCurve>, Vec<Option<f64>>)> {
    let mut curves = Vec::with_capacity(best.len());
    let mut sigma = Vec::with_capacity(best.len());
    for (i, &h) in steps.iter().enumerate() {
        let offsets: Vec<f64> = (-CURVE_POINTS..=CURVE_POINTS).map(|k| k as f64 * h).collect();
        let mut scores = Vec::with_capacity(offsets.len());
        for &o in &offsets {
            let mut p = best.to_vec();
            p[i] += o;
            scores.push(score(&p)?);
        }
        sigma.push(curvature_sigma(&offsets, &scores));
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
    // coarse search's best few points (its basins can differ a little), then Nelder-Mead from
    // the best of them.
    scorer.choose_at(&Pose::from_params(&best.params))?;
    let fine_score = |p: &[f64]| scorer.score(p);
    let leaders = best.leaders(CANDIDATES);
    let mut fine = Best::start(&fine_score, leaders[0].clone())?;
    for p in leaders.into_iter().skip(1) {
        fine.try_pose(&fine_score, p)?;
    }
    let (cand, lam) = scorer.chosen();
    progress(&format!("pose fit: refining at level {lam:.3e} with background {}", cand.map_or("none".into(), |o| format!("of degree {o}"))));
    let (last_frac, last_points) = SWEEPS[SWEEPS.len() - 1];
    let step: Vec<f64> = range.iter().map(|r| r * last_frac * 2.0 / (last_points - 1) as f64).collect();
    nelder_mead(&fine_score, &step, &mut fine)?;
    progress(&format!("pose fit: refined: {} (score {:.2}, {} poses scored)", show(&fine.params), fine.score, scorer.evaluations()));

    // A sweep along every axis through the optimum: the curvature and the plot (and a better
    // point, should the sweep find one).
    let (curves, sigma) = axis_curves(&fine_score, &fine.params, &curve_steps(&range))?;
    let start_score = scorer.score(&vec![0.0; dims])?;
    let pose = Pose::from_params(&fine.params);
    Ok(PoseFit {
        translate: pose.translate,
        rotate_deg: pose.rotate_deg,
        units: scorer.rig().units.name().into(),
        score: fine.score,
        start_score,
        sigma,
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
        warnings: Vec::new(),
    })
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

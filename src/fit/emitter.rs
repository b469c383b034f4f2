//! The display's angular emission profile from one capture, where no impulse frames were taken:
//! the exponents (px, py) of the rig's `emitter` (cos^px of the angle along the scene's x axis
//! times cos^py along its y axis) whose transport the capture's block cross-validated held-out
//! error prefers. LCDs are strongly directional (a published model: cos^18 vertically); a
//! Lambertian model of such a display fits the wall's fall-off with scene structure that is not
//! there (docs/real-data.md: 1.1 dB on the demo rig).
//!
//! The transport is cast once with the exponents at zero; each candidate multiplies a copy of
//! its weights by the profile (separable: one factor per wall column and scene column, one per
//! wall row and scene row), blurs it by the rig's camera blur, and is scored like
//! `fit::blur`: the held-out error at its own best level, the background chosen at the
//! Lambertian model. Coordinate search: a grid along y, then along x at the best y, then
//! golden-section steps on each axis about the best. The Lambertian model is kept unless the
//! best profile lowers the held-out error fold by fold by more than one standard error of the
//! paired differences. (The 2 % margin a more complex background must win by is too coarse
//! here: on the periscopy rig at 30 dB, cos x cos^18 left unmodelled cost 1.15 dB of the
//! picture for 0.5 % of held-out error.)

use serde::Serialize;

use super::held_out::HeldOut;
use crate::error::Result;
use crate::rig::emitter::EmitterProfile;
use crate::rig::{Grid, Rig};
use crate::solve::background::BackgroundChoice;
use crate::transport::{self, Transport};

/// The exponents the grid tries along each axis (cos^40 of 10 degrees is 0.54).
const GRID: [f64; 8] = [0.0, 1.0, 2.0, 4.0, 8.0, 12.0, 18.0, 30.0];
/// Largest exponent the refinement may reach.
const MAX_FIT_EXPONENT: f64 = 40.0;
/// Golden-section steps per axis after the grids.
const REFINE_STEPS: usize = 5;

/// The fitted profile (report.json `emitter_fit`).
#[derive(Debug, Clone, Serialize)]
pub struct EmitterFit {
    /// Fitted exponent px (along the scene's x axis).
    pub exponent_x: f64,
    /// Fitted exponent py (along the scene's y axis).
    pub exponent_y: f64,
    /// Every profile tried: ([px, py], held-out score), in order tried (lower is better; scores
    /// of a second round, after the background was chosen again, follow the first's).
    pub curve: Vec<([f64; 2], f64)>,
    /// Held-out score of the Lambertian model (px = py = 0).
    pub lambertian_score: f64,
    /// True when the best profile's held-out error was not lower than the Lambertian model's by
    /// more than one standard error over the folds; the Lambertian model is then kept (exponents 0).
    pub kept_lambertian: bool,
    /// Components each evaluation used.
    pub components: usize,
}

impl EmitterFit {
    /// The rig's emitter with the fitted exponents (its table, if any, kept).
    pub fn profile(&self, rig: &Rig) -> EmitterProfile {
        EmitterProfile { exponent_x: self.exponent_x, exponent_y: self.exponent_y, table: rig.emitter.as_ref().and_then(|e| e.table.clone()) }
    }
}

/// One profile scored: ([px, py], background degree, held-out score, its errors per fold and channel).
type Evaluation = ([f64; 2], Option<usize>, f64, Vec<Vec<f64>>);

/// cos^p of the angle between each wall coordinate and each scene coordinate along one axis
/// (`wall` and `scene` centres, `d` the distance): `[wall index][scene index]`, the rig's own
/// profile factor with only that axis's exponent.
fn axis_factors(wall: &[f64], scene: &[f64], d: f64, p: f64) -> Vec<f64> {
    let along = EmitterProfile { exponent_x: p, exponent_y: 0.0, table: None };
    wall.iter().flat_map(|&w| scene.iter().map(move |&s| (w, s))).map(|(w, s)| along.factor(w - s, 0.0, d)).collect()
}

/// `base` (cast without the exponents and without blur) times cos^px x cos^py, then blurred
/// by `blur` rig units.
fn with_profile(base: &Transport, px: f64, py: f64, blur: f64) -> Transport {
    let (wall, scene): (&Grid, &Grid) = (&base.wall, &base.scene);
    let xs = |g: &Grid| (0..g.nx).map(|i| g.center(i, 0)[0]).collect::<Vec<f64>>();
    let ys = |g: &Grid| (0..g.ny).map(|j| g.center(0, j)[1]).collect::<Vec<f64>>();
    let fx = axis_factors(&xs(wall), &xs(scene), base.distance, px);
    let fy = axis_factors(&ys(wall), &ys(scene), base.distance, py);
    let (m, mx) = (scene.len(), scene.nx);
    let mut t = base.clone();
    use rayon::prelude::*;
    t.weights.par_chunks_mut(m).enumerate().for_each(|(n, row)| {
        let (i, j) = (n % wall.nx, n / wall.nx);
        for (k, w) in row.iter_mut().enumerate() {
            let f = fx[i * mx + k % mx] * fy[j * scene.ny + k / mx];
            *w = (*w as f64 * f) as f32;
        }
    });
    t.blur_by_camera(blur);
    t
}

/// Fits the display's exponents to `observation` (`observation[c][n]`, the rig's wall cells)
/// with `components` real components. The rig's own exponents are ignored (the fit starts from
/// a Lambertian display); its table, camera blur and older `emitter_directivity` are kept.
pub fn fit_emitter(rig: &Rig, observation: &[Vec<f64>], components: usize, background: BackgroundChoice, progress: &dyn Fn(&str)) -> Result<EmitterFit> {
    let flat = Rig { emitter: rig.emitter.as_ref().map(|e| EmitterProfile { exponent_x: 0.0, exponent_y: 0.0, table: e.table.clone() }), camera_blur: 0.0, ..rig.clone() };
    let base = transport::compute(&flat)?;
    let held_out = HeldOut::new(&base, rig, observation, components, background, "the emitter")?;
    let lambertian = with_profile(&base, 0.0, 0.0, rig.camera_blur);
    let mut seen: Vec<Evaluation> = Vec::new();
    let at_lambertian = held_out.choose_background(&lambertian, "emitter profile")?;
    let (mut background_order, lambertian_score) = (at_lambertian.background_order, at_lambertian.score);
    seen.push(([0.0, 0.0], background_order, at_lambertian.score, at_lambertian.fold_errors));
    let mut best = [0.0, 0.0];
    // The background is chosen at the Lambertian model, the profile searched with it, the
    // background chosen again at the profile found and, where it changed, the profile searched
    // again with the new one (the smooth background and the fall-off trade against each other).
    for round in 0..2 {
        if round == 1 {
            let cand = held_out.choose_background(&with_profile(&base, best[0], best[1], rig.camera_blur), "emitter profile")?;
            let order = cand.background_order;
            if order == background_order {
                break;
            }
            background_order = order;
            progress(&format!("emitter: the background at the profile found is {}; searching again", order.map_or("none".into(), |o| format!("of degree {o}"))));
            seen.push((best, order, cand.score, cand.fold_errors));
        }
        let mut score = |p: [f64; 2]| -> Result<f64> {
            if let Some(e) = seen.iter().find(|e| e.1 == background_order && (e.0[0] - p[0]).abs() < 1e-9 && (e.0[1] - p[1]).abs() < 1e-9) {
                return Ok(e.2);
            }
            let t = with_profile(&base, p[0], p[1], rig.camera_blur);
            let (s, folds) = held_out.score(&t, background_order)?.map_or((f64::INFINITY, Vec::new()), |c| (c.score, c.fold_errors));
            seen.push((p, background_order, s, folds));
            progress(&format!("emitter cos^{:.2} x, cos^{:.2} y: held-out score {s:.1}", p[0], p[1]));
            Ok(s)
        };
        best = coordinate_search(&mut score)?;
    }
    // The simpler model unless the profile's held-out error is lower fold by fold by more than
    // one standard error of the paired differences (the mean over channels of ln(err / err_0)
    // per fold), both with the final background: a fall-off the folds do not agree on is not taken.
    let folds_at = |p: [f64; 2]| seen.iter().find(|e| e.0 == p && e.1 == background_order).map(|e| e.3.clone());
    let lambertian_folds = match folds_at([0.0, 0.0]) {
        Some(f) => f,
        None => held_out.score(&lambertian, background_order)?.map_or(Vec::new(), |c| c.fold_errors),
    };
    let kept_lambertian = best == [0.0, 0.0] || folds_at(best).is_none_or(|f| !clearly_better(&f, &lambertian_folds));
    if kept_lambertian {
        best = [0.0, 0.0];
    }
    let curve = seen.iter().map(|e| (e.0, e.2)).collect();
    Ok(EmitterFit { exponent_x: best[0], exponent_y: best[1], curve, lambertian_score, kept_lambertian, components: held_out.components() })
}

/// The grid along y, then along x at the best y, then golden-section steps on each axis about
/// the best; `score` is lower for better profiles.
fn coordinate_search(score: &mut dyn FnMut([f64; 2]) -> Result<f64>) -> Result<[f64; 2]> {
    let mut best = [0.0, 0.0];
    // Along y (the axis a display's viewing angle narrows most), then x, then each refined.
    for axis in [1, 0] {
        let values: Vec<f64> = GRID.iter().map(|&g| {
            let mut p = best;
            p[axis] = g;
            score(p)
        }).collect::<Result<_>>()?;
        let b = (0..GRID.len()).min_by(|&a, &c| values[a].total_cmp(&values[c])).expect("a grid");
        best[axis] = GRID[b];
    }
    for axis in [1, 0] {
        let at = GRID.iter().position(|&g| g == best[axis]).unwrap_or(0);
        let (lo, hi) = (GRID[at.saturating_sub(1)], if at + 1 < GRID.len() { GRID[at + 1] } else { MAX_FIT_EXPONENT });
        let here = score(best)?;
        let along = best;
        let (v, f) = super::held_out::golden_section(lo, hi, REFINE_STEPS, &mut |v| {
            let mut p = along;
            p[axis] = v;
            score(p)
        })?;
        if f < here {
            best[axis] = v;
        }
    }
    Ok(best)
}

/// Whether held-out errors `a` (`[fold][channel]`) are lower than `b` by more than one standard
/// error of the fold-by-fold mean log ratio.
fn clearly_better(a: &[Vec<f64>], b: &[Vec<f64>]) -> bool {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x.iter().zip(y).map(|(p, q)| (p.max(f64::MIN_POSITIVE) / q.max(f64::MIN_POSITIVE)).ln()).sum::<f64>() / x.len().max(1) as f64).collect();
    if d.len() < 2 {
        return false;
    }
    let n = d.len() as f64;
    let mean = d.iter().sum::<f64>() / n;
    let se = (d.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0) / n).sqrt();
    mean < -se
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The profile applied to a Lambertian transport is the transport cast with it.
    #[test]
    fn the_profile_multiplies_like_the_rig_field() {
        let rig = crate::app::demo::demo_rig().unwrap();
        let base = transport::compute(&rig).unwrap();
        let directed = Rig { emitter: Some(EmitterProfile { exponent_x: 1.0, exponent_y: 18.0, table: None }), ..rig.clone() };
        let want = transport::compute(&directed).unwrap();
        let got = with_profile(&base, 1.0, 18.0, 0.0);
        let peak = want.weights.iter().fold(0.0f32, |m, v| m.max(*v)) as f64;
        let err = want.weights.iter().zip(&got.weights).fold(0.0f64, |m, (a, b)| m.max((*a as f64 - *b as f64).abs()));
        assert!(err <= 1e-6 * peak, "{err:.2e} of {peak:.2e}");
    }

    /// A capture of a cos x cos^18 display through a rig file that calls it Lambertian: the
    /// fit finds the steep axis and leaves the other near flat; a Lambertian capture stays so.
    #[test]
    fn a_directional_display_is_found_from_one_capture() {
        let rig = crate::app::demo::demo_rig().unwrap();
        let scene = crate::app::demo::demo_scene().unwrap();
        let directed = Rig { emitter: Some(EmitterProfile { exponent_x: 1.0, exponent_y: 18.0, table: None }), ..rig.clone() };
        let s = crate::app::simulate::simulate_in_memory(&directed, &scene, 30.0, 2, &|_| {}).unwrap();
        let fit = fit_emitter(&rig, &s.observation.noisy, 300, BackgroundChoice::None, &|_| {}).unwrap();
        assert!((fit.exponent_y - 18.0).abs() <= 3.0 && fit.exponent_x <= 4.0, "{fit:?}");
        let flat = crate::app::simulate::simulate_in_memory(&rig, &scene, 30.0, 2, &|_| {}).unwrap();
        let none = fit_emitter(&rig, &flat.observation.noisy, 300, BackgroundChoice::None, &|_| {}).unwrap();
        assert!(none.exponent_y <= 3.0 && none.exponent_x <= 3.0, "{none:?}");
    }
}

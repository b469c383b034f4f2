//! The occluder's pose from a few impulse frames (few-impulse calibration, `calibrate` on a
//! session whose manifest says `"calibration": "fit"`).
//!
//! An impulse frame lights one LCD cell: its rectified, dark-subtracted response is
//! g E(dx, dy) cos^2(theta)/r^2 dA times the visible fraction of each wall cell, plus whatever
//! constant the dark frame did not remove. The shadow's edges in such a frame are sharp (one
//! small source), so a handful of frames pins the occluder's pose far better than a capture of
//! a scene does. For a candidate pose the visible fractions are cast from the cell's area onto a
//! finer wall ([`crate::transport::area_visibility`]: the photo integrates over the wall cell), the
//! gain and offset of each frame are solved by least squares, and the score is
//! sum_f N_f ln(RSS_f / N_f) (each frame's noise variance profiled out: -2 ln L up to a
//! constant), so its curvature gives each parameter's standard deviation as in `fit`.
//! The search is `fit::search`'s: coordinate sweeps, Nelder-Mead, a sweep along every axis.

use std::cell::Cell;
use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::search::{self, axis_curves, coordinate_sweeps, curve_steps, nelder_mead, Best};
use super::{AxisCurve, PoseFitOptions};
use crate::error::{Error, Result};
use crate::rig::pose::Pose;
use crate::rig::Rig;
use crate::transport::{area_visibility, geometric_column};

/// Points per axis over the lit LCD cell.
pub const SCENE_SAMPLES: usize = 4;
/// Points per axis over each wall cell (the photo's area integration).
pub const WALL_SAMPLES: usize = 4;
/// The coarse sweeps' sampling (scene, wall): 16 times fewer rays, the same basin to within a
/// fraction of its width.
const COARSE_SAMPLES: (usize, usize) = (2, 2);
/// Fewest valid wall cells a frame needs to enter the fit.
const MIN_VALID: usize = 16;
/// Steps of the final sweep each side of the optimum (its curvature from the central five).
const IMPULSE_CURVE_REACH: i32 = 4;

/// One impulse frame, rectified to the rig's wall grid.
#[derive(Debug, Clone)]
pub struct ImpulseResponse {
    /// The lit scene cell m = row * Mx + col.
    pub cell: usize,
    /// Dark-subtracted response per wall cell (wall-major).
    pub response: Vec<f64>,
    /// Wall cells with valid pixels.
    pub valid: Vec<bool>,
}

/// What the impulse fit found (calibration.json's `pose`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ImpulsePoseFit {
    /// Translation, rig units, relative to the rig's stated occluder pose.
    pub translate: [f64; 3],
    /// Rotation, degrees, about the occluders' centroid, relative to the rig.
    pub rotate_deg: [f64; 3],
    /// Units of `translate`.
    pub units: String,
    /// Score at the optimum (sum over frames of N ln(RSS / N); lower is better).
    pub score: f64,
    /// The score at the rig's stated pose.
    pub start_score: f64,
    /// Standard deviation per parameter from the score's curvature (None where not convex).
    pub sigma: Vec<Option<f64>>,
    /// Root-mean-square residual of the frames at the optimum relative to their peak response.
    pub relative_rms_residual: f64,
    /// The scene cells whose frames were fitted.
    pub cells: Vec<usize>,
    /// Poses scored.
    pub evaluations: usize,
    /// Median seconds of one evaluation (the refinement's sampling).
    pub seconds_per_evaluation: f64,
    /// Median seconds of one evaluation of the coarse sweeps.
    #[serde(default)]
    pub coarse_seconds_per_evaluation: f64,
    /// Seconds of the whole fit.
    pub seconds: f64,
    /// The score along every parameter's axis through the optimum.
    #[serde(default)]
    pub curves: Vec<AxisCurve>,
}

impl ImpulsePoseFit {
    /// The fitted pose, relative to the rig's.
    pub fn pose(&self) -> Pose {
        Pose { translate: self.translate, rotate_deg: self.rotate_deg }
    }
}

/// Scores poses against impulse frames.
struct ImpulseScorer<'a> {
    rig: &'a Rig,
    /// Points per axis over the LCD cell and over each wall cell.
    samples: (usize, usize),
    /// The frames fitted and their geometric columns (which do not move with the pose).
    frames: &'a [(&'a ImpulseResponse, Vec<f64>)],
    evaluations: Cell<usize>,
    seconds: std::cell::RefCell<Vec<f64>>,
}

/// The model's impulse responses, up to each frame's gain: `geometry` (one column per scene
/// cell) times the visible fraction of every wall cell cast from the cell's area with `rig`'s
/// occluders moved by `pose`, `samples` = (points per LCD-cell axis, per wall-cell axis).
fn predicted<'g>(rig: &Rig, pose: &Pose, columns: impl IndexedParallelIterator<Item = (usize, &'g [f64])>, samples: (usize, usize)) -> Result<Vec<Vec<f64>>> {
    let posed = rig.with_extra_pose(pose);
    let shapes = posed.occluder_shapes().map_err(|m| Error::invalid("<rig>", "occluders", m))?;
    let (wall, scene) = (posed.wall_grid(), posed.scene_grid());
    Ok(columns
        .map(|(cell, geometry)| {
            let v = area_visibility(&shapes, posed.distance, &wall, &scene, cell, samples.0, samples.1);
            geometry.iter().zip(&v).map(|(g, v)| g * v).collect()
        })
        .collect())
}

/// Gain and offset of `response` against `model` over `valid` cells, by least squares; returns
/// (residual sum of squares, cells used).
pub fn affine_rss(response: &[f64], model: &[f64], valid: &[bool]) -> (f64, usize) {
    let (mut n, mut sx, mut sy, mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for ((&y, &x), _) in response.iter().zip(model).zip(valid).filter(|(_, v)| **v) {
        n += 1.0;
        sx += x;
        sy += y;
        sxx += x * x;
        sxy += x * y;
        syy += y * y;
    }
    let (vxx, vxy, vyy) = (sxx - sx * sx / n, sxy - sx * sy / n, syy - sy * sy / n);
    let rss = if vxx > 1e-300 { vyy - vxy * vxy / vxx } else { vyy };
    (rss.max(1e-300), n as usize)
}

impl ImpulseScorer<'_> {
    /// The model's responses of every frame at pose `params`.
    fn models(&self, params: &[f64], samples: (usize, usize)) -> Result<Vec<Vec<f64>>> {
        predicted(self.rig, &Pose::from_params(params), self.frames.par_iter().map(|(f, g)| (f.cell, g.as_slice())), samples)
    }

    fn score(&self, params: &[f64]) -> Result<f64> {
        let t0 = Instant::now();
        let score = self
            .models(params, self.samples)?
            .iter()
            .zip(self.frames)
            .map(|(model, (f, _))| {
                let (rss, n) = affine_rss(&f.response, model, &f.valid);
                n as f64 * (rss / n as f64).ln()
            })
            .sum::<f64>();
        self.evaluations.set(self.evaluations.get() + 1);
        self.seconds.borrow_mut().push(t0.elapsed().as_secs_f64());
        if !score.is_finite() {
            return Err(Error::numerical("impulse pose fit", format!("the score at {} is not finite", search::show(params))));
        }
        Ok(score)
    }

    fn relative_rms(&self, params: &[f64]) -> Result<f64> {
        let (mut sum, mut count) = (0.0, 0usize);
        for (model, (f, _)) in self.models(params, (SCENE_SAMPLES, WALL_SAMPLES))?.iter().zip(self.frames) {
            let (rss, n) = affine_rss(&f.response, model, &f.valid);
            let peak = f.response.iter().zip(&f.valid).filter(|(_, v)| **v).map(|(r, _)| r.abs()).fold(0.0, f64::max);
            sum += rss / (peak * peak).max(1e-300);
            count += n;
        }
        Ok((sum / count.max(1) as f64).sqrt())
    }
}

/// The model's impulse responses (geometry times the area-sampled visible fraction, up to each
/// frame's gain) of scene cells `cells` with `rig`'s occluders moved by `pose`, sampled
/// `samples` = (points per LCD-cell axis, per wall-cell axis; the fit's own are
/// (SCENE_SAMPLES, WALL_SAMPLES)).
pub fn model_columns(rig: &Rig, pose: &Pose, cells: &[usize], samples: (usize, usize)) -> Result<Vec<Vec<f64>>> {
    let geometry: Vec<Vec<f64>> = cells.par_iter().map(|&cell| geometric_column(rig, cell)).collect();
    predicted(rig, pose, cells.par_iter().zip(&geometry).map(|(&cell, g)| (cell, g.as_slice())), samples)
}

/// Fits the rigid pose of `rig`'s occluders (relative to its stated pose) to impulse frames;
/// `rig` carries the emitter profile to use (measured from the same frames).
pub fn fit_pose_to_impulses(rig: &Rig, frames: &[ImpulseResponse], opts: &PoseFitOptions, progress: &dyn Fn(&str)) -> Result<ImpulsePoseFit> {
    let t0 = Instant::now();
    if rig.occluders.is_empty() {
        return Err(Error::Refused("a pose fit needs an occluder in the rig; this one is open".into()));
    }
    let used: Vec<&ImpulseResponse> = frames.iter().filter(|f| f.valid.iter().filter(|v| **v).count() >= MIN_VALID).collect();
    if used.is_empty() {
        return Err(Error::Refused(format!("no impulse frame has {MIN_VALID} or more wall cells with valid pixels; nothing to fit the pose to")));
    }
    let frames: Vec<(&ImpulseResponse, Vec<f64>)> = used.iter().map(|f| (*f, geometric_column(rig, f.cell))).collect();
    let scorer_at = |samples| ImpulseScorer { rig, samples, frames: &frames, evaluations: Cell::new(0), seconds: Default::default() };
    let (coarse, scorer) = (scorer_at(COARSE_SAMPLES), scorer_at((SCENE_SAMPLES, WALL_SAMPLES)));
    let range = search::ranges(opts)?;
    let coarse_score = |p: &[f64]| coarse.score(p);
    let mut best = Best::start(&coarse_score, vec![0.0; range.len()])?;
    coordinate_sweeps(&coarse_score, &range, &search::SWEEPS, &mut best, &|frac, b| {
        progress(&format!("impulse pose fit: sweep +-{:.0} % of the range: {} (score {:.2})", 100.0 * frac, search::show(&b.params), b.score))
    })?;
    let score = |p: &[f64]| scorer.score(p);
    let start_score = score(&vec![0.0; range.len()])?;
    let mut best = Best::start(&score, best.params)?;
    let (last_frac, last_points) = search::SWEEPS[search::SWEEPS.len() - 1];
    let step: Vec<f64> = range.iter().map(|r| r * last_frac * 2.0 / (last_points - 1) as f64).collect();
    nelder_mead(&score, &step, &mut best)?;
    // The curves a tenth as wide as the scene fit's: the impulse score is far narrower.
    let steps: Vec<f64> = curve_steps(&range).iter().map(|h| 0.1 * h).collect();
    let (curves, sigma) = axis_curves(&score, &best.params, &steps, IMPULSE_CURVE_REACH, &best.seen)?;
    let pose = Pose::from_params(&best.params);
    let median = |s: &ImpulseScorer| {
        let mut t = s.seconds.borrow().clone();
        t.sort_by(f64::total_cmp);
        t.get(t.len() / 2).copied().unwrap_or(0.0)
    };
    let fit = ImpulsePoseFit {
        translate: pose.translate,
        rotate_deg: pose.rotate_deg,
        units: rig.units.name().into(),
        score: best.score,
        start_score,
        sigma,
        relative_rms_residual: scorer.relative_rms(&best.params)?,
        cells: used.iter().map(|f| f.cell).collect(),
        evaluations: coarse.evaluations.get() + scorer.evaluations.get(),
        seconds_per_evaluation: median(&scorer),
        coarse_seconds_per_evaluation: median(&coarse),
        seconds: t0.elapsed().as_secs_f64(),
        curves,
    };
    progress(&format!("impulse pose fit: {} from {} frames (score {:.2} against {:.2} at the stated pose; {} poses, {:.1} s)", search::show(&best.params), fit.cells.len(), fit.score, fit.start_score, fit.evaluations, fit.seconds));
    Ok(fit)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    const RIG: &str = r#"{"units":"inches","distance":45,"wall":{"width":36,"height":24,"cells":[60,40]},
      "scene":{"width":14,"height":14,"cells":[14,14]},"depth_range":[0,0.5],"visibility_supersample":1,
      "occluders":[{"type":"sphere","center":[0,0,22],"radius":3},{"type":"sphere","center":[5,3,18],"radius":1.5}]}"#;

    /// Five exact frames (corners and centre) of an occluder moved from the stated pose: the fit
    /// finds the move.
    #[test]
    fn five_exact_frames_give_the_pose() {
        let rig = Rig::from_json(RIG, Path::new("r.json")).unwrap();
        let truth = Pose { translate: [0.31, -0.22, 0.4], rotate_deg: [0.0; 3] };
        let cells = [0, 13, 182, 195, 7 * 14 + 7];
        // Finer sampling than the model's, a gain and an offset.
        let truth_columns = model_columns(&rig, &truth, &cells, (6, 6)).unwrap();
        let frames: Vec<ImpulseResponse> = cells
            .iter()
            .zip(truth_columns)
            .map(|(&cell, column)| ImpulseResponse { cell, valid: vec![true; column.len()], response: column.iter().map(|c| 3.0 * c + 1e-6).collect() })
            .collect();
        let opts = PoseFitOptions::for_rig(&rig, false);
        let fit = fit_pose_to_impulses(&rig, &frames, &opts, &|_| {}).unwrap();
        let err: f64 = fit.translate.iter().zip(&truth.translate).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
        eprintln!("{fit:?}");
        assert!(err < 0.02, "fitted {:?}, truth {:?} (error {err} in)", fit.translate, truth.translate);
        assert!(fit.score < fit.start_score);
    }
}

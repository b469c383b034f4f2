//! The camera's blur from one capture: the Gaussian standard deviation (rig units) of the blur
//! whose transport the capture's block cross-validated held-out error prefers. A blurred photo
//! softens every penumbra; a sharp model then explains the soft edges with scene structure that
//! is not there (on the small rig, a blur of 1.5 wall cells left unmodelled cost 5.5 dB).
//!
//! The rig's transport is cast once; each candidate blurs a copy of it (`Transport::blur_by_camera`),
//! forms the normal equations with the folds, and is scored by the held-out error at its own
//! best level with the background chosen at the sharp model. A grid over 0 to `MAX_BLUR_CELLS`
//! wall cells, then golden-section steps around the best.

use serde::Serialize;

use super::held_out::HeldOut;
use crate::error::Result;
use crate::rig::Rig;
use crate::solve::background::BackgroundChoice;
use crate::transport;

/// Largest blur the fit considers, wall cells (standard deviation).
pub const MAX_BLUR_CELLS: f64 = 3.0;
/// Golden-section steps after the grid.
const REFINE_STEPS: usize = 6;

/// The fitted blur (report.json `camera_blur_fit`).
#[derive(Debug, Clone, Serialize)]
pub struct BlurFit {
    /// Fitted standard deviation, rig units (what the rig's `camera_blur` takes).
    pub camera_blur: f64,
    /// The same in wall cells (along x).
    pub camera_blur_cells: f64,
    /// Every blur tried, (standard deviation in wall cells, held-out score), in order tried.
    pub curve: Vec<(f64, f64)>,
    /// Components each evaluation used.
    pub components: usize,
}

/// Fits the camera's blur to `observation` (`observation[c][n]`, the rig's wall cells) with `components`
/// real components. The rig's own `camera_blur` is ignored (the fit starts from a sharp model).
pub fn fit_camera_blur(rig: &Rig, observation: &[Vec<f64>], components: usize, background: BackgroundChoice, progress: &dyn Fn(&str)) -> Result<BlurFit> {
    let sharp_rig = Rig { camera_blur: 0.0, ..rig.clone() };
    let sharp = transport::compute(&sharp_rig)?;
    let wall = sharp.wall;
    let held_out = HeldOut::new(&sharp, rig, observation, components, background, "the blur")?;
    // The background model is chosen once, at the sharp model.
    let at_sharp = held_out.choose_background(&sharp, "blur")?;
    let background_order = at_sharp.background_order;
    let mut curve: Vec<(f64, f64)> = vec![(0.0, at_sharp.score)];
    let mut score = |cells: f64| -> Result<f64> {
        if let Some(&(_, s)) = curve.iter().find(|(c, _)| (c - cells).abs() < 1e-9) {
            return Ok(s);
        }
        let mut t = sharp.clone();
        t.blur_by_camera(cells * wall.dx);
        let s = held_out.score(&t, background_order)?.map_or(f64::INFINITY, |c| c.score);
        curve.push((cells, s));
        progress(&format!("blur {cells:.2} wall cells: held-out score {s:.1}"));
        Ok(s)
    };
    let grid = [0.0, 0.5, 1.0, 1.5, 2.0, MAX_BLUR_CELLS];
    let mut values = Vec::new();
    for &g in &grid {
        values.push(score(g)?);
    }
    let best = (0..grid.len()).min_by(|&a, &b| values[a].total_cmp(&values[b])).expect("a grid");
    // Golden section inside the best grid point's neighbours.
    let (lo, hi) = (grid[best.saturating_sub(1)], grid[(best + 1).min(grid.len() - 1)]);
    super::held_out::golden_section(lo, hi, REFINE_STEPS, &mut score)?;
    let (cells, _) = curve.iter().copied().min_by(|a, b| a.1.total_cmp(&b.1)).expect("scores");
    Ok(BlurFit { camera_blur: cells * wall.dx, camera_blur_cells: cells, curve, components: held_out.components() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::camera::WallCamera;

    #[test]
    fn a_blurred_capture_gives_its_blur_back() {
        let rig = crate::app::demo::demo_rig().unwrap();
        let scene = crate::app::demo::demo_scene().unwrap();
        let cam = WallCamera { blur_cells: 1.2, ..Default::default() };
        let s = crate::app::simulate::simulate_with_camera(&rig, &scene, 30.0, 3, &cam, &|_| {}).unwrap();
        let fit = fit_camera_blur(&rig, &s.observation.noisy, 300, BackgroundChoice::None, &|_| {}).unwrap();
        assert!((fit.camera_blur_cells - 1.2).abs() < 0.25, "{fit:?}");
        let sharp = crate::app::simulate::simulate_in_memory(&rig, &scene, 30.0, 3, &|_| {}).unwrap();
        let none = fit_camera_blur(&rig, &sharp.observation.noisy, 300, BackgroundChoice::None, &|_| {}).unwrap();
        assert!(none.camera_blur_cells < 0.3, "{none:?}");
    }
}

//! A correction to the wall's corners in the camera frame, fitted to a few impulse frames
//! (few-impulse calibration, `"calibration": "fit"`). Corners clicked on a photo are off by a
//! pixel or two; that moves every shadow edge on the rectified wall as an occluder's pose error
//! would. With the occluder's model at its fitted pose the predicted frames are fixed, so each
//! candidate correction costs one re-rectification of the frames: the eight corner coordinates
//! are swept and refined (`fit::search`) to minimise sum_f N_f ln(RSS_f / N_f) of the frames
//! against their model columns (gain and offset by least squares per frame), over the wall cells
//! valid with the stated corners.

use serde::{Deserialize, Serialize};

use super::frames::FrameImage;
use super::homography::{Homography, Resampler};
use crate::error::Result;
use crate::fit::impulses::affine_rss;
use crate::fit::search::{coordinate_sweeps, nelder_mead, Best};
use crate::rig::Grid;

/// Half-width of the search per corner coordinate, frame-file pixels.
pub const SEARCH_PX: f64 = 4.0;
/// The sweeps: the full range at half-pixel steps, then a narrower one.
const SWEEPS: [(f64, usize); 2] = [(1.0, 17), (0.25, 9)];

/// The fitted corners (calibration.json's `wall_corners`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct CornerFit {
    /// The corrected corners, frame-file pixels, in the manifest's order.
    pub corners: [[f64; 2]; 4],
    /// The correction applied to each of the manifest's corners, pixels.
    pub shift_px: [[f64; 2]; 4],
    /// Score with the corrected corners (lower is better).
    pub score: f64,
    /// Score with the manifest's corners.
    pub start_score: f64,
    /// Corrections scored.
    pub evaluations: usize,
}

/// One impulse frame for the corner fit: the dark-subtracted photo and the model's response per
/// wall cell (geometry times visible fraction at the fitted pose).
pub struct FrameAndModel<'a> {
    /// The photo, dark subtracted.
    pub frame: &'a FrameImage,
    /// The model's response per wall cell.
    pub model: &'a [f64],
}

/// The resampler of frames shaped like `frame` with the wall's corners at `corners`; None where
/// the corners do not form a valid quadrilateral.
pub fn resampler_for(frame: &FrameImage, corners: &[[f64; 2]; 4], wall: &Grid, ignore: &[[f64; 4]]) -> Option<Resampler> {
    let h = Homography::from_wall_corners(wall, corners).ok()?;
    Some(Resampler::new(&h, frame.width, frame.height, frame.scale, wall, ignore))
}

/// Rectifies `frame` (dark subtracted): the mean of R, G, B per wall cell and which cells had
/// valid (unsaturated) pixels.
pub fn rectified(frame: &FrameImage, resampler: &Resampler) -> (Vec<f64>, Vec<bool>) {
    let valid: Vec<bool> = frame.saturated.iter().map(|s| !s).collect();
    let (rgb, ok) = resampler.rectify(&frame.rgb, &valid);
    (rgb.iter().map(|p| (p[0] + p[1] + p[2]) / 3.0).collect(), ok)
}

/// Fits a correction of the corners `stated` to `frames`.
pub fn fit_corners(frames: &[FrameAndModel], stated: &[[f64; 2]; 4], wall: &Grid, ignore: &[[f64; 4]]) -> Result<CornerFit> {
    let corners_of = |p: &[f64]| -> [[f64; 2]; 4] { std::array::from_fn(|k| [stated[k][0] + p[2 * k], stated[k][1] + p[2 * k + 1]]) };
    // The wall cells every frame covers with the stated corners: the score's fixed support.
    // The frames share one shape (calibration checks them against the dark frame), so one
    // resampler per candidate serves them all.
    let Some(first) = frames.first() else { return Err(crate::error::Error::Refused("no impulse frame to fit the wall's corners to".into())) };
    let support: Vec<Vec<bool>> = match resampler_for(first.frame, stated, wall, ignore) {
        Some(r) => frames.iter().map(|f| rectified(f.frame, &r).1).collect(),
        None => vec![vec![false; wall.len()]; frames.len()],
    };
    let evaluations = std::cell::Cell::new(0usize);
    let score = |p: &[f64]| -> Result<f64> {
        evaluations.set(evaluations.get() + 1);
        let Some(resampler) = resampler_for(first.frame, &corners_of(p), wall, ignore) else { return Ok(f64::INFINITY) };
        let mut total = 0.0;
        for (f, support) in frames.iter().zip(&support) {
            let (response, ok) = rectified(f.frame, &resampler);
            let used: Vec<bool> = support.iter().zip(&ok).map(|(a, b)| *a && *b).collect();
            let n0 = support.iter().filter(|v| **v).count() as f64;
            let (rss, n) = affine_rss(&response, f.model, &used);
            if n < 16 {
                return Ok(f64::INFINITY);
            }
            total += n0 * (rss / n as f64).ln();
        }
        Ok(total)
    };
    let range = vec![SEARCH_PX; 8];
    let mut best = Best::start(&score, vec![0.0; 8])?;
    let start_score = best.score;
    coordinate_sweeps(&score, &range, &SWEEPS, &mut best, &|_, _| {})?;
    nelder_mead(&score, &vec![0.25; 8], &mut best)?;
    let corners = corners_of(&best.params);
    Ok(CornerFit {
        corners,
        shift_px: std::array::from_fn(|k| [best.params[2 * k], best.params[2 * k + 1]]),
        score: best.score,
        start_score,
        evaluations: evaluations.get(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A photo of a known wall pattern, its corners stated 1-1.5 px off: the fit moves them back
    /// (the model is fixed here, so nothing else can take the error).
    #[test]
    fn shifted_corners_are_moved_back() {
        let wall = Grid { nx: 24, ny: 16, dx: 1.0, dy: 1.0, x0: -11.5, y0: -7.5 };
        let truth = [[20.0, 100.0], [140.0, 108.0], [150.0, 10.0], [12.0, 18.0]];
        let model: Vec<f64> = (0..wall.len()).map(|n| if ((n % 24) / 3 + (n / 24) / 3) % 2 == 0 { 1.0 } else { 0.2 }).collect();
        let h = Homography::from_wall_corners(&wall, &truth).unwrap();
        let rgb = Resampler::new(&h, 160, 120, 1.0, &wall, &[]).render(&model.iter().map(|v| [*v; 3]).collect::<Vec<_>>(), [0.0; 3]);
        let frame = FrameImage { width: 160, height: 120, scale: 1.0, rgb, saturated: vec![false; 160 * 120] };
        let mut stated = truth;
        stated[2][0] += 1.5;
        stated[0][1] -= 1.0;
        let fit = fit_corners(&[FrameAndModel { frame: &frame, model: &model }], &stated, &wall, &[]).unwrap();
        assert!(fit.score < fit.start_score);
        for (k, (got, want)) in fit.corners.iter().zip(&truth).enumerate() {
            let err = ((got[0] - want[0]).powi(2) + (got[1] - want[1]).powi(2)).sqrt();
            assert!(err < 0.3, "corner {k}: {got:?} against {want:?} ({err:.2} px; stated {:?})", stated[k]);
        }
    }
}

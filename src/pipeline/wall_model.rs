//! The real wall and sensor beside the forward model: a flat-field gain per wall cell (albedo
//! texture and vignetting, from a frame of the wall lit by the whole display at one level) and a
//! Poisson-Gaussian noise model (variance a mu + b per wall cell, estimated from the capture
//! itself) that weights the wall cells in the least-squares fit.
//!
//! The noise estimate needs no solve: the residual of each wall cell against the mean of its
//! four neighbours is mostly noise (penumbrae are smooth at the wall's pitch); its robust
//! variance in bins of the local mean intensity is fitted by a mu + b (after Foi et al.,
//! "Practical Poissonian-Gaussian noise modeling and fitting for single-image raw-data", 2008).

use serde::Serialize;

use crate::error::{Error, Result};
use crate::rig::Grid;
use crate::transport::Transport;

/// How the wall cells' noise is modelled (`--noise-model`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoiseModel {
    /// One variance for every wall cell (the paper's model).
    White,
    /// Variance a mu + b, estimated from the capture; wall cells weighted by its inverse.
    PoissonGaussian,
    /// Poisson-Gaussian where the capture shows a clear photon term, white otherwise.
    Auto,
}

/// The fitted noise model of a capture and what was done with it (report.json `noise_model`).
#[derive(Debug, Clone, Serialize)]
pub struct NoiseFit {
    /// "white" or "poisson-gaussian": the model used.
    pub model: String,
    /// a of the variance a mu + b (observation units).
    pub photon_variance_per_unit: f64,
    /// b of the variance a mu + b (observation units squared).
    pub read_variance: f64,
    /// a mu / b at the capture's mean intensity: the photon term's share of the noise there.
    pub photon_to_read: f64,
    /// Largest over smallest weight of a wall cell (1 for white).
    pub weight_ratio: f64,
    /// Why this model.
    pub reason: String,
}

/// Quantile bins of local mean intensity the variance is fitted over.
const BINS: usize = 16;
/// Var(y_n - mean of its 4 neighbours) / Var(y_n) for white noise: 1 + 4/16.
const LAPLACE_GAIN: f64 = 1.25;
/// `Auto` uses the Poisson-Gaussian weights when the photon term is at least this share of the
/// read term at the mean intensity and the weights differ by at least `MIN_WEIGHT_RATIO`:
/// below that the weights are within the fit's own scatter (a white simulated capture fits
/// a mu / b of 0.6 to 0.7 on the small rig at 30 dB: the signal's own curvature).
const MIN_PHOTON_TO_READ: f64 = 2.0;
/// See `MIN_PHOTON_TO_READ`.
const MIN_WEIGHT_RATIO: f64 = 2.0;

/// Per wall cell, the mean of the 3 x 3 neighbourhood (cells at the edge: of what exists).
fn local_mean(wall: &Grid, y: &[f64]) -> Vec<f64> {
    let (nx, ny) = (wall.nx, wall.ny);
    (0..nx * ny)
        .map(|n| {
            let (i, j) = ((n % nx) as isize, (n / nx) as isize);
            let (mut s, mut c) = (0.0, 0.0);
            for dj in -1..=1 {
                for di in -1..=1 {
                    let (a, b) = (i + di, j + dj);
                    if a >= 0 && b >= 0 && (a as usize) < nx && (b as usize) < ny {
                        s += y[b as usize * nx + a as usize];
                        c += 1.0;
                    }
                }
            }
            s / c
        })
        .collect()
}

/// Fits the variance a mu + b of the capture (every channel pooled: one sensor) and decides,
/// for `model`, whether to weight. None for `White`, or when the wall is too small to fit.
pub fn fit_noise(wall: &Grid, observation: &[Vec<f64>], model: NoiseModel) -> Option<(NoiseFit, Vec<f64>)> {
    if model == NoiseModel::White || wall.nx < 5 || wall.ny < 5 {
        return None;
    }
    let nx = wall.nx;
    let mus: Vec<Vec<f64>> = observation.iter().map(|y| local_mean(wall, y)).collect();
    let mut samples: Vec<(f64, f64)> = Vec::new();
    for (y, mu) in observation.iter().zip(&mus) {
        for j in 1..wall.ny - 1 {
            for i in 1..nx - 1 {
                let n = j * nx + i;
                let d = y[n] - 0.25 * (y[n - 1] + y[n + 1] + y[n - nx] + y[n + nx]);
                samples.push((mu[n], d.abs()));
            }
        }
    }
    samples.sort_by(|a, b| a.0.total_cmp(&b.0));
    let per_bin = samples.len() / BINS;
    if per_bin < 20 {
        return None;
    }
    // Robust variance per bin: (median |d| / 0.6745)^2 / LAPLACE_GAIN.
    let bins: Vec<(f64, f64)> = samples
        .chunks(per_bin)
        .filter(|c| c.len() == per_bin)
        .map(|c| {
            let mean_mu = c.iter().map(|s| s.0).sum::<f64>() / c.len() as f64;
            let mut d: Vec<f64> = c.iter().map(|s| s.1).collect();
            d.sort_by(f64::total_cmp);
            let med = d[d.len() / 2] / 0.6745;
            (mean_mu, med * med / LAPLACE_GAIN)
        })
        .collect();
    let (a, b) = fit_line_nonnegative(&bins);
    let mean_mu = samples.iter().map(|s| s.0).sum::<f64>() / samples.len() as f64;
    let photon_to_read = if b > 0.0 { a * mean_mu.max(0.0) / b } else if a > 0.0 { f64::INFINITY } else { 0.0 };
    // One weight per wall cell (the transport is shared by the channels): the inverse of the
    // channels' mean variance at the local mean intensity, normalised to mean 1.
    let floor = 1e-6 * (a * mean_mu.abs() + b).max(1e-300);
    let mut w: Vec<f64> = (0..wall.len())
        .map(|n| {
            let var = mus.iter().map(|m| a * m[n].max(0.0) + b).sum::<f64>() / mus.len() as f64;
            1.0 / var.max(floor)
        })
        .collect();
    let mean_w = w.iter().sum::<f64>() / w.len() as f64;
    w.iter_mut().for_each(|v| *v /= mean_w);
    let (lo, hi) = w.iter().fold((f64::INFINITY, 0.0f64), |(l, h), &v| (l.min(v), h.max(v)));
    let ratio = hi / lo;
    let clear = photon_to_read >= MIN_PHOTON_TO_READ && ratio >= MIN_WEIGHT_RATIO;
    let weighted = model == NoiseModel::PoissonGaussian || clear;
    let reason = match (model, clear) {
        (NoiseModel::PoissonGaussian, _) => "asked for (--noise-model poisson-gaussian)".to_string(),
        (_, true) => format!("auto: the photon term is {photon_to_read:.2} x the read term at the mean intensity and the weights differ {ratio:.2}-fold"),
        (_, false) => format!("auto: photon term {photon_to_read:.2} x the read term at the mean intensity (weights would differ {ratio:.2}-fold): below {MIN_PHOTON_TO_READ} x and {MIN_WEIGHT_RATIO}-fold, white noise kept"),
    };
    let fit = NoiseFit {
        model: if weighted { "poisson-gaussian" } else { "white" }.into(),
        photon_variance_per_unit: a,
        read_variance: b,
        photon_to_read,
        weight_ratio: if weighted { ratio } else { 1.0 },
        reason,
    };
    Some((fit, if weighted { w } else { Vec::new() }))
}

/// Least-squares v = a mu + b over `points` (mu, v) with a, b >= 0.
fn fit_line_nonnegative(points: &[(f64, f64)]) -> (f64, f64) {
    let n = points.len() as f64;
    let (sx, sy) = points.iter().fold((0.0, 0.0), |(a, b), p| (a + p.0, b + p.1));
    let (mx, my) = (sx / n, sy / n);
    let sxx: f64 = points.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let a = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    let b = my - a * mx;
    if a < 0.0 {
        return (0.0, my.max(0.0));
    }
    if b < 0.0 {
        let sxx0: f64 = points.iter().map(|p| p.0 * p.0).sum();
        let sxy0: f64 = points.iter().map(|p| p.0 * p.1).sum();
        return (if sxx0 > 0.0 { (sxy0 / sxx0).max(0.0) } else { 0.0 }, 0.0);
    }
    (a, b)
}

/// Wall cells whose predicted flat frame is below this fraction of its median are left at the
/// gain of their reliable neighbours (deep shadow: the ratio is noise there).
const FLAT_RELIABLE: f64 = 0.1;

/// The wall's gain per channel and cell (albedo x vignetting x whatever else scales the wall
/// uniformly) from a flat-field frame `flat` (the wall photographed with every scene cell lit
/// at one level, background-subtracted like a capture): flat / (A 1), normalised to mean 1 over
/// the cells the display lights well. `file` names the frame in errors.
pub fn flat_field_gain(transport: &Transport, flat: &[Vec<f64>], file: &str) -> Result<Vec<Vec<f64>>> {
    let n = transport.n_wall();
    let predicted: Vec<f64> = (0..n).map(|w| transport.row(w).iter().map(|&v| v as f64).sum()).collect();
    let mut sorted = predicted.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[n / 2];
    let reliable: Vec<bool> = predicted.iter().map(|&p| p > FLAT_RELIABLE * median && p > 0.0).collect();
    let wall = transport.wall;
    flat.iter()
        .map(|f| {
            if f.len() != n {
                return Err(Error::Refused(format!("{file}: the flat-field frame has {} wall cells, the rig has {n}", f.len())));
            }
            // Cells the frame did not see (NaN) are filled like the unreliable ones.
            let mut ratio: Vec<f64> = (0..n).map(|w| if reliable[w] && f[w].is_finite() { f[w] / predicted[w] } else { f64::NAN }).collect();
            let good: Vec<f64> = ratio.iter().copied().filter(|r| r.is_finite()).collect();
            let mean = good.iter().sum::<f64>() / good.len().max(1) as f64;
            if !(mean > 0.0 && mean.is_finite()) {
                return Err(Error::Refused(format!("{file}: the flat-field frame is not positive where the display lights the wall (mean ratio {mean:.3e}): give a background-subtracted frame of the wall under the whole display lit")));
            }
            ratio.iter_mut().for_each(|r| *r /= mean);
            fill_from_neighbours(&wall, &mut ratio);
            Ok(ratio.iter().map(|r| r.max(0.05)).collect())
        })
        .collect()
}

/// Replaces NaN cells by the mean of their finite neighbours, growing inwards; 1 where none.
fn fill_from_neighbours(wall: &Grid, v: &mut [f64]) {
    let nx = wall.nx;
    for _ in 0..(wall.nx + wall.ny) {
        let holes: Vec<usize> = (0..v.len()).filter(|&n| v[n].is_nan()).collect();
        if holes.is_empty() {
            return;
        }
        let fills: Vec<(usize, f64)> = holes
            .iter()
            .filter_map(|&n| {
                let (i, j) = (n % nx, n / nx);
                let near = [(i > 0).then(|| n - 1), (i + 1 < nx).then(|| n + 1), (j > 0).then(|| n - nx), (j + 1 < wall.ny).then(|| n + nx)];
                let vals: Vec<f64> = near.iter().flatten().map(|&m| v[m]).filter(|x| x.is_finite()).collect();
                (!vals.is_empty()).then(|| (n, vals.iter().sum::<f64>() / vals.len() as f64))
            })
            .collect();
        if fills.is_empty() {
            break;
        }
        for (n, f) in fills {
            v[n] = f;
        }
    }
    v.iter_mut().filter(|x| x.is_nan()).for_each(|x| *x = 1.0);
}

/// Smoothing scale of `denoised_gain`'s smooth part, wall cells (vignetting and the emitter's
/// fall-off vary over tens of cells).
const GAIN_SMOOTH_CELLS: f64 = 3.0;

/// The mean of several flat-field gains (one per frame, from `flat_field_gain`) with its noise
/// shrunk away: the detail around a smooth part (a Gaussian of `GAIN_SMOOTH_CELLS`) is kept in
/// the proportion its variance exceeds the frames' own scatter (a Wiener factor), so an albedo
/// texture stays and the camera's noise does not pass into the model. With one frame the mean
/// is returned as it is. Also returns the factor kept (1: all the detail).
pub fn denoised_gain(wall: &Grid, gains: &[Vec<f64>]) -> (Vec<f64>, f64) {
    let k = gains.len();
    let n = wall.len();
    let mean: Vec<f64> = (0..n).map(|w| gains.iter().map(|g| g[w]).sum::<f64>() / k as f64).collect();
    if k < 2 {
        return (mean, 1.0);
    }
    // Variance of the mean gain from the frames' scatter, averaged over the wall.
    let noise = (0..n).map(|w| gains.iter().map(|g| (g[w] - mean[w]).powi(2)).sum::<f64>() / (k * (k - 1)) as f64).sum::<f64>() / n as f64;
    let mut smooth = mean.clone();
    crate::transport::blur_wall_major(&mut smooth, wall, 1, [GAIN_SMOOTH_CELLS; 2]);
    let detail = mean.iter().zip(&smooth).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / n as f64;
    let keep = if detail > 0.0 { (1.0 - noise / detail).clamp(0.0, 1.0) } else { 0.0 };
    (smooth.iter().zip(&mean).map(|(s, m)| s + keep * (m - s)).collect(), keep)
}

/// The model with the wall's gain in it: the transport's rows scaled by the channels' mean gain
/// per wall cell, and each channel's observation by its own gain's departure from that mean
/// (1 for a grey wall). The noise stays as the camera made it, where dividing the observation
/// by the gain would amplify it in the dark corners.
pub fn with_flat_field(transport: &Transport, observation: &[Vec<f64>], gain: &[Vec<f64>]) -> (Transport, Vec<Vec<f64>>) {
    let n = transport.n_wall();
    let mean: Vec<f64> = (0..n).map(|w| gain.iter().map(|g| g[w]).sum::<f64>() / gain.len().max(1) as f64).collect();
    let observed = observation.iter().zip(gain).map(|(y, g)| (0..n).map(|w| y[w] * mean[w] / g[w]).collect()).collect();
    (transport.scaled_rows(&mean), observed)
}

/// The observation divided by the flat-field gain, per channel.
pub fn flat_field_corrected(observation: &[Vec<f64>], gain: &[Vec<f64>]) -> Vec<Vec<f64>> {
    observation.iter().zip(gain).map(|(y, g)| y.iter().zip(g).map(|(a, b)| a / b).collect()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::camera::WallCamera;

    fn wall() -> Grid {
        Grid { nx: 60, ny: 40, dx: 1.0, dy: 1.0, x0: 0.0, y0: 0.0 }
    }

    /// A smooth capture with a shadow band, from 0.2 to 1.
    fn smooth(w: &Grid) -> Vec<Vec<f64>> {
        vec![(0..w.len()).map(|n| 0.6 + 0.4 * ((n % w.nx) as f64 / 9.0).sin() * ((n / w.nx) as f64 / 13.0).cos()).collect()]
    }

    #[test]
    fn photon_and_read_terms_are_recovered() {
        let w = wall();
        let clean = smooth(&w);
        // Variance 1e-4 v (peak 1, 1e4 photons) + read 1e-5^... : 1e-3^2 = 1e-6.
        let cam = WallCamera { peak_photons: Some(1e4), ..Default::default() };
        let noisy = cam.add_noise(&clean, 1e-3, 7);
        let peak = clean[0].iter().fold(0.0f64, |a, &v| a.max(v));
        let (fit, weights) = fit_noise(&w, &noisy, NoiseModel::Auto).unwrap();
        assert_eq!(fit.model, "poisson-gaussian", "{fit:?}");
        let a_true = peak / 1e4;
        assert!((fit.photon_variance_per_unit / a_true - 1.0).abs() < 0.2, "{fit:?} against a = {a_true}");
        assert!(fit.read_variance < 5e-6, "{fit:?}");
        assert_eq!(weights.len(), w.len());
        assert!((weights.iter().sum::<f64>() / w.len() as f64 - 1.0).abs() < 1e-9);
    }

    #[test]
    fn white_noise_stays_white() {
        let w = wall();
        let noisy = WallCamera::default().add_noise(&smooth(&w), 1e-2, 8);
        let (fit, weights) = fit_noise(&w, &noisy, NoiseModel::Auto).unwrap();
        assert_eq!(fit.model, "white", "{fit:?}");
        assert!(weights.is_empty());
        assert!((fit.read_variance / 1e-4 - 1.0).abs() < 0.2, "{fit:?}");
        assert!(fit_noise(&w, &noisy, NoiseModel::White).is_none());
    }

    #[test]
    fn unreliable_cells_are_filled_from_their_neighbours() {
        let w = Grid { nx: 4, ny: 3, dx: 1.0, dy: 1.0, x0: 0.0, y0: 0.0 };
        let mut v = vec![1.0, f64::NAN, 3.0, 1.0, 1.0, f64::NAN, f64::NAN, 1.0, 1.0, 1.0, 1.0, 1.0];
        fill_from_neighbours(&w, &mut v);
        assert!(v.iter().all(|x| x.is_finite()));
        assert!((v[1] - 2.0).abs() < 1e-12);
    }
}

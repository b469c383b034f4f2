//! The simulator: hidden scenes made of textured planar rectangles at depths a (z = (1 + a) D),
//! their ground-truth light fields, and noisy observations at a target observation PSNR.
//!
//! The ray from wall point u through scene-plane point x meets depth a at (1 + a) x - a u (lateral),
//! so l(x, u) = t((1 + a) x - a u) for a texture t; nearer planes (smaller a) hide farther ones.
//! Observation PSNR is 20 log10((max - min) / s) of the noise-free observation over all channels.

pub mod scene;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

use crate::rig::Grid;
use crate::transport::Transport;
pub use scene::Scene;

/// A light field of C colour channels, each wall-major: `channels[c][n * M + m]` is the radiance
/// of the ray from scene cell m to wall cell n.
#[derive(Debug, Clone)]
pub struct LightField {
    /// Wall grid (u, v).
    pub wall: Grid,
    /// Scene grid (x, y).
    pub scene: Grid,
    /// Radiance per channel, wall-major.
    pub channels: Vec<Vec<f64>>,
}

impl LightField {
    /// The view from wall cell n of channel c: one value per scene cell (row-major, My rows).
    pub fn view(&self, c: usize, n: usize) -> &[f64] {
        let m = self.scene.len();
        &self.channels[c][n * m..(n + 1) * m]
    }
}

/// Renders the ground-truth light field of `scene`, averaging `supersample`^2 rays per scene cell
/// (anti-aliasing at texture edges).
pub fn render(scene: &Scene, wall: &Grid, grid: &Grid, supersample: usize) -> LightField {
    let (n, m) = (wall.len(), grid.len());
    let s = supersample.max(1);
    let channels: Vec<Vec<f64>> = (0..3)
        .map(|c| {
            let mut out = vec![0.0; n * m];
            out.par_chunks_mut(m).enumerate().for_each(|(nn, row)| {
                let u = wall.center(nn % wall.nx, nn / wall.nx);
                for (k, v) in row.iter_mut().enumerate() {
                    let x = grid.center(k % grid.nx, k / grid.nx);
                    let mut acc = 0.0;
                    for a in 0..s {
                        for b in 0..s {
                            let xs = grid.sub_sample(x, a, b, s);
                            acc += scene.radiance(xs, u)[c];
                        }
                    }
                    *v = acc / (s * s) as f64;
                }
            });
            out
        })
        .collect();
    LightField { wall: *wall, scene: *grid, channels }
}

/// A simulated observation: the clean and noisy wall images per channel and the noise level used.
#[derive(Debug, Clone)]
pub struct Observation {
    /// Noise-free y = A l per channel (N values each).
    pub clean: Vec<Vec<f64>>,
    /// y + Gaussian noise per channel.
    pub noisy: Vec<Vec<f64>>,
    /// Noise standard deviation s, observation units.
    pub sigma: f64,
}

/// Observes a light field through the transport and adds white Gaussian noise at `obs_psnr_db`
/// (infinite: no noise), seeded.
pub fn observe(transport: &Transport, lf: &LightField, obs_psnr_db: f64, seed: u64) -> Observation {
    let clean: Vec<Vec<f64>> = lf.channels.iter().map(|ch| transport.apply(ch)).collect();
    let (lo, hi) = clean.iter().flatten().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    let range = (hi - lo).max(0.0);
    let sigma = if obs_psnr_db.is_finite() { range / 10f64.powf(obs_psnr_db / 20.0) } else { 0.0 };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noisy = clean
        .iter()
        .map(|ch| {
            ch.iter()
                .map(|&v| {
                    let z: f64 = StandardNormal.sample(&mut rng);
                    v + sigma * z
                })
                .collect()
        })
        .collect();
    Observation { clean, noisy, sigma }
}

/// PSNR in dB of `est` against `truth` for a given peak (the truth's range, max - min).
pub fn psnr_db(est: &[f64], truth: &[f64], peak: f64) -> f64 {
    let mse = est.iter().zip(truth).map(|(a, b)| (a - b) * (a - b)).sum::<f64>() / truth.len().max(1) as f64;
    if mse == 0.0 { f64::INFINITY } else { 10.0 * (peak * peak / mse).log10() }
}

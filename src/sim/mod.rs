//! The simulator: hidden scenes made of textured planar rectangles at depths a (z = (1 + a) D),
//! their ground-truth light fields, and noisy observations at a target observation PSNR.
//!
//! The ray from wall point u through scene-plane point x meets depth a at (1 + a) x - a u (lateral),
//! so l(x, u) = t((1 + a) x - a u) for a texture t; nearer planes (smaller a) hide farther ones.
//! Observation PSNR is 20 log10((max - min) / s) of the noise-free observation over all channels.

pub mod camera;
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
    let mut channels: Vec<Vec<f64>> = (0..3).map(|_| vec![0.0; n * m]).collect();
    let [r, g, b] = &mut channels[..] else { unreachable!("three channels") };
    r.par_chunks_mut(m).zip(g.par_chunks_mut(m)).zip(b.par_chunks_mut(m)).enumerate().for_each(|(nn, ((r, g), b))| render_view(scene, wall, grid, supersample, nn, [r, g, b]));
    LightField { wall: *wall, scene: *grid, channels }
}

/// The ground truth seen from wall cell `n`: one value per scene cell in each of the three
/// channels' `out`, `supersample`^2 rays per scene cell.
pub fn render_view(scene: &Scene, wall: &Grid, grid: &Grid, supersample: usize, n: usize, out: [&mut [f64]; 3]) {
    let s = supersample.max(1);
    let u = wall.center(n % wall.nx, n / wall.nx);
    let [r, g, b] = out;
    for (k, ((r, g), b)) in r.iter_mut().zip(g.iter_mut()).zip(b.iter_mut()).enumerate() {
        let x = grid.center(k % grid.nx, k / grid.nx);
        let mut acc = [0.0; 3];
        for a in 0..s {
            for bb in 0..s {
                let v = scene.radiance(grid.sub_sample(x, a, bb, s), u);
                for c in 0..3 {
                    acc[c] += v[c];
                }
            }
        }
        let norm = (s * s) as f64;
        (*r, *g, *b) = (acc[0] / norm, acc[1] / norm, acc[2] / norm);
    }
}

/// The noise-free observation of `scene` through the transport, y = A l per channel, without
/// holding its light field: each wall cell's view is rendered and weighted on its own (the same
/// numbers as `observe` of `render`).
pub fn observe_scene(transport: &Transport, scene: &Scene, supersample: usize) -> Vec<Vec<f64>> {
    let m = transport.n_scene();
    let per_cell: Vec<[f64; 3]> = (0..transport.n_wall())
        .into_par_iter()
        .map_init(
            || [vec![0.0; m], vec![0.0; m], vec![0.0; m]],
            |[r, g, b], n| {
                render_view(scene, &transport.wall, &transport.scene, supersample, n, [r, g, b]);
                [&*r, &*g, &*b].map(|l| transport.observe_cell(n, l))
            },
        )
        .collect();
    (0..3).map(|c| per_cell.iter().map(|v| v[c]).collect()).collect()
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
    with_noise(lf.channels.iter().map(|ch| transport.apply(ch)).collect(), obs_psnr_db, seed)
}

/// The white noise's standard deviation that gives `clean` (every channel) the observation
/// PSNR `obs_psnr_db`: (max - min) / 10^(PSNR / 20); 0 for an infinite PSNR.
pub fn noise_sigma(clean: &[Vec<f64>], obs_psnr_db: f64) -> f64 {
    let (lo, hi) = clean.iter().flatten().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    let range = (hi - lo).max(0.0);
    if obs_psnr_db.is_finite() { range / 10f64.powf(obs_psnr_db / 20.0) } else { 0.0 }
}

/// A noise-free observation `clean` plus white Gaussian noise at `obs_psnr_db` (infinite: no
/// noise), seeded.
pub fn with_noise(clean: Vec<Vec<f64>>, obs_psnr_db: f64, seed: u64) -> Observation {
    let sigma = noise_sigma(&clean, obs_psnr_db);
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

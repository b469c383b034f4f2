//! The wall as a real camera photographs it: what a capture adds to the ideal y = A l of the
//! forward model. Ambient light, a wall albedo texture, the lens's vignetting, its blur and
//! Poisson-Gaussian (shot plus read) noise, each off by default. `simulate` and `check-mismatch`
//! use it to measure what each departure costs and what its mitigation wins back.
//!
//! Order, as in a camera: the wall's radiance is albedo x (irradiance from the scene + ambient);
//! the lens blurs it and darkens the corners; the sensor counts photons and adds read noise.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::rig::Grid;

/// The departures of a photographed wall from the model's ideal one (all zero: the ideal wall).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct WallCamera {
    /// Ambient light, as a fraction of the clean observation's mean per channel: a constant of
    /// this size plus a left-to-right gradient of half of it.
    pub ambient: f64,
    /// Relative RMS of a smooth random albedo texture on the wall (0: a uniform white wall).
    pub albedo: f64,
    /// Fall-off of the vignetting at the wall's corners: the image is multiplied by
    /// 1 - vignetting (r / r_corner)^2, r from the wall's centre.
    pub vignetting: f64,
    /// The lens's Gaussian blur, standard deviation in wall cells.
    pub blur_cells: f64,
    /// Poisson-Gaussian noise: photons counted where the clean observation peaks (None: white
    /// Gaussian noise only). The read noise is the observation PSNR's white noise.
    pub peak_photons: Option<f64>,
}

/// Correlation length of the albedo texture, wall cells.
pub const ALBEDO_CORRELATION_CELLS: f64 = 2.0;

impl WallCamera {
    /// Whether this camera departs from the ideal wall at all (besides white noise).
    pub fn is_ideal(&self) -> bool {
        *self == WallCamera::default()
    }

    /// Whether it changes the wall's gain per cell (albedo or vignetting): what a flat-field
    /// frame corrects.
    pub fn has_gain(&self) -> bool {
        self.albedo > 0.0 || self.vignetting > 0.0
    }

    /// The wall's gain per cell, albedo x vignetting (mean about 1), seeded.
    pub fn gain(&self, wall: &Grid, seed: u64) -> Vec<f64> {
        let mut g = vec![1.0; wall.len()];
        if self.albedo > 0.0 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xa1be_d0);
            let white: Vec<f64> = (0..wall.len()).map(|_| StandardNormal.sample(&mut rng)).collect();
            let mut smooth = blur(wall, &white, ALBEDO_CORRELATION_CELLS);
            let mean = smooth.iter().sum::<f64>() / smooth.len().max(1) as f64;
            smooth.iter_mut().for_each(|v| *v -= mean);
            let rms = (smooth.iter().map(|v| v * v).sum::<f64>() / smooth.len().max(1) as f64).sqrt();
            for (gi, s) in g.iter_mut().zip(&smooth) {
                *gi *= (1.0 + self.albedo * s / rms.max(1e-300)).max(0.05);
            }
        }
        if self.vignetting > 0.0 {
            let (cx, cy) = ((wall.nx as f64 - 1.0) / 2.0, (wall.ny as f64 - 1.0) / 2.0);
            let corner = (cx * wall.dx).hypot(cy * wall.dy).max(1e-300);
            for j in 0..wall.ny {
                for i in 0..wall.nx {
                    let r = ((i as f64 - cx) * wall.dx).hypot((j as f64 - cy) * wall.dy) / corner;
                    g[j * wall.nx + i] *= 1.0 - self.vignetting * r * r;
                }
            }
        }
        g
    }

    /// The photographed wall before noise: `clean` (per channel, wall cells row-major) through
    /// ambient light, albedo, blur and vignetting.
    pub fn expose(&self, wall: &Grid, clean: &[Vec<f64>], seed: u64) -> Vec<Vec<f64>> {
        let albedo = WallCamera { vignetting: 0.0, ..*self }.gain(wall, seed);
        let vignette = WallCamera { albedo: 0.0, ..*self }.gain(wall, seed);
        clean
            .iter()
            .map(|y| {
                let mean = y.iter().sum::<f64>() / y.len().max(1) as f64;
                let lit: Vec<f64> = (0..y.len())
                    .map(|n| {
                        let ambient = mean * self.ambient * (1.0 + ((n % wall.nx) as f64 / wall.nx as f64 - 0.5));
                        albedo[n] * (y[n] + ambient)
                    })
                    .collect();
                let seen = if self.blur_cells > 0.0 { blur(wall, &lit, self.blur_cells) } else { lit };
                seen.iter().zip(&vignette).map(|(v, g)| v * g).collect()
            })
            .collect()
    }

    /// `exposed` (from `expose`) with the sensor's noise: white Gaussian noise of `read_sigma`
    /// and, with `peak_photons`, shot noise of variance v x peak / photons. Seeded.
    pub fn add_noise(&self, exposed: &[Vec<f64>], read_sigma: f64, seed: u64) -> Vec<Vec<f64>> {
        let peak = exposed.iter().flatten().fold(0.0f64, |a, &v| a.max(v));
        let shot_per_unit = self.peak_photons.map_or(0.0, |p| peak / p.max(1e-300));
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        exposed
            .iter()
            .map(|y| {
                y.iter()
                    .map(|&v| {
                        let z: f64 = StandardNormal.sample(&mut rng);
                        v + (v.max(0.0) * shot_per_unit + read_sigma * read_sigma).sqrt() * z
                    })
                    .collect()
            })
            .collect()
    }
}

/// `image` (wall cells, row-major) blurred by a Gaussian of standard deviation `sigma_cells`
/// (the transport's blur: `transport::blur_wall_major`).
pub fn blur(wall: &Grid, image: &[f64], sigma_cells: f64) -> Vec<f64> {
    let mut out = image.to_vec();
    crate::transport::blur_wall_major(&mut out, wall, 1, [sigma_cells; 2]);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wall() -> Grid {
        Grid { nx: 40, ny: 30, dx: 1.0, dy: 1.0, x0: 0.0, y0: 0.0 }
    }

    #[test]
    fn the_ideal_camera_changes_nothing() {
        let w = wall();
        let clean = vec![(0..w.len()).map(|n| (n % 7) as f64).collect::<Vec<f64>>()];
        assert_eq!(WallCamera::default().expose(&w, &clean, 1), clean);
        assert!(WallCamera::default().is_ideal());
    }

    #[test]
    fn gain_texture_and_vignetting_have_their_stated_sizes() {
        let w = wall();
        let g = WallCamera { albedo: 0.1, ..Default::default() }.gain(&w, 3);
        let mean = g.iter().sum::<f64>() / g.len() as f64;
        let rms = (g.iter().map(|v| (v - 1.0).powi(2)).sum::<f64>() / g.len() as f64).sqrt();
        assert!((mean - 1.0).abs() < 1e-9 && (rms - 0.1).abs() < 1e-9, "mean {mean}, rms {rms}");
        let v = WallCamera { vignetting: 0.3, ..Default::default() }.gain(&w, 3);
        assert!((v[0] - 0.7).abs() < 1e-12, "corner {}", v[0]);
        assert!(v[15 * 40 + 20] > 0.99);
    }

    #[test]
    fn blur_keeps_constants_and_the_mean_of_an_impulse() {
        let w = wall();
        let flat = blur(&w, &vec![2.0; w.len()], 1.5);
        assert!(flat.iter().all(|v| (v - 2.0).abs() < 1e-12));
        let mut imp = vec![0.0; w.len()];
        imp[15 * 40 + 20] = 1.0;
        let b = blur(&w, &imp, 1.5);
        assert!((b.iter().sum::<f64>() - 1.0).abs() < 1e-3);
        assert!(b[15 * 40 + 20] < 0.1 && b[15 * 40 + 21] > 0.05);
    }

    #[test]
    fn shot_noise_grows_with_the_signal() {
        let w = wall();
        let bright = vec![vec![1.0; w.len()], vec![0.1; w.len()]];
        let cam = WallCamera { peak_photons: Some(100.0), ..Default::default() };
        let noisy = cam.add_noise(&bright, 0.0, 5);
        let var = |c: usize, level: f64| noisy[c].iter().map(|v| (v - level).powi(2)).sum::<f64>() / w.len() as f64;
        // Variance v x peak / photons: 0.01 and 0.001.
        assert!((var(0, 1.0) / 0.01 - 1.0).abs() < 0.15, "{}", var(0, 1.0));
        assert!((var(1, 0.1) / 0.001 - 1.0).abs() < 0.15, "{}", var(1, 0.1));
    }
}

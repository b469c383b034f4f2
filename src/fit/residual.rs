//! How far the score's curvature can be trusted as an error bar on the pose. The scene-capture
//! score (sum over channels of N ln(q_c / N)) counts every wall cell as an independent
//! observation; where the misfit is model error (an emitter profile, the LCD cells' area, the
//! geometry) the residuals of neighbouring cells move together and the curvature overstates what
//! the capture says about the pose. The residual image's lag-one correlations along the wall's
//! rows and columns, rho_u and rho_v (pooled over channels), give for a separable first-order
//! autoregressive field the number of independent cells
//! N_eff = N (1 - rho_u) / (1 + rho_u) x (1 - rho_v) / (1 + rho_v),
//! and the standard deviations from the curvature are scaled by sqrt(N / N_eff) (the sandwich
//! estimator's correction for a likelihood that assumes white residuals).

use serde::Serialize;

/// Correlations above this are clamped: a residual smoother than this says its cells are nearly
/// one observation, and the inflation stays finite (sqrt(N / N_eff) at most about 14).
pub const MAX_CORRELATION: f64 = 0.99;

/// What the residual's correlation did to the curvature's error bars (pose.json).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ResidualCorrelation {
    /// Lag-one correlation of the residual along the wall's rows (u) and columns (v), pooled
    /// over channels, clamped to [0, MAX_CORRELATION].
    pub lag_one: [f64; 2],
    /// N / N_eff: the factor the variances from the curvature were multiplied by.
    pub variance_inflation: f64,
}

/// The residual correlation of `channels` (each nx x ny wall cells, wall-major: n = j nx + i),
/// each channel's mean removed.
pub fn of(channels: &[Vec<f64>], nx: usize, ny: usize) -> ResidualCorrelation {
    let (mut sq, mut along_u, mut along_v) = (0.0, 0.0, 0.0);
    let (mut pairs_u, mut pairs_v, mut cells) = (0usize, 0usize, 0usize);
    for r in channels.iter().filter(|r| r.len() == nx * ny && !r.is_empty()) {
        let mean = r.iter().sum::<f64>() / r.len() as f64;
        let e = |i: usize, j: usize| r[j * nx + i] - mean;
        for j in 0..ny {
            for i in 0..nx {
                sq += e(i, j) * e(i, j);
                if i + 1 < nx {
                    along_u += e(i, j) * e(i + 1, j);
                    pairs_u += 1;
                }
                if j + 1 < ny {
                    along_v += e(i, j) * e(i, j + 1);
                    pairs_v += 1;
                }
            }
        }
        cells += r.len();
    }
    // Per-pair means over the per-cell variance (the usual autocorrelation estimate).
    let rho = |sum: f64, pairs: usize| {
        if pairs == 0 || !(sq > 0.0) {
            return 0.0;
        }
        let v = (sum / pairs as f64) / (sq / cells as f64);
        if v.is_finite() { v.clamp(0.0, MAX_CORRELATION) } else { 0.0 }
    };
    let lag_one = [rho(along_u, pairs_u), rho(along_v, pairs_v)];
    let factor = |p: f64| (1.0 + p) / (1.0 - p);
    ResidualCorrelation { lag_one, variance_inflation: factor(lag_one[0]) * factor(lag_one[1]) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    #[test]
    fn white_residuals_keep_the_curvature_and_correlated_ones_inflate_it_as_their_field_says() {
        let (nx, ny) = (64, 48);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let white: Vec<f64> = (0..nx * ny).map(|_| StandardNormal.sample(&mut rng)).collect();
        let w = of(&[white.clone(), white.iter().map(|v| -v).collect()], nx, ny);
        // 3000 pairs a direction: the estimate's standard error is about 0.02.
        assert!(w.lag_one.iter().all(|&p| p < 0.05), "{w:?}");
        assert!(w.variance_inflation < 1.25, "{w:?}");
        // A separable AR(1) field with rho 0.8 along u and 0.5 along v: N / N_eff = 9 x 3 = 27.
        // (On a larger wall: its cells are worth 27 times fewer, so the estimate needs more.)
        let (nx, ny) = (200, 150);
        let (pu, pv) = (0.8f64, 0.5f64);
        let mut field = vec![0.0; nx * ny];
        let mut rows = vec![vec![0.0; nx]; ny];
        for row in rows.iter_mut() {
            let mut prev: f64 = StandardNormal.sample(&mut rng);
            for v in row.iter_mut() {
                let z: f64 = StandardNormal.sample(&mut rng);
                prev = pu * prev + (1.0 - pu * pu).sqrt() * z;
                *v = prev;
            }
        }
        for i in 0..nx {
            let mut prev = rows[0][i];
            field[i] = prev;
            for j in 1..ny {
                prev = pv * prev + (1.0 - pv * pv).sqrt() * rows[j][i];
                field[j * nx + i] = prev;
            }
        }
        let c = of(&[field], nx, ny);
        assert!((c.lag_one[0] - pu).abs() < 0.05 && (c.lag_one[1] - pv).abs() < 0.06, "{c:?}");
        assert!(c.variance_inflation > 18.0 && c.variance_inflation < 40.0, "{c:?}");
        // A constant residual (no variation left) changes nothing.
        assert_eq!(of(&[vec![3.0; nx * ny]], nx, ny).variance_inflation, 1.0);
    }
}

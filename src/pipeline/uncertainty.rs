//! Error bars of a reconstruction from the Gaussian posterior: the standard deviation of every
//! ray (of every scene cell in 2-D) and the view PSNR the posterior predicts, so that a lab run
//! without ground truth still says how far its picture can be trusted.
//!
//! 2-D (one known depth): every view is the scene, S f with S the centre view's matrix
//! (`Operator::view_matrix`), and its variance s_c^2 diag(S C S^T) is computed exactly from the
//! factor. 4-D: the light field has N M rays, too many to form S C S^T row by row, so SAMPLES
//! draws from the posterior are synthesised like the estimate (three per pass) and their
//! squares summed: the variance of each ray to a relative standard error of sqrt(2 / SAMPLES).

use rayon::prelude::*;
use rustfft::num_complex::Complex64;
use serde::Serialize;

use crate::basis::{Operator, ViewWorkspace};
use crate::error::{Error, Result};
use crate::solve::posterior::Posterior;
use crate::solve::Solution;
use crate::views;

/// Posterior draws whose synthesised squares estimate the variance of a 4-D light field's rays.
pub const SAMPLES: usize = 48;

/// Seed of the posterior draws (a run is reproducible).
const SEED: u64 = 0x5eed_e77a;

/// The error bars of one reconstruction.
pub struct Uncertainty {
    /// Posterior standard deviation per channel: per scene cell in 2-D, per ray (wall-major,
    /// as `LightField::channels`) in 4-D. Observation (radiance) units.
    pub stddev: Vec<Vec<f64>>,
    /// What report.json says of it.
    pub report: UncertaintyReport,
}

/// The uncertainty figures of report.json.
#[derive(Debug, Clone, Serialize)]
pub struct UncertaintyReport {
    /// How the standard deviations were computed.
    pub method: String,
    /// The view PSNR (dB) the posterior predicts for each montage view: the peak is the
    /// estimate's range over those views (as the measured PSNR takes the truth's), the error
    /// the posterior's expected squared error. Empty where the prediction is withheld.
    pub predicted_views_psnr_db: Vec<f64>,
    /// Their mean, dB; None where the prediction is withheld (`withheld` says why).
    pub predicted_psnr_db: Option<f64>,
    /// Why no PSNR is predicted, where none is: a basis of the mean alone (a rig without an
    /// occluder, or K below 3) models none of the light field's variation, so its posterior
    /// would predict next to no error for a picture that is all error but its mean (48.8 dB
    /// predicted against 11.2 measured on `reproduce`'s Fig. 5(a)). `rms_error` is then the
    /// mean's error alone.
    pub withheld: Option<String>,
    /// Mean posterior standard deviation over the montage views and channels, radiance units.
    pub mean_stddev: f64,
    /// The posterior's expected RMS error over the montage views and channels, radiance units.
    pub rms_error: f64,
    /// The peak the prediction takes for the truth's range (see `estimated_peak`).
    pub peak: f64,
    /// Seconds spent.
    pub seconds: f64,
}

/// The posterior's error bars of the light field `lf` solved as `solution` on `op`.
pub fn error_bars(op: &Operator<'_>, solution: &Solution, lf: &(impl views::ViewSource + ?Sized), single_depth: bool) -> Result<Uncertainty> {
    let t0 = std::time::Instant::now();
    let Some(post) = solution.posterior.as_deref() else {
        return Err(Error::numerical("uncertainty", "the solve kept no posterior to take error bars from"));
    };
    let (wall, m) = (op.transport.wall, op.transport.scene.len());
    let sigma = &solution.noise_sigma;
    let montage = views::view_cells(&wall, super::MONTAGE_VIEWS);
    let block = if post.is_exact() { "exact" } else { "leading block exact, the other components' variance diagonal" };
    let (unit, method, montage_unit): (Vec<f64>, String, Vec<Vec<f64>>) = if single_depth {
        // Held in a scene span, the posterior's coordinates map to the scene by its `scene`.
        let var = match post.span() {
            Some(sp) => post.variance_in_coordinates(sp.scene.as_ref()),
            None => post.variance_of_map(op.view_matrix(views::view_cells(&wall, 1)[0]).as_ref()),
        }
        .ok_or_else(not_definite)?;
        let per_view = montage.iter().map(|_| var.clone()).collect();
        (var, format!("{block}: the scene's variance from the factor of the posterior precision"), per_view)
    } else {
        let var = sampled_variance(op, post)?;
        let per_view = montage.iter().map(|&n| var[n * m..(n + 1) * m].to_vec()).collect();
        (var, format!("{block}; {SAMPLES} posterior draws synthesised at every ray (relative error of the variance about {:.0} %)", 100.0 * (2.0 / SAMPLES as f64).sqrt()), per_view)
    };
    crate::pipeline::check_finite("uncertainty", "the posterior variance", &unit)?;
    let stddev: Vec<Vec<f64>> = sigma.iter().map(|s| unit.iter().map(|v| s * v.max(0.0).sqrt()).collect()).collect();
    let mean_s2: f64 = sigma.iter().map(|s| s * s).sum::<f64>() / sigma.len().max(1) as f64;
    let rms_error = (mean_s2 * montage_unit.iter().flatten().sum::<f64>() / (montage_unit.len() * m).max(1) as f64).sqrt();
    let peak = estimated_peak(&views::ReferenceViews::of(lf, &montage), rms_error);
    let withheld = (op.basis.n_real <= 1).then(|| "the basis holds the mean alone (a rig without an occluder, or K below 3): the posterior models none of the light field's variation, so it would predict next to no error where all but the mean is missing; no PSNR is predicted".to_string());
    let predicted: Vec<f64> = if withheld.is_some() {
        Vec::new()
    } else {
        montage_unit
            .iter()
            .map(|v| {
                let mse = mean_s2 * v.iter().sum::<f64>() / v.len().max(1) as f64;
                10.0 * (peak * peak / mse.max(1e-300)).log10()
            })
            .collect()
    };
    let mean_stddev = sigma.iter().map(|s| montage_unit.iter().flatten().map(|v| s * v.max(0.0).sqrt()).sum::<f64>()).sum::<f64>() / (sigma.len() * montage_unit.len() * m).max(1) as f64;
    let report = UncertaintyReport {
        method,
        predicted_psnr_db: withheld.is_none().then(|| predicted.iter().sum::<f64>() / predicted.len().max(1) as f64),
        predicted_views_psnr_db: predicted,
        withheld,
        mean_stddev,
        rms_error,
        peak,
        seconds: t0.elapsed().as_secs_f64(),
    };
    Ok(Uncertainty { stddev, report })
}

/// The truth's range (max - min over the views and channels: the peak of the measured PSNR)
/// as the estimate shows it: the range between its 0.5th and 99.5th percentiles, less the
/// spread its own error adds (2 z sigma, z = 2.576 the normal's 99.5th percentile, taken off in
/// quadrature). On the small rig's two squares at 20 dB the estimate's whole range is 1.38, its
/// percentile range 1.16, this 1.00, the truth's 0.90.
fn estimated_peak(estimate: &views::ReferenceViews, rms_error: f64) -> f64 {
    let mut v: Vec<f64> = estimate.views.iter().flatten().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return 1.0;
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    let range = at(0.995) - at(0.005);
    let spread = 2.0 * 2.576 * rms_error;
    let peak = (range * range - spread * spread).max(0.0).sqrt();
    if peak > 0.0 { peak } else { range.max(v[v.len() - 1].abs()).max(1e-300) }
}

fn not_definite() -> Error {
    Error::numerical("uncertainty", "the posterior precision is not positive definite")
}

/// Unit-noise variance of every ray (wall-major, N M values) from SAMPLES posterior draws,
/// synthesised three at a time and their squares accumulated (the draws are never held as
/// light fields).
fn sampled_variance(op: &Operator<'_>, post: &Posterior) -> Result<Vec<f64>> {
    let draws = post.samples(SAMPLES, SEED).ok_or_else(not_definite)?;
    let (wall, m) = (op.transport.wall, op.transport.scene.len());
    let complex: Vec<Vec<Complex64>> = draws.iter().map(|c| op.complex_coefficients(c)).collect();
    let synth = op.row_synthesis();
    let mut var = vec![0.0; wall.len() * m];
    for group in complex.chunks(3) {
        let sorted = op.by_bin(group);
        var.par_chunks_mut(wall.nx * m).enumerate().for_each_init(
            || (ViewWorkspace::default(), Vec::new()),
            |(ws, pairs), (j, row)| {
                op.row_pairs(j, &sorted, pairs);
                synth.row(pairs, group.len(), ws, |i, _, view| {
                    for (acc, v) in row[i * m..(i + 1) * m].iter_mut().zip(view) {
                        *acc += v * v;
                    }
                });
            },
        );
    }
    let n = SAMPLES as f64;
    var.iter_mut().for_each(|v| *v /= n);
    Ok(var)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solve::{normal_equations, solve, NoiseSpec};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    /// The error bars' calibration where the model holds: light fields drawn from the prior of
    /// the kept components, observed with known noise, reconstructed; the share of true rays
    /// within one and two posterior standard deviations is the normal's 68 % and 95 %, in 2-D
    /// (exact variance) and 4-D (sampled).
    #[test]
    fn error_bars_cover_the_truth_as_a_normal_does() {
        for (depths, k) in [("[0.5, 0.5]", 30), ("[0, 0.5]", 60)] {
            let (t, basis) = crate::basis::tests::sphere_rig([8.0, 6.0], [13, 10], depths, k);
            let op = Operator::new(&t, &basis);
            let variances = basis.column_variances();
            let single = basis.single_depth;
            let (mut within, mut total) = ([0usize; 2], 0usize);
            for seed in 0..12u64 {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let mut draw = || -> f64 { StandardNormal.sample(&mut rng) };
                let truth: Vec<Vec<f64>> = (0..3).map(|_| variances.iter().map(|v| 2.0 * v.sqrt() * draw()).collect()).collect();
                let clean: Vec<Vec<f64>> = truth.iter().map(|f| op.apply(f)).collect();
                let s = 0.05 * clean[0].iter().map(|v| v * v).sum::<f64>().sqrt() / (clean[0].len() as f64).sqrt();
                let ys: Vec<Vec<f64>> = clean.iter().map(|y| y.iter().map(|v| v + s * draw()).collect()).collect();
                let sol = solve(normal_equations(&op, &ys).unwrap(), &variances, NoiseSpec::Sigma(s)).unwrap();
                let est = views::synthesize(&op, &sol.coef).unwrap();
                let tru = views::synthesize(&op, &truth).unwrap();
                let u = error_bars(&op, &sol, &est, single).unwrap();
                let m = t.n_scene();
                for c in 0..3 {
                    for (r, sd) in u.stddev[c].iter().enumerate() {
                        // 2-D: the scene (the centre view); 4-D: every ray.
                        let idx = if single { views::view_cells(&t.wall, 1)[0] * m + r } else { r };
                        let z = (est.channels[c][idx] - tru.channels[c][idx]).abs() / sd;
                        within[0] += (z < 1.0) as usize;
                        within[1] += (z < 2.0) as usize;
                        total += 1;
                    }
                }
            }
            let share = within.map(|w| w as f64 / total as f64);
            assert!((share[0] - 0.683).abs() < 0.05 && (share[1] - 0.954).abs() < 0.03, "{depths}: within 1 and 2 sigma {share:?}");
        }
    }

    /// A basis of the mean alone predicts no PSNR and says why; a larger one predicts one.
    #[test]
    fn the_prediction_is_withheld_for_a_basis_of_the_mean_alone() {
        for (k, withheld) in [(1, true), (2, true), (30, false)] {
            let (t, basis) = crate::basis::tests::sphere_rig([8.0, 6.0], [13, 10], "[0, 0.5]", k);
            let op = Operator::new(&t, &basis);
            let variances = basis.column_variances();
            let truth: Vec<Vec<f64>> = vec![variances.iter().enumerate().map(|(i, v)| v.sqrt() * (1.0 + 0.1 * i as f64)).collect()];
            let ys: Vec<Vec<f64>> = truth.iter().map(|f| op.apply(f).iter().enumerate().map(|(n, v)| v + 1e-3 * ((n * 7919 % 13) as f64 - 6.0)).collect()).collect();
            let sol = solve(normal_equations(&op, &ys).unwrap(), &variances, NoiseSpec::Sigma(1e-3)).unwrap();
            let est = views::synthesize(&op, &sol.coef).unwrap();
            let u = error_bars(&op, &sol, &est, basis.single_depth).unwrap().report;
            assert_eq!(u.withheld.is_some(), withheld, "K = {k}: {:?}", u.withheld);
            assert_eq!(u.predicted_psnr_db.is_none(), withheld, "K = {k}");
            assert_eq!(u.predicted_views_psnr_db.is_empty(), withheld, "K = {k}");
            assert!(u.predicted_psnr_db.is_none_or(f64::is_finite));
        }
    }
}

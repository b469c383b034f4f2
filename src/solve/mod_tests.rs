//! Tests of the dense solve: the marginal likelihood and the noise level's search, the 2-D span,
//! cross-validation of the background, and the fallbacks on singular systems.

use super::*;
use crate::basis::Operator;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// A problem drawn from the model itself: f ~ N(0, sp^2 D), y = B f + s e.
fn drawn(n: usize, k: usize, s: f64, sp: f64, seed: u64) -> (Mat<f64>, Vec<f64>, Vec<Vec<f64>>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let b = Mat::from_fn(n, k, |_, _| gaussian(&mut rng));
    let d: Vec<f64> = (0..k).map(|i| 1.0 / (1.0 + i as f64)).collect();
    let ys = (0..3)
        .map(|_| {
            let f: Vec<f64> = d.iter().map(|v| sp * v.sqrt() * gaussian(&mut rng)).collect();
            (0..n).map(|r| (0..k).map(|c| b[(r, c)] * f[c]).sum::<f64>() + s * gaussian(&mut rng)).collect()
        })
        .collect();
    (b, d, ys)
}

#[test]
fn marginal_likelihood_recovers_the_noise_level_and_prior_scale() {
    let (b, d, ys) = drawn(600, 60, 0.3, 2.0, 1);
    let sol = solve(Normal::from_dense(b.as_ref(), &ys), &d, NoiseSpec::Auto).unwrap();
    for c in 0..3 {
        assert!((sol.noise_sigma[c] / 0.3 - 1.0).abs() < 0.12, "sigma {:?}", sol.noise_sigma);
        assert!((sol.prior_scale[c] / 2.0 - 1.0).abs() < 0.35, "prior scale {:?}", sol.prior_scale);
    }
    // Given the true noise, the prior scale estimate is of the same quality.
    let given = solve(Normal::from_dense(b.as_ref(), &ys), &d, NoiseSpec::Sigma(0.3)).unwrap();
    assert_eq!(given.noise_sigma, vec![0.3; 3]);
    assert!((given.prior_scale[0] / 2.0 - 1.0).abs() < 0.35);
}

/// The parabolic refinement lands on the evidence's minimum (against a fine scan of the
/// eigen-decomposed evidence, 1/200 decade apart) with fewer factorisations than the
/// golden section it replaced took (12 to 13).
#[test]
fn noise_level_search_finds_the_evidence_minimum_in_few_factorisations() {
    for seed in [2, 3, 4] {
        let (b, d, ys) = drawn(600, 60, 0.3, 2.0, seed);
        let sol = solve(Normal::from_dense(b.as_ref(), &ys), &d, NoiseSpec::Auto).unwrap();
        let grid: Vec<f64> = (0..=400).map(|i| sol.lambda_relative * 10f64.powf(-1.0 + i as f64 / 200.0)).collect();
        let scores = scan(Normal::from_dense(b.as_ref(), &ys), &d, &grid).unwrap();
        let (best, _) = scores.iter().map(|&(l, e, _)| (l, e)).min_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
        let off = (best / sol.lambda_relative).log10().abs();
        assert!(off < 0.03, "seed {seed}: chosen {:.4e}, evidence minimum {best:.4e} ({off:.3} decades)", sol.lambda_relative);
        assert!(sol.factorisations <= 9, "seed {seed}: {} factorisations", sol.factorisations);
    }
}

/// A drawn problem with a constant offset per channel on every observation, its rows dealt to
/// 9 folds of 100: the system with a ones column (a degree-0 background) beside B.
fn offset_system(offsets: [f64; 3], candidates: Vec<Option<usize>>) -> System {
    let (b, d, ys) = drawn(900, 60, 0.3, 2.0, 5);
    assert_eq!(d.len(), 60);
    let ys: Vec<Vec<f64>> = ys.iter().zip(offsets).map(|(y, o)| y.iter().map(|v| v + o).collect()).collect();
    let bx = Mat::from_fn(900, 61, |r, c| if c < 60 { b[(r, c)] } else { 1.0 });
    let folds = (0..9)
        .map(|f| {
            let part: Vec<Vec<f64>> = ys.iter().map(|y| y[f * 100..(f + 1) * 100].to_vec()).collect();
            Normal::from_dense(bx.as_ref().subrows(f * 100, 100), &part)
        })
        .collect();
    System { normal: Normal::from_dense(bx.as_ref(), &ys), folds, wall_folds: None, candidates, reduction: None }
}

/// A 2-D system formed in the scene's span (r unknowns) chooses the same level and
/// background by block cross-validation as the Fourier one (K unknowns) and gives the same
/// coefficients: the change of unknowns is exact.
#[test]
fn a_two_d_system_in_the_scene_span_solves_as_the_fourier_one() {
    let (t, b) = crate::basis::tests::sphere_rig([8.0, 6.0], [18, 18], "[0, 0]", 120);
    let op = Operator::new(&t, &b);
    let variances = b.column_variances();
    let span = std::sync::Arc::new(SceneSpan::of(&op, &variances).expect("2-D reduces"));
    assert!(span.rank() <= t.scene.len(), "r = {}", span.rank());
    let y: Vec<Vec<f64>> = (0..2).map(|c| (0..t.n_wall()).map(|n| 3.0 + c as f64 + (0.37 * n as f64).sin() + 0.01 * (n % 7) as f64).collect()).collect();
    let folds = WallFolds::new(&t.wall).unwrap();
    let nuisance = background::columns(&t.wall, 1);
    let candidates = vec![None, Some(0), Some(1)];
    let system = |sp: Option<std::sync::Arc<SceneSpan>>| {
        let (normal, f) = normal_equations_with(&op, &y, Some(&nuisance), Some(&folds), sp.as_deref()).unwrap();
        System { normal, folds: f, wall_folds: Some(folds.clone()), candidates: candidates.clone(), reduction: sp }
    };
    let fourier = solve_system(system(None), &variances, NoiseSpec::Auto).unwrap();
    let reduced = solve_system(system(Some(span)), &variances, NoiseSpec::Auto).unwrap();
    assert_eq!(fourier.background_order, reduced.background_order);
    assert!((fourier.lambda_relative / reduced.lambda_relative - 1.0).abs() < 1e-6, "{} {}", fourier.lambda_relative, reduced.lambda_relative);
    for c in 0..2 {
        let scale = fourier.coef[c].iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let diff = fourier.coef[c].iter().zip(&reduced.coef[c]).fold(0.0f64, |a, (x, z)| a.max((x - z).abs()));
        assert!(diff <= 1e-6 * scale, "channel {c}: {diff:.2e} of {scale:.2e}");
        assert!((fourier.noise_sigma[c] / reduced.noise_sigma[c] - 1.0).abs() < 1e-6);
    }
    // The posterior held in the span's coordinates gives the scene's variance of the
    // Fourier one, through its scene map and through the Fourier coefficients' map.
    let (pf, pr) = (fourier.posterior.as_deref().unwrap(), reduced.posterior.as_deref().unwrap());
    assert!(pf.span().is_none() && pr.span().is_some());
    let s = op.view_matrix(0);
    let want = pf.variance_of_map(s.as_ref()).unwrap();
    let sp = pr.span().unwrap();
    for got in [pr.variance_in_coordinates(sp.scene.as_ref()).unwrap(), pr.variance_of_map(s.as_ref()).unwrap()] {
        let worst = want.iter().zip(&got).fold(0.0f64, |a, (w, g)| a.max((w - g).abs() / w));
        assert!(worst < 1e-6, "scene variance {worst:.2e} apart");
    }
}

/// Block cross-validation keeps an offset the data show (and recovers it to the noise's
/// standard error, 0.3 / sqrt(900) = 0.01) and leaves out one they do not show; the noise
/// level it implies is the drawn one.
#[test]
fn cross_validation_chooses_and_recovers_a_background() {
    let d: Vec<f64> = (0..60).map(|i| 1.0 / (1.0 + i as f64)).collect();
    let offsets = [5.0, -3.0, 1.0];
    let sol = solve_system(offset_system(offsets, vec![None, Some(0)]), &d, NoiseSpec::Auto).unwrap();
    assert_eq!(sol.background_order, Some(0), "{}", sol.noise_mode);
    for c in 0..3 {
        assert!((sol.background[c][0] - offsets[c]).abs() < 0.05, "offset {c}: {:?}", sol.background);
        assert!((sol.noise_sigma[c] / 0.3 - 1.0).abs() < 0.15, "sigma {:?}", sol.noise_sigma);
    }
    let cv = sol.cross_validation.as_ref().unwrap();
    assert_eq!((cv.folds, cv.candidates.len(), cv.chosen), (9, 2, 1));
    // Without an offset the constant column brings nothing: the simpler model is kept.
    let plain = solve_system(offset_system([0.0; 3], vec![None, Some(0)]), &d, NoiseSpec::Auto).unwrap();
    assert_eq!(plain.background_order, None, "{:?}", plain.cross_validation);
    assert!(plain.noise_mode.contains("cross-validation"));
}

/// Refining only the candidates that could still be chosen (`crossval::REFINE_WITHIN`)
/// chooses what refining every candidate chooses, at the same level to the search's
/// resolution, with fewer factorisations; a candidate the data rule out keeps its walk's level (a whole decade).
/// Where every candidate is close, all are refined and nothing changes.
#[test]
fn cross_validation_refines_only_the_candidates_that_could_be_chosen() {
    let d: Vec<f64> = (0..60).map(|i| 1.0 / (1.0 + i as f64)).collect();
    let candidates = [None, Some(0)];
    for (offsets, pruned) in [([5.0, -3.0, 1.0], true), ([0.0; 3], false)] {
        let sys = offset_system(offsets, candidates.to_vec());
        let (s, folds) = crossval::standardised_with_folds(&sys, sys.folds.clone(), &d, Some(0)).unwrap();
        let (every, every_tries) = crossval::search_candidates(&s, &folds, &candidates, f64::INFINITY).unwrap();
        let (some, some_tries) = crossval::search_candidates(&s, &folds, &candidates, crossval::REFINE_WITHIN).unwrap();
        let (a, b) = (crossval::parsimonious(&every), crossval::parsimonious(&some));
        assert_eq!((a, b), if pruned { (1, 1) } else { (0, 0) }, "offsets {offsets:?}");
        // The same level to the search's resolution (the refinements see each other's
        // levels, so their paths differ), and the same held-out error to 0.1 %.
        assert!((every[a].lambda_relative / some[b].lambda_relative).log10().abs() < crossval::BRACKET_DECADES, "{} {}", every[a].lambda_relative, some[b].lambda_relative);
        assert!((every[a].score - some[b].score).abs() / (900.0 * 3.0) < 1e-3, "{} {}", every[a].score, some[b].score);
        if pruned {
            assert!(some_tries < every_tries, "{some_tries} against {every_tries}");
            let x = some[0].lambda_relative.log10();
            assert!((x - x.round()).abs() < 1e-9, "the pruned candidate's level 10^{x}");
            assert!(!some[0].refined && some[1].refined && every.iter().all(|c| c.refined));
            // Far worse than the chosen one: many times its held-out error.
            assert!(some[0].rms_error[0] > 3.0 * some[1].rms_error[0], "{:?} {:?}", some[0].rms_error, some[1].rms_error);
        } else {
            assert_eq!(some_tries, every_tries);
        }
    }
}

#[test]
fn singular_systems_get_jitter_and_stay_finite() {
    // Two identical columns and more unknowns than observations.
    let (mut b, d, _) = drawn(20, 40, 0.0, 1.0, 2);
    for r in 0..20 {
        b[(r, 1)] = b[(r, 0)];
    }
    let y = vec![(0..20).map(|r| b[(r, 0)]).collect::<Vec<f64>>()];
    let sol = solve(Normal::from_dense(b.as_ref(), &y), &d, NoiseSpec::Sigma(0.0)).unwrap();
    assert!(sol.coef[0].iter().all(|v| v.is_finite()));
    // The data are fitted: B f reproduces y closely.
    let fit: f64 = (0..20).map(|r| ((0..40).map(|c| b[(r, c)] * sol.coef[0][c]).sum::<f64>() - y[0][r]).powi(2)).sum();
    assert!(fit < 1e-6 * y[0].iter().map(|v| v * v).sum::<f64>(), "residual {fit}");
}

#[test]
fn zero_transfer_returns_the_prior_mean_with_a_warning() {
    let b = Mat::<f64>::zeros(10, 5);
    let sol = solve(Normal::from_dense(b.as_ref(), &[vec![1.0; 10]]), &[1.0; 5], NoiseSpec::Auto).unwrap();
    assert!(sol.coef[0].iter().all(|&v| v == 0.0));
    assert!(!sol.warnings.is_empty());
}

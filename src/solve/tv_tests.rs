//! Tests of `solve::tv`: the gradients, the ADMM's updates and the refinement around a MAP.
use super::*;

/// D^T is the adjoint of D: <D x, q> = <x, D^T q>.
#[test]
fn gradient_adjoint_is_the_adjoint() {
    let (nx, ny) = (4, 3);
    let x: Vec<f64> = (0..12).map(|i| ((i * 7) % 5) as f64 - 1.5).collect();
    let q: Vec<f64> = (0..24).map(|i| ((i * 3) % 7) as f64 - 2.0).collect();
    let (mut dx, mut dtq) = (vec![0.0; 24], vec![0.0; 12]);
    gradient_into(&x, nx, ny, &mut dx);
    gradient_adjoint_into(&q, nx, ny, &mut dtq);
    let a: f64 = dx.iter().zip(&q).map(|(a, b)| a * b).sum();
    let b: f64 = x.iter().zip(&dtq).map(|(a, b)| a * b).sum();
    assert!((a - b).abs() < 1e-12, "{a} vs {b}");
}

/// Both view updates run the same ADMM: from one state, at one weight, forty iterations
/// through g (A^T, K's factor, A) and through P in f32 end at the same coefficients (to the
/// f32 rounding of P, 6e-8 of it, amplified by no more than the iterations: 1e-5 of g).
#[test]
fn the_projected_update_runs_the_lifted_one() {
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
    let mut normal = || -> f64 { StandardNormal.sample(&mut rng) };
    let (nx, ny, k, n, ch) = (5, 4, 14, 60, 2);
    let m = nx * ny;
    let b = Mat::from_fn(n, k, |_, _| normal());
    let y = Mat::from_fn(n, ch, |_, _| normal() + 1.0);
    let msys = b.transpose() * &b;
    let rhs = b.transpose() * &y;
    let yty = (0..ch).map(|c| (0..n).map(|i| y[(i, c)].powi(2)).sum()).collect();
    let sys = StandardisedSystem { m: msys, rhs, yty, n_obs: n, ridge: vec![0.5; k], sd: vec![1.0; k] };
    let h = sys.h();
    let mut g0 = sys.rhs.clone();
    cholesky_solve_in_place(cholesky_factor(&h).unwrap().as_ref(), g0.as_mut());
    let views: Vec<Mat<f64>> = (0..2).map(|_| Mat::from_fn(m, k, |_, _| normal())).collect();
    let maps = ViewMaps::new(&views, views.len(), &vec![1.0; k], k, nx, ny, None, None).unwrap();
    assert!(!projects(maps.rows, k, false), "the rule would lift this one: {} view values, {k} unknowns", maps.rows);
    let gram = maps.gram();
    let hg0 = super::super::posterior::symmetric_product(&h, g0.as_ref());
    let opts = TvOptions { tolerance: 0.0, max_iterations: 40, max_levels: 0 };
    let x0 = maps.dense() * &g0;
    let start = || State { z: maps.d(x0.as_ref()), w: Mat::from_fn(x0.nrows(), ch, |i, c| x0[(i, c)].max(0.0)), uz: Mat::zeros(2 * x0.nrows(), ch), uw: Mat::zeros(x0.nrows(), ch), g: g0.clone() };
    let runs: Vec<Mat<f64>> = [false, true].map(|projected| {
        let split = Splitting::new(&h, &gram, &maps, &hg0, 0.3, projected).unwrap();
        assert_eq!(matches!(split.update, ViewUpdate::Projected { .. }), projected);
        let mut st = start();
        let (its, _, _) = admm(&maps, &split, &hg0, &[0.4, 0.2], &mut st, opts);
        assert_eq!(its, 40);
        st.g
    }).into();
    let scale = (0..k).flat_map(|i| (0..ch).map(move |c| (i, c))).map(|(i, c)| runs[0][(i, c)].abs()).fold(0.0, f64::max);
    let worst = (0..k).flat_map(|i| (0..ch).map(move |c| (i, c))).map(|(i, c)| (runs[0][(i, c)] - runs[1][(i, c)]).abs()).fold(0.0, f64::max);
    let moved = (0..k).flat_map(|i| (0..ch).map(move |c| (i, c))).map(|(i, c)| (runs[0][(i, c)] - g0[(i, c)]).abs()).fold(0.0, f64::max);
    assert!(worst <= 1e-5 * scale, "lifted and projected differ by {worst:.2e} (g up to {scale:.3})");
    assert!(moved > 1e-2 * scale, "the ADMM moved g from g0 by {moved:.2e} only: the test compares nothing");
}

/// The refinement of the unknowns' change around the MAP, with the MAP's views as the
/// offset (how the iterative path refines its leading block), is the refinement of the whole:
/// the same views to the ADMM's tolerance.
#[test]
fn refining_the_change_around_the_map_refines_the_whole() {
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    // 30 unknowns: the projected update (20 view values); 8: the lifted one.
    for k in [30, 8] {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let mut normal = || -> f64 { StandardNormal.sample(&mut rng) };
    let (nx, ny, n, ch) = (5, 4, 80, 1);
    let m = nx * ny;
    assert_eq!(projects(m, k, false), k == 30);
    let b = Mat::from_fn(n, k, |_, _| normal());
    let y = Mat::from_fn(n, ch, |_, _| 0.5 * normal() + 0.2);
    let msys = b.transpose() * &b;
    let rhs = b.transpose() * &y;
    let yty: Vec<f64> = (0..ch).map(|c| (0..n).map(|i| y[(i, c)].powi(2)).sum()).collect();
    let whole = StandardisedSystem { m: msys.clone(), rhs: rhs.clone(), yty, n_obs: n, ridge: vec![2.0; k], sd: vec![1.0; k] };
    let mut g0 = rhs.clone();
    cholesky_solve_in_place(cholesky_factor(&whole.h()).unwrap().as_ref(), g0.as_mut());
    // The first column a constant (the mean), so that positive views are interior points.
    let views: Vec<Mat<f64>> = (0..1).map(|_| Mat::from_fn(m, k, |_, j| if j == 0 { 1.0 } else { normal() })).collect();
    let opts = TvOptions { tolerance: 1e-6, max_iterations: 3000, max_levels: 0 };
    let sd = vec![1.0; k];
    let set = |offset| ViewSet { maps: &views, cells: vec![0], nx, ny, offset, fast: None };
    let (g_whole, rep_whole) = solve_tv(&whole, &g0, set(None), &sd, &[0.5], opts).unwrap();
    let around = StandardisedSystem { m: msys.clone(), rhs: &rhs - &msys * &g0, yty: whole.misfit(g0.as_ref()), n_obs: n, ridge: vec![2.0; k], sd: vec![1.0; k] };
    let offset = &views[0] * &g0;
    let (d, rep_around) = solve_tv(&around, &Mat::zeros(k, ch), set(Some(offset.clone())), &sd, &[0.5], opts).unwrap();
    assert!(rep_whole.converged && rep_around.converged, "{rep_whole:?} {rep_around:?}");
    assert!(rep_whole.negative_share_gaussian > 0.1, "the test needs negative views to clamp: {rep_whole:?}");
    let (x_whole, x_around) = (&views[0] * &g_whole, &views[0] * &d + &offset);
    let worst = (0..m).map(|p| (x_whole[(p, 0)] - x_around[(p, 0)]).abs()).fold(0.0, f64::max);
    let scale = (0..m).map(|p| x_whole[(p, 0)].abs()).fold(0.0, f64::max);
    assert!(worst < 1e-3 * scale, "views {worst:.3e} apart (up to {scale:.3})");
    assert!((rep_whole.residual[0] - rep_around.residual[0]).abs() < 1e-6 * rep_whole.residual[0], "{rep_whole:?} {rep_around:?}");
    }
}

/// The gradient is forward differences with zero at the far edges.
#[test]
fn gradient_is_forward_differences() {
    let x = [1.0, 2.0, 4.0, 0.0, 5.0, 5.0];
    let mut g = [0.0; 12];
    gradient_into(&x, 3, 2, &mut g);
    assert_eq!(&g[..6], &[1.0, 2.0, 0.0, 5.0, 0.0, 0.0]);
    assert_eq!(&g[6..], &[-1.0, 3.0, 1.0, 0.0, 0.0, 0.0]);
}

/// Denoising a piecewise-constant 1-D-like image directly (B = I, a flat prior): TV with the
/// discrepancy weight brings the estimate closer to the truth than the Gaussian MAP, keeps it
/// non-negative and leaves the residual at the target.
#[test]
fn tv_denoises_a_step_within_the_discrepancy() {
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    let (nx, ny) = (12, 8);
    let m = nx * ny;
    let truth: Vec<f64> = (0..m).map(|p| if p % nx < 6 { 0.0 } else { 1.0 }).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
    let s = 0.2;
    let y: Vec<f64> = truth.iter().map(|v| { let e: f64 = StandardNormal.sample(&mut rng); v + s * e }).collect();
    // B = I, prior N(0, 10 I): H = I + 0.01 I, g0 = y / 1.01 (standardised with sd = 1).
    let lam = 0.01;
    let msys = Mat::<f64>::identity(m, m);
    let ridge = vec![lam; m];
    let rhs = Mat::from_fn(m, 1, |i, _| y[i]);
    let yty = vec![y.iter().map(|v| v * v).sum()];
    let sys = StandardisedSystem { m: msys, rhs, yty, n_obs: m, ridge, sd: vec![1.0; m] };
    let g0 = Mat::from_fn(m, 1, |i, _| y[i] / (1.0 + lam));
    let view = Mat::<f64>::identity(m, m);
    let (g, rep) = solve_tv(&sys, &g0, ViewSet { maps: &[view], cells: vec![0], nx, ny, offset: None, fast: None }, &vec![1.0; m], &[s], TvOptions::default()).unwrap();
    let err = |v: &dyn Fn(usize) -> f64| (0..m).map(|i| (v(i) - truth[i]).powi(2)).sum::<f64>();
    let (e0, e1) = (err(&|i| g0[(i, 0)]), err(&|i| g[(i, 0)]));
    assert!(e1 < 0.5 * e0, "TV squared error {e1:.3} against the Gaussian MAP's {e0:.3}");
    assert!((0..m).all(|i| g[(i, 0)] >= -1e-3), "non-negative");
    assert!(rep.residual[0] <= rep.target[0] * 1.0001 && rep.residual[0] > 0.7 * rep.target[0], "{rep:?}");
    assert!(rep.converged, "{rep:?}");
}

/// With no weight searched (`--prior nonneg`) the solve is the Gaussian MAP projected onto
/// non-negative views in the posterior's metric; with B = I and a flat prior H is a multiple of
/// I, so that is max(g0, 0) exactly: ADMM reaches it to its tolerance, weight zero, one level.
#[test]
fn non_negativity_alone_is_the_map_clamped_where_the_metric_is_diagonal() {
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    let (nx, ny) = (10, 6);
    let m = nx * ny;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let y: Vec<f64> = (0..m).map(|p| { let e: f64 = StandardNormal.sample(&mut rng); 0.3 * (p % nx) as f64 / nx as f64 + 0.3 * e }).collect();
    let lam = 0.01;
    let sys = StandardisedSystem { m: Mat::<f64>::identity(m, m), rhs: Mat::from_fn(m, 1, |i, _| y[i]), yty: vec![y.iter().map(|v| v * v).sum()], n_obs: m, ridge: vec![lam; m], sd: vec![1.0; m] };
    let g0 = Mat::from_fn(m, 1, |i, _| y[i] / (1.0 + lam));
    let negatives = (0..m).filter(|&i| g0[(i, 0)] < 0.0).count();
    assert!(negatives > m / 10, "the test needs negative values to clamp: {negatives}");
    let opts = TvOptions { max_levels: 0, ..TvOptions::default() };
    let (g, rep) = solve_tv(&sys, &g0, ViewSet { maps: &[Mat::<f64>::identity(m, m)], cells: vec![0], nx, ny, offset: None, fast: None }, &vec![1.0; m], &[0.3], opts).unwrap();
    let worst = (0..m).map(|i| (g[(i, 0)] - g0[(i, 0)].max(0.0)).abs()).fold(0.0, f64::max);
    assert!(worst < 1e-2, "largest difference from max(g0, 0): {worst}");
    assert!(rep.weight == vec![0.0] && rep.levels == 1 && rep.converged, "{rep:?}");
    assert!(rep.residual[0] >= rep.gaussian_residual[0], "the constraint costs misfit: {rep:?}");
}

/// With FFT products the ADMM projects where P's formation pays for itself in bytes saved: the
/// small rig's K = 2000 (measured faster projected) but not the paper rig's blocks of 3000
/// (P would hold more bytes than K's factor) or 6000 (measured 62 s projected, 17 s lifted).
#[test]
fn the_projection_rule_weighs_p_s_formation() {
    assert!(projects(1764, 2000, true));
    assert!(!projects(8100, 3000, true) && !projects(8100, 5998, true));
    // Dense products: P against A's bytes alone.
    assert!(projects(8100, 5998, false) && !projects(8100, 3000, false));
}

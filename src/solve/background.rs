//! The wall's nuisance background: light that reaches the wall without passing the scene plane
//! (ambient light, a camera offset, stray light) and smooth misfit of the transfer (an emitter
//! profile, vignetting) that the shadows cannot explain. Modelled per colour channel as a
//! polynomial of low total degree in the wall's normalised coordinates (-1 at the first cell
//! column's edge, +1 at the last), estimated jointly with the scene as unpenalised columns of B:
//! an unknown offset is only separable from an evenly lit scene through the shadows, so it is
//! estimated, never subtracted.

use faer::Mat;

use crate::rig::Grid;

/// Highest total degree the background may take.
pub const MAX_ORDER: usize = 3;

/// Number of polynomial columns of total degree at most `order`: (order + 1)(order + 2) / 2.
pub fn count(order: usize) -> usize {
    (order + 1) * (order + 2) / 2
}

/// The exponents (i, j) of u^i v^j of each column, by total degree then by the power of v.
pub fn exponents(order: usize) -> Vec<(usize, usize)> {
    (0..=order).flat_map(|d| (0..=d).map(move |j| (d - j, j))).collect()
}

/// Normalised coordinate of cell index `i` of `n`: cell centres spread over (-1, 1).
fn normalised(i: usize, n: usize) -> f64 {
    2.0 * (i as f64 + 0.5) / n as f64 - 1.0
}

/// The N x count(order) matrix of background columns on the wall grid (wall-major rows:
/// n = j * Nu + i).
pub fn columns(wall: &Grid, order: usize) -> Mat<f64> {
    let ex = exponents(order);
    Mat::from_fn(wall.len(), ex.len(), |n, c| {
        let (u, v) = (normalised(n % wall.nx, wall.nx), normalised(n / wall.nx, wall.ny));
        u.powi(ex[c].0 as i32) * v.powi(ex[c].1 as i32)
    })
}

/// The background image of one channel from its coefficients (observation units).
pub fn image(wall: &Grid, coefficients: &[f64]) -> Vec<f64> {
    let order = (0..=MAX_ORDER).find(|&o| count(o) == coefficients.len()).unwrap_or(0);
    let cols = columns(wall, order);
    (0..wall.len()).map(|n| (0..coefficients.len()).map(|c| cols[(n, c)] * coefficients[c]).sum()).collect()
}

/// The user's choice of wall background (`--background`): a polynomial per channel estimated
/// jointly with the scene (ambient light, offsets, smooth misfit).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BackgroundChoice {
    /// Where block cross-validation chooses the noise level, it also chooses among no
    /// background and degrees 0 to 3; elsewhere none or a plane, by `choose_by_bic`.
    Auto,
    /// No background.
    None,
    /// A polynomial of this total degree (0 = a constant per channel).
    Degree(usize),
}

impl BackgroundChoice {
    /// The background models this choice compares (None: no background; Some(d): degree d).
    pub fn candidates(self) -> Vec<Option<usize>> {
        match self {
            BackgroundChoice::Auto => AUTO_BACKGROUNDS.to_vec(),
            BackgroundChoice::None => vec![None],
            BackgroundChoice::Degree(d) => vec![Some(d)],
        }
    }
}

/// The background models block cross-validation compares under `BackgroundChoice::Auto`: none,
/// and total degrees 0 to 3.
pub const AUTO_BACKGROUNDS: [Option<usize>; 5] = [None, Some(0), Some(1), Some(2), Some(3)];

/// The background `BackgroundChoice::Auto` may fit where no cross-validation chooses one (the
/// iterative path under `--noise auto`, `--noise evidence`, a dense system too large to
/// cross-validate) and the rig has an occluder: a plane per channel, the ambient light of a room
/// (a constant and a gradient), kept where the data pay for it (`choose_by_bic`).
/// Cross-validation, where it runs, chooses among `AUTO_BACKGROUNDS` instead.
pub const UNCHOSEN_BACKGROUND_DEGREE: usize = 1;

/// The candidates compared where nothing cross-validates: none, and the plane.
pub const UNCHOSEN_BACKGROUNDS: [Option<usize>; 2] = [None, Some(UNCHOSEN_BACKGROUND_DEGREE)];

/// `UNCHOSEN_BACKGROUNDS` where the wall can hold a plane (3 cells or more along each axis; a
/// single row or column cannot tell a gradient across it from a constant), else none alone.
pub fn unchosen_candidates(wall: &Grid) -> Vec<Option<usize>> {
    if wall.nx >= 3 && wall.ny >= 3 { UNCHOSEN_BACKGROUNDS.to_vec() } else { vec![None] }
}

/// Penalised components the level of `choose_by_bic` is searched on (the leading ones; every
/// candidate is then scored at that level on all of them).
const BIC_LEVEL_COMPONENTS: usize = 1000;

/// Chooses among background `candidates` (simplest first; `normal`'s nuisance columns after the
/// K = `variances.len()` penalised ones hold the largest's) by a Bayesian information criterion:
/// each candidate's MAP objective at one common level, sum_c n ln(q_c / n) (`map_score`), plus
/// C p ln n for its p background columns (n wall cells, C channels; the scene's unknowns are the
/// same in every candidate). A background stays out unless it explains more of the observation
/// than ln n a column. The level is the marginal likelihood's without a background on the leading
/// `BIC_LEVEL_COMPONENTS` components (one search on a small block; a level from the same data for
/// every candidate, so that the comparison is like for like). Returns the chosen index and every
/// candidate's criterion (+inf where it does not fit the system). Holds one truncated copy of the
/// normal equations beside them at a time. Measured where nothing cross-validates (two squares,
/// 30 dB, view PSNR; none / plane / chosen): small rig, K = 1000: 21.18 / 21.16 / none, under
/// `simulate --ambient 0.2` 20.36 / 21.07 / the plane; docs/guide.md has the paper rig and the
/// tiny one, where the plane forced cost 0.4 dB.
pub fn choose_by_bic(normal: &super::Normal, variances: &[f64], candidates: &[Option<usize>]) -> crate::error::Result<(usize, Vec<f64>)> {
    let k = variances.len();
    let lead = k.min(BIC_LEVEL_COMPONENTS);
    let level = super::solve(super::truncated(normal, lead), &variances[..lead], super::NoiseSpec::Evidence)?;
    // The level in the whole system's unit, trace(M) / K over its K penalised columns.
    let (_, tau) = super::column_scales(&normal.btb, variances, k);
    let lambda_relative = level.lambda_absolute / tau;
    let (n, channels) = (normal.n_obs.max(2) as f64, normal.bty.ncols() as f64);
    let scores: Vec<f64> = candidates
        .iter()
        .map(|cand| {
            let p = cand.map_or(0, count);
            if k + p > normal.btb.ncols() || !(lambda_relative.is_finite() && lambda_relative > 0.0) {
                return f64::INFINITY;
            }
            super::map_score(normal, variances, *cand, lambda_relative).map_or(f64::INFINITY, |s| s + channels * p as f64 * n.ln())
        })
        .collect();
    let chosen = (0..scores.len()).fold(0, |b, i| if scores[i] < scores[b] { i } else { b });
    Ok((chosen, scores))
}

/// What `choose_by_bic` chose, for the report's noise mode.
pub fn bic_note(order: Option<usize>) -> String {
    match order {
        Some(o) => format!("; background of degree {o} (information criterion)"),
        None => "; no background (information criterion)".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::{Grid, PlaneSpec};

    /// An observation of a random B (400 wall cells, 30 unknowns, white noise): the plane is
    /// left out when the observation holds none, and kept when it holds a gradient of ambient
    /// light a few noise levels in size.
    #[test]
    fn the_information_criterion_keeps_a_plane_only_where_the_data_hold_one() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let wall = Grid::from_spec(&PlaneSpec { width: 2.0, height: 2.0, center: [0.0, 0.0], cells: [20, 20] });
        let (n, k) = (wall.len(), 30);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut draw = || -> f64 { StandardNormal.sample(&mut rng) };
        let plane = columns(&wall, UNCHOSEN_BACKGROUND_DEGREE);
        let b = Mat::from_fn(n, k + plane.ncols(), |i, j| if j < k { draw().abs() } else { plane[(i, j - k)] });
        let f: Vec<f64> = (0..k).map(|_| draw()).collect();
        let clean: Vec<f64> = (0..n).map(|i| (0..k).map(|j| b[(i, j)] * f[j]).sum()).collect();
        let sigma = 0.1;
        let noisy: Vec<f64> = clean.iter().map(|v| v + sigma * draw()).collect();
        let variances = vec![1.0; k];
        let choose = |y: Vec<f64>| {
            let normal = super::super::Normal::from_dense(b.as_ref(), &[y]);
            choose_by_bic(&normal, &variances, &UNCHOSEN_BACKGROUNDS).unwrap()
        };
        let (without, scores) = choose(noisy.clone());
        assert_eq!(UNCHOSEN_BACKGROUNDS[without], None, "no ambient light: {scores:?}");
        let lit: Vec<f64> = noisy.iter().enumerate().map(|(i, v)| v + 3.0 * sigma * (1.0 + plane[(i, 1)])).collect();
        let (with, scores) = choose(lit);
        assert_eq!(UNCHOSEN_BACKGROUNDS[with], Some(UNCHOSEN_BACKGROUND_DEGREE), "ambient light: {scores:?}");
    }

    #[test]
    fn columns_are_the_low_order_monomials() {
        let wall = Grid::from_spec(&PlaneSpec { width: 4.0, height: 2.0, center: [0.0, 0.0], cells: [4, 2] });
        assert_eq!(count(0), 1);
        assert_eq!(count(3), 10);
        assert_eq!(exponents(2), vec![(0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2)]);
        let c = columns(&wall, 1);
        // Cell (column 3, row 1): u = 0.75, v = 0.5.
        let n = wall.nx + 3;
        assert_eq!([c[(n, 0)], c[(n, 1)], c[(n, 2)]], [1.0, 0.75, 0.5]);
        let img = image(&wall, &[1.0, 2.0, -1.0]);
        assert!((img[n] - (1.0 + 1.5 - 0.5)).abs() < 1e-12);
    }
}

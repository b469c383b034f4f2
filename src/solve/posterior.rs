//! The Gaussian posterior of the MAP solve: how far each ray of the estimate can be trusted.
//!
//! In standardised unknowns g = D^-1/2 f the posterior of every channel c is
//! N(g_MAP, s_c^2 H^-1) with H = M + lambda I (the nuisance background columns carry only their
//! ridge), so one factor H = L L^T serves every channel: the covariance of any linear map S f
//! (a view, the scene) is s_c^2 S D^1/2 H^-1 D^1/2 S^T. Where the whole H is factorised (the
//! dense path) the posterior is exact. The iterative path holds the factor of its leading block
//! only; the remaining components get the diagonal estimate 1 / (M_ii + lambda) (their
//! correlations with each other and with the leading block are left out: the prior dominates
//! those high frequencies, where H is close to its diagonal).

use std::sync::{Arc, OnceLock};

use crate::basis::reduction::SceneSpan;

use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::{Mat, MatRef, Par};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// The standardised system at the chosen level: what the posterior, and an edge-preserving MAP
/// built on the Gaussian one, are computed from (the dense path's whole system; on the
/// iterative path the leading block's, `Recycled::leading_system`).
#[derive(Clone)]
pub struct StandardisedSystem {
    /// M = D^1/2 B^T B D^1/2 (T x T, lower triangle), T = K penalised + E nuisance columns.
    pub m: Mat<f64>,
    /// D^1/2 B^T y per channel (T x C).
    pub rhs: Mat<f64>,
    /// y_c^T y_c per channel (weighted rows included).
    pub yty: Vec<f64>,
    /// Number of observations N.
    pub n_obs: usize,
    /// The diagonal added to M: lambda on the penalised columns, the small ridge on the others.
    pub ridge: Vec<f64>,
    /// Every column's scale (T): f = sd g (prior standard deviations, then the nuisances').
    pub sd: Vec<f64>,
}

impl StandardisedSystem {
    /// H = M + ridge (lower triangle).
    pub fn h(&self) -> Mat<f64> {
        let t = self.m.nrows();
        let mut h = self.m.clone();
        for j in 0..t {
            h[(j, j)] += self.ridge[j];
        }
        h
    }

    /// |y_c - B f_c|^2 of standardised coefficients `g` (T x C) per channel:
    /// y^T y - 2 g^T r + g^T M g.
    pub fn misfit(&self, g: MatRef<'_, f64>) -> Vec<f64> {
        let mg = symmetric_product(&self.m, g);
        (0..g.ncols())
            .map(|c| {
                let (mut gr, mut gmg) = (0.0, 0.0);
                for i in 0..g.nrows() {
                    gr += g[(i, c)] * self.rhs[(i, c)];
                    gmg += g[(i, c)] * mg[(i, c)];
                }
                (self.yty[c] - 2.0 * gr + gmg).max(0.0)
            })
            .collect()
    }
}

/// A x of a symmetric A held in its lower triangle.
pub fn symmetric_product(a: &Mat<f64>, x: MatRef<'_, f64>) -> Mat<f64> {
    let t = a.nrows();
    let mut out = Mat::<f64>::zeros(t, x.ncols());
    for c in 0..x.ncols() {
        for j in 0..t {
            let xj = x[(j, c)];
            let mut acc = a[(j, j)] * xj;
            for i in j + 1..t {
                let aij = a[(i, j)];
                acc += aij * x[(i, c)];
                out[(i, c)] += aij * xj;
            }
            out[(j, c)] += acc;
        }
    }
    out
}

/// Cholesky factor (lower) of the lower triangle of `a` (copied), None when not positive definite.
pub fn cholesky_factor(a: &Mat<f64>) -> Option<Mat<f64>> {
    let k = a.nrows();
    let mut l = a.clone();
    if !super::cholesky_factor_in_place(l.as_mut()) {
        return None;
    }
    for j in 0..k {
        for i in 0..j {
            l[(i, j)] = 0.0;
        }
    }
    Some(l)
}

/// Solves (L L^T) x = b in place for every column of b (`l` may be the leading block of a
/// larger factor: it is the factor of the leading block).
pub fn cholesky_solve_in_place(l: faer::MatRef<'_, f64>, b: faer::MatMut<'_, f64>) {
    cholesky_solve_in_place_with(l, b, Par::rayon(0))
}

/// `cholesky_solve_in_place` with the given parallelism (`Par::Seq` inside a parallel loop).
pub fn cholesky_solve_in_place_with(l: faer::MatRef<'_, f64>, mut b: faer::MatMut<'_, f64>, par: Par) {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::cholesky::llt;
    let mut buf = MemBuffer::new(llt::solve::solve_in_place_scratch::<f64>(l.nrows(), b.ncols(), par));
    llt::solve::solve_in_place_with_conj(l, faer::Conj::No, b.as_mut(), par, MemStack::new(&mut buf));
}

/// The posterior of one solve, for unit noise (multiply variances by `noise_sigma[c]^2`).
pub struct Posterior {
    /// Prior standard deviations of the K penalised columns: f = sd g.
    sd: Vec<f64>,
    /// The penalised columns held in the exact block (the first `exact`); K on the dense path.
    exact: usize,
    /// The leading block where it is not `system` (the iterative path).
    lead: Option<LeadingBlock>,
    /// The factor of `system`'s H or of a `LeadingBlock::Precision`: left by the solve, or
    /// formed on first use.
    factor: OnceLock<Option<Mat<f64>>>,
    /// 1 / (M_ii + lambda) of the columns past the exact block (standardised).
    rest_variance: Vec<f64>,
    /// Noise standard deviation per channel, observation units.
    pub noise_sigma: Vec<f64>,
    /// The standardised system with its MAP (dense path): what an edge-preserving prior starts from.
    pub system: Option<(StandardisedSystem, Mat<f64>)>,
    /// Where the system is a 2-D scene's span (r unknowns z, f = Q z), the span: the
    /// posterior's coordinates are then z, not the Fourier coefficients.
    span: Option<Arc<SceneSpan>>,
}

/// The exact block of an iterative solve's posterior: nothing is factorised until error bars
/// are asked for.
pub enum LeadingBlock {
    /// Its H (L x L, lower triangle).
    Precision(Mat<f64>),
    /// The dense posterior of the leading block's own solve at the same lambda (the noise-level
    /// search's), whose factor serves.
    Solved(std::sync::Arc<Posterior>),
}

impl LeadingBlock {
    fn size(&self) -> usize {
        match self {
            LeadingBlock::Precision(h) => h.nrows(),
            LeadingBlock::Solved(p) => p.sd.len(),
        }
    }
}

impl std::fmt::Debug for Posterior {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Posterior {{ exact: {}, K: {} }}", self.exact, self.sd.len())
    }
}

impl Posterior {
    /// The exact posterior of a whole system with its MAP `g` (standardised, T x C): the factor
    /// of its H when the solve left it, and the prior standard deviations of the K penalised columns.
    pub fn exact(system: StandardisedSystem, g: Mat<f64>, factor: Option<Mat<f64>>, sd: Vec<f64>, noise_sigma: Vec<f64>) -> Posterior {
        let exact = sd.len();
        let lock = OnceLock::new();
        if let Some(l) = factor {
            let _ = lock.set(Some(l));
        }
        Posterior { sd, exact, lead: None, factor: lock, rest_variance: Vec::new(), noise_sigma, system: Some((system, g)), span: None }
    }

    /// The leading block exactly (L x L) and the diagonal estimate for the rest:
    /// `rest_variance[i]` = 1 / (M_ii + lambda) of penalised column L + i.
    pub fn leading_and_diagonal(lead: LeadingBlock, sd: Vec<f64>, rest_variance: Vec<f64>, noise_sigma: Vec<f64>) -> Posterior {
        let exact = sd.len() - rest_variance.len();
        assert_eq!(lead.size(), exact, "the leading block covers the first columns");
        Posterior { sd, exact, lead: Some(lead), factor: OnceLock::new(), rest_variance, noise_sigma, system: None, span: None }
    }

    /// The leading block's precision M + lambda I (standardised, lower triangle) of an
    /// iterative solve's posterior; None on the dense path or where its leading solve kept no
    /// system of its own size.
    pub fn leading_precision(&self) -> Option<Mat<f64>> {
        match self.lead.as_ref()? {
            LeadingBlock::Precision(h) => Some(h.clone()),
            LeadingBlock::Solved(p) => p.system.as_ref().map(|(s, _)| s.h()).filter(|h| h.nrows() == self.exact),
        }
    }

    /// Whether every correlation is kept (the whole system factorised).
    pub fn is_exact(&self) -> bool {
        self.rest_variance.is_empty()
    }

    /// The Cholesky factor of the exact block's H (formed on first use).
    pub fn factor(&self) -> Option<&Mat<f64>> {
        if let Some(LeadingBlock::Solved(p)) = &self.lead {
            return p.factor();
        }
        self.factor
            .get_or_init(|| match (&self.lead, &self.system) {
                (Some(LeadingBlock::Precision(h)), _) => cholesky_factor(h),
                (_, Some((sys, _))) => cholesky_factor(&sys.h()),
                _ => None,
            })
            .as_ref()
    }

    /// Prior standard deviations of the penalised coordinates (x = sd g): the K Fourier
    /// coefficients, or a 2-D scene span's r unknowns (`span`; all 1).
    pub fn prior_sd(&self) -> &[f64] {
        &self.sd
    }

    /// Marks the posterior as held in a 2-D scene span's coordinates (the system was solved there).
    pub fn set_span(&mut self, span: Arc<SceneSpan>) {
        self.span = Some(span);
    }

    /// The 2-D scene span the posterior's coordinates are in, if any (f = Q z).
    pub fn span(&self) -> Option<&Arc<SceneSpan>> {
        self.span.as_ref()
    }

    /// The real coefficients f of the posterior's coordinates x (`prior_sd`'s): f = Q x in a
    /// span, x itself otherwise.
    pub fn coefficients(&self, x: &[f64]) -> Vec<f64> {
        match &self.span {
            Some(sp) => sp.lift(x),
            None => x.to_vec(),
        }
    }

    /// Unit-noise posterior variance of every row of S f (S: R x K, the real coefficients'
    /// map). None when the system is not positive definite.
    pub fn variance_of_map(&self, s: MatRef<'_, f64>) -> Option<Vec<f64>> {
        match &self.span {
            Some(sp) => self.variance_in_coordinates((s * &sp.q).as_ref()),
            None => self.variance_in_coordinates(s),
        }
    }

    /// Unit-noise posterior variance of every row of S x, S a map of the posterior's own
    /// coordinates (R x `prior_sd().len()`; in a span, its `scene` is the scene's map). None
    /// when the system is not positive definite.
    pub fn variance_in_coordinates(&self, s: MatRef<'_, f64>) -> Option<Vec<f64>> {
        let l = self.factor()?;
        let t = l.nrows();
        let (r, e) = (s.nrows(), self.exact);
        // X = L^-1 (D^1/2 S^T) on the exact block (zero on the nuisance columns).
        let mut x = Mat::<f64>::zeros(t, r);
        for row in 0..r {
            for i in 0..e {
                x[(i, row)] = self.sd[i] * s[(row, i)];
            }
        }
        solve_lower_triangular_in_place(l.as_ref(), x.as_mut(), Par::rayon(0));
        Some(
            (0..r)
                .map(|row| {
                    let exact: f64 = (0..t).map(|i| x[(i, row)] * x[(i, row)]).sum();
                    let rest: f64 = self.rest_variance.iter().enumerate().map(|(j, v)| {
                        let i = e + j;
                        (s[(row, i)] * self.sd[i]).powi(2) * v
                    }).sum();
                    exact + rest
                })
                .collect(),
        )
    }

    /// `count` draws of f - f_MAP from the unit-noise posterior (real coefficients, K each),
    /// seeded. None when the system is not positive definite.
    pub fn samples(&self, count: usize, seed: u64) -> Option<Vec<Vec<f64>>> {
        let l = self.factor()?;
        let t = l.nrows();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut z = Mat::<f64>::from_fn(t, count, |_, _| StandardNormal.sample(&mut rng));
        // g = L^-T z has covariance H^-1.
        faer::linalg::triangular_solve::solve_upper_triangular_in_place(l.transpose(), z.as_mut(), Par::rayon(0));
        Some(
            (0..count)
                .map(|c| {
                    let mut f: Vec<f64> = (0..self.exact).map(|i| self.sd[i] * z[(i, c)]).collect();
                    for (j, v) in self.rest_variance.iter().enumerate() {
                        let draw: f64 = StandardNormal.sample(&mut rng);
                        f.push(self.sd[self.exact + j] * v.sqrt() * draw);
                    }
                    self.coefficients(&f)
                })
                .collect(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small SPD H with prior scales: the exact variance of a map equals S D^1/2 H^-1 D^1/2 S^T
    /// formed directly, and the samples' covariance approaches it.
    #[test]
    fn map_variance_and_samples_match_the_inverse() {
        let k = 6;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let a = Mat::<f64>::from_fn(10, k, |_, _| StandardNormal.sample(&mut rng));
        let mut h = a.transpose() * &a;
        for i in 0..k {
            h[(i, i)] += 0.5;
        }
        let sd: Vec<f64> = (0..k).map(|i| 1.0 / (1.0 + i as f64)).collect();
        let s = Mat::<f64>::from_fn(3, k, |r, c| ((r * 7 + c * 3) % 5) as f64 - 2.0);
        let p = Posterior::leading_and_diagonal(LeadingBlock::Precision(h.clone()), sd.clone(), Vec::new(), vec![1.0]);
        let var = p.variance_of_map(s.as_ref()).unwrap();
        let mut hinv = Mat::<f64>::identity(k, k);
        cholesky_solve_in_place(cholesky_factor(&h).unwrap().as_ref(), hinv.as_mut());
        for r in 0..3 {
            let want: f64 = (0..k).flat_map(|i| (0..k).map(move |j| (i, j))).map(|(i, j)| s[(r, i)] * sd[i] * hinv[(i, j)] * sd[j] * s[(r, j)]).sum();
            assert!((var[r] - want).abs() < 1e-10 * want.max(1.0), "row {r}: {} vs {want}", var[r]);
            let draws = p.samples(20000, 9).unwrap();
            let sampled: f64 = draws.iter().map(|f| (0..k).map(|i| s[(r, i)] * f[i]).sum::<f64>().powi(2)).sum::<f64>() / draws.len() as f64;
            // 20000 draws: the variance estimate's relative standard error is sqrt(2 / 20000) = 1 %.
            assert!((sampled / want - 1.0).abs() < 0.05, "row {r}: sampled {sampled} vs {want}");
        }
    }
}

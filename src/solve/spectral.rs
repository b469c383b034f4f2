//! The standardised system through one symmetric eigendecomposition M = U diag(e) U^T: every
//! regularisation level lambda then costs O(K) to score (marginal likelihood, GCV) and one
//! K x K product to solve, so the noise level can be searched finely. Used while K is small
//! enough for an O(K^3) decomposition (a few seconds).

use faer::{Mat, Side};

/// Eigen-decomposed standardised normal equations.
pub struct Spectral {
    /// Eigenvalues e_i of M (clamped at 0).
    pub evals: Vec<f64>,
    /// Eigenvectors U (K x K).
    pub vectors: Mat<f64>,
    /// U^T rhs (K x C).
    pub rotated: Mat<f64>,
    /// y_c^T y_c.
    pub yty: Vec<f64>,
    /// N observations.
    pub n_obs: f64,
}

impl Spectral {
    /// Decomposes M and rotates the right-hand sides; None if the decomposition fails.
    pub fn new(m: &Mat<f64>, rhs: &Mat<f64>, yty: &[f64], n_obs: usize) -> Option<Spectral> {
        let evd = m.self_adjoint_eigen(Side::Lower).ok()?;
        let u = evd.U().to_owned();
        let s = evd.S().column_vector();
        let evals: Vec<f64> = (0..s.nrows()).map(|i| s[i].max(0.0)).collect();
        let rotated = u.transpose() * rhs;
        if evals.iter().any(|e| !e.is_finite()) {
            return None;
        }
        Some(Spectral { evals, vectors: u, rotated, yty: yty.to_vec(), n_obs: n_obs as f64 })
    }

    /// Per channel: (y^T y - g^T rhs, residual |y - B f|^2) at lambda (absolute).
    pub fn fit(&self, lambda: f64) -> Vec<(f64, f64)> {
        (0..self.rotated.ncols())
            .map(|c| {
                let (mut proj, mut quad) = (0.0, 0.0);
                for (i, &e) in self.evals.iter().enumerate() {
                    let r2 = self.rotated[(i, c)].powi(2);
                    proj += r2 / (e + lambda);
                    quad += e * r2 / (e + lambda).powi(2);
                }
                let floor = self.yty[c] * 1e-15 + f64::MIN_POSITIVE;
                ((self.yty[c] - proj).max(floor), (self.yty[c] - 2.0 * proj + quad).max(floor))
            })
            .collect()
    }

    /// -2 log marginal likelihood with s^2 profiled out per channel (up to a constant).
    pub fn neg_log_evidence(&self, lambda: f64) -> f64 {
        let ld: f64 = self.evals.iter().map(|&e| (1.0 + e / lambda).ln()).sum();
        let c = self.rotated.ncols() as f64;
        self.fit(lambda).iter().map(|(q, _)| self.n_obs * (q / self.n_obs).ln()).sum::<f64>() + c * ld
    }

    /// Generalised cross-validation score summed over channels.
    pub fn gcv(&self, lambda: f64) -> f64 {
        let dof: f64 = self.evals.iter().map(|&e| e / (e + lambda)).sum();
        let denom = (self.n_obs - dof).max(1e-9 * self.n_obs).powi(2);
        self.fit(lambda).iter().map(|(_, rss)| self.n_obs * rss / denom).sum()
    }

    /// Effective degrees of freedom tr(H) at lambda.
    pub fn dof(&self, lambda: f64) -> f64 {
        self.evals.iter().map(|&e| e / (e + lambda)).sum()
    }

    /// Standardised solution g = U diag(1 / (e + lambda)) U^T rhs (K x C).
    pub fn solve(&self, lambda: f64) -> Mat<f64> {
        let k = self.evals.len();
        let scaled = Mat::from_fn(k, self.rotated.ncols(), |i, c| self.rotated[(i, c)] / (self.evals[i] + lambda));
        &self.vectors * scaled
    }

    /// Condition number of M + lambda I.
    pub fn condition(&self, lambda: f64) -> f64 {
        let (lo, hi) = self.evals.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &e| (a.min(e), b.max(e)));
        (hi + lambda) / (lo + lambda)
    }
}

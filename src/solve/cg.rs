//! The iterative MAP solve: conjugate gradients on the standardised normal equations
//! (D^1/2 B^T B D^1/2 + lambda I) g = D^1/2 B^T y, f = D^1/2 g, for every colour channel at once
//! (one pair of products with B per iteration serves all channels).
//!
//! The prior is the preconditioner: in standardised unknowns the prior covariance is the identity,
//! so the system is the data term plus lambda I; a Jacobi scaling by its diagonal
//! (d_i |b_i|^2 + lambda) takes out what is left of the column scales. B is used only through
//! products with B (f32, `basis::Products`), never through B^T B.

use faer::Mat;
use serde::{Deserialize, Serialize};

use crate::basis::Products;

/// When to stop iterating.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct CgOptions {
    /// Stop when |r| / |rhs| falls below this in every channel (tightened for stiff systems:
    /// see `iterative::effective_tolerance`).
    pub tolerance: f64,
    /// Stop after this many iterations whatever the residual.
    pub max_iterations: usize,
    /// Leading components whose block of the system is inverted exactly in the preconditioner,
    /// and on which the noise level is chosen (0: chosen from K, `iterative::leading_for`).
    pub leading: usize,
}

impl Default for CgOptions {
    fn default() -> CgOptions {
        CgOptions { tolerance: 1e-4, max_iterations: 1000, leading: 0 }
    }
}

/// How an iterative solve ended.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CgOutcome {
    /// Iterations run (products with B and B^T, each).
    pub iterations: usize,
    /// Final |r| / |rhs| per channel.
    pub relative_residual: Vec<f64>,
    /// True when every channel reached the tolerance.
    pub converged: bool,
    /// The tolerance it ran to (the given one, tightened for stiff systems).
    #[serde(default)]
    pub tolerance: f64,
    /// Seconds spent iterating.
    pub seconds: f64,
}

/// Search directions p of a CG run and their images A p, kept to warm-start the solve of another
/// right-hand side with the same system (a re-solve of a new capture).
pub struct Directions {
    p: Mat<f64>,
    ap: Mat<f64>,
    used: usize,
    /// Cholesky factor of P^T A P, once sealed.
    factor: Option<faer::linalg::solvers::Llt<f64>>,
}

impl Directions {
    /// Room for `capacity` directions of K unknowns.
    pub fn new(k: usize, capacity: usize) -> Directions {
        Directions { p: Mat::zeros(k, capacity), ap: Mat::zeros(k, capacity), used: 0, factor: None }
    }

    /// Factorises P^T A P (symmetrised, with a relative ridge of 1e-10 against directions that
    /// are nearly dependent) for the Galerkin starts; without it they start from zero.
    pub fn seal(&mut self) {
        let d = self.used;
        if d == 0 {
            return;
        }
        let mut gram = self.p.subcols(0, d).transpose() * self.ap.subcols(0, d);
        let scale = (0..d).map(|i| gram[(i, i)].abs()).fold(0.0, f64::max).max(f64::MIN_POSITIVE);
        for i in 0..d {
            for j in 0..i {
                let m = 0.5 * (gram[(i, j)] + gram[(j, i)]);
                gram[(i, j)] = m;
                gram[(j, i)] = m;
            }
            gram[(i, i)] += 1e-10 * scale;
        }
        self.factor = gram.llt(faer::Side::Lower).ok();
    }

    /// Directions kept so far.
    pub fn len(&self) -> usize {
        self.used
    }

    /// True when none is kept.
    pub fn is_empty(&self) -> bool {
        self.used == 0
    }

    fn push(&mut self, p: &Mat<f64>, ap: &Mat<f64>, ch: usize) {
        if self.used < self.p.ncols() {
            self.p.col_mut(self.used).copy_from(p.col(ch));
            self.ap.col_mut(self.used).copy_from(ap.col(ch));
            self.used += 1;
        }
    }
}

/// B^T y per channel (K x C, f32; one product with B^T for all channels): what the
/// right-hand side and the leading block's B^T y are made from.
pub fn adjoint_of(b: &dyn Products, channels: &[Vec<f64>]) -> Mat<f32> {
    let y = Mat::<f32>::from_fn(b.rows(), channels.len(), |n, c| channels[c][n] as f32);
    let mut bty = Mat::<f32>::zeros(b.cols(), channels.len());
    b.apply_adjoint(y.as_ref(), bty.as_mut());
    bty
}

/// The standardised system of one problem, applied matrix-free.
pub struct CgSystem<'a> {
    b: &'a dyn Products,
    sd: Vec<f64>,
    lambda: f64,
    /// Jacobi preconditioner: 1 / (d_i |b_i|^2 + lambda).
    inv_diag: Vec<f64>,
    /// Cholesky factor L of the leading block (M_11 + lambda I), when the preconditioner has one.
    lead: Option<Mat<f64>>,
}

impl<'a> CgSystem<'a> {
    /// The system for prior variances `variances` (per column of B) and lambda (absolute, in
    /// standardised units: s^2 / sigma_p^2). `column_norms` is the diagonal of B^T B.
    pub fn new(b: &'a dyn Products, variances: &[f64], column_norms: &[f64], lambda: f64) -> CgSystem<'a> {
        let sd: Vec<f64> = variances.iter().map(|v| v.sqrt()).collect();
        let inv_diag = variances.iter().zip(column_norms).map(|(d, c)| 1.0 / (d * c + lambda)).collect();
        CgSystem { b, sd, lambda, inv_diag, lead: None }
    }

    /// Adds a leading block to the preconditioner: the exact (M_11 + lambda I)^-1 of the first
    /// `btb_lead.nrows()` unknowns (the highest prior variance, where the large eigenvalues of the
    /// data term live), from their B^T B. Returns false (and keeps Jacobi alone) if it does not factorise.
    pub fn with_leading_block(mut self, btb_lead: &Mat<f64>) -> (CgSystem<'a>, bool) {
        let kl = btb_lead.nrows();
        let mut a = Mat::from_fn(kl, kl, |i, j| if i >= j { btb_lead[(i, j)] * self.sd[i] * self.sd[j] } else { 0.0 });
        for i in 0..kl {
            a[(i, i)] += self.lambda;
        }
        use faer::dyn_stack::{MemBuffer, MemStack};
        use faer::linalg::cholesky::llt;
        let par = faer::Par::rayon(0);
        let mut buf = MemBuffer::new(llt::factor::cholesky_in_place_scratch::<f64>(kl, par, Default::default()));
        let ok = llt::factor::cholesky_in_place(a.as_mut(), Default::default(), par, MemStack::new(&mut buf), Default::default()).is_ok();
        if ok {
            self.lead = Some(a);
        }
        (self, ok)
    }

    /// z = P^-1 r: the leading block solved exactly, the rest scaled by the diagonal.
    fn precondition(&self, r: &Mat<f64>) -> Mat<f64> {
        let mut z = Mat::from_fn(r.nrows(), r.ncols(), |i, ch| self.inv_diag[i] * r[(i, ch)]);
        if let Some(l) = &self.lead {
            use faer::dyn_stack::{MemBuffer, MemStack};
            use faer::linalg::cholesky::llt;
            let kl = l.nrows();
            let mut head = r.subrows(0, kl).to_owned();
            let par = faer::Par::Seq;
            let mut buf = MemBuffer::new(llt::solve::solve_in_place_scratch::<f64>(kl, head.ncols(), par));
            llt::solve::solve_in_place_with_conj(l.as_ref(), faer::Conj::No, head.as_mut(), par, MemStack::new(&mut buf));
            z.subrows_mut(0, kl).copy_from(&head);
        }
        z
    }

    /// Lambda (absolute, standardised units).
    pub fn lambda(&self) -> f64 {
        self.lambda
    }

    /// D^1/2 B^T y per channel (K x C).
    pub fn rhs(&self, channels: &[Vec<f64>]) -> Mat<f64> {
        self.rhs_from(&adjoint_of(self.b, channels))
    }

    /// D^1/2 B^T y per channel from B^T y (`adjoint_of`).
    pub fn rhs_from(&self, bty: &Mat<f32>) -> Mat<f64> {
        Mat::from_fn(bty.nrows(), bty.ncols(), |i, c| self.sd[i] * bty[(i, c)] as f64)
    }

    /// B D^1/2 g per channel (N x C), the fitted observation of standardised unknowns.
    pub fn forward(&self, g: &Mat<f64>) -> Mat<f32> {
        let x = Mat::<f32>::from_fn(g.nrows(), g.ncols(), |i, c| (self.sd[i] * g[(i, c)]) as f32);
        let mut bx = Mat::<f32>::zeros(self.b.rows(), g.ncols());
        self.b.apply(x.as_ref(), bx.as_mut());
        bx
    }

    /// D^1/2 B^T (y - B f) per channel (K x C) at standardised unknowns g, from `rhs`
    /// (`rhs(channels)`): the data term's gradient, lambda g plus CG's residual at the MAP.
    pub fn data_gradient(&self, rhs: &Mat<f64>, g: &Mat<f64>) -> Mat<f64> {
        let mut r = rhs - &self.apply(g);
        r += faer::Scale(self.lambda) * g;
        r
    }

    /// (D^1/2 B^T B D^1/2 + lambda I) p.
    fn apply(&self, p: &Mat<f64>) -> Mat<f64> {
        let x = Mat::<f32>::from_fn(p.nrows(), p.ncols(), |i, c| (self.sd[i] * p[(i, c)]) as f32);
        let (btbx, _) = self.b.apply_normal(x.as_ref());
        Mat::from_fn(p.nrows(), p.ncols(), |i, c| self.sd[i] * btbx[(i, c)] as f64 + self.lambda * p[(i, c)])
    }

    /// Preconditioned CG from zero.
    pub fn solve(&self, rhs: &Mat<f64>, opts: CgOptions, record: Option<&mut Directions>) -> (Mat<f64>, CgOutcome) {
        self.solve_from(rhs, Mat::zeros(rhs.nrows(), rhs.ncols()), rhs.clone(), opts, record)
    }

    /// Preconditioned CG from the iterate `x` whose residual rhs - A x is `r` (standardised
    /// unknowns, K x C). The search directions and their images under A are kept in `record`
    /// when given (for re-solves of other captures).
    pub fn solve_from(&self, rhs: &Mat<f64>, mut x: Mat<f64>, mut r: Mat<f64>, opts: CgOptions, mut record: Option<&mut Directions>) -> (Mat<f64>, CgOutcome) {
        let t0 = std::time::Instant::now();
        let (k, c) = (rhs.nrows(), rhs.ncols());
        let dot = |a: &Mat<f64>, b: &Mat<f64>, ch: usize| (0..k).map(|i| a[(i, ch)] * b[(i, ch)]).sum::<f64>();
        let norm_rhs: Vec<f64> = (0..c).map(|ch| dot(rhs, rhs, ch).sqrt().max(f64::MIN_POSITIVE)).collect();
        let mut z = self.precondition(&r);
        let mut p = z.clone();
        let mut rz: Vec<f64> = (0..c).map(|ch| dot(&r, &z, ch)).collect();
        let relative = |r: &Mat<f64>| -> Vec<f64> { (0..c).map(|ch| dot(r, r, ch).sqrt() / norm_rhs[ch]).collect() };
        let mut res = relative(&r);
        let mut it = 0;
        while it < opts.max_iterations && res.iter().any(|&e| e > opts.tolerance) {
            let ap = self.apply(&p);
            // A channel that has converged (or lost positive curvature) keeps its iterate.
            let active: Vec<bool> = (0..c).map(|ch| res[ch] > opts.tolerance && dot(&p, &ap, ch) > 0.0).collect();
            if !active.iter().any(|&a| a) {
                break;
            }
            for ch in (0..c).filter(|&ch| active[ch]) {
                let alpha = rz[ch] / dot(&p, &ap, ch);
                for i in 0..k {
                    x[(i, ch)] += alpha * p[(i, ch)];
                    r[(i, ch)] -= alpha * ap[(i, ch)];
                }
                if let Some(rec) = record.as_deref_mut() {
                    rec.push(&p, &ap, ch);
                }
            }
            z = self.precondition(&r);
            for ch in (0..c).filter(|&ch| active[ch]) {
                let rz_new = dot(&r, &z, ch);
                let beta = rz_new / rz[ch];
                rz[ch] = rz_new;
                for i in 0..k {
                    p[(i, ch)] = z[(i, ch)] + beta * p[(i, ch)];
                }
            }
            res = relative(&r);
            it += 1;
        }
        let converged = res.iter().all(|&e| e <= opts.tolerance);
        (x, CgOutcome { iterations: it, relative_residual: res, converged, tolerance: opts.tolerance, seconds: t0.elapsed().as_secs_f64() })
    }

    /// The Galerkin solution of A x = rhs in the span of recorded directions P:
    /// x = P (P^T A P)^-1 P^T rhs, with its residual rhs - A x = rhs - (A P) c (no product with
    /// B). The small factorisation is made once (`Directions::seal`) and reused.
    pub fn galerkin(&self, dirs: &Directions, rhs: &Mat<f64>) -> (Mat<f64>, Mat<f64>) {
        use faer::linalg::solvers::Solve;
        let (k, c, d) = (rhs.nrows(), rhs.ncols(), dirs.len());
        let Some(llt) = dirs.factor.as_ref().filter(|_| d > 0) else {
            return (Mat::zeros(k, c), rhs.clone());
        };
        let p = dirs.p.subcols(0, d);
        let ap = dirs.ap.subcols(0, d);
        let coef = llt.solve(p.transpose() * rhs);
        let x: Mat<f64> = p * &coef;
        let r: Mat<f64> = rhs - ap * &coef;
        (x, r)
    }

    /// f = D^1/2 g per channel.
    pub fn coefficients(&self, g: &Mat<f64>) -> Vec<Vec<f64>> {
        (0..g.ncols()).map(|c| (0..g.nrows()).map(|i| self.sd[i] * g[(i, c)]).collect()).collect()
    }

    /// Per channel |y - B f|^2 + lambda |g|^2 (the profiled noise's numerator).
    pub fn misfit(&self, g: &Mat<f64>, channels: &[Vec<f64>]) -> Vec<f64> {
        let bx = self.forward(g);
        (0..channels.len())
            .map(|c| {
                let data: f64 = channels[c].iter().enumerate().map(|(n, y)| (y - bx[(n, c)] as f64).powi(2)).sum();
                data + self.lambda * (0..g.nrows()).map(|i| g[(i, c)].powi(2)).sum::<f64>()
            })
            .collect()
    }
}

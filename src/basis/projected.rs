//! B with an unpenalised wall background projected out, for the iterative path.
//!
//! The MAP estimate with a background P b (P: N x p polynomial columns, b free) minimises
//! |y - B g - P b|^2 + lambda |g|^2 over g and b together; b's minimum leaves
//! |(I - Q Q^T)(y - B g)|^2 (Q an orthonormal basis of P's columns). So the joint MAP is the
//! ordinary MAP of B' = (I - Q Q^T) B and y' = (I - Q Q^T) y, and b = (P^T P)^-1 P^T (y - B g)
//! afterwards. B' is applied through B and the K x p matrix C = B^T Q: B' x = B x - Q C^T x,
//! B'^T y = B^T y - C Q^T y, B'^T B' = B^T B - C C^T (a rank-p correction of every product, of
//! the column norms and of the leading block's Gram matrix).

use std::borrow::Cow;

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatMut, MatRef, Par};

use super::Products;

/// B, or B with the span of background columns projected out of its rows' space.
pub struct Projected<P: Products> {
    inner: P,
    projection: Option<Projection>,
}

/// The normal equations of B's leading L columns beside the background's orthonormal basis Q
/// (`Projected::leading_with_background`).
pub struct LeadingWithBackground {
    /// B_L^T B_L (L x L, lower triangle).
    pub gram: Mat<f64>,
    /// C_L = B_L^T Q (L x p).
    pub c: Mat<f64>,
    /// B_L^T y (L x C).
    pub bty: Mat<f64>,
    /// Q^T y (p x C).
    pub qty: Mat<f64>,
}

struct Projection {
    /// The background columns as given (N x p), for the coefficients.
    columns: Mat<f64>,
    /// Orthonormal basis of their span (N x p).
    q: Mat<f64>,
    /// C = B^T Q (K x p).
    c: Mat<f64>,
    /// The squared column norms of the unprojected B (the projected ones are these less the
    /// rows of C squared), computed once.
    inner_norms: Vec<f64>,
}

impl<P: Products> Projected<P> {
    /// B itself (no background).
    pub fn plain(inner: P) -> Projected<P> {
        Projected { inner, projection: None }
    }

    /// B with the span of `columns` (N x p, linearly independent) projected out.
    pub fn new(inner: P, columns: Mat<f64>) -> Projected<P> {
        let q = columns.qr().compute_thin_Q();
        let q32 = Mat::<f32>::from_fn(q.nrows(), q.ncols(), |i, j| q[(i, j)] as f32);
        let mut c32 = Mat::<f32>::zeros(inner.cols(), q.ncols());
        inner.apply_adjoint(q32.as_ref(), c32.as_mut());
        let c = Mat::from_fn(c32.nrows(), c32.ncols(), |i, j| c32[(i, j)] as f64);
        let inner_norms = inner.column_norms_squared();
        Projected { inner, projection: Some(Projection { columns, q, c, inner_norms }) }
    }

    /// The squared column norms of B before the projection, where one is made (the diagonal of
    /// B^T B: what the dense path's unit of a relative level is taken over).
    pub fn unprojected_norms(&self) -> Option<&[f64]> {
        self.projection.as_ref().map(|p| p.inner_norms.as_slice())
    }

    /// Whether a background is projected out.
    pub fn has_background(&self) -> bool {
        self.projection.is_some()
    }

    /// B without the projection.
    pub fn into_inner(self) -> P {
        self.inner
    }

    /// The leading L columns of B beside the background's orthonormal basis Q, unprojected, for
    /// `channels`: the normal equations of [B_L, Q], from which both the plain and the projected
    /// leading problems follow (the projected Gram is B_L^T B_L - C_L C_L^T). None without a
    /// background.
    pub fn leading_with_background(&self, l: usize, channels: &[Vec<f64>]) -> Option<LeadingWithBackground> {
        let p = self.projection.as_ref()?;
        let l = l.clamp(1, self.inner.cols());
        let gram = self.inner.leading_gram(l);
        let cl = p.c.as_ref().subrows(0, l).to_owned();
        let y = Mat::<f32>::from_fn(self.inner.rows(), channels.len(), |n, c| channels[c][n] as f32);
        let mut bty = Mat::<f32>::zeros(self.inner.cols(), channels.len());
        self.inner.apply_adjoint(y.as_ref(), bty.as_mut());
        let bty_l = Mat::from_fn(l, channels.len(), |i, c| bty[(i, c)] as f64);
        let coords: Vec<Vec<f64>> = channels.iter().map(|y| p.coordinates(y)).collect();
        let qty = Mat::from_fn(p.q.ncols(), channels.len(), |j, c| coords[c][j]);
        Some(LeadingWithBackground { gram, c: cl, bty: bty_l, qty })
    }

    /// (I - Q Q^T) y for every channel: the observation with its best background fit removed.
    pub fn project<'y>(&self, channels: &'y [Vec<f64>]) -> Cow<'y, [Vec<f64>]> {
        match &self.projection {
            None => Cow::Borrowed(channels),
            Some(p) => Cow::Owned(channels.iter().map(|y| p.residual(y)).collect()),
        }
    }

    /// The background's coefficients on the given columns per channel, observation units:
    /// (P^T P)^-1 P^T (y - B f) for the coefficients f of each channel (empty without a background).
    pub fn background(&self, channels: &[Vec<f64>], coef: &[Vec<f64>]) -> Vec<Vec<f64>> {
        let Some(p) = &self.projection else { return vec![Vec::new(); channels.len()] };
        let (n, k) = (self.inner.rows(), self.inner.cols());
        let f = Mat::<f32>::from_fn(k, coef.len(), |i, c| coef[c][i] as f32);
        let mut bf = Mat::<f32>::zeros(n, coef.len());
        self.inner.apply(f.as_ref(), bf.as_mut());
        let r = Mat::from_fn(n, channels.len(), |i, c| channels[c][i] - bf[(i, c)] as f64);
        let ptp = p.columns.transpose() * &p.columns;
        let ptr = p.columns.transpose() * &r;
        let coefs = ptp.llt(faer::Side::Lower).map(|l| faer::linalg::solvers::Solve::solve(&l, &ptr)).unwrap_or_else(|_| Mat::zeros(ptr.nrows(), ptr.ncols()));
        (0..channels.len()).map(|c| (0..coefs.nrows()).map(|i| coefs[(i, c)]).collect()).collect()
    }
}

impl Projection {
    /// Q^T y: the coordinates of y's best background fit in the orthonormal basis.
    fn coordinates(&self, y: &[f64]) -> Vec<f64> {
        (0..self.q.ncols()).map(|j| (0..y.len()).map(|n| self.q[(n, j)] * y[n]).sum()).collect()
    }

    /// (I - Q Q^T) y.
    fn residual(&self, y: &[f64]) -> Vec<f64> {
        let coef = self.coordinates(y);
        (0..y.len()).map(|n| y[n] - (0..self.q.ncols()).map(|j| self.q[(n, j)] * coef[j]).sum::<f64>()).collect()
    }
}

/// out -= a (b^T x) with a: R x p (f64), b: S x p (f64), x: S x C (f32), out: R x C (f32).
fn subtract_low_rank(a: &Mat<f64>, b: &Mat<f64>, x: MatRef<'_, f32>, mut out: MatMut<'_, f32>) {
    let x64 = Mat::from_fn(x.nrows(), x.ncols(), |i, j| x[(i, j)] as f64);
    let btx = b.transpose() * &x64;
    let corr = a * &btx;
    for j in 0..out.ncols() {
        for i in 0..out.nrows() {
            out[(i, j)] -= corr[(i, j)] as f32;
        }
    }
}

impl<P: Products> Products for Projected<P> {
    fn rows(&self) -> usize {
        self.inner.rows()
    }

    fn cols(&self) -> usize {
        self.inner.cols()
    }

    fn apply(&self, x: MatRef<'_, f32>, mut out: MatMut<'_, f32>) {
        self.inner.apply(x, out.as_mut());
        if let Some(p) = &self.projection {
            subtract_low_rank(&p.q, &p.c, x, out);
        }
    }

    fn apply_adjoint(&self, y: MatRef<'_, f32>, mut out: MatMut<'_, f32>) {
        self.inner.apply_adjoint(y, out.as_mut());
        if let Some(p) = &self.projection {
            subtract_low_rank(&p.c, &p.q, y, out);
        }
    }

    fn apply_normal(&self, x: MatRef<'_, f32>) -> (Mat<f32>, Mat<f32>) {
        let (mut btbx, mut bx) = self.inner.apply_normal(x);
        if let Some(p) = &self.projection {
            subtract_low_rank(&p.c, &p.c, x, btbx.as_mut());
            subtract_low_rank(&p.q, &p.c, x, bx.as_mut());
        }
        (btbx, bx)
    }

    fn column_norms_squared(&self) -> Vec<f64> {
        match &self.projection {
            None => self.inner.column_norms_squared(),
            Some(p) => p.inner_norms.iter().enumerate().map(|(i, v)| (v - (0..p.c.ncols()).map(|j| p.c[(i, j)] * p.c[(i, j)]).sum::<f64>()).max(0.0)).collect(),
        }
    }

    fn leading_gram(&self, l: usize) -> Mat<f64> {
        let mut g = self.inner.leading_gram(l);
        if let Some(p) = &self.projection {
            // g -= C_l C_l^T (the whole block; only its lower triangle is read).
            let cl = p.c.as_ref().subrows(0, g.nrows());
            matmul(g.as_mut(), Accum::Add, cl, cl.transpose(), -1.0, Par::rayon(0));
        }
        g
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::basis::factored::FactoredB;
    use crate::basis::Operator;
    use crate::prior::{select, PriorParams};
    use crate::solve::background;

    /// The projected products equal (I - Q Q^T) B applied densely, the Gram and norms its own,
    /// and the background of y = B f + P b comes back as b.
    #[test]
    fn projected_products_match_the_dense_projection() {
        let rig = crate::app::demo::demo_rig().unwrap();
        let t = crate::transport::compute(&rig).unwrap();
        let basis = select(&t.scene, &t.wall, &PriorParams::for_depths(rig.depth_range), 120);
        let op = Operator::new(&t, &basis);
        let dense = op.dense();
        let cols = background::columns(&t.wall, 1);
        let proj = Projected::new(FactoredB::build(&op), cols.clone());
        let q = cols.qr().compute_thin_Q();
        let dense_p = &dense - &q * (q.transpose() * &dense);
        let (n, k) = (dense.nrows(), dense.ncols());
        let x = Mat::<f32>::from_fn(k, 2, |i, j| ((i * 7 + j * 3) % 11) as f32 / 11.0 - 0.4);
        let x64 = Mat::from_fn(k, 2, |i, j| x[(i, j)] as f64);
        let want = &dense_p * &x64;
        let mut got = Mat::<f32>::zeros(n, 2);
        proj.apply(x.as_ref(), got.as_mut());
        let scale = want.norm_max();
        assert!((0..n).all(|i| (0..2).all(|j| (got[(i, j)] as f64 - want[(i, j)]).abs() < 1e-4 * scale)));
        let gram = dense_p.transpose() * &dense_p;
        let lead = proj.leading_gram(40);
        let gs = gram.norm_max();
        assert!((0..40).all(|j| (j..40).all(|i| (lead[(i, j)] - gram[(i, j)]).abs() < 1e-4 * gs)));
        let norms = proj.column_norms_squared();
        assert!((0..k).all(|i| (norms[i] - gram[(i, i)]).abs() < 1e-4 * gs));
        let (btbx, _) = proj.apply_normal(x.as_ref());
        let want = &gram * &x64;
        let ws = want.norm_max();
        assert!((0..k).all(|i| (0..2).all(|j| (btbx[(i, j)] as f64 - want[(i, j)]).abs() < 1e-3 * ws)));
        // y = B f + P b: projected, the background is gone; the coefficients come back.
        let f: Vec<f64> = (0..k).map(|i| ((i % 5) as f64 - 2.0) * 0.1).collect();
        let bg = [3.0, -1.0, 0.5];
        let y: Vec<f64> = (0..n).map(|r| (0..k).map(|i| dense[(r, i)] * f[i]).sum::<f64>() + (0..3).map(|m| cols[(r, m)] * bg[m]).sum::<f64>()).collect();
        let b = proj.background(std::slice::from_ref(&y), std::slice::from_ref(&f));
        assert!(b[0].iter().zip(&bg).all(|(a, w)| (a - w).abs() < 1e-3), "{:?}", b[0]);
        let yp = proj.project(std::slice::from_ref(&y));
        let qty: f64 = (0..n).map(|r| q[(r, 0)] * yp[0][r]).sum();
        assert!(qty.abs() < 1e-9 * y.iter().map(|v| v.abs()).fold(0.0, f64::max) * n as f64);
    }
}

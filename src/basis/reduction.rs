//! The exact change of unknowns of a scene at one depth on the scene plane (2-D): the data see
//! the K Fourier coefficients only through the scene cells' values.
//!
//! With every wall frequency zero the light field does not depend on the wall position,
//! l(x, u) = (C g)(x) with C = S D^1/2 (S: the M x K synthesis at the scene cells, D the prior
//! variances, g the standardised coefficients), so B_std = W C and the data depend on g only
//! through its projection on the row space of C. With C C^T = U diag(e) U^T, the r columns of
//! V = C^T U_r diag(e_r)^-1/2 are orthonormal and span it; z = V^T g ~ N(0, I_r) carries the
//! same posterior over the scene as g does (the other directions of g keep their prior and no
//! view sees them). On a padded scene grid K is typically twice the M scene cells and the prior
//! variance of C C^T decays fast, so r < M < K: every factorisation of a noise-level search
//! (block cross-validation takes hundreds) costs (r / K)^3 of the Fourier one.

use faer::linalg::matmul::triangular::BlockStructure;
use faer::{Mat, Side};

use super::Operator;

/// Eigenvalues of C C^T below this fraction of the largest are dropped: directions with a prior
/// standard deviation under 1e-5 of the largest (invisible at any noise level a photo has).
pub const RELATIVE_FLOOR: f64 = 1e-10;

/// The reduction is used only when it keeps at most this fraction of the columns (below that
/// it saves less than half the cost of a factorisation).
pub const WORTH_IT: f64 = 0.8;

/// The scene span of a 2-D basis: f = Q z (K x r) maps the reduced unknowns to Fourier
/// coefficients and B = B_z P^T (P: K x r) lifts anything formed in them back.
pub struct SceneSpan {
    /// D^1/2 V: B_z = B Q.
    pub q: Mat<f64>,
    /// D^-1/2 V: B = B_z P^T.
    pub p: Mat<f64>,
    /// S Q = U_r diag(e_r)^1/2 (M x r): the scene each reduced unknown stands for, so that a
    /// row of B_z is the transport's row W(., u) times it (no FFT).
    pub scene: Mat<f64>,
    /// `scene` rounded to f32, for the rows (`fill_rows_at`).
    scene32: Mat<f32>,
}

impl SceneSpan {
    /// The span of `op`'s basis with prior `variances` (one per column), or None where it does
    /// not apply (not a single depth on the scene plane) or would not pay
    /// (r > WORTH_IT K).
    pub fn of(op: &Operator<'_>, variances: &[f64]) -> Option<SceneSpan> {
        let basis = op.basis;
        let k = variances.len();
        if !basis.on_scene_plane() || k != op.cols() || k < 8 {
            return None;
        }
        let sd: Vec<f64> = variances.iter().map(|v| v.max(0.0).sqrt()).collect();
        let mut c = op.view_matrix(0);
        for (j, s) in sd.iter().enumerate() {
            c.col_mut(j).iter_mut().for_each(|v| *v *= s);
        }
        // C C^T: only its lower triangle is formed (the eigensolver reads no more).
        let mut sigma = Mat::<f64>::zeros(c.nrows(), c.nrows());
        faer::linalg::matmul::triangular::matmul(sigma.as_mut(), BlockStructure::TriangularLower, faer::Accum::Replace, c.as_ref(), BlockStructure::Rectangular, c.transpose(), BlockStructure::Rectangular, 1.0, faer::Par::rayon(0));
        let evd = sigma.self_adjoint_eigen(Side::Lower).ok()?;
        let e = evd.S().column_vector();
        let m = e.nrows();
        let largest = (0..m).map(|i| e[i]).fold(0.0f64, f64::max);
        if !(largest > 0.0 && largest.is_finite()) {
            return None;
        }
        // Eigenvalues ascend: keep the top r.
        let kept: Vec<usize> = (0..m).rev().filter(|&i| e[i] > RELATIVE_FLOOR * largest).collect();
        let r = kept.len();
        if r == 0 || r as f64 > WORTH_IT * k as f64 {
            return None;
        }
        let u = evd.U();
        let ur = Mat::from_fn(m, r, |i, j| u[(i, kept[j])] / e[kept[j]].sqrt());
        let v = c.transpose() * &ur;
        let q = Mat::from_fn(k, r, |i, j| sd[i] * v[(i, j)]);
        let p = Mat::from_fn(k, r, |i, j| if sd[i] > 0.0 { v[(i, j)] / sd[i] } else { 0.0 });
        let scene = Mat::from_fn(m, r, |i, j| u[(i, kept[j])] * e[kept[j]].sqrt());
        let scene32 = Mat::from_fn(m, r, |i, j| scene[(i, j)] as f32);
        Some(SceneSpan { q, p, scene, scene32 })
    }

    /// Fills row i of `out` (r columns) with row `wall_rows[i]` of B_z = W S Q, formed in f32
    /// (W is held in f32; the product of a 16384 x 1024 W by the 1024 x 741 map was 0.47 s of the
    /// real 2-D case in f64, about half that in f32; its rounding, a few 1e-7 of each row's
    /// terms, moved that case's picture by 1.4e-6 of its peak and its level by 7e-6) and
    /// widened to f64 for the Grams, which stay f64.
    pub fn fill_rows_at(&self, op: &Operator<'_>, wall_rows: &[usize], mut out: faer::MatMut<'_, f64>) {
        let (m, r) = (self.scene32.nrows(), self.rank());
        // W^T with one wall row per column: each copied whole from the transport's row.
        let mut wt = Mat::<f32>::zeros(m, wall_rows.len());
        for (i, &n) in wall_rows.iter().enumerate() {
            wt.col_as_slice_mut(i).copy_from_slice(op.transport.row(n));
        }
        let mut z = Mat::<f32>::zeros(wall_rows.len(), r);
        faer::linalg::matmul::matmul(z.as_mut(), faer::Accum::Replace, wt.transpose(), self.scene32.as_ref(), 1.0, faer::Par::rayon(0));
        for j in 0..r {
            for i in 0..wall_rows.len() {
                out[(i, j)] = z[(i, j)] as f64;
            }
        }
    }

    /// Number of reduced unknowns r.
    pub fn rank(&self) -> usize {
        self.q.ncols()
    }

    /// Number of Fourier coefficients K.
    pub fn components(&self) -> usize {
        self.q.nrows()
    }

    /// The Fourier coefficients f = Q z of reduced unknowns `z` (its first r values).
    pub fn lift(&self, z: &[f64]) -> Vec<f64> {
        let (k, r) = (self.components(), self.rank());
        let mut f = vec![0.0; k];
        for (j, &zj) in z.iter().take(r).enumerate() {
            if zj != 0.0 {
                f.iter_mut().zip(self.q.col(j).iter()).for_each(|(v, q)| *v += q * zj);
            }
        }
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::basis::tests::sphere_rig;
    use crate::basis::Operator;

    #[test]
    fn the_reduced_rows_lift_back_to_the_fourier_rows() {
        let (t, b) = sphere_rig([8.0, 6.0], [14, 12], "[0, 0]", 120);
        let op = Operator::new(&t, &b);
        let span = SceneSpan::of(&op, &b.column_variances()).expect("a 2-D basis reduces");
        // 120 components on the padded grid of the 7 x 5 scene: at most 35 reduced unknowns.
        assert!(span.rank() <= t.scene.len() && span.rank() < span.components(), "r = {}", span.rank());
        let mut rows = Mat::<f64>::zeros(op.rows(), op.cols());
        op.fill_rows(0, rows.as_mut());
        let lifted = (&rows * &span.q) * span.p.transpose();
        let scale = (0..rows.nrows()).flat_map(|i| (0..rows.ncols()).map(move |j| (i, j))).map(|(i, j)| rows[(i, j)].abs()).fold(0.0, f64::max);
        let err = (0..rows.nrows()).flat_map(|i| (0..rows.ncols()).map(move |j| (i, j))).map(|(i, j)| (rows[(i, j)] - lifted[(i, j)]).abs()).fold(0.0, f64::max);
        assert!(err <= 1e-4 * scale, "B - B Q P^T: {err:.2e} of {scale:.2e}");
        // The rows formed from the transport without an FFT are B Q.
        let all: Vec<usize> = (0..op.rows()).collect();
        let mut direct = Mat::<f64>::zeros(op.rows(), span.rank());
        span.fill_rows_at(&op, &all, direct.as_mut());
        let bq = &rows * &span.q;
        let d = (0..bq.nrows()).flat_map(|i| (0..bq.ncols()).map(move |j| (i, j))).map(|(i, j)| (bq[(i, j)] - direct[(i, j)]).abs()).fold(0.0, f64::max);
        // Formed in f32 (sums over 35 scene cells): within a few f32 roundings (6e-8) of the
        // reduced rows' largest entry.
        let scale_z = (0..bq.nrows()).flat_map(|i| (0..bq.ncols()).map(move |j| (i, j))).map(|(i, j)| bq[(i, j)].abs()).fold(0.0, f64::max);
        assert!(d <= 1e-6 * scale_z, "W S Q - B Q: {d:.2e} of {scale_z:.2e}");
        // Q^T P = V^T V = I.
        let i = span.q.transpose() * &span.p;
        for a in 0..span.rank() {
            for b in 0..span.rank() {
                assert!((i[(a, b)] - if a == b { 1.0 } else { 0.0 }).abs() < 1e-6, "({a}, {b}) {}", i[(a, b)]);
            }
        }
    }

    #[test]
    fn a_basis_with_angular_frequencies_does_not_reduce() {
        let (t, b) = sphere_rig([8.0, 6.0], [14, 12], "[0, 0.5]", 120);
        let op = Operator::new(&t, &b);
        assert!(SceneSpan::of(&op, &b.column_variances()).is_none());
    }
}

//! The exact change of unknowns of a scene at one depth on the scene plane (2-D): the data see
//! the K Fourier coefficients only through the scene cells' values.
//!
//! With every wall frequency zero the light field does not depend on the wall position,
//! l(x, u) = (C g)(x) with C = S D^1/2 (S: the M x K synthesis at the scene cells, D the prior
//! variances, g the standardised coefficients), so B_std = W C and the data depend on g only
//! through its projection on the row space of C. A pivoted Cholesky factor of the scene's prior
//! covariance, P C C^T P^T = L L^T (L: M x r, cut where the next pivot falls below the floor),
//! gives that row space's orthonormal basis V = C_I^T L_1^-T (I the r pivot cells, L_1 their
//! block of L); z = V^T g ~ N(0, I_r) carries the same posterior over the scene as g does (the
//! other directions of g keep their prior and no view sees them). On a padded scene grid K is
//! typically twice the M scene cells and the prior variance of C C^T decays fast, so
//! r < M < K: every factorisation of a noise-level search (block cross-validation takes
//! hundreds) costs (r / K)^3 of the Fourier one. (The span was an eigendecomposition of C C^T
//! until session 26: on the real 2-D case the noise levels moved by 2e-7 and the picture's
//! score by 5e-13, r 741 -> 746, its cost 0.25 -> 0.06 s; C C^T itself is now read off the
//! kept spectrum, 0.1 s -> 0.02 s.)

use faer::linalg::matmul::triangular::BlockStructure;
use faer::Mat;

use super::Operator;

/// The span's pivoted Cholesky factor of C C^T stops at the first pivot (the largest variance
/// left unexplained) below this fraction of C C^T's largest eigenvalue: every direction left
/// out has a prior variance under M times it (the trace of what is left), a standard deviation
/// under 3e-4 of the largest at M = 1000 (invisible at any noise level a photo has).
pub const RELATIVE_FLOOR: f64 = 1e-10;

/// The reduction is used only when it keeps at most this fraction of the columns (below that
/// it saves less than half the cost of a factorisation).
pub const WORTH_IT: f64 = 0.8;

/// Columns of the span's factor taken at a time by `SceneSpan::fill_rows_at`.
const SPAN_COLUMN_BLOCK: usize = 128;

/// The scene span of a 2-D basis: f = Q z (K x r) maps the reduced unknowns to Fourier
/// coefficients and B = B_z P^T (P: K x r) lifts anything formed in them back.
pub struct SceneSpan {
    /// D^1/2 V: B_z = B Q.
    pub q: Mat<f64>,
    /// The prior standard deviations D^1/2 (K), which turn Q into P (`SceneSpan::p`).
    sd: Vec<f64>,
    /// S Q = C V (M x r; the pivoted factor's rows put back in cell order): the scene each
    /// reduced unknown stands for, so that a
    /// row of B_z is the transport's row W(., u) times it (no FFT).
    pub scene: Mat<f64>,
    /// The map the rows are formed with (`fill_rows_at`), in f32.
    rows_map: RowsMap,
}

/// `SceneSpan::scene` rounded to f32 for the rows, in the order that makes them cheaper.
enum RowsMap {
    /// In cell order (W's rows copied as they are, one dense product): where r <= M / 2 the
    /// pivot order would save at most a quarter of the product, less than its gather costs
    /// (the real case's coarse pose search, r = K = 100 of 1044 cells: 11.7 -> 12.1 s).
    Cells(Mat<f32>),
    /// The pivoted factor L itself (M x r, rows in pivot order: lower trapezoidal) and the
    /// scene cell of each of its rows.
    Pivoted { factor: Mat<f32>, pivots: Vec<usize> },
}

impl SceneSpan {
    /// The span of `op`'s basis with prior `variances` (one per column), or None where it does
    /// not apply (not a single depth on the scene plane) or would not pay
    /// (r > WORTH_IT K).
    pub fn of(op: &Operator<'_>, variances: &[f64]) -> Option<SceneSpan> {
        SceneSpan::of_basis(op.basis, &op.transport.scene, variances, WORTH_IT)
    }

    /// [`SceneSpan::of`] from the basis and the scene grid alone (the span does not depend on
    /// the transport: a pose fit forms it once for every pose it scores), kept where its rank r
    /// is at most `worth_it` K (`WORTH_IT` where only the factorisations' size counts; 1 where
    /// the rows' cost does too, which the span forms by one product instead of an FFT per wall
    /// row, so that it pays even where it keeps every component).
    pub fn of_basis(basis: &crate::prior::Basis, scene: &crate::rig::Grid, variances: &[f64], worth_it: f64) -> Option<SceneSpan> {
        let k = variances.len();
        if !basis.on_scene_plane() || k != basis.n_real || k < 8 {
            return None;
        }
        let sd: Vec<f64> = variances.iter().map(|v| v.max(0.0).sqrt()).collect();
        // C C^T, the scene's prior covariance (its lower triangle: all the factor reads), read
        // off the spectrum; where that does not apply, formed from C (as C^T, every cell's).
        let sigma = stationary_covariance(basis, scene, variances).unwrap_or_else(|| {
            let cells: Vec<usize> = (0..scene.len()).collect();
            let ct = scaled_synthesis_at(basis, scene, &cells, &sd);
            let mut sigma = Mat::<f64>::zeros(ct.ncols(), ct.ncols());
            faer::linalg::matmul::triangular::matmul(sigma.as_mut(), BlockStructure::TriangularLower, faer::Accum::Replace, ct.transpose(), BlockStructure::Rectangular, ct.as_ref(), BlockStructure::Rectangular, 1.0, faer::Par::rayon(0));
            sigma
        });
        let (l, cells) = pivoted_factor(sigma)?;
        let (m, r) = (l.nrows(), l.ncols());
        if r == 0 || r as f64 > worth_it * k as f64 {
            return None;
        }
        // V = C_I^T L_1^-T (K x r), I the pivot cells and L_1 their r x r block of the factor:
        // V^T V = L_1^-1 C_I C_I^T L_1^-T = I, and C V = Sigma_(:, I) L_1^-T = L. Solved as
        // L_1 V^T = C_I on V's transposed view (V is formed column by column, a pivot cell each).
        let mut v = scaled_synthesis_at(basis, scene, &cells[..r], &sd);
        faer::linalg::triangular_solve::solve_lower_triangular_in_place(l.as_ref().subrows(0, r), v.as_mut().transpose_mut(), faer::Par::rayon(0));
        let mut q = Mat::<f64>::zeros(k, r);
        for j in 0..r {
            q.col_as_slice_mut(j).iter_mut().zip(v.col_as_slice(j)).zip(&sd).for_each(|((qi, vi), si)| *qi = si * vi);
        }
        let mut scene = Mat::<f64>::zeros(m, r);
        for (i, &cell) in cells.iter().enumerate() {
            for j in 0..r.min(i + 1) {
                scene[(cell, j)] = l[(i, j)];
            }
        }
        let rows_map = if 2 * r > m {
            RowsMap::Pivoted { factor: Mat::from_fn(m, r, |i, j| l[(i, j)] as f32), pivots: cells }
        } else {
            RowsMap::Cells(Mat::from_fn(m, r, |i, j| scene[(i, j)] as f32))
        };
        Some(SceneSpan { q, sd, scene, rows_map })
    }

    /// Fills row i of `out` (r columns) with row `wall_rows[i]` of B_z = W S Q, formed in f32
    /// (W is held in f32; the product of a 16384 x 1024 W by the 1024 x 741 map was 0.47 s of the
    /// real 2-D case in f64, about half that in f32; its rounding, a few 1e-7 of each row's
    /// terms, moved that case's picture by 1.4e-6 of its peak and its level by 7e-6) and
    /// widened to f64 for the Grams, which stay f64.
    ///
    /// S Q is the pivoted factor L with its rows put back in cell order, so with W's columns
    /// taken in pivot order the product is W L, and L is lower trapezoidal: its column j is
    /// zero above row j. Taken SPAN_COLUMN_BLOCK columns at a time, each block's product
    /// starts at the block's first row: (2M - r) / 2M of the dense product's multiply-adds
    /// and half a block's triangle more per block (0.70 on the real case, M = 1044 cells,
    /// r = 746; its rows 0.46-0.53 -> 0.31-0.35 s, minima of 15 interleaved, loaded machine).
    /// Where r <= M / 2 the rows are formed in cell order (`RowsMap`).
    pub fn fill_rows_at(&self, op: &Operator<'_>, wall_rows: &[usize], out: faer::MatMut<'_, f64>) {
        self.fill_rows_in_blocks(op, wall_rows, out, SPAN_COLUMN_BLOCK);
    }

    /// [`SceneSpan::fill_rows_at`] with the pivoted product taken `block` columns of L at a time.
    fn fill_rows_in_blocks(&self, op: &Operator<'_>, wall_rows: &[usize], mut out: faer::MatMut<'_, f64>, block: usize) {
        let (m, r) = (self.scene.nrows(), self.rank());
        let par = faer::Par::rayon(0);
        // W^T with one wall row per column (its entries in the map's order).
        let mut wt = Mat::<f32>::zeros(m, wall_rows.len());
        let mut z = Mat::<f32>::zeros(wall_rows.len(), r);
        match &self.rows_map {
            RowsMap::Cells(map) => {
                for (i, &n) in wall_rows.iter().enumerate() {
                    wt.col_as_slice_mut(i).copy_from_slice(op.transport.row(n));
                }
                faer::linalg::matmul::matmul(z.as_mut(), faer::Accum::Replace, wt.transpose(), map.as_ref(), 1.0, par);
            }
            RowsMap::Pivoted { factor, pivots } => {
                for (i, &n) in wall_rows.iter().enumerate() {
                    let row = op.transport.row(n);
                    wt.col_as_slice_mut(i).iter_mut().zip(pivots).for_each(|(w, &cell)| *w = row[cell]);
                }
                // Column block [j0, j0 + b) of L is zero above its row j0: one dense product
                // each, of W's columns from j0 on.
                for j0 in (0..r).step_by(block.max(1)) {
                    let b = block.max(1).min(r - j0);
                    let (w, l) = (wt.as_ref().subrows(j0, m - j0).transpose(), factor.as_ref().submatrix(j0, j0, m - j0, b));
                    faer::linalg::matmul::matmul(z.as_mut().subcols_mut(j0, b), faer::Accum::Replace, w, l, 1.0, par);
                }
            }
        }
        for j in 0..r {
            for i in 0..wall_rows.len() {
                out[(i, j)] = z[(i, j)] as f64;
            }
        }
    }

    /// P = D^-1/2 V (K x r): B = B_z P^T lifts what is formed in the reduced unknowns back
    /// to the Fourier coefficients (formed on demand from Q: only a lift of the whole system
    /// needs it). A component of zero prior variance gets a zero row.
    pub fn p(&self) -> Mat<f64> {
        let mut p = self.q.clone();
        for j in 0..p.ncols() {
            p.col_as_slice_mut(j).iter_mut().zip(&self.sd).for_each(|(x, s)| *x = if *s > 0.0 { *x / s / s } else { 0.0 });
        }
        p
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

/// The scene's prior covariance C C^T (lower triangle) from the kept spectrum: on the padded
/// grid each frequency's cosine and sine of equal variance v add to v cos(2 pi f . (x_i - x_j)),
/// so entry (i, j) depends on the cells' offset alone and is read from a table of every offset
/// (M^2 lookups, where the product is M^2 K / 2 multiply-adds). None where a frequency's cosine
/// and sine have different variances (no longer a function of the offset).
fn stationary_covariance(basis: &crate::prior::Basis, scene: &crate::rig::Grid, variances: &[f64]) -> Option<Mat<f64>> {
    let [px, py] = basis.scene_pad;
    let (nx, ny) = (scene.nx, scene.ny);
    // Per frequency its variance, and the cos / sin of its phase at every offset along x
    // (-(nx - 1) ..= nx - 1, shifted by nx - 1) and y (0 ..= ny - 1).
    let offsets = basis.column_offsets();
    let f = basis.freqs.len();
    let (wx, wy) = (2 * nx - 1, ny);
    let mut ax = Mat::<f64>::zeros(wx, 2 * f);
    let mut by = Mat::<f64>::zeros(2 * f, wy);
    for (q, fr) in basis.freqs.iter().enumerate() {
        let v = variances[offsets[q]].max(0.0);
        // Only the DC term comes without its sine (its cosine is 1 at every cell).
        if (fr.with_sin && variances[offsets[q] + 1].max(0.0) != v) || (!fr.with_sin && (fr.kx, fr.ky) != (0, 0)) {
            return None;
        }
        for d in 0..wx {
            let t = std::f64::consts::TAU * fr.kx as f64 * (d as f64 - (nx - 1) as f64) / px as f64;
            ax[(d, 2 * q)] = v * t.cos();
            ax[(d, 2 * q + 1)] = -v * t.sin();
        }
        for d in 0..wy {
            let t = std::f64::consts::TAU * fr.ky as f64 * d as f64 / py as f64;
            by[(2 * q, d)] = t.cos();
            by[(2 * q + 1, d)] = t.sin();
        }
    }
    // table[(dx + nx - 1, dy)] = sum_f v cos(a_x + a_y) = sum_f v (cos a_x cos a_y - sin a_x sin a_y).
    let table = &ax * &by;
    let m = nx * ny;
    let mut sigma = Mat::<f64>::zeros(m, m);
    for b in 0..m {
        let (ib, jb) = (b % nx, b / nx);
        let col = &mut sigma.col_as_slice_mut(b)[b..];
        // c(d) = c(-d): the y offset is made non-negative (ja >= jb here, as a >= b). Cell a =
        // ia + nx ja runs from b: the rest of row jb, then every later row whole.
        for (a, entry) in (b..m).zip(col.iter_mut()) {
            let (ia, ja) = (a % nx, a / nx);
            *entry = table.col_as_slice(ja - jb)[ia + nx - 1 - ib];
        }
    }
    Some(sigma)
}

/// C^T at the scene cells `cells` (K x cells.len(): column j is row cells[j] of C = S D^1/2,
/// the Fourier components' values at that cell times their prior standard deviations `sd`),
/// for a basis on the scene plane (every wall phase 1): `Operator::view_matrix(0)`'s rows to
/// rounding (the phase here from the signed frequency, there from its bin on the padded grid).
///
/// The phase is separable, e^(i 2 pi (kx x / Px + ky y / Py)) = e_x(kx, x) e_y(ky, y): each
/// axis's factors are tabulated once (a few thousand sines and cosines, where every cell's
/// every frequency took 0.76 million on the real case) and each entry is their complex product.
fn scaled_synthesis_at(basis: &crate::prior::Basis, scene: &crate::rig::Grid, cells: &[usize], sd: &[f64]) -> Mat<f64> {
    let (nx, ny) = (scene.nx, scene.ny);
    let [px, py] = basis.scene_pad;
    let offsets = basis.column_offsets();
    // Per axis, the frequencies' range and the table of (cos, sin) at every (frequency, cell index).
    let axis = |ks: &mut dyn Iterator<Item = i32>, n: usize, pad: usize| {
        let (lo, hi) = ks.fold((0, 0), |(lo, hi), k| (lo.min(k), hi.max(k)));
        let table: Vec<(f64, f64)> = (lo..=hi)
            .flat_map(|k| (0..n).map(move |i| std::f64::consts::TAU * k as f64 * i as f64 / pad as f64))
            .map(|t| (t.cos(), t.sin()))
            .collect();
        (lo, table)
    };
    let (lo_x, tx) = axis(&mut basis.freqs.iter().map(|f| f.kx), nx, px);
    let (lo_y, ty) = axis(&mut basis.freqs.iter().map(|f| f.ky), ny, py);
    let mut out = Mat::<f64>::zeros(basis.n_real, cells.len());
    for (j, &cell) in cells.iter().enumerate() {
        let (ix, iy) = (cell % nx, cell / nx);
        let col = out.col_as_slice_mut(j);
        for (f, &o) in basis.freqs.iter().zip(&offsets) {
            let (cx, sx) = tx[(f.kx - lo_x) as usize * nx + ix];
            let (cy, sy) = ty[(f.ky - lo_y) as usize * ny + iy];
            col[o] = (cx * cy - sx * sy) * sd[o];
            if f.with_sin {
                col[o + 1] = (sx * cy + cx * sy) * sd[o + 1];
            }
        }
    }
    out
}

/// The pivoted Cholesky factor of the covariance `sigma` (its lower triangle) cut where the
/// next pivot falls below RELATIVE_FLOOR of the largest eigenvalue: L (M x r, rows in pivot
/// order, lower trapezoidal) with P Sigma P^T ~ L L^T, and the cell of each row. Every
/// direction left out has a prior variance under the floor times M (the trace of the rest);
/// the leading r x r block is the exact factor of the pivot cells' covariance. None where the
/// covariance is zero, not finite or not positive semi-definite.
fn pivoted_factor(mut sigma: Mat<f64>) -> Option<(Mat<f64>, Vec<usize>)> {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::cholesky::llt_pivoting::factor;
    let m = sigma.nrows();
    // The power iteration's estimate is a lower bound; the largest variance bounds it too.
    let largest = largest_eigenvalue(sigma.as_ref()).max((0..m).map(|i| sigma[(i, i)]).fold(0.0, f64::max));
    if !(largest > 0.0 && largest.is_finite()) {
        return None;
    }
    let par = faer::Par::rayon(0);
    let (mut perm, mut perm_inv) = (vec![0usize; m], vec![0usize; m]);
    let mut buf = MemBuffer::new(factor::cholesky_in_place_scratch::<usize, f64>(m, par, Default::default()));
    let (info, _) = factor::cholesky_in_place(sigma.as_mut(), &mut perm, &mut perm_inv, par, MemStack::new(&mut buf), Default::default()).ok()?;
    // Pivots descend: the factor's diagonal squared is each step's largest remaining variance.
    let r = (0..info.rank).take_while(|&j| sigma[(j, j)] * sigma[(j, j)] > RELATIVE_FLOOR * largest).count();
    let l = Mat::from_fn(m, r, |i, j| if i >= j { sigma[(i, j)] } else { 0.0 });
    Some((l, perm))
}

/// The largest eigenvalue of the symmetric positive semi-definite matrix whose lower triangle
/// is `a`, from below (power iteration from the all-ones vector, stopped at a relative change
/// of 1e-3: a covariance of positively correlated cells has its leading eigenvector close to
/// it; a start orthogonal to it would return a smaller eigenvalue, which the caller bounds by
/// the largest diagonal entry).
fn largest_eigenvalue(a: faer::MatRef<'_, f64>) -> f64 {
    let m = a.nrows();
    let full = Mat::from_fn(m, m, |i, j| if i >= j { a[(i, j)] } else { a[(j, i)] });
    let mut x = Mat::<f64>::from_fn(m, 1, |_, _| 1.0 / (m as f64).sqrt());
    let mut lambda = 0.0;
    for _ in 0..30 {
        let y = &full * &x;
        let norm = y.norm_l2();
        if !(norm > 0.0 && norm.is_finite()) {
            return norm;
        }
        let converged = (norm - lambda).abs() <= 1e-3 * norm;
        lambda = norm;
        x = y * faer::Scale(1.0 / norm);
        if converged {
            break;
        }
    }
    lambda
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
        let lifted = (&rows * &span.q) * span.p().transpose();
        let scale = (0..rows.nrows()).flat_map(|i| (0..rows.ncols()).map(move |j| (i, j))).map(|(i, j)| rows[(i, j)].abs()).fold(0.0, f64::max);
        let err = (0..rows.nrows()).flat_map(|i| (0..rows.ncols()).map(move |j| (i, j))).map(|(i, j)| (rows[(i, j)] - lifted[(i, j)]).abs()).fold(0.0, f64::max);
        assert!(err <= 1e-4 * scale, "B - B Q P^T: {err:.2e} of {scale:.2e}");
        // The rows formed from the transport without an FFT are B Q: in pivot order here (r
        // above half the 35 cells), in cell order for a span of 12 components.
        assert!(matches!(span.rows_map, RowsMap::Pivoted { .. }), "r = {}", span.rank());
        let (t12, b12) = sphere_rig([8.0, 6.0], [14, 12], "[0, 0]", 12);
        let op12 = Operator::new(&t12, &b12);
        let span12 = SceneSpan::of_basis(&b12, &t12.scene, &b12.column_variances(), 1.0).expect("a 2-D basis reduces");
        assert!(matches!(span12.rows_map, RowsMap::Cells(_)), "r = {}", span12.rank());
        for (op, span) in [(&op, &span), (&op12, &span12)] {
            let mut rows = Mat::<f64>::zeros(op.rows(), op.cols());
            op.fill_rows(0, rows.as_mut());
            // Some rows, out of order (as a fold's are).
            let some: Vec<usize> = (0..op.rows()).rev().step_by(3).collect();
            let bq = &rows * &span.q;
            let scale_z = (0..bq.nrows()).flat_map(|i| (0..bq.ncols()).map(move |j| (i, j))).map(|(i, j)| bq[(i, j)].abs()).fold(0.0, f64::max);
            // The pivoted product by the default block (one, at this r) and by blocks of 4 and
            // 7 columns (several, the last one short).
            for block in [SPAN_COLUMN_BLOCK, 4, 7] {
                let mut direct = Mat::<f64>::zeros(some.len(), span.rank());
                span.fill_rows_in_blocks(op, &some, direct.as_mut(), block);
                let d = some.iter().enumerate().flat_map(|(i, &n)| (0..bq.ncols()).map(move |j| (i, n, j))).map(|(i, n, j)| (bq[(n, j)] - direct[(i, j)]).abs()).fold(0.0, f64::max);
                // Formed in f32 (sums over 35 scene cells): within a few f32 roundings (6e-8)
                // of the reduced rows' largest entry.
                assert!(d <= 1e-6 * scale_z, "r = {}, blocks of {block}: W S Q - B Q: {d:.2e} of {scale_z:.2e}", span.rank());
            }
        }
        // Q^T P = V^T V = I.
        let i = span.q.transpose() * span.p();
        for a in 0..span.rank() {
            for b in 0..span.rank() {
                assert!((i[(a, b)] - if a == b { 1.0 } else { 0.0 }).abs() < 1e-6, "({a}, {b}) {}", i[(a, b)]);
            }
        }
    }

    #[test]
    fn the_covariance_from_the_spectrum_is_c_c_transpose() {
        // A scene of 7 x 5 cells on its padded grid, 120 components (DC, and pairs).
        let (t, b) = sphere_rig([8.0, 6.0], [14, 12], "[0, 0]", 120);
        let op = Operator::new(&t, &b);
        let variances = b.column_variances();
        let mut c = op.view_matrix(0);
        for (j, v) in variances.iter().enumerate() {
            c.col_mut(j).iter_mut().for_each(|x| *x *= v.sqrt());
        }
        let direct = &c * c.transpose();
        let table = stationary_covariance(&b, &t.scene, &variances).expect("cosine and sine share a variance");
        let m = t.scene.len();
        let scale = (0..m).map(|i| direct[(i, i)]).fold(0.0, f64::max);
        for j in 0..m {
            for i in j..m {
                assert!((table[(i, j)] - direct[(i, j)]).abs() <= 1e-12 * scale, "({i}, {j}): {} vs {}", table[(i, j)], direct[(i, j)]);
            }
        }
        // The synthesis at chosen cells is C's rows there, transposed.
        let sd: Vec<f64> = variances.iter().map(|v| v.sqrt()).collect();
        let cells = [0, 5, 17, m - 1];
        let at = scaled_synthesis_at(&b, &t.scene, &cells, &sd);
        for (j, &cell) in cells.iter().enumerate() {
            for i in 0..op.cols() {
                assert!((at[(i, j)] - c[(cell, i)]).abs() <= 1e-12 * scale.sqrt(), "cell {cell}, column {i}");
            }
        }
        // A pair with unequal variances is no longer a function of the offset: refused.
        let mut uneven = variances.clone();
        uneven[2] *= 2.0;
        assert!(stationary_covariance(&b, &t.scene, &uneven).is_none());
    }

    #[test]
    fn the_span_formed_from_c_where_the_spectrum_does_not_give_the_covariance() {
        // A pair with unequal variances: C C^T is formed from C. The span still holds
        // Q^T P = I and S Q = the scene map.
        let (t, b) = sphere_rig([8.0, 6.0], [14, 12], "[0, 0]", 120);
        let op = Operator::new(&t, &b);
        let mut variances = b.column_variances();
        variances[2] *= 2.0;
        assert!(stationary_covariance(&b, &t.scene, &variances).is_none());
        let span = SceneSpan::of(&op, &variances).expect("a 2-D basis reduces");
        let i = span.q.transpose() * span.p();
        for a in 0..span.rank() {
            for c in 0..span.rank() {
                assert!((i[(a, c)] - if a == c { 1.0 } else { 0.0 }).abs() < 1e-6, "({a}, {c}) {}", i[(a, c)]);
            }
        }
        let sq = op.view_matrix(0) * &span.q;
        let scale = (0..sq.nrows()).map(|m| span.scene[(m, 0)].abs()).fold(0.0, f64::max);
        for m in 0..sq.nrows() {
            for j in 0..span.rank() {
                assert!((sq[(m, j)] - span.scene[(m, j)]).abs() <= 1e-9 * scale, "cell {m}, unknown {j}: {} vs {}", sq[(m, j)], span.scene[(m, j)]);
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

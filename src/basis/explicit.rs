//! B held explicitly in single precision, built once through the FFT structure (one scene FFT
//! per wall cell, two wall cells per complex FFT): what the iterative solve multiplies by twice
//! per iteration, and what a re-solve of a new capture with the same calibration reuses.
//!
//! Stored as B^T (K x N, column-major: one contiguous row of B per wall cell), 4 N K bytes.
//! Single precision is enough for the products: the iterative solve stops at relative residuals
//! of 1e-3 to 1e-5, far above f32's 6e-8 unit round-off times sqrt(K).

use faer::{Accum, Mat, MatRef, Par};
use rayon::prelude::*;

use super::kernel::{self, Pass};
use super::Operator;

/// B (N x K) as f32, rows contiguous.
pub struct ExplicitB {
    rows: usize,
    cols: usize,
    /// Row n of B at data[n * cols..(n + 1) * cols].
    data: Vec<f32>,
}

impl ExplicitB {
    /// Builds B from the FFT-structured operator (parallel over wall cells).
    pub fn build(op: &Operator<'_>) -> ExplicitB {
        let (rows, cols) = (op.rows(), op.cols());
        let mut data = vec![0f32; rows * cols];
        // Two rows per task: one complex FFT serves both (their weights are real).
        data.par_chunks_mut(2 * cols).enumerate().for_each_init(
            || op.row_workspace(),
            |ws, (pair, chunk)| {
                let n = 2 * pair;
                let (a, b) = chunk.split_at_mut(cols.min(chunk.len()));
                let second = if b.is_empty() { None } else { Some((n + 1, b)) };
                op.rows_into(n, a, second, ws);
            },
        );
        ExplicitB { rows, cols, data }
    }

    /// Bytes B would take for N rows and K columns.
    pub fn bytes_for(rows: usize, cols: usize) -> u128 {
        4 * rows as u128 * cols as u128
    }

    /// Number of rows N.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns K.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// B^T as a K x N view.
    pub fn transposed(&self) -> MatRef<'_, f32> {
        MatRef::from_column_major_slice(&self.data, self.cols, self.rows)
    }

    /// x (K x C) channel-major, as the kernel takes it.
    fn channel_major(x: MatRef<'_, f32>) -> Vec<f32> {
        (0..x.ncols()).flat_map(|c| (0..x.nrows()).map(move |i| x[(i, c)])).collect()
    }

    /// out (N x C) = B x (x: K x C).
    pub fn apply(&self, x: MatRef<'_, f32>, mut out: faer::MatMut<'_, f32>) {
        let c = x.ncols();
        let mut t = vec![0f32; self.rows * c];
        kernel::pass(&self.data, self.cols, c, &Self::channel_major(x), &mut t, Pass::Forward);
        out.copy_from(MatRef::from_row_major_slice(&t, self.rows, c));
    }

    /// out (K x C) = B^T y (y: N x C).
    pub fn apply_adjoint(&self, y: MatRef<'_, f32>, mut out: faer::MatMut<'_, f32>) {
        let c = y.ncols();
        let mut t: Vec<f32> = (0..self.rows).flat_map(|n| (0..c).map(move |ch| y[(n, ch)])).collect();
        let acc = kernel::pass(&self.data, self.cols, c, &[], &mut t, Pass::Adjoint);
        out.copy_from(MatRef::from_column_major_slice(&acc, self.cols, c));
    }

    /// B^T (B x) (K x C) in one pass over B: each group of rows is multiplied by x and its
    /// transpose applied while the rows are still in cache (half the memory traffic of two
    /// separate products). Also returns B x (N x C), the fitted observation.
    pub fn apply_normal(&self, x: MatRef<'_, f32>) -> (Mat<f32>, Mat<f32>) {
        let c = x.ncols();
        let mut t = vec![0f32; self.rows * c];
        let acc = kernel::pass(&self.data, self.cols, c, &Self::channel_major(x), &mut t, Pass::Normal);
        (MatRef::from_column_major_slice(&acc, self.cols, c).to_owned(), MatRef::from_row_major_slice(&t, self.rows, c).to_owned())
    }

    /// Squared norm of every column of B (the diagonal of B^T B), in f64.
    pub fn column_norms_squared(&self) -> Vec<f64> {
        self.data
            .par_chunks(self.cols)
            .fold(|| vec![0.0f64; self.cols], |mut acc, row| {
                acc.iter_mut().zip(row).for_each(|(a, &b)| *a += (b as f64) * (b as f64));
                acc
            })
            .reduce(|| vec![0.0; self.cols], |mut a, b| {
                a.iter_mut().zip(&b).for_each(|(a, b)| *a += b);
                a
            })
    }

    /// B_k^T B_k of the leading `k` columns, in f64 (formed in f32); only its lower triangle is
    /// formed (the upper one is zero and never read).
    pub fn leading_gram(&self, k: usize) -> Mat<f64> {
        use faer::linalg::matmul::triangular::{matmul as tri_matmul, BlockStructure};
        let k = k.min(self.cols);
        let bt = self.transposed().subrows(0, k);
        let mut btb32 = Mat::<f32>::zeros(k, k);
        tri_matmul(btb32.as_mut(), BlockStructure::TriangularLower, Accum::Replace, bt, BlockStructure::Rectangular, bt.transpose(), BlockStructure::Rectangular, 1.0, Par::rayon(0));
        Mat::from_fn(k, k, |i, j| btb32[(i, j)] as f64)
    }

    /// B_k^T y of the leading `k` columns per channel (K x C), accumulated in f64.
    pub fn leading_bty(&self, k: usize, channels: &[Vec<f64>]) -> Mat<f64> {
        let k = k.min(self.cols);
        let c = channels.len();
        let acc = self
            .data
            .par_chunks(self.cols)
            .enumerate()
            .fold(|| vec![0.0f64; k * c], |mut acc, (n, row)| {
                for (ch, y) in channels.iter().enumerate() {
                    let yn = y[n];
                    acc[ch * k..(ch + 1) * k].iter_mut().zip(&row[..k]).for_each(|(a, &b)| *a += b as f64 * yn);
                }
                acc
            })
            .reduce(|| vec![0.0; k * c], |mut a, b| {
                a.iter_mut().zip(&b).for_each(|(a, b)| *a += b);
                a
            });
        Mat::from_fn(k, c, |i, ch| acc[ch * k + i])
    }
}

//! The normal equations of B (B^T B, B^T y, y^T y), formed block by block over the wall's rows:
//! of the whole wall and of each cross-validation fold, in the Fourier coefficients or in a 2-D
//! scene's span, beside the background's nuisance columns.

use faer::linalg::matmul::triangular::BlockStructure;
use faer::{Accum, Mat, Par};

use super::folds::WallFolds;
use crate::basis::reduction::SceneSpan;
use crate::basis::Operator;
use crate::error::{Error, Result};

/// The normal equations of one problem: B^T B, B^T y per channel, y^T y per channel.
#[derive(Clone)]
pub struct Normal {
    /// B^T B (K x K); only the lower triangle is read (normal_equations forms only that).
    pub btb: Mat<f64>,
    /// B^T y (K x C), one column per colour channel.
    pub bty: Mat<f64>,
    /// y_c^T y_c per channel.
    pub yty: Vec<f64>,
    /// Number of observations N (wall cells).
    pub n_obs: usize,
}

impl Normal {
    /// The normal equations of an explicit dense B (N x K) and observations `channels[c][n]`.
    pub fn from_dense(b: faer::MatRef<'_, f64>, channels: &[Vec<f64>]) -> Normal {
        let y = Mat::from_fn(b.nrows(), channels.len(), |n, c| channels[c][n]);
        Normal {
            btb: b.transpose() * b,
            bty: b.transpose() * &y,
            yty: squared_norms(channels),
            n_obs: b.nrows(),
        }
    }
}

/// y_c^T y_c of every channel.
pub fn squared_norms(channels: &[Vec<f64>]) -> Vec<f64> {
    channels.iter().map(|y| y.iter().map(|v| v * v).sum()).collect()
}

/// Rows of B built at a time while forming B^T B.
const ROW_BLOCK: usize = 512;

/// Forms B^T B and B^T y block by block (B itself is never held whole).
/// `channels[c][n]` is the observation of colour channel c at wall cell n.
pub fn normal_equations(op: &Operator<'_>, channels: &[Vec<f64>]) -> Result<Normal> {
    normal_equations_with(op, channels, None, None, None).map(|(normal, _)| normal)
}

/// Walks `rows` of B (extended by the `nuisance` columns) in blocks of ROW_BLOCK: `f` gets each
/// block of B and the matching block of the observations (one column per channel). With a
/// 2-D `span` the blocks are of B_z = B Q, formed from the transport's rows (no FFT).
fn for_each_block(op: &Operator<'_>, span: Option<&SceneSpan>, rows: &[usize], channels: &[Vec<f64>], nuisance: Option<&Mat<f64>>, mut f: impl FnMut(faer::MatRef<'_, f64>, faer::MatRef<'_, f64>)) {
    let unknowns = span.map_or(op.cols(), SceneSpan::rank);
    let k = unknowns + nuisance.map_or(0, |p| p.ncols());
    let mut block = Mat::<f64>::zeros(ROW_BLOCK.min(rows.len()), k);
    let mut yb = Mat::<f64>::zeros(ROW_BLOCK.min(rows.len()), channels.len());
    for chunk in rows.chunks(ROW_BLOCK) {
        let r = chunk.len();
        let mut bb = block.as_mut().subrows_mut(0, r);
        match span {
            Some(sp) => sp.fill_rows_at(op, chunk, bb.as_mut().subcols_mut(0, unknowns)),
            None => op.fill_rows_at(chunk, bb.as_mut().subcols_mut(0, unknowns)),
        }
        if let Some(p) = nuisance {
            for (i, &row) in chunk.iter().enumerate() {
                for e in 0..p.ncols() {
                    bb[(i, unknowns + e)] = p[(row, e)];
                }
            }
        }
        let mut yy = yb.as_mut().subrows_mut(0, r);
        for (ch, y) in channels.iter().enumerate() {
            for (i, &row) in chunk.iter().enumerate() {
                yy[(i, ch)] = y[row];
            }
        }
        f(bb.as_ref(), yy.as_ref());
    }
}

/// `normal_equations` of B extended by unpenalised nuisance columns (N x E, after B's K), and,
/// given folds, each fold's normal equations too (their sum is the whole system's).
///
/// Given the `span` of a 2-D basis, the rows of B are formed in its reduced unknowns
/// (B_z = B Q, then the nuisance columns): what `System::reduction` solves in.
pub fn normal_equations_with(op: &Operator<'_>, channels: &[Vec<f64>], nuisance: Option<&Mat<f64>>, folds: Option<&WallFolds>, span: Option<&SceneSpan>) -> Result<(Normal, Vec<Normal>)> {
    let n = op.rows();
    let k = span.map_or(op.cols(), SceneSpan::rank) + nuisance.map_or(0, |p| p.ncols());
    let c = channels.len();
    let groups: Vec<Vec<usize>> = match folds {
        Some(f) => f.rows(),
        None => vec![(0..n).collect()],
    };
    let mut parts = Vec::with_capacity(groups.len());
    for rows in &groups {
        let mut btb = Mat::<f64>::zeros(k, k);
        let mut bty = Mat::<f64>::zeros(k, c);
        for_each_block(op, span, rows, channels, nuisance, |bb, yy| {
            // B^T B is symmetric: only its lower triangle is formed (half the work).
            faer::linalg::matmul::triangular::matmul(btb.as_mut(), BlockStructure::TriangularLower, Accum::Add, bb.transpose(), BlockStructure::Rectangular, bb, BlockStructure::Rectangular, 1.0, Par::rayon(0));
            faer::linalg::matmul::matmul(bty.as_mut(), Accum::Add, bb.transpose(), yy, 1.0, Par::rayon(0));
        });
        let yty = channels.iter().map(|y| rows.iter().map(|&r| y[r] * y[r]).sum()).collect();
        parts.push(Normal { btb, bty, yty, n_obs: rows.len() });
    }
    let mut whole = if parts.len() == 1 { parts.pop().expect("one part") } else {
        let mut w = Normal { btb: Mat::zeros(k, k), bty: Mat::zeros(k, c), yty: vec![0.0; c], n_obs: 0 };
        for p in &parts {
            for j in 0..k {
                for i in j..k {
                    w.btb[(i, j)] += p.btb[(i, j)];
                }
                for ch in 0..c {
                    w.bty[(j, ch)] += p.bty[(j, ch)];
                }
            }
            w.yty.iter_mut().zip(&p.yty).for_each(|(a, b)| *a += b);
            w.n_obs += p.n_obs;
        }
        w
    };
    whole.yty = squared_norms(channels);
    if !(0..k).all(|i| (0..k).all(|j| whole.btb[(i, j)].is_finite())) {
        return Err(Error::numerical("basis", "B^T B has non-finite entries (check the observation and the rig)"));
    }
    Ok((whole, parts))
}

/// B^T y (B extended by the `nuisance` columns) of every channel: (K + E) x C; B_z^T y
/// ((r + E) x C) given a 2-D `span`.
pub fn adjoint_with(op: &Operator<'_>, channels: &[Vec<f64>], nuisance: Option<&Mat<f64>>, span: Option<&SceneSpan>) -> Mat<f64> {
    let k = span.map_or(op.cols(), SceneSpan::rank) + nuisance.map_or(0, |p| p.ncols());
    let mut bty = Mat::<f64>::zeros(k, channels.len());
    let rows: Vec<usize> = (0..op.rows()).collect();
    for_each_block(op, span, &rows, channels, nuisance, |bb, yy| {
        faer::linalg::matmul::matmul(bty.as_mut(), Accum::Add, bb.transpose(), yy, 1.0, Par::rayon(0));
    });
    bty
}

//! The factored B's products for many columns at once (a batch of captures re-solved
//! together): along each line, the pairs' M_p = G(b_p, .) e^{2 pi i f_p t} are formed a chunk
//! of pairs at a time and multiplied with the line's values of every column as one matrix
//! product (faer, f32), so a column costs a share of a GEMM instead of a pass of the vector
//! kernels (`factored_kernels`), which form M again for every three columns.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatMut, MatRef, Par};
use rayon::prelude::*;

use super::{FactoredB, Pass};

/// Pairs per chunk of M (2 x 128 rows of a line's cells: a few hundred kB, in cache).
const CHUNK: usize = 128;

/// Columns from which the products take the matrix-product pass (measured at the paper's
/// scale, AVX2: 24 columns 0.105 s an adjoint against 0.20 s for the vector kernels three
/// columns at a time; at 3 columns the vector kernels' 0.020 s beat its 0.040 s).
pub(super) const WIDE: usize = 6;

/// One line's scratch: the folded coefficients of every pair (complex, per column), their f32
/// right-hand side, a chunk of M and the adjoint's sums of every pair.
struct WideScratch {
    zp: Vec<[f64; 2]>,
    rhs: Mat<f32>,
    m: Vec<f32>,
    prod: Mat<f32>,
    s: Vec<[f64; 2]>,
}

impl FactoredB {
    /// A pass over the lines for all `c` columns of `t` (N x c, line order, values of a cell
    /// contiguous) at once; returns w per column and frequency (pair order) for Adjoint and
    /// Normal, as `pass_all` does.
    pub(super) fn pass_wide(&self, x: Option<MatRef<'_, f32>>, t: &mut [f32], c: usize, which: Pass) -> Vec<Vec<[f64; 2]>> {
        let (nx, nf, np) = (self.nl, self.offsets.len(), self.pair_bin.len());
        // z_k = a_k - i b_k per column, frequencies in pair order: [s * c + ch].
        let z: Vec<[f64; 2]> = match x {
            Some(x) => self
                .by_pair
                .iter()
                .flat_map(|&k| {
                    let (k, o) = (k as usize, self.offsets[k as usize]);
                    (0..c).map(move |ch| [x[(o, ch)] as f64, if self.with_sin[k] { -(x[(o + 1, ch)] as f64) } else { 0.0 }])
                })
                .collect(),
            None => Vec::new(),
        };
        let want_w = which != Pass::Forward;
        let zeros = || if want_w { vec![[0.0f64; 2]; nf * c] } else { Vec::new() };
        let scratch = || WideScratch { zp: vec![[0.0; 2]; np * c], rhs: Mat::zeros(2 * CHUNK, c), m: vec![0.0; 2 * CHUNK * self.nlp], prod: Mat::zeros(2 * CHUNK, c), s: vec![[0.0; 2]; np * c] };
        // Each job of the fold holds its own w (nf x c complex): a few jobs per thread bound
        // that memory (77 MB a job at 4x with 32 frames of 3 channels).
        let lines_per_job = (t.len() / (nx * c).max(1)).div_ceil(4 * rayon::current_num_threads()).max(1);
        let w = t
            .par_chunks_mut(nx * c)
            .enumerate()
            .with_min_len(lines_per_job)
            .fold(
                || (scratch(), zeros()),
                |(mut ws, mut w), (j, t_row)| {
                    self.line_wide(j, &z, t_row, c, which, &mut ws, &mut w);
                    (ws, w)
                },
            )
            .map(|(_, w)| w)
            .reduce(zeros, |mut a, b| {
                if a.is_empty() {
                    return b;
                }
                a.iter_mut().zip(&b).for_each(|(a, b)| {
                    a[0] += b[0];
                    a[1] += b[1];
                });
                a
            });
        if !want_w {
            return vec![Vec::new(); c];
        }
        (0..c).map(|ch| (0..nf).map(|s| w[s * c + ch]).collect()).collect()
    }

    /// M of pairs p0..p0 + len along line j into `m` (rows: the chunk's Re parts, then its Im
    /// parts; each row the line's nlp cells), as a (2 len) x nl matrix.
    fn chunk_of_m<'m>(&self, j: usize, p0: usize, len: usize, m: &'m mut [f32]) -> MatRef<'m, f32> {
        let nlp = self.nlp;
        let tab = self.tables(j);
        let (re, im) = m[..2 * len * nlp].split_at_mut(len * nlp);
        for (r, (mr, mi)) in re.chunks_exact_mut(nlp).zip(im.chunks_exact_mut(nlp)).enumerate() {
            super::kernels::form_m(tab.pair(self.pair_bin[p0 + r], self.pair_fa[p0 + r], nlp), mr, mi);
        }
        MatRef::from_row_major_slice(&m[..2 * len * nlp], 2 * len, nlp).subcols(0, self.nl)
    }

    /// Line j of a wide pass: the forward sums row = Re sum_p M_p Z_p as (M^T)(Z) per chunk of
    /// pairs, the adjoint's sums S_p = sum_i row(i) M_p(i) as (M)(row), then w_k += phase S_p.
    #[allow(clippy::too_many_arguments)]
    fn line_wide(&self, j: usize, z: &[[f64; 2]], t_row: &mut [f32], c: usize, which: Pass, ws: &mut WideScratch, w: &mut [[f64; 2]]) {
        let (nx, np) = (self.nl, self.pair_bin.len());
        let pc = &self.pc[j * self.n_fc..(j + 1) * self.n_fc];
        if which != Pass::Adjoint {
            // Z_p = sum over the pair's frequencies of z_k e^{2 pi i f_c,k (line j)}.
            ws.zp.fill([0.0; 2]);
            for (s, (&fc, &p)) in self.sorted_fc.iter().zip(&self.sorted_pair).enumerate() {
                let ph = pc[fc as usize];
                for ch in 0..c {
                    let (zk, acc) = (z[s * c + ch], &mut ws.zp[p as usize * c + ch]);
                    acc[0] += zk[0] * ph.re - zk[1] * ph.im;
                    acc[1] += zk[0] * ph.im + zk[1] * ph.re;
                }
            }
            t_row.fill(0.0);
            let mut out = MatMut::from_row_major_slice_mut(t_row, nx, c);
            for p0 in (0..np).step_by(CHUNK) {
                let len = CHUNK.min(np - p0);
                let mut rhs = ws.rhs.as_mut().subrows_mut(0, 2 * len);
                for r in 0..len {
                    for ch in 0..c {
                        let zp = ws.zp[(p0 + r) * c + ch];
                        rhs[(r, ch)] = zp[0] as f32;
                        rhs[(len + r, ch)] = -zp[1] as f32;
                    }
                }
                let m = self.chunk_of_m(j, p0, len, &mut ws.m);
                matmul(out.as_mut(), Accum::Add, m.transpose(), ws.rhs.as_ref().subrows(0, 2 * len), 1.0, Par::Seq);
            }
        }
        if which == Pass::Forward {
            return;
        }
        let row = MatRef::from_row_major_slice(t_row, nx, c);
        for p0 in (0..np).step_by(CHUNK) {
            let len = CHUNK.min(np - p0);
            let m = self.chunk_of_m(j, p0, len, &mut ws.m);
            let mut prod = ws.prod.as_mut().subrows_mut(0, 2 * len);
            matmul(prod.as_mut(), Accum::Replace, m, row, 1.0, Par::Seq);
            for r in 0..len {
                for ch in 0..c {
                    ws.s[(p0 + r) * c + ch] = [prod[(r, ch)] as f64, prod[(len + r, ch)] as f64];
                }
            }
        }
        // w_k += e^{2 pi i f_c,k (line j)} S_p.
        for (s, (&fc, &p)) in self.sorted_fc.iter().zip(&self.sorted_pair).enumerate() {
            let ph = pc[fc as usize];
            for ch in 0..c {
                let (sp, wk) = (ws.s[p as usize * c + ch], &mut w[s * c + ch]);
                wk[0] += sp[0] * ph.re - sp[1] * ph.im;
                wk[1] += sp[0] * ph.im + sp[1] * ph.re;
            }
        }
    }
}

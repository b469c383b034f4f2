//! Views at chosen wall cells as a linear map of the leading real coefficients, applied by
//! scene FFTs: the matrix-free form of `Operator::view_matrix_leading`, and its adjoint. What an
//! edge-preserving prior iterates with (`solve::tv`), where the dense map would be read twice
//! an iteration (at the paper's scale 9 views x 900 cells x 3000 coefficients, 194 MB).
//!
//! A view is v_p = Re(sum_k c_k phi_k e^{i theta_kp}) with c_k = a_k - i b_k (the cosine and
//! sine coefficients), phi_k the wall phase at the view's cell and theta_kp the scene phase of
//! bin k at cell p: one inverse FFT of the wall-phased coefficients. Its adjoint is
//! dv/da_k = Re(phi_k Y_k), dv/db_k = Im(phi_k Y_k) with Y_k = sum_p x_p e^{i theta_kp}: the same
//! (unnormalised, e^{+i}) inverse FFT of the zero-padded view x, read at the bins.

use faer::{Mat, MatRef};
use rayon::prelude::*;
use rustfft::num_complex::Complex64;

use super::Operator;

/// The views at `cells` of the first `cols` real coefficients, matrix-free.
pub struct LeadingViews<'o, 'a> {
    op: &'o Operator<'a>,
    cells: Vec<usize>,
    /// The frequencies with a leading column: (frequency, cosine column, sine column).
    freqs: Vec<(usize, usize, Option<usize>)>,
    /// Per cell, the wall phase of each listed frequency ([cell][listed frequency]).
    phases: Vec<Vec<Complex64>>,
    /// Rows of the padded spectrum that hold a listed bin (the forward FFT's first pass).
    bin_rows: Vec<usize>,
    /// Rows of the padded grid that hold scene cells (the adjoint's first pass).
    scene_rows: Vec<usize>,
    cols: usize,
}

impl<'o, 'a> LeadingViews<'o, 'a> {
    /// The map of the first `cols` coefficients (at most K) to the views at wall `cells`.
    pub fn new(op: &'o Operator<'a>, cells: &[usize], cols: usize) -> LeadingViews<'o, 'a> {
        let cols = cols.min(op.cols());
        let freqs: Vec<(usize, usize, Option<usize>)> = op.basis.freqs.iter().enumerate().filter(|&(k, _)| op.offsets[k] < cols).map(|(k, f)| (k, op.offsets[k], (f.with_sin && op.offsets[k] + 1 < cols).then_some(op.offsets[k] + 1))).collect();
        let phases = cells.iter().map(|&n| {
            let (pu, pv) = op.phases_at(n);
            freqs.iter().map(|&(k, _, _)| super::wall_phase(pu, pv, &op.phase_u, &op.phase_v, k)).collect()
        }).collect();
        let px = op.basis.scene_pad[0];
        let mut bin_rows: Vec<usize> = freqs.iter().map(|&(k, _, _)| op.bins[k] / px).collect();
        bin_rows.sort_unstable();
        bin_rows.dedup();
        let scene_rows = (0..op.transport.scene.ny).collect();
        LeadingViews { op, cells: cells.to_vec(), freqs, phases, bin_rows, scene_rows, cols }
    }

    /// Number of view values (cells x scene cells).
    pub fn rows(&self) -> usize {
        self.cells.len() * self.op.transport.scene.len()
    }

    /// Number of coefficients mapped.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// x = S diag(scale) g (rows x C) for coefficients g (cols x C): views stacked by cell.
    pub fn apply(&self, g: MatRef<'_, f64>, scale: &[f64]) -> Mat<f64> {
        let (s, [px, py]) = (self.op.transport.scene, self.op.basis.scene_pad);
        let m = s.len();
        let jobs: Vec<(usize, usize)> = (0..self.cells.len()).flat_map(|b| (0..g.ncols()).map(move |c| (b, c))).collect();
        let views: Vec<Vec<f64>> = jobs.par_iter().map_init(|| (Vec::new(), Vec::new()), |(buf, scratch): &mut (Vec<Complex64>, Vec<Complex64>), &(b, c)| {
            buf.clear();
            buf.resize(px * py, Complex64::default());
            for (&(k, o, sin), phase) in self.freqs.iter().zip(&self.phases[b]) {
                let coef = Complex64::new(scale[o] * g[(o, c)], sin.map_or(0.0, |o1| -scale[o1] * g[(o1, c)]));
                buf[self.op.bins[k]] += coef * phase;
            }
            self.op.fft.inverse_cropped(buf, scratch, s.nx, Some(&self.bin_rows));
            (0..m).map(|p| buf[(p / s.nx) * px + p % s.nx].re).collect()
        }).collect();
        let mut x = Mat::<f64>::zeros(self.rows(), g.ncols());
        for (&(b, c), view) in jobs.iter().zip(&views) {
            for (p, v) in view.iter().enumerate() {
                x[(b * m + p, c)] = *v;
            }
        }
        x
    }

    /// g = diag(scale) S^T x (cols x C) for views x (rows x C): the adjoint of `apply`.
    pub fn adjoint(&self, x: MatRef<'_, f64>, scale: &[f64]) -> Mat<f64> {
        let (s, [px, py]) = (self.op.transport.scene, self.op.basis.scene_pad);
        let m = s.len();
        let ch = x.ncols();
        let jobs: Vec<(usize, usize)> = (0..self.cells.len()).flat_map(|b| (0..ch).map(move |c| (b, c))).collect();
        let parts: Vec<Vec<f64>> = jobs.par_iter().map_init(|| (Vec::new(), Vec::new()), |(buf, scratch): &mut (Vec<Complex64>, Vec<Complex64>), &(b, c)| {
            buf.clear();
            buf.resize(px * py, Complex64::default());
            for p in 0..m {
                buf[(p / s.nx) * px + p % s.nx] = Complex64::new(x[(b * m + p, c)], 0.0);
            }
            self.op.fft.inverse_cropped(buf, scratch, px, Some(&self.scene_rows));
            let mut out = vec![0.0; self.cols];
            for (&(k, o, sin), phase) in self.freqs.iter().zip(&self.phases[b]) {
                let z = buf[self.op.bins[k]] * phase;
                out[o] += z.re;
                if let Some(o1) = sin {
                    out[o1] += z.im;
                }
            }
            out
        }).collect();
        let mut g = Mat::<f64>::zeros(self.cols, ch);
        for (&(_, c), part) in jobs.iter().zip(&parts) {
            for (i, v) in part.iter().enumerate() {
                g[(i, c)] += v;
            }
        }
        for c in 0..ch {
            for (i, sc) in scale.iter().enumerate().take(self.cols) {
                g[(i, c)] *= sc;
            }
        }
        g
    }
}

impl LeadingViews<'_, '_> {
    /// G = sum over the views of S^T (I + D^T D) S (cols x cols): the Gram of the views and of
    /// their forward differences along x and y (zero at the far edges, as `solve::tv` takes
    /// them), in closed form. A view column is Re or Im of z_k(p) = phi_k e^{i theta_k(p)}, and
    /// D z_k = (e^{i omega_k} - 1) z_k on the window one cell shorter, so every entry is a sum
    /// over the scene window of products of two such waves: with a = w_k e^{i theta_k},
    /// b = w_l e^{i theta_l}, sum a b = w_k w_l E(b_k + b_l) and sum a conj(b) =
    /// w_k conj(w_l) E(b_k - b_l), E the window's 1-D geometric sums along x times along y
    /// (a table per axis and window). L^2 (V + 6) complex products instead of the dense maps'
    /// V M L^2 / 2 multiply-adds (paper scale, L = 3000: 7.3e10).
    pub fn gram_with_differences(&self) -> Mat<f64> {
        let (s, [px, py]) = (self.op.transport.scene, self.op.basis.scene_pad);
        // sum over i < n of e^{2 pi i d i / p}, for d = 0..p.
        let table = |n: usize, p: usize| -> Vec<Complex64> { (0..p).map(|d| (0..n).map(|i| Complex64::from_polar(1.0, std::f64::consts::TAU * (d * i % p) as f64 / p as f64)).sum()).collect() };
        let (ex, ex1) = (table(s.nx, px), table(s.nx.saturating_sub(1), px));
        let (ey, ey1) = (table(s.ny, py), table(s.ny.saturating_sub(1), py));
        let bins: Vec<(usize, usize)> = self.freqs.iter().map(|&(k, _, _)| (self.op.bins[k] % px, self.op.bins[k] / px)).collect();
        let step = |d: usize, p: usize| Complex64::from_polar(1.0, std::f64::consts::TAU * d as f64 / p as f64) - 1.0;
        let (bx, by): (Vec<Complex64>, Vec<Complex64>) = bins.iter().map(|&(x, y)| (step(x, px), step(y, py))).unzip();
        let views = self.cells.len();
        let nf = self.freqs.len();
        // Per pair of listed frequencies (f, g >= f): the four entries (cc, cs, sc, ss).
        let rows: Vec<Vec<[f64; 4]>> = (0..nf)
            .into_par_iter()
            .map(|f| {
                (f..nf)
                    .map(|g| {
                        let (mut plus, mut minus) = (Complex64::default(), Complex64::default());
                        for b in 0..views {
                            let (pf, pg) = (self.phases[b][f], self.phases[b][g]);
                            plus += pf * pg;
                            minus += pf * pg.conj();
                        }
                        let ((xf, yf), (xg, yg)) = (bins[f], bins[g]);
                        let (sx, sy) = ((xf + xg) % px, (yf + yg) % py);
                        let (dx, dy) = ((xf + px - xg) % px, (yf + py - yg) % py);
                        let p = plus * (ex[sx] * ey[sy] + bx[f] * bx[g] * ex1[sx] * ey[sy] + by[f] * by[g] * ex[sx] * ey1[sy]);
                        let q = minus * (ex[dx] * ey[dy] + bx[f] * bx[g].conj() * ex1[dx] * ey[dy] + by[f] * by[g].conj() * ex[dx] * ey1[dy]);
                        // Re a Re b, Re a Im b, Im a Re b, Im a Im b.
                        [(p + q).re / 2.0, (p - q).im / 2.0, (p + q).im / 2.0, (q - p).re / 2.0]
                    })
                    .collect()
            })
            .collect();
        let mut gram = Mat::<f64>::zeros(self.cols, self.cols);
        for (f, row) in rows.iter().enumerate() {
            let (_, cf, sf) = self.freqs[f];
            for (j, e) in row.iter().enumerate() {
                let (_, cg, sg) = self.freqs[f + j];
                let mut set = |r: usize, c: usize, v: f64| {
                    gram[(r, c)] = v;
                    gram[(c, r)] = v;
                };
                set(cf, cg, e[0]);
                if let Some(sg) = sg {
                    set(cf, sg, e[1]);
                }
                if let Some(sf) = sf {
                    set(sf, cg, e[2]);
                    if let Some(sg) = sg {
                        set(sf, sg, e[3]);
                    }
                }
            }
        }
        gram
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::prior::{select, PriorParams};

    /// The demo rig's transport and 300 components.
    fn demo_parts() -> (crate::transport::Transport, crate::prior::Basis) {
        let rig = crate::app::demo::demo_rig().unwrap();
        let t = crate::transport::compute(&rig).unwrap();
        let basis = select(&t.scene, &t.wall, &PriorParams::for_depths(rig.depth_range), 300);
        (t, basis)
    }

    /// A leading count between 100 and 200 that leaves some frequency's sine out.
    fn count_splitting_a_pair(op: &Operator<'_>) -> usize {
        (100..200).find(|&c| op.basis.freqs.iter().enumerate().any(|(k, f)| f.with_sin && op.offsets[k] + 1 == c)).unwrap()
    }

    /// The FFT products are the dense view matrices' (`view_matrix_leading`) and their
    /// transpose, with a leading count that splits a cosine from its sine.
    #[test]
    fn leading_views_are_the_view_matrices() {
        let (t, basis) = demo_parts();
        let op = Operator::new(&t, &basis);
        let cells = crate::views::view_cells(&t.wall, 2);
        let cols = count_splitting_a_pair(&op);
        let lv = LeadingViews::new(&op, &cells, cols);
        let dense: Vec<Mat<f64>> = cells.iter().map(|&n| op.view_matrix_leading(n, cols)).collect();
        assert_eq!(dense[0].ncols(), cols);
        let m = t.scene.len();
        let scale: Vec<f64> = (0..cols).map(|i| 0.5 + (i % 7) as f64 / 7.0).collect();
        let g = Mat::from_fn(cols, 2, |i, c| ((i * 13 + c * 5) % 11) as f64 / 11.0 - 0.4);
        let x = lv.apply(g.as_ref(), &scale);
        let sg = Mat::from_fn(cols, 2, |i, c| scale[i] * g[(i, c)]);
        let xs = Mat::from_fn(cells.len() * m, 2, |i, c| ((i * 7 + c * 3) % 13) as f64 / 13.0 - 0.5);
        let back = lv.adjoint(xs.as_ref(), &scale);
        let mut worst = [0.0f64; 2];
        let mut dense_back = Mat::<f64>::zeros(cols, 2);
        for (b, d) in dense.iter().enumerate() {
            let xb = d * &sg;
            for p in 0..m {
                for c in 0..2 {
                    worst[0] = worst[0].max((xb[(p, c)] - x[(b * m + p, c)]).abs());
                }
            }
            dense_back += d.transpose() * xs.as_ref().subrows(b * m, m);
        }
        for i in 0..cols {
            for c in 0..2 {
                worst[1] = worst[1].max((scale[i] * dense_back[(i, c)] - back[(i, c)]).abs());
            }
        }
        let peak = (0..x.nrows()).map(|i| x[(i, 0)].abs()).fold(0.0, f64::max);
        assert!(peak > 1.0, "the views are not trivial: {peak}");
        assert!(worst[0] < 1e-9 * peak && worst[1] < 1e-9 * peak * (cells.len() * m) as f64, "apply {:.2e}, adjoint {:.2e}", worst[0], worst[1]);
    }

    /// The closed-form Gram of the views and their differences is the dense maps' S^T S +
    /// (D S)^T (D S), with a leading count that splits a cosine from its sine.
    #[test]
    fn the_closed_form_gram_is_the_dense_one() {
        let (t, basis) = demo_parts();
        let op = Operator::new(&t, &basis);
        let cells = crate::views::view_cells(&t.wall, 3);
        let cols = count_splitting_a_pair(&op);
        let gram = LeadingViews::new(&op, &cells, cols).gram_with_differences();
        let (nx, ny) = (t.scene.nx, t.scene.ny);
        let mut dense = Mat::<f64>::zeros(cols, cols);
        for &n in &cells {
            let s = op.view_matrix_leading(n, cols);
            // S, then its x and y forward differences (zero at the far edges), stacked.
            let stacked = Mat::from_fn(3 * nx * ny, cols, |r, c| {
                let (part, p) = (r / (nx * ny), r % (nx * ny));
                let (i, j) = (p % nx, p / nx);
                match part {
                    0 => s[(p, c)],
                    1 if i + 1 < nx => s[(p + 1, c)] - s[(p, c)],
                    2 if j + 1 < ny => s[(p + nx, c)] - s[(p, c)],
                    _ => 0.0,
                }
            });
            dense += stacked.transpose() * &stacked;
        }
        let peak = (0..cols).map(|i| dense[(i, i)]).fold(0.0, f64::max);
        let worst = (0..cols).flat_map(|i| (0..cols).map(move |j| (i, j))).map(|(i, j)| (gram[(i, j)] - dense[(i, j)]).abs()).fold(0.0, f64::max);
        let off = (0..cols).flat_map(|i| (0..cols).map(move |j| (i, j))).filter(|(i, j)| i != j).map(|(i, j)| dense[(i, j)].abs()).fold(0.0, f64::max);
        assert!(peak > 10.0 && off > 1e-3 * peak, "the Gram is not trivial: peak {peak}, largest off-diagonal {off}");
        assert!(worst < 1e-10 * peak, "closed form against dense: {worst:.2e} of a peak {peak:.2e}");
    }
}

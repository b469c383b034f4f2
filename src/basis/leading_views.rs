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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::prior::{select, PriorParams};

    /// The FFT products are the dense view matrices' (`view_matrix_leading`) and their
    /// transpose, with a leading count that splits a cosine from its sine.
    #[test]
    fn leading_views_are_the_view_matrices() {
        let rig = crate::app::demo::demo_rig().unwrap();
        let t = crate::transport::compute(&rig).unwrap();
        let basis = select(&t.scene, &t.wall, &PriorParams::for_depths(rig.depth_range), 300);
        let op = Operator::new(&t, &basis);
        let cells = crate::views::view_cells(&t.wall, 2);
        // A count that leaves some frequency's sine out.
        let cols = (100..200).find(|&c| op.basis.freqs.iter().enumerate().any(|(k, f)| f.with_sin && op.offsets[k] + 1 == c)).unwrap();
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
}

//! The matrix B = A F^-1 restricted to the kept components, built through its FFT structure.
//!
//! For wall cell u, G(k_x, u) = sum_x W(x, u) e^{+2 pi i k_x . x / P} is one inverse FFT of the
//! (zero-padded) weight row over the scene grid. Column (k_x, f_u) of B is then
//! Re / Im of G(k_x, u) e^{2 pi i f_u . (u - u_0)} for its cosine / sine part. The light field a
//! coefficient vector stands for is l(x, u) = sum_k a_k cos(theta) + b_k sin(theta),
//! theta = 2 pi (k_x . x / P + f_u . (u - u_0)), with x counted in scene cells from cell (0, 0).

use std::sync::Arc;

use faer::Mat;
use rayon::prelude::*;
use rustfft::num_complex::Complex64;
use rustfft::{Fft, FftPlanner};

use crate::prior::Basis;
use crate::transport::Transport;

/// A 2-D inverse (e^{+i}) FFT over the padded scene grid, planned once.
#[derive(Clone)]
pub struct SceneFft {
    px: usize,
    py: usize,
    row: Arc<dyn Fft<f64>>,
    col: Arc<dyn Fft<f64>>,
}

impl SceneFft {
    /// Plans the inverse FFT of a px x py grid.
    pub fn new(px: usize, py: usize) -> SceneFft {
        let mut planner = FftPlanner::new();
        SceneFft { px, py, row: planner.plan_fft_inverse(px), col: planner.plan_fft_inverse(py) }
    }

    /// In-place unnormalised inverse 2-D FFT of `buf` (row-major, py rows of px); `scratch` holds py values.
    pub fn inverse(&self, buf: &mut [Complex64], scratch: &mut Vec<Complex64>) {
        self.row.process(buf);
        scratch.resize(self.py, Complex64::default());
        for i in 0..self.px {
            for j in 0..self.py {
                scratch[j] = buf[j * self.px + i];
            }
            self.col.process(scratch);
            for j in 0..self.py {
                buf[j * self.px + i] = scratch[j];
            }
        }
    }
}

/// The FFT-structured B of a transport and a basis (matrix-free: rows are made on demand).
pub struct Operator<'a> {
    /// The transport weights W.
    pub transport: &'a Transport,
    /// The kept components.
    pub basis: &'a Basis,
    fft: SceneFft,
    /// Flat index into the padded scene spectrum of each frequency.
    bins: Vec<usize>,
    /// Per frequency, e^{2 pi i f_u (u_i - u_0)} for each wall column i.
    phase_u: Vec<Complex64>,
    /// Per frequency, e^{2 pi i f_v (v_j - v_0)} for each wall row j.
    phase_v: Vec<Complex64>,
    offsets: Vec<usize>,
}

fn phases(f: f64, pitch: f64, n: usize) -> impl Iterator<Item = Complex64> {
    (0..n).map(move |i| Complex64::from_polar(1.0, std::f64::consts::TAU * f * pitch * i as f64))
}

impl<'a> Operator<'a> {
    /// Prepares the operator: the FFT plan and the wall phase tables.
    pub fn new(transport: &'a Transport, basis: &'a Basis) -> Operator<'a> {
        let [px, py] = basis.scene_pad;
        let (w, nf) = (transport.wall, basis.freqs.len());
        let bins = basis.freqs.iter().map(|f| f.ky.rem_euclid(py as i32) as usize * px + f.kx.rem_euclid(px as i32) as usize).collect();
        let mut phase_u = Vec::with_capacity(nf * w.nx);
        let mut phase_v = Vec::with_capacity(nf * w.ny);
        for f in &basis.freqs {
            phase_u.extend(phases(f.fu, w.dx, w.nx));
            phase_v.extend(phases(f.fv, w.dy, w.ny));
        }
        Operator { transport, basis, fft: SceneFft::new(px, py), bins, phase_u, phase_v, offsets: basis.column_offsets() }
    }

    /// Number of rows (wall cells N).
    pub fn rows(&self) -> usize {
        self.transport.n_wall()
    }

    /// Number of columns (real unknowns K).
    pub fn cols(&self) -> usize {
        self.basis.n_real
    }

    /// G(k, n) for every kept frequency k of wall cell n, into `g` (one value per frequency).
    fn g_row(&self, n: usize, buf: &mut Vec<Complex64>, scratch: &mut Vec<Complex64>, g: &mut [Complex64]) {
        let (s, [px, py]) = (self.transport.scene, self.basis.scene_pad);
        buf.clear();
        buf.resize(px * py, Complex64::default());
        let w = self.transport.row(n);
        for j in 0..s.ny {
            for i in 0..s.nx {
                buf[j * px + i].re = w[j * s.nx + i];
            }
        }
        self.fft.inverse(buf, scratch);
        let (wall, nf) = (self.transport.wall, self.basis.freqs.len());
        let (iu, jv) = (n % wall.nx, n / wall.nx);
        for k in 0..nf {
            g[k] = buf[self.bins[k]] * self.phase_u[k * wall.nx + iu] * self.phase_v[k * wall.ny + jv];
        }
    }

    /// Fills `out` (rows n0..n0 + out.nrows(), all K columns) with that block of B.
    pub fn fill_rows(&self, n0: usize, mut out: faer::MatMut<'_, f64>) {
        let nf = self.basis.freqs.len();
        let rows: Vec<Vec<f64>> = (0..out.nrows())
            .into_par_iter()
            .map_init(
                || (Vec::new(), Vec::new(), vec![Complex64::default(); nf]),
                |(buf, scratch, g), r| {
                    self.g_row(n0 + r, buf, scratch, g);
                    let mut row = vec![0.0; self.cols()];
                    for (k, f) in self.basis.freqs.iter().enumerate() {
                        row[self.offsets[k]] = g[k].re;
                        if f.with_sin {
                            row[self.offsets[k] + 1] = g[k].im;
                        }
                    }
                    row
                },
            )
            .collect();
        for (r, row) in rows.iter().enumerate() {
            for (c, v) in row.iter().enumerate() {
                out[(r, c)] = *v;
            }
        }
    }

    /// The whole of B as a dense N x K matrix (for tests and small problems).
    pub fn dense(&self) -> Mat<f64> {
        let mut b = Mat::zeros(self.rows(), self.cols());
        self.fill_rows(0, b.as_mut());
        b
    }

    /// Per frequency, the complex coefficient c = a - i b that the real coefficients stand for.
    pub fn complex_coefficients(&self, coef: &[f64]) -> Vec<Complex64> {
        self.basis.freqs.iter().zip(&self.offsets).map(|(f, &o)| Complex64::new(coef[o], if f.with_sin { -coef[o + 1] } else { 0.0 })).collect()
    }

    /// B f, matrix-free: one scene FFT per wall cell.
    pub fn apply(&self, coef: &[f64]) -> Vec<f64> {
        let c = self.complex_coefficients(coef);
        let nf = c.len();
        (0..self.rows())
            .into_par_iter()
            .map_init(
                || (Vec::new(), Vec::new(), vec![Complex64::default(); nf]),
                |(buf, scratch, g), n| {
                    self.g_row(n, buf, scratch, g);
                    g.iter().zip(&c).map(|(g, c)| (g * c).re).sum()
                },
            )
            .collect()
    }

    /// B^T y, matrix-free.
    pub fn apply_adjoint(&self, y: &[f64]) -> Vec<f64> {
        let nf = self.basis.freqs.len();
        let acc = (0..self.rows())
            .into_par_iter()
            .fold(
                || (Vec::new(), Vec::new(), vec![Complex64::default(); nf], vec![0.0; self.cols()]),
                |(mut buf, mut scratch, mut g, mut acc), n| {
                    self.g_row(n, &mut buf, &mut scratch, &mut g);
                    for (k, f) in self.basis.freqs.iter().enumerate() {
                        acc[self.offsets[k]] += y[n] * g[k].re;
                        if f.with_sin {
                            acc[self.offsets[k] + 1] += y[n] * g[k].im;
                        }
                    }
                    (buf, scratch, g, acc)
                },
            )
            .map(|t| t.3)
            .reduce(|| vec![0.0; self.cols()], |mut a, b| {
                a.iter_mut().zip(&b).for_each(|(a, b)| *a += b);
                a
            });
        acc
    }

    /// The light field of one colour channel seen from wall cell n, written into `out` (one value
    /// per scene cell), that the complex coefficients `c` stand for: the crop of an inverse scene
    /// FFT of the frequencies' wall-phased coefficients.
    pub fn view_into(&self, n: usize, c: &[Complex64], buf: &mut Vec<Complex64>, scratch: &mut Vec<Complex64>, out: &mut [f64]) {
        let (s, [px, py], wall) = (self.transport.scene, self.basis.scene_pad, self.transport.wall);
        let (iu, jv) = (n % wall.nx, n / wall.nx);
        buf.clear();
        buf.resize(px * py, Complex64::default());
        for k in 0..c.len() {
            buf[self.bins[k]] += c[k] * self.phase_u[k * wall.nx + iu] * self.phase_v[k * wall.ny + jv];
        }
        self.fft.inverse(buf, scratch);
        for j in 0..s.ny {
            for i in 0..s.nx {
                out[j * s.nx + i] = buf[j * px + i].re;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::prior::{select, PriorParams};
    use crate::rig::Rig;
    use std::path::Path;

    fn setup(depths: &str) -> (Transport, Basis) {
        let text = format!(
            r#"{{"units":"inches","distance":10,"wall":{{"width":8,"height":6,"cells":[13,10]}},
            "scene":{{"width":4,"height":3,"center":[0.5,0],"cells":[7,5]}},"depth_range":{depths},
            "occluders":[{{"type":"sphere","center":[0.2,0.1,5],"radius":1}}]}}"#
        );
        let rig = Rig::from_json(&text, Path::new("t.json")).unwrap();
        let t = crate::transport::compute(&rig).unwrap();
        let b = select(&t.scene, &t.wall, &PriorParams::for_depths(rig.depth_range), 60);
        (t, b)
    }

    fn coefficients(k: usize, seed: u64) -> Vec<f64> {
        (0..k).map(|i| (((i as u64 + 1) * 2654435761 + seed) % 1000) as f64 / 500.0 - 1.0).collect()
    }

    #[test]
    fn b_f_equals_a_applied_to_the_synthesised_light_field() {
        for depths in ["[0, 0.5]", "[0.3, 0.3]"] {
            let (t, b) = setup(depths);
            let op = Operator::new(&t, &b);
            let f = coefficients(op.cols(), 7);
            let c = op.complex_coefficients(&f);
            let (mut buf, mut scratch) = (Vec::new(), Vec::new());
            let m = t.n_scene();
            let mut lf = vec![0.0; t.n_wall() * m];
            for n in 0..t.n_wall() {
                op.view_into(n, &c, &mut buf, &mut scratch, &mut lf[n * m..(n + 1) * m]);
            }
            let via_a = t.apply(&lf);
            let via_b = op.apply(&f);
            let dense = op.dense();
            let scale = via_a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for n in 0..t.n_wall() {
                assert!((via_a[n] - via_b[n]).abs() <= 1e-12 * scale, "{depths} row {n}: {} vs {}", via_a[n], via_b[n]);
                let row: f64 = (0..op.cols()).map(|k| dense[(n, k)] * f[k]).sum();
                assert!((row - via_b[n]).abs() <= 1e-12 * scale);
            }
        }
    }

    #[test]
    fn adjoint_matches_the_forward_operator() {
        let (t, b) = setup("[0, 0.5]");
        let op = Operator::new(&t, &b);
        let f = coefficients(op.cols(), 3);
        let y: Vec<f64> = coefficients(op.rows(), 11);
        let lhs: f64 = op.apply(&f).iter().zip(&y).map(|(a, b)| a * b).sum();
        let rhs: f64 = op.apply_adjoint(&y).iter().zip(&f).map(|(a, b)| a * b).sum();
        assert!((lhs - rhs).abs() <= 1e-12 * lhs.abs().max(rhs.abs()), "{lhs} vs {rhs}");
    }

    #[test]
    fn synthesised_light_field_is_the_cosine_sine_series() {
        let (t, b) = setup("[0, 0.5]");
        let op = Operator::new(&t, &b);
        let f = coefficients(op.cols(), 5);
        let c = op.complex_coefficients(&f);
        let (mut buf, mut scratch) = (Vec::new(), Vec::new());
        let n = 17;
        let mut view = vec![0.0; t.n_scene()];
        op.view_into(n, &c, &mut buf, &mut scratch, &mut view);
        let [px, py] = b.scene_pad;
        let (iu, jv) = ((n % t.wall.nx) as f64, (n / t.wall.nx) as f64);
        let offs = b.column_offsets();
        for m in [0, 3, 20, 34] {
            let (ix, iy) = ((m % t.scene.nx) as f64, (m / t.scene.nx) as f64);
            let mut l = 0.0;
            for (k, fr) in b.freqs.iter().enumerate() {
                let th = std::f64::consts::TAU * (fr.kx as f64 * ix / px as f64 + fr.ky as f64 * iy / py as f64 + fr.fu * t.wall.dx * iu + fr.fv * t.wall.dy * jv);
                l += f[offs[k]] * th.cos() + if fr.with_sin { f[offs[k] + 1] * th.sin() } else { 0.0 };
            }
            assert!((l - view[m]).abs() < 1e-12, "cell {m}: {l} vs {}", view[m]);
        }
    }
}

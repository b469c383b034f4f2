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

pub mod factored;
pub mod leading_views;
pub mod projected;
pub mod reduction;
mod synthesis;
pub use synthesis::{RowSynthesis, ViewWorkspace};

/// The products with B that the iterative solve needs, whatever form B is held in (explicit
/// f32 rows, or factored into scene spectra and wall phases). Vectors are f32 (K x C or N x C,
/// one column per colour channel).
pub trait Products: Sync {
    /// Number of rows N (wall cells).
    fn rows(&self) -> usize;
    /// Number of columns K (real unknowns).
    fn cols(&self) -> usize;
    /// out (N x C) = B x (x: K x C).
    fn apply(&self, x: faer::MatRef<'_, f32>, out: faer::MatMut<'_, f32>);
    /// out (K x C) = B^T y (y: N x C).
    fn apply_adjoint(&self, y: faer::MatRef<'_, f32>, out: faer::MatMut<'_, f32>);
    /// (B^T B x, B x) in one pass.
    fn apply_normal(&self, x: faer::MatRef<'_, f32>) -> (Mat<f32>, Mat<f32>);
    /// Squared norm of every column of B (the diagonal of B^T B), f64.
    fn column_norms_squared(&self) -> Vec<f64>;
    /// B_L^T B_L of the leading L columns (f64; only the lower triangle is formed).
    fn leading_gram(&self, l: usize) -> Mat<f64>;
}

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
        self.inverse_cropped(buf, scratch, self.px, None);
    }

    /// The inverse 2-D FFT where only columns 0..cols of the result are wanted and only the
    /// listed rows of the input can be non-zero (`rows`: None for all): the other rows' transforms
    /// are skipped (they stay zero) and the column pass stops at `cols`.
    pub fn inverse_cropped(&self, buf: &mut [Complex64], scratch: &mut Vec<Complex64>, cols: usize, rows: Option<&[usize]>) {
        // scratch: one column, then the transforms' own scratch (reused: `process` would
        // allocate it on every call).
        let own = self.row.get_inplace_scratch_len().max(self.col.get_inplace_scratch_len());
        scratch.resize(self.py + own, Complex64::default());
        let (column, fft_scratch) = scratch.split_at_mut(self.py);
        match rows {
            None => self.row.process_with_scratch(buf, fft_scratch),
            Some(rows) => rows.iter().for_each(|&j| self.row.process_with_scratch(&mut buf[j * self.px..(j + 1) * self.px], fft_scratch)),
        }
        for i in 0..cols.min(self.px) {
            for j in 0..self.py {
                column[j] = buf[j * self.px + i];
            }
            self.col.process_with_scratch(column, fft_scratch);
            for j in 0..self.py {
                buf[j * self.px + i] = column[j];
            }
        }
    }
}

/// Per-thread scratch of `Operator::spectrum_into`.
#[derive(Default)]
pub struct RowWorkspace {
    buf: Vec<Complex64>,
    scratch: Vec<Complex64>,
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
    /// Rows of the padded spectrum that hold a kept bin or its mirror.
    spectrum_rows: Vec<usize>,
    /// Rows of the padded scene grid that hold weights (the scene's rows; the padding is zero,
    /// so the first pass of the inverse FFT of a weight row skips the others).
    weight_rows: Vec<usize>,
    /// The components in order of their scene bin (a permutation of 0..K).
    by_bin: Vec<usize>,
    /// Runs of `by_bin` that share one scene bin: (bin, mirrored bin, start, end).
    bin_runs: Vec<(usize, usize, usize, usize)>,
    /// Runs of `by_bin` that share one scene bin and one u frequency ("pairs"): (start, end).
    pair_runs: Vec<(usize, usize)>,
    /// Per bin run, its range of `pair_runs`.
    bin_pairs: Vec<(usize, usize)>,
    /// e^{2 pi i f_u (u_i - u_0)} for each wall column i and distinct f_u.
    phase_u: AxisPhases,
    /// e^{2 pi i f_v (v_j - v_0)} for each wall row j and distinct f_v.
    phase_v: AxisPhases,
    offsets: Vec<usize>,
}

/// The wall phases e^{2 pi i f (t_i - t_0)} along one wall axis, for the distinct angular
/// frequencies f of the kept components only (a few hundred, where K is 10^4): a table small
/// enough to stay in cache, laid out so that one wall position's phases are contiguous.
struct AxisPhases {
    /// Distinct frequencies.
    distinct: usize,
    /// Row i: the phases of wall position i for each distinct frequency.
    table: Vec<Complex64>,
    /// Per kept component, the index of its frequency among the distinct ones.
    index: Vec<u32>,
}

impl AxisPhases {
    /// The table for frequencies `freqs` (cycles per unit length), wall pitch `pitch` and `n` positions.
    fn new(freqs: impl Iterator<Item = f64>, pitch: f64, n: usize) -> AxisPhases {
        let mut seen = std::collections::HashMap::new();
        let mut values = Vec::new();
        let index = freqs
            .map(|f| {
                *seen.entry(f.to_bits()).or_insert_with(|| {
                    values.push(f);
                    (values.len() - 1) as u32
                })
            })
            .collect();
        let table = (0..n).flat_map(|i| values.iter().map(move |f| Complex64::from_polar(1.0, std::f64::consts::TAU * f * pitch * i as f64))).collect();
        AxisPhases { distinct: values.len(), table, index }
    }

    /// The phases of wall position i, one per distinct frequency.
    fn at(&self, i: usize) -> &[Complex64] {
        &self.table[i * self.distinct..(i + 1) * self.distinct]
    }
}

/// e^{2 pi i (f_u u + f_v v)} of component k at the wall cell whose phase rows are `pu`, `pv`.
#[inline]
fn wall_phase(pu: &[Complex64], pv: &[Complex64], u: &AxisPhases, v: &AxisPhases, k: usize) -> Complex64 {
    pu[u.index[k] as usize] * pv[v.index[k] as usize]
}

impl<'a> Operator<'a> {
    /// Prepares the operator: the FFT plan and the wall phase tables.
    pub fn new(transport: &'a Transport, basis: &'a Basis) -> Operator<'a> {
        let [px, py] = basis.scene_pad;
        let w = transport.wall;
        let bin = |kx: i32, ky: i32| ky.rem_euclid(py as i32) as usize * px + kx.rem_euclid(px as i32) as usize;
        let bins: Vec<usize> = basis.freqs.iter().map(|f| bin(f.kx, f.ky)).collect();
        let neg_bins: Vec<usize> = basis.freqs.iter().map(|f| bin(-f.kx, -f.ky)).collect();
        let mut spectrum_rows: Vec<usize> = bins.iter().chain(&neg_bins).map(|b| b / px).collect();
        spectrum_rows.sort_unstable();
        spectrum_rows.dedup();
        let phase_u = AxisPhases::new(basis.freqs.iter().map(|f| f.fu), w.dx, w.nx);
        let phase_v = AxisPhases::new(basis.freqs.iter().map(|f| f.fv), w.dy, w.ny);
        let mut by_bin: Vec<usize> = (0..bins.len()).collect();
        by_bin.sort_by_key(|&k| (bins[k], phase_u.index[k]));
        let (mut bin_runs, mut pair_runs, mut bin_pairs) = (Vec::new(), Vec::<(usize, usize)>::new(), Vec::<(usize, usize)>::new());
        for (j, &k) in by_bin.iter().enumerate() {
            match bin_runs.last_mut() {
                Some((b, _, _, end)) if *b == bins[k] => *end = j + 1,
                _ => {
                    bin_runs.push((bins[k], neg_bins[k], j, j + 1));
                    bin_pairs.push((pair_runs.len(), pair_runs.len()));
                }
            }
            match pair_runs.last_mut() {
                Some((start, end)) if j > 0 && bins[by_bin[*start]] == bins[k] && phase_u.index[by_bin[*start]] == phase_u.index[k] => *end = j + 1,
                _ => pair_runs.push((j, j + 1)),
            }
            bin_pairs.last_mut().expect("a bin run").1 = pair_runs.len();
        }
        let weight_rows = (0..transport.scene.ny).collect();
        Operator { transport, basis, fft: SceneFft::new(px, py), bins, spectrum_rows, weight_rows, by_bin, bin_runs, pair_runs, bin_pairs, phase_u, phase_v, offsets: basis.column_offsets() }
    }

    /// The wall phase rows (u, v) of wall cell n.
    fn phases_at(&self, n: usize) -> (&[Complex64], &[Complex64]) {
        let nx = self.transport.wall.nx;
        (self.phase_u.at(n % nx), self.phase_v.at(n / nx))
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
                buf[j * px + i].re = w[j * s.nx + i] as f64;
            }
        }
        self.fft.inverse_cropped(buf, scratch, px, Some(&self.weight_rows));
        let (pu, pv) = self.phases_at(n);
        for (k, g) in g.iter_mut().enumerate() {
            *g = buf[self.bins[k]] * wall_phase(pu, pv, &self.phase_u, &self.phase_v, k);
        }
    }

    /// Scratch space for `rows_into` (one per thread).
    pub fn row_workspace(&self) -> RowWorkspace {
        RowWorkspace::default()
    }

    /// The inverse scene FFT of wall cell n's weights plus i times wall cell n2's, into `ws.buf`
    /// (the padded scene spectrum: since both rows are real, G1 = (Z(k) + conj Z(-k)) / 2 and
    /// G2 = (Z(k) - conj Z(-k)) / 2i tell them apart).
    fn spectrum_into(&self, n: usize, n2: Option<usize>, ws: &mut RowWorkspace) {
        let (s, [px, py]) = (self.transport.scene, self.basis.scene_pad);
        let buf = &mut ws.buf;
        buf.clear();
        buf.resize(px * py, Complex64::default());
        let w1 = self.transport.row(n);
        let w2 = n2.map(|n2| self.transport.row(n2));
        for j in 0..s.ny {
            for i in 0..s.nx {
                let m = j * s.nx + i;
                buf[j * px + i] = Complex64::new(w1[m] as f64, w2.map_or(0.0, |w| w[m] as f64));
            }
        }
        self.fft.inverse_cropped(buf, &mut ws.scratch, px, Some(&self.weight_rows));
    }

    /// Fills `out` (rows n0..n0 + out.nrows(), all K columns) with that block of B.
    pub fn fill_rows(&self, n0: usize, out: faer::MatMut<'_, f64>) {
        let rows: Vec<usize> = (n0..n0 + out.nrows()).collect();
        self.fill_rows_at(&rows, out);
    }

    /// Fills row r of `out` (all K columns) with row `wall_rows[r]` of B (wall cell index).
    pub fn fill_rows_at(&self, wall_rows: &[usize], mut out: faer::MatMut<'_, f64>) {
        assert_eq!(wall_rows.len(), out.nrows(), "one output row per wall row");
        let nf = self.basis.freqs.len();
        let rows: Vec<Vec<f64>> = wall_rows
            .par_iter()
            .map_init(
                || (Vec::new(), Vec::new(), vec![Complex64::default(); nf]),
                |(buf, scratch, g), &n| {
                    self.g_row(n, buf, scratch, g);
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

    /// Complex coefficients of every channel (`complex_coefficients`), reordered by scene bin
    /// for `row_pairs`.
    pub fn by_bin(&self, complex: &[Vec<Complex64>]) -> Vec<Vec<Complex64>> {
        complex.iter().map(|c| self.by_bin.iter().map(|&k| c[k]).collect()).collect()
    }

    /// The coefficients (scene-bin order, up to three channels) summed per pair of components
    /// that share a scene bin and a u frequency, with the v phases of wall row j folded in:
    /// what `RowSynthesis::row` takes for that row.
    pub fn row_pairs(&self, j: usize, sorted: &[Vec<Complex64>], out: &mut Vec<[Complex64; 3]>) {
        let (pv, vi) = (self.phase_v.at(j), &self.phase_v.index);
        out.clear();
        out.extend(self.pair_runs.iter().map(|&(start, end)| {
            let mut acc = [Complex64::default(); 3];
            for t in start..end {
                let phase = pv[vi[self.by_bin[t]] as usize];
                for (a, c) in acc.iter_mut().zip(sorted) {
                    *a += c[t] * phase;
                }
            }
            acc
        }));
    }

    /// The light field of one colour channel seen from wall cell n, written into `out` (one value
    /// per scene cell), that the complex coefficients `c` stand for: the crop of an inverse scene
    /// FFT of the frequencies' wall-phased coefficients.
    pub fn view_into(&self, n: usize, c: &[Complex64], buf: &mut Vec<Complex64>, scratch: &mut Vec<Complex64>, out: &mut [f64]) {
        let s = self.transport.scene;
        let [px, py] = self.basis.scene_pad;
        let (pu, pv) = self.phases_at(n);
        buf.clear();
        buf.resize(px * py, Complex64::default());
        for k in 0..c.len() {
            buf[self.bins[k]] += c[k] * wall_phase(pu, pv, &self.phase_u, &self.phase_v, k);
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
pub(crate) mod tests {
    use super::*;
    use crate::prior::{select, PriorParams};
    use crate::rig::Rig;
    use std::path::Path;

    fn setup(depths: &str) -> (Transport, Basis) {
        sphere_rig([8.0, 6.0], [13, 10], depths, 60)
    }

    /// The basis tests' rig: a sphere between a wall of `wall_size` inches and `wall_cells`
    /// cells and a 7 x 5 scene, with `k` components over `depths`.
    pub(crate) fn sphere_rig(wall_size: [f64; 2], wall_cells: [usize; 2], depths: &str, k: usize) -> (Transport, Basis) {
        let ([w, h], [nx, ny]) = (wall_size, wall_cells);
        let text = format!(
            r#"{{"units":"inches","distance":10,"wall":{{"width":{w},"height":{h},"cells":[{nx},{ny}]}},
            "scene":{{"width":4,"height":3,"center":[0.5,0],"cells":[7,5]}},"depth_range":{depths},"visibility_supersample":1,
            "occluders":[{{"type":"sphere","center":[0.2,0.1,5],"radius":1}}]}}"#
        );
        let rig = Rig::from_json(&text, Path::new("t.json")).unwrap();
        let t = crate::transport::compute(&rig).unwrap();
        let b = select(&t.scene, &t.wall, &PriorParams::for_depths(rig.depth_range), k);
        (t, b)
    }

    /// Deterministic coefficients in [-1, 1) for K unknowns.
    pub(in crate::basis) fn coefficients(k: usize, seed: u64) -> Vec<f64> {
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
    fn views_of_one_to_three_channels_match_single_channel_views() {
        for depths in ["[0, 0.5]", "[0.3, 0.3]"] {
            let (t, b) = setup(depths);
            let op = Operator::new(&t, &b);
            let cs: Vec<Vec<Complex64>> = (1..=3).map(|seed| op.complex_coefficients(&coefficients(op.cols(), seed))).collect();
            let sorted = op.by_bin(&cs);
            let (mut buf, mut scratch, mut ws, mut pairs) = (Vec::new(), Vec::new(), ViewWorkspace::default(), Vec::new());
            let synth = op.row_synthesis();
            let m = t.n_scene();
            for n in [0, 17, t.n_wall() - 1] {
                let single: Vec<Vec<f64>> = cs.iter().map(|c| {
                    let mut v = vec![0.0; m];
                    op.view_into(n, c, &mut buf, &mut scratch, &mut v);
                    v
                }).collect();
                for channels in 1..=3 {
                    op.row_pairs(n / t.wall.nx, &sorted[..channels], &mut pairs);
                    let mut outs = vec![Vec::new(); channels];
                    synth.row(&pairs, channels, &mut ws, |i, c, view| {
                        if i == n % t.wall.nx {
                            outs[c] = view.to_vec();
                        }
                    });
                    for c in 0..channels {
                        for i in 0..m {
                            assert!((single[c][i] - outs[c][i]).abs() < 1e-12, "{depths} wall {n} channels {channels} channel {c} cell {i}");
                        }
                    }
                }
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

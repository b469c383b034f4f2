//! B in factored form, for the iterative solve: per wall cell u, only the scene spectrum
//! G(b, u) of its weights at the kept scene bins b (f32), and the wall phases of the kept
//! angular frequencies, separable along the wall's two axes. Entry (u, k) of B is
//! E_k(u) = G(b_k, u) e^{2 pi i f_u,k (u - u_0)} e^{2 pi i f_v,k (v - v_0)} (its real part in
//! the cosine column, its imaginary part in the sine column), formed on the fly.
//!
//! The products go line by line: wall rows (v fixed) or wall columns (u fixed), whichever is
//! less work (`Lines::cheaper`). Along rows, the v phase of each component is folded into its
//! coefficient once per row; the components that share a scene bin and a u frequency (a
//! "pair") are then one term, so a row costs (pairs) x (cells in the row) complex
//! multiply-adds, run along the row in 16-lane vectors (G and the u phases are stored with the
//! row's cells contiguous). Along columns the same with u and v swapped. At the paper's scale
//! the row pairs are 3,094 for K = 10^4 (5,000 frequencies) and G is 615 bins x 33,750 cells,
//! 166 MB against 1.35 GB for an explicit f32 B; at 4x (K = 10^5) 29,824 row pairs against
//! 24,009 column pairs (columns: 21 % less work, about 10 % less time per product), G 3.1 GB
//! against 54 GB.

use faer::linalg::matmul::triangular::{matmul as tri_matmul, BlockStructure};
use faer::{Accum, Mat, MatMut, MatRef, Par};
use rayon::prelude::*;
use rustfft::num_complex::Complex64;

use super::{Operator, Products};

/// What a pass over the lines computes.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Pass {
    /// t = B x (one value per wall cell and channel).
    Forward,
    /// w = B^T t, t given per wall cell.
    Adjoint,
    /// t = B x, then w = B^T t.
    Normal,
}

/// Lanes of the vectors along a line (lines are padded to a multiple).
const LANES: usize = 16;
/// Wall cells per block of the leading block's Gram matrix.
const GRAM_ROWS: usize = 2048;

/// Which way the products run along the wall: the "lines" whose cells are the vector lanes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Lines {
    /// Along the wall rows (u): pairs of (scene bin, u frequency), v phases folded per row.
    Rows,
    /// Along the wall columns (v): pairs of (scene bin, v frequency), u phases folded per column.
    Columns,
}

impl Lines {
    /// The way with less work per product: (pairs) x (lines) x (cells per line, padded to the
    /// lanes). At 4x the paper's grids (K = 10^5): rows 29,824 pairs x 300 x 464, columns
    /// 24,009 x 450 x 304 (21 % less).
    pub fn cheaper(wall: &crate::rig::Grid, basis: &crate::prior::Basis) -> Lines {
        let [rows, columns] = Lines::work(wall, basis);
        if columns < rows { Lines::Columns } else { Lines::Rows }
    }

    /// Complex multiply-adds of one pass over the wall for one column, along the rows and
    /// along the columns: (pairs) x (lines) x (cells per line, padded to the lanes).
    fn work(wall: &crate::rig::Grid, basis: &crate::prior::Basis) -> [u128; 2] {
        let pairs = |along: &dyn Fn(&crate::prior::Frequency) -> u64| basis.freqs.iter().map(|f| (f.kx, f.ky, along(f))).collect::<std::collections::HashSet<_>>().len() as u128;
        let pad = |n: usize| n.div_ceil(LANES) as u128 * LANES as u128;
        [pairs(&|f| f.fu.to_bits()) * wall.ny as u128 * pad(wall.nx), pairs(&|f| f.fv.to_bits()) * wall.nx as u128 * pad(wall.ny)]
    }

    /// Complex multiply-adds of one pass (B x or B^T y) for one column, the cheaper way: what a
    /// product of the factored B costs, for the solver's cost model.
    pub fn pass_work(wall: &crate::rig::Grid, basis: &crate::prior::Basis) -> f64 {
        let [rows, columns] = Lines::work(wall, basis);
        rows.min(columns) as f64
    }

    /// (cells per line, lines) of the wall.
    fn shape(self, wall: &crate::rig::Grid) -> (usize, usize) {
        match self {
            Lines::Rows => (wall.nx, wall.ny),
            Lines::Columns => (wall.ny, wall.nx),
        }
    }

    /// The wall cell at position p of line l, on a wall of `wall_nx` cells per row.
    fn cell(self, wall_nx: usize, l: usize, p: usize) -> usize {
        match self {
            Lines::Rows => l * wall_nx + p,
            Lines::Columns => p * wall_nx + l,
        }
    }
}

/// B as the scene spectra of the kept bins and separable wall phases (see the module docs).
pub struct FactoredB {
    /// Which way the lines run, and the wall's cells per row (to map line cells to wall cells).
    lines: Lines,
    wall_nx: usize,
    /// Cells per line and lines.
    nl: usize,
    n_lines: usize,
    /// nl rounded up to a multiple of LANES (the padding holds zeros).
    nlp: usize,
    /// Distinct kept scene bins.
    n_bins: usize,
    /// Re / Im G(b, u) at [(l * n_bins + b) * nlp + p] for the wall cell u at position p of line l.
    g_re: Vec<f32>,
    g_im: Vec<f32>,
    /// Re / Im of the phases along the lines at [a * nlp + p] for distinct frequency a along them.
    pa_re: Vec<f32>,
    pa_im: Vec<f32>,
    /// The phases across the lines at [l * n_fc + c] for distinct frequency c across them.
    pc: Vec<Complex64>,
    n_fc: usize,
    /// Per pair: its bin and its frequency along the lines.
    pair_bin: Vec<u32>,
    pair_fa: Vec<u32>,
    /// Per kept frequency: its pair, its frequency across the lines, its cosine column and
    /// whether it has a sine column.
    freq_pair: Vec<u32>,
    freq_fc: Vec<u32>,
    /// The frequencies in order of their pair (what the passes iterate over, so that the
    /// per-line folding reads and writes in sequence), with their pair and frequency across.
    by_pair: Vec<u32>,
    sorted_pair: Vec<u32>,
    sorted_fc: Vec<u32>,
    offsets: Vec<usize>,
    with_sin: Vec<bool>,
    /// Real unknowns K.
    cols: usize,
}

impl FactoredB {
    /// Builds the factored B from the FFT-structured operator, its lines the cheaper way
    /// (`Lines::cheaper`).
    pub fn build(op: &Operator<'_>) -> FactoredB {
        FactoredB::build_along(op, Lines::cheaper(&op.transport.wall, op.basis))
    }

    /// Builds the factored B with its lines along `lines`: one complex scene FFT per two wall
    /// cells (parallel over lines).
    pub fn build_along(op: &Operator<'_>, lines: Lines) -> FactoredB {
        let wall = op.transport.wall;
        let (nl, n_lines) = lines.shape(&wall);
        let cell = |l: usize, p: usize| lines.cell(wall.nx, l, p);
        let nlp = nl.div_ceil(LANES) * LANES;
        let nf = op.basis.freqs.len();
        let n_bins = op.bin_runs.len();
        let (along, across) = match lines {
            Lines::Rows => (&op.phase_u, &op.phase_v),
            Lines::Columns => (&op.phase_v, &op.phase_u),
        };
        // Pairs: the frequencies sorted by (scene bin, frequency along the lines), bin by bin
        // in the operator's bin order.
        let mut bin_of = vec![0u32; nf];
        for (b, &(_, _, start, end)) in op.bin_runs.iter().enumerate() {
            op.by_bin[start..end].iter().for_each(|&k| bin_of[k] = b as u32);
        }
        let key = |k: u32| (bin_of[k as usize], along.index[k as usize]);
        let mut by_pair: Vec<u32> = (0..nf as u32).collect();
        by_pair.sort_by_key(|&k| key(k));
        let mut freq_pair = vec![0u32; nf];
        let (mut pair_bin, mut pair_fa) = (Vec::new(), Vec::new());
        for (t, &k) in by_pair.iter().enumerate() {
            if t == 0 || key(by_pair[t - 1]) != key(k) {
                pair_bin.push(bin_of[k as usize]);
                pair_fa.push(along.index[k as usize]);
            }
            freq_pair[k as usize] = (pair_bin.len() - 1) as u32;
        }
        let sorted_pair = by_pair.iter().map(|&k| freq_pair[k as usize]).collect();
        let sorted_fc = by_pair.iter().map(|&k| across.index[k as usize]).collect();
        let (mut pa_re, mut pa_im) = (vec![0f32; along.distinct * nlp], vec![0f32; along.distinct * nlp]);
        for p in 0..nl {
            for (a, ph) in along.at(p).iter().enumerate() {
                pa_re[a * nlp + p] = ph.re as f32;
                pa_im[a * nlp + p] = ph.im as f32;
            }
        }
        let slab = n_bins * nlp;
        let (mut g_re, mut g_im) = (vec![0f32; n_lines * slab], vec![0f32; n_lines * slab]);
        g_re.par_chunks_mut(slab).zip(g_im.par_chunks_mut(slab)).enumerate().for_each_init(
            || op.row_workspace(),
            |ws, (l, (gr, gi))| {
                for p in (0..nl).step_by(2) {
                    let second = p + 1 < nl;
                    op.spectrum_into(cell(l, p), second.then(|| cell(l, p + 1)), ws);
                    for (b, &(bin, neg, _, _)) in op.bin_runs.iter().enumerate() {
                        let (z, zn) = (ws.buf[bin], ws.buf[neg].conj());
                        // Z = G1 + i G2 with G1, G2 Hermitian (see `Operator::spectrum_into`).
                        let g1 = if second { (z + zn) * 0.5 } else { z };
                        gr[b * nlp + p] = g1.re as f32;
                        gi[b * nlp + p] = g1.im as f32;
                        if second {
                            let g2 = (z - zn) * Complex64::new(0.0, -0.5);
                            gr[b * nlp + p + 1] = g2.re as f32;
                            gi[b * nlp + p + 1] = g2.im as f32;
                        }
                    }
                }
            },
        );
        FactoredB {
            lines,
            wall_nx: wall.nx,
            nl,
            n_lines,
            nlp,
            n_bins,
            g_re,
            g_im,
            pa_re,
            pa_im,
            pc: across.table.clone(),
            n_fc: across.distinct,
            pair_bin,
            pair_fa,
            freq_pair,
            freq_fc: across.index.clone(),
            by_pair,
            sorted_pair,
            sorted_fc,
            offsets: op.offsets.clone(),
            with_sin: op.basis.freqs.iter().map(|f| f.with_sin).collect(),
            cols: op.cols(),
        }
    }

    /// Bytes the factored B of `basis` on `wall` takes (G, the phase tables, the bookkeeping
    /// and the explicit rows of a leading Gram block of `leading` columns), its lines the way
    /// `build` takes them.
    pub fn bytes_for(wall: &crate::rig::Grid, basis: &crate::prior::Basis, leading: usize) -> u128 {
        let lines = Lines::cheaper(wall, basis);
        let (nl, n_lines) = lines.shape(wall);
        let nlp = nl.div_ceil(LANES) * LANES;
        let distinct = |key: &dyn Fn(&crate::prior::Frequency) -> [u64; 2]| basis.freqs.iter().map(key).collect::<std::collections::HashSet<_>>().len() as u128;
        let bins = distinct(&|f| [f.kx as u64, f.ky as u64]);
        let (fu, fv) = (distinct(&|f| [f.fu.to_bits(), 0]), distinct(&|f| [f.fv.to_bits(), 0]));
        let (fa, fc) = if lines == Lines::Rows { (fu, fv) } else { (fv, fu) };
        let lead = leading as u128;
        8 * (n_lines as u128 * nlp as u128 * bins + fa * nlp as u128) + 16 * n_lines as u128 * fc + 64 * basis.freqs.len() as u128 + 4 * lead * GRAM_ROWS as u128
    }

    /// The wall cell at position p of line l.
    fn cell(&self, l: usize, p: usize) -> usize {
        self.lines.cell(self.wall_nx, l, p)
    }

    /// t (line order, C values per cell) into out (N x C, wall order).
    fn to_wall_order(&self, t: &[f32], c: usize, mut out: MatMut<'_, f32>) {
        if self.lines == Lines::Rows {
            return out.copy_from(MatRef::from_row_major_slice(t, self.rows(), c));
        }
        for (n, v) in t.chunks_exact(c).enumerate() {
            let cell = self.cell(n / self.nl, n % self.nl);
            v.iter().enumerate().for_each(|(ch, &v)| out[(cell, ch)] = v);
        }
    }

    /// y (N x C, wall order) in line order, C values per cell.
    fn line_order(&self, y: MatRef<'_, f32>) -> Vec<f32> {
        let c = y.ncols();
        (0..self.rows()).flat_map(|n| (0..c).map(move |ch| (n, ch))).map(|(n, ch)| y[(self.cell(n / self.nl, n % self.nl), ch)]).collect()
    }

    /// Distinct kept scene bins and pairs (bin, frequency along the lines): the sizes behind the cost.
    pub fn sizes(&self) -> (usize, usize) {
        (self.n_bins, self.pair_bin.len())
    }

    /// The complex coefficient z_k = a_k - i b_k of every frequency for channels c0..c0 + CH of
    /// x (K x C), in pair order (`by_pair`).
    fn folded_input<const CH: usize>(&self, x: MatRef<'_, f32>, c0: usize) -> Vec<[[f64; 2]; CH]> {
        self.by_pair
            .iter()
            .map(|&k| {
                let k = k as usize;
                let o = self.offsets[k];
                std::array::from_fn(|ch| [x[(o, c0 + ch)] as f64, if self.with_sin[k] { -(x[(o + 1, c0 + ch)] as f64) } else { 0.0 }])
            })
            .collect()
    }

    /// One pass over the lines for channels c0..c0 + CH: `t` (N x C, line order) is written by
    /// Forward and Normal (B x) and read by Adjoint; returns w_k = sum_u t(u) E_k(u) per
    /// frequency (in pair order) for Adjoint and Normal.
    fn pass<const CH: usize>(&self, z: &[[[f64; 2]; CH]], t: &mut [f32], c: usize, c0: usize, which: Pass) -> Vec<[[f64; 2]; CH]> {
        let (nx, nf, np) = (self.nl, self.offsets.len(), self.pair_bin.len());
        let want_w = which != Pass::Forward;
        let zeros = || if want_w { vec![[[0.0; 2]; CH]; nf] } else { Vec::new() };
        let scratch = || RowScratch { z: vec![[0.0; 2]; np * CH], s: vec![[0.0; 2]; np * CH], row: vec![0.0; CH * self.nlp], m: vec![0.0; 2 * self.nlp] };
        t.par_chunks_mut(nx * c)
            .enumerate()
            .fold(
                || (scratch(), zeros()),
                |(mut ws, mut w), (j, t_row)| {
                    self.row::<CH>(j, z, t_row, c, c0, which, &mut ws, &mut w);
                    (ws, w)
                },
            )
            .map(|(_, w)| w)
            .reduce(zeros, |mut a, b| {
                if a.is_empty() {
                    return b;
                }
                for (a, b) in a.iter_mut().zip(&b) {
                    for ch in 0..CH {
                        a[ch][0] += b[ch][0];
                        a[ch][1] += b[ch][1];
                    }
                }
                a
            })
    }

    /// Line j of a pass.
    #[allow(clippy::too_many_arguments)]
    fn row<const CH: usize>(&self, j: usize, z: &[[[f64; 2]; CH]], t_row: &mut [f32], c: usize, c0: usize, which: Pass, ws: &mut RowScratch, w: &mut [[[f64; 2]; CH]]) {
        let (nx, nlp) = (self.nl, self.nlp);
        let pc = &self.pc[j * self.n_fc..(j + 1) * self.n_fc];
        if which != Pass::Adjoint {
            // Z_p = sum over the pair's frequencies of z_k e^{2 pi i f_v,k (v_j - v_0)}. The
            // frequencies come in pair order (`by_pair`: every pair's a run, the pairs ascending
            // from 0), so each sum stays in registers and is written once.
            let mut acc = [[0.0f64; 2]; CH];
            let mut current = 0usize;
            let mut flush = |p: usize, acc: &[[f64; 2]; CH]| {
                for ch in 0..CH {
                    ws.z[p * CH + ch] = [acc[ch][0] as f32, acc[ch][1] as f32];
                }
            };
            for ((zk, &c), &p) in z.iter().zip(&self.sorted_fc).zip(&self.sorted_pair) {
                let (ph, p) = (pc[c as usize], p as usize);
                if p != current {
                    flush(current, &acc);
                    (acc, current) = ([[0.0; 2]; CH], p);
                }
                for ch in 0..CH {
                    acc[ch][0] += zk[ch][0] * ph.re - zk[ch][1] * ph.im;
                    acc[ch][1] += zk[ch][0] * ph.im + zk[ch][1] * ph.re;
                }
            }
            if !z.is_empty() {
                flush(current, &acc);
            }
            self.dispatch_row::<CH>(&self.tables(j), ws, Pass::Forward);
            for i in 0..nx {
                for ch in 0..CH {
                    t_row[i * c + c0 + ch] = ws.row[ch * nlp + i];
                }
            }
        }
        if which != Pass::Forward {
            ws.row.fill(0.0);
            for i in 0..nx {
                for ch in 0..CH {
                    ws.row[ch * nlp + i] = t_row[i * c + c0 + ch];
                }
            }
            self.dispatch_row::<CH>(&self.tables(j), ws, Pass::Adjoint);
            // w_k += e^{2 pi i f_v,k (v_j - v_0)} S_p.
            for ((wk, &c), &p) in w.iter_mut().zip(&self.sorted_fc).zip(&self.sorted_pair) {
                let ph = pc[c as usize];
                let s = &ws.s[p as usize * CH..];
                for ch in 0..CH {
                    let (sr, si) = (s[ch][0] as f64, s[ch][1] as f64);
                    wk[ch][0] += sr * ph.re - si * ph.im;
                    wk[ch][1] += sr * ph.im + si * ph.re;
                }
            }
        }
    }

    /// The tables of line j.
    fn tables(&self, j: usize) -> RowTables<'_> {
        let slab = self.n_bins * self.nlp;
        RowTables { gr: &self.g_re[j * slab..(j + 1) * slab], gi: &self.g_im[j * slab..(j + 1) * slab], pr: &self.pa_re, pi: &self.pa_im }
    }

    /// Runs a pass over the channels of t, three at a time; returns w per channel and frequency.
    /// Many columns at once go through `pass_wide` (one matrix product per chunk of pairs).
    fn pass_all(&self, x: Option<MatRef<'_, f32>>, t: &mut [f32], c: usize, which: Pass) -> Vec<Vec<[f64; 2]>> {
        if c >= wide::WIDE {
            return self.pass_wide(x, t, c, which);
        }
        let mut w = vec![Vec::new(); c];
        let mut c0 = 0;
        while c0 < c {
            let cs = (c - c0).min(3);
            macro_rules! run {
                ($ch:literal) => {{
                    let z = x.map(|x| self.folded_input::<$ch>(x, c0)).unwrap_or_default();
                    let out = self.pass::<$ch>(&z, t, c, c0, which);
                    if which != Pass::Forward {
                        for ch in 0..$ch {
                            w[c0 + ch] = out.iter().map(|v| v[ch]).collect();
                        }
                    }
                }};
            }
            match cs {
                1 => run!(1),
                2 => run!(2),
                _ => run!(3),
            }
            c0 += cs;
        }
        w
    }

    /// Writes w (per frequency in pair order, complex) into the real columns of out (K x C).
    fn unfold(&self, w: &[Vec<[f64; 2]>], mut out: MatMut<'_, f32>) {
        for (ch, wc) in w.iter().enumerate() {
            for (&k, v) in self.by_pair.iter().zip(wc) {
                let k = k as usize;
                out[(self.offsets[k], ch)] = v[0] as f32;
                if self.with_sin[k] {
                    out[(self.offsets[k] + 1, ch)] = v[1] as f32;
                }
            }
        }
    }

    /// E_k(u) for the frequencies `ks` at the n-th wall cell in line order (position n % nl of
    /// line n / nl; into `out`, one per frequency).
    fn entries_at(&self, n: usize, ks: &[usize], out: &mut [Complex64]) {
        let (i, j) = (n % self.nl, n / self.nl);
        for (o, &k) in out.iter_mut().zip(ks) {
            let p = self.freq_pair[k] as usize;
            let (b, a) = (self.pair_bin[p] as usize, self.pair_fa[p] as usize);
            let g = (j * self.n_bins + b) * self.nlp + i;
            let gu = Complex64::new(self.g_re[g] as f64, self.g_im[g] as f64) * Complex64::new(self.pa_re[a * self.nlp + i] as f64, self.pa_im[a * self.nlp + i] as f64);
            *o = gu * self.pc[j * self.n_fc + self.freq_fc[k] as usize];
        }
    }
}

impl Products for FactoredB {
    fn rows(&self) -> usize {
        self.nl * self.n_lines
    }

    fn cols(&self) -> usize {
        self.cols
    }

    fn apply(&self, x: MatRef<'_, f32>, out: MatMut<'_, f32>) {
        let c = x.ncols();
        let mut t = vec![0f32; self.rows() * c];
        self.pass_all(Some(x), &mut t, c, Pass::Forward);
        self.to_wall_order(&t, c, out);
    }

    fn apply_adjoint(&self, y: MatRef<'_, f32>, out: MatMut<'_, f32>) {
        let c = y.ncols();
        let mut t = self.line_order(y);
        let w = self.pass_all(None, &mut t, c, Pass::Adjoint);
        self.unfold(&w, out);
    }

    fn apply_normal(&self, x: MatRef<'_, f32>) -> (Mat<f32>, Mat<f32>) {
        let c = x.ncols();
        let mut t = vec![0f32; self.rows() * c];
        let w = self.pass_all(Some(x), &mut t, c, Pass::Normal);
        let mut btbx = Mat::zeros(self.cols, c);
        self.unfold(&w, btbx.as_mut());
        let mut bx = Mat::zeros(self.rows(), c);
        self.to_wall_order(&t, c, bx.as_mut());
        (btbx, bx)
    }

    /// |Re E_k|^2 and |Im E_k|^2 summed over the wall: (sum |G|^2 +- Re sum E_k^2) / 2, where
    /// sum_u E_k^2 = sum_v e^{4 pi i f_v (v - v_0)} sum_u G(b_k, u)^2 e^{4 pi i f_u (u - u_0)}:
    /// per row, the adjoint's inner loops run on the squared tables with a row of ones.
    fn column_norms_squared(&self) -> Vec<f64> {
        let (nx, nlp, nf, np) = (self.nl, self.nlp, self.offsets.len(), self.pair_bin.len());
        let squared = |re: &[f32], im: &[f32]| -> (Vec<f32>, Vec<f32>) { (re.iter().zip(im).map(|(r, i)| r * r - i * i).collect(), re.iter().zip(im).map(|(r, i)| 2.0 * r * i).collect()) };
        let (pr, pi) = squared(&self.pa_re, &self.pa_im);
        let zeros = || (vec![0.0f64; nf], vec![Complex64::default(); nf]);
        let (power, squares) = (0..self.n_lines)
            .into_par_iter()
            .fold(
                || (zeros(), RowScratch { z: Vec::new(), s: vec![[0.0; 2]; np], row: (0..nlp).map(|i| if i < nx { 1.0 } else { 0.0 }).collect(), m: vec![0.0; 2 * nlp] }),
                |((mut power, mut square), mut ws), j| {
                    let t = self.tables(j);
                    let (gr, gi) = squared(t.gr, t.gi);
                    self.dispatch_row::<1>(&RowTables { gr: &gr, gi: &gi, pr: &pr, pi: &pi }, &mut ws, Pass::Adjoint);
                    let bin_power: Vec<f64> = t.gr.chunks_exact(nlp).zip(t.gi.chunks_exact(nlp)).map(|(r, i)| r.iter().zip(i).map(|(r, i)| (r * r + i * i) as f64).sum()).collect();
                    for k in 0..nf {
                        let p = self.freq_pair[k] as usize;
                        power[k] += bin_power[self.pair_bin[p] as usize];
                        let ph = self.pc[j * self.n_fc + self.freq_fc[k] as usize];
                        square[k] += Complex64::new(ws.s[p][0] as f64, ws.s[p][1] as f64) * ph * ph;
                    }
                    ((power, square), ws)
                },
            )
            .map(|(acc, _)| acc)
            .reduce(zeros, |(mut a, mut b), (c, d)| {
                a.iter_mut().zip(&c).for_each(|(a, c)| *a += c);
                b.iter_mut().zip(&d).for_each(|(b, d)| *b += d);
                (a, b)
            });
        let mut norms = vec![0.0; self.cols];
        for k in 0..nf {
            let (p, re2) = (power[k], squares[k].re);
            norms[self.offsets[k]] = ((p + re2) / 2.0).max(0.0);
            if self.with_sin[k] {
                norms[self.offsets[k] + 1] = ((p - re2) / 2.0).max(0.0);
            }
        }
        norms
    }

    /// B_L^T B_L of the leading L columns: blocks of wall cells made explicit (f32), their
    /// lower-triangular products accumulated.
    fn leading_gram(&self, l: usize) -> Mat<f64> {
        let l = l.min(self.cols);
        let ks: Vec<usize> = (0..self.offsets.len()).filter(|&k| self.offsets[k] < l).collect();
        let mut btb = Mat::<f32>::zeros(l, l);
        let n = self.rows();
        let mut block = vec![0f32; l * GRAM_ROWS.min(n)];
        for n0 in (0..n).step_by(GRAM_ROWS) {
            let rows = GRAM_ROWS.min(n - n0);
            block[..l * rows].par_chunks_mut(l).enumerate().for_each_init(
                || vec![Complex64::default(); ks.len()],
                |e, (r, col)| {
                    self.entries_at(n0 + r, &ks, e);
                    for (&k, v) in ks.iter().zip(e.iter()) {
                        let o = self.offsets[k];
                        col[o] = v.re as f32;
                        if self.with_sin[k] && o + 1 < l {
                            col[o + 1] = v.im as f32;
                        }
                    }
                },
            );
            let bt = MatRef::from_column_major_slice(&block[..l * rows], l, rows);
            tri_matmul(btb.as_mut(), BlockStructure::TriangularLower, Accum::Add, bt, BlockStructure::Rectangular, bt.transpose(), BlockStructure::Rectangular, 1.0, Par::rayon(0));
        }
        Mat::from_fn(l, l, |i, j| btb[(i, j)] as f64)
    }
}

#[cfg(test)]
#[path = "factored_tests.rs"]
mod tests;

#[path = "factored_kernels.rs"]
mod kernels;
#[path = "factored_wide.rs"]
mod wide;
use kernels::{RowScratch, RowTables};

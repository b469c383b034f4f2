//! B in factored form, for the iterative solve: per wall cell u, only the scene spectrum
//! G(b, u) of its weights at the kept scene bins b (f32), and the wall phases of the kept
//! angular frequencies, separable along the wall's two axes. Entry (u, k) of B is
//! E_k(u) = G(b_k, u) e^{2 pi i f_u,k (u - u_0)} e^{2 pi i f_v,k (v - v_0)} (its real part in
//! the cosine column, its imaginary part in the sine column), formed on the fly.
//!
//! The products go wall row by wall row (v fixed). The v phase of each component is folded
//! into its coefficient once per row; the components that share a scene bin and a u frequency
//! (a "pair") are then one term, so a row costs (pairs) x (cells in the row) complex
//! multiply-adds, run along the row in 16-lane vectors (G and the u phases are stored with the
//! row's cells contiguous). At the paper's scale the pairs are 3,094 for K = 10^4 (5,000
//! frequencies) and G is 615 bins x 33,750 cells, 166 MB against 1.35 GB for an explicit f32 B;
//! at 4x (K = 10^5) 29,824 pairs and 3.1 GB against 54 GB.

use faer::linalg::matmul::triangular::{matmul as tri_matmul, BlockStructure};
use faer::{Accum, Mat, MatMut, MatRef, Par};
use rayon::prelude::*;
use rustfft::num_complex::Complex64;

use super::{Operator, Products};

/// What a pass over the wall rows computes.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Pass {
    /// t = B x (one value per wall cell and channel).
    Forward,
    /// w = B^T t, t given per wall cell.
    Adjoint,
    /// t = B x, then w = B^T t.
    Normal,
}

/// Lanes of the vectors along a wall row (rows are padded to a multiple).
const LANES: usize = 16;
/// Wall cells per block of the leading block's Gram matrix.
const GRAM_ROWS: usize = 2048;

/// B as the scene spectra of the kept bins and separable wall phases (see the module docs).
pub struct FactoredB {
    /// Wall cells per row (u axis) and rows (v axis).
    nx: usize,
    ny: usize,
    /// nx rounded up to a multiple of LANES (the padding holds zeros).
    nxp: usize,
    /// Distinct kept scene bins.
    n_bins: usize,
    /// Re / Im G(b, u) at [(j * n_bins + b) * nxp + i] for wall cell u = (i, j).
    g_re: Vec<f32>,
    g_im: Vec<f32>,
    /// Re / Im of the u phases at [a * nxp + i] for distinct u frequency a.
    pu_re: Vec<f32>,
    pu_im: Vec<f32>,
    /// The v phases at [j * n_fv + c] for distinct v frequency c.
    pv: Vec<Complex64>,
    n_fv: usize,
    /// Per pair: its bin and its u frequency.
    pair_bin: Vec<u32>,
    pair_fu: Vec<u32>,
    /// Per kept frequency: its pair, its v frequency, its cosine column and whether it has a sine column.
    freq_pair: Vec<u32>,
    freq_fv: Vec<u32>,
    /// The frequencies in order of their pair (what the passes iterate over, so that the
    /// per-row folding reads and writes in sequence), with their pair and v frequency.
    by_pair: Vec<u32>,
    sorted_pair: Vec<u32>,
    sorted_fv: Vec<u32>,
    offsets: Vec<usize>,
    with_sin: Vec<bool>,
    /// Real unknowns K.
    cols: usize,
}

/// What the inner loops of one wall row read: G of the row's cells (bins x nxp, Re and Im) and
/// the u phase tables (distinct u frequencies x nxp).
struct RowTables<'t> {
    gr: &'t [f32],
    gi: &'t [f32],
    pr: &'t [f32],
    pi: &'t [f32],
}

/// Per-row scratch of a pass: the folded coefficients and the accumulators of each pair, and
/// the row's values per channel.
struct RowScratch {
    zp: Vec<[f64; 2]>,
    z: Vec<[f32; 2]>,
    s: Vec<[f32; 2]>,
    row: Vec<f32>,
    m: Vec<f32>,
}

impl FactoredB {
    /// Builds the factored B from the FFT-structured operator: one complex scene FFT per two
    /// wall cells (parallel over wall rows).
    pub fn build(op: &Operator<'_>) -> FactoredB {
        let wall = op.transport.wall;
        let (nx, ny) = (wall.nx, wall.ny);
        let nxp = nx.div_ceil(LANES) * LANES;
        let nf = op.basis.freqs.len();
        let n_bins = op.bin_runs.len();
        // The operator's pairs: `by_bin` is sorted by (scene bin, u frequency), so its runs of
        // one pair are in pair order, bin by bin.
        let mut freq_pair = vec![0u32; nf];
        let (mut pair_bin, mut pair_fu) = (Vec::with_capacity(op.pair_runs.len()), Vec::with_capacity(op.pair_runs.len()));
        for (b, &(p0, p1)) in op.bin_pairs.iter().enumerate() {
            for p in p0..p1 {
                let (start, end) = op.pair_runs[p];
                pair_bin.push(b as u32);
                pair_fu.push(op.phase_u.index[op.by_bin[start]]);
                for &k in &op.by_bin[start..end] {
                    freq_pair[k] = p as u32;
                }
            }
        }
        let by_pair: Vec<u32> = op.by_bin.iter().map(|&k| k as u32).collect();
        let sorted_pair = by_pair.iter().map(|&k| freq_pair[k as usize]).collect();
        let sorted_fv = by_pair.iter().map(|&k| op.phase_v.index[k as usize]).collect();
        let (n_fu, n_fv) = (op.phase_u.distinct, op.phase_v.distinct);
        let (mut pu_re, mut pu_im) = (vec![0f32; n_fu * nxp], vec![0f32; n_fu * nxp]);
        for i in 0..nx {
            for (a, p) in op.phase_u.at(i).iter().enumerate() {
                pu_re[a * nxp + i] = p.re as f32;
                pu_im[a * nxp + i] = p.im as f32;
            }
        }
        let slab = n_bins * nxp;
        let (mut g_re, mut g_im) = (vec![0f32; ny * slab], vec![0f32; ny * slab]);
        g_re.par_chunks_mut(slab).zip(g_im.par_chunks_mut(slab)).enumerate().for_each_init(
            || op.row_workspace(),
            |ws, (j, (gr, gi))| {
                for i in (0..nx).step_by(2) {
                    let n = j * nx + i;
                    let second = i + 1 < nx;
                    op.spectrum_into(n, second.then_some(n + 1), ws);
                    for (b, &(bin, neg, _, _)) in op.bin_runs.iter().enumerate() {
                        let (z, zn) = (ws.buf[bin], ws.buf[neg].conj());
                        // Z = G1 + i G2 with G1, G2 Hermitian (see `Operator::spectrum_into`).
                        let g1 = if second { (z + zn) * 0.5 } else { z };
                        gr[b * nxp + i] = g1.re as f32;
                        gi[b * nxp + i] = g1.im as f32;
                        if second {
                            let g2 = (z - zn) * Complex64::new(0.0, -0.5);
                            gr[b * nxp + i + 1] = g2.re as f32;
                            gi[b * nxp + i + 1] = g2.im as f32;
                        }
                    }
                }
            },
        );
        FactoredB {
            nx,
            ny,
            nxp,
            n_bins,
            g_re,
            g_im,
            pu_re,
            pu_im,
            pv: op.phase_v.table.clone(),
            n_fv,
            pair_bin,
            pair_fu,
            freq_pair,
            freq_fv: op.phase_v.index.clone(),
            by_pair,
            sorted_pair,
            sorted_fv,
            offsets: op.offsets.clone(),
            with_sin: op.basis.freqs.iter().map(|f| f.with_sin).collect(),
            cols: op.cols(),
        }
    }

    /// Bytes the factored B of `basis` on `wall` takes (G, the phase tables, the bookkeeping
    /// and the leading Gram block's explicit rows).
    pub fn bytes_for(wall: &crate::rig::Grid, basis: &crate::prior::Basis) -> u128 {
        let nxp = wall.nx.div_ceil(LANES) * LANES;
        let distinct = |key: &dyn Fn(&crate::prior::Frequency) -> [u64; 2]| basis.freqs.iter().map(key).collect::<std::collections::HashSet<_>>().len() as u128;
        let bins = distinct(&|f| [f.kx as u64, f.ky as u64]);
        let (fu, fv) = (distinct(&|f| [f.fu.to_bits(), 0]), distinct(&|f| [f.fv.to_bits(), 0]));
        let lead = crate::solve::leading_for(basis.n_real) as u128;
        8 * (wall.ny as u128 * nxp as u128 * bins + fu * nxp as u128) + 16 * wall.ny as u128 * fv + 64 * basis.freqs.len() as u128 + 4 * lead * GRAM_ROWS as u128
    }

    /// Distinct kept scene bins and pairs (bin, u frequency): the sizes behind the cost.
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

    /// One pass over the wall rows for channels c0..c0 + CH: `t` (N x C row-major) is written by
    /// Forward and Normal (B x) and read by Adjoint; returns w_k = sum_u t(u) E_k(u) per
    /// frequency (in pair order) for Adjoint and Normal.
    fn pass<const CH: usize>(&self, z: &[[[f64; 2]; CH]], t: &mut [f32], c: usize, c0: usize, which: Pass) -> Vec<[[f64; 2]; CH]> {
        let (nx, nf, np) = (self.nx, self.offsets.len(), self.pair_bin.len());
        let want_w = which != Pass::Forward;
        let zeros = || if want_w { vec![[[0.0; 2]; CH]; nf] } else { Vec::new() };
        let scratch = || RowScratch { zp: vec![[0.0; 2]; np * CH], z: vec![[0.0; 2]; np * CH], s: vec![[0.0; 2]; np * CH], row: vec![0.0; CH * self.nxp], m: vec![0.0; 2 * self.nxp] };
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

    /// Wall row j of a pass.
    #[allow(clippy::too_many_arguments)]
    fn row<const CH: usize>(&self, j: usize, z: &[[[f64; 2]; CH]], t_row: &mut [f32], c: usize, c0: usize, which: Pass, ws: &mut RowScratch, w: &mut [[[f64; 2]; CH]]) {
        let (nx, nxp) = (self.nx, self.nxp);
        let pv = &self.pv[j * self.n_fv..(j + 1) * self.n_fv];
        if which != Pass::Adjoint {
            // Z_p = sum over the pair's frequencies of z_k e^{2 pi i f_v,k (v_j - v_0)}.
            ws.zp.fill([0.0; 2]);
            for ((zk, &c), &p) in z.iter().zip(&self.sorted_fv).zip(&self.sorted_pair) {
                let (ph, p) = (pv[c as usize], p as usize);
                for ch in 0..CH {
                    let acc = &mut ws.zp[p * CH + ch];
                    acc[0] += zk[ch][0] * ph.re - zk[ch][1] * ph.im;
                    acc[1] += zk[ch][0] * ph.im + zk[ch][1] * ph.re;
                }
            }
            for (dst, src) in ws.z.iter_mut().zip(&ws.zp) {
                *dst = [src[0] as f32, src[1] as f32];
            }
            self.dispatch_row::<CH>(&self.tables(j), ws, Pass::Forward);
            for i in 0..nx {
                for ch in 0..CH {
                    t_row[i * c + c0 + ch] = ws.row[ch * nxp + i];
                }
            }
        }
        if which != Pass::Forward {
            ws.row.fill(0.0);
            for i in 0..nx {
                for ch in 0..CH {
                    ws.row[ch * nxp + i] = t_row[i * c + c0 + ch];
                }
            }
            self.dispatch_row::<CH>(&self.tables(j), ws, Pass::Adjoint);
            // w_k += e^{2 pi i f_v,k (v_j - v_0)} S_p.
            for ((wk, &c), &p) in w.iter_mut().zip(&self.sorted_fv).zip(&self.sorted_pair) {
                let ph = pv[c as usize];
                let s = &ws.s[p as usize * CH..];
                for ch in 0..CH {
                    let (sr, si) = (s[ch][0] as f64, s[ch][1] as f64);
                    wk[ch][0] += sr * ph.re - si * ph.im;
                    wk[ch][1] += sr * ph.im + si * ph.re;
                }
            }
        }
    }

    /// The tables of wall row j.
    fn tables(&self, j: usize) -> RowTables<'_> {
        let slab = self.n_bins * self.nxp;
        RowTables { gr: &self.g_re[j * slab..(j + 1) * slab], gi: &self.g_im[j * slab..(j + 1) * slab], pr: &self.pu_re, pi: &self.pu_im }
    }

    /// The inner loops of one row on the best instruction set the processor has.
    fn dispatch_row<const CH: usize>(&self, tab: &RowTables<'_>, ws: &mut RowScratch, which: Pass) {
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx512f") {
                // SAFETY: the processor has AVX-512F (checked just above).
                return unsafe { self.row_avx512::<CH>(tab, ws, which) };
            }
            if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
                // SAFETY: the processor has AVX2 and FMA (checked just above).
                return unsafe { self.row_avx2::<CH>(tab, ws, which) };
            }
        }
        self.row_loops::<CH>(tab, ws, which)
    }

    /// `row_loops` written with AVX-512 intrinsics: the compiler does not keep the adjoint's
    /// accumulators in vector registers on its own (measured 4.6 s against 0.9 s per B^T B x at 4x).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn row_avx512<const CH: usize>(&self, tab: &RowTables<'_>, ws: &mut RowScratch, which: Pass) {
        use std::arch::x86_64::*;
        let nxp = self.nxp;
        assert!(ws.row.len() >= CH * nxp && (which != Pass::Forward || ws.z.len() >= self.pair_bin.len() * CH) && ws.s.len() >= self.pair_bin.len() * CH);
        if which == Pass::Forward {
            ws.row.fill(0.0);
        }
        let row = ws.row.as_mut_ptr();
        for (p, (&b, &a)) in self.pair_bin.iter().zip(&self.pair_fu).enumerate() {
            let (g, u) = (b as usize * nxp, a as usize * nxp);
            let (gr, gi, pr, pi) = (&tab.gr[g..g + nxp], &tab.gi[g..g + nxp], &tab.pr[u..u + nxp], &tab.pi[u..u + nxp]);
            // SAFETY: every slice above holds nxp = (nxp / LANES) * LANES values and ws.row
            // CH * nxp (asserted), so each 16-lane load and store at o * LANES is in bounds; the
            // processor has AVX-512F (the caller checked).
            unsafe {
                let m_at = |o: usize| {
                    let (vgr, vgi) = (_mm512_loadu_ps(gr.as_ptr().add(o)), _mm512_loadu_ps(gi.as_ptr().add(o)));
                    let (vpr, vpi) = (_mm512_loadu_ps(pr.as_ptr().add(o)), _mm512_loadu_ps(pi.as_ptr().add(o)));
                    (_mm512_fmsub_ps(vgr, vpr, _mm512_mul_ps(vgi, vpi)), _mm512_fmadd_ps(vgr, vpi, _mm512_mul_ps(vgi, vpr)))
                };
                if which == Pass::Forward {
                    let zr: [__m512; CH] = std::array::from_fn(|ch| _mm512_set1_ps(ws.z[p * CH + ch][0]));
                    let zi: [__m512; CH] = std::array::from_fn(|ch| _mm512_set1_ps(ws.z[p * CH + ch][1]));
                    for o in (0..nxp).step_by(LANES) {
                        let (mr, mi) = m_at(o);
                        for ch in 0..CH {
                            let out = row.add(ch * nxp + o);
                            _mm512_storeu_ps(out, _mm512_fnmadd_ps(mi, zi[ch], _mm512_fmadd_ps(mr, zr[ch], _mm512_loadu_ps(out))));
                        }
                    }
                } else {
                    let mut ar = [_mm512_setzero_ps(); CH];
                    let mut ai = [_mm512_setzero_ps(); CH];
                    for o in (0..nxp).step_by(LANES) {
                        let (mr, mi) = m_at(o);
                        for ch in 0..CH {
                            let r = _mm512_loadu_ps(row.add(ch * nxp + o));
                            ar[ch] = _mm512_fmadd_ps(r, mr, ar[ch]);
                            ai[ch] = _mm512_fmadd_ps(r, mi, ai[ch]);
                        }
                    }
                    for ch in 0..CH {
                        ws.s[p * CH + ch] = [_mm512_reduce_add_ps(ar[ch]), _mm512_reduce_add_ps(ai[ch])];
                    }
                }
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn row_avx2<const CH: usize>(&self, tab: &RowTables<'_>, ws: &mut RowScratch, which: Pass) {
        self.row_loops::<CH>(tab, ws, which)
    }

    /// Forward: row(ch, i) = Re sum_p M_p(i) Z_p(ch), M_p(i) = G(b_p, i) e^{2 pi i f_u,p u_i}.
    /// Adjoint: S_p(ch) = sum_i row(ch, i) M_p(i). M_p is formed once per pair into `ws.m`.
    #[inline(always)]
    fn row_loops<const CH: usize>(&self, tab: &RowTables<'_>, ws: &mut RowScratch, which: Pass) {
        let nxp = self.nxp;
        if which == Pass::Forward {
            ws.row.fill(0.0);
        }
        let (mr, mi) = ws.m.split_at_mut(nxp);
        for (p, (&b, &a)) in self.pair_bin.iter().zip(&self.pair_fu).enumerate() {
            let (g, u) = (b as usize * nxp, a as usize * nxp);
            let (gr, gi, pr, pi) = (&tab.gr[g..g + nxp], &tab.gi[g..g + nxp], &tab.pr[u..u + nxp], &tab.pi[u..u + nxp]);
            for ((((mr, mi), gr), gi), (pr, pi)) in mr.iter_mut().zip(mi.iter_mut()).zip(gr).zip(gi).zip(pr.iter().zip(pi)) {
                *mr = gr * pr - gi * pi;
                *mi = gr * pi + gi * pr;
            }
            for (ch, row) in ws.row.chunks_exact_mut(nxp).enumerate() {
                if which == Pass::Forward {
                    let [zr, zi] = ws.z[p * CH + ch];
                    for ((out, mr), mi) in row.iter_mut().zip(mr.iter()).zip(mi.iter()) {
                        *out += mr * zr - mi * zi;
                    }
                } else {
                    let (mut ar, mut ai) = ([0f32; LANES], [0f32; LANES]);
                    for ((r, mr), mi) in row.chunks_exact(LANES).zip(mr.chunks_exact(LANES)).zip(mi.chunks_exact(LANES)) {
                        let (r, mr, mi): (&[f32; LANES], &[f32; LANES], &[f32; LANES]) = (r.try_into().expect("lanes"), mr.try_into().expect("lanes"), mi.try_into().expect("lanes"));
                        for l in 0..LANES {
                            ar[l] += r[l] * mr[l];
                            ai[l] += r[l] * mi[l];
                        }
                    }
                    ws.s[p * CH + ch] = [ar.iter().sum(), ai.iter().sum()];
                }
            }
        }
    }

    /// Runs a pass over the channels of t, three at a time; returns w per channel and frequency.
    fn pass_all(&self, x: Option<MatRef<'_, f32>>, t: &mut [f32], c: usize, which: Pass) -> Vec<Vec<[f64; 2]>> {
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

    /// E_k(u) for the frequencies `ks` at wall cell n (into `out`, one per frequency).
    fn entries_at(&self, n: usize, ks: &[usize], out: &mut [Complex64]) {
        let (i, j) = (n % self.nx, n / self.nx);
        for (o, &k) in out.iter_mut().zip(ks) {
            let p = self.freq_pair[k] as usize;
            let (b, a) = (self.pair_bin[p] as usize, self.pair_fu[p] as usize);
            let g = (j * self.n_bins + b) * self.nxp + i;
            let gu = Complex64::new(self.g_re[g] as f64, self.g_im[g] as f64) * Complex64::new(self.pu_re[a * self.nxp + i] as f64, self.pu_im[a * self.nxp + i] as f64);
            *o = gu * self.pv[j * self.n_fv + self.freq_fv[k] as usize];
        }
    }
}

impl Products for FactoredB {
    fn rows(&self) -> usize {
        self.nx * self.ny
    }

    fn cols(&self) -> usize {
        self.cols
    }

    fn apply(&self, x: MatRef<'_, f32>, mut out: MatMut<'_, f32>) {
        let c = x.ncols();
        let mut t = vec![0f32; self.rows() * c];
        self.pass_all(Some(x), &mut t, c, Pass::Forward);
        out.copy_from(MatRef::from_row_major_slice(&t, self.rows(), c));
    }

    fn apply_adjoint(&self, y: MatRef<'_, f32>, out: MatMut<'_, f32>) {
        let c = y.ncols();
        let mut t: Vec<f32> = (0..self.rows()).flat_map(|n| (0..c).map(move |ch| y[(n, ch)])).collect();
        let w = self.pass_all(None, &mut t, c, Pass::Adjoint);
        self.unfold(&w, out);
    }

    fn apply_normal(&self, x: MatRef<'_, f32>) -> (Mat<f32>, Mat<f32>) {
        let c = x.ncols();
        let mut t = vec![0f32; self.rows() * c];
        let w = self.pass_all(Some(x), &mut t, c, Pass::Normal);
        let mut btbx = Mat::zeros(self.cols, c);
        self.unfold(&w, btbx.as_mut());
        (btbx, MatRef::from_row_major_slice(&t, self.rows(), c).to_owned())
    }

    /// |Re E_k|^2 and |Im E_k|^2 summed over the wall: (sum |G|^2 +- Re sum E_k^2) / 2, where
    /// sum_u E_k^2 = sum_v e^{4 pi i f_v (v - v_0)} sum_u G(b_k, u)^2 e^{4 pi i f_u (u - u_0)}:
    /// per row, the adjoint's inner loops run on the squared tables with a row of ones.
    fn column_norms_squared(&self) -> Vec<f64> {
        let (nx, nxp, nf, np) = (self.nx, self.nxp, self.offsets.len(), self.pair_bin.len());
        let squared = |re: &[f32], im: &[f32]| -> (Vec<f32>, Vec<f32>) { (re.iter().zip(im).map(|(r, i)| r * r - i * i).collect(), re.iter().zip(im).map(|(r, i)| 2.0 * r * i).collect()) };
        let (pr, pi) = squared(&self.pu_re, &self.pu_im);
        let zeros = || (vec![0.0f64; nf], vec![Complex64::default(); nf]);
        let (power, squares) = (0..self.ny)
            .into_par_iter()
            .fold(
                || (zeros(), RowScratch { zp: Vec::new(), z: Vec::new(), s: vec![[0.0; 2]; np], row: (0..nxp).map(|i| if i < nx { 1.0 } else { 0.0 }).collect(), m: vec![0.0; 2 * nxp] }),
                |((mut power, mut square), mut ws), j| {
                    let t = self.tables(j);
                    let (gr, gi) = squared(t.gr, t.gi);
                    self.dispatch_row::<1>(&RowTables { gr: &gr, gi: &gi, pr: &pr, pi: &pi }, &mut ws, Pass::Adjoint);
                    let bin_power: Vec<f64> = t.gr.chunks_exact(nxp).zip(t.gi.chunks_exact(nxp)).map(|(r, i)| r.iter().zip(i).map(|(r, i)| (r * r + i * i) as f64).sum()).collect();
                    for k in 0..nf {
                        let p = self.freq_pair[k] as usize;
                        power[k] += bin_power[self.pair_bin[p] as usize];
                        let ph = self.pv[j * self.n_fv + self.freq_fv[k] as usize];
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

    fn leading_bty(&self, l: usize, channels: &[Vec<f64>]) -> Mat<f64> {
        let l = l.min(self.cols);
        let y = Mat::<f32>::from_fn(self.rows(), channels.len(), |n, c| channels[c][n] as f32);
        let mut bty = Mat::<f32>::zeros(self.cols, channels.len());
        self.apply_adjoint(y.as_ref(), bty.as_mut());
        Mat::from_fn(l, channels.len(), |i, c| bty[(i, c)] as f64)
    }
}

#[cfg(test)]
#[path = "factored_tests.rs"]
mod tests;

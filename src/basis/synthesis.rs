//! Views from coefficients, one wall row at a time: the light field seen from wall cell (i, j)
//! is the inverse scene FFT of S_b(i) = sum over the components of scene bin b of their
//! coefficient times the wall phase e^{2 pi i (f_u (u_i - u_0) + f_v (v_j - v_0))}.
//!
//! With the v phases folded into the coefficients once per row (`Operator::row_pairs`, one
//! term per "pair": scene bin and u frequency), S_b(i) = sum over the bin's pairs of
//! Z_p e^{2 pi i f_u,p (u_i - u_0)}: for 16 cells of the row at once, in vectors along the row
//! (the u phases are laid out with the row's cells contiguous). Each view is real, so two views
//! (two channels, or one channel of two cells) ride on the real and imaginary parts of one
//! complex inverse FFT.

use rustfft::num_complex::Complex64;

use super::Operator;

/// Wall cells of a row whose per-bin sums are formed together.
const CELLS: usize = 16;

/// The row-by-row view synthesis of an operator.
pub struct RowSynthesis<'o, 'a> {
    op: &'o Operator<'a>,
    /// Distinct u frequencies.
    n_fu: usize,
    /// Re / Im of e^{2 pi i f_u (u_i - u_0)} at [(i / CELLS * n_fu + a) * CELLS + i % CELLS] for
    /// distinct u frequency a: one chunk of cells' phases together, to stay in cache while its
    /// sums are formed (zero past the row's end).
    pu_re: Vec<f64>,
    pu_im: Vec<f64>,
    /// Distinct u frequency of each pair.
    pair_fu: Vec<u32>,
}

/// Per-thread scratch of `RowSynthesis::row`.
#[derive(Default)]
pub struct ViewWorkspace {
    /// S_b per cell of the chunk and channel slot (3), bins contiguous: [(l * 3 + c) * bins + b].
    sums: Vec<Complex64>,
    buf: Vec<Complex64>,
    scratch: Vec<Complex64>,
    view: Vec<f64>,
}

impl<'a> Operator<'a> {
    /// The row-by-row view synthesis (the u phase tables it runs on).
    pub fn row_synthesis(&self) -> RowSynthesis<'_, 'a> {
        let nx = self.transport.wall.nx;
        let nxp = nx.div_ceil(CELLS) * CELLS;
        let n_fu = self.phase_u.distinct;
        let (mut pu_re, mut pu_im) = (vec![0.0; n_fu * nxp], vec![0.0; n_fu * nxp]);
        for i in 0..nx {
            for (a, p) in self.phase_u.at(i).iter().enumerate() {
                let o = (i / CELLS * n_fu + a) * CELLS + i % CELLS;
                pu_re[o] = p.re;
                pu_im[o] = p.im;
            }
        }
        let pair_fu = self.pair_runs.iter().map(|&(start, _)| self.phase_u.index[self.by_bin[start]]).collect();
        RowSynthesis { op: self, n_fu, pu_re, pu_im, pair_fu }
    }
}

impl Operator<'_> {
    /// The view from wall cell n as an explicit linear map of the real coefficients: the
    /// M x K matrix S_n with view = S_n f (one row per scene cell, row-major). What the posterior
    /// covariance of a view (S_n C S_n^T) and an edge-preserving prior on views are built from.
    pub fn view_matrix(&self, n: usize) -> faer::Mat<f64> {
        self.view_matrix_leading(n, self.cols())
    }

    /// The first `cols` columns of `view_matrix(n)` (M x cols): the view's map of the leading
    /// coefficients alone.
    pub fn view_matrix_leading(&self, n: usize, cols: usize) -> faer::Mat<f64> {
        let s = self.transport.scene;
        let [px, py] = self.basis.scene_pad;
        let (pu, pv) = self.phases_at(n);
        let cols = cols.min(self.cols());
        let mut out = faer::Mat::<f64>::zeros(s.len(), cols);
        for (k, f) in self.basis.freqs.iter().enumerate() {
            let o = self.offsets[k];
            if o >= cols {
                continue;
            }
            let with_sin = f.with_sin && o + 1 < cols;
            let phase = super::wall_phase(pu, pv, &self.phase_u, &self.phase_v, k);
            let (bx, by) = ((self.bins[k] % px) as f64, (self.bins[k] / px) as f64);
            for j in 0..s.ny {
                for i in 0..s.nx {
                    let theta = std::f64::consts::TAU * (bx * i as f64 / px as f64 + by * j as f64 / py as f64);
                    // c = a - i b: Re(c p e^{i theta}) = a Re(p e^{i theta}) + b Im(p e^{i theta}).
                    let z = phase * Complex64::from_polar(1.0, theta);
                    out[(j * s.nx + i, o)] = z.re;
                    if with_sin {
                        out[(j * s.nx + i, o + 1)] = z.im;
                    }
                }
            }
        }
        out
    }
}

impl RowSynthesis<'_, '_> {
    /// The views of `channels` (1 to 3) colour channels from every cell of wall row j whose
    /// `row_pairs` are `pairs`: `emit(i, c, view)` is called for each cell i and channel c, in
    /// order of i then c, with the view (one value per scene cell).
    pub fn row(&self, pairs: &[[Complex64; 3]], channels: usize, ws: &mut ViewWorkspace, mut emit: impl FnMut(usize, usize, &[f64])) {
        assert!((1..=3).contains(&channels), "one to three channels");
        let op = self.op;
        let (s, [px, py]) = (op.transport.scene, op.basis.scene_pad);
        let nx = op.transport.wall.nx;
        let i_unit = Complex64::new(0.0, 1.0);
        let n_bins = op.bin_runs.len();
        ws.sums.resize(CELLS * 3 * n_bins, Complex64::default());
        ws.view.resize(s.len(), 0.0);
        for i0 in (0..nx).step_by(CELLS) {
            self.dispatch_sums(i0, pairs, channels, &mut ws.sums);
            // Views of this chunk in order (cell, channel), two per complex FFT.
            let signals = CELLS.min(nx - i0) * channels;
            for q in 0..signals.div_ceil(2) {
                let both = 2 * q + 1 < signals;
                ws.buf.clear();
                ws.buf.resize(px * py, Complex64::default());
                for half in 0..1 + both as usize {
                    let (ci, c) = ((2 * q + half) / channels, (2 * q + half) % channels);
                    // Half of S_b at bin b and its conjugate at -b: the inverse FFT is the real
                    // series; times i for the view on the imaginary part.
                    let rot = if half == 0 { Complex64::new(0.5, 0.0) } else { i_unit * 0.5 };
                    let (sums, buf) = (&ws.sums[(ci * 3 + c) * n_bins..(ci * 3 + c + 1) * n_bins], &mut ws.buf[..]);
                    for (&(bin, neg, _, _), &sb) in op.bin_runs.iter().zip(sums) {
                        buf[bin] += rot * sb;
                        buf[neg] += rot * sb.conj();
                    }
                }
                op.fft.inverse_cropped(&mut ws.buf, &mut ws.scratch, s.nx, Some(&op.spectrum_rows));
                for half in 0..1 + both as usize {
                    let (ci, c) = ((2 * q + half) / channels, (2 * q + half) % channels);
                    for (dst, src) in ws.view.chunks_exact_mut(s.nx).zip(ws.buf.chunks_exact(px)) {
                        if half == 0 {
                            dst.iter_mut().zip(src).for_each(|(d, v)| *d = v.re);
                        } else {
                            dst.iter_mut().zip(src).for_each(|(d, v)| *d = v.im);
                        }
                    }
                    emit(i0 + ci, c, &ws.view);
                }
            }
        }
    }

    /// S_b for the cells i0..i0 + CELLS on the best instruction set the processor has.
    fn dispatch_sums(&self, i0: usize, pairs: &[[Complex64; 3]], channels: usize, sums: &mut [Complex64]) {
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx512f") {
                // SAFETY: the processor has AVX-512F (checked just above).
                return unsafe { self.sums_avx512(i0, pairs, channels, sums) };
            }
            if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
                // SAFETY: the processor has AVX2 and FMA (checked just above).
                return unsafe { self.sums_avx2(i0, pairs, channels, sums) };
            }
        }
        match channels {
            1 => self.sums_loops::<1, false>(i0, pairs, sums),
            2 => self.sums_loops::<2, false>(i0, pairs, sums),
            _ => self.sums_loops::<3, false>(i0, pairs, sums),
        }
    }

    /// `sums_loops` with AVX-512 intrinsics: the compiler leaves the accumulators on the stack
    /// and the lanes scalar on its own (measured: 4.7 s of a 10.5 s synthesis at 4x).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn sums_avx512(&self, i0: usize, pairs: &[[Complex64; 3]], channels: usize, sums: &mut [Complex64]) {
        // SAFETY: the caller checked AVX-512F, all the callee needs.
        unsafe {
            match channels {
                1 => self.sums_avx512_ch::<1>(i0, pairs, sums),
                2 => self.sums_avx512_ch::<2>(i0, pairs, sums),
                _ => self.sums_avx512_ch::<3>(i0, pairs, sums),
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn sums_avx512_ch<const CH: usize>(&self, i0: usize, pairs: &[[Complex64; 3]], sums: &mut [Complex64]) {
        use std::arch::x86_64::*;
        const V: usize = CELLS / 8;
        let n_bins = self.op.bin_pairs.len();
        assert!(sums.len() >= CELLS * 3 * n_bins && self.pair_fu.len() == pairs.len());
        let chunk = i0 / CELLS * self.n_fu;
        let mut out = [[[0f64; CELLS]; 2]; CH];
        for (b, &(p0, p1)) in self.op.bin_pairs.iter().enumerate() {
            let mut ar = [[_mm512_setzero_pd(); V]; CH];
            let mut ai = [[_mm512_setzero_pd(); V]; CH];
            for (z, &a) in pairs[p0..p1].iter().zip(&self.pair_fu[p0..p1]) {
                let o = (chunk + a as usize) * CELLS;
                let (pr, pi) = (&self.pu_re[o..o + CELLS], &self.pu_im[o..o + CELLS]);
                // SAFETY: pr and pi hold CELLS = 8 V values (sliced just above), so each 8-lane
                // load at 8 v is in bounds; the processor has AVX-512F (the caller checked).
                unsafe {
                    let vr: [__m512d; V] = std::array::from_fn(|v| _mm512_loadu_pd(pr.as_ptr().add(8 * v)));
                    let vi: [__m512d; V] = std::array::from_fn(|v| _mm512_loadu_pd(pi.as_ptr().add(8 * v)));
                    for ch in 0..CH {
                        let (zr, zi) = (_mm512_set1_pd(z[ch].re), _mm512_set1_pd(z[ch].im));
                        for v in 0..V {
                            ar[ch][v] = _mm512_fnmadd_pd(zi, vi[v], _mm512_fmadd_pd(zr, vr[v], ar[ch][v]));
                            ai[ch][v] = _mm512_fmadd_pd(zi, vr[v], _mm512_fmadd_pd(zr, vi[v], ai[ch][v]));
                        }
                    }
                }
            }
            for ch in 0..CH {
                for v in 0..V {
                    // SAFETY: out[ch][_] holds CELLS = 8 V values; AVX-512F as above.
                    unsafe {
                        _mm512_storeu_pd(out[ch][0].as_mut_ptr().add(8 * v), ar[ch][v]);
                        _mm512_storeu_pd(out[ch][1].as_mut_ptr().add(8 * v), ai[ch][v]);
                    }
                }
            }
            for l in 0..CELLS {
                for (ch, o) in out.iter().enumerate() {
                    sums[(l * 3 + ch) * n_bins + b] = Complex64::new(o[0][l], o[1][l]);
                }
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn sums_avx2(&self, i0: usize, pairs: &[[Complex64; 3]], channels: usize, sums: &mut [Complex64]) {
        match channels {
            1 => self.sums_loops::<1, true>(i0, pairs, sums),
            2 => self.sums_loops::<2, true>(i0, pairs, sums),
            _ => self.sums_loops::<3, true>(i0, pairs, sums),
        }
    }

    /// sums[(l * 3 + c) * bins + b] = S_b(i0 + l) of channel c, l < CELLS (FMA: fused
    /// multiply-adds, for the callers compiled with them).
    #[inline(always)]
    fn sums_loops<const CH: usize, const FMA: bool>(&self, i0: usize, pairs: &[[Complex64; 3]], sums: &mut [Complex64]) {
        let madd = |a: f64, b: f64, c: f64| if FMA { a.mul_add(b, c) } else { a * b + c };
        let n_bins = self.op.bin_pairs.len();
        let chunk = i0 / CELLS * self.n_fu;
        for (b, &(p0, p1)) in self.op.bin_pairs.iter().enumerate() {
            let mut acc = [[[0f64; CELLS]; 2]; CH];
            for (z, &a) in pairs[p0..p1].iter().zip(&self.pair_fu[p0..p1]) {
                let o = (chunk + a as usize) * CELLS;
                let pr: &[f64; CELLS] = self.pu_re[o..o + CELLS].try_into().expect("CELLS phases");
                let pi: &[f64; CELLS] = self.pu_im[o..o + CELLS].try_into().expect("CELLS phases");
                for (acc, z) in acc.iter_mut().zip(z) {
                    let (zr, zi) = (z.re, z.im);
                    for l in 0..CELLS {
                        acc[0][l] = madd(-zi, pi[l], madd(zr, pr[l], acc[0][l]));
                        acc[1][l] = madd(zi, pr[l], madd(zr, pi[l], acc[1][l]));
                    }
                }
            }
            // Each cell's sums are read back bin after bin: written here one bin at a time into
            // 3 CELLS rows (a few kilobytes of lines kept hot).
            for l in 0..CELLS {
                for (ch, acc) in acc.iter().enumerate() {
                    sums[(l * 3 + ch) * n_bins + b] = Complex64::new(acc[0][l], acc[1][l]);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::basis::tests::{coefficients, sphere_rig};

    /// The explicit view matrix reproduces the FFT synthesis of a view.
    #[test]
    fn view_matrix_matches_the_fft_view() {
        let (t, b) = sphere_rig([9.0, 2.0], [11, 3], "[0, 0.5]", 60);
        let op = Operator::new(&t, &b);
        let coef = coefficients(op.cols(), 3);
        let c = op.complex_coefficients(&coef);
        let (mut buf, mut scratch) = (Vec::new(), Vec::new());
        for n in [0, 7, 20] {
            let mut v = vec![0.0; t.n_scene()];
            op.view_into(n, &c, &mut buf, &mut scratch, &mut v);
            let s = op.view_matrix(n);
            for (m, want) in v.iter().enumerate() {
                let got: f64 = (0..op.cols()).map(|k| s[(m, k)] * coef[k]).sum();
                assert!((got - want).abs() < 1e-9 * (1.0 + want.abs()), "cell {n}, scene cell {m}: {got} vs {want}");
            }
        }
    }

    /// Every cell of a row 37 cells wide (two full chunks and a partial one, an odd number of
    /// views in the last FFT for 1 and 3 channels) against the single-cell, single-channel view.
    #[test]
    fn row_views_match_single_cell_views_across_chunks() {
        let (t, b) = sphere_rig([9.0, 2.0], [37, 3], "[0, 0.5]", 60);
        let op = Operator::new(&t, &b);
        let cs: Vec<Vec<Complex64>> = (1..=3).map(|seed| op.complex_coefficients(&coefficients(op.cols(), seed))).collect();
        let sorted = op.by_bin(&cs);
        let synth = op.row_synthesis();
        let (mut buf, mut scratch, mut ws, mut pairs) = (Vec::new(), Vec::new(), ViewWorkspace::default(), Vec::new());
        let (m, nx) = (t.n_scene(), t.wall.nx);
        for j in [0, 2] {
            let single: Vec<Vec<Vec<f64>>> = (0..nx)
                .map(|i| {
                    cs.iter()
                        .map(|c| {
                            let mut v = vec![0.0; m];
                            op.view_into(j * nx + i, c, &mut buf, &mut scratch, &mut v);
                            v
                        })
                        .collect()
                })
                .collect();
            for channels in 1..=3 {
                op.row_pairs(j, &sorted[..channels], &mut pairs);
                let mut seen = Vec::new();
                synth.row(&pairs, channels, &mut ws, |i, c, view| {
                    seen.push((i, c));
                    let worst = view.iter().zip(&single[i][c]).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
                    assert!(worst < 1e-12, "row {j} cell {i} channels {channels} channel {c}: {worst:e}");
                });
                let expect: Vec<(usize, usize)> = (0..nx).flat_map(|i| (0..channels).map(move |c| (i, c))).collect();
                assert_eq!(seen, expect, "every cell and channel once, in order");
            }
        }
    }
}

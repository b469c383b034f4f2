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
/// Values per scene bin in the sums: 3 channel slots x (Re, Im) x CELLS.
const PER_BIN: usize = 3 * 2 * CELLS;

/// The row-by-row view synthesis of an operator.
pub struct RowSynthesis<'o, 'a> {
    op: &'o Operator<'a>,
    /// nx rounded up to a multiple of CELLS.
    nxp: usize,
    /// Re / Im of e^{2 pi i f_u (u_i - u_0)} at [a * nxp + i] for distinct u frequency a (zero
    /// in the padding).
    pu_re: Vec<f64>,
    pu_im: Vec<f64>,
    /// Distinct u frequency of each pair.
    pair_fu: Vec<u32>,
}

/// Per-thread scratch of `RowSynthesis::row`.
#[derive(Default)]
pub struct ViewWorkspace {
    sums: Vec<f64>,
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
                pu_re[a * nxp + i] = p.re;
                pu_im[a * nxp + i] = p.im;
            }
        }
        let pair_fu = self.pair_runs.iter().map(|&(start, _)| self.phase_u.index[self.by_bin[start]]).collect();
        RowSynthesis { op: self, nxp, pu_re, pu_im, pair_fu }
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
        ws.sums.resize(op.bin_runs.len() * PER_BIN, 0.0);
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
                    for (b, &(bin, neg, _, _)) in op.bin_runs.iter().enumerate() {
                        let o = b * PER_BIN + c * 2 * CELLS + ci;
                        let (re, im) = (ws.sums[o], ws.sums[o + CELLS]);
                        ws.buf[bin] += rot * Complex64::new(re, im);
                        ws.buf[neg] += rot * Complex64::new(re, -im);
                    }
                }
                op.fft.inverse_cropped(&mut ws.buf, &mut ws.scratch, s.nx, Some(&op.spectrum_rows));
                for half in 0..1 + both as usize {
                    let (ci, c) = ((2 * q + half) / channels, (2 * q + half) % channels);
                    for j in 0..s.ny {
                        for i in 0..s.nx {
                            let v = ws.buf[j * px + i];
                            ws.view[j * s.nx + i] = if half == 0 { v.re } else { v.im };
                        }
                    }
                    emit(i0 + ci, c, &ws.view);
                }
            }
        }
    }

    /// S_b for the cells i0..i0 + CELLS on the best instruction set the processor has.
    fn dispatch_sums(&self, i0: usize, pairs: &[[Complex64; 3]], channels: usize, sums: &mut [f64]) {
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

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,fma")]
    unsafe fn sums_avx512(&self, i0: usize, pairs: &[[Complex64; 3]], channels: usize, sums: &mut [f64]) {
        match channels {
            1 => self.sums_loops::<1, true>(i0, pairs, sums),
            2 => self.sums_loops::<2, true>(i0, pairs, sums),
            _ => self.sums_loops::<3, true>(i0, pairs, sums),
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn sums_avx2(&self, i0: usize, pairs: &[[Complex64; 3]], channels: usize, sums: &mut [f64]) {
        match channels {
            1 => self.sums_loops::<1, true>(i0, pairs, sums),
            2 => self.sums_loops::<2, true>(i0, pairs, sums),
            _ => self.sums_loops::<3, true>(i0, pairs, sums),
        }
    }

    /// sums[b][c][Re, Im][l] = S_b(i0 + l) of channel c, l < CELLS (FMA: fused multiply-adds,
    /// for the callers compiled with them).
    #[inline(always)]
    fn sums_loops<const CH: usize, const FMA: bool>(&self, i0: usize, pairs: &[[Complex64; 3]], sums: &mut [f64]) {
        let madd = |a: f64, b: f64, c: f64| if FMA { a.mul_add(b, c) } else { a * b + c };
        for (b, &(p0, p1)) in self.op.bin_pairs.iter().enumerate() {
            let mut acc = [[[0f64; CELLS]; 2]; CH];
            for (z, &a) in pairs[p0..p1].iter().zip(&self.pair_fu[p0..p1]) {
                let o = a as usize * self.nxp + i0;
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
            let out = &mut sums[b * PER_BIN..(b + 1) * PER_BIN];
            for (ch, acc) in acc.iter().enumerate() {
                out[ch * 2 * CELLS..ch * 2 * CELLS + CELLS].copy_from_slice(&acc[0]);
                out[ch * 2 * CELLS + CELLS..(ch + 1) * 2 * CELLS].copy_from_slice(&acc[1]);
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

    /// Every cell of a row 37 cells wide (two full chunks and a partial one, an odd number of
    /// views in the last FFT for 1 and 3 channels) against the single-cell, single-channel view.
    #[test]
    fn row_views_match_single_cell_views_across_chunks() {
        let text = r#"{"units":"inches","distance":10,"wall":{"width":9,"height":2,"cells":[37,3]},
            "scene":{"width":4,"height":3,"center":[0.5,0],"cells":[7,5]},"depth_range":[0,0.5],
            "occluders":[{"type":"sphere","center":[0.2,0.1,5],"radius":1}]}"#;
        let rig = Rig::from_json(text, Path::new("t.json")).unwrap();
        let t = crate::transport::compute(&rig).unwrap();
        let b = select(&t.scene, &t.wall, &PriorParams::for_depths(rig.depth_range), 60);
        let op = Operator::new(&t, &b);
        let coef = |seed: u64| (0..op.cols()).map(|i| (((i as u64 + 1) * 2654435761 + seed) % 1000) as f64 / 500.0 - 1.0).collect::<Vec<f64>>();
        let cs: Vec<Vec<Complex64>> = (1..=3).map(|seed| op.complex_coefficients(&coef(seed))).collect();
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

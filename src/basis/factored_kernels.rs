//! The inner loops of the factored B's products along one line of the wall: for each pair,
//! M_p = G(b_p, .) times the phases along the line, then the forward sum into the line's
//! values or the adjoint's sums over the line, in 16-lane vectors (AVX-512 intrinsics, AVX2
//! with FMA intrinsics, or portable loops the compiler vectorises on other processors).

use super::{FactoredB, Pass, LANES};

/// What the inner loops of one line read: G of the line's cells (bins x nlp, Re and Im) and
/// the tables of the phases along the lines (distinct frequencies x nlp).
pub(super) struct RowTables<'t> {
    pub(super) gr: &'t [f32],
    pub(super) gi: &'t [f32],
    pub(super) pr: &'t [f32],
    pub(super) pi: &'t [f32],
}

impl RowTables<'_> {
    /// [Re G, Im G] of scene bin `b` and [Re, Im] of the phases of frequency `a` along the
    /// line, over its `nlp` (padded) cells: what M of the pair (b, a) is formed from.
    pub(super) fn pair(&self, b: u32, a: u32, nlp: usize) -> [&[f32]; 4] {
        let (g, u) = (b as usize * nlp, a as usize * nlp);
        [&self.gr[g..g + nlp], &self.gi[g..g + nlp], &self.pr[u..u + nlp], &self.pi[u..u + nlp]]
    }
}

/// M = G times the phases along the line (`RowTables::pair`'s four slices), its real part into
/// `mr` and its imaginary part into `mi`: the vector loops' and the matrix-product pass's.
pub(super) fn form_m([gr, gi, pr, pi]: [&[f32]; 4], mr: &mut [f32], mi: &mut [f32]) {
    for ((((mr, mi), gr), gi), (pr, pi)) in mr.iter_mut().zip(mi.iter_mut()).zip(gr).zip(gi).zip(pr.iter().zip(pi)) {
        *mr = gr * pr - gi * pi;
        *mi = gr * pi + gi * pr;
    }
}

/// Per-line scratch of a pass: the folded coefficients and the accumulators of each pair, and
/// the line's values (`row`) per channel.
pub(super) struct RowScratch {
    pub(super) z: Vec<[f32; 2]>,
    pub(super) s: Vec<[f32; 2]>,
    pub(super) row: Vec<f32>,
    pub(super) m: Vec<f32>,
}

impl FactoredB {
    /// The inner loops of one line on the best instruction set the processor has.
    pub(super) fn dispatch_row<const CH: usize>(&self, tab: &RowTables<'_>, ws: &mut RowScratch, which: Pass) {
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
    pub(super) unsafe fn row_avx512<const CH: usize>(&self, tab: &RowTables<'_>, ws: &mut RowScratch, which: Pass) {
        use std::arch::x86_64::*;
        let nlp = self.nlp;
        assert!(ws.row.len() >= CH * nlp && (which != Pass::Forward || ws.z.len() >= self.pair_bin.len() * CH) && ws.s.len() >= self.pair_bin.len() * CH);
        if which == Pass::Forward {
            ws.row.fill(0.0);
        }
        let row = ws.row.as_mut_ptr();
        for (p, (&b, &a)) in self.pair_bin.iter().zip(&self.pair_fa).enumerate() {
            let [gr, gi, pr, pi] = tab.pair(b, a, nlp);
            // SAFETY: every slice above holds nlp = (nlp / LANES) * LANES values and ws.row
            // CH * nlp (asserted), so each 16-lane load and store at o * LANES is in bounds; the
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
                    for o in (0..nlp).step_by(LANES) {
                        let (mr, mi) = m_at(o);
                        for ch in 0..CH {
                            let out = row.add(ch * nlp + o);
                            _mm512_storeu_ps(out, _mm512_fnmadd_ps(mi, zi[ch], _mm512_fmadd_ps(mr, zr[ch], _mm512_loadu_ps(out))));
                        }
                    }
                } else {
                    let mut ar = [_mm512_setzero_ps(); CH];
                    let mut ai = [_mm512_setzero_ps(); CH];
                    for o in (0..nlp).step_by(LANES) {
                        let (mr, mi) = m_at(o);
                        for ch in 0..CH {
                            let r = _mm512_loadu_ps(row.add(ch * nlp + o));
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

    /// `row_loops` in AVX2 and FMA intrinsics: the compiler's own vectorisation of the loops kept
    /// the adjoint's accumulators in memory (measured at the paper's scale, 3 columns: 0.085
    /// against 0.020 s an adjoint). Fused multiply-adds, and the adjoint's sums reduced across
    /// lanes in vector registers, take a product at 4x (K = 10^5, 3 columns) from 1.50 to 1.28 s
    /// (medians of 4 alternated in one process); the results differ from the loops' by f32
    /// rounding, within what `products_match_the_dense_matrix` allows.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn row_avx2<const CH: usize>(&self, tab: &RowTables<'_>, ws: &mut RowScratch, which: Pass) {
        use std::arch::x86_64::*;
        const V: usize = 8;
        let nlp = self.nlp;
        assert!(ws.row.len() >= CH * nlp && (which != Pass::Forward || ws.z.len() >= self.pair_bin.len() * CH) && ws.s.len() >= self.pair_bin.len() * CH);
        if which == Pass::Forward {
            ws.row.fill(0.0);
        }
        let row = ws.row.as_mut_ptr();
        for (p, (&b, &a)) in self.pair_bin.iter().zip(&self.pair_fa).enumerate() {
            let [gr, gi, pr, pi] = tab.pair(b, a, nlp);
            // SAFETY: every slice above holds nlp values, a multiple of LANES = 2 V, and ws.row
            // CH * nlp (asserted), so each 8-lane load and store at o + V h is in bounds; the
            // processor has AVX2 and FMA (the caller checked).
            unsafe {
                let m_at = |o: usize| {
                    let (vgr, vgi) = (_mm256_loadu_ps(gr.as_ptr().add(o)), _mm256_loadu_ps(gi.as_ptr().add(o)));
                    let (vpr, vpi) = (_mm256_loadu_ps(pr.as_ptr().add(o)), _mm256_loadu_ps(pi.as_ptr().add(o)));
                    (_mm256_fmsub_ps(vgr, vpr, _mm256_mul_ps(vgi, vpi)), _mm256_fmadd_ps(vgr, vpi, _mm256_mul_ps(vgi, vpr)))
                };
                if which == Pass::Forward {
                    let zr: [__m256; CH] = std::array::from_fn(|ch| _mm256_set1_ps(ws.z[p * CH + ch][0]));
                    let zi: [__m256; CH] = std::array::from_fn(|ch| _mm256_set1_ps(ws.z[p * CH + ch][1]));
                    for o in (0..nlp).step_by(V) {
                        let (mr, mi) = m_at(o);
                        for ch in 0..CH {
                            let out = row.add(ch * nlp + o);
                            _mm256_storeu_ps(out, _mm256_fnmadd_ps(mi, zi[ch], _mm256_fmadd_ps(mr, zr[ch], _mm256_loadu_ps(out))));
                        }
                    }
                } else {
                    // Two sets of 8 partial sums per channel: 12 independent chains.
                    let mut ar = [[_mm256_setzero_ps(); 2]; CH];
                    let mut ai = [[_mm256_setzero_ps(); 2]; CH];
                    for o in (0..nlp).step_by(2 * V) {
                        for h in 0..2 {
                            let (mr, mi) = m_at(o + h * V);
                            for ch in 0..CH {
                                let r = _mm256_loadu_ps(row.add(ch * nlp + o + h * V));
                                ar[ch][h] = _mm256_fmadd_ps(r, mr, ar[ch][h]);
                                ai[ch][h] = _mm256_fmadd_ps(r, mi, ai[ch][h]);
                            }
                        }
                    }
                    // The two halves, then across the lanes, in registers.
                    let sum = |v: [__m256; 2]| {
                        let v = _mm256_add_ps(v[0], v[1]);
                        let q = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
                        let d = _mm_add_ps(q, _mm_movehl_ps(q, q));
                        _mm_cvtss_f32(_mm_add_ss(d, _mm_shuffle_ps::<0b01>(d, d)))
                    };
                    for ch in 0..CH {
                        ws.s[p * CH + ch] = [sum(ar[ch]), sum(ai[ch])];
                    }
                }
            }
        }
    }

    /// Forward: row(ch, i) = Re sum_p M_p(i) Z_p(ch), M_p(i) = G(b_p, i) e^{2 pi i f_p t_i} (f_p the pair's frequency along the line).
    /// Adjoint: S_p(ch) = sum_i row(ch, i) M_p(i). M_p is formed once per pair into `ws.m`.
    #[inline(always)]
    pub(super) fn row_loops<const CH: usize>(&self, tab: &RowTables<'_>, ws: &mut RowScratch, which: Pass) {
        let nlp = self.nlp;
        if which == Pass::Forward {
            ws.row.fill(0.0);
        }
        let (mr, mi) = ws.m.split_at_mut(nlp);
        for (p, (&b, &a)) in self.pair_bin.iter().zip(&self.pair_fa).enumerate() {
            let [gr, gi, pr, pi] = tab.pair(b, a, nlp);
            form_m([gr, gi, pr, pi], mr, mi);
            for (ch, row) in ws.row.chunks_exact_mut(nlp).enumerate() {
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

}

//! The light-field prior: a Gaussian with a diagonal covariance in the Fourier domain of the
//! padded light field. Its variance lives on the "dimensionality gap" manifold
//! f_ang = -s f_spatial, s = a / (1 + a) for depths a in [a0, a1] (per axis: (f_u, f_v) =
//! -s (f_x, f_y)), weighted by the texture term 1/|w|^gamma with w = f_x / (1 + a) the frequency on
//! the textured plane, the DC term capped. Only the K highest-variance components are kept.
//!
//! Frequencies are in cycles per rig unit. Scene axes use the FFT grid of the padded scene
//! (Px = pad * Mx cells): index k means f_x = k / (Px dx). Wall frequencies are kept as real
//! numbers (cycles per rig unit): on the padded wall grid in 4-D mode, and tied to the spatial
//! frequency (f_u = -s f_x) in the 2-D single-depth mode, where no angular component is free.
//!
//! Padding: the basis is periodic on the padded grids and the light field is its crop to the
//! scene and wall windows, so the wrap-around falls outside what is observed (an equivalent of the
//! paper's zero/mirror padding that keeps the manifold's sign, tested in `tests/recovery.rs` and `tests/manifold.rs`).

use serde::{Deserialize, Serialize};

use crate::rig::Grid;

/// Settings of the prior.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PriorParams {
    /// Texture exponent gamma: power ~ 1/|w|^gamma (natural images: about 2).
    pub gamma: f64,
    /// Depth range [a0, a1] of the hidden scene (textures at z = (1 + a) D).
    pub depth_range: [f64; 2],
    /// Padding factor of the scene axes (padded size = ceil(pad * cells)).
    pub scene_pad: f64,
    /// Padding factor of the wall axes.
    pub wall_pad: f64,
    /// DC cap: the texture term uses |w|^2 + (cap * one scene frequency bin)^2.
    pub dc_cap_bins: f64,
    /// Width (in angular bins) of the triangle kernel that spreads the manifold over the grid.
    pub angular_blur_bins: f64,
}

impl PriorParams {
    /// The defaults for a depth range: gamma = 2, padding 2 (50% each side), DC cap 0.5 bin.
    pub fn for_depths(depth_range: [f64; 2]) -> PriorParams {
        PriorParams { gamma: 2.0, depth_range, scene_pad: 2.0, wall_pad: 2.0, dc_cap_bins: 0.5, angular_blur_bins: 1.0 }
    }
}

/// One complex Fourier frequency of the light field kept in the basis: it gives a cosine column
/// and (unless it is the DC term) a sine column of B.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frequency {
    /// Scene-axis FFT index along x (signed, |kx| < Px / 2).
    pub kx: i32,
    /// Scene-axis FFT index along y.
    pub ky: i32,
    /// Wall frequency along u, cycles per rig unit.
    pub fu: f64,
    /// Wall frequency along v, cycles per rig unit.
    pub fv: f64,
    /// Prior variance of each real coefficient (cos and sin) of this frequency, relative.
    pub variance: f64,
    /// False for the DC term (its sine column vanishes).
    pub with_sin: bool,
}

/// The kept components: frequencies, the padded scene grid, and bookkeeping.
#[derive(Debug, Clone)]
pub struct Basis {
    /// Padded scene grid size [Px, Py] of the scene-axis FFT.
    pub scene_pad: [usize; 2],
    /// Kept frequencies, highest variance first.
    pub freqs: Vec<Frequency>,
    /// Real unknowns (columns of B): one per frequency plus one per sine.
    pub n_real: usize,
    /// True when the wall frequencies are tied to the spatial ones (single known depth).
    pub single_depth: bool,
    /// Number of kept frequencies with a non-zero angular (wall) frequency that is free, i.e.
    /// not implied by a single depth. 0 in 2-D mode.
    pub free_angular: usize,
}

impl Basis {
    /// Whether the basis describes a scene at one depth on the scene plane (every wall frequency
    /// zero): the light field does not depend on the wall position and the data see the
    /// coefficients only through the scene cells' values (`basis::reduction`).
    pub fn on_scene_plane(&self) -> bool {
        self.single_depth && self.freqs.iter().all(|f| f.fu == 0.0 && f.fv == 0.0)
    }

    /// Column offset of each frequency's cosine column (its sine column follows it).
    pub fn column_offsets(&self) -> Vec<usize> {
        let mut off = Vec::with_capacity(self.freqs.len());
        let mut c = 0;
        for f in &self.freqs {
            off.push(c);
            c += 1 + f.with_sin as usize;
        }
        off
    }

    /// Prior variance of each real unknown, in column order.
    pub fn column_variances(&self) -> Vec<f64> {
        let mut v = Vec::with_capacity(self.n_real);
        for f in &self.freqs {
            v.push(f.variance);
            if f.with_sin {
                v.push(f.variance);
            }
        }
        v
    }

    /// The leading components: the highest-variance frequencies whose real columns number at
    /// least `l` (a cosine and sine stay together), the first columns of this basis in order.
    pub fn leading(&self, l: usize) -> Basis {
        let (mut n_real, mut kept) = (0, 0);
        while kept < self.freqs.len() && n_real < l {
            n_real += 1 + self.freqs[kept].with_sin as usize;
            kept += 1;
        }
        let freqs = self.freqs[..kept].to_vec();
        let free_angular = if self.single_depth { 0 } else { freqs.iter().filter(|f| f.fu != 0.0 || f.fv != 0.0).count() };
        Basis { scene_pad: self.scene_pad, freqs, n_real, single_depth: self.single_depth, free_angular }
    }

    /// A basis of the DC term alone: what an open rig (no occluder) can recover.
    pub fn mean_only(scene: &Grid, params: &PriorParams) -> Basis {
        let p = padded(scene, params.scene_pad);
        Basis { scene_pad: p, freqs: vec![Frequency { kx: 0, ky: 0, fu: 0.0, fv: 0.0, variance: 1.0, with_sin: false }], n_real: 1, single_depth: true, free_angular: 0 }
    }
}

fn padded(g: &Grid, pad: f64) -> [usize; 2] {
    [((g.nx as f64 * pad).ceil() as usize).max(g.nx), ((g.ny as f64 * pad).ceil() as usize).max(g.ny)]
}

/// Signed FFT indices of a padded axis of size p, Nyquist left out.
fn signed_range(p: usize) -> std::ops::RangeInclusive<i32> {
    let h = ((p as i32) - 1) / 2;
    -h..=h
}

fn triangle(t: f64) -> f64 {
    (1.0 - t.abs()).max(0.0)
}

/// A candidate frequency with its complex variance.
struct Candidate {
    key: [i32; 4],
    fu: f64,
    fv: f64,
    var: f64,
}

/// Chooses the K highest-variance real components for a scene grid and a wall grid.
/// `k_real` counts real unknowns (a cos/sin pair counts 2).
pub fn select(scene: &Grid, wall: &Grid, params: &PriorParams, k_real: usize) -> Basis {
    let [px, py] = padded(scene, params.scene_pad);
    let [a0, a1] = params.depth_range;
    let single = a0 == a1;
    let (bx, by) = (1.0 / (px as f64 * scene.dx), 1.0 / (py as f64 * scene.dy));
    let wc2 = (params.dc_cap_bins * bx.min(by)).powi(2);
    let texture = |fx: f64, fy: f64, a: f64| ((fx * fx + fy * fy) / (1.0 + a).powi(2) + wc2).powf(-params.gamma / 2.0) / (1.0 + a).powi(4);
    let mut cands: Vec<Candidate> = Vec::new();
    if single {
        let s = a0 / (1.0 + a0);
        for ky in signed_range(py) {
            for kx in signed_range(px) {
                let (fx, fy) = (kx as f64 * bx, ky as f64 * by);
                cands.push(Candidate { key: [ky, kx, 0, 0], fu: -s * fx, fv: -s * fy, var: texture(fx, fy, a0) });
            }
        }
    } else {
        let [pu, pv] = padded(wall, params.wall_pad);
        let (du, dv) = (1.0 / (pu as f64 * wall.dx), 1.0 / (pv as f64 * wall.dy));
        let (s0, s1) = (a0 / (1.0 + a0), a1 / (1.0 + a1));
        let blur = params.angular_blur_bins.max(1e-3);
        let fmax = (signed_range(px).end().unsigned_abs() as f64 * bx / du).max(signed_range(py).end().unsigned_abs() as f64 * by / dv);
        // Depth samples fine enough that the manifold moves by at most a quarter bin between them.
        let n_depths = ((((s1 - s0) * fmax) / (0.25 * blur)).ceil() as usize + 1).clamp(2, 400);
        let depths: Vec<(f64, f64)> = (0..n_depths)
            .map(|j| {
                let a = a0 + (a1 - a0) * j as f64 / (n_depths - 1) as f64;
                (a, a / (1.0 + a))
            })
            .collect();
        let (hu, hv) = (*signed_range(pu).end(), *signed_range(pv).end());
        let mut tex = vec![0.0; n_depths];
        for ky in signed_range(py) {
            for kx in signed_range(px) {
                let (fx, fy) = (kx as f64 * bx, ky as f64 * by);
                // The texture term per depth sample, once per scene bin (not per angular candidate).
                for (t, &(a, _)) in tex.iter_mut().zip(&depths) {
                    *t = texture(fx, fy, a);
                }
                let bins = |f: f64, d: f64, h: i32| {
                    let (lo, hi) = ((-s1 * f).min(-s0 * f), (-s1 * f).max(-s0 * f));
                    let a = ((lo / d - blur).floor() as i32).max(-h);
                    let b = ((hi / d + blur).ceil() as i32).min(h);
                    a..=b
                };
                for kv in bins(fy, dv, hv) {
                    for ku in bins(fx, du, hu) {
                        let (fu, fv) = (ku as f64 * du, kv as f64 * dv);
                        // Only the depth samples where both triangles can be non-zero (s grows
                        // with the sample index), widened by one sample each side: the terms
                        // left out are exactly zero, so the sum is the same to the last bit.
                        let (lo, hi) = [(fu, fx, du), (fv, fy, dv)].iter().fold((0usize, n_depths), |(lo, hi), &(f, g, d)| {
                            if g == 0.0 {
                                return (lo, hi);
                            }
                            let (a, b) = ((-f - blur * d) / g, (-f + blur * d) / g);
                            let (a, b) = (a.min(b), a.max(b));
                            let first = depths.partition_point(|&(_, s)| s < a).saturating_sub(1);
                            let last = (depths.partition_point(|&(_, s)| s <= b) + 1).min(n_depths);
                            (lo.max(first), hi.min(last))
                        });
                        let var: f64 = depths[lo..hi.max(lo)]
                            .iter()
                            .zip(&tex[lo..hi.max(lo)])
                            .map(|(&(_, s), t)| t * triangle((fu + s * fx) / (blur * du)) * triangle((fv + s * fy) / (blur * dv)))
                            .sum::<f64>()
                            / n_depths as f64;
                        if var > 0.0 {
                            cands.push(Candidate { key: [ky, kx, kv, ku], fu, fv, var });
                        }
                    }
                }
            }
        }
    }
    // Keep one of each conjugate pair (the lexicographically positive key) and the DC term.
    cands.retain(|c| c.key >= c.key.map(|k| -k));
    cands.sort_by(|a, b| b.var.total_cmp(&a.var).then(a.key.cmp(&b.key)));
    let mut freqs = Vec::new();
    let mut n_real = 0;
    for c in cands {
        let dc = c.key == [0; 4];
        let cost = if dc { 1 } else { 2 };
        if n_real + cost > k_real.max(1) {
            if n_real == 0 {
                continue;
            }
            break;
        }
        n_real += cost;
        // The real cos/sin coefficients of a conjugate pair each carry twice the complex variance.
        freqs.push(Frequency { kx: c.key[1], ky: c.key[0], fu: c.fu, fv: c.fv, variance: if dc { c.var } else { 2.0 * c.var }, with_sin: !dc });
    }
    let free_angular = if single { 0 } else { freqs.iter().filter(|f| f.fu != 0.0 || f.fv != 0.0).count() };
    Basis { scene_pad: [px, py], freqs, n_real, single_depth: single, free_angular }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::PlaneSpec;

    fn grids() -> (Grid, Grid) {
        (
            Grid::from_spec(&PlaneSpec { width: 14.0, height: 14.0, center: [0.0, 0.0], cells: [14, 14] }),
            Grid::from_spec(&PlaneSpec { width: 24.0, height: 16.0, center: [0.0, 0.0], cells: [60, 40] }),
        )
    }

    #[test]
    fn counts_real_unknowns_and_starts_with_dc() {
        let (s, w) = grids();
        let b = select(&s, &w, &PriorParams::for_depths([0.0, 0.5]), 501);
        assert!(b.n_real <= 501 && b.n_real >= 499, "{}", b.n_real);
        assert_eq!(b.n_real, b.column_variances().len());
        assert_eq!((b.freqs[0].kx, b.freqs[0].ky, b.freqs[0].fu), (0, 0, 0.0));
        assert!(b.freqs.windows(2).skip(1).all(|w| w[0].variance >= w[1].variance));
        assert!(b.free_angular > 0);
        let k1 = select(&s, &w, &PriorParams::for_depths([0.0, 0.5]), 1);
        assert_eq!(k1.n_real, 1);
    }

    #[test]
    fn kept_angular_frequencies_follow_the_manifold() {
        let (s, w) = grids();
        let p = PriorParams::for_depths([0.3, 0.3 + 1e-9]);
        let b = select(&s, &w, &p, 400);
        let bin = 1.0 / (120.0 * w.dx);
        for f in &b.freqs {
            let fx = f.kx as f64 / (28.0 * s.dx);
            // The manifold for a = 0.3 is f_u = -0.2308 f_x; kept bins lie within one bin of it.
            assert!((f.fu + 0.3 / 1.3 * fx).abs() <= bin * 1.0001, "{f:?}");
        }
    }

    #[test]
    fn single_depth_keeps_no_free_angular_component() {
        let (s, w) = grids();
        let b = select(&s, &w, &PriorParams::for_depths([0.0, 0.0]), 300);
        assert!(b.single_depth);
        assert_eq!(b.free_angular, 0);
        assert!(b.freqs.iter().all(|f| f.fu == 0.0 && f.fv == 0.0));
    }
}

//! An edge-preserving MAP: the Gaussian prior plus total variation of views, with the views
//! kept non-negative (radiance is), solved by ADMM on a standardised system: the dense solve's
//! whole one, or the iterative path's leading block around its MAP (`Recycled::leading_system`,
//! the other unknowns' views an offset).
//!
//! With the Gaussian MAP g0 and its precision H (both standardised, `posterior`), the MAP
//! objective up to a constant is 1/2 (g - g0)^T H (g - g0); the edge-preserving one adds
//! mu_c TV(S_v g) over a set of views v (isotropic TV on the scene grid; 2-D: the scene, 4-D: the
//! montage's grid of views, which through the manifold prior's coupling shape every other view),
//! with S_v g >= 0. ADMM splits z = D S g (gradients) and w = S g (non-negativity): the g-update
//! solves (H + rho A^T A) g = H g0 + rho A^T (c - u), A = [D S; S], with one Cholesky factor for
//! every iteration, level and channel; z and w are closed-form (shrinkage, clamping), from
//! over-relaxed targets. Where the views are few enough, an iteration never forms g: it maps
//! the targets to the views through P = A (H + rho A^T A)^{-1} A^T (`ViewUpdate`). Stopping:
//! primal and dual residuals relative to their scales below the tolerance, or the iteration cap.
//!
//! The weight mu_c of every channel is chosen by the discrepancy principle: the largest mu
//! whose fit leaves the residual |y - B f|^2 at N s_c^2, the noise (with model error) the
//! Gaussian solve found; a search over log mu, warm-started.

use faer::{Mat, MatRef, Par};
use serde::Serialize;

use super::posterior::{cholesky_factor, cholesky_solve_in_place, StandardisedSystem};
use crate::basis::leading_views::LeadingViews;
use crate::error::{Error, Result};

/// The ADMM's stopping rule.
#[derive(Debug, Clone, Copy)]
pub struct TvOptions {
    /// Relative primal and dual residual at which an ADMM solve stops.
    pub tolerance: f64,
    /// Iterations after which it stops whatever the residuals.
    pub max_iterations: usize,
    /// ADMM solves the weight search may spend (0: none, the non-negative solve alone).
    pub max_levels: usize,
}

impl Default for TvOptions {
    fn default() -> TvOptions {
        TvOptions { tolerance: 1e-3, max_iterations: 300, max_levels: 8 }
    }
}

/// What report.json says of the edge-preserving solve.
#[derive(Debug, Clone, Serialize)]
pub struct TvReport {
    /// Views the TV term acts on (wall cells).
    pub view_cells: Vec<usize>,
    /// The chosen weight mu per channel (standardised objective units per radiance unit of variation).
    pub weight: Vec<f64>,
    /// Residual |y - B f|^2 per channel at the chosen weight, and the discrepancy target N s_c^2.
    pub residual: Vec<f64>,
    /// The target N s_c^2 per channel.
    pub target: Vec<f64>,
    /// The Gaussian MAP's residual per channel.
    pub gaussian_residual: Vec<f64>,
    /// Total variation of the views per channel: Gaussian MAP, then the TV solution.
    pub total_variation: [Vec<f64>; 2],
    /// Share of the views' values below zero in the Gaussian MAP (the TV solution has none).
    pub negative_share_gaussian: f64,
    /// ADMM solves spent: the non-negativity-only one and each weight tried.
    pub levels: usize,
    /// ADMM iterations in all.
    pub iterations: usize,
    /// Whether the final ADMM solve met its tolerance.
    pub converged: bool,
    /// Relative primal and dual residuals at the end.
    pub final_residuals: [f64; 2],
    /// The ADMM penalty rho.
    pub rho: f64,
    /// Seconds spent.
    pub seconds: f64,
}

/// The views the TV term acts on, as maps of the unknowns it refines.
pub struct ViewSet<'a> {
    /// Each view's matrix of the real coefficients (M x K, K the penalised unknowns refined);
    /// may be empty where `fast` is given and `needs_view_matrices` says the ADMM does not read
    /// them.
    pub maps: &'a [Mat<f64>],
    /// The views' wall cells (for the report).
    pub cells: Vec<usize>,
    /// The scene grid (nx x ny = M).
    pub nx: usize,
    pub ny: usize,
    /// The views of the unknowns held fixed (V M x C), added to every view; None: zero.
    pub offset: Option<Mat<f64>>,
    /// The same map applied by scene FFTs: the iterations' products with A and A^T, and the
    /// Gram in closed form (`LeadingViews::gram_with_differences`).
    pub fast: Option<&'a LeadingViews<'a, 'a>>,
}

/// The linear map of the TV term: x = A g + offset (views, V M x T); D (the gradients) is
/// applied on the fly.
struct ViewMaps<'v> {
    /// A (V M x T), standardised; None where the FFT products serve and nothing projects.
    a: Option<Mat<f64>>,
    /// V M, the view values, and T, the unknowns.
    rows: usize,
    cols: usize,
    /// A by scene FFTs, with the columns' scales (`ViewSet::fast`).
    fast: Option<(&'v LeadingViews<'v, 'v>, Vec<f64>)>,
    /// The offset o and its share of the g-update's targets, (I + D^T D) o.
    offset: Option<(Mat<f64>, Mat<f64>)>,
    /// Values per view (M), the scene grid.
    m: usize,
    nx: usize,
    ny: usize,
}

/// The adjoint of `gradient_into`: out = D^T q for q = (x differences, y differences).
fn gradient_adjoint_into(q: &[f64], nx: usize, ny: usize, out: &mut [f64]) {
    let m = nx * ny;
    out.iter_mut().for_each(|v| *v = 0.0);
    for j in 0..ny {
        for i in 0..nx {
            let p = j * nx + i;
            if i + 1 < nx {
                out[p + 1] += q[p];
                out[p] -= q[p];
            }
            if j + 1 < ny {
                out[p + nx] += q[m + p];
                out[p] -= q[m + p];
            }
        }
    }
}

/// Forward differences of one view (nx x ny, row-major) along x then y; zero at the far edges.
fn gradient_into(x: &[f64], nx: usize, ny: usize, out: &mut [f64]) {
    let m = nx * ny;
    for j in 0..ny {
        for i in 0..nx {
            let p = j * nx + i;
            out[p] = if i + 1 < nx { x[p + 1] - x[p] } else { 0.0 };
            out[m + p] = if j + 1 < ny { x[p + nx] - x[p] } else { 0.0 };
        }
    }
}

impl<'v> ViewMaps<'v> {
    /// From the views' matrices of the real coefficients (M x K each), scaled to standardised
    /// columns (sd), with zero columns for the nuisance ones (T in all).
    /// `views` is read only where A is (`needs_view_matrices`); `count` is the number of views.
    #[allow(clippy::too_many_arguments)]
    fn new(views: &[Mat<f64>], count: usize, sd: &[f64], t: usize, nx: usize, ny: usize, offset: Option<Mat<f64>>, fast: Option<&'v LeadingViews<'v, 'v>>) -> Result<ViewMaps<'v>> {
        let m = nx * ny;
        let rows = count * m;
        let a = if needs_view_matrices(rows, t, fast.is_some()) {
            if views.len() != count {
                return Err(Error::numerical("tv", "the views' matrices were not formed where the ADMM reads them"));
            }
            let mut a = Mat::<f64>::zeros(rows, t);
            for (b, s) in views.iter().enumerate() {
                for c in 0..sd.len() {
                    for r in 0..m {
                        a[(b * m + r, c)] = s[(r, c)] * sd[c];
                    }
                }
            }
            Some(a)
        } else {
            None
        };
        let mut maps = ViewMaps { a, rows, cols: t, fast: fast.map(|f| (f, sd.to_vec())), offset: None, m, nx, ny };
        maps.offset = offset.map(|o| {
            let mut target = maps.dt(maps.d(o.as_ref()).as_ref());
            target += &o;
            (o, target)
        });
        Ok(maps)
    }

    /// A, where it is held (see `a`).
    fn dense(&self) -> &Mat<f64> {
        self.a.as_ref().expect("ViewMaps::new holds A wherever it is read")
    }

    /// G = A^T A + (D A)^T (D A) = A^T (A + D^T D A) (T x T): in closed form through the FFT
    /// products' waves, else from A.
    fn gram(&self) -> Mat<f64> {
        match &self.fast {
            Some((f, sd)) => {
                let mut g = f.gram_with_differences();
                let k = g.nrows().min(sd.len());
                if k == self.cols && g.nrows() == k {
                    // Standardised in place (no second T x T).
                    for j in 0..k {
                        for i in 0..k {
                            g[(i, j)] *= sd[i] * sd[j];
                        }
                    }
                    g
                } else {
                    Mat::from_fn(self.cols, self.cols, |i, j| if i < k && j < k { sd[i] * g[(i, j)] * sd[j] } else { 0.0 })
                }
            }
            None => {
                let a = self.dense();
                let mut e = self.dt(self.d(a.as_ref()).as_ref());
                e += a;
                a.transpose() * &e
            }
        }
    }

    /// The views x = A g + offset (V M x C) of standardised unknowns g (T x C).
    fn views(&self, g: MatRef<'_, f64>) -> Mat<f64> {
        let mut x = match &self.fast {
            Some((f, sd)) => f.apply(g.subrows(0, f.cols()), sd),
            None => self.dense() * g,
        };
        if let Some((o, _)) = &self.offset {
            x += o;
        }
        x
    }

    /// A^T x (T x C) of views x (V M x C).
    fn adjoint(&self, x: MatRef<'_, f64>) -> Mat<f64> {
        match &self.fast {
            Some((f, sd)) => {
                let mut g = Mat::<f64>::zeros(self.cols, x.ncols());
                g.as_mut().subrows_mut(0, f.cols()).copy_from(f.adjoint(x, sd));
                g
            }
            None => self.dense().transpose() * x,
        }
    }

    /// D x of views x (V M x C): every view's gradients (2 V M x C).
    fn d(&self, x: MatRef<'_, f64>) -> Mat<f64> {
        let (m, v) = (self.m, self.rows / self.m.max(1));
        let mut out = Mat::<f64>::zeros(2 * v * m, x.ncols());
        let (mut col, mut grad) = (vec![0.0; m], vec![0.0; 2 * m]);
        for c in 0..x.ncols() {
            for b in 0..v {
                for r in 0..m {
                    col[r] = x[(b * m + r, c)];
                }
                gradient_into(&col, self.nx, self.ny, &mut grad);
                for (r, g) in grad.iter().enumerate() {
                    out[(2 * b * m + r, c)] = *g;
                }
            }
        }
        out
    }

    /// D^T q (q: 2 V M x C).
    fn dt(&self, q: MatRef<'_, f64>) -> Mat<f64> {
        let (m, v) = (self.m, self.rows / self.m.max(1));
        let mut out = Mat::<f64>::zeros(v * m, q.ncols());
        let (mut col, mut adj) = (vec![0.0; 2 * m], vec![0.0; m]);
        for c in 0..q.ncols() {
            for b in 0..v {
                for r in 0..2 * m {
                    col[r] = q[(2 * b * m + r, c)];
                }
                gradient_adjoint_into(&col, self.nx, self.ny, &mut adj);
                for (r, g) in adj.iter().enumerate() {
                    out[(b * m + r, c)] = *g;
                }
            }
        }
        out
    }

    /// Isotropic total variation of A g per channel.
    fn total_variation(&self, dx: MatRef<'_, f64>) -> Vec<f64> {
        let (m, v) = (self.m, self.rows / self.m.max(1));
        (0..dx.ncols()).map(|c| (0..v).map(|b| (0..m).map(|p| dx[(2 * b * m + p, c)].hypot(dx[(2 * b * m + m + p, c)])).sum::<f64>()).sum()).collect()
    }
}

fn norm(x: MatRef<'_, f64>) -> f64 {
    x.norm_l2()
}

/// ADMM state for every channel.
struct State {
    z: Mat<f64>,
    w: Mat<f64>,
    uz: Mat<f64>,
    uw: Mat<f64>,
    g: Mat<f64>,
}

/// The edge-preserving MAP of every channel. `g0` is the minimiser of the system's Gaussian
/// part (standardised, T x C: the Gaussian MAP, or on the iterative path the block's change
/// that CG's residual leaves, about zero), `views` the views it acts on (`ViewSet`), `sd` the
/// prior standard deviations of the K penalised columns, `noise_sigma` the Gaussian solve's per
/// channel. Returns the standardised solution (T x C) and the report.
pub fn solve_tv(sys: &StandardisedSystem, g0: &Mat<f64>, views: ViewSet<'_>, sd: &[f64], noise_sigma: &[f64], opts: TvOptions) -> Result<(Mat<f64>, TvReport)> {
    let t0 = std::time::Instant::now();
    let (t, ch) = (sys.m.nrows(), g0.ncols());
    let ViewSet { maps: views, cells: view_cells, nx, ny, offset, fast } = views;
    let count = fast.map_or(views.len(), |f| f.rows() / (nx * ny).max(1));
    let maps = ViewMaps::new(views, count, sd, t, nx, ny, offset, fast)?;
    let h = sys.h();
    // G = A^T A + (D A)^T (D A), and rho balancing H against it.
    let gram = maps.gram();
    let trace_h: f64 = (0..t).map(|i| h[(i, i)]).sum();
    let trace_g: f64 = (0..t).map(|i| gram[(i, i)]).sum();
    if !(trace_g > 0.0) {
        return Err(Error::numerical("tv", "the views do not depend on the coefficients"));
    }
    let hg0 = super::posterior::symmetric_product(&h, g0.as_ref());
    let mut rho = trace_h / trace_g;
    let projected = projects(maps.rows, t, maps.fast.is_some());
    let mut split = Splitting::new(&h, &gram, &maps, &hg0, rho, projected)?;
    let x0 = maps.views(g0.as_ref());
    let dx0 = maps.d(x0.as_ref());
    let tv0 = maps.total_variation(dx0.as_ref());
    let negatives = (0..ch).map(|c| (0..x0.nrows()).filter(|&i| x0[(i, c)] < 0.0).count()).sum::<usize>();
    let negative_share_gaussian = negatives as f64 / (x0.nrows() * ch).max(1) as f64;
    let gaussian_residual = sys.misfit(g0.as_ref());
    let k = sd.len() as f64;
    let mut st = State { z: dx0.clone(), w: Mat::from_fn(x0.nrows(), ch, |i, c| x0[(i, c)].max(0.0)), uz: Mat::zeros(dx0.nrows(), ch), uw: Mat::zeros(x0.nrows(), ch), g: g0.clone() };
    // Non-negativity alone first (mu = 0): its residual is the baseline the weight adds to, and
    // rho is balanced on it (residual balancing, Boyd et al. 2011, 3.4.1: refactorised at most 3 times).
    let (mut iterations, mut levels) = (0, 1);
    let mut refactorised = 0;
    // The last ADMM solve's figures (with no weight searched, the non-negative solve's).
    let (mut converged, mut final_residuals): (bool, [f64; 2]);
    loop {
        let (its, ok, res) = admm(&maps, &split, &hg0, &vec![0.0; ch], &mut st, opts);
        iterations += its;
        (converged, final_residuals) = (ok, res);
        let ratio = res[0] / res[1].max(1e-300);
        if ok || refactorised == 3 || (0.1..=10.0).contains(&ratio) {
            break;
        }
        let new_rho = rho * ratio.sqrt().clamp(0.01, 100.0);
        // Scaled duals u = y / rho follow rho.
        st.uz *= faer::Scale(rho / new_rho);
        st.uw *= faer::Scale(rho / new_rho);
        rho = new_rho;
        split = Splitting::new(&h, &gram, &maps, &hg0, rho, projected)?;
        refactorised += 1;
    }
    drop(gram);
    drop(h);
    let baseline = sys.misfit(st.g.as_ref());
    // The discrepancy principle on top of what non-negativity costs: the residual may grow to
    // N s_c^2, the noise (with model error) the Gaussian solve found, plus that cost.
    let target: Vec<f64> = (0..ch).map(|c| baseline[c] + (sys.n_obs as f64 * noise_sigma[c].powi(2) - gaussian_residual[c]).max(0.0)).collect();
    // A first weight where the TV term is of the size of the quadratic's at the truth (s^2 K / 2).
    let mut mu: Vec<f64> = (0..ch).map(|c| noise_sigma[c].powi(2) * k / (2.0 * tv0[c].max(1e-300))).collect();
    // Per channel: the largest weight seen under the target and the smallest above it (log mu).
    let mut below: Vec<Option<(f64, Vec<f64>)>> = vec![None; ch];
    let mut above: Vec<Option<f64>> = vec![None; ch];
    let mut residual = baseline.clone();
    let st_nonneg = st.g.clone();
    for _ in 0..opts.max_levels {
        levels += 1;
        let (its, ok, res) = admm(&maps, &split, &hg0, &mu, &mut st, opts);
        iterations += its;
        converged = ok;
        final_residuals = res;
        let fit = sys.misfit(st.g.as_ref());
        let mut settled = true;
        for c in 0..ch {
            if fit[c] <= target[c] {
                if below[c].as_ref().is_none_or(|(m, _)| mu[c] > *m) {
                    below[c] = Some((mu[c], (0..t).map(|i| st.g[(i, c)]).collect()));
                    residual[c] = fit[c];
                }
            } else if above[c].is_none_or(|m| mu[c] < m) {
                above[c] = Some(mu[c]);
            }
            // The next weight: by factors of 4 until bracketed, then halving log mu.
            let next = match (&below[c], above[c]) {
                (Some((lo, _)), Some(hi)) => (lo * hi).sqrt(),
                (Some((lo, _)), None) => lo * 4.0,
                (None, Some(hi)) => hi / 4.0,
                (None, None) => mu[c],
            };
            let bracket_ok = matches!((&below[c], above[c]), (Some((lo, _)), Some(hi)) if hi / lo < 2.0);
            if !bracket_ok {
                settled = false;
            }
            mu[c] = next;
        }
        if settled {
            break;
        }
    }
    // Each channel at the largest weight that met the target (non-negativity alone where none did).
    let mut g = st_nonneg;
    let mut weight = vec![0.0; ch];
    for c in 0..ch {
        if let Some((m, col)) = &below[c] {
            weight[c] = *m;
            for i in 0..t {
                g[(i, c)] = col[i];
            }
        }
    }
    let tv1 = maps.total_variation(maps.d(maps.views(g.as_ref()).as_ref()).as_ref());
    Ok((g, TvReport { view_cells, weight, residual, target, gaussian_residual, total_variation: [tv0, tv1], negative_share_gaussian, levels, iterations, converged, final_residuals, rho, seconds: t0.elapsed().as_secs_f64() }))
}

/// Iterations between checks of the ADMM's residuals (each check costs a pass over A).
const CHECK_EVERY: usize = 5;

/// The over-relaxation of the ADMM's splitting targets (Boyd et al. 2011, 3.4.3: 1.5-1.8 is
/// their range; 1.8 took 520 against 825 iterations on the small bench's two squares).
const RELAXATION: f64 = 1.8;

/// How an ADMM iteration maps the splitting's targets r = D^T (z - uz) + (w - uw), less
/// (I + D^T D) o where the views have an offset o (V M x C), to
/// the views x = A g of its g-update g = K^{-1} (H g0 + rho A^T r), K = H + rho A_s^T A_s.
enum ViewUpdate {
    /// Through g: A^T r, two triangular solves with K's factor, A g.
    Lifted,
    /// x = x0 + rho P r with P = A K^{-1} A^T (V M x V M) and x0 = A K^{-1} H g0 + offset. rho P is a
    /// contraction (K >= rho A^T A), so f32 keeps 6e-8 of it per entry: one pass over V M x V M
    /// f32 values per iteration instead of two over A's V M x T and two over K's factor.
    Projected { p: Mat<f32>, x0: Mat<f64> },
}

/// Multiply-adds of P's formation (T V M (T + V M) per penalty) that the bytes an iteration's
/// projected update saves may pay for (`projects`): about 300 iterations over about 2 penalties,
/// a multiply-add of the formation (near this machine's peak, about 25 G/s in f64) weighed as
/// 0.4 of a byte read (about 10 GB/s). Measured on both sides of it: the small rig, K = 2000,
/// `tv` (T = 2000, V M = 1764: 1.3e10 against 375 x 5.2e7) 8.9 / 9.4 s projected against 10.1 /
/// 11.7 s lifted; the paper rig's grown block (T = 6000, V M = 8100: 6.9e11 against 375 x 3.1e8)
/// `nonneg`'s ADMM 62.0 s projected against 16.7 s lifted.
const PROJECTION_PAYBACK: f64 = 375.0;

/// Whether the ADMM projects (`ViewUpdate::Projected`): the fewer bytes read an iteration. With
/// dense products the lifted update reads A twice and K's factor, the projected one P in f32:
/// it projects where P holds no more bytes than A (V M <= 2 T). With FFT products (`fast`) the
/// lifted update reads only K's factor (16 T^2 bytes an iteration, both triangular solves)
/// against P's 4 (V M)^2, and forming P costs T V M (T + V M) multiply-adds per penalty: it
/// projects where the bytes saved pay for that (`PROJECTION_PAYBACK`).
pub(crate) fn projects(view_values: usize, unknowns: usize, fast: bool) -> bool {
    if !fast {
        return view_values <= 2 * unknowns;
    }
    let (vm, t) = (view_values as f64, unknowns as f64);
    let saved = 16.0 * t * t - 4.0 * vm * vm;
    saved > 0.0 && t * vm * (t + vm) <= PROJECTION_PAYBACK * saved
}

/// Whether the ADMM reads the views' dense matrices (`ViewSet::maps`) for `view_values` (V M)
/// values of `unknowns` (T): without FFT products, or where it projects. Elsewhere the caller
/// need not form them.
pub fn needs_view_matrices(view_values: usize, unknowns: usize, fast: bool) -> bool {
    !fast || projects(view_values, unknowns, fast)
}

/// The ADMM's linear step at one penalty rho: K's Cholesky factor and the views' update.
struct Splitting {
    rho: f64,
    l: Mat<f64>,
    update: ViewUpdate,
}

impl Splitting {
    /// Factorises K = H + rho G (`gram` G = A_s^T A_s) and, where `projected`, forms P.
    fn new(h: &Mat<f64>, gram: &Mat<f64>, maps: &ViewMaps, hg0: &Mat<f64>, rho: f64, projected: bool) -> Result<Splitting> {
        let t = h.nrows();
        let mut k = h.clone();
        for j in 0..t {
            for i in j..t {
                k[(i, j)] += rho * gram[(i, j)];
            }
        }
        let l = cholesky_factor(&k).ok_or_else(|| Error::numerical("tv", "H + rho A^T A is not positive definite"))?;
        drop(k);
        let vm = maps.rows;
        let update = if projected {
            // P = X^T X with X = L^{-1} A^T.
            let mut x = maps.dense().transpose().to_owned();
            faer::linalg::triangular_solve::solve_lower_triangular_in_place(l.as_ref(), x.as_mut(), Par::rayon(0));
            let p64 = x.transpose() * &x;
            drop(x);
            let p = Mat::<f32>::from_fn(vm, vm, |i, j| p64[(i, j)] as f32);
            let mut gh = hg0.clone();
            cholesky_solve_in_place(l.as_ref(), gh.as_mut());
            ViewUpdate::Projected { p, x0: maps.views(gh.as_ref()) }
        } else {
            ViewUpdate::Lifted
        };
        Ok(Splitting { rho, l, update })
    }

    /// The g-update's coefficients g = K^{-1} (H g0 + rho A^T r) (T x C).
    fn coefficients(&self, maps: &ViewMaps, hg0: &Mat<f64>, r: MatRef<'_, f64>) -> Mat<f64> {
        let mut g = maps.adjoint(r);
        g *= faer::Scale(self.rho);
        g += hg0;
        cholesky_solve_in_place(self.l.as_ref(), g.as_mut());
        g
    }

    /// The g-update's views x = A g (V M x C).
    fn views(&self, maps: &ViewMaps, hg0: &Mat<f64>, r: MatRef<'_, f64>) -> Mat<f64> {
        match &self.update {
            ViewUpdate::Lifted => maps.views(self.coefficients(maps, hg0, r).as_ref()),
            ViewUpdate::Projected { p, x0 } => {
                let r32 = Mat::<f32>::from_fn(r.nrows(), r.ncols(), |i, c| r[(i, c)] as f32);
                let pr = p * &r32;
                Mat::from_fn(r.nrows(), r.ncols(), |i, c| x0[(i, c)] + self.rho * pr[(i, c)] as f64)
            }
        }
    }
}

/// ADMM at weights `mu` (per channel) from the state `st`, to the tolerance or the cap, over-relaxed.
/// Returns the iterations, whether it converged and the final relative residuals; `st.g` is the
/// last g-update's coefficients.
fn admm(maps: &ViewMaps, split: &Splitting, hg0: &Mat<f64>, mu: &[f64], st: &mut State, opts: TvOptions) -> (usize, bool, [f64; 2]) {
    let (m, views) = (maps.m, maps.rows / maps.m.max(1));
    let (ch, rho) = (mu.len(), split.rho);
    let mut last = [f64::INFINITY; 2];
    let mut r = Mat::<f64>::zeros(maps.rows, ch);
    let mut done = (opts.max_iterations, false);
    for it in 1..=opts.max_iterations {
        // g-update: (H + rho A_s^T A_s) g = H g0 + rho A_s^T (c - u), seen through its views.
        // With an offset o the constraints read A_s g + o_s = c: the targets less o_s, through A_s^T.
        r = &maps.dt((&st.z - &st.uz).as_ref()) + &(&st.w - &st.uw);
        if let Some((_, target)) = &maps.offset {
            r -= target;
        }
        let x = split.views(maps, hg0, r.as_ref());
        let dx = maps.d(x.as_ref());
        let check = it % CHECK_EVERY == 0 || it == opts.max_iterations;
        let old = check.then(|| (st.z.clone(), st.w.clone()));
        // z: isotropic shrinkage of (relaxed dx + uz) by mu / rho per pixel; w: clamped at zero;
        // the relaxed targets alpha A_s g + (1 - alpha) c are formed in place of z and w.
        let a = RELAXATION;
        for c in 0..ch {
            let thr = mu[c] / rho;
            for b in 0..views {
                for p in 0..m {
                    let (ix, iy) = (2 * b * m + p, 2 * b * m + m + p);
                    let (hx, hy) = (a * dx[(ix, c)] + (1.0 - a) * st.z[(ix, c)], a * dx[(iy, c)] + (1.0 - a) * st.z[(iy, c)]);
                    let (vx, vy) = (hx + st.uz[(ix, c)], hy + st.uz[(iy, c)]);
                    let mag = vx.hypot(vy);
                    let scale = if mag > thr { 1.0 - thr / mag } else { 0.0 };
                    st.z[(ix, c)] = vx * scale;
                    st.z[(iy, c)] = vy * scale;
                    // u += relaxed - z.
                    st.uz[(ix, c)] = vx - st.z[(ix, c)];
                    st.uz[(iy, c)] = vy - st.z[(iy, c)];
                }
            }
            for i in 0..x.nrows() {
                let v = a * x[(i, c)] + (1.0 - a) * st.w[(i, c)] + st.uw[(i, c)];
                st.w[(i, c)] = v.max(0.0);
                st.uw[(i, c)] = v - st.w[(i, c)];
            }
        }
        // Residuals (Boyd et al. 2011, section 3.3), relative; every CHECK_EVERY iterations.
        let Some((z_old, w_old)) = old else { continue };
        let primal = (norm((&dx - &st.z).as_ref()).powi(2) + norm((&x - &st.w).as_ref()).powi(2)).sqrt();
        let scale_p = (norm(dx.as_ref()).powi(2) + norm(x.as_ref()).powi(2)).sqrt().max((norm(st.z.as_ref()).powi(2) + norm(st.w.as_ref()).powi(2)).sqrt()).max(1e-300);
        // The dual residual rho A_s^T (c - c_old) and its scale rho A_s^T u, one pass over A.
        let mut both = Mat::<f64>::zeros(maps.rows, 2 * ch);
        both.as_mut().subcols_mut(0, ch).copy_from(&maps.dt((&st.z - &z_old).as_ref()) + &(&st.w - &w_old));
        both.as_mut().subcols_mut(ch, ch).copy_from(&maps.dt(st.uz.as_ref()) + &st.uw);
        let back = maps.adjoint(both.as_ref());
        last = [primal / scale_p, norm(back.as_ref().subcols(0, ch)) / norm(back.as_ref().subcols(ch, ch)).max(1e-300)];
        if last[0] <= opts.tolerance && last[1] <= opts.tolerance {
            done = (it, true);
            break;
        }
    }
    st.g = split.coefficients(maps, hg0, r.as_ref());
    (done.0, done.1, last)
}

#[cfg(test)]
#[path = "tv_tests.rs"]
mod tests;

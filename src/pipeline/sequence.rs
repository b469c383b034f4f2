//! Capture sequences: many captures of one rig (a person moving behind the corner) re-solved
//! with one calibration. The first frame is solved in full (components, noise level, background
//! and, on the dense path, the factor of the posterior precision); every later frame is solved
//! at that level with what the first left: on the dense path B^T Y and two triangular solves
//! with the kept factor, on the iterative path conjugate gradients started from the Galerkin
//! solution in the first solve's search directions. Frames go through in batches whose
//! channels are the columns of one matrix, so the products with B are matrix-matrix.

use std::time::Instant;

use faer::Mat;
use serde::Serialize;

use super::{choose_basis, solve_observation, wall_model::NoiseModel, ReconstructOptions, SolverChoice, SolverPath};
use crate::basis::factored::FactoredB;
use crate::basis::Operator;
use crate::error::{Error, Result};
use crate::prior::Basis;
use crate::solve::{self, background, posterior, Solution};
use crate::transport::Transport;

/// Frames re-solved together by default. On the dense path a batch's triangular solves read the
/// K x K factor once, and at K = 10^4 that read, not the arithmetic, bounds them: measured per
/// column 7.5 ms with 24 columns (8 frames of 3 channels), 5.4-6 ms with 48, 4.1 ms with 96.
pub const DEFAULT_BATCH: usize = 32;

/// Conjugate-gradient iterations of a re-solve after the Galerkin start (7 at the paper's
/// scale, 2 to 7 on smaller rigs) and of a first solve (30 to 40), for `sequence_path`'s model.
const CG_RESOLVE_ITERATIONS: f64 = 7.0;
const CG_FIRST_ITERATIONS: f64 = 40.0;

/// The path for a sequence of `frames` captures of `channels` channels. `Auto` takes
/// `SolverChoice::path`'s, except where that is the iterative path and the dense one fits in
/// memory: then the dense path when its one factorisation, shared by every frame, costs less
/// in all than conjugate gradients on each frame. In multiply-adds: the dense solve
/// (`dense_work`) and per frame and channel B^T y (4 W, W the factored B's complex
/// multiply-adds a pass) and two triangular solves (K^2), against 40 iterations on the first
/// frame and 7 on each later one, 8 W an iteration. At the paper's scale (K = 10^4, 3
/// channels) the dense path from about 420 frames on (measured: first frame 89-121 s against
/// 6.4-6.9 s, then about 25 against 3.4-3.9 frames per second; docs/performance.md).
pub fn sequence_path(choice: SolverChoice, transport: &Transport, basis: &Basis, fixed: u128, frames: usize, channels: usize) -> SolverPath {
    let (wall, cells) = (&transport.wall, transport.n_scene());
    let path = choice.path(wall, cells, basis, fixed);
    if choice != SolverChoice::Auto || path == SolverPath::Dense || !super::dense_fits(wall, cells, basis, fixed) {
        return path;
    }
    let w = crate::basis::factored::Lines::pass_work(wall, basis);
    let k = basis.n_real as f64;
    let (later, columns) = (frames.saturating_sub(1) as f64, channels as f64);
    let dense = super::dense_work(wall, cells, basis) + columns * (1.0 + later) * (4.0 * w + k * k);
    let iterative = columns * (CG_FIRST_ITERATIONS + later * CG_RESOLVE_ITERATIONS) * 8.0 * w;
    if dense < iterative { SolverPath::Dense } else { SolverPath::Iterative }
}

/// What one frame's solve cost and found.
#[derive(Debug, Clone, Serialize)]
pub struct FrameFigures {
    /// Seconds of the frame's solve (its share of its batch's; the first frame: the full solve).
    pub seconds: f64,
    /// Conjugate-gradient iterations of its batch (0 on the dense path).
    pub iterations: usize,
    /// Per channel sqrt(q / N), observation units, q the frame's misfit at the sequence's level:
    /// |y - B f|^2 on the dense path, |y - B f|^2 + lambda |g|^2 (the profiled noise's
    /// numerator, as a single CG solve reports it) on the iterative path.
    pub residual_sigma: Vec<f64>,
}

/// What a sequence's solve found, for `sequence.json`.
#[derive(Debug, Clone, Serialize)]
pub struct SequenceSummary {
    /// The solver, as report.json names it.
    pub solver: String,
    /// Real components K.
    pub components: usize,
    /// Lambda relative to trace(M) / K, chosen on the first frame and kept.
    pub lambda_relative: f64,
    /// How the first frame's noise level was chosen.
    pub noise_mode: String,
    /// The wall background's degree (dense path, chosen on the first frame).
    pub background_order: Option<usize>,
    /// Frames per batch.
    pub batch: usize,
    /// Seconds of the first frame's full solve (components, noise level, factor).
    pub first_frame_seconds: f64,
    /// Seconds of every later frame's solve together.
    pub resolve_seconds: f64,
    /// Later frames re-solved per second (their count over `resolve_seconds`).
    pub frames_per_second: f64,
    /// Per frame, in order.
    pub frames: Vec<FrameFigures>,
    /// Things the user should know.
    pub warnings: Vec<String>,
}

/// Where a sequence's captures come from: loaded one batch at a time, so a long recording is
/// never held whole.
pub trait FrameSource {
    /// Number of frames.
    fn frames(&self) -> usize;
    /// Frame `f` as `[channel][wall cell]`.
    fn load(&mut self, f: usize) -> Result<Vec<Vec<f64>>>;
}

/// Frames held in memory (`[frame][channel][wall cell]`).
impl FrameSource for Vec<Vec<Vec<f64>>> {
    fn frames(&self) -> usize {
        self.len()
    }

    fn load(&mut self, f: usize) -> Result<Vec<Vec<f64>>> {
        Ok(self[f].clone())
    }
}

/// Checks that frame `f` has `channels` channels of `n_wall` wall cells, all finite.
fn checked(f: usize, frame: Vec<Vec<f64>>, channels: usize, n_wall: usize) -> Result<Vec<Vec<f64>>> {
    if frame.len() != channels || frame.iter().any(|c| c.len() != n_wall) {
        return Err(Error::Refused(format!("frame {f} has {} channels of {} wall cells, the first {channels} of {n_wall}", frame.len(), frame.first().map_or(0, Vec::len))));
    }
    for ch in &frame {
        super::check_finite("observation", &format!("frame {f}"), ch)?;
    }
    Ok(frame)
}

/// Loads the frames of `range` from `source`, each `checked`.
fn load_checked(source: &mut dyn FrameSource, range: std::ops::Range<usize>, channels: usize, n_wall: usize) -> Result<Vec<Vec<Vec<f64>>>> {
    range.map(|f| checked(f, source.load(f)?, channels, n_wall)).collect()
}

/// Solves every frame of `source` and hands each frame's coefficients (one vector per channel)
/// to `sink` in order, with the operator they are on. Frames are loaded a batch at a time and
/// must all have the channels and wall cells of the first. The white noise model is used
/// (per-frame weights would change the system between frames) and no error bars are taken.
pub fn solve_sequence(transport: &Transport, source: &mut dyn FrameSource, opts: &ReconstructOptions, batch: usize, progress: &dyn Fn(&str), sink: &mut dyn FnMut(usize, &Operator<'_>, &[Vec<f64>]) -> Result<()>) -> Result<(Basis, SequenceSummary)> {
    let count = source.frames();
    if count == 0 {
        return Err(Error::Refused("the sequence holds no frames".into()));
    }
    let n_wall = transport.n_wall();
    let first = source.load(0)?;
    let channels = first.len();
    let first = checked(0, first, channels, n_wall)?;
    let batch = batch.max(1);
    // The later frames' batches: index ranges into the source.
    let batches: Vec<std::ops::Range<usize>> = (1..count).step_by(batch).map(|a| a..(a + batch).min(count)).collect();
    let opts = ReconstructOptions { noise_model: NoiseModel::White, error_bars: false, ..opts.clone() };
    let mut warnings = Vec::new();
    let basis = choose_basis(transport, &opts, &mut warnings);
    // Nothing of a light field's size is held: only the views the sink keeps.
    let fixed = super::fixed_bytes_streaming(n_wall, transport.n_scene());
    let path = sequence_path(opts.solver, transport, &basis, fixed, count, channels);
    let path_note = (path == SolverPath::Dense && opts.solver.path(&transport.wall, transport.n_scene(), &basis, fixed) == SolverPath::Iterative).then(|| {
        format!("{count} frames at K = {}: one dense factorisation for them all costs less than conjugate gradients on each (a slower first frame, faster later ones); --solver cg keeps conjugate gradients", basis.n_real)
    });
    // The frames' solve takes the sequence's path (a long sequence may make the dense one pay).
    let opts = ReconstructOptions { solver: if path == SolverPath::Dense { SolverChoice::Dense } else { SolverChoice::Iterative }, ..opts };
    let t0 = Instant::now();
    let mut figures = Vec::with_capacity(count);
    let later = count - 1;
    let (summary_head, resolve_seconds) = match path {
        SolverPath::Dense => {
            let solved = solve_observation(transport, &first, &opts, fixed, progress)?;
            let op = Operator::new(transport, &solved.basis);
            let sol = &solved.solution;
            // The factored B where it fits beside the dense system; the operator's rows otherwise.
            let need = super::solver_bytes(SolverPath::Dense, &transport.wall, transport.n_scene(), &solved.basis) + FactoredB::bytes_for(&transport.wall, &solved.basis, crate::solve::leading_for(solved.basis.n_real)) + fixed;
            let b = (need < super::memory_budget_bytes() as u128).then(|| FactoredB::build(&op));
            let resolver = FactorResolver::of_dense(b.as_ref(), &op, sol)?;
            // The first frame's residual as every other frame's is measured (not the noise
            // level the search estimated).
            let (_, first_sigma) = resolver.solve(std::slice::from_ref(&first))?;
            figures.push(FrameFigures { seconds: t0.elapsed().as_secs_f64(), iterations: 0, residual_sigma: first_sigma.into_iter().next().unwrap_or_default() });
            sink(0, &op, &sol.coef)?;
            let first_seconds = t0.elapsed().as_secs_f64();
            progress(&format!("sequence: first frame solved ({first_seconds:.2} s); {later} more at its level, {batch} at a time"));
            let mut by_factor = |group: &[Vec<Vec<f64>>]| resolver.solve(group).map(|(coefs, sigmas)| (coefs, sigmas, 0));
            let seconds = resolve_batches(source, &batches, channels, n_wall, &op, sink, &mut figures, &mut by_factor)?;
            // (The solve made the same choice of components and says so itself.)
            warnings = solved.warnings.clone();
            ((sol.solver.clone(), sol.lambda_relative, sol.noise_mode.clone(), sol.background_order, first_seconds), seconds)
        }
        SolverPath::Iterative => {
            let op = Operator::new(transport, &basis);
            let problem = super::iterative::prepare(&op, &basis, &first, &opts, None, &mut warnings, progress)?;
            let prepared = problem.prepared(&basis.column_variances(), opts.cg.leading);
            let (sol, recycled) = problem.solve(&prepared, &first, opts.noise, opts.cg)?;
            figures.push(FrameFigures { seconds: t0.elapsed().as_secs_f64(), iterations: sol.iterative.as_ref().map_or(0, |o| o.iterations), residual_sigma: sol.noise_sigma.clone() });
            sink(0, &op, &sol.coef)?;
            warnings.extend(sol.warnings.iter().cloned());
            let first_seconds = t0.elapsed().as_secs_f64();
            progress(&format!("sequence: first frame solved ({first_seconds:.2} s); {later} more at its level, {batch} at a time"));
            let mut by_cg = |group: &[Vec<Vec<f64>>]| -> Result<Resolved> {
                let columns: Vec<Vec<f64>> = group.iter().flatten().cloned().collect();
                let s = recycled.resolve(&problem.b.project(&columns), opts.cg)?;
                warnings.extend(s.warnings.iter().cloned());
                let coefs = s.coef.chunks(channels).map(<[Vec<f64>]>::to_vec).collect();
                let sigmas = s.noise_sigma.chunks(channels).map(<[f64]>::to_vec).collect();
                Ok((coefs, sigmas, s.iterative.as_ref().map_or(0, |o| o.iterations)))
            };
            let seconds = resolve_batches(source, &batches, channels, n_wall, &op, sink, &mut figures, &mut by_cg)?;
            ((sol.solver.clone(), sol.lambda_relative, sol.noise_mode.clone(), sol.background_order, first_seconds), seconds)
        }
    };
    let (solver, lambda_relative, noise_mode, background_order, first_frame_seconds) = summary_head;
    warnings.extend(path_note);
    let summary = SequenceSummary {
        solver,
        components: basis.n_real,
        lambda_relative,
        noise_mode,
        background_order,
        batch,
        first_frame_seconds,
        resolve_seconds,
        frames_per_second: if later == 0 || resolve_seconds <= 0.0 { 0.0 } else { later as f64 / resolve_seconds },
        frames: figures,
        warnings,
    };
    Ok((basis, summary))
}

/// A batch's coefficients (per capture, per channel) and the seconds its re-solve took.
pub type TimedBatch = (Vec<Vec<Vec<f64>>>, f64);

/// Re-solves each batch of `batches` (per capture, per channel) with a dense solve's kept
/// factor, as a sequence's later frames are (B^T Y through the factored B, built once, and two
/// triangular solves); returns per batch each capture's coefficients (per channel) and the
/// seconds of its re-solve, the factored B's build apart. For `bench`'s dense figures.
pub fn resolve_by_factor(transport: &Transport, solved: &super::Solved, batches: &[&[Vec<Vec<f64>>]]) -> Result<Vec<TimedBatch>> {
    let op = Operator::new(transport, &solved.basis);
    let b = FactoredB::build(&op);
    let resolver = FactorResolver::of_dense(Some(&b), &op, &solved.solution)?;
    batches
        .iter()
        .map(|captures| {
            let t = Instant::now();
            let (coefs, _) = resolver.solve(captures)?;
            Ok((coefs, t.elapsed().as_secs_f64()))
        })
        .collect()
}

/// A batch's re-solve: per frame its coefficients (per channel) and residuals, and the batch's
/// CG iterations (0 for a direct solve).
type Resolved = (Vec<Vec<Vec<f64>>>, Vec<Vec<f64>>, usize);

/// Loads every batch of `source` in turn, re-solves it with `resolve` and hands each frame to
/// `sink` (its figures to `figures`, each frame a share of its batch's solve time). Returns the
/// seconds all batches took, loading included.
#[allow(clippy::too_many_arguments)]
fn resolve_batches(source: &mut dyn FrameSource, batches: &[std::ops::Range<usize>], channels: usize, n_wall: usize, op: &Operator<'_>, sink: &mut dyn FnMut(usize, &Operator<'_>, &[Vec<f64>]) -> Result<()>, figures: &mut Vec<FrameFigures>, resolve: &mut dyn FnMut(&[Vec<Vec<f64>>]) -> Result<Resolved>) -> Result<f64> {
    let t0 = Instant::now();
    for range in batches {
        let group = load_checked(source, range.clone(), channels, n_wall)?;
        let t = Instant::now();
        let (coefs, sigmas, iterations) = resolve(&group)?;
        let share = t.elapsed().as_secs_f64() / group.len() as f64;
        for (i, (coef, sigma)) in coefs.into_iter().zip(sigmas).enumerate() {
            sink(range.start + i, op, &coef)?;
            figures.push(FrameFigures { seconds: share, iterations, residual_sigma: sigma });
        }
    }
    Ok(t0.elapsed().as_secs_f64())
}

/// The dense path's re-solve by the first frame's factor of the posterior precision
/// H = D^1/2 B^T B D^1/2 + lambda I: B^T Y through the factored f32 B (`basis::factored`: no
/// FFT per wall row; the operator's rows where it does not fit in memory), the background
/// columns' part in f64, two triangular solves for every column at once, and the residual from
/// the normal equations (from B f on the operator's rows).
struct FactorResolver<'b, 'o> {
    b: Option<&'b FactoredB>,
    op: &'b Operator<'o>,
    /// Column scales: the prior standard deviations, then the nuisance columns'.
    sd: Vec<f64>,
    factor: Mat<f64>,
    /// The diagonal H adds to M (lambda, and the nuisance columns' ridge).
    ridge: Vec<f64>,
    nuisance: Option<Mat<f64>>,
    /// Penalised columns of the system (K, or a 2-D scene span's r).
    k: usize,
    /// The span the system was solved in (2-D with cross-validation): B_z^T y = Q^T B^T y and
    /// f = Q z.
    span: Option<std::sync::Arc<crate::basis::reduction::SceneSpan>>,
}

impl<'b, 'o> FactorResolver<'b, 'o> {
    /// From a dense solve's posterior (its factor and scales, its background's columns).
    fn of_dense(b: Option<&'b FactoredB>, op: &'b Operator<'o>, sol: &Solution) -> Result<FactorResolver<'b, 'o>> {
        let missing = || Error::numerical("solve", "the dense solve kept no posterior system to re-solve the sequence with");
        let post = sol.posterior.as_deref().ok_or_else(missing)?;
        let (system, _) = post.system.as_ref().ok_or_else(missing)?;
        let factor = post.factor().ok_or_else(not_definite)?.clone();
        let nuisance = sol.background_order.map(|o| background::columns(&op.transport.wall, o));
        let k = post.prior_sd().len();
        if k + nuisance.as_ref().map_or(0, |p| p.ncols()) != system.sd.len() {
            return Err(Error::numerical("solve", "the background's columns do not match the first frame's system"));
        }
        Ok(FactorResolver { b, op, sd: system.sd.clone(), factor, ridge: system.ridge.clone(), nuisance, k, span: post.span().cloned() })
    }

    /// The coefficients (per frame, per channel) and the residual standard deviations of a
    /// group of frames.
    fn solve(&self, group: &[Vec<Vec<f64>>]) -> Result<(Vec<Vec<Vec<f64>>>, Vec<Vec<f64>>)> {
        let channels = group[0].len();
        let columns: Vec<Vec<f64>> = group.iter().flatten().cloned().collect();
        let n_wall = self.op.rows();
        let sd = &self.sd;
        // B^T Y (then the background columns' N^T Y), scaled.
        // B^T y of the Fourier coefficients (K rows, then the nuisances' E).
        let bty: Mat<f64> = match self.b {
            Some(b) => {
                let bty = solve::cg::adjoint_of(b, &columns);
                let kf = bty.nrows();
                let nty = |j: usize, c: usize| self.nuisance.as_ref().map_or(0.0, |p| (0..n_wall).map(|n| p[(n, j)] * columns[c][n]).sum::<f64>());
                let e = self.nuisance.as_ref().map_or(0, |p| p.ncols());
                Mat::from_fn(kf + e, columns.len(), |i, c| if i < kf { bty[(i, c)] as f64 } else { nty(i - kf, c) })
            }
            None => solve::adjoint_with(self.op, &columns, self.nuisance.as_ref(), None),
        };
        // In a span, B_z^T y = Q^T (B^T y) on the penalised rows.
        let reduced = self.span.as_ref().map(|sp| sp.q.transpose() * bty.as_ref().subrows(0, sp.components()));
        let kf = self.span.as_ref().map_or(self.k, |sp| sp.components());
        let mut g = Mat::from_fn(sd.len(), columns.len(), |i, c| sd[i] * match &reduced {
            Some(z) if i < self.k => z[(i, c)],
            Some(_) => bty[(kf + i - self.k, c)],
            None => bty[(i, c)],
        });
        let rhs = g.clone();
        posterior::cholesky_solve_in_place(self.factor.as_ref(), g.as_mut());
        // The Fourier coefficients of every column: f = sd g, lifted by Q from a span.
        let flat: Vec<Vec<f64>> = (0..columns.len())
            .map(|c| {
                let x: Vec<f64> = (0..self.k).map(|i| sd[i] * g[(i, c)]).collect();
                match &self.span {
                    Some(sp) => sp.lift(&x),
                    None => x,
                }
            })
            .collect();
        let sigma: Vec<f64> = match self.b {
            // |y - B f|^2 = y^T y - 2 g^T b + g^T M g with H g = b, H = M + diag(ridge), so
            // y^T y - g^T b - sum_i ridge_i g_i^2: no product with B (it was a third of a
            // frame's time at the paper's scale).
            Some(_) => columns
                .iter()
                .enumerate()
                .map(|(c, y)| {
                    let yty: f64 = y.iter().map(|v| v * v).sum();
                    let gb: f64 = (0..sd.len()).map(|i| g[(i, c)] * rhs[(i, c)]).sum();
                    let ridge: f64 = (0..sd.len()).map(|i| self.ridge[i] * g[(i, c)] * g[(i, c)]).sum();
                    ((yty - gb - ridge).max(0.0) / n_wall as f64).sqrt()
                })
                .collect(),
            None => {
                let cols: Vec<Vec<f64>> = flat.iter().map(|f| self.op.apply(f)).collect();
                columns
                    .iter()
                    .enumerate()
                    .map(|(c, y)| {
                        let q: f64 = (0..n_wall)
                            .map(|n| {
                                let bg = self.nuisance.as_ref().map_or(0.0, |p| (0..p.ncols()).map(|j| p[(n, j)] * sd[self.k + j] * g[(self.k + j, c)]).sum::<f64>());
                                let r = y[n] - cols[c][n] - bg;
                                r * r
                            })
                            .sum();
                        (q / n_wall as f64).sqrt()
                    })
                    .collect()
            }
        };
        let coefs = flat.chunks(channels).map(<[Vec<f64>]>::to_vec).collect();
        let sigmas = sigma.chunks(channels).map(<[f64]>::to_vec).collect();
        Ok((coefs, sigmas))
    }
}

fn not_definite() -> Error {
    Error::numerical("solve", "the posterior precision is not positive definite")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solve::NoiseSpec;

    /// The re-solve through the factored f32 B and through the operator's f64 rows (the
    /// fallback where the factored B does not fit) give the same coefficients and residuals,
    /// and re-solving the first frame gives the first frame's solve.
    /// The same for a 2-D scene solved by cross-validation in its span (the factor is the span's,
    /// B_z^T y = Q^T B^T y, f = Q z).
    #[test]
    fn factored_and_row_re_solves_agree_with_the_solve() {
        for (depth, noise) in [("[0, 0.5]", NoiseSpec::Evidence), ("[0, 0]", NoiseSpec::Auto)] {
            let (t, _) = crate::basis::tests::sphere_rig([8.0, 6.0], [13, 10], depth, 60);
            let y: Vec<Vec<f64>> = (0..2).map(|c| (0..t.n_wall()).map(|n| 1.0 + 0.3 * c as f64 + (0.21 * n as f64).cos() + 0.05 * (n % 5) as f64).collect()).collect();
            let range = if depth == "[0, 0]" { [0.0, 0.0] } else { [0.0, 0.5] };
            let opts = ReconstructOptions { solver: SolverChoice::Dense, ..ReconstructOptions::new(60, range, noise, 2.0) };
            let solved = solve_observation(&t, &y, &opts, 0, &|_| {}).unwrap();
            let in_span = solved.solution.posterior.as_deref().unwrap().span().is_some();
            assert_eq!(in_span, noise == NoiseSpec::Auto, "{depth}: the 2-D cross-validated solve is the span's");
            let op = Operator::new(&t, &solved.basis);
            let b = FactoredB::build(&op);
            let fast = FactorResolver::of_dense(Some(&b), &op, &solved.solution).unwrap();
            let rows = FactorResolver::of_dense(None, &op, &solved.solution).unwrap();
            let (cf, sf) = fast.solve(std::slice::from_ref(&y)).unwrap();
            let (cr, sr) = rows.solve(std::slice::from_ref(&y)).unwrap();
            for c in 0..2 {
                let want = &solved.solution.coef[c];
                let scale = want.iter().fold(0.0f64, |a, v| a.max(v.abs()));
                let err = |got: &[f64]| got.iter().zip(want).fold(0.0f64, |a, (g, w)| a.max((g - w).abs())) / scale;
                // The span's solve formed its rows in f32 (`SceneSpan::fill_rows_at`), the
                // re-solve's B^T y is f64: a few 1e-6 apart there, 1e-9 otherwise.
                let tolerance = if in_span { 2e-5 } else { 1e-9 };
                assert!(err(&cr[0][c]) < tolerance, "rows: {:.2e}", err(&cr[0][c]));
                assert!(err(&cf[0][c]) < 1e-4, "factored: {:.2e}", err(&cf[0][c]));
                assert!((sf[0][c] / sr[0][c] - 1.0).abs() < 1e-4, "residual {} vs {}", sf[0][c], sr[0][c]);
            }
        }
    }

    /// At the paper's scale (K = 10^4, 3 channels) a short sequence stays on conjugate
    /// gradients and a long one takes one dense factorisation (break-even about 420 frames);
    /// a choice the user made is kept, and a rig dense already stays dense.
    #[test]
    fn a_long_sequence_makes_the_dense_factorisation_pay() {
        let rig = crate::rig::Rig::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("calibration/paper-rig.json")).unwrap();
        let t = crate::transport::compute(&rig).unwrap();
        let opts = ReconstructOptions::new(10000, [0.0, 0.5], NoiseSpec::Evidence, 2.0);
        let basis = crate::pipeline::choose_basis(&t, &opts, &mut Vec::new());
        let fixed = crate::pipeline::fixed_bytes_streaming(t.n_wall(), t.n_scene());
        let path = |choice, frames| sequence_path(choice, &t, &basis, fixed, frames, 3);
        assert_eq!(path(SolverChoice::Auto, 24), SolverPath::Iterative);
        assert_eq!(path(SolverChoice::Auto, 300), SolverPath::Iterative);
        assert_eq!(path(SolverChoice::Auto, 600), SolverPath::Dense);
        assert_eq!(path(SolverChoice::Iterative, 5000), SolverPath::Iterative);
        let small = crate::pipeline::choose_basis(&t, &ReconstructOptions::new(500, [0.0, 0.5], NoiseSpec::Evidence, 2.0), &mut Vec::new());
        assert_eq!(sequence_path(SolverChoice::Auto, &t, &small, fixed, 24, 3), SolverPath::Dense);
    }
}

//! `penumbra check-stability`: stiff and extreme cases run end to end (simulate → reconstruct) at a
//! small scale, each reporting the solver path, the condition estimate, the relative residual
//! |y - A l| / |y|, the view PSNR where a ground truth exists, and whether every output is finite.

use serde::Serialize;

use crate::app::simulate::simulate_in_memory;
use crate::error::Result;
use crate::pipeline::{reconstruct, BackgroundChoice, ReconstructOptions, SolverChoice, MONTAGE_VIEWS};
use crate::solve::cg::CgOptions;
use crate::rig::{Occluder, Rig};
use crate::sim::Scene;
use crate::solve::NoiseSpec;
use crate::views;

/// One stiff or extreme case.
pub struct Case {
    /// Short name.
    pub name: &'static str,
    /// What it checks.
    pub about: &'static str,
    /// The rig.
    pub rig: Rig,
    /// Observation PSNR, dB (infinite: no noise).
    pub obs_psnr_db: f64,
    /// Scale applied to the observation (units).
    pub obs_scale: f64,
    /// Noise setting of the reconstruction.
    pub noise: NoiseSpec,
    /// Real components K.
    pub components: usize,
    /// Prior depth range.
    pub depth_range: [f64; 2],
    /// Prior texture exponent.
    pub gamma: f64,
}

/// What a case gave.
#[derive(Debug, Clone, Serialize)]
pub struct Outcome {
    /// Case name.
    pub name: String,
    /// What it checks.
    pub about: String,
    /// Solver path: noise mode and any fallback.
    pub solver_path: String,
    /// Real components kept.
    pub components: usize,
    /// Condition estimate of the factorised system.
    pub condition_estimate: f64,
    /// |y - A l| / |y| of the reconstructed light field (0 when y = 0).
    pub relative_residual: f64,
    /// Mean view PSNR against the ground truth, dB (None when the truth is zero or unknown).
    pub psnr_db: Option<f64>,
    /// Every coefficient, light-field value and figure is finite.
    pub finite: bool,
    /// Warnings the run gave.
    pub warnings: Vec<String>,
    /// The iterative path on the same problem at the dense path's lambda: the relative
    /// difference of its coefficients from the dense ones, |f_cg - f_dense| / |f_dense|.
    pub iterative_difference: Option<f64>,
    /// Mean view PSNR of the iterative path's light field, dB.
    pub iterative_psnr_db: Option<f64>,
    /// How the iterative path ended (iterations, or why it was refused).
    pub iterative_path: String,
    /// A refusal, when the case was refused with a clear error instead.
    pub error: Option<String>,
}

/// The base rig of the cases: wall 30 x 20, scene 8 x 8, D = 45 in, 12 spheres.
pub const BASE_RIG: &str = r#"{"name":"stability","units":"inches","distance":45,
  "wall":{"width":36,"height":24,"cells":[30,20]},"scene":{"width":14,"height":14,"cells":[8,8]},
  "depth_range":[0,0.5],"visibility_supersample":1,
  "occluders":[{"type":"sphere_cloud","count":12,"radius":1.2,"min":[-8,-6,15],"max":[8,6,30],"seed":2}]}"#;

fn base() -> Rig {
    Rig::from_json(BASE_RIG, std::path::Path::new("<stability rig>")).expect("built-in rig is valid")
}

fn with(f: impl FnOnce(&mut Rig)) -> Rig {
    let mut r = base();
    f(&mut r);
    r
}

fn occluders(json: &str) -> Vec<Occluder> {
    serde_json::from_str(json).expect("built-in occluders parse")
}

/// The case list: the twelve kinds of stiff and extreme input, in 20 cases.
pub fn cases() -> Vec<Case> {
    let c = |name, about, rig: Rig, obs_psnr_db, noise, components: usize| {
        let depth_range = rig.depth_range;
        Case { name, about, rig, obs_psnr_db, obs_scale: 1.0, noise, components, depth_range, gamma: 2.0 }
    };
    let inf = f64::INFINITY;
    let mut v = vec![
        c("noise-free-s0", "noise-free observation, s = 0 given", base(), inf, NoiseSpec::Sigma(0.0), 400),
        c("noise-free-auto", "noise-free observation, --noise auto", base(), inf, NoiseSpec::Auto, 400),
        c("very-noisy", "obs PSNR 0 dB: tends to the prior mean", base(), 0.0, NoiseSpec::Auto, 400),
        c("no-occluder", "open rig: only the mean is recoverable", with(|r| r.occluders.clear()), 30.0, NoiseSpec::Auto, 400),
        c("opaque", "fully opaque screen: zero observation", with(|r| r.occluders = occluders(r#"[{"type":"pinholes","z":20,"holes":[]}]"#)), 30.0, NoiseSpec::Auto, 400),
        c("pinhole", "a single pinhole: extremely sparse transfer", with(|r| r.occluders = occluders(r#"[{"type":"pinholes","z":22.5,"holes":[{"center":[0,0],"radius":0.4}]}]"#)), 30.0, NoiseSpec::Auto, 400),
        c("near-field", "D of a few wall cells", with(|r| {
            r.distance = 3.0;
            r.occluders = occluders(r#"[{"type":"sphere","center":[0,0,1.5],"radius":0.5}]"#);
        }), 30.0, NoiseSpec::Auto, 400),
        c("far-field", "D = 1e4 wall widths: weights ~ 1e-16", with(|r| {
            r.distance = 36.0 * 1e4;
            r.occluders = occluders(r#"[{"type":"sphere","center":[0,0,180000],"radius":3}]"#);
        }), 30.0, NoiseSpec::Auto, 400),
        c("depth-zero", "depth range of zero (2-D mode)", base(), 30.0, NoiseSpec::Auto, 400),
        c("depth-wide", "very wide depth range, a up to 5", base(), 30.0, NoiseSpec::Auto, 400),
        c("k-above-n", "K larger than the number of observations", with(|r| r.wall.cells = [12, 8]), 30.0, NoiseSpec::Auto, 600),
        c("k-one", "K = 1", base(), 30.0, NoiseSpec::Auto, 1),
        c("duplicated", "duplicated occluder geometry: near-singular B^T B", with(|r| {
            r.occluders = occluders(r#"[{"type":"sphere","center":[0,0,20],"radius":2},{"type":"sphere","center":[0,0,20],"radius":2},{"type":"sphere","center":[0,0,20.000001],"radius":2}]"#);
        }), inf, NoiseSpec::Sigma(0.0), 400),
        c("grid-1x1", "1 x 1 wall and scene grids", with(|r| {
            r.wall.cells = [1, 1];
            r.scene.cells = [1, 1];
        }), 30.0, NoiseSpec::Auto, 4),
        c("prime-sizes", "prime grid sizes (FFT sizes not powers of two)", with(|r| {
            r.wall.cells = [31, 17];
            r.scene.cells = [7, 11];
        }), 30.0, NoiseSpec::Auto, 400),
        c("elongated", "very elongated rig", with(|r| {
            r.wall = crate::rig::PlaneSpec { width: 120.0, height: 2.0, center: [0.0, 0.0], cells: [120, 2] };
            r.scene = crate::rig::PlaneSpec { width: 40.0, height: 1.0, center: [0.0, 0.0], cells: [20, 1] };
            r.occluders = occluders(r#"[{"type":"sphere_cloud","count":8,"radius":0.4,"min":[-30,-0.5,15],"max":[30,0.5,30],"seed":1}]"#);
        }), 30.0, NoiseSpec::Auto, 200),
        c("tiny-values", "observation in units of 1e-12", base(), 30.0, NoiseSpec::Auto, 400),
        c("huge-values", "observation in units of 1e12", base(), 30.0, NoiseSpec::Auto, 400),
        c("gamma-0", "prior with gamma = 0 (white)", base(), 30.0, NoiseSpec::Auto, 400),
        c("gamma-4", "prior with gamma = 4: the DC cap keeps it finite", base(), 30.0, NoiseSpec::Auto, 400),
    ];
    for case in v.iter_mut() {
        match case.name {
            "depth-zero" => case.depth_range = [0.0, 0.0],
            "depth-wide" => case.depth_range = [0.0, 5.0],
            "tiny-values" => case.obs_scale = 1e-12,
            "huge-values" => case.obs_scale = 1e12,
            "gamma-0" => case.gamma = 0.0,
            "gamma-4" => case.gamma = 4.0,
            _ => {}
        }
    }
    v
}

fn all_finite<'a>(values: impl IntoIterator<Item = &'a f64>) -> bool {
    values.into_iter().all(|v| v.is_finite())
}

/// Runs one case on `scene`.
pub fn run_case(case: &Case, scene: &Scene) -> Outcome {
    let outcome = |r: Result<Outcome>| r.unwrap_or_else(|e| Outcome {
        name: case.name.into(),
        about: case.about.into(),
        solver_path: "refused".into(),
        components: 0,
        condition_estimate: f64::NAN,
        relative_residual: f64::NAN,
        psnr_db: None,
        finite: true,
        warnings: vec![],
        iterative_difference: None,
        iterative_psnr_db: None,
        iterative_path: "-".into(),
        error: Some(e.to_string()),
    });
    outcome((|| {
        let mut s = simulate_in_memory(&case.rig, scene, case.obs_psnr_db, 7, &|_| {})?;
        let scale = case.obs_scale;
        for ch in s.observation.noisy.iter_mut().chain(s.truth.channels.iter_mut()) {
            ch.iter_mut().for_each(|v| *v *= scale);
        }
        // No wall background: the iterative path below estimates none, and it is compared with
        // this solve at the same lambda (the noise level is still chosen as `--noise auto` does).
        let opts = ReconstructOptions { background: BackgroundChoice::None, ..ReconstructOptions::new(case.components, case.depth_range, case.noise, case.gamma) };
        let rec = reconstruct(&s.transport, &s.observation.noisy, &opts, &|_| {})?;
        let (mut num, mut den) = (0.0, 0.0);
        for (lf, y) in rec.lightfield.channels.iter().zip(&s.observation.noisy) {
            let pred = s.transport.apply(lf);
            num += pred.iter().zip(y).map(|(a, b)| (a - b) * (a - b)).sum::<f64>();
            den += y.iter().map(|b| b * b).sum::<f64>();
        }
        let relative_residual = if den > 0.0 { (num / den).sqrt() } else { num.sqrt() };
        let truth_range = s.truth.channels.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        let psnr_of = |lf: &crate::sim::LightField| {
            (truth_range > 0.0).then(|| {
                let p = views::views_psnr_db(lf, &s.truth, &views::view_cells(&s.transport.wall, MONTAGE_VIEWS));
                p.iter().sum::<f64>() / p.len() as f64
            })
        };
        let psnr_db = psnr_of(&rec.lightfield);
        // The iterative path at the dense path's lambda, with a leading block of a quarter of
        // the unknowns so that the iterations (not the block) do the work.
        let iterative = {
            let lam = rec.solution.lambda_relative;
            let cg = CgOptions { tolerance: 1e-7, max_iterations: 2000, leading: (rec.basis.n_real / 4).max(1) };
            let o = ReconstructOptions { solver: SolverChoice::Iterative, cg, background: BackgroundChoice::None, ..ReconstructOptions::new(case.components, case.depth_range, NoiseSpec::Lambda(lam), case.gamma) };
            let o = if lam.is_finite() { o } else { ReconstructOptions { noise: case.noise, ..o } };
            reconstruct(&s.transport, &s.observation.noisy, &o, &|_| {})
        };
        let (iterative_difference, iterative_psnr_db, iterative_path) = match &iterative {
            Ok(it) => {
                let (mut num, mut den) = (0.0, 0.0);
                for (a, b) in it.solution.coef.iter().zip(&rec.solution.coef) {
                    num += a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>();
                    den += b.iter().map(|y| y * y).sum::<f64>();
                }
                let diff = if den > 0.0 { (num / den).sqrt() } else { num.sqrt() };
                let iters = it.solution.iterative.as_ref().map_or(0, |o| o.iterations);
                (Some(diff), psnr_of(&it.lightfield), format!("cg: {iters} iterations"))
            }
            Err(e) => (None, None, format!("cg refused: {e}")),
        };
        let sol = &rec.solution;
        let finite = rec.lightfield.channels.iter().all(|c| all_finite(c))
            && sol.coef.iter().all(|c| all_finite(c))
            && all_finite(&sol.noise_sigma)
            && all_finite(&sol.prior_scale)
            && relative_residual.is_finite()
            && psnr_db.is_none_or(|p| !p.is_nan());
        Ok(Outcome {
            name: case.name.into(),
            about: case.about.into(),
            solver_path: format!("{}{}", sol.noise_mode, sol.fallback.as_ref().map(|f| format!("; {f}")).unwrap_or_default()),
            components: rec.basis.n_real,
            condition_estimate: sol.condition_estimate,
            relative_residual,
            psnr_db,
            finite,
            warnings: rec.warnings.clone(),
            iterative_difference,
            iterative_psnr_db,
            iterative_path,
            error: None,
        })
    })())
}

/// A fixed-width table of outcomes for the terminal.
pub fn table(outcomes: &[Outcome]) -> String {
    let mut s = format!("{:<16} {:>5} {:>10} {:>10} {:>8} {:>6} {:>9} {:>8}  {}\n", "case", "K", "condition", "residual", "PSNR", "finite", "cg diff", "cg PSNR", "solver path / error");
    for o in outcomes {
        let psnr = |p: Option<f64>| p.map(|p| format!("{p:.2}")).unwrap_or_else(|| "-".into());
        let diff = o.iterative_difference.map(|d| format!("{d:.1e}")).unwrap_or_else(|| "-".into());
        let path = o.error.clone().unwrap_or_else(|| format!("{}; {}", o.solver_path, o.iterative_path));
        s += &format!("{:<16} {:>5} {:>10.2e} {:>10.2e} {:>8} {:>6} {:>9} {:>8}  {}\n", o.name, o.components, o.condition_estimate, o.relative_residual, psnr(o.psnr_db), o.finite, diff, psnr(o.iterative_psnr_db), path);
    }
    s
}

/// Runs every case on the built-in two-squares scene, prints the table, writes
/// `stability.json` into `out`. Fails when any output is not finite.
pub fn run(out_dir: &std::path::Path, force: bool) -> Result<Vec<Outcome>> {
    let out = crate::io::output::OutputDir::create(out_dir, force)?;
    let scene = crate::app::demo::demo_scene()?;
    let mut outcomes = Vec::new();
    for case in cases() {
        eprintln!("[check-stability] {}: {}", case.name, case.about);
        outcomes.push(run_case(&case, &scene));
    }
    print!("{}", table(&outcomes));
    let text = serde_json::to_string_pretty(&outcomes).expect("outcomes serialise");
    crate::io::output::write_atomic(&out.file("stability.json"), text.as_bytes())?;
    out.commit()?;
    if let Some(bad) = outcomes.iter().find(|o| !o.finite) {
        return Err(crate::Error::numerical("check-stability", format!("case {} produced a non-finite output", bad.name)));
    }
    Ok(outcomes)
}

//! The reconstruction stage end to end: choose the components, form the normal equations through
//! the FFT-structured B, solve once for every colour channel, and synthesise the light field.
//! Also the products written for people (arrays and pictures) and the run report.

pub mod report;

use std::time::Instant;

use crate::basis::Operator;
use crate::error::{Error, Result};
use crate::io::output::OutputDir;
use crate::io::{npy, picture};
use crate::prior::{self, Basis, PriorParams};
use crate::sim::LightField;
use crate::solve::{self, NoiseSpec, Solution};
use crate::transport::Transport;
use crate::views;

/// What the user chose for a reconstruction.
#[derive(Debug, Clone)]
pub struct ReconstructOptions {
    /// Real unknowns K to keep (the K highest-variance components).
    pub components: usize,
    /// Depth range [a0, a1] of the prior; a0 = a1 gives a 2-D reconstruction.
    pub depth_range: [f64; 2],
    /// Noise level: estimated or given.
    pub noise: NoiseSpec,
    /// Texture exponent gamma of the prior.
    pub gamma: f64,
}

/// Seconds spent per stage.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Timings {
    /// Visibility and weights.
    pub transport: f64,
    /// Choosing the components and forming B^T B, B^T y.
    pub basis: f64,
    /// Choosing the noise level and factorising.
    pub solve: f64,
    /// Light field synthesis and pictures.
    pub synthesis: f64,
    /// Whole run.
    pub total: f64,
}

/// A finished reconstruction.
pub struct Reconstruction {
    /// The kept components.
    pub basis: Basis,
    /// The solve's result and figures.
    pub solution: Solution,
    /// The light field at every wall cell.
    pub lightfield: LightField,
    /// Seconds per stage (transport left for the caller to fill).
    pub timings: Timings,
    /// Things the user should know (open rig, clamped K, ...).
    pub warnings: Vec<String>,
}

/// Memory this machine may give a run before it is refused up front, bytes.
pub fn memory_budget_bytes() -> u64 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|s| s.lines().find(|l| l.starts_with("MemAvailable:")).and_then(|l| l.split_whitespace().nth(1)).and_then(|k| k.parse::<u64>().ok()))
        .map(|kb| kb * 1024 * 9 / 10)
        .unwrap_or(16 << 30)
}

/// Estimated peak memory of simulating or reconstructing on `rig` with K = `components`: the
/// transport (W and the visibility pass, 12 bytes a pair), a light field of 3 channels (24 bytes a
/// pair, twice when a ground truth is held) and the two K x K matrices of the dense solve.
pub fn estimated_bytes(rig: &crate::rig::Rig, components: usize) -> u128 {
    let pairs = rig.wall_grid().len() as u128 * rig.scene_grid().len() as u128;
    let k = components.min(4 * pairs as usize + 1) as u128;
    pairs * (12 + 48) + 16 * k * k
}

/// Refuses, with the estimate, a configuration that would not fit in memory.
pub fn check_memory(rig: &crate::rig::Rig, components: usize) -> Result<()> {
    let need = estimated_bytes(rig, components);
    let have = memory_budget_bytes() as u128;
    if need > have {
        return Err(Error::Refused(format!(
            "this run would need about {:.1} GB (wall {} x {}, scene {} x {}, K = {components}) but {:.1} GB is available; use a coarser grid or a smaller --components",
            need as f64 / 1e9, rig.wall.cells[0], rig.wall.cells[1], rig.scene.cells[0], rig.scene.cells[1], have as f64 / 1e9
        )));
    }
    Ok(())
}

/// Checks that every value of a stage's data is finite.
pub fn check_finite(stage: &'static str, what: &str, values: &[f64]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(Error::numerical(stage, format!("{what} holds a non-finite value at index {i}"))),
        None => Ok(()),
    }
}

/// Reconstructs the light field from an observation (`observation[c][n]`, one row per channel).
/// `progress` receives one line per stage.
pub fn reconstruct(transport: &Transport, observation: &[Vec<f64>], opts: &ReconstructOptions, progress: &dyn Fn(&str)) -> Result<Reconstruction> {
    for ch in observation {
        check_finite("observation", "the observation", ch)?;
        if ch.len() != transport.n_wall() {
            return Err(Error::Refused(format!("observation has {} wall cells, the rig has {}", ch.len(), transport.n_wall())));
        }
    }
    let mut warnings = Vec::new();
    let t0 = Instant::now();
    let mut params = PriorParams::for_depths(opts.depth_range);
    params.gamma = opts.gamma;
    let basis = if transport.occluded {
        prior::select(&transport.scene, &transport.wall, &params, opts.components)
    } else {
        warnings.push("the rig has no occluder: only the mean of the light field can be recovered; reconstructing the mean (DC term) alone".into());
        Basis::mean_only(&transport.scene, &params)
    };
    if basis.n_real + 1 < opts.components && transport.occluded {
        warnings.push(format!("only {} components have non-zero prior variance; using them (asked for {})", basis.n_real, opts.components));
    }
    if basis.n_real > transport.n_wall() {
        warnings.push(format!("K = {} exceeds the {} observations: the prior alone fixes the remaining directions", basis.n_real, transport.n_wall()));
    }
    progress(&format!(
        "basis: {} real components ({} with free angular frequency{}), forming B^T B over {} wall cells",
        basis.n_real,
        basis.free_angular,
        if basis.single_depth { "; single depth: 2-D reconstruction" } else { "" },
        transport.n_wall()
    ));
    let op = Operator::new(transport, &basis);
    let normal = solve::normal_equations(&op, observation)?;
    let t_basis = t0.elapsed().as_secs_f64();
    progress(&format!("solve: choosing the noise level and factorising ({:.2} s so far)", t_basis));
    let t1 = Instant::now();
    let solution = solve::solve(normal, &basis.column_variances(), opts.noise)?;
    for c in &solution.coef {
        check_finite("solve", "the coefficients", c)?;
    }
    let t_solve = t1.elapsed().as_secs_f64();
    warnings.extend(solution.warnings.iter().cloned());
    progress(&format!("synthesis: light field at {} wall cells ({:.2} s so far)", transport.n_wall(), t0.elapsed().as_secs_f64()));
    let t2 = Instant::now();
    let lightfield = views::synthesize(&op, &solution.coef);
    for ch in &lightfield.channels {
        check_finite("synthesis", "the light field", ch)?;
    }
    let timings = Timings { transport: 0.0, basis: t_basis, solve: t_solve, synthesis: t2.elapsed().as_secs_f64(), total: 0.0 };
    Ok(Reconstruction { basis, solution, lightfield, timings, warnings })
}

/// Views shown in the montage per axis.
pub const MONTAGE_VIEWS: usize = 3;

/// Writes a light field's products into `out`: `lightfield.npy` (float32, shape (Nv, Nu, My, Mx, C)),
/// `views.png` (montage of a 3 x 3 grid of wall positions), `center-view.png`, `epi.png`,
/// `parallax.gif`. `white` maps to full brightness in the pictures.
pub fn write_lightfield_products(out: &OutputDir, prefix: &str, lf: &LightField, white: f64) -> Result<()> {
    let (w, s, c) = (lf.wall, lf.scene, lf.channels.len());
    let m = s.len();
    let data = (0..w.len()).flat_map(|n| (0..m).flat_map(move |k| (0..c).map(move |ch| (n, k, ch)))).map(|(n, k, ch)| lf.channels[ch][n * m + k] as f32);
    npy::write_f32(&out.file(&format!("{prefix}lightfield.npy")), &[w.ny, w.nx, s.ny, s.nx, c], data)?;
    let zoom = picture::zoom_for(s.nx, s.ny, s.dx, s.dy, 192);
    let cells = views::view_cells(&w, MONTAGE_VIEWS);
    let pics: Vec<_> = cells.iter().map(|&n| views::view_picture(lf, n)).collect();
    picture::save(&out.file(&format!("{prefix}views.png")), &picture::montage(&pics, MONTAGE_VIEWS, white, zoom, 4))?;
    views::view_picture(lf, views::view_cells(&w, 1)[0]).save_png(&out.file(&format!("{prefix}center-view.png")), white, zoom)?;
    let epi = views::epi_picture(lf);
    // x across (scene cells), u up (wall cells): each axis stretched to a readable size.
    let epi_zoom = [(256 / epi.width).clamp(1, 32), (256 / epi.height).clamp(1, 32)];
    epi.save_png(&out.file(&format!("{prefix}epi.png")), white, epi_zoom)?;
    let frames: Vec<_> = views::parallax_cells(&w, 16).iter().map(|&n| views::view_picture(lf, n)).collect();
    picture::save_gif(&out.file(&format!("{prefix}parallax.gif")), &frames, white, zoom, 120)?;
    Ok(())
}

/// A white level for pictures of a light field: its 99.5th percentile over the montage views.
pub fn white_of(lf: &LightField) -> f64 {
    let cells = views::view_cells(&lf.wall, MONTAGE_VIEWS);
    picture::white_level(cells.iter().flat_map(|&n| (0..lf.channels.len()).flat_map(move |c| lf.view(c, n).iter().copied())), 0.995)
}

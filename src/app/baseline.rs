//! The side-by-side baseline: the problem a bench run solved, exported for
//! `benches/baseline_numpy.py` (the seed paper's method as its public code does it: dense
//! complex B, explicit inverse of the K x K system), and that script's figures read back.

use std::path::Path;
use std::process::Command;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::io::npy;
use crate::prior::Basis;
use crate::transport::Transport;
use crate::views::ReferenceViews;

/// What the NumPy baseline measured.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BaselineRecord {
    /// Seconds of the baseline's solve (building B, B^T B, the inverse, the views).
    pub seconds: f64,
    /// Mean view PSNR over the same montage views, dB.
    pub psnr_db: f64,
    /// Real unknowns K.
    pub components: usize,
}

/// Writes the problem into `dir`: `weights.npy` (N x M), `freqs.npy` (kx, ky, fu, fv, variance,
/// with_sin per frequency), `observation.npy` (C x N), `truth_views.npy` (views x C*M),
/// `problem.json` (grids, padding, lambda, view cells).
pub fn export(dir: &Path, t: &Transport, basis: &Basis, observation: &[Vec<f64>], refs: &ReferenceViews, lambda_absolute: f64) -> Result<()> {
    let (n, m) = (t.n_wall(), t.n_scene());
    npy::write_f64(&dir.join("weights.npy"), &[n, m], &t.weights.iter().map(|&w| w as f64).collect::<Vec<_>>())?;
    let freqs: Vec<f64> = basis.freqs.iter().flat_map(|f| [f.kx as f64, f.ky as f64, f.fu, f.fv, f.variance, f.with_sin as u8 as f64]).collect();
    npy::write_f64(&dir.join("freqs.npy"), &[basis.freqs.len(), 6], &freqs)?;
    let obs: Vec<f64> = observation.iter().flatten().copied().collect();
    npy::write_f64(&dir.join("observation.npy"), &[observation.len(), n], &obs)?;
    let views: Vec<f64> = refs.views.iter().flatten().copied().collect();
    npy::write_f64(&dir.join("truth_views.npy"), &[refs.views.len(), refs.views.first().map_or(0, |v| v.len())], &views)?;
    let problem = serde_json::json!({
        "wall": {"nx": t.wall.nx, "ny": t.wall.ny, "dx": t.wall.dx, "dy": t.wall.dy},
        "scene": {"nx": t.scene.nx, "ny": t.scene.ny},
        "scene_pad": basis.scene_pad,
        "lambda": lambda_absolute,
        "view_cells": refs.cells,
        "components": basis.n_real,
    });
    let path = dir.join("problem.json");
    std::fs::write(&path, problem.to_string()).map_err(|e| Error::io(&path, "writing", e))
}

/// Runs `benches/baseline_numpy.py` on an exported problem and reads its one-line JSON record.
pub fn run_numpy(dir: &Path) -> Result<BaselineRecord> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/baseline_numpy.py");
    let out = Command::new("python3").arg(&script).arg(dir).output().map_err(|e| Error::io(&script, "running python3 on", e))?;
    if !out.status.success() {
        return Err(Error::Refused(format!(
            "{}: the NumPy baseline failed ({}); it needs python3 with numpy (pip install numpy)",
            script.display(),
            String::from_utf8_lossy(&out.stderr).trim().lines().last().unwrap_or("no message")
        )));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.trim().lines().last().unwrap_or("")).map_err(|e| Error::Refused(format!("{}: printed no record ({e})", script.display())))
}

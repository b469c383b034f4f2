//! Reading the arrays the commands take: observations (Nv, Nu[, C]) and ground-truth light fields
//! (Nv, Nu, My, Mx, C), checked against the rig's grids.

use std::path::Path;

use crate::error::{Error, Result};
use crate::io::npy;
use crate::rig::Grid;
use crate::sim::LightField;

/// Reads an observation .npy of shape (Nv, Nu) or (Nv, Nu, C), C = 1 or 3, into per-channel rows.
pub fn read_observation(path: &Path, wall: &Grid) -> Result<Vec<Vec<f64>>> {
    let a = npy::read(path)?;
    let channels = match a.shape.as_slice() {
        [v, u] if *v == wall.ny && *u == wall.nx => 1,
        [v, u, c] if *v == wall.ny && *u == wall.nx && (*c == 1 || *c == 3) => *c,
        s => {
            return Err(Error::bad_array(path, format!(
                "observation has shape {s:?} but the rig's wall is {} rows x {} columns: expected ({}, {}) or ({}, {}, 3)",
                wall.ny, wall.nx, wall.ny, wall.nx, wall.ny, wall.nx
            )))
        }
    };
    if let Some(i) = a.data.iter().position(|v| !v.is_finite()) {
        let n = i / channels;
        return Err(Error::bad_array(path, format!("non-finite value (NaN or Inf) at row {}, column {}; mask or repair the frame", n / wall.nx, n % wall.nx)));
    }
    Ok(deinterleave(&a.data, channels))
}

/// Splits channel-last interleaved values into one row per channel.
fn deinterleave(data: &[f64], channels: usize) -> Vec<Vec<f64>> {
    (0..channels).map(|c| data.iter().skip(c).step_by(channels).copied().collect()).collect()
}

/// Reads a ground-truth light field .npy of shape (Nv, Nu, My, Mx, C).
pub fn read_lightfield(path: &Path, wall: &Grid, scene: &Grid) -> Result<LightField> {
    let a = npy::read(path)?;
    let c = match a.shape.as_slice() {
        [v, u, y, x, c] if *v == wall.ny && *u == wall.nx && *y == scene.ny && *x == scene.nx && *c >= 1 => *c,
        s => {
            return Err(Error::bad_array(path, format!(
                "light field has shape {s:?}; the rig needs ({}, {}, {}, {}, C) = (Nv, Nu, My, Mx, channels)",
                wall.ny, wall.nx, scene.ny, scene.nx
            )))
        }
    };
    if a.data.iter().any(|v| !v.is_finite()) {
        return Err(Error::bad_array(path, "light field holds NaN or Inf"));
    }
    Ok(LightField { wall: *wall, scene: *scene, channels: deinterleave(&a.data, c) })
}

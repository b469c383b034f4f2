//! Reading the arrays the commands take: observations (Nv, Nu[, C]) and ground-truth light fields
//! (Nv, Nu, My, Mx, C), checked against the rig's grids, from .npy or MATLAB .mat files.

use std::path::Path;

use crate::error::{Error, Result};
use crate::io::{mat, npy};
use crate::io::mosaic::Binning;
use crate::io::orientation::Orientation;
use crate::rig::Grid;
use crate::sim::LightField;
use crate::views::ReferenceViews;

/// Reads a numeric array from a .npy or MATLAB .mat file (by extension, any case), as f64 in C
/// order, with its leading axes of length 1 dropped (a (1, 128, 128, 3) MATLAB array becomes
/// (128, 128, 3)). `variable` names the .mat variable to read (`None`: the file's only numeric
/// variable); a .npy file holds one array and ignores it. Other extensions are refused.
pub fn read_array(path: &Path, variable: Option<&str>) -> Result<npy::Array> {
    Ok(read_array_as_stored(path, variable)?.drop_leading_singletons())
}

/// [`read_array`] without dropping the leading singleton axes.
fn read_array_as_stored(path: &Path, variable: Option<&str>) -> Result<npy::Array> {
    match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
        Some("npy") => npy::read(path),
        Some("mat") => mat::read(path, variable),
        _ => Err(Error::bad_array(path, "unsupported array file type; use a NumPy .npy or a MATLAB .mat (v5, v7 or v7.3) file")),
    }
}

/// The shape of `a` after dropping its leading singleton axes and putting back as many (up to
/// `rank`) as make `fits` accept it, or the stripped shape when none does: a MATLAB (1, N, 3)
/// array is a one-row wall's observation.
fn fitted_shape(a: &npy::Array, rank: usize, fits: impl Fn(&[usize]) -> bool) -> Vec<usize> {
    let stripped = &a.shape[a.shape.iter().take_while(|&&d| d == 1).count().min(a.shape.len().saturating_sub(1))..];
    (0..=rank.saturating_sub(stripped.len()))
        .map(|k| std::iter::repeat_n(1, k).chain(stripped.iter().copied()).collect::<Vec<usize>>())
        .find(|s| fits(s))
        .unwrap_or_else(|| stripped.to_vec())
}

/// Reads an observation .npy or .mat of shape (Nv, Nu) or (Nv, Nu, C), C = 1 or 3, into
/// per-channel rows (leading singleton axes ignored, as [`read_array`] does; a .mat file's only
/// numeric variable).
pub fn read_observation(path: &Path, wall: &Grid) -> Result<Vec<Vec<f64>>> {
    read_observation_var(path, None, wall)
}

/// [`read_observation`] of the .mat variable `variable` (`None`: the only numeric one).
pub fn read_observation_var(path: &Path, variable: Option<&str>, wall: &Grid) -> Result<Vec<Vec<f64>>> {
    read_observation_binned(path, variable, Binning::default(), wall)
}

/// [`read_observation_var`] of an array binned by `binning` first (a mosaic into RGB, blocks
/// averaged): the binned array must fit the wall.
fn read_observation_binned(path: &Path, variable: Option<&str>, binning: Binning, wall: &Grid) -> Result<Vec<Vec<f64>>> {
    let stored = read_array_as_stored(path, variable)?;
    if !binning.is_identity() {
        // Checked as stored, so that the place named is the file's (binning would also sum
        // near-overflowing values into an infinity).
        if let Some(i) = stored.data.iter().position(|v| !v.is_finite()) {
            let mut at = vec![0; stored.shape.len()];
            let mut rest = i;
            for (k, &d) in stored.shape.iter().enumerate().rev() {
                (at[k], rest) = (rest % d.max(1), rest / d.max(1));
            }
            return Err(Error::bad_array(path, format!("non-finite value (NaN or Inf) at index {at:?} of the array as stored; mask or repair the frame")));
        }
    }
    let a = binning.apply(stored, path)?;
    let channel_count = |s: &[usize]| match s {
        [v, u] if *v == wall.ny && *u == wall.nx => Some(1),
        [v, u, c] if *v == wall.ny && *u == wall.nx && (*c == 1 || *c == 3) => Some(*c),
        _ => None,
    };
    let shape = fitted_shape(&a, 3, |s| channel_count(s).is_some());
    let channels = match channel_count(&shape) {
        Some(c) => c,
        None => {
            let s = &a.shape;
            let (f, binned) = (binning.factor(), if binning.is_identity() { "" } else { " after binning" });
            let hint = if f == 1 && s.len() >= 2 && s[0] > wall.ny && s[1] > wall.nx && s[0].is_multiple_of(wall.ny) && s[0] / wall.ny == s[1] / wall.nx && s[1].is_multiple_of(wall.nx) {
                let k = s[0] / wall.ny;
                let mosaic = if s.len() == 2 && k.is_multiple_of(2) { format!(", or --cfa PATTERN{} for a colour mosaic", if k > 2 { format!(" --bin {}", k / 2) } else { String::new() }) } else { String::new() };
                format!(" (it is {k}x finer: --bin {k} averages it down{mosaic})")
            } else {
                String::new()
            };
            return Err(Error::bad_array(path, format!(
                "observation has shape {s:?}{binned} but the rig's wall is {} rows x {} columns: expected ({}, {}) or ({}, {}, 3){hint}",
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

/// How an observation file's array becomes the rig's wall cells: the .mat variable, the
/// binning of a finer or mosaicked array (`--cfa`, `--bin`), the orientation of its rows and
/// columns. The default: a file's only numeric array, as stored, in the rig's orientation.
#[derive(Debug, Clone, Default)]
pub struct ObservationFormat {
    /// The .mat variable holding it (None: the only numeric one).
    pub variable: Option<String>,
    /// Colour filter mosaic and block binning, applied to the array as stored.
    pub binning: Binning,
    /// How its rows and columns lie on the wall.
    pub orientation: Orientation,
}

impl ObservationFormat {
    /// The observation in `path`, per channel on the rig's wall grid `wall`.
    pub fn read(&self, path: &Path, wall: &Grid) -> Result<Vec<Vec<f64>>> {
        let stored = self.orientation.stored_grid(wall);
        let channels = read_observation_binned(path, self.variable.as_deref(), self.binning, &stored)?;
        Ok(channels.iter().map(|c| self.orientation.to_rig(wall, c)).collect())
    }
}

/// Splits channel-last interleaved values into one row per channel.
fn deinterleave(data: &[f64], channels: usize) -> Vec<Vec<f64>> {
    (0..channels).map(|c| data.iter().skip(c).step_by(channels).copied().collect()).collect()
}

/// Reads a ground-truth light field .npy or .mat of shape (Nv, Nu, My, Mx, C) (leading
/// singleton axes beyond those ignored; a .mat file's only numeric variable).
pub fn read_lightfield(path: &Path, wall: &Grid, scene: &Grid) -> Result<LightField> {
    lightfield_of(path, read_array_as_stored(path, None)?, wall, scene, "")
}

/// `a` (read from `path`) as a light field of shape (Nv, Nu, My, Mx, C) on `wall` x `scene`;
/// `or_else` ends the refusal of another shape with what else would have been taken.
fn lightfield_of(path: &Path, a: npy::Array, wall: &Grid, scene: &Grid, or_else: &str) -> Result<LightField> {
    let channel_count = |s: &[usize]| match s {
        [v, u, y, x, c] if *v == wall.ny && *u == wall.nx && *y == scene.ny && *x == scene.nx && *c >= 1 => Some(*c),
        _ => None,
    };
    let Some(c) = channel_count(&fitted_shape(&a, 5, |s| channel_count(s).is_some())) else {
        let s = &a.shape;
        return Err(Error::bad_array(path, format!(
            "light field has shape {s:?}; the rig needs ({}, {}, {}, {}, C) = (Nv, Nu, My, Mx, channels){or_else}",
            wall.ny, wall.nx, scene.ny, scene.nx
        )));
    };
    check_finite(path, &a.data)?;
    Ok(LightField { wall: *wall, scene: *scene, channels: deinterleave(&a.data, c) })
}

fn check_finite(path: &Path, values: &[f64]) -> Result<()> {
    match values.iter().all(|v| v.is_finite()) {
        true => Ok(()),
        false => Err(Error::bad_array(path, "holds NaN or Inf")),
    }
}

/// The views at wall cells `cells` of a ground-truth light field file (as
/// [`read_lightfield`] reads it) and its channel count. A C-ordered float .npy is read view by
/// view, seeking past the rest (a light field too large to hold); other files are read whole.
/// The views read must be finite. Where `on_scene_plane` (the prior's one depth is the scene
/// plane's, a = 0, where every view is the same picture), the scene's own picture (My, Mx, C),
/// as `simulate` writes it in `scene.npy`, is every view.
pub fn read_lightfield_views(path: &Path, wall: &Grid, scene: &Grid, cells: &[usize], on_scene_plane: bool) -> Result<(usize, ReferenceViews)> {
    let m = scene.len();
    let row_len = |shape: &[usize]| {
        let s = &shape[shape.iter().take_while(|&&d| d == 1).count().min(shape.len().saturating_sub(5))..];
        match s {
            [v, u, y, x, c] if *v == wall.ny && *u == wall.nx && *y == scene.ny && *x == scene.nx && *c >= 1 => Some(m * c),
            _ => None,
        }
    };
    let is_npy = path.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("npy"));
    let read = if is_npy { npy::read_rows(path, row_len, cells)? } else { None };
    let Some((shape, rows)) = read else {
        let a = read_array_as_stored(path, None)?;
        let scene_channels = |s: &[usize]| match s {
            [y, x, c] if on_scene_plane && *y == scene.ny && *x == scene.nx && *c >= 1 => Some(*c),
            _ => None,
        };
        if let Some(c) = scene_channels(&fitted_shape(&a, 3, |s| scene_channels(s).is_some())) {
            check_finite(path, &a.data)?;
            let picture = deinterleave(&a.data, c).concat();
            return Ok((c, ReferenceViews { cells: cells.to_vec(), views: vec![picture; cells.len()] }));
        }
        let or_scene = if on_scene_plane { format!(", or the scene's picture ({}, {}, C) (a scene on the scene plane)", scene.ny, scene.nx) } else { String::new() };
        let lf = lightfield_of(path, a, wall, scene, &or_scene)?;
        return Ok((lf.channels.len(), ReferenceViews::of(&lf, cells)));
    };
    let c = shape.last().copied().unwrap_or(1);
    rows.iter().try_for_each(|r| check_finite(path, r))?;
    let views = rows.iter().map(|r| deinterleave(r, c).concat()).collect();
    Ok((c, ReferenceViews { cells: cells.to_vec(), views }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::PlaneSpec;

    fn grid(cols: usize, rows: usize) -> Grid {
        Grid::from_spec(&PlaneSpec { width: 1.0, height: 1.0, center: [0.0, 0.0], cells: [cols, rows] })
    }

    /// .npy and .mat observations through one reader: leading singleton axes dropped (a MATLAB
    /// (1, Nv, Nu, 3) array), a one-row wall still read, other extensions refused by name.
    #[test]
    fn observations_from_npy_and_mat_files() {
        let dir = std::env::temp_dir().join(format!("penumbra-arrays-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // (1, 2, 3, 3) in C order: value 100 v + 10 u + c.
        let value = |v: usize, u: usize, c: usize| (100 * v + 10 * u + c) as f64;
        let c_order: Vec<f64> = (0..2).flat_map(|v| (0..3).flat_map(move |u| (0..3).map(move |c| value(v, u, c)))).collect();
        let npy_path = dir.join("obs.npy");
        npy::write_f64(&npy_path, &[1, 2, 3, 3], &c_order).unwrap();
        let column_major: Vec<f64> = (0..3).flat_map(|c| (0..3).flat_map(move |u| (0..2).map(move |v| value(v, u, c)))).collect();
        let mat_path = dir.join("obs.MAT");
        std::fs::write(&mat_path, mat::tests::one_double("measurement", &[1, 2, 3, 3], &column_major)).unwrap();
        for p in [&npy_path, &mat_path] {
            let a = read_array(p, None).unwrap();
            assert_eq!((a.shape.clone(), &a.data), (vec![2, 3, 3], &c_order), "{}", p.display());
            let obs = read_observation(p, &grid(3, 2)).unwrap();
            assert_eq!(obs.len(), 3);
            assert_eq!(obs[2], vec![2.0, 12.0, 22.0, 102.0, 112.0, 122.0]);
            assert_eq!(read_observation_var(p, Some("measurement"), &grid(3, 2)).unwrap(), obs);
            let e = read_observation(p, &grid(2, 3)).unwrap_err().to_string();
            assert!(e.contains("observation has shape [1, 2, 3, 3] but the rig's wall is 3 rows x 2 columns"), "{e}");
        }
        assert!(read_observation_var(&mat_path, Some("other"), &grid(3, 2)).unwrap_err().to_string().contains("has no variable `other`"));
        // A one-row wall: (1, 3, 3) is its observation, not (3, 3).
        npy::write_f64(&npy_path, &[1, 3, 3], &c_order[..9]).unwrap();
        assert_eq!(read_array(&npy_path, None).unwrap().shape, vec![3, 3]);
        assert_eq!(read_observation(&npy_path, &grid(3, 1)).unwrap()[0], vec![0.0, 10.0, 20.0]);
        let txt = dir.join("obs.csv");
        std::fs::write(&txt, "1,2").unwrap();
        let e = read_array(&txt, None).unwrap_err().to_string();
        assert!(e.contains("obs.csv") && e.contains(".npy") && e.contains(".mat"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}

//! Impulse responses to binary visibility (docs/dataset.md, "Thresholding").
//!
//! The rectified response of scene cell m at wall cell n is divided by the geometric response
//! g(n) = cos^2(theta)/r^2 (times the rig's emitter directivity), which leaves the LCD cell's
//! brightness times the visibility. Otsu's method splits the ratios into an occluded and a lit
//! class; the median of the lit class's clean majority (`robust::clean_level`: partly shadowed
//! cells left out) is the cell's unoccluded level L. Method "relative" marks
//! wall cells visible where the ratio exceeds `level` x L (default 0.5); method "otsu" uses Otsu's
//! split itself. Method "fraction" keeps ratio / L clamped to [0, 1] (the visible fraction of the
//! wall cell's area, not a binary decision; `visible` is then fraction > 1/2). Clean-up ("despeckle"): a wall cell whose valid 8-neighbours (at least 3) all
//! disagree with it is flipped. Cells whose level is far below the other cells' (the LCD cell is
//! hidden from the whole wall) are decided by the caller, see [`dark_cells`].

use crate::rig::Grid;
use crate::session::robust::{clean_level, median};
use crate::session::{ThresholdMethod, ThresholdSpec};

/// Smallest spread of the lit ratios the clean level assumes, relative to their median.
const LEVEL_MIN_SIGMA: f64 = 1e-3;

/// The visibility row of one scene cell.
#[derive(Debug, Clone, PartialEq)]
pub struct CellVisibility {
    /// Visible (true) per wall cell; invalid wall cells are false.
    pub visible: Vec<bool>,
    /// Method "fraction": the visible fraction ratio / L clamped to [0, 1] per wall cell (empty
    /// for the binary methods).
    pub fraction: Vec<f64>,
    /// The unoccluded level L (response / geometry).
    pub level: f64,
    /// The threshold used on response / geometry.
    pub threshold: f64,
}

/// Otsu's threshold of `values` (256-bin histogram between their min and max).
pub fn otsu(values: &[f64]) -> f64 {
    let (lo, hi) = values.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    if values.is_empty() || hi <= lo {
        return lo;
    }
    const BINS: usize = 256;
    let width = (hi - lo) / BINS as f64;
    let mut hist = [0usize; BINS];
    for &v in values {
        hist[(((v - lo) / width) as usize).min(BINS - 1)] += 1;
    }
    let total = values.len() as f64;
    let sum_all: f64 = hist.iter().enumerate().map(|(i, &c)| i as f64 * c as f64).sum();
    let (mut w0, mut sum0, mut best, mut best_t) = (0.0, 0.0, -1.0, 0);
    for (t, &c) in hist.iter().enumerate() {
        w0 += c as f64;
        sum0 += t as f64 * c as f64;
        let w1 = total - w0;
        if w0 == 0.0 || w1 == 0.0 {
            continue;
        }
        let (m0, m1) = (sum0 / w0, (sum_all - sum0) / w1);
        let between = w0 * w1 * (m0 - m1) * (m0 - m1);
        if between > best {
            best = between;
            best_t = t;
        }
    }
    lo + (best_t + 1) as f64 * width
}

/// Thresholds one scene cell's rectified `response` (per wall cell, with `valid` flags) against
/// the geometric response `geometry`, as `spec` says.
pub fn visibility_row(wall: &Grid, response: &[f64], valid: &[bool], geometry: &[f64], spec: &ThresholdSpec) -> CellVisibility {
    let ratio: Vec<f64> = response.iter().zip(geometry).map(|(r, g)| if *g > 0.0 { r / g } else { 0.0 }).collect();
    let used: Vec<f64> = (0..ratio.len()).filter(|&n| valid[n]).map(|n| ratio[n]).collect();
    let split = otsu(&used);
    // The lit class's clean level: partly shadowed cells above the split read low and would
    // drag a plain median down (then "fraction" over-states every partial visibility).
    let lit: Vec<f64> = used.iter().copied().filter(|&r| r >= split).collect();
    let rough = median(lit.clone());
    let level = clean_level(&lit, LEVEL_MIN_SIGMA * rough.abs()).unwrap_or(rough);
    let threshold = match spec.method {
        ThresholdMethod::Relative => spec.level * level,
        ThresholdMethod::Otsu => split,
        ThresholdMethod::Fraction => 0.5 * level,
    };
    let fraction = if spec.method == ThresholdMethod::Fraction {
        (0..ratio.len()).map(|n| if valid[n] && level > 0.0 { (ratio[n] / level).clamp(0.0, 1.0) } else { 0.0 }).collect()
    } else {
        Vec::new()
    };
    let mut visible: Vec<bool> = (0..ratio.len()).map(|n| valid[n] && ratio[n] > threshold).collect();
    if spec.despeckle {
        visible = despeckle(wall, &visible, valid);
    }
    CellVisibility { visible, fraction, level, threshold }
}

/// Flips wall cells whose valid 8-neighbours (at least 3 of them) all disagree with them.
pub fn despeckle(wall: &Grid, v: &[bool], valid: &[bool]) -> Vec<bool> {
    let (nx, ny) = (wall.nx as isize, wall.ny as isize);
    (0..v.len())
        .map(|n| {
            if !valid[n] {
                return false;
            }
            let (i, j) = ((n % wall.nx) as isize, (n / wall.nx) as isize);
            let mut neighbours = 0;
            let mut disagree = 0;
            for dj in -1..=1 {
                for di in -1..=1 {
                    let (a, b) = (i + di, j + dj);
                    if (di, dj) == (0, 0) || a < 0 || b < 0 || a >= nx || b >= ny {
                        continue;
                    }
                    let k = (b * nx + a) as usize;
                    if valid[k] {
                        neighbours += 1;
                        disagree += (v[k] != v[n]) as usize;
                    }
                }
            }
            if neighbours >= 3 && disagree == neighbours { !v[n] } else { v[n] }
        })
        .collect()
}

/// Scene cells whose unoccluded level is below `fraction` of the median level over all cells: the
/// LCD cell is hidden from the whole wall (or dead), so its row is taken as all occluded.
pub fn dark_cells(levels: &[f64], fraction: f64) -> Vec<bool> {
    let med = median(levels.to_vec());
    levels.iter().map(|&l| l.is_nan() || l < fraction * med).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn half_lit_wall_is_recovered_despite_noise_geometry_and_a_speck() {
        let wall = Grid { nx: 10, ny: 6, dx: 1.0, dy: 1.0, x0: 0.5, y0: 0.5 };
        let truth: Vec<bool> = (0..60).map(|n| n % 10 >= 4).collect();
        let geometry: Vec<f64> = (0..60).map(|n| 1.0 / (1.0 + 0.05 * (n % 10) as f64)).collect();
        let mut response: Vec<f64> = (0..60).map(|n| if truth[n] { 3.0 * geometry[n] } else { 0.0 } + 0.05 * ((n * 7 % 5) as f64 - 2.0) * geometry[n]).collect();
        response[22] = 3.0 * geometry[22]; // a hot speck in the shadow
        let valid = vec![true; 60];
        let spec = ThresholdSpec { method: ThresholdMethod::Relative, ..ThresholdSpec::default() };
        let row = visibility_row(&wall, &response, &valid, &geometry, &spec);
        assert!((row.level - 3.0).abs() < 0.2, "level {}", row.level);
        assert_eq!(row.visible, truth);
        let no_clean = visibility_row(&wall, &response, &valid, &geometry, &ThresholdSpec { despeckle: false, ..spec });
        assert!(no_clean.visible[22]);
        let otsu_row = visibility_row(&wall, &response, &valid, &geometry, &ThresholdSpec { method: ThresholdMethod::Otsu, ..spec });
        assert_eq!(otsu_row.visible, truth);
        assert_eq!(dark_cells(&[3.0, 2.9, 0.1, 3.1], 0.25), vec![false, false, true, false]);
    }
}

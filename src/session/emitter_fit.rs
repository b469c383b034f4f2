//! The emitter profile measured from impulse frames. Where scene cell m is seen unoccluded from
//! wall cell n, its response is g_m E(dx, dy) cos^2(theta)/r^2 dA (times the wall's albedo and
//! the camera's vignetting, not modelled here): in logs,
//!   ln(response / (cos^2 / r^2 dA)) = ln g_m + px ln cos(theta_x) + py ln cos(theta_y),
//! linear in the exponents px, py of `rig::emitter` and one gain g_m per LCD cell. The gains are
//! eliminated cell by cell (each cell's sums are centred on its own means) and the exponents
//! solve a 2 x 2 system pooled over every cell; a handful of impulse frames is enough when they
//! spread over the scene plane. Only pairs the thresholding found visible, with a positive
//! response, enter, each weighted by its response squared (relative to the frame's peak): the
//! noise of a log is the noise of the response over the response. Refits leave out the pairs
//! that stray from the fit before (`robust::clean_majority`): partly shadowed ones, which the
//! threshold lets through and which would read as a weaker emitter.

use serde::{Deserialize, Serialize};

use crate::rig::emitter::{EmitterProfile, MAX_EXPONENT, MIN_EXPONENT};
use crate::rig::Grid;
use crate::session::robust::clean_majority;

/// The sums of one impulse frame's visible pairs that the fit needs.
#[derive(Debug, Clone, Default)]
pub struct CellSums {
    pairs: usize,
    n: f64,
    a: f64,
    b: f64,
    t: f64,
    aa: f64,
    ab: f64,
    bb: f64,
    at: f64,
    bt: f64,
    tt: f64,
}

impl CellSums {
    /// The sums of scene cell `centre`'s frame: `response` and the Lambertian `geometry` per wall
    /// cell, `use_pair` marking the visible, valid ones. With `trim_against` (the exponents of an
    /// earlier fit) the pairs whose log residual lies more than `robust::TRIM_SIGMAS` robust standard
    /// deviations from the cell's clean level are left out (`trimmed`).
    pub fn of(wall: &Grid, centre: [f64; 2], distance: f64, response: &[f64], geometry: &[f64], use_pair: impl Fn(usize) -> bool, trim_against: Option<&EmitterProfile>) -> CellSums {
        let d2 = distance * distance;
        let peak = (0..wall.len()).filter(|&n| use_pair(n) && response[n].is_finite()).map(|n| response[n]).fold(0.0, f64::max);
        // (ln cos theta_x, ln cos theta_y, ln(response / geometry), weight) of every usable pair.
        let pairs: Vec<[f64; 4]> = (0..wall.len())
            .filter_map(|n| {
                let (r, g) = (response[n], geometry[n]);
                if !(use_pair(n) && r > 0.0 && g > 0.0 && r.is_finite()) {
                    return None;
                }
                let u = wall.center(n % wall.nx, n / wall.nx);
                let (dx, dy) = (u[0] - centre[0], u[1] - centre[1]);
                // Weighted by r^2 / peak^2: a log's noise is the response's noise over the response.
                Some([0.5 * (d2 / (d2 + dx * dx)).ln(), 0.5 * (d2 / (d2 + dy * dy)).ln(), (r / g).ln(), (r / peak).powi(2)])
            })
            .collect();
        let kept = match trim_against {
            Some(p) => trimmed(&pairs, p),
            None => pairs,
        };
        let mut s = CellSums::default();
        for [a, b, t, w] in kept {
            s.pairs += 1;
            s.n += w;
            s.a += w * a;
            s.b += w * b;
            s.t += w * t;
            s.aa += w * a * a;
            s.ab += w * a * b;
            s.bb += w * b * b;
            s.at += w * a * t;
            s.bt += w * b * t;
            s.tt += w * t * t;
        }
        s
    }
}

/// Smallest robust standard deviation of the log residuals the trimming assumes (0.2 %: the
/// frames' rounding; exact simulated data would otherwise lose pairs to it).
const MIN_LOG_SIGMA: f64 = 2e-3;

/// The pairs of one cell whose log residual against the profile `p` (its gain the cell's
/// level) belongs to the clean majority (`robust::clean_majority`). A wall cell the
/// thresholding calls visible can still be partly shadowed: its response is low by up to the
/// threshold's half, the tail that biased the untrimmed fit (an ideal simulated wall: cos^-0.14
/// x cos^0.24 and gains 0.94 to 1.04 instead of Lambertian and 1).
fn trimmed(pairs: &[[f64; 4]], p: &EmitterProfile) -> Vec<[f64; 4]> {
    let residuals: Vec<f64> = pairs.iter().map(|q| q[2] - p.exponent_x * q[0] - p.exponent_y * q[1]).collect();
    pairs.iter().zip(clean_majority(&residuals, MIN_LOG_SIGMA)).filter(|(_, k)| *k).map(|(q, _)| *q).collect()
}

/// The wall cells away from a shadow's edges: lit, and their four neighbours lit (a partly
/// shadowed wall cell would read as a weaker emitter).
pub fn interior(wall: &Grid, lit: impl Fn(usize) -> bool) -> impl Fn(usize) -> bool {
    let (nx, ny) = (wall.nx, wall.ny);
    move |n| {
        let (i, j) = (n % nx, n / nx);
        lit(n) && (i == 0 || lit(n - 1)) && (i + 1 == nx || lit(n + 1)) && (j == 0 || lit(n - nx)) && (j + 1 == ny || lit(n + nx))
    }
}

/// Visible pairs a scene cell needs for its own gain (fewer: gain 1, and its pairs still
/// count towards the exponents).
pub const MIN_PAIRS: usize = 10;

/// The measured profile, for calibration.json.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct EmitterFit {
    /// The fitted profile (exponents; no table).
    pub profile: EmitterProfile,
    /// Gain of every scene cell relative to their mean (1 for cells with under MIN_PAIRS pairs).
    pub gains: Vec<f64>,
    /// Root-mean-square residual of the log-linear fit, weighted like the fit (the model's
    /// relative error where the responses are strong).
    pub rms_log_residual: f64,
    /// Pairs used.
    pub pairs: usize,
    /// Scene cells with usable pairs.
    pub cells: usize,
}

/// Fits the exponents and the per-cell gains to every impulse frame's sums; None when the
/// frames do not pin both exponents (too few pairs, or all seen at one angle along an axis).
pub fn fit(sums: &[CellSums]) -> Option<EmitterFit> {
    let (mut saa, mut sab, mut sbb, mut sat, mut sbt) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for s in sums.iter().filter(|s| s.pairs >= 2) {
        saa += s.aa - s.a * s.a / s.n;
        sab += s.ab - s.a * s.b / s.n;
        sbb += s.bb - s.b * s.b / s.n;
        sat += s.at - s.a * s.t / s.n;
        sbt += s.bt - s.b * s.t / s.n;
    }
    let det = saa * sbb - sab * sab;
    if !(det > 1e-12 * (saa * sbb).max(f64::MIN_POSITIVE)) || !(saa > 0.0 && sbb > 0.0) {
        return None;
    }
    let px = ((sbb * sat - sab * sbt) / det).clamp(MIN_EXPONENT, MAX_EXPONENT);
    let py = ((saa * sbt - sab * sat) / det).clamp(MIN_EXPONENT, MAX_EXPONENT);
    let (mut sse, mut weight, mut pairs) = (0.0, 0.0, 0usize);
    let logs: Vec<Option<f64>> = sums
        .iter()
        .map(|s| {
            (s.pairs >= MIN_PAIRS).then(|| {
                let c = (s.t - px * s.a - py * s.b) / s.n;
                // Residual sum of squares of t - c - px a - py b over the cell's pairs.
                let r = s.tt + s.n * c * c + px * px * s.aa + py * py * s.bb - 2.0 * c * s.t - 2.0 * px * s.at - 2.0 * py * s.bt + 2.0 * c * px * s.a + 2.0 * c * py * s.b + 2.0 * px * py * s.ab;
                sse += r.max(0.0);
                weight += s.n;
                pairs += s.pairs;
                c
            })
        })
        .collect();
    let used: Vec<f64> = logs.iter().flatten().copied().collect();
    if used.is_empty() {
        return None;
    }
    let mean = used.iter().map(|c| c.exp()).sum::<f64>() / used.len() as f64;
    let gains = logs.iter().map(|c| c.map_or(1.0, |c| c.exp() / mean)).collect();
    Some(EmitterFit {
        profile: EmitterProfile { exponent_x: px, exponent_y: py, table: None },
        gains,
        rms_log_residual: (sse / weight).sqrt(),
        pairs,
        cells: used.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::PlaneSpec;

    /// Responses drawn from a known profile and gains are fitted back exactly (no noise), from
    /// five cells (four corners and the centre).
    #[test]
    fn exponents_and_gains_are_recovered_from_five_cells() {
        let wall = Grid::from_spec(&PlaneSpec { width: 36.0, height: 24.0, center: [0.0, 0.0], cells: [60, 40] });
        let truth = EmitterProfile { exponent_x: 1.0, exponent_y: 18.0, table: None };
        let d = 45.0;
        let centres = [[-6.0, -6.0], [6.0, -6.0], [-6.0, 6.0], [6.0, 6.0], [0.0, 0.0]];
        let gains = [1.2, 0.9, 1.0, 1.1, 0.8];
        let sums: Vec<CellSums> = centres
            .iter()
            .zip(gains)
            .map(|(c, g)| {
                let geometry: Vec<f64> = (0..wall.len()).map(|n| 1.0 + n as f64 * 1e-4).collect();
                let response: Vec<f64> = (0..wall.len())
                    .map(|n| {
                        let u = wall.center(n % wall.nx, n / wall.nx);
                        g * geometry[n] * truth.factor(u[0] - c[0], u[1] - c[1], d)
                    })
                    .collect();
                // A shadow: a third of the wall hidden from each cell.
                CellSums::of(&wall, *c, d, &response, &geometry, |n| n % 3 != 0, None)
            })
            .collect();
        let f = fit(&sums).unwrap();
        assert!((f.profile.exponent_x - 1.0).abs() < 1e-9 && (f.profile.exponent_y - 18.0).abs() < 1e-9, "{:?}", f.profile);
        let mean = gains.iter().sum::<f64>() / 5.0;
        for (got, g) in f.gains.iter().zip(gains) {
            assert!((got - g / mean).abs() < 1e-9, "{:?}", f.gains);
        }
        // The residual comes from expanded sums of squares: exact data leave only their rounding
        // (the square root of 1e-16 of the sums, about 1e-7 here).
        assert!(f.rms_log_residual < 1e-5 && f.cells == 5, "{} over {} cells", f.rms_log_residual, f.cells);
        assert!(fit(&[CellSums::default()]).is_none());
    }
}

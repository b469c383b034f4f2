//! From coefficients to pictures: the light field synthesised at every wall cell, the views of a
//! grid of wall positions, the centre view, an epipolar-plane image and a parallax sweep, plus the
//! PSNR of views against a ground truth.

use rayon::prelude::*;
use rustfft::num_complex::Complex64;

use crate::basis::{Operator, ViewWorkspace};
use crate::io::picture::Picture;
use crate::rig::Grid;
use crate::sim::{psnr_db, LightField};

/// The light field the coefficients stand for, at every wall cell (`coef[c]` per channel).
/// Up to three channels are synthesised per pass over the wall (each component's wall phase
/// formed once for all of them), each view written in place.
pub fn synthesize(op: &Operator<'_>, coef: &[Vec<f64>]) -> LightField {
    let (wall, scene) = (op.transport.wall, op.transport.scene);
    let m = scene.len();
    let complex: Vec<Vec<Complex64>> = coef.iter().map(|c| op.complex_coefficients(c)).collect();
    let mut channels: Vec<Vec<f64>> = coef.iter().map(|_| vec![0.0; wall.len() * m]).collect();
    let synth = op.row_synthesis();
    for (group, outs) in complex.chunks(3).zip(channels.chunks_mut(3)) {
        let sorted = op.by_bin(group);
        let mut views: Vec<_> = outs.iter_mut().map(|ch| ch.chunks_mut(m)).collect();
        let mut per_cell: Vec<Vec<&mut [f64]>> = (0..wall.len()).map(|_| views.iter_mut().map(|v| v.next().expect("one view per wall cell")).collect()).collect();
        // One task per wall row: its pair coefficients are formed once for all of its cells.
        per_cell.par_chunks_mut(wall.nx).enumerate().for_each_init(
            || (ViewWorkspace::default(), Vec::new()),
            |(ws, pairs), (j, row)| {
                op.row_pairs(j, &sorted, pairs);
                synth.row(pairs, group.len(), ws, |i, c, view| row[i][c].copy_from_slice(view));
            },
        );
    }
    LightField { wall, scene, channels }
}

/// Synthesises the view from every wall cell, like `synthesize`, without holding the light
/// field: the views of the wall cells in `keep` are returned, the others are computed and
/// dropped (what writing them out one at a time costs). For light fields too large to hold.
pub fn synthesize_streaming(op: &Operator<'_>, coef: &[Vec<f64>], keep: &[usize]) -> ReferenceViews {
    let m = op.transport.scene.len();
    let complex: Vec<Vec<Complex64>> = coef.iter().map(|c| op.complex_coefficients(c)).collect();
    let mut views = vec![Vec::with_capacity(coef.len() * m); keep.len()];
    let synth = op.row_synthesis();
    let nx = op.transport.wall.nx;
    for group in complex.chunks(3) {
        let sorted = op.by_bin(group);
        let kept: Vec<(usize, Vec<f64>)> = (0..op.transport.wall.ny)
            .into_par_iter()
            .map_init(
                || (ViewWorkspace::default(), Vec::new()),
                |(ws, pairs), j| {
                    op.row_pairs(j, &sorted, pairs);
                    // Channels of a cell come in order: each kept cell's views are appended.
                    let mut kept: Vec<(usize, Vec<f64>)> = Vec::new();
                    synth.row(pairs, group.len(), ws, |i, c, view| {
                        if let Some(slot) = keep.iter().position(|&k| k == j * nx + i) {
                            if c == 0 {
                                kept.push((slot, Vec::with_capacity(group.len() * m)));
                            }
                            kept.last_mut().expect("channel 0 came first").1.extend_from_slice(view);
                        }
                    });
                    kept
                },
            )
            .flatten()
            .collect();
        for (i, v) in kept {
            views[i].extend(v);
        }
    }
    ReferenceViews { cells: keep.to_vec(), views }
}

/// Wall cells of a `per_axis` x `per_axis` grid of views, spaced evenly inside the wall, in
/// row-major order from the smallest (u, v). With 1, the centre cell.
pub fn view_cells(wall: &Grid, per_axis: usize) -> Vec<usize> {
    let pick = |n: usize, k: usize| if per_axis == 1 { n / 2 } else { ((2 * k + 1) * n) / (2 * per_axis) };
    (0..per_axis).flat_map(|b| (0..per_axis).map(move |a| pick(wall.ny, b) * wall.nx + pick(wall.nx, a))).collect()
}

/// The view from wall cell n as a picture (scene grid, y up).
pub fn view_picture(lf: &LightField, n: usize) -> Picture {
    let views: Vec<&[f64]> = (0..lf.channels.len()).map(|c| lf.view(c, n)).collect();
    Picture::from_channels(lf.scene.nx, lf.scene.ny, &views)
}

/// The epipolar-plane image at the middle scene row and middle wall row: x across, u up.
pub fn epi_picture(lf: &LightField) -> Picture {
    let (s, w) = (lf.scene, lf.wall);
    let (y, v) = (s.ny / 2, w.ny / 2);
    let rgb = (0..w.nx)
        .flat_map(|i| (0..s.nx).map(move |x| (i, x)))
        .map(|(i, x)| {
            let n = v * w.nx + i;
            std::array::from_fn(|c| lf.view(c.min(lf.channels.len() - 1), n)[y * s.nx + x])
        })
        .collect();
    Picture { width: s.nx, height: w.nx, rgb }
}

/// Views along the middle wall row, `frames` of them, for a parallax animation.
pub fn parallax_cells(wall: &Grid, frames: usize) -> Vec<usize> {
    let f = frames.clamp(1, wall.nx);
    let row = wall.ny / 2;
    (0..f).map(|k| row * wall.nx + if f == 1 { wall.nx / 2 } else { k * (wall.nx - 1) / (f - 1) }).collect()
}

/// PSNR (dB) of each listed view against the ground truth, the peak being the truth's range
/// (max - min) over all of those views and channels.
pub fn views_psnr_db(est: &LightField, truth: &LightField, cells: &[usize]) -> Vec<f64> {
    ReferenceViews::of(truth, cells).psnr_db(est)
}

/// The ground truth at a few wall cells (the montage's): all that the view PSNR and the
/// pictures' white level need, so that a whole ground-truth light field need not be held
/// while solving.
#[derive(Debug, Clone)]
pub struct ReferenceViews {
    /// Wall cells of the views.
    pub cells: Vec<usize>,
    /// Per view, every channel's values one after the other.
    pub views: Vec<Vec<f64>>,
}

impl ReferenceViews {
    /// The views of `lf` at `cells`.
    pub fn of(lf: &LightField, cells: &[usize]) -> ReferenceViews {
        let views = cells.iter().map(|&n| (0..lf.channels.len()).flat_map(|c| lf.view(c, n).iter().copied()).collect()).collect();
        ReferenceViews { cells: cells.to_vec(), views }
    }

    /// The ground truth of `scene` rendered at `cells` only (`supersample`^2 rays per scene cell).
    pub fn render(scene: &crate::sim::Scene, wall: &Grid, grid: &Grid, cells: &[usize], supersample: usize) -> ReferenceViews {
        let m = grid.len();
        let views = cells
            .iter()
            .map(|&n| {
                let mut v = vec![0.0; 3 * m];
                let (r, gb) = v.split_at_mut(m);
                let (g, b) = gb.split_at_mut(m);
                crate::sim::render_view(scene, wall, grid, supersample, n, [r, g, b]);
                v
            })
            .collect();
        ReferenceViews { cells: cells.to_vec(), views }
    }

    /// The montage views of `lf`.
    pub fn montage_of(lf: &LightField) -> ReferenceViews {
        ReferenceViews::of(lf, &view_cells(&lf.wall, crate::pipeline::MONTAGE_VIEWS))
    }

    /// PSNR (dB) of each view of `est` against these, the peak being their range (max - min).
    pub fn psnr_db(&self, est: &LightField) -> Vec<f64> {
        self.psnr_of_views(&ReferenceViews::of(est, &self.cells))
    }

    /// PSNR (dB) of each of the views `est` (the same cells) against these, over the channels
    /// both have, the peak being these views' range (max - min).
    pub fn psnr_of_views(&self, est: &ReferenceViews) -> Vec<f64> {
        let (lo, hi) = self.views.iter().flatten().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
        let peak = if hi > lo { hi - lo } else { hi.abs().max(1e-300) };
        self.views
            .iter()
            .zip(&est.views)
            .map(|(truth, e)| {
                let len = truth.len().min(e.len());
                psnr_db(&e[..len], &truth[..len], peak)
            })
            .collect()
    }

    /// A white level for pictures: the 99.5th percentile of these views.
    pub fn white(&self) -> f64 {
        crate::io::picture::white_level(self.views.iter().flatten().copied(), 0.995)
    }
}

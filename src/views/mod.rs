//! From coefficients to pictures: the light field synthesised at every wall cell, the views of a
//! grid of wall positions, the centre view, an epipolar-plane image and a parallax sweep, plus the
//! PSNR of views against a ground truth.

use crate::basis::Operator;
use crate::io::picture::Picture;
use crate::rig::Grid;
use crate::sim::{psnr_db, LightField};

pub mod stream;

/// Views shown in the montage per axis.
pub const MONTAGE_VIEWS: usize = 3;

/// Anything that can show the view from a wall cell: a whole light field, or the few views
/// kept of one that streamed to disk ([`stream::KeptViews`]). Pictures, the view PSNR and the
/// error bars' peak read views through it.
pub trait ViewSource {
    /// The wall grid (u, v).
    fn wall(&self) -> Grid;
    /// The scene grid (x, y).
    fn scene(&self) -> Grid;
    /// Colour channels.
    fn channel_count(&self) -> usize;
    /// The view from wall cell `n` of channel `c`: one value per scene cell (row-major, My rows).
    fn view(&self, c: usize, n: usize) -> &[f64];
}

impl ViewSource for LightField {
    fn wall(&self) -> Grid {
        self.wall
    }
    fn scene(&self) -> Grid {
        self.scene
    }
    fn channel_count(&self) -> usize {
        self.channels.len()
    }
    fn view(&self, c: usize, n: usize) -> &[f64] {
        LightField::view(self, c, n)
    }
}

/// The light field the coefficients stand for, at every wall cell (`coef[c]` per channel).
pub fn synthesize(op: &Operator<'_>, coef: &[Vec<f64>]) -> crate::error::Result<LightField> {
    stream::synthesize_into(op, coef, stream::Collector::new(op.transport.wall, op.transport.scene, coef.len()))
}

/// Synthesises the view from every wall cell, like `synthesize`, without holding the light
/// field: the views of the wall cells in `keep` are returned, the others are computed and
/// dropped (what writing them out one at a time costs). For light fields too large to hold.
pub fn synthesize_streaming(op: &Operator<'_>, coef: &[Vec<f64>], keep: &[usize]) -> crate::error::Result<ReferenceViews> {
    let (wall, scene) = (op.transport.wall, op.transport.scene);
    let kept = stream::synthesize_into(op, coef, stream::EveryRow { sink: stream::KeptViews::new(wall, scene, coef.len(), keep.iter().copied()), wall_rows: wall.ny })?;
    Ok(ReferenceViews::of(&kept, keep))
}

/// Wall cells of a `per_axis` x `per_axis` grid of views, spaced evenly inside the wall, in
/// row-major order from the smallest (u, v). With 1, the centre cell.
pub fn view_cells(wall: &Grid, per_axis: usize) -> Vec<usize> {
    let pick = |n: usize, k: usize| if per_axis == 1 { n / 2 } else { ((2 * k + 1) * n) / (2 * per_axis) };
    (0..per_axis).flat_map(|b| (0..per_axis).map(move |a| pick(wall.ny, b) * wall.nx + pick(wall.nx, a))).collect()
}

/// The view from wall cell n as a picture (scene grid, y up).
pub fn view_picture(lf: &(impl ViewSource + ?Sized), n: usize) -> Picture {
    let views: Vec<&[f64]> = (0..lf.channel_count()).map(|c| lf.view(c, n)).collect();
    Picture::from_channels(lf.scene().nx, lf.scene().ny, &views)
}

/// The wall row the epipolar-plane image and the parallax sweep are taken along.
pub fn middle_wall_row(wall: &Grid) -> usize {
    wall.ny / 2
}

/// The epipolar-plane image at the middle scene row and middle wall row: x across, u up.
pub fn epi_picture(lf: &(impl ViewSource + ?Sized)) -> Picture {
    let (s, w) = (lf.scene(), lf.wall());
    let (y, v) = (s.ny / 2, middle_wall_row(&w));
    let rgb = (0..w.nx)
        .flat_map(|i| (0..s.nx).map(move |x| (i, x)))
        .map(|(i, x)| {
            let n = v * w.nx + i;
            std::array::from_fn(|c| lf.view(c.min(lf.channel_count() - 1), n)[y * s.nx + x])
        })
        .collect();
    Picture { width: s.nx, height: w.nx, rgb }
}

/// Views along the middle wall row, `frames` of them, for a parallax animation.
pub fn parallax_cells(wall: &Grid, frames: usize) -> Vec<usize> {
    let f = frames.clamp(1, wall.nx);
    let row = middle_wall_row(wall);
    (0..f).map(|k| row * wall.nx + if f == 1 { wall.nx / 2 } else { k * (wall.nx - 1) / (f - 1) }).collect()
}

/// PSNR (dB) of each listed view against the ground truth, the peak being the truth's range
/// (max - min) over all of those views and channels.
pub fn views_psnr_db(est: &impl ViewSource, truth: &impl ViewSource, cells: &[usize]) -> Vec<f64> {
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
    pub fn of(lf: &(impl ViewSource + ?Sized), cells: &[usize]) -> ReferenceViews {
        let views = cells.iter().map(|&n| (0..lf.channel_count()).flat_map(|c| lf.view(c, n).iter().copied()).collect()).collect();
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
    pub fn montage_of(lf: &(impl ViewSource + ?Sized)) -> ReferenceViews {
        ReferenceViews::of(lf, &view_cells(&lf.wall(), MONTAGE_VIEWS))
    }

    /// PSNR (dB) of each view of `est` against these, the peak being their range (max - min).
    pub fn psnr_db(&self, est: &(impl ViewSource + ?Sized)) -> Vec<f64> {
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

//! Light fields too large to hold: the views are produced a block of wall rows at a time
//! (synthesised from a solve's coefficients, or rendered from a simulated scene) and handed to
//! a [`ViewSink`] that writes them out and keeps only what the pictures, the view PSNR and the
//! error bars need ([`KeptViews`]). A light field held whole is one sink among others
//! ([`Collector`]).

use rayon::prelude::*;
use rustfft::num_complex::Complex64;

use super::ViewSource;
use crate::basis::{Operator, ViewWorkspace};
use crate::error::{Error, Result};
use crate::rig::Grid;
use crate::sim::{LightField, Scene};
use crate::transport::Transport;

/// Bytes of views (f64) one block may hold before it is handed on.
pub const BLOCK_BYTES: usize = 256 << 20;

/// The views of some wall rows as they are produced.
pub struct ViewBlock<'a> {
    /// The wall rows, ascending.
    pub rows: &'a [usize],
    /// Wall cells per row.
    pub nx: usize,
    /// Scene cells per view.
    pub m: usize,
    /// Per channel, the rows' views one after the other (row by row, wall cell by wall cell).
    pub channels: Vec<Vec<f64>>,
}

impl ViewBlock<'_> {
    /// The view of channel `c` from the `i`-th wall cell of the block's `r`-th row.
    pub fn view(&self, c: usize, r: usize, i: usize) -> &[f64] {
        let at = (r * self.nx + i) * self.m;
        &self.channels[c][at..at + self.m]
    }

    /// The block's wall cells (row-major indices on the wall), in the block's order.
    pub fn cells(&self) -> impl Iterator<Item = (usize, usize, usize)> + '_ {
        self.rows.iter().enumerate().flat_map(move |(r, &j)| (0..self.nx).map(move |i| (r, i, j * self.nx + i)))
    }
}

/// Where a light field streams to, block by block.
pub trait ViewSink {
    /// What is left once every block has passed.
    type Output: ViewSource;
    /// The wall rows the sink needs, ascending: a producer may skip the others (all of them
    /// when the whole light field is written).
    fn rows_needed(&self) -> Vec<usize>;
    /// Takes a block (blocks come in ascending row order; rows not needed are ignored).
    fn accept(&mut self, block: &ViewBlock) -> Result<()>;
    /// Finishes after the last block.
    fn finish(self) -> Result<Self::Output>;
}

/// Wall rows per block: as many as fit in [`BLOCK_BYTES`], at least one per thread.
pub fn block_rows(wall: &Grid, scene_cells: usize, channels: usize) -> usize {
    let row_bytes = (wall.nx * scene_cells * channels * 8).max(1);
    (BLOCK_BYTES / row_bytes).max(rayon::current_num_threads()).clamp(1, wall.ny.max(1))
}

/// The zeroed views of `rows` wall rows, per channel.
fn empty_block(rows: usize, nx: usize, m: usize, channels: usize) -> Vec<Vec<f64>> {
    (0..channels).map(|_| vec![0.0; rows * nx * m]).collect()
}

/// Per row of a block, every channel's slice of it (for parallel filling).
fn rows_of(channels: &mut [Vec<f64>], row_len: usize) -> Vec<Vec<&mut [f64]>> {
    let rows = channels.first().map_or(0, |c| c.len() / row_len.max(1));
    let mut per_channel: Vec<_> = channels.iter_mut().map(|c| c.chunks_mut(row_len)).collect();
    (0..rows).map(|_| per_channel.iter_mut().map(|c| c.next().expect("one slice per row")).collect()).collect()
}

/// Checks a block's values are finite (the synthesis stage's boundary).
fn check_block(stage: &'static str, what: &str, channels: &[Vec<f64>]) -> Result<()> {
    for ch in channels {
        crate::error::check_finite(stage, what, ch)?;
    }
    Ok(())
}

/// Synthesises the light field the coefficients stand for (`coef[c]` per channel) into `sink`,
/// a block of wall rows at a time, only the rows the sink needs. Up to three channels are
/// synthesised per pass over a row (each component's wall phase formed once for all of them).
pub fn synthesize_into<S: ViewSink>(op: &Operator<'_>, coef: &[Vec<f64>], mut sink: S) -> Result<S::Output> {
    let (wall, m) = (op.transport.wall, op.transport.scene.len());
    let complex: Vec<Vec<Complex64>> = coef.iter().map(|c| op.complex_coefficients(c)).collect();
    let sorted: Vec<Vec<Vec<Complex64>>> = complex.chunks(3).map(|g| op.by_bin(g)).collect();
    let synth = op.row_synthesis();
    let rows = sink.rows_needed();
    for block_rows in rows.chunks(block_rows(&wall, m, coef.len())) {
        let mut channels = empty_block(block_rows.len(), wall.nx, m, coef.len());
        for (g, group) in sorted.iter().enumerate() {
            let mut per_row = rows_of(&mut channels[3 * g..(3 * g + 3).min(coef.len())], wall.nx * m);
            per_row.par_iter_mut().zip(block_rows).for_each_init(
                || (ViewWorkspace::default(), Vec::new()),
                |(ws, pairs), (out, &j)| {
                    op.row_pairs(j, group, pairs);
                    synth.row(pairs, group.len(), ws, |i, c, view| out[c][i * m..(i + 1) * m].copy_from_slice(view));
                },
            );
        }
        check_block("synthesis", "the light field", &channels)?;
        sink.accept(&ViewBlock { rows: block_rows, nx: wall.nx, m, channels })?;
    }
    sink.finish()
}

/// Renders the ground truth of `scene` (three channels, `supersample`^2 rays per scene cell)
/// into `sink` a block of wall rows at a time, and returns the noise-free observation
/// y = A l per channel formed from the same views, so that no light field is held. Every row
/// is rendered (the observation needs them all).
pub fn render_into<S: ViewSink>(scene: &Scene, transport: &Transport, supersample: usize, mut sink: S) -> Result<(Vec<Vec<f64>>, S::Output)> {
    let (wall, grid) = (transport.wall, transport.scene);
    let m = grid.len();
    let mut clean = vec![vec![0.0; wall.len()]; 3];
    let all: Vec<usize> = (0..wall.ny).collect();
    for block_rows in all.chunks(block_rows(&wall, m, 3)) {
        let mut channels = empty_block(block_rows.len(), wall.nx, m, 3);
        let first = block_rows[0] * wall.nx;
        let observed: Vec<[f64; 3]> = {
            let [r, g, b] = &mut channels[..] else { unreachable!("three channels") };
            r.par_chunks_mut(m)
                .zip(g.par_chunks_mut(m))
                .zip(b.par_chunks_mut(m))
                .enumerate()
                .map(|(k, ((r, g), b))| {
                    let n = first + k;
                    crate::sim::render_view(scene, &wall, &grid, supersample, n, [&mut *r, &mut *g, &mut *b]);
                    [&*r, &*g, &*b].map(|l| transport.observe_cell(n, l))
                })
                .collect()
        };
        for (k, y) in observed.iter().enumerate() {
            for c in 0..3 {
                clean[c][first + k] = y[c];
            }
        }
        sink.accept(&ViewBlock { rows: block_rows, nx: wall.nx, m, channels })?;
    }
    Ok((clean, sink.finish()?))
}

/// A sink that is handed every wall row, needed or not: what producing the whole light field
/// costs when only a few views of it are kept (the benchmark's synthesis).
pub struct EveryRow<S> {
    /// The sink the rows go to.
    pub sink: S,
    /// Wall rows of the light field.
    pub wall_rows: usize,
}

impl<S: ViewSink> ViewSink for EveryRow<S> {
    type Output = S::Output;
    fn rows_needed(&self) -> Vec<usize> {
        (0..self.wall_rows).collect()
    }
    fn accept(&mut self, block: &ViewBlock) -> Result<()> {
        self.sink.accept(block)
    }
    fn finish(self) -> Result<S::Output> {
        self.sink.finish()
    }
}

/// A sink that holds the whole light field (for runs small enough to hold it).
pub struct Collector {
    lightfield: LightField,
}

impl Collector {
    /// A zeroed light field of `channels` channels on `wall` x `scene`.
    pub fn new(wall: Grid, scene: Grid, channels: usize) -> Collector {
        Collector { lightfield: LightField { wall, scene, channels: vec![vec![0.0; wall.len() * scene.len()]; channels] } }
    }
}

impl ViewSink for Collector {
    type Output = LightField;
    fn rows_needed(&self) -> Vec<usize> {
        (0..self.lightfield.wall.ny).collect()
    }
    fn accept(&mut self, block: &ViewBlock) -> Result<()> {
        let row_len = block.nx * block.m;
        for (c, ch) in block.channels.iter().enumerate() {
            for (r, &j) in block.rows.iter().enumerate() {
                self.lightfield.channels[c][j * row_len..(j + 1) * row_len].copy_from_slice(&ch[r * row_len..(r + 1) * row_len]);
            }
        }
        Ok(())
    }
    fn finish(self) -> Result<LightField> {
        Ok(self.lightfield)
    }
}

/// The views a streamed light field leaves behind at chosen wall cells: all that its
/// pictures (montage, centre view, EPI, parallax), its view PSNR and its error bars' peak read.
#[derive(Debug, Clone)]
pub struct KeptViews {
    wall: Grid,
    scene: Grid,
    channels: usize,
    /// Kept wall cells, ascending.
    cells: Vec<usize>,
    /// Per kept cell, every channel's view one after the other (empty until it passed).
    views: Vec<Vec<f64>>,
}

impl KeptViews {
    /// Keeps the views at `cells` (any order, repeats allowed) of a light field of `channels`
    /// channels on `wall` x `scene`.
    pub fn new(wall: Grid, scene: Grid, channels: usize, cells: impl IntoIterator<Item = usize>) -> KeptViews {
        let mut cells: Vec<usize> = cells.into_iter().collect();
        cells.sort_unstable();
        cells.dedup();
        let views = vec![Vec::new(); cells.len()];
        KeptViews { wall, scene, channels, cells, views }
    }

    /// The wall rows the kept cells lie on, ascending.
    pub fn rows(&self) -> Vec<usize> {
        let mut rows: Vec<usize> = self.cells.iter().map(|&n| n / self.wall.nx.max(1)).collect();
        rows.dedup();
        rows
    }

    /// Copies the kept cells' views out of a block.
    pub fn take(&mut self, block: &ViewBlock) {
        for (r, i, n) in block.cells() {
            if let Ok(k) = self.cells.binary_search(&n) {
                self.views[k] = (0..self.channels).flat_map(|c| block.view(c, r, i).iter().copied()).collect();
            }
        }
    }

    /// Errors unless every kept view has passed (a producer skipped a needed row).
    pub fn check_complete(&self) -> Result<()> {
        match self.cells.iter().zip(&self.views).find(|(_, v)| v.is_empty()) {
            Some((n, _)) => Err(Error::numerical("synthesis", format!("the view of wall cell {n} was never produced"))),
            None => Ok(()),
        }
    }
}

impl ViewSource for KeptViews {
    fn wall(&self) -> Grid {
        self.wall
    }
    fn scene(&self) -> Grid {
        self.scene
    }
    fn channel_count(&self) -> usize {
        self.channels
    }
    /// Panics when `n` was not kept: which cells are kept is decided before the views stream.
    fn view(&self, c: usize, n: usize) -> &[f64] {
        let k = self.cells.binary_search(&n).unwrap_or_else(|_| panic!("the view of wall cell {n} was not kept"));
        let m = self.scene.len();
        &self.views[k][c * m..(c + 1) * m]
    }
}

impl ViewSink for KeptViews {
    type Output = KeptViews;
    fn rows_needed(&self) -> Vec<usize> {
        self.rows()
    }
    fn accept(&mut self, block: &ViewBlock) -> Result<()> {
        self.take(block);
        Ok(())
    }
    fn finish(self) -> Result<KeptViews> {
        self.check_complete()?;
        Ok(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Streamed synthesis gives the views held whole (and the operator's own per-cell views);
    /// kept views and the rows they need are right; a rendered stream observes as
    /// `observe_scene` does.
    #[test]
    fn streamed_views_match_the_whole_light_field() {
        let (transport, basis) = crate::basis::tests::sphere_rig([8.0, 6.0], [37, 11], "[0, 0.5]", 150);
        let scene: Scene = serde_json::from_str(r#"{"planes":[{"depth":0.3,"center":[1,0],"size":[2,2],"color":[1,0,0]},{"depth":0.0,"center":[0,0],"size":[1,1],"color":[0,1,0]}]}"#).unwrap();
        let scene = scene.prepare(std::path::Path::new("s.json"), std::path::Path::new(".")).unwrap();
        let (w, s) = (transport.wall, transport.scene);
        let (clean, truth) = render_into(&scene, &transport, 2, Collector::new(w, s, 3)).unwrap();
        assert_eq!(truth.channels, crate::sim::render(&scene, &w, &s, 2).channels);
        for (a, b) in clean.iter().zip(&crate::sim::observe_scene(&transport, &scene, 2)) {
            assert_eq!(a, b);
        }
        let op = Operator::new(&transport, &basis);
        let coef: Vec<Vec<f64>> = (0..4).map(|c| (0..op.cols()).map(|k| ((k * 7 + c * 3) % 11) as f64 - 5.0).collect()).collect();
        let whole = synthesize_into(&op, &coef, Collector::new(w, s, 4)).unwrap();
        let cells = [0, w.len() - 1, w.nx * (w.ny / 2) + 3];
        assert_eq!(KeptViews::new(w, s, 4, cells).rows(), vec![0, w.ny / 2, w.ny - 1]);
        let kept = synthesize_into(&op, &coef, KeptViews::new(w, s, 4, cells)).unwrap();
        let (mut buf, mut scratch, mut view) = (Vec::new(), Vec::new(), vec![0.0; s.len()]);
        for &n in &cells {
            for c in 0..4 {
                assert_eq!(kept.view(c, n), whole.view(c, n));
                op.view_into(n, &op.complex_coefficients(&coef[c]), &mut buf, &mut scratch, &mut view);
                for (a, b) in view.iter().zip(whole.view(c, n)) {
                    assert!((a - b).abs() < 1e-9 * a.abs().max(1.0), "{a} {b}");
                }
            }
        }
    }
}

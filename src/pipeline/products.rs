//! The products a reconstruction or a simulation writes for people: the light field (every
//! view, or chosen ones) streamed to disk as its views are produced, the scene of a 2-D run,
//! the posterior's error bars, and the pictures (montage, centre view, EPI, parallax).

use std::path::PathBuf;

use rayon::prelude::*;

use crate::error::Result;
use crate::io::output::OutputDir;
use crate::io::{npy, picture};
use crate::rig::Grid;
use crate::sim::LightField;
use crate::views::stream::{KeptViews, ViewBlock, ViewSink};
use crate::views::{self, ViewSource, MONTAGE_VIEWS};

use super::uncertainty;

/// Which views of a light field are written as arrays (`--views`).
#[derive(Debug, Clone, PartialEq, Default)]
pub enum ViewSelection {
    /// Every wall cell: `lightfield.npy`, shape (Nv, Nu, My, Mx, C).
    #[default]
    All,
    /// No array: only the pictures.
    None,
    /// The views from these wall cells [u, v] (column, row; row 0 at the smallest v, as in
    /// `lightfield.npy`): `views.npy`, shape (V, My, Mx, C), in the order given.
    Cells(Vec<[usize; 2]>),
}

impl ViewSelection {
    /// Parses `all`, `none` or `U,V[;U,V...]` (wall cell column and row).
    pub fn parse(text: &str) -> std::result::Result<ViewSelection, String> {
        match text.trim() {
            "all" => return Ok(ViewSelection::All),
            "none" => return Ok(ViewSelection::None),
            _ => {}
        }
        let cells = text
            .split(';')
            .map(|pair| {
                let v: Vec<&str> = pair.split(',').map(str::trim).collect();
                match v[..] {
                    [u, w] => Ok([u.parse::<usize>().map_err(|_| format!("'{u}' is not a wall cell column"))?, w.parse::<usize>().map_err(|_| format!("'{w}' is not a wall cell row"))?]),
                    _ => Err(format!("'{pair}' is not a wall cell U,V")),
                }
            })
            .collect::<std::result::Result<Vec<_>, String>>()?;
        Ok(ViewSelection::Cells(cells))
    }

    /// The wall cells (n = row * Nu + column) of the chosen views, checked against `wall`
    /// (empty for `all` and `none`).
    pub fn cells_on(&self, wall: &Grid) -> std::result::Result<Vec<usize>, String> {
        match self {
            ViewSelection::Cells(cells) => cells
                .iter()
                .map(|&[u, v]| if u < wall.nx && v < wall.ny { Ok(v * wall.nx + u) } else { Err(format!("wall cell {u},{v} is outside the rig's wall of {} columns x {} rows", wall.nx, wall.ny)) })
                .collect(),
            _ => Ok(Vec::new()),
        }
    }

    /// How report.json names it for a run that writes the 4-D light field (`four_d`) or
    /// `scene.npy` in place of `all`'s lightfield.npy (a 2-D run; simulate's scene on the scene
    /// plane).
    pub fn describe_for(&self, four_d: bool) -> String {
        match (self, four_d) {
            (ViewSelection::All, false) => "scene (scene.npy in place of the light field)".into(),
            _ => self.describe(),
        }
    }

    /// How report.json names it.
    pub fn describe(&self) -> String {
        match self {
            ViewSelection::All => "all".into(),
            ViewSelection::None => "none".into(),
            ViewSelection::Cells(c) => c.iter().map(|[u, v]| format!("{u},{v}")).collect::<Vec<_>>().join(";"),
        }
    }
}

/// The wall cells whose views the pictures need: the montage grid and the centre, and in 4-D
/// every cell of the middle wall row (the EPI and the parallax sweep).
pub fn picture_cells(wall: &Grid, four_d: bool) -> Vec<usize> {
    let mut cells = views::view_cells(wall, MONTAGE_VIEWS);
    cells.extend(views::view_cells(wall, 1));
    if four_d {
        let row = views::middle_wall_row(wall);
        cells.extend(row * wall.nx..(row + 1) * wall.nx);
    }
    cells
}

/// The light field's sink on disk: `lightfield.npy` written row by row as the views arrive
/// (selection `all`, 4-D runs), or the chosen views gathered into `views.npy`; and the views the
/// pictures, the view PSNR and the error bars need, kept. Nothing is held whole.
pub struct LightFieldWriter {
    stream: Option<npy::F32Stream>,
    chosen: Vec<usize>,
    chosen_path: PathBuf,
    kept: KeptViews,
    channels: usize,
    /// A block's values in the file's order (reused).
    values: Vec<f32>,
}

impl LightFieldWriter {
    /// A writer into `out` (file names after `prefix`) of a light field of `channels` channels
    /// on `wall` x `scene`. `chosen`: the wall cells of `--views` (with `all`, every cell goes to
    /// `lightfield.npy`, written in 4-D only); `extra`: cells kept besides the pictures' (a
    /// ground truth's views).
    #[allow(clippy::too_many_arguments)]
    pub fn new(out: &OutputDir, prefix: &str, wall: Grid, scene: Grid, channels: usize, selection: &ViewSelection, chosen: &[usize], four_d: bool, extra: &[usize]) -> Result<LightFieldWriter> {
        let stream = match (selection, four_d) {
            (ViewSelection::All, true) => Some(npy::F32Stream::create(&out.file(&format!("{prefix}lightfield.npy")), &[wall.ny, wall.nx, scene.ny, scene.nx, channels])?),
            _ => None,
        };
        let cells = picture_cells(&wall, four_d).into_iter().chain(chosen.iter().copied()).chain(extra.iter().copied());
        Ok(LightFieldWriter { stream, chosen: chosen.to_vec(), chosen_path: out.file(&format!("{prefix}views.npy")), kept: KeptViews::new(wall, scene, channels, cells), channels, values: Vec::new() })
    }
}

impl ViewSink for LightFieldWriter {
    type Output = KeptViews;

    fn rows_needed(&self) -> Vec<usize> {
        if self.stream.is_some() { (0..self.kept.wall().ny).collect() } else { self.kept.rows() }
    }

    fn accept(&mut self, block: &ViewBlock) -> Result<()> {
        self.kept.take(block);
        if let Some(stream) = &mut self.stream {
            // (Nv, Nu, My, Mx, C): per wall cell, per scene cell, the channels.
            let (c, m) = (self.channels, block.m);
            self.values.resize(block.rows.len() * block.nx * m * c, 0.0);
            let cells: Vec<(usize, usize, usize)> = block.cells().collect();
            self.values.par_chunks_mut(m * c).zip(&cells).for_each(|(out, &(r, i, _))| {
                for ch in 0..c {
                    for (k, &v) in block.view(ch, r, i).iter().enumerate() {
                        out[k * c + ch] = v as f32;
                    }
                }
            });
            stream.append(&self.values)?;
        }
        Ok(())
    }

    fn finish(self) -> Result<KeptViews> {
        self.kept.check_complete()?;
        if let Some(stream) = self.stream {
            stream.finish()?;
        }
        if !self.chosen.is_empty() {
            let (s, c, kept) = (self.kept.scene(), self.channels, &self.kept);
            let data = self.chosen.iter().flat_map(|&n| (0..s.len()).flat_map(move |k| (0..c).map(move |ch| kept.view(ch, n)[k] as f32)));
            npy::write_f32(&self.chosen_path, &[self.chosen.len(), s.ny, s.nx, c], data)?;
        }
        Ok(self.kept)
    }
}

/// Writes a light field held whole: `lightfield.npy` (float32, shape (Nv, Nu, My, Mx, C)) and
/// its pictures ([`write_lightfield_pictures`]).
pub fn write_lightfield_products(out: &OutputDir, prefix: &str, lf: &LightField, white: f64) -> Result<()> {
    write_lightfield_npy(&out.file(&format!("{prefix}lightfield.npy")), lf)?;
    write_lightfield_pictures(out, prefix, lf, white)
}

/// Writes a light field's pictures into `out`: `views.png` (montage of a 3 x 3 grid of wall
/// positions), `center-view.png`, `epi.png`, `parallax.gif`. `white` maps to full brightness.
/// Reads only the views [`picture_cells`] lists.
pub fn write_lightfield_pictures(out: &OutputDir, prefix: &str, lf: &(impl ViewSource + ?Sized), white: f64) -> Result<()> {
    let (w, s) = (lf.wall(), lf.scene());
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

/// Writes the products of a scene at one known depth (a 2-D reconstruction, every view the same
/// texture up to a shift): `scene.npy` (float32, shape (My, Mx, C), row 0 at the smallest y: the
/// view from the wall's centre) and `scene.png` (row 0 at the top, as pictures are shown). The
/// 4-D light field is left out: it would hold Nu x Nv copies of the same picture.
pub fn write_scene_products(out: &OutputDir, lf: &(impl ViewSource + ?Sized), white: f64) -> Result<()> {
    let s = lf.scene();
    let centre = views::view_cells(&lf.wall(), 1)[0];
    let views_of: Vec<&[f64]> = (0..lf.channel_count()).map(|ch| lf.view(ch, centre)).collect();
    write_scene_npy(&out.file("scene.npy"), &s, &views_of)?;
    let zoom = picture::zoom_for(s.nx, s.ny, s.dx, s.dy, 384);
    views::view_picture(lf, centre).save_png(&out.file("scene.png"), white, zoom)?;
    Ok(())
}

/// Writes the posterior's standard deviations: `stddev.npy` (float32, the scene's shape
/// (My, Mx, C) in 2-D, the light field's (Nv, Nu, My, Mx, C) in 4-D) and a picture of them
/// (`stddev.png` of the scene, `center-stddev.png` of the centre view; white at their 99.5th
/// percentile).
pub fn write_stddev_products(out: &OutputDir, wall: Grid, scene: Grid, u: &uncertainty::Uncertainty, single_depth: bool) -> Result<()> {
    let s = scene;
    let zoom = picture::zoom_for(s.nx, s.ny, s.dx, s.dy, if single_depth { 384 } else { 192 });
    let white = picture::white_level(u.stddev.iter().flatten().copied(), 0.995);
    if single_depth {
        let views: Vec<&[f64]> = u.stddev.iter().map(|ch| &ch[..]).collect();
        write_scene_npy(&out.file("stddev.npy"), &s, &views)?;
        picture::Picture::from_channels(s.nx, s.ny, &views).save_png(&out.file("stddev.png"), white, zoom)?;
    } else {
        let sd = LightField { wall, scene: s, channels: u.stddev.clone() };
        write_lightfield_npy(&out.file("stddev.npy"), &sd)?;
        views::view_picture(&sd, views::view_cells(&wall, 1)[0]).save_png(&out.file("center-stddev.png"), white, zoom)?;
    }
    Ok(())
}

/// A light field as float32 `.npy` of shape (Nv, Nu, My, Mx, C).
fn write_lightfield_npy(path: &std::path::Path, lf: &LightField) -> Result<()> {
    let (w, s, c) = (lf.wall, lf.scene, lf.channels.len());
    let m = s.len();
    let data = (0..w.len()).flat_map(|n| (0..m).flat_map(move |k| (0..c).map(move |ch| (n, k, ch)))).map(|(n, k, ch)| lf.channels[ch][n * m + k] as f32);
    npy::write_f32(path, &[w.ny, w.nx, s.ny, s.nx, c], data)
}

/// One value per scene cell and channel (`channels[c][k]`) as float32 `.npy` of shape (My, Mx, C).
fn write_scene_npy(path: &std::path::Path, scene: &Grid, channels: &[&[f64]]) -> Result<()> {
    let data = (0..scene.len()).flat_map(|k| channels.iter().map(move |v| v[k] as f32));
    npy::write_f32(path, &[scene.ny, scene.nx, channels.len()], data)
}

/// A white level for pictures of a light field: its 99.5th percentile over the montage views.
pub fn white_of(lf: &(impl ViewSource + ?Sized)) -> f64 {
    views::ReferenceViews::montage_of(lf).white()
}

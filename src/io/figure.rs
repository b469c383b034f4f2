//! Labelled figure grids for reports: rows of pictures of one size, a label at the left of each
//! row, a caption under each picture and column headings on top, in the embedded font of [`super::text`].

use image::{Rgb, RgbImage};

use super::picture::{Picture, Zoom};
use super::text;

/// One picture of a grid and the caption written under it (e.g. its PSNR).
#[derive(Debug, Clone)]
pub struct Cell {
    /// The picture (linear radiance).
    pub picture: Picture,
    /// Caption under the picture.
    pub caption: String,
}

/// One row: a label and its cells.
#[derive(Debug, Clone)]
pub struct Row {
    /// Label at the left of the row.
    pub label: String,
    /// Pictures, left to right; all of one size across the whole grid.
    pub cells: Vec<Cell>,
}

const GAP: usize = 6;
const TEXT: usize = 14;
/// Label text height, pixels.
const PX: f64 = 13.0;

/// Draws the rows top to bottom under column `headings`, every picture at `white` and `zoom`.
pub fn grid(headings: &[&str], rows: &[Row], white: f64, zoom: Zoom) -> RgbImage {
    let first = rows.iter().flat_map(|r| r.cells.first()).next();
    let (w, h) = first.map_or((1, 1), |c| (c.picture.width * zoom[0].max(1), c.picture.height * zoom[1].max(1)));
    let cols = rows.iter().map(|r| r.cells.len()).max().unwrap_or(0).max(headings.len());
    let width_of = |s: &str| text::size(s, PX).0 as usize;
    let label_w = rows.iter().map(|r| width_of(&r.label)).max().unwrap_or(0) + 2 * GAP;
    let cell_w = w.max(rows.iter().flat_map(|r| &r.cells).map(|c| width_of(&c.caption)).chain(headings.iter().map(|h| width_of(h))).max().unwrap_or(0)) + GAP;
    let row_h = h + TEXT + GAP;
    let (width, height) = (label_w + cols * cell_w + GAP, TEXT + GAP + rows.len() * row_h + GAP);
    let mut img = RgbImage::from_pixel(width as u32, height as u32, Rgb([255, 255, 255]));
    let black = Rgb([0, 0, 0]);
    for (c, head) in headings.iter().enumerate() {
        text::draw(&mut img, (label_w + c * cell_w) as i32, 3, head, PX, black);
    }
    for (r, row) in rows.iter().enumerate() {
        let top = TEXT + GAP + r * row_h;
        text::draw(&mut img, GAP as i32, (top + h / 2) as i32 - 6, &row.label, PX, black);
        for (c, cell) in row.cells.iter().enumerate() {
            let left = label_w + c * cell_w;
            image::imageops::replace(&mut img, &cell.picture.to_rgb8(white, zoom), left as i64, top as i64);
            text::draw(&mut img, left as i32, (top + h + 1) as i32, &cell.caption, PX, black);
        }
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_places_every_picture_and_its_caption() {
        let red = Picture { width: 4, height: 3, rgb: vec![[1.0, 0.0, 0.0]; 12] };
        let row = |label: &str| Row { label: label.into(), cells: (0..3).map(|_| Cell { picture: red.clone(), caption: "12.3 dB".into() }).collect() };
        let img = grid(&["left", "centre", "right"], &[row("truth"), row("(b) pinspeck")], 1.0, [5, 5]);
        let reds = img.pixels().filter(|p| p.0 == [255, 0, 0]).count();
        assert_eq!(reds, 2 * 3 * 20 * 15, "six pictures of 20 x 15 screen pixels");
        assert!(img.pixels().filter(|p| p.0[0] < 100 && p.0[1] < 100).count() > 100, "labels drawn");
    }
}

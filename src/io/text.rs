//! Text for plots and figure labels: DejaVu Sans (embedded from the `dejavu` crate, so no system
//! font is needed) rendered anti-aliased through plotters' `ab_glyph` backend.

use std::sync::OnceLock;

use image::{Rgb, RgbImage};
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// The font family name under which the embedded font is registered with plotters.
pub const FAMILY: &str = "penumbra-dejavu-sans";

/// Registers the embedded font with plotters (once); true when it is usable.
pub fn ensure_font() -> bool {
    static DONE: OnceLock<bool> = OnceLock::new();
    *DONE.get_or_init(|| register_font(FAMILY, FontStyle::Normal, dejavu::sans::regular()).is_ok())
}

/// The text style of the embedded font at `px` pixels in `colour`, anchored at its top-left.
pub fn style(px: f64, colour: RGBColor) -> TextStyle<'static> {
    ensure_font();
    let mut style = TextStyle::from((FAMILY, px).into_font()).pos(Pos::new(HPos::Left, VPos::Top));
    style.color = colour.to_backend_color();
    style
}

/// Width and height in pixels that `text` takes at `px` pixels (an estimate from the glyph
/// advances; 0 x 0 when the font is unusable).
pub fn size(text: &str, px: f64) -> (u32, u32) {
    ensure_font();
    (FAMILY, px).into_font().box_size(text).unwrap_or((0, 0))
}

/// Draws `text` into `img` with its top-left corner at (x, y), `px` pixels high, clipped to the
/// image. Drawing into an in-memory buffer cannot fail but for an unusable font, in which case
/// nothing is drawn (labels are decoration; the pictures stay correct).
pub fn draw(img: &mut RgbImage, x: i32, y: i32, text: &str, px: f64, colour: Rgb<u8>) {
    if text.is_empty() {
        return;
    }
    let (w, h) = img.dimensions();
    let root = BitMapBackend::with_buffer(img.as_mut(), (w, h)).into_drawing_area();
    let c = RGBColor(colour.0[0], colour.0[1], colour.0[2]);
    // plotters' ab_glyph path puts the tallest glyphs' tops about 0.15 em above a top anchor.
    let y = y + (0.15 * px).round() as i32;
    let _ = root.draw(&Text::new(text.to_string(), (x, y), style(px, c)));
    let _ = root.present();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_is_drawn_where_asked_and_measured() {
        assert!(ensure_font(), "the embedded font parses");
        let mut img = RgbImage::from_pixel(200, 40, Rgb([255, 255, 255]));
        draw(&mut img, 10, 5, "Wall 0.5 dB", 16.0, Rgb([0, 0, 0]));
        let inked: Vec<(u32, u32)> = img.enumerate_pixels().filter(|(_, _, p)| p.0[0] < 128).map(|(x, y, _)| (x, y)).collect();
        assert!(inked.len() > 100, "glyphs are filled: {} dark pixels", inked.len());
        let (x0, x1) = (inked.iter().map(|p| p.0).min().unwrap(), inked.iter().map(|p| p.0).max().unwrap());
        let (y0, y1) = (inked.iter().map(|p| p.1).min().unwrap(), inked.iter().map(|p| p.1).max().unwrap());
        assert!(x0 >= 10 && x0 <= 13 && y0 >= 5 && y1 <= 5 + 20, "ink at the anchor: x {x0}..{x1}, y {y0}..{y1}");
        let (w, h) = size("Wall 0.5 dB", 16.0);
        assert!((w as i64 - (x1 - x0 + 1) as i64).abs() <= 4, "measured width {w} against drawn {}", x1 - x0 + 1);
        assert!((10..=20).contains(&h), "height {h}");
        // Anti-aliased: some grey edge pixels, not just black and white.
        assert!(img.pixels().any(|p| p.0[0] > 40 && p.0[0] < 215));
    }
}

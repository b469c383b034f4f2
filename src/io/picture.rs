//! Pictures for people: PNG images of views, montages of views, EPIs and a parallax GIF. Linear
//! radiance is mapped to 8 bits by a white level (values above it clip), rows drawn with y up.

use std::path::Path;

use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, Frame, Rgb, RgbImage, RgbaImage};

use crate::error::{Error, Result};

/// Screen pixels per picture pixel, [across, up].
pub type Zoom = [usize; 2];

/// The zoom that shows a `width` x `height` picture of cells `dx` x `dy` at about `target`
/// screen pixels along its longer side, with the cells' true aspect ratio.
pub fn zoom_for(width: usize, height: usize, dx: f64, dy: f64, target: usize) -> Zoom {
    let (sx, sy) = (width as f64 * dx, height as f64 * dy);
    let per_unit = target as f64 / sx.max(sy);
    [((per_unit * dx).round() as usize).clamp(1, 32), ((per_unit * dy).round() as usize).clamp(1, 32)]
}

/// A linear-radiance RGB image: `width` x `height`, row 0 at the smallest y.
#[derive(Debug, Clone)]
pub struct Picture {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Per pixel RGB, row-major.
    pub rgb: Vec<[f64; 3]>,
}

impl Picture {
    /// A picture from per-channel planes (`channels[c][row * width + col]`).
    pub fn from_channels(width: usize, height: usize, channels: &[&[f64]]) -> Picture {
        let rgb = (0..width * height).map(|i| std::array::from_fn(|c| channels[c.min(channels.len() - 1)][i])).collect();
        Picture { width, height, rgb }
    }

    /// 8-bit image with `white` mapped to 255, each pixel enlarged to `zoom` = [zx, zy] screen
    /// pixels (unequal for non-square cells), y pointing up.
    pub fn to_rgb8(&self, white: f64, zoom: Zoom) -> RgbImage {
        let (zx, zy) = (zoom[0].max(1), zoom[1].max(1));
        let scale = if white > 0.0 && white.is_finite() { 255.0 / white } else { 255.0 };
        RgbImage::from_fn((self.width * zx) as u32, (self.height * zy) as u32, |x, y| {
            let (i, j) = (x as usize / zx, self.height - 1 - y as usize / zy);
            let p = self.rgb[j * self.width + i];
            Rgb(p.map(|v| if v.is_finite() { (v * scale).round().clamp(0.0, 255.0) as u8 } else { 0 }))
        })
    }

    /// Writes the picture as PNG.
    pub fn save_png(&self, path: &Path, white: f64, zoom: Zoom) -> Result<()> {
        save(path, &self.to_rgb8(white, zoom))
    }
}

/// Tiles pictures of one size into a `cols` x `rows` montage with a gap of `gap` pixels; the
/// first picture goes to the bottom-left (smallest wall u, v), like the wall positions it shows.
pub fn montage(pictures: &[Picture], cols: usize, white: f64, zoom: Zoom, gap: usize) -> RgbImage {
    let (w, h) = (pictures[0].width * zoom[0].max(1), pictures[0].height * zoom[1].max(1));
    let rows = pictures.len().div_ceil(cols);
    let mut out = RgbImage::from_pixel(((w + gap) * cols + gap) as u32, ((h + gap) * rows + gap) as u32, Rgb([40, 40, 40]));
    for (k, p) in pictures.iter().enumerate() {
        let (c, r) = (k % cols, rows - 1 - k / cols);
        image::imageops::replace(&mut out, &p.to_rgb8(white, zoom), (gap + c * (w + gap)) as i64, (gap + r * (h + gap)) as i64);
    }
    out
}

/// Saves an 8-bit image as PNG (atomically), naming the file on failure.
pub fn save(path: &Path, img: &RgbImage) -> Result<()> {
    let mut bytes = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png).map_err(|e| Error::bad_array(path, format!("cannot encode PNG: {e}")))?;
    super::output::write_atomic(path, &bytes)
}

/// Writes an animated GIF that loops through `frames` (a parallax sweep), `delay_ms` per frame.
pub fn save_gif(path: &Path, frames: &[Picture], white: f64, zoom: Zoom, delay_ms: u32) -> Result<()> {
    let mut bytes = Vec::new();
    {
        let mut enc = GifEncoder::new_with_speed(&mut bytes, 10);
        enc.set_repeat(Repeat::Infinite).map_err(|e| Error::bad_array(path, format!("cannot encode GIF: {e}")))?;
        for f in frames {
            let rgba: RgbaImage = image::DynamicImage::ImageRgb8(f.to_rgb8(white, zoom)).to_rgba8();
            enc.encode_frame(Frame::from_parts(rgba, 0, 0, Delay::from_numer_denom_ms(delay_ms, 1)))
                .map_err(|e| Error::bad_array(path, format!("cannot encode GIF: {e}")))?;
        }
    }
    super::output::write_atomic(path, &bytes)
}

/// A robust white level: the `q` quantile (0..1) of all channel values, at least a tiny positive.
pub fn white_level(values: impl IntoIterator<Item = f64>, q: f64) -> f64 {
    let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return 1.0;
    }
    let k = ((v.len() - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize;
    let (_, x, _) = v.select_nth_unstable_by(k, f64::total_cmp);
    if *x > 0.0 { *x } else { 1.0 }
}

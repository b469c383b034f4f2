//! Pictures for people: PNG images of views, montages of views, EPIs and a parallax GIF. Linear
//! radiance is mapped to 8 bits by a white level (values above it clip), rows drawn with y up.

use std::path::Path;

use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, Frame, Rgb, RgbImage, RgbaImage};

use crate::error::{Error, Result};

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

    /// 8-bit image with `white` mapped to 255, each pixel enlarged `zoom` times, y pointing up.
    pub fn to_rgb8(&self, white: f64, zoom: usize) -> RgbImage {
        let z = zoom.max(1);
        let scale = if white > 0.0 && white.is_finite() { 255.0 / white } else { 255.0 };
        RgbImage::from_fn((self.width * z) as u32, (self.height * z) as u32, |x, y| {
            let (i, j) = (x as usize / z, self.height - 1 - y as usize / z);
            let p = self.rgb[j * self.width + i];
            Rgb(p.map(|v| if v.is_finite() { (v * scale).round().clamp(0.0, 255.0) as u8 } else { 0 }))
        })
    }

    /// Writes the picture as PNG.
    pub fn save_png(&self, path: &Path, white: f64, zoom: usize) -> Result<()> {
        save(path, &self.to_rgb8(white, zoom))
    }
}

/// Tiles pictures of one size into a `cols` x `rows` montage with a gap of `gap` pixels; the
/// first picture goes to the bottom-left (smallest wall u, v), like the wall positions it shows.
pub fn montage(pictures: &[Picture], cols: usize, white: f64, zoom: usize, gap: usize) -> RgbImage {
    let (w, h) = (pictures[0].width * zoom, pictures[0].height * zoom);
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
pub fn save_gif(path: &Path, frames: &[Picture], white: f64, zoom: usize, delay_ms: u32) -> Result<()> {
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

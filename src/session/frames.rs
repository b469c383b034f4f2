//! Loading one session frame into linear RGB with a saturation mask, whatever its file type:
//! camera RAW / DNG (through `formats::raw`: black and white levels applied, colour by 2 x 2 Bayer
//! binning, so the image has half the sensor's size), 16-bit PNG/TIFF, 8-bit PNG/JPEG (sRGB,
//! linearised), or .npy / MATLAB .mat ((H, W) or (H, W, 3), linear, never saturated; a .mat file's
//! variable named by the manifest's frame entry, else its only numeric one; leading singleton
//! axes dropped).

use std::path::Path;

use crate::error::{Error, Result};
use crate::formats::raw::{CfaFrame, decode_raw_bytes};
use crate::io::{mat, npy};

/// A decoded frame: linear RGB per pixel, row 0 at the top of the picture.
#[derive(Debug, Clone)]
pub struct FrameImage {
    /// Pixels across.
    pub width: usize,
    /// Pixels down.
    pub height: usize,
    /// Frame-file pixels per image pixel (2 for binned RAW, else 1).
    pub scale: f64,
    /// Linear RGB, `rgb[j * width + i]`. RAW: (value - black) / (white - black).
    pub rgb: Vec<[f64; 3]>,
    /// True where any contributing sample reached the sensor's (or the format's) maximum.
    pub saturated: Vec<bool>,
}

/// Which loader a file name selects.
fn kind(path: &Path) -> &'static str {
    match path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).as_deref() {
        Some("npy") => "npy",
        Some("mat") => "mat",
        Some("png") | Some("tif") | Some("tiff") | Some("jpg") | Some("jpeg") => "image",
        _ => "raw",
    }
}

/// Loads a frame file (see the module notes for the conventions per type); anything but a
/// regular file is refused before reading.
pub fn load(path: &Path) -> Result<FrameImage> {
    load_named(path, path, None)
}

/// [`load`] of the file at `stored` whose messages name `shown` (the user's file that `stored`
/// is a copy of; its extension picks the loader); `variable`: the .mat variable to read.
pub fn load_named(stored: &Path, shown: &Path, variable: Option<&str>) -> Result<FrameImage> {
    let bytes = crate::input::read(stored).map_err(|e| Error::io(shown, "reading the frame", e))?;
    from_bytes_variable(bytes, shown, variable)
}

/// [`load`] on the bytes of a frame file already in memory: `path` names it in error messages and
/// its extension picks the loader, as for a file on disk.
pub fn from_bytes(bytes: Vec<u8>, path: &Path) -> Result<FrameImage> {
    from_bytes_variable(bytes, path, None)
}

/// [`from_bytes`], reading the .mat variable `variable` where one is named (refused for a file
/// of another type: the name would be ignored).
pub fn from_bytes_variable(bytes: Vec<u8>, path: &Path, variable: Option<&str>) -> Result<FrameImage> {
    let kind = kind(path);
    if let (Some(v), false) = (variable, kind == "mat") {
        return Err(Error::bad_array(path, format!("the session names the variable {v:?} for this frame, but it is not a MATLAB .mat file; remove \"variable\" from its entry")));
    }
    match kind {
        "npy" => from_npy(npy::from_bytes(&bytes, path)?, path),
        "mat" => from_npy(mat::from_bytes(&bytes, path, variable)?.drop_leading_singletons(), path),
        "image" => {
            let format = image::ImageFormat::from_path(path).map_err(|e| bad_image(path, e))?;
            from_image(image::load_from_memory_with_format(&bytes, format).map_err(|e| bad_image(path, e))?, path)
        }
        _ => from_raw(decode_raw_bytes(bytes, path)?, path),
    }
}

fn bad_image(path: &Path, e: image::ImageError) -> Error {
    Error::bad_array(path, format!("cannot read the frame image: {e}"))
}

/// A decoded RAW frame as a session frame: normalised by its black and white levels, binned 2 x 2
/// into RGB, saturated where any of the four samples reached the white level. `path` names it.
pub fn from_raw(f: CfaFrame, path: &Path) -> Result<FrameImage> {
    if f.width < 2 || f.height < 2 {
        return Err(Error::bad_array(path, "RAW frame is smaller than one 2 x 2 Bayer cell"));
    }
    let binned = f.bin_rgb();
    let (w2, h2) = (binned.width, binned.height);
    let white = f.white_level;
    let saturated = (0..w2 * h2)
        .map(|p| {
            let (x, y) = (p % w2, p / w2);
            [(0, 0), (0, 1), (1, 0), (1, 1)].iter().any(|(dy, dx)| f.data[(2 * y + dy) * f.width + 2 * x + dx] as f64 >= white)
        })
        .collect();
    Ok(FrameImage { width: w2, height: h2, scale: 2.0, rgb: binned.data, saturated })
}

/// The sRGB transfer curve's inverse (8-bit files hold display values).
fn srgb_to_linear(v: f64) -> f64 {
    if v <= 0.04045 { v / 12.92 } else { ((v + 0.055) / 1.055).powf(2.4) }
}

fn from_image(img: image::DynamicImage, path: &Path) -> Result<FrameImage> {
    let (width, height) = (img.width() as usize, img.height() as usize);
    if width == 0 || height == 0 {
        return Err(Error::bad_array(path, "frame image is empty"));
    }
    use image::ColorType as C;
    let (rgb, saturated): (Vec<[f64; 3]>, Vec<bool>) = match img.color() {
        C::L8 | C::La8 | C::Rgb8 | C::Rgba8 => img.to_rgb8().pixels().map(|p| (p.0.map(|v| srgb_to_linear(v as f64 / 255.0)), p.0.contains(&255))).unzip(),
        C::Rgb32F | C::Rgba32F => img.to_rgb32f().pixels().map(|p| (p.0.map(|v| v as f64), false)).unzip(),
        _ => img.to_rgb16().pixels().map(|p| (p.0.map(|v| v as f64 / 65535.0), p.0.contains(&65535))).unzip(),
    };
    Ok(FrameImage { width, height, scale: 1.0, rgb, saturated })
}

fn from_npy(a: npy::Array, path: &Path) -> Result<FrameImage> {
    let (height, width, c) = match a.shape.as_slice() {
        [h, w] => (*h, *w, 1),
        [h, w, 3] => (*h, *w, 3),
        s => return Err(Error::bad_array(path, format!("frame has shape {s:?}; expected (H, W) or (H, W, 3)"))),
    };
    if width == 0 || height == 0 {
        return Err(Error::bad_array(path, "frame is empty"));
    }
    if a.data.iter().any(|v| !v.is_finite()) {
        return Err(Error::bad_array(path, "frame holds NaN or Inf"));
    }
    let rgb = (0..width * height).map(|p| std::array::from_fn(|ch| a.data[p * c + ch.min(c - 1)])).collect();
    Ok(FrameImage { width, height, scale: 1.0, rgb, saturated: vec![false; width * height] })
}

impl FrameImage {
    /// Width, height and binning scale: what frames of one session share.
    pub fn shape(&self) -> (usize, usize, f64) {
        (self.width, self.height, self.scale)
    }

    /// Checks that this frame has the `shape` of the session's first frame (size after binning,
    /// and kind: binned RAW or not), naming `path` otherwise.
    pub fn check_like(&self, path: &Path, (width, height, scale): (usize, usize, f64)) -> Result<()> {
        if self.scale != scale {
            return Err(Error::bad_array(path, "frame is of another kind than the session's first frame (camera RAW and image/.npy frames cannot be mixed: their pixel grids differ)"));
        }
        if (self.width, self.height) != (width, height) {
            return Err(Error::bad_array(path, format!(
                "frame is {} x {} pixels (after binning) but the session's frames are {width} x {height}; every frame must come from the same camera setting",
                self.width, self.height
            )));
        }
        Ok(())
    }

    /// Subtracts another frame pixel by pixel (a dark or background); saturation is the union.
    pub fn subtract(&mut self, other: &FrameImage) {
        for (a, b) in self.rgb.iter_mut().zip(&other.rgb) {
            for ch in 0..3 {
                a[ch] -= b[ch];
            }
        }
        for (a, b) in self.saturated.iter_mut().zip(&other.saturated) {
            *a |= *b;
        }
    }

    /// The per-pixel mean of frames of one size (saturation is the union), each divided by its
    /// exposure.
    pub fn mean(frames: &[(FrameImage, f64)]) -> FrameImage {
        let mut out = frames[0].0.clone();
        out.rgb.iter_mut().for_each(|p| *p = [0.0; 3]);
        for (f, exposure) in frames {
            for (a, b) in out.rgb.iter_mut().zip(&f.rgb) {
                for ch in 0..3 {
                    a[ch] += b[ch] / exposure;
                }
            }
            for (a, b) in out.saturated.iter_mut().zip(&f.saturated) {
                *a |= *b;
            }
        }
        let k = frames.len() as f64;
        out.rgb.iter_mut().for_each(|p| *p = p.map(|v| v / k));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sixteen_bit_png_and_npy_load_linear_with_saturation() {
        let dir = std::env::temp_dir().join(format!("penumbra-frames-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("f.png");
        let img = image::ImageBuffer::<image::Rgb<u16>, _>::from_fn(3, 2, |x, y| image::Rgb([x as u16 * 1000, y as u16, if x == 2 { 65535 } else { 7 }]));
        img.save(&p).unwrap();
        let f = load(&p).unwrap();
        assert_eq!((f.width, f.height, f.scale), (3, 2, 1.0));
        assert!((f.rgb[1][0] - 1000.0 / 65535.0).abs() < 1e-12 && (f.rgb[3][1] - 1.0 / 65535.0).abs() < 1e-12);
        assert_eq!(f.saturated, vec![false, false, true, false, false, true]);
        // 8-bit files are sRGB: 188/255 is about 0.5 linear; 255 saturates.
        let p8 = dir.join("g.png");
        image::RgbImage::from_fn(2, 1, |x, _| image::Rgb([if x == 0 { 188 } else { 255 }; 3])).save(&p8).unwrap();
        let g8 = load(&p8).unwrap();
        assert!((g8.rgb[0][0] - 0.5).abs() < 0.01, "{}", g8.rgb[0][0]);
        assert_eq!(g8.saturated, vec![false, true]);
        let q = dir.join("f.npy");
        npy::write_f64(&q, &[2, 3], &[0.0, 1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
        let g = load(&q).unwrap();
        assert_eq!(g.rgb[4], [4.0; 3]);
        assert!(g.check_like(&q, (3, 2, 1.0)).is_ok());
        assert!(g.check_like(&q, (2, 3, 1.0)).is_err() && g.check_like(&q, (3, 2, 2.0)).is_err());
        // A .mat frame: MATLAB size 1 x 2 x 3 (column-major values), read as the same 2 x 3 frame.
        let m = dir.join("f.mat");
        std::fs::write(&m, crate::io::mat::tests::one_double("frame", &[1, 2, 3], &[0.0, 3.0, 1.0, 4.0, 2.0, 5.0])).unwrap();
        let h = load(&m).unwrap();
        assert_eq!((h.width, h.height, h.rgb.clone()), (3, 2, g.rgb.clone()));
        assert_eq!(from_bytes(std::fs::read(&m).unwrap(), &m).unwrap().rgb, g.rgb);
        // Of two variables the named one; none named is refused naming the file, as is a name
        // for a frame that is not a .mat file.
        let two = dir.join("two.mat");
        std::fs::write(&two, crate::io::mat::tests::doubles_file(&[("dark", &[2, 1], &[7.0, 8.0]), ("frame", &[1, 2, 3], &[0.0, 3.0, 1.0, 4.0, 2.0, 5.0])])).unwrap();
        assert_eq!(load_named(&two, &two, Some("frame")).unwrap().rgb, g.rgb);
        assert_eq!(load_named(&two, &two, Some("dark")).unwrap().rgb, vec![[7.0; 3], [8.0; 3]]);
        let e = load(&two).unwrap_err().to_string();
        assert!(e.contains("two.mat"), "{e}");
        let e = load_named(&q, &q, Some("frame")).unwrap_err().to_string();
        assert!(e.contains("f.npy") && e.contains("not a MATLAB"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}

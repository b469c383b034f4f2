//! Decoding camera RAW files (CRW, KDC, DNG, CR2, NEF, ... anything
//! [`rawler`] 0.8 supports) into a [`CfaFrame`]: the visible area of a 2x2
//! Bayer sensor in raw sensor units, plus its CFA pattern, black and white
//! levels.
//!
//! # Conventions (chosen to agree with LibRaw, an independent decoder)
//! * **Visible area**: rawler's *active area* (the sensor area that receives
//!   light), not its *crop area* (a recommended aesthetic crop, which LibRaw
//!   does not apply), followed by a small table of per-camera extra crops
//!   ([`LIBRAW_EXTRA_CROP`]) where LibRaw's visible area is smaller than
//!   rawler's active area.
//! * **CFA colour indices** follow LibRaw: `0 = R`, `1 = G` (the green in the
//!   red row), `2 = B`, `3 = G2` (the green in the blue row). `cfa[r][c]` is the
//!   colour of visible pixel `(row, col)` with `row % 2 == r`, `col % 2 == c`.
//! * **Black level** is per colour index (`black_level[0]` is R, ...), like
//!   LibRaw's `black_level_per_channel`. When the file (or rawler's camera
//!   table) gives a black level, that is used. When rawler has to measure it
//!   from masked (optically black) sensor pixels, we recompute it the way
//!   LibRaw does: the integer (floor) mean of the masked pixels of each colour,
//!   restricted to the rows of the visible area, see [`decode_raw`].
//! * **White level** is the largest raw value the sensor can produce
//!   (rawler's white level; single value).
//!
//! Decoding never panics: a panic inside rawler (truncated or corrupt input)
//! is caught and returned as [`RawError::Panic`], and the panic message is not
//! printed to stderr.

use std::path::Path;

use rawler::decoders::RawDecodeParams;
use rawler::rawsource::RawSource;
use rawler::{RawImage, RawImageData};

use super::raw_guard;
use crate::io::quiet::run_quietly;

pub use crate::error::RawError;

/// A decoded Bayer (CFA) frame, visible area only, in raw sensor units.
#[derive(Debug, Clone, PartialEq)]
pub struct CfaFrame {
    /// Width of the visible area in pixels.
    pub width: usize,
    /// Height of the visible area in pixels.
    pub height: usize,
    /// Raw sensor values, row-major, `width * height` samples.
    pub data: Vec<u16>,
    /// Colour of the top-left 2x2 block of the visible area, LibRaw
    /// convention: 0 = R, 1 = G (red row), 2 = B, 3 = G2 (blue row).
    pub cfa: [[u8; 2]; 2],
    /// Black level per colour index (`[R, G, B, G2]`), in raw units.
    pub black_level: [f64; 4],
    /// White (saturation) level in raw units.
    pub white_level: f64,
    /// Camera make and model, e.g. `"Canon EOS D30"`.
    pub camera: String,
}

/// A half-size RGB image made by [`CfaFrame::bin_rgb`].
#[derive(Debug, Clone, PartialEq)]
pub struct RgbImage {
    /// Width in pixels (`frame.width / 2`).
    pub width: usize,
    /// Height in pixels (`frame.height / 2`).
    pub height: usize,
    /// Row-major `[R, G, B]` triples, normalised like [`CfaFrame::normalized`].
    pub data: Vec<[f64; 3]>,
}

/// Extra crop `[left, top, right, bottom]` (in pixels) applied after rawler's
/// active area, for cameras where LibRaw's visible area is smaller, keyed by
/// rawler's clean make and model. Not applied to DNG files (which carry their
/// own ActiveArea).
///
/// * Canon EOS D30: rawler's active area is 2176 x 1450 (borders 48, 6, 0, 0
///   of the 2224 x 1456 sensor); LibRaw (dcraw's Canon table entry
///   `{2224, 1456, 48, 6, 0, 2}`) also drops the last 2 rows: 2176 x 1448.
///   Checked against LibRaw 0.22's sample values (same top-left origin).
pub const LIBRAW_EXTRA_CROP: &[(&str, &str, [usize; 4])] = &[("Canon", "EOS D30", [0, 0, 0, 2])];

impl CfaFrame {
    /// Colour index (LibRaw convention) of visible pixel `(row, col)`.
    pub fn color_at(&self, row: usize, col: usize) -> u8 {
        self.cfa[row % 2][col % 2]
    }

    /// Samples converted to `f64` and normalised per colour:
    /// `(value - black[c]) / (white - black[c])`. Not clamped: noise below
    /// black gives negative values, saturated pixels give about 1.0.
    pub fn normalized(&self) -> Vec<f64> {
        let range: [f64; 4] = std::array::from_fn(|c| self.white_level - self.black_level[c]);
        let mut out = Vec::with_capacity(self.data.len());
        for row in 0..self.height {
            let line = &self.data[row * self.width..(row + 1) * self.width];
            for (col, &v) in line.iter().enumerate() {
                let c = self.color_at(row, col) as usize;
                out.push((v as f64 - self.black_level[c]) / range[c]);
            }
        }
        out
    }

    /// 2x2 Bayer binning into a half-size RGB image: each output pixel is
    /// `[R, (G + G2) / 2, B]` of one 2x2 CFA cell, from the normalised values
    /// (see [`CfaFrame::normalized`]). An odd last row or column is dropped.
    pub fn bin_rgb(&self) -> RgbImage {
        let norm = self.normalized();
        let (w2, h2) = (self.width / 2, self.height / 2);
        let mut data = Vec::with_capacity(w2 * h2);
        for y in 0..h2 {
            for x in 0..w2 {
                let (mut rgb, mut green) = ([0.0; 3], 0.0);
                for (dy, dx) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                    let (r, c) = (2 * y + dy, 2 * x + dx);
                    let v = norm[r * self.width + c];
                    match self.color_at(r, c) {
                        0 => rgb[0] = v,
                        2 => rgb[2] = v,
                        _ => green += v,
                    }
                }
                rgb[1] = green * 0.5;
                data.push(rgb);
            }
        }
        RgbImage {
            width: w2,
            height: h2,
            data,
        }
    }

    /// Checks that `data` has `width * height` samples, that the sizes are
    /// non-zero and that `cfa` is a Bayer pattern in the LibRaw convention.
    pub fn validate(&self) -> Result<(), String> {
        if self.width == 0 || self.height == 0 {
            return Err(format!("size is {} x {}, must be non-zero", self.width, self.height));
        }
        if self.data.len() != self.width * self.height {
            return Err(format!(
                "data has {} samples, expected {} x {} = {}",
                self.data.len(),
                self.width,
                self.height,
                self.width * self.height
            ));
        }
        let rgb = self.cfa.map(|row| row.map(|c| if c == 3 { 1 } else { c }));
        if bayer_from_rgb(rgb) != Some(self.cfa) {
            return Err(format!(
                "cfa {:?} is not a Bayer pattern with 0=R 1=G(red row) 2=B 3=G2(blue row)",
                self.cfa
            ));
        }
        Ok(())
    }
}

/// Converts a 2x2 pattern of R/G/B indices (0/1/2) to the LibRaw convention
/// (green in the blue row becomes 3). `None` unless it has one R, one B and
/// two diagonal greens.
pub fn bayer_from_rgb(p: [[u8; 2]; 2]) -> Option<[[u8; 2]; 2]> {
    let flat = [p[0][0], p[0][1], p[1][0], p[1][1]];
    let count = |v: u8| flat.iter().filter(|&&x| x == v).count();
    if count(0) != 1 || count(1) != 2 || count(2) != 1 || p[0][0] == p[0][1] {
        return None;
    }
    let blue_row = if p[0].contains(&2) { 0 } else { 1 };
    let mut out = p;
    for v in out[blue_row].iter_mut().filter(|v| **v == 1) {
        *v = 3;
    }
    Some(out)
}

/// Flattens a multi-line message to one line.
fn one_line(s: &str) -> String {
    s.split('\n')
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join("; ")
}

// ---------------------------------------------------------------------------
// Decoding.

/// Decodes the camera RAW file at `path` into its visible Bayer area.
///
/// The file is read fully into memory (no memory map, so a file truncated
/// while being read cannot crash the process). Any rawler error or panic
/// becomes a [`RawError`]. See the module documentation for the visible-area,
/// CFA and black-level conventions (all chosen to match LibRaw).
pub fn decode_raw(path: &Path) -> Result<CfaFrame, RawError> {
    let bytes = crate::input::read(path).map_err(|cause| RawError::Io { path: path.to_owned(), cause })?;
    decode_raw_bytes(bytes, path)
}

/// [`decode_raw`] on the bytes of a RAW file already in memory (rawler reads
/// them from the buffer; nothing touches the file system). `path` names the
/// file in error messages (rawler 0.8 picks its decoder by the content alone).
pub fn decode_raw_bytes(bytes: Vec<u8>, path: &Path) -> Result<CfaFrame, RawError> {
    if bytes.is_empty() {
        return Err(RawError::Empty { path: path.to_owned() });
    }
    // rawler 0.8 allocates TIFF values (count x size) before reading them;
    // a corrupt count aborts the process on allocation failure, which no
    // panic handler can catch. Reject such files first.
    // Every format family is bounded by the file's size before rawler allocates what its header
    // claims (src/formats/raw_guard.rs); formats penumbra does not parse are refused.
    if let Some(format) = raw_guard::unchecked_format(&bytes) {
        return Err(RawError::Decode {
            path: path.to_owned(),
            reason: format!("{format} file, a format whose header penumbra cannot check before decoding (rawler would allocate what it claims); convert it to DNG"),
        });
    }
    if let Err(reason) = raw_guard::check(&bytes) {
        return Err(RawError::Decode {
            path: path.to_owned(),
            reason,
        });
    }
    let decoded = run_quietly(|| {
        let source = RawSource::new_from_shared_vec(std::sync::Arc::new(bytes)).with_path(path);
        rawler::decode(&source, &RawDecodeParams::default())
    });
    let image = match decoded {
        Ok(Ok(image)) => image,
        Ok(Err(err)) => {
            let reason = one_line(&err.to_string());
            // rawler catches its own panics and replaces the message; the
            // quiet hook kept the original one.
            if reason.contains("Caught a panic") {
                let message = crate::io::quiet::take_last_panic().unwrap_or(reason);
                return Err(RawError::Panic {
                    path: path.to_owned(),
                    message: one_line(&message),
                });
            }
            return Err(RawError::Decode {
                path: path.to_owned(),
                reason,
            });
        }
        Err(message) => {
            return Err(RawError::Panic {
                path: path.to_owned(),
                message: one_line(&message),
            });
        }
    };
    // Post-processing indexes rawler's metadata, which may be nonsense for a
    // corrupt file: keep it inside the panic guard too.
    match run_quietly(|| frame_from_rawler(&image)) {
        Ok(Ok(frame)) => Ok(frame),
        Ok(Err(reason)) => Err(RawError::NotBayer {
            path: path.to_owned(),
            reason,
        }),
        Err(message) => Err(RawError::Panic {
            path: path.to_owned(),
            message: one_line(&message),
        }),
    }
}

/// Rectangle `[x, y, w, h]` of the visible area in rawler's full image.
fn visible_rect(image: &RawImage) -> Result<[usize; 4], String> {
    let (mut x, mut y, mut w, mut h) = match image.active_area {
        Some(r) => (r.p.x, r.p.y, r.d.w, r.d.h),
        None => (0, 0, image.width, image.height),
    };
    // Only for the camera's native format: a DNG states its own active area.
    let native = image.camera.mode != "dng";
    for (make, model, [l, t, r, b]) in LIBRAW_EXTRA_CROP {
        if native && image.clean_make == *make && image.clean_model == *model && w > l + r && h > t + b {
            x += l;
            y += t;
            w -= l + r;
            h -= t + b;
        }
    }
    if w == 0 || h == 0 || x + w > image.width || y + h > image.height {
        return Err(format!(
            "visible area {w}x{h}+{x}+{y} does not fit the {}x{} image",
            image.width, image.height
        ));
    }
    Ok([x, y, w, h])
}

fn frame_from_rawler(image: &RawImage) -> Result<CfaFrame, String> {
    if image.cpp != 1 {
        return Err(format!("{} samples per pixel (not a CFA image)", image.cpp));
    }
    let rawler::rawimage::RawPhotometricInterpretation::Cfa(config) = &image.photometric else {
        return Err(format!(
            "photometric interpretation is {:?}, not CFA",
            image.photometric
        ));
    };
    let cfa = &config.cfa;
    if cfa.width != 2 || cfa.height != 2 {
        return Err(format!(
            "CFA pattern {} is {}x{}, not 2x2",
            cfa.name, cfa.width, cfa.height
        ));
    }
    let RawImageData::Integer(pixels) = &image.data else {
        return Err("samples are floating point, not integer".to_string());
    };
    if pixels.len() != image.width * image.height {
        return Err(format!(
            "{} samples for a {}x{} image",
            pixels.len(),
            image.width,
            image.height
        ));
    }
    let [x0, y0, w, h] = visible_rect(image)?;

    // CFA colours (rawler: 0=R 1=G 2=B 3=E) at the visible origin.
    let rgb: [[u8; 2]; 2] = std::array::from_fn(|r| std::array::from_fn(|c| cfa.color_at(y0 + r, x0 + c) as u8));
    let pattern =
        bayer_from_rgb(rgb).ok_or_else(|| format!("CFA pattern {} is not a Bayer R/G/G/B pattern", cfa.name))?;

    let mut data = Vec::with_capacity(w * h);
    for row in y0..y0 + h {
        data.extend_from_slice(&pixels[row * image.width + x0..row * image.width + x0 + w]);
    }

    let black_level = black_levels(image, pixels, [x0, y0, w, h], pattern)?;
    let white_level = *image.whitelevel.0.first().ok_or("no white level")? as f64;
    let camera = format!("{} {}", image.clean_make.trim(), image.clean_model.trim())
        .trim()
        .to_string();
    Ok(CfaFrame {
        width: w,
        height: h,
        data,
        cfa: pattern,
        black_level,
        white_level,
        camera,
    })
}

/// Black level per colour index, see the module documentation.
fn black_levels(
    image: &RawImage,
    pixels: &[u16],
    [x0, y0, w, h]: [usize; 4],
    pattern: [[u8; 2]; 2],
) -> Result<[f64; 4], String> {
    let mut black = [0.0; 4];
    // Colour (LibRaw index) of full-image pixel (row, col).
    let color = |row: usize, col: usize| pattern[(row + 2 - y0 % 2) % 2][(col + 2 - x0 % 2) % 2] as usize;

    if !image.blackareas.is_empty() && image.camera.blacklevel.is_none() && image.camera.mode != "dng" {
        // rawler measured the black level from masked pixels (as an f32 mean
        // over the whole masked strip). LibRaw (crop_masked_pixels) takes,
        // per colour, the integer mean of the masked pixels in the visible
        // rows (vertical strip) or visible columns (horizontal strip); for
        // Canon CRW/CR2/CR3 it also skips sensor columns 0 and 1 and the 2
        // columns next to the visible area: columns [2, left - 2).
        let canon = image.clean_make == "Canon";
        let mut sum = [0u64; 4];
        let mut count = [0u64; 4];
        for area in &image.blackareas {
            let vertical = area.d.h >= area.d.w;
            let (rows, cols) = if vertical {
                let (mut c0, mut c1) = (area.p.x, area.p.x + area.d.w);
                if canon && c1 <= x0 {
                    c0 = c0.max(2);
                    c1 = c1.min(x0.saturating_sub(2));
                }
                (y0..y0 + h, c0..c1)
            } else {
                (area.p.y..area.p.y + area.d.h, x0..x0 + w)
            };
            for row in rows.clone() {
                for col in cols.clone() {
                    if row < image.height && col < image.width {
                        let c = color(row, col);
                        sum[c] += pixels[row * image.width + col] as u64;
                        count[c] += 1;
                    }
                }
            }
        }
        if count.iter().all(|&n| n > 0) {
            for c in 0..4 {
                black[c] = (sum[c] / count[c]) as f64;
            }
            return Ok(black);
        }
    }

    // Black level given by the file or camera table: a repeat pattern of
    // `bl.height x bl.width` positions anchored at the full-image origin.
    let bl = &image.blacklevel;
    let levels = bl.as_vec();
    if levels.is_empty() || bl.width == 0 || bl.height == 0 {
        return Err("no black level".to_string());
    }
    if levels.len() == 1 || bl.width * bl.height == 1 {
        return Ok([levels[0] as f64; 4]);
    }
    if bl.width != 2 || bl.height != 2 || levels.len() != 4 {
        return Err(format!(
            "black level pattern {}x{} ({} values) is not 1x1 or 2x2",
            bl.height,
            bl.width,
            levels.len()
        ));
    }
    for r in 0..2 {
        for c in 0..2 {
            black[color(r, c)] = levels[r * 2 + c] as f64;
        }
    }
    Ok(black)
}

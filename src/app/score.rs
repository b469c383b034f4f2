//! `penumbra score`: how well a 2-D reconstruction (`scene.npy`) matches a displayed picture
//! whose absolute radiometry is unknown (a real measurement's ground truth): the Pearson
//! correlation over every pixel and channel, and the PSNR after a per-channel affine fit
//! (gain and offset by least squares), beside the PSNR of the best constant image.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::error::{Error, Result};
use crate::io::npy;

/// Arguments of `score`.
#[derive(Debug, Clone)]
pub struct ScoreArgs {
    /// The reconstruction: a scene.npy of shape (My, Mx, C), row 0 at the smallest y.
    pub scene: PathBuf,
    /// The displayed picture (PNG, JPEG, ...), or an array of it (.npy or .mat, (H, W) or
    /// (H, W, 3)), resized to the scene grid.
    pub truth: PathBuf,
    /// The .mat variable holding the picture (None: the file's only numeric one).
    pub truth_variable: Option<String>,
    /// True when the picture's row 0 lies at the scene's smallest y (the rig's orientation);
    /// false for the usual image storage, row 0 at the top.
    pub truth_rows_up: bool,
}

/// The figures `score` prints (JSON).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Score {
    /// Pearson correlation of the reconstruction with the picture (all pixels and channels).
    pub correlation: f64,
    /// PSNR of the reconstruction after a per-channel affine fit to the picture, dB (peak 1).
    pub psnr_affine_db: f64,
    /// PSNR of the per-channel mean of the picture (the best constant image), dB.
    pub psnr_constant_db: f64,
}

/// Scores `rec` against `truth`, both (pixels, channels) interleaved channel-last in [0, 1]
/// (truth) and any units (rec).
pub fn score(rec: &[f64], truth: &[f64], channels: usize) -> Score {
    let n = rec.len() as f64;
    let (mr, mt) = (rec.iter().sum::<f64>() / n, truth.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in rec.iter().zip(truth) {
        sxy += (a - mr) * (b - mt);
        sxx += (a - mr) * (a - mr);
        syy += (b - mt) * (b - mt);
    }
    let correlation = if sxx > 0.0 && syy > 0.0 { sxy / (sxx * syy).sqrt() } else { 0.0 };
    let (mut affine, mut constant) = (0.0, 0.0);
    for c in 0..channels {
        let x: Vec<f64> = rec.iter().skip(c).step_by(channels).copied().collect();
        let y: Vec<f64> = truth.iter().skip(c).step_by(channels).copied().collect();
        let m = x.len() as f64;
        let (mx, my) = (x.iter().sum::<f64>() / m, y.iter().sum::<f64>() / m);
        let vxx: f64 = x.iter().map(|a| (a - mx) * (a - mx)).sum();
        let vxy: f64 = x.iter().zip(&y).map(|(a, b)| (a - mx) * (b - my)).sum();
        let gain = if vxx > 0.0 { vxy / vxx } else { 0.0 };
        affine += x.iter().zip(&y).map(|(a, b)| (my + gain * (a - mx) - b).powi(2)).sum::<f64>();
        constant += y.iter().map(|b| (b - my).powi(2)).sum::<f64>();
    }
    let psnr = |sse: f64| 10.0 * (n / sse.max(f64::MIN_POSITIVE)).log10();
    Score { correlation, psnr_affine_db: psnr(affine), psnr_constant_db: psnr(constant) }
}

/// The picture as (My, Mx, 3) values in [0, 1] on the scene grid, row 0 at the smallest y: an
/// image file, or an array file (.npy, .mat: its `variable`) read by [`truth_array`].
pub fn truth_on_grid(path: &Path, variable: Option<&str>, nx: usize, ny: usize, rows_up: bool) -> Result<Vec<f64>> {
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    // The resized picture's values, row 0 at the top as stored.
    let stored: Vec<f64> = if matches!(ext.as_deref(), Some("npy" | "mat")) {
        let small = image::imageops::resize(&truth_array(path, variable)?, nx as u32, ny as u32, image::imageops::FilterType::Triangle);
        small.pixels().flat_map(|p| p.0).map(f64::from).collect()
    } else {
        // The format from the file's bytes, not its name (a PNG named .jpg is common).
        let bad = |e: String| Error::bad_array(path, format!("cannot read the picture: {e}"));
        crate::input::check_regular(path).map_err(|e| Error::io(path, "reading the picture", e))?;
        let reader = image::ImageReader::open(path).map_err(|e| bad(e.to_string()))?.with_guessed_format().map_err(|e| bad(e.to_string()))?;
        let img = reader.decode().map_err(|e| bad(e.to_string()))?;
        let small = image::imageops::resize(&img.to_rgb8(), nx as u32, ny as u32, image::imageops::FilterType::Triangle);
        small.pixels().flat_map(|p| p.0).map(|v| v as f64 / 255.0).collect()
    };
    let mut out = Vec::with_capacity(nx * ny * 3);
    for j in 0..ny {
        let row = if rows_up { j } else { ny - 1 - j };
        out.extend_from_slice(&stored[row * nx * 3..(row + 1) * nx * 3]);
    }
    Ok(out)
}

/// A picture stored as an array, (H, W) (grey) or (H, W, 3), row 0 first as stored, scaled to
/// [0, 1]: uint8 and uint16 arrays as 8- and 16-bit levels; others within [0, 1] as they are,
/// else as 8-bit (at most 255) or 16-bit (at most 65535) levels, else divided by their largest. Negative or non-finite values are refused.
fn truth_array(path: &Path, variable: Option<&str>) -> Result<image::Rgb32FImage> {
    let a = super::arrays::read_array(path, variable)?;
    let (h, w, c) = match a.shape.as_slice() {
        [h, w] => (*h, *w, 1),
        [h, w, c] if *c == 1 || *c == 3 => (*h, *w, *c),
        s => return Err(Error::bad_array(path, format!("the picture has shape {s:?}; expected (H, W) or (H, W, 3)"))),
    };
    if h == 0 || w == 0 || h > u32::MAX as usize || w > u32::MAX as usize {
        return Err(Error::bad_array(path, format!("the picture is {h} x {w}")));
    }
    if a.data.iter().any(|v| !v.is_finite() || *v < 0.0) {
        return Err(Error::bad_array(path, "the picture holds negative, NaN or Inf values"));
    }
    let top = a.data.iter().fold(0.0f64, |m, &v| m.max(v));
    // An 8- or 16-bit integer array's levels by its type (a dark 16-bit picture is still
    // 16-bit); other types by their largest value.
    let scale = match a.dtype.trim_matches(['\'', '"']).trim_start_matches(['<', '>', '|', '=']) {
        "u1" | "uint8" => 255.0,
        "u2" | "uint16" => 65535.0,
        _ if top <= 1.0 => 1.0,
        _ if top <= 255.0 => 255.0,
        _ if top <= 65535.0 => 65535.0,
        _ => top,
    };
    let rgb: Vec<f32> = (0..h * w).flat_map(|p| (0..3).map(move |ch| p * c + ch.min(c - 1))).map(|k| (a.data[k] / scale) as f32).collect();
    Ok(image::Rgb32FImage::from_raw(w as u32, h as u32, rgb).expect("h x w x 3 values"))
}

/// Runs `score`: reads both files, prints and returns the figures.
pub fn run(args: &ScoreArgs) -> Result<Score> {
    let rec = npy::read(&args.scene)?;
    let [ny, nx, c] = match rec.shape.as_slice() {
        [y, x, c] if *c == 3 => [*y, *x, *c],
        s => return Err(Error::bad_array(&args.scene, format!("expected a scene.npy of shape (My, Mx, 3), got {s:?}"))),
    };
    if rec.data.iter().any(|v| !v.is_finite()) {
        return Err(Error::bad_array(&args.scene, "holds NaN or Inf"));
    }
    let truth = truth_on_grid(&args.truth, args.truth_variable.as_deref(), nx, ny, args.truth_rows_up)?;
    let s = score(&rec.data, &truth, c);
    println!("{}", serde_json::to_string(&s).expect("score serialises"));
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn affine_invariant_scores() {
        let truth: Vec<f64> = (0..60).map(|i| ((i * 7) % 11) as f64 / 10.0).collect();
        let rec: Vec<f64> = truth.iter().map(|v| 3.0 * v - 2.0).collect();
        let s = score(&rec, &truth, 3);
        assert!((s.correlation - 1.0).abs() < 1e-12);
        assert!(s.psnr_affine_db > 100.0);
        let flat = score(&vec![1.0; 60], &truth, 3);
        assert_eq!(flat.correlation, 0.0);
        assert!((flat.psnr_affine_db - flat.psnr_constant_db).abs() < 1e-9);
    }

    /// A picture given as an array scores as the same picture in an image file: 8-bit levels
    /// stored as doubles, a .mat variable by name, rows as stored (row 0 at the top).
    #[test]
    fn array_truth_reads_like_the_picture() {
        let dir = std::env::temp_dir().join(format!("penumbra-score-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (w, h) = (6usize, 4usize);
        let level = |x: usize, y: usize, c: usize| ((40 * x + 50 * y + 30 * c) % 256) as u8;
        let png = dir.join("t.png");
        image::RgbImage::from_fn(w as u32, h as u32, |x, y| image::Rgb([0, 1, 2].map(|c| level(x as usize, y as usize, c)))).save(&png).unwrap();
        let npy = dir.join("t.npy");
        let values: Vec<f64> = (0..h).flat_map(|y| (0..w).flat_map(move |x| (0..3).map(move |c| level(x, y, c) as f64))).collect();
        crate::io::npy::write_f64(&npy, &[h, w, 3], &values).unwrap();
        let from_png = truth_on_grid(&png, None, w, h, false).unwrap();
        let from_npy = truth_on_grid(&npy, None, w, h, false).unwrap();
        assert!(from_png.iter().zip(&from_npy).all(|(a, b)| (a - b).abs() < 1e-6), "{from_png:?} {from_npy:?}");
        let column_major: Vec<f64> = (0..3).flat_map(|c| (0..w).flat_map(move |x| (0..h).map(move |y| level(x, y, c) as f64))).collect();
        let mat = dir.join("t.mat");
        std::fs::write(&mat, crate::io::mat::tests::one_double("ground_truth", &[h as i32, w as i32, 3], &column_major)).unwrap();
        assert_eq!(truth_on_grid(&mat, Some("ground_truth"), w, h, false).unwrap(), from_npy);
        crate::io::npy::write_f64(&npy, &[h, w], &vec![-1.0; h * w]).unwrap();
        assert!(truth_on_grid(&npy, None, w, h, false).unwrap_err().to_string().contains("negative"));
        // A dark 16-bit picture (every level under 256) is scaled by its type, not as 8-bit.
        let dark = dir.join("dark.npy");
        let mut bytes = Vec::new();
        {
            use npyz::WriterBuilder;
            let mut wr = npyz::WriteOptions::<u16>::new().default_dtype().shape(&[h as u64, w as u64]).writer(&mut bytes).begin_nd().unwrap();
            wr.extend((0..h * w).map(|i| (i * 10) as u16)).unwrap();
            wr.finish().unwrap();
        }
        std::fs::write(&dark, bytes).unwrap();
        let t = truth_on_grid(&dark, None, w, h, false).unwrap();
        let top = t.iter().fold(0.0f64, |m, &v| m.max(v));
        assert!((top - 230.0 / 65535.0).abs() < 1e-6, "largest level {top}");
        std::fs::remove_dir_all(&dir).ok();
    }
}

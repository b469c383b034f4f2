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
    /// The displayed picture (PNG, JPEG, ...), resized to the scene grid.
    pub truth: PathBuf,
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

/// The picture as (My, Mx, 3) values in [0, 1] on the scene grid, row 0 at the smallest y.
pub fn truth_on_grid(path: &Path, nx: usize, ny: usize, rows_up: bool) -> Result<Vec<f64>> {
    // The format from the file's bytes, not its name (a PNG named .jpg is common).
    let bad = |e: String| Error::bad_array(path, format!("cannot read the picture: {e}"));
    crate::io::input::check_regular(path).map_err(|e| Error::io(path, "reading the picture", e))?;
    let reader = image::ImageReader::open(path).map_err(|e| bad(e.to_string()))?.with_guessed_format().map_err(|e| bad(e.to_string()))?;
    let img = reader.decode().map_err(|e| bad(e.to_string()))?;
    let small = image::imageops::resize(&img.to_rgb8(), nx as u32, ny as u32, image::imageops::FilterType::Triangle);
    let mut out = Vec::with_capacity(nx * ny * 3);
    for j in 0..ny {
        let row = if rows_up { j } else { ny - 1 - j };
        for i in 0..nx {
            out.extend(small.get_pixel(i as u32, row as u32).0.iter().map(|&v| v as f64 / 255.0));
        }
    }
    Ok(out)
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
    let truth = truth_on_grid(&args.truth, nx, ny, args.truth_rows_up)?;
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
}

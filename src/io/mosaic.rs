//! Observations stored finer than the rig's wall grid: a camera's colour filter mosaic (the
//! sensor's values as saved from a RAW file, e.g. a .mat of a Bayer image) binned into one RGB
//! cell per 2 x 2 quad, and blocks of cells averaged (`--cfa`, `--bin`), as a lab downsamples
//! a photo of the wall to the rig's grid. Both act on the array as stored, before its
//! orientation is applied.

use std::path::Path;
use std::str::FromStr;

use super::npy::Array;
use crate::error::{Error, Result};

/// The colour filter array's 2 x 2 pattern, read row by row from the stored array's first cell
/// (`rggb`: row 0 red, green; row 1 green, blue).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cfa {
    /// R G / G B.
    Rggb,
    /// B G / G R.
    Bggr,
    /// G R / B G.
    Grbg,
    /// G B / R G.
    Gbrg,
}

impl FromStr for Cfa {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Cfa, String> {
        match s.to_ascii_lowercase().as_str() {
            "rggb" => Ok(Cfa::Rggb),
            "bggr" => Ok(Cfa::Bggr),
            "grbg" => Ok(Cfa::Grbg),
            "gbrg" => Ok(Cfa::Gbrg),
            _ => Err(format!("expected a 2 x 2 colour filter pattern rggb, bggr, grbg or gbrg, got {s:?}")),
        }
    }
}

impl std::fmt::Display for Cfa {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Cfa::Rggb => "rggb",
            Cfa::Bggr => "bggr",
            Cfa::Grbg => "grbg",
            Cfa::Gbrg => "gbrg",
        })
    }
}

impl Cfa {
    /// (row, column) within the quad of the red cell, the two green ones and the blue one.
    fn cells(self) -> [(usize, usize); 4] {
        match self {
            Cfa::Rggb => [(0, 0), (0, 1), (1, 0), (1, 1)],
            Cfa::Bggr => [(1, 1), (0, 1), (1, 0), (0, 0)],
            Cfa::Grbg => [(0, 1), (0, 0), (1, 1), (1, 0)],
            Cfa::Gbrg => [(1, 0), (0, 0), (1, 1), (0, 1)],
        }
    }
}

/// How the stored cells become wall cells: a mosaic binned into RGB first (`cfa`), then blocks
/// of `bin` x `bin` cells averaged. The default changes nothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Binning {
    /// The stored array is a colour filter mosaic (H, W) of this pattern.
    pub cfa: Option<Cfa>,
    /// Cells averaged per axis (1: none).
    pub bin: usize,
}

impl Default for Binning {
    fn default() -> Binning {
        Binning { cfa: None, bin: 1 }
    }
}

impl Binning {
    /// Whether the array is taken as stored.
    pub fn is_identity(&self) -> bool {
        self.cfa.is_none() && self.bin <= 1
    }

    /// Stored cells per wall cell along each axis.
    pub fn factor(&self) -> usize {
        self.bin.max(1) * if self.cfa.is_some() { 2 } else { 1 }
    }

    /// `a` (shape (H, W) or (H, W, C) after its leading axes of length 1) binned: (H/2, W/2, 3)
    /// from a mosaic, then (H/bin, W/bin, C). An error naming `path` when the shape does not
    /// divide.
    pub fn apply(&self, a: Array, path: &Path) -> Result<Array> {
        if self.is_identity() {
            return Ok(a);
        }
        let mut a = a.drop_leading_singletons();
        if let Some(cfa) = self.cfa {
            a = demosaic_by_binning(&a, cfa, path)?;
        }
        if self.bin > 1 {
            a = block_mean(&a, self.bin, path)?;
        }
        Ok(a)
    }
}

/// One RGB cell per 2 x 2 quad of a mosaic (H, W): red, the mean of the two greens, blue.
fn demosaic_by_binning(a: &Array, cfa: Cfa, path: &Path) -> Result<Array> {
    let (h, w) = match a.shape.as_slice() {
        [h, w] | [h, w, 1] => (*h, *w),
        s => return Err(Error::bad_array(path, format!("observation has shape {s:?}; --cfa {cfa} takes a colour filter mosaic of shape (H, W), one value per sensor cell"))),
    };
    if h % 2 != 0 || w % 2 != 0 || h == 0 || w == 0 {
        return Err(Error::bad_array(path, format!("observation is a {h} x {w} mosaic; --cfa {cfa} needs an even, non-zero number of rows and columns (whole 2 x 2 quads)")));
    }
    let [r, g1, g2, b] = cfa.cells();
    let at = |i: usize, j: usize, (di, dj): (usize, usize)| a.data[(2 * i + di) * w + 2 * j + dj];
    let (ho, wo) = (h / 2, w / 2);
    let mut data = Vec::with_capacity(ho * wo * 3);
    for i in 0..ho {
        for j in 0..wo {
            data.extend([at(i, j, r), 0.5 * (at(i, j, g1) + at(i, j, g2)), at(i, j, b)]);
        }
    }
    Ok(Array { shape: vec![ho, wo, 3], data, dtype: a.dtype.clone() })
}

/// The mean of every `n` x `n` block of cells of an (H, W) or (H, W, C) array.
fn block_mean(a: &Array, n: usize, path: &Path) -> Result<Array> {
    let (h, w, c) = match a.shape.as_slice() {
        [h, w] => (*h, *w, 1),
        [h, w, c] => (*h, *w, *c),
        s => return Err(Error::bad_array(path, format!("observation has shape {s:?}; --bin takes an (H, W) or (H, W, C) array"))),
    };
    if h % n != 0 || w % n != 0 || h == 0 || w == 0 {
        return Err(Error::bad_array(path, format!("observation is {h} x {w} cells, which --bin {n} does not divide into whole blocks (crop it to a multiple of {n} first)")));
    }
    let (ho, wo) = (h / n, w / n);
    let mut data = vec![0.0; ho * wo * c];
    for i in 0..h {
        for j in 0..w {
            let (src, dst) = ((i * w + j) * c, ((i / n) * wo + j / n) * c);
            for ch in 0..c {
                data[dst + ch] += a.data[src + ch];
            }
        }
    }
    let share = 1.0 / (n * n) as f64;
    data.iter_mut().for_each(|v| *v *= share);
    let shape = if a.shape.len() == 2 { vec![ho, wo] } else { vec![ho, wo, c] };
    Ok(Array { shape, data, dtype: a.dtype.clone() })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn array(shape: &[usize], f: impl Fn(usize) -> f64) -> Array {
        let n = shape.iter().product();
        Array { shape: shape.to_vec(), data: (0..n).map(f).collect(), dtype: "double".into() }
    }

    /// Each pattern puts red, green and blue where it says, as a RAW decoder's 2 x 2 binning
    /// does: red = the quad's R cell, green the mean of its two G cells, blue its B cell.
    #[test]
    fn every_pattern_bins_its_quads_into_rgb() {
        // A 2 x 4 mosaic of two quads; quad q has R = 10 + q, G = 20 + q and 30 + q, B = 40 + q.
        for (cfa, layout) in [(Cfa::Rggb, ["RG", "GB"]), (Cfa::Bggr, ["BG", "GR"]), (Cfa::Grbg, ["GR", "BG"]), (Cfa::Gbrg, ["GB", "RG"])] {
            let value = |row: usize, col: usize| {
                let q = (col / 2) as f64;
                let kind = layout[row].as_bytes()[col % 2];
                // The quad's greens in row-major order: the first 20 + q, the second 30 + q.
                let greens_before = (0..2 * row + col % 2).filter(|&p| layout[p / 2].as_bytes()[p % 2] == b'G').count();
                match kind {
                    b'R' => 10.0 + q,
                    b'B' => 40.0 + q,
                    _ => 20.0 + 10.0 * greens_before as f64 + q,
                }
            };
            let a = array(&[2, 4], |k| value(k / 4, k % 4));
            let b = Binning { cfa: Some(cfa), bin: 1 }.apply(a, Path::new("m.mat")).unwrap();
            assert_eq!(b.shape, vec![1, 2, 3], "{cfa}");
            assert_eq!(b.data, vec![10.0, 25.0, 40.0, 11.0, 26.0, 41.0], "{cfa}");
            assert_eq!(cfa.to_string().parse::<Cfa>().unwrap(), cfa);
        }
        assert!("rgb".parse::<Cfa>().unwrap_err().contains("rggb, bggr, grbg or gbrg"));
    }

    /// Blocks are averaged channel by channel after the mosaic is binned; leading singleton axes
    /// are dropped; shapes that do not divide are errors naming the file.
    #[test]
    fn blocks_average_and_bad_shapes_are_refused() {
        // (1, 4, 6, 2): value 100 i + 10 j + c.
        let a = array(&[1, 4, 6, 2], |k| (100 * (k / 12) + 10 * (k / 2 % 6) + k % 2) as f64);
        let b = Binning { cfa: None, bin: 2 }.apply(a, Path::new("o.npy")).unwrap();
        assert_eq!(b.shape, vec![2, 3, 2]);
        // Block (0, 0): i 0-1, j 0-1 -> 100 * 0.5 + 10 * 0.5 + c.
        assert_eq!(&b.data[..2], &[55.0, 56.0]);
        assert_eq!(b.data[(3 + 2) * 2 + 1], 100.0 * 2.5 + 10.0 * 4.5 + 1.0);
        // A 4 x 4 RGGB mosaic binned, then 2 x 2 blocks: one RGB cell, each the mean of its colour.
        let m = array(&[4, 4], |k| k as f64);
        let one = Binning { cfa: Some(Cfa::Rggb), bin: 2 }.apply(m.clone(), Path::new("m.mat")).unwrap();
        assert_eq!(one.shape, vec![1, 1, 3]);
        assert_eq!(one.data, vec![(0.0 + 2.0 + 8.0 + 10.0) / 4.0, (1.0 + 3.0 + 9.0 + 11.0 + 4.0 + 6.0 + 12.0 + 14.0) / 8.0, (5.0 + 7.0 + 13.0 + 15.0) / 4.0]);
        assert_eq!(Binning { cfa: Some(Cfa::Rggb), bin: 2 }.factor(), 4);
        let e = Binning { cfa: None, bin: 3 }.apply(m.clone(), Path::new("m.mat")).unwrap_err().to_string();
        assert_eq!(e, "m.mat: observation is 4 x 4 cells, which --bin 3 does not divide into whole blocks (crop it to a multiple of 3 first)");
        let e = Binning { cfa: Some(Cfa::Gbrg), bin: 1 }.apply(array(&[3, 4], |k| k as f64), Path::new("m.mat")).unwrap_err().to_string();
        assert!(e.starts_with("m.mat: observation is a 3 x 4 mosaic; --cfa gbrg needs an even"), "{e}");
        let e = Binning { cfa: Some(Cfa::Rggb), bin: 1 }.apply(array(&[2, 2, 3], |k| k as f64), Path::new("m.mat")).unwrap_err().to_string();
        assert!(e.contains("--cfa rggb takes a colour filter mosaic of shape (H, W)"), "{e}");
        assert_eq!(Binning::default().apply(m.clone(), Path::new("m.mat")).unwrap().data, m.data);
    }
}

//! The wall as the camera sees it: a plane-to-plane homography fitted to the wall's four corners,
//! and area-averaging resampling between camera pixels and the wall grid (both ways: rectifying a
//! photo to the wall grid, and rendering a wall image into a simulated photo).
//!
//! Camera pixel (i, j) covers [i, i+1) x [j, j+1) in frame-file pixel coordinates (x right, y down);
//! an image binned by `s` (a RAW frame's 2 x 2 Bayer binning: s = 2) has pixel (i, j) covering
//! [s i, s (i+1)) x [s j, s (j+1)). Each pixel is split into `q x q` sub-pixels whose centres are
//! mapped to the wall; a sub-pixel belongs to the wall cell it lands in. Rectified cell value =
//! the mean over its valid sub-pixels, i.e. the area-weighted average of the photo over the cell's
//! footprint (exact up to the sub-pixel quantisation).

use crate::rig::Grid;

/// A 3 x 3 projective map, row-major, `h[8] = 1`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Homography {
    /// The matrix, row-major.
    pub h: [f64; 9],
}

/// Wall corners (u, v) in rig units in the manifest's order: (u_min, v_min), (u_max, v_min),
/// (u_max, v_max), (u_min, v_max).
pub fn wall_corner_coords(wall: &Grid) -> [[f64; 2]; 4] {
    let (u0, v0) = (wall.x0 - wall.dx / 2.0, wall.y0 - wall.dy / 2.0);
    let (u1, v1) = (u0 + wall.nx as f64 * wall.dx, v0 + wall.ny as f64 * wall.dy);
    [[u0, v0], [u1, v0], [u1, v1], [u0, v1]]
}

/// Solves the n x n system `a x = b` by Gaussian elimination with partial pivoting.
fn solve_dense<const N: usize>(mut a: [[f64; N]; N], mut b: [f64; N]) -> Option<[f64; N]> {
    for col in 0..N {
        let piv = (col..N).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[piv][col].abs() < 1e-12 {
            return None;
        }
        a.swap(col, piv);
        b.swap(col, piv);
        let (pivot_row, pivot_b) = (a[col], b[col]);
        for r in col + 1..N {
            let f = a[r][col] / pivot_row[col];
            for (x, p) in a[r][col..].iter_mut().zip(&pivot_row[col..]) {
                *x -= f * p;
            }
            b[r] -= f * pivot_b;
        }
    }
    let mut x = [0.0; N];
    for r in (0..N).rev() {
        let s: f64 = (r + 1..N).map(|c| a[r][c] * x[c]).sum();
        x[r] = (b[r] - s) / a[r][r];
    }
    Some(x)
}

impl Homography {
    /// The homography mapping each `src` point to its `dst` point (4 correspondences).
    pub fn from_points(src: &[[f64; 2]; 4], dst: &[[f64; 2]; 4]) -> Option<Homography> {
        let mut a = [[0.0; 8]; 8];
        let mut b = [0.0; 8];
        for k in 0..4 {
            let ([u, v], [x, y]) = (src[k], dst[k]);
            a[2 * k] = [u, v, 1.0, 0.0, 0.0, 0.0, -u * x, -v * x];
            b[2 * k] = x;
            a[2 * k + 1] = [0.0, 0.0, 0.0, u, v, 1.0, -u * y, -v * y];
            b[2 * k + 1] = y;
        }
        let s = solve_dense(a, b)?;
        let h = [s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], 1.0];
        h.iter().all(|v| v.is_finite()).then_some(Homography { h })
    }

    /// The homography from wall coordinates (rig units) to camera pixels, after checking that the
    /// corners form a convex, non-degenerate quadrilateral in the documented order.
    pub fn from_wall_corners(wall: &Grid, corners: &[[f64; 2]; 4]) -> Result<Homography, String> {
        let mut sign = 0.0;
        for k in 0..4 {
            let (a, b, c) = (corners[k], corners[(k + 1) % 4], corners[(k + 2) % 4]);
            let cross = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0]);
            if cross.abs() < 1e-6 || (sign != 0.0 && cross.signum() != sign) {
                return Err("the four corners must form a convex quadrilateral, listed (u_min, v_min), (u_max, v_min), (u_max, v_max), (u_min, v_max)".into());
            }
            sign = cross.signum();
        }
        Homography::from_points(&wall_corner_coords(wall), corners).ok_or_else(|| "the corners do not define a homography".to_string())
    }

    /// Maps a point.
    pub fn apply(&self, p: [f64; 2]) -> [f64; 2] {
        let h = &self.h;
        let w = h[6] * p[0] + h[7] * p[1] + h[8];
        [(h[0] * p[0] + h[1] * p[1] + h[2]) / w, (h[3] * p[0] + h[4] * p[1] + h[5]) / w]
    }

    /// The inverse map.
    pub fn inverse(&self) -> Homography {
        let m = &self.h;
        let c = [
            m[4] * m[8] - m[5] * m[7],
            m[2] * m[7] - m[1] * m[8],
            m[1] * m[5] - m[2] * m[4],
            m[5] * m[6] - m[3] * m[8],
            m[0] * m[8] - m[2] * m[6],
            m[2] * m[3] - m[0] * m[5],
            m[3] * m[7] - m[4] * m[6],
            m[1] * m[6] - m[0] * m[7],
            m[0] * m[4] - m[1] * m[3],
        ];
        let s = c[8];
        Homography { h: c.map(|v| v / s) }
    }

    /// Area scale |det J| of the map at `p` (camera pixels^2 per rig unit^2, for wall-to-camera).
    pub fn area_scale(&self, p: [f64; 2]) -> f64 {
        let e = 1e-4;
        let (a, bx, by) = (self.apply(p), self.apply([p[0] + e, p[1]]), self.apply([p[0], p[1] + e]));
        (((bx[0] - a[0]) * (by[1] - a[1]) - (bx[1] - a[1]) * (by[0] - a[0])) / (e * e)).abs()
    }
}

/// Sub-pixels per pixel axis.
pub const SUBPIXELS: usize = 4;

/// The fixed pixel-to-wall-cell coverage of one camera geometry, reused for every frame.
#[derive(Debug, Clone)]
pub struct Resampler {
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
    /// The wall grid.
    pub wall: Grid,
    /// CSR offsets into `entries` per pixel.
    offsets: Vec<usize>,
    /// (wall cell, sub-pixels of this pixel in it).
    entries: Vec<(u32, u16)>,
    /// Expected footprint of each wall cell, in sub-pixels (from the homography's area scale).
    footprint: Vec<f64>,
    /// Pixels inside an ignore rectangle, or only partly on the wall (they mix in the room).
    ignored: Vec<bool>,
}

impl Resampler {
    /// Builds the coverage of a `width` x `height` image binned by `scale`, for the wall-to-camera
    /// homography `h`, with `ignore` rectangles [x0, y0, x1, y1] in frame-file pixels.
    pub fn new(h: &Homography, width: usize, height: usize, scale: f64, wall: &Grid, ignore: &[[f64; 4]]) -> Resampler {
        let inv = h.inverse();
        let [u0, v0] = wall_corner_coords(wall)[0];
        let q = SUBPIXELS;
        let mut offsets = Vec::with_capacity(width * height + 1);
        let mut entries = Vec::new();
        let mut ignored = Vec::with_capacity(width * height);
        offsets.push(0);
        for j in 0..height {
            for i in 0..width {
                let start = entries.len();
                for b in 0..q {
                    for a in 0..q {
                        let p = [(i as f64 + (a as f64 + 0.5) / q as f64) * scale, (j as f64 + (b as f64 + 0.5) / q as f64) * scale];
                        let [u, v] = inv.apply(p);
                        let (cu, cv) = ((u - u0) / wall.dx, (v - v0) / wall.dy);
                        if !(cu >= 0.0 && cv >= 0.0 && cu < wall.nx as f64 && cv < wall.ny as f64) {
                            continue;
                        }
                        let cell = (cv as usize * wall.nx + cu as usize) as u32;
                        match entries[start..].iter_mut().find(|(c, _)| *c == cell) {
                            Some((_, n)) => *n += 1,
                            None => entries.push((cell, 1u16)),
                        }
                    }
                }
                offsets.push(entries.len());
                let (cx, cy) = ((i as f64 + 0.5) * scale, (j as f64 + 0.5) * scale);
                let on_wall: usize = entries[start..].iter().map(|(_, k)| *k as usize).sum();
                ignored.push(on_wall < q * q || ignore.iter().any(|r| cx >= r[0] && cx < r[2] && cy >= r[1] && cy < r[3]));
            }
        }
        let per_px = (q * q) as f64 / (scale * scale);
        let footprint = (0..wall.len()).map(|n| h.area_scale(wall.center(n % wall.nx, n / wall.nx)) * wall.dx * wall.dy * per_px).collect();
        Resampler { width, height, wall: *wall, offsets, entries, footprint, ignored }
    }

    /// True for pixels that rectification skips: inside an ignore rectangle or not wholly on the
    /// wall (a pixel across the wall's edge also sees the room).
    pub fn is_ignored(&self, pixel: usize) -> bool {
        self.ignored[pixel]
    }

    /// Area-averages an image (`pixels[j * width + i]`, RGB) onto the wall grid, using only pixels
    /// with `valid[p]`, wholly on the wall and outside the ignore region. Returns the wall image and, per wall cell,
    /// whether at least half its footprint had valid pixels (invalid cells hold 0).
    pub fn rectify(&self, pixels: &[[f64; 3]], valid: &[bool]) -> (Vec<[f64; 3]>, Vec<bool>) {
        let n = self.wall.len();
        let (mut sum, mut weight) = (vec![[0.0; 3]; n], vec![0.0; n]);
        for p in 0..self.width * self.height {
            if !valid[p] || self.ignored[p] {
                continue;
            }
            for &(cell, k) in &self.entries[self.offsets[p]..self.offsets[p + 1]] {
                let (c, k) = (cell as usize, k as f64);
                weight[c] += k;
                for ch in 0..3 {
                    sum[c][ch] += k * pixels[p][ch];
                }
            }
        }
        let ok: Vec<bool> = (0..n).map(|c| weight[c] > 0.0 && weight[c] >= 0.5 * self.footprint[c]).collect();
        let out = (0..n).map(|c| if ok[c] { sum[c].map(|s| s / weight[c]) } else { [0.0; 3] }).collect();
        (out, ok)
    }

    /// Renders a wall image (`wall_rgb[n]`, constant over each cell) into camera pixels by area
    /// averaging; the part of a pixel off the wall sees `off_wall`.
    pub fn render(&self, wall_rgb: &[[f64; 3]], off_wall: [f64; 3]) -> Vec<[f64; 3]> {
        let total = (SUBPIXELS * SUBPIXELS) as f64;
        (0..self.width * self.height)
            .map(|p| {
                let mut acc = [0.0; 3];
                let mut covered = 0.0;
                for &(cell, k) in &self.entries[self.offsets[p]..self.offsets[p + 1]] {
                    covered += k as f64;
                    for ch in 0..3 {
                        acc[ch] += k as f64 * wall_rgb[cell as usize][ch];
                    }
                }
                std::array::from_fn(|ch| (acc[ch] + (total - covered) * off_wall[ch]) / total)
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wall() -> Grid {
        Grid { nx: 12, ny: 8, dx: 1.0, dy: 1.0, x0: -5.5, y0: -3.5 }
    }

    #[test]
    fn corners_map_exactly_and_inverse_undoes() {
        let corners = [[20.0, 90.0], [110.0, 85.0], [100.0, 12.0], [15.0, 18.0]];
        let h = Homography::from_wall_corners(&wall(), &corners).unwrap();
        for (w, c) in wall_corner_coords(&wall()).iter().zip(&corners) {
            let p = h.apply(*w);
            assert!((p[0] - c[0]).abs() < 1e-9 && (p[1] - c[1]).abs() < 1e-9, "{p:?} vs {c:?}");
            let back = h.inverse().apply(p);
            assert!((back[0] - w[0]).abs() < 1e-9 && (back[1] - w[1]).abs() < 1e-9);
        }
        // A crossed (non-convex) order is refused.
        let crossed = [corners[0], corners[2], corners[1], corners[3]];
        assert!(Homography::from_wall_corners(&wall(), &crossed).is_err());
    }

    #[test]
    fn render_then_rectify_recovers_a_smooth_wall_and_respects_masks() {
        let corners = [[14.0, 92.0], [118.0, 84.0], [110.0, 10.0], [10.0, 20.0]];
        let h = Homography::from_wall_corners(&wall(), &corners).unwrap();
        let r = Resampler::new(&h, 128, 100, 1.0, &wall(), &[[0.0, 0.0, 40.0, 40.0]]);
        let img: Vec<[f64; 3]> = (0..wall().len()).map(|n| [n as f64, 1.0, 2.0]).collect();
        let photo = r.render(&img, [0.0; 3]);
        let valid = vec![true; photo.len()];
        let (back, ok) = r.rectify(&photo, &valid);
        // Cells away from the ignore rectangle (top-left of the image = u_min, v_max) are valid
        // and close to their value (only sub-pixel mixing at cell edges).
        let good = (0..wall().len()).filter(|&n| ok[n]).count();
        assert!(good >= wall().len() - 12 && good < wall().len(), "{good} valid cells");
        for n in (0..wall().len()).filter(|&n| ok[n]) {
            assert!((back[n][1] - 1.0).abs() < 1e-9, "uniform channel changed at {n}: {}", back[n][1]);
            assert!((back[n][0] - n as f64).abs() < 0.25 * wall().nx as f64, "cell {n}: {}", back[n][0]);
        }
        // The top-left wall cell (u_min, v_max) lies in the ignored rectangle.
        assert!(!ok[(wall().ny - 1) * wall().nx]);
    }
}

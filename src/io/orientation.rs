//! How an observation's stored rows and columns lie on the rig's wall grid. The rig's grid has
//! row 0 at the wall's smallest y and column 0 at its smallest x; cameras and image files store
//! row 0 at the top. A photo passed the wrong way round still solves, into a wrong picture, so
//! the orientation is explicit (`--orientation`) and the reconstruction checks the flips.

use std::str::FromStr;

use crate::rig::Grid;

/// The map from a stored (row, column) array to the rig's wall grid (row j = y, column i = x).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Orientation {
    /// Rows and columns are swapped first (the stored array is Nu x Nv).
    pub transposed: bool,
    /// Row 0 is at the top of the wall (largest y), as images store it.
    pub top_down: bool,
    /// Columns run from the largest x to the smallest (a mirrored photo).
    pub mirrored: bool,
}

impl FromStr for Orientation {
    type Err = String;

    /// "rig" or "image", optionally followed by "-transposed" and/or "-mirrored".
    fn from_str(s: &str) -> Result<Orientation, String> {
        let mut parts = s.split('-');
        let top_down = match parts.next() {
            Some("rig") => false,
            Some("image") => true,
            _ => return Err(format!("expected \"rig\" or \"image\", optionally followed by -transposed and/or -mirrored, got {s:?}")),
        };
        let mut o = Orientation { top_down, ..Orientation::default() };
        for p in parts {
            match p {
                "transposed" if !o.transposed => o.transposed = true,
                "mirrored" if !o.mirrored => o.mirrored = true,
                _ => return Err(format!("unknown or repeated part {p:?} in {s:?} (expected -transposed, -mirrored)")),
            }
        }
        Ok(o)
    }
}

impl std::fmt::Display for Orientation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}{}{}", if self.top_down { "image" } else { "rig" }, if self.transposed { "-transposed" } else { "" }, if self.mirrored { "-mirrored" } else { "" })
    }
}

impl Orientation {
    /// The eight orientations (rig first).
    pub fn all() -> Vec<Orientation> {
        (0..8).map(|b| Orientation { top_down: b & 1 != 0, mirrored: b & 2 != 0, transposed: b & 4 != 0 }).collect()
    }

    /// The grid of the array as stored: the wall's, rows and columns swapped when transposed.
    pub fn stored_grid(&self, wall: &Grid) -> Grid {
        if self.transposed { Grid { nx: wall.ny, ny: wall.nx, dx: wall.dy, dy: wall.dx, x0: wall.y0, y0: wall.x0 } } else { *wall }
    }

    /// The stored index (row-major on `stored_grid`) of rig wall cell (column i, row j).
    pub fn stored_index(&self, wall: &Grid, i: usize, j: usize) -> usize {
        let i = if self.mirrored { wall.nx - 1 - i } else { i };
        let j = if self.top_down { wall.ny - 1 - j } else { j };
        if self.transposed { i * wall.ny + j } else { j * wall.nx + i }
    }

    /// One channel stored in this orientation, on the rig's wall grid (wall-major).
    pub fn to_rig(&self, wall: &Grid, stored: &[f64]) -> Vec<f64> {
        (0..wall.len()).map(|n| stored[self.stored_index(wall, n % wall.nx, n / wall.nx)]).collect()
    }

    /// One channel on the rig's wall grid as this orientation would have stored it (the
    /// inverse of `to_rig`).
    pub fn from_rig(&self, wall: &Grid, rig: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; rig.len()];
        for n in 0..wall.len() {
            out[self.stored_index(wall, n % wall.nx, n / wall.nx)] = rig[n];
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::PlaneSpec;

    #[test]
    fn orientations_parse_and_map_cells() {
        let wall = Grid::from_spec(&PlaneSpec { width: 3.0, height: 2.0, center: [0.0, 0.0], cells: [3, 2] });
        // Stored as an image (row 0 at the top): [[a b c], [d e f]]; the rig's row 0 is d e f.
        let stored = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let image: Orientation = "image".parse().unwrap();
        assert_eq!(image.to_rig(&wall, &stored), vec![4.0, 5.0, 6.0, 1.0, 2.0, 3.0]);
        let t: Orientation = "rig-transposed".parse().unwrap();
        assert_eq!((t.stored_grid(&wall).nx, t.stored_grid(&wall).ny), (2, 3));
        // Stored transposed (3 rows x 2 columns): stored[i][j] is rig (i, j).
        assert_eq!(t.to_rig(&wall, &stored), vec![1.0, 3.0, 5.0, 2.0, 4.0, 6.0]);
        let m: Orientation = "image-mirrored".parse().unwrap();
        assert_eq!(m.to_rig(&wall, &stored), vec![6.0, 5.0, 4.0, 3.0, 2.0, 1.0]);
        for o in Orientation::all() {
            assert_eq!(o.from_rig(&wall, &o.to_rig(&wall, &stored)), stored.to_vec(), "{o}");
            assert_eq!(o.to_string().parse::<Orientation>().unwrap(), o);
        }
        assert!("top".parse::<Orientation>().is_err());
        assert!("rig-mirrored-mirrored".parse::<Orientation>().is_err());
    }
}

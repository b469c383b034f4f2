//! The wall's nuisance background: light that reaches the wall without passing the scene plane
//! (ambient light, a camera offset, stray light) and smooth misfit of the transfer (an emitter
//! profile, vignetting) that the shadows cannot explain. Modelled per colour channel as a
//! polynomial of low total degree in the wall's normalised coordinates (-1 at the first cell
//! column's edge, +1 at the last), estimated jointly with the scene as unpenalised columns of B:
//! an unknown offset is only separable from an evenly lit scene through the shadows, so it is
//! estimated, never subtracted.

use faer::Mat;

use crate::rig::Grid;

/// Highest total degree the background may take.
pub const MAX_ORDER: usize = 3;

/// Number of polynomial columns of total degree at most `order`: (order + 1)(order + 2) / 2.
pub fn count(order: usize) -> usize {
    (order + 1) * (order + 2) / 2
}

/// The exponents (i, j) of u^i v^j of each column, by total degree then by the power of v.
pub fn exponents(order: usize) -> Vec<(usize, usize)> {
    (0..=order).flat_map(|d| (0..=d).map(move |j| (d - j, j))).collect()
}

/// Normalised coordinate of cell index `i` of `n`: cell centres spread over (-1, 1).
fn normalised(i: usize, n: usize) -> f64 {
    2.0 * (i as f64 + 0.5) / n as f64 - 1.0
}

/// The N x count(order) matrix of background columns on the wall grid (wall-major rows:
/// n = j * Nu + i).
pub fn columns(wall: &Grid, order: usize) -> Mat<f64> {
    let ex = exponents(order);
    Mat::from_fn(wall.len(), ex.len(), |n, c| {
        let (u, v) = (normalised(n % wall.nx, wall.nx), normalised(n / wall.nx, wall.ny));
        u.powi(ex[c].0 as i32) * v.powi(ex[c].1 as i32)
    })
}

/// The background image of one channel from its coefficients (observation units).
pub fn image(wall: &Grid, coefficients: &[f64]) -> Vec<f64> {
    let order = (0..=MAX_ORDER).find(|&o| count(o) == coefficients.len()).unwrap_or(0);
    let cols = columns(wall, order);
    (0..wall.len()).map(|n| (0..coefficients.len()).map(|c| cols[(n, c)] * coefficients[c]).sum()).collect()
}

/// The user's choice of wall background (`--background`): a polynomial per channel estimated
/// jointly with the scene (ambient light, offsets, smooth misfit).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BackgroundChoice {
    /// Where block cross-validation chooses the noise level, it also chooses among no
    /// background and degrees 0 to 3; no background elsewhere.
    Auto,
    /// No background.
    None,
    /// A polynomial of this total degree (0 = a constant per channel).
    Degree(usize),
}

impl BackgroundChoice {
    /// The background models this choice compares (None: no background; Some(d): degree d).
    pub fn candidates(self) -> Vec<Option<usize>> {
        match self {
            BackgroundChoice::Auto => AUTO_BACKGROUNDS.to_vec(),
            BackgroundChoice::None => vec![None],
            BackgroundChoice::Degree(d) => vec![Some(d)],
        }
    }
}

/// The background models block cross-validation compares under `BackgroundChoice::Auto`: none,
/// and total degrees 0 to 3.
pub const AUTO_BACKGROUNDS: [Option<usize>; 5] = [None, Some(0), Some(1), Some(2), Some(3)];

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::{Grid, PlaneSpec};

    #[test]
    fn columns_are_the_low_order_monomials() {
        let wall = Grid::from_spec(&PlaneSpec { width: 4.0, height: 2.0, center: [0.0, 0.0], cells: [4, 2] });
        assert_eq!(count(0), 1);
        assert_eq!(count(3), 10);
        assert_eq!(exponents(2), vec![(0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2)]);
        let c = columns(&wall, 1);
        // Cell (column 3, row 1): u = 0.75, v = 0.5.
        let n = wall.nx + 3;
        assert_eq!([c[(n, 0)], c[(n, 1)], c[(n, 2)]], [1.0, 0.75, 0.5]);
        let img = image(&wall, &[1.0, 2.0, -1.0]);
        assert!((img[n] - (1.0 + 1.5 - 0.5)).abs() < 1e-12);
    }
}

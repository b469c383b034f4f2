//! The wall cut into blocks for cross-validation: BLOCKS x BLOCKS rectangles dealt to FOLDS
//! folds so that neighbouring blocks fall in different folds (`crossval` leaves each fold out;
//! `normal` accumulates each fold's normal equations beside the whole system's).

use crate::rig::Grid;

/// Blocks per wall axis.
pub const BLOCKS: usize = 6;
/// Folds the blocks are dealt to.
pub const FOLDS: usize = 9;

/// The assignment of wall cells to cross-validation folds.
#[derive(Debug, Clone)]
pub struct WallFolds {
    /// Fold of every wall cell (wall-major, n = j * Nu + i).
    pub fold_of: Vec<usize>,
    /// Number of folds that hold cells.
    pub folds: usize,
    /// Blocks along [u, v].
    pub blocks: [usize; 2],
}

impl WallFolds {
    /// The folds of a wall grid: BLOCKS x BLOCKS blocks (at most one per cell along an axis),
    /// block (bi, bj) in fold (bi + 3 bj) mod FOLDS, so that blocks side by side or one above
    /// the other are in different folds. None when fewer than 3 folds would hold cells.
    pub fn new(wall: &Grid) -> Option<WallFolds> {
        let (bu, bv) = (BLOCKS.min(wall.nx), BLOCKS.min(wall.ny));
        let fold_of: Vec<usize> = (0..wall.len())
            .map(|n| {
                let (bi, bj) = ((n % wall.nx) * bu / wall.nx, (n / wall.nx) * bv / wall.ny);
                (bi + 3 * bj) % FOLDS
            })
            .collect();
        let mut used = [false; FOLDS];
        fold_of.iter().for_each(|&f| used[f] = true);
        let folds = used.iter().filter(|&&u| u).count();
        if folds < 3 {
            return None;
        }
        // Renumber the folds that hold cells 0..folds.
        let mut index = [0usize; FOLDS];
        let mut next = 0;
        for f in 0..FOLDS {
            if used[f] {
                index[f] = next;
                next += 1;
            }
        }
        Some(WallFolds { fold_of: fold_of.into_iter().map(|f| index[f]).collect(), folds, blocks: [bu, bv] })
    }

    /// The wall cells of every fold, in wall order.
    pub fn rows(&self) -> Vec<Vec<usize>> {
        let mut rows = vec![Vec::new(); self.folds];
        for (n, &f) in self.fold_of.iter().enumerate() {
            rows[f].push(n);
        }
        rows
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::PlaneSpec;

    #[test]
    fn folds_deal_neighbouring_blocks_apart() {
        let wall = Grid::from_spec(&PlaneSpec { width: 1.0, height: 1.0, center: [0.0, 0.0], cells: [24, 18] });
        let f = WallFolds::new(&wall).unwrap();
        assert_eq!((f.folds, f.blocks), (9, [6, 6]));
        let rows = f.rows();
        assert!(rows.iter().all(|r| r.len() == 24 * 18 / 9), "{:?}", rows.iter().map(Vec::len).collect::<Vec<_>>());
        // Blocks are 4 x 3 cells; the cell right of a block edge and the one above are in other folds.
        let at = |i: usize, j: usize| f.fold_of[j * 24 + i];
        assert_eq!(at(0, 0), at(3, 2));
        assert_ne!(at(3, 0), at(4, 0));
        assert_ne!(at(0, 2), at(0, 3));
        // A one-row wall has 6 blocks, 6 folds; a 2 x 1 wall too few.
        let strip = Grid::from_spec(&PlaneSpec { width: 1.0, height: 1.0, center: [0.0, 0.0], cells: [60, 1] });
        assert_eq!(WallFolds::new(&strip).unwrap().folds, 6);
        let tiny = Grid::from_spec(&PlaneSpec { width: 1.0, height: 1.0, center: [0.0, 0.0], cells: [2, 1] });
        assert!(WallFolds::new(&tiny).is_none());
    }
}

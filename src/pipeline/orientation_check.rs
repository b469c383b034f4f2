//! The check that the observation lies on the wall the right way round. A photo passed flipped
//! or transposed still solves, into a wrong picture (on a real photo: correlation -0.32 instead
//! of 0.85), but its shadows fit the transfer worse: the MAP objective at the chosen level,
//! |y - B g|^2 + lambda |g|^2, is compared with that of the observation flipped top to bottom,
//! left to right, both, and (on a square wall) transposed. Their B^T y comes from the pass over
//! the rows of B that forms the normal equations; the comparison costs one factorisation.

use faer::Mat;

use crate::basis::reduction::SceneSpan;
use crate::io::orientation::Orientation;
use crate::rig::Grid;
use crate::solve::{self, background, Normal, Solution};

/// A flip must lower the objective below this fraction of the given orientation's to be
/// reported (measured on a real photo: the flipped rows' held-out error was 5x the right one's).
pub const CLEARLY_BETTER: f64 = 0.8;

/// What the rearrangement `o` of the rig-grid data does, in words.
fn described(o: &Orientation) -> String {
    let mut parts = Vec::new();
    if o.transposed {
        parts.push("rows and columns swapped");
    }
    if o.top_down {
        parts.push("rows reversed");
    }
    if o.mirrored {
        parts.push("columns reversed");
    }
    parts.join(", ")
}

/// The observation rearranged every other way the wall allows (flipped either way or both, and
/// on a square wall transposed), with B^T y and y^T y of each: what `warning` compares. B^T y is
/// formed in the same pass over the rows of B as the normal equations (`systems::dense_system`).
pub struct Alternatives {
    /// The rearrangements, in the order of `bty`'s column groups.
    orientations: Vec<Orientation>,
    /// B^T y of every rearrangement and channel ((K + E) x (A C), rearrangement-major).
    pub bty: Mat<f64>,
    /// y^T y of every rearrangement and channel, in `bty`'s order.
    pub yty: Vec<f64>,
}

/// The rearrangements of `observation` (rig-grid data, one vector per channel) to compare, and
/// the rearranged channels (rearrangement-major) whose B^T y `Alternatives` needs.
pub fn rearranged(wall: &Grid, observation: &[Vec<f64>]) -> (Vec<Orientation>, Vec<Vec<f64>>) {
    let orientations: Vec<Orientation> = Orientation::all().into_iter().filter(|o| *o != Orientation::default() && (!o.transposed || wall.nx == wall.ny)).collect();
    let moved = orientations.iter().flat_map(|o| observation.iter().map(|y| o.to_rig(wall, y))).collect();
    (orientations, moved)
}

impl Alternatives {
    /// The rearrangements with their B^T y and y^T y.
    pub fn new(orientations: Vec<Orientation>, bty: Mat<f64>, yty: Vec<f64>) -> Alternatives {
        Alternatives { orientations, bty, yty }
    }
}

/// A warning when some rearrangement of the observation fits the transfer clearly better than
/// the given one, at the solution's level and background; None otherwise (or when the
/// comparison cannot be made).
/// `normal` is formed in the 2-D `span` where one is given (`solve::System::reduction`), with
/// the largest background candidate's columns, as `alternatives` is.
pub fn warning(normal: &Normal, span: Option<&SceneSpan>, variances: &[f64], solution: &Solution, alternatives: &Alternatives) -> Option<String> {
    let (variances, tau_columns) = solve::unknowns_of(span, variances);
    let k = variances.len();
    let cols = k + solution.background_order.map_or(0, background::count);
    let lambda = solution.lambda_relative;
    // The given observation's channels and then every rearrangement's, from one factorisation.
    let c = normal.bty.ncols();
    let bty = Mat::from_fn(cols, c + alternatives.bty.ncols(), |i, j| if j < c { normal.bty[(i, j)] } else { alternatives.bty[(i, j - c)] });
    let yty: Vec<f64> = normal.yty.iter().chain(&alternatives.yty).copied().collect();
    let misfits = solve::misfits_at(normal, cols, &variances, tau_columns, lambda, &bty, &yty)?;
    let (given, alt) = misfits.split_at(c);
    let given: f64 = given.iter().sum();
    let (best, ratio) = alternatives.orientations.iter().enumerate().map(|(a, o)| (o, alt[a * c..(a + 1) * c].iter().sum::<f64>() / given)).min_by(|a, b| a.1.total_cmp(&b.1))?;
    (ratio < CLEARLY_BETTER).then(|| format!(
        "the observation fits the rig clearly better with its {} (misfit {:.2} of the given orientation's): check --orientation (row 0 at the top is \"image\")",
        described(best), ratio
    ))
}

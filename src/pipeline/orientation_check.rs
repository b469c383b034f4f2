//! The check that the observation lies on the wall the right way round. A photo passed flipped
//! or transposed still solves, into a wrong picture (on a real photo: correlation -0.32 instead
//! of 0.85), but its shadows fit the transfer worse: the MAP objective at the chosen level,
//! |y - B g|^2 + lambda |g|^2, is compared with that of the observation flipped top to bottom,
//! left to right, both, and (on a square wall) transposed. One more pass over the rows of B
//! (no B^T B) and one factorisation.

use faer::Mat;

use crate::basis::reduction::SceneSpan;
use crate::basis::Operator;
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

/// A warning when some rearrangement of the observation fits the transfer clearly better than
/// the given one, at the solution's level and background; None otherwise (or when the
/// comparison cannot be made).
/// `normal` is formed in the 2-D `span` where one is given (`solve::System::reduction`).
pub fn warning(op: &Operator<'_>, normal: &Normal, span: Option<&SceneSpan>, wall: &Grid, observation: &[Vec<f64>], variances: &[f64], solution: &Solution) -> Option<String> {
    let (variances, tau_columns) = solve::unknowns_of(span, variances);
    let k = variances.len();
    let order = solution.background_order;
    let cols = k + order.map_or(0, background::count);
    let nuisance = order.map(|o| background::columns(wall, o));
    let alternatives: Vec<Orientation> = Orientation::all().into_iter().filter(|o| *o != Orientation::default() && (!o.transposed || wall.nx == wall.ny)).collect();
    let moved: Vec<Vec<f64>> = alternatives.iter().flat_map(|o| observation.iter().map(|y| o.to_rig(wall, y))).collect();
    let bty = solve::adjoint_with(op, &moved, nuisance.as_ref(), span);
    let yty = solve::squared_norms(&moved);
    let lambda = solution.lambda_relative;
    let alt = solve::misfits_at(normal, cols, &variances, tau_columns, lambda, &bty, &yty)?;
    let given = solve::misfits_at(normal, cols, &variances, tau_columns, lambda, &Mat::from_fn(cols, normal.bty.ncols(), |i, c| normal.bty[(i, c)]), &normal.yty)?;
    let given: f64 = given.iter().sum();
    let c = observation.len();
    let (best, ratio) = alternatives.iter().enumerate().map(|(a, o)| (o, alt[a * c..(a + 1) * c].iter().sum::<f64>() / given)).min_by(|a, b| a.1.total_cmp(&b.1))?;
    (ratio < CLEARLY_BETTER).then(|| format!(
        "the observation fits the rig clearly better with its {} (misfit {:.2} of the given orientation's): check --orientation (row 0 at the top is \"image\")",
        described(best), ratio
    ))
}

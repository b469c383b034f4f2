//! Scan conversion of a shadow onto the wall grid: the wall cells whose centres lie inside a
//! convex polygon of the wall plane (a triangle's or a planar convex facet's vertices centrally
//! projected from a scene point). A point-in-polygon test at the cell centre decides every cell
//! exactly; the row runs between bounds only save testing cells that are plainly inside. Both
//! loops run several rows or centres side by side, compiled for AVX2 where the processor has it
//! (the same operations in the same order: the same cells, bit for bit).

use super::Grid;

/// Vertices a shadow polygon may have (a facet with more stays triangles: `facets`).
pub const MAX_VERTICES: usize = 16;

/// Marks the cells of `wall` whose centres lie inside the convex polygon `p` (vertices in order,
/// either orientation, at most [`MAX_VERTICES`]; wall coordinates). A cell centre on an edge is
/// inside. Nothing is marked where the polygon has no area (seen edge-on) or is not finite.
#[inline]
pub fn fill_convex(p: &[[f64; 2]], wall: &Grid, mask: &mut [bool]) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2 (checked just above).
        unsafe { fill_convex_avx2(p, wall, mask) };
        return;
    }
    fill_convex_lanes(p, wall, mask);
}

/// [`fill_convex_lanes`] compiled for AVX2 (the same operations: no fused multiply-adds, so
/// the same cells bit for bit).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn fill_convex_avx2(p: &[[f64; 2]], wall: &Grid, mask: &mut [bool]) {
    fill_convex_lanes(p, wall, mask);
}

/// [`fill_convex`]'s body: the small shadows by [`fill_small_lanes`], the others by row runs
/// whose bounds are formed [`ROW_LANES`] rows side by side.
#[inline(always)]
fn fill_convex_lanes(p: &[[f64; 2]], wall: &Grid, mask: &mut [bool]) {
    let n = p.len();
    if !(3..=MAX_VERTICES).contains(&n) {
        return;
    }
    // Twice the signed area, fanned from the first vertex (for a triangle: (b - a) x (c - a)).
    let mut area2 = 0.0;
    for k in 1..n - 1 {
        let (b, c) = (p[k], p[k + 1]);
        area2 += (b[0] - p[0][0]) * (c[1] - p[0][1]) - (b[1] - p[0][1]) * (c[0] - p[0][0]);
    }
    if area2 == 0.0 || !area2.is_finite() {
        return; // seen edge-on: no area
    }
    let s = area2.signum();
    let edge = |p: [f64; 2], q: [f64; 2], u: [f64; 2]| s * ((q[0] - p[0]) * (u[1] - p[1]) - (q[1] - p[1]) * (u[0] - p[0]));
    let inside = |u: [f64; 2]| (0..n).all(|k| edge(p[k], p[if k + 1 == n { 0 } else { k + 1 }], u) >= 0.0);
    let mut rect = [p[0][0], p[0][0], p[0][1], p[0][1]];
    for v in &p[1..] {
        rect = [rect[0].min(v[0]), rect[1].max(v[0]), rect[2].min(v[1]), rect[3].max(v[1])];
    }
    // Relative widening of a bound: a million times the few ulps its rounding can reach.
    const WIDEN: f64 = 1e-9;
    // The rectangle widened too: a vertex on a cell centre at its edge may round to either side
    // of it in the spans' division (the exact test settles the cells it adds).
    let (span_x, span_y) = (WIDEN * (rect[0].abs().max(rect[1].abs()) + wall.x0.abs()), WIDEN * (rect[2].abs().max(rect[3].abs()) + wall.y0.abs()));
    let rect = [rect[0] - span_x, rect[1] + span_x, rect[2] - span_y, rect[3] + span_y];
    let cols = wall.cols_within(rect[0], rect[1]);
    if cols.is_empty() {
        return;
    }
    let rows = wall.rows_within(rect[2], rect[3]);
    if cols.len() * rows.len() <= SMALL_RECT_CELLS {
        fill_small_lanes(p, s, wall, cols, rows, mask);
        return;
    }
    // A wall row's cells inside the polygon are one run: bound it from the edges (each linear
    // in u along the row, its bound linear in v), widened by far more than the bound's rounding
    // error, and settle both ends with the exact test (what testing every cell of the bounding
    // rectangle gives). The bounds need only be conservative: the exact test trims them.
    // Per edge, edge(p, q, (u, v)) = alpha(v) + beta u with alpha(v) = a0 + a1 v: a bound
    // u >= -alpha / beta (beta > 0, `lower`) or u <= (beta < 0, `upper`), linear in v:
    // c0 + c1 v, with the size m of the terms its rounding scales with (|c0|, the products
    // a0 cancels over |beta|; |c1 v| is added per row). An edge along the row (beta = 0,
    // `flat`) keeps the row or not by the sign of alpha, computed as the exact test computes
    // it: s (q_u - p_u) (v - p_v), held as (c0, c1) = (p_v, s (q_u - p_u)).
    let (mut lower, mut upper, mut flat) = ([(0.0, 0.0, 0.0); MAX_VERTICES], [(0.0, 0.0, 0.0); MAX_VERTICES], [(0.0, 0.0); MAX_VERTICES]);
    let (mut n_lower, mut n_upper, mut n_flat) = (0, 0, 0);
    for k in 0..n {
        let (p, q) = (p[k], p[if k + 1 == n { 0 } else { k + 1 }]);
        let beta = -s * (q[1] - p[1]);
        let (a1, a0) = (s * (q[0] - p[0]), s * ((q[1] - p[1]) * p[0] - (q[0] - p[0]) * p[1]));
        if beta == 0.0 {
            flat[n_flat] = (p[1], a1);
            n_flat += 1;
            continue;
        }
        let size = ((q[1] - p[1]) * p[0]).abs() + ((q[0] - p[0]) * p[1]).abs();
        let inv = 1.0 / beta;
        let line = (-a0 * inv, -a1 * inv, (a0.abs() + size) * inv.abs());
        if beta > 0.0 {
            lower[n_lower] = line;
            n_lower += 1;
        } else {
            upper[n_upper] = line;
            n_upper += 1;
        }
    }
    let (lower, upper, flat) = (&lower[..n_lower], &upper[..n_upper], &flat[..n_flat]);
    // A bound that is not finite (a subnormal slope's 1 / beta, products of coordinates past
    // 1e154) would be dropped by max / min below: such a polygon is settled by the exact test
    // at every cell of its bounding rectangle instead.
    let bounds_finite = lower.iter().chain(upper).all(|&(c0, c1, m)| c0.is_finite() && c1.is_finite() && m.is_finite()) && flat.iter().all(|&(c0, c1)| c0.is_finite() && c1.is_finite());
    if !bounds_finite {
        super::for_cells_in_rect(wall, rect, mask, inside);
        return;
    }
    let inv_dx = 1.0 / wall.dx;
    let base = rect[0].abs().max(rect[1].abs()) + wall.x0.abs();
    // Cell indices as i64 in the loop (one instruction to and from f64 where usize takes
    // several); a centre is x0 + i dx as `Grid::center` computes it, bit for bit.
    let (col_lo, col_hi) = (cols.start as i64, cols.end as i64);
    let u_at = |i: i64| wall.x0 + i as f64 * wall.dx;
    // Each row's run, ROW_LANES rows side by side (the rows past the last are formed and
    // dropped): per row the same operations in the same order as one row at a time. A run's
    // ends are held as f64 (exact integers: the first centre at or above lo - slack and one past
    // the last at or below hi + slack, clipped to the rectangle's columns), so that they too are
    // formed in lanes; `ok` says the row has a run, `clear` that both its ends' centres clear
    // every bound by the slack.
    let (col_lo_f, col_hi_f) = (col_lo as f64, col_hi as f64);
    let mut vs = [0.0; ROW_LANES];
    let (mut starts, mut ends) = ([0.0; ROW_LANES], [0.0; ROW_LANES]);
    let (mut oks, mut clears) = ([false; ROW_LANES], [false; ROW_LANES]);
    for (r, j) in rows.clone().enumerate() {
        let lane = r % ROW_LANES;
        if lane == 0 {
            for (l, v) in vs.iter_mut().enumerate() {
                *v = wall.y0 + (j + l) as i64 as f64 * wall.dy;
            }
            let (mut los, mut his) = ([rect[0]; ROW_LANES], [rect[1]; ROW_LANES]);
            let mut sizes = [base; ROW_LANES];
            // (Compared by hand: the bounds are finite or infinite, never NaN, and `f64::max`'s
            // NaN handling cost a compare and a blend per edge and row.)
            for &(c0, c1, m) in lower {
                for l in 0..ROW_LANES {
                    let (b, e) = (c0 + c1 * vs[l], m + (c1 * vs[l]).abs());
                    los[l] = if b > los[l] { b } else { los[l] };
                    sizes[l] = if e > sizes[l] { e } else { sizes[l] };
                }
            }
            for &(c0, c1, m) in upper {
                for l in 0..ROW_LANES {
                    let (b, e) = (c0 + c1 * vs[l], m + (c1 * vs[l]).abs());
                    his[l] = if b < his[l] { b } else { his[l] };
                    sizes[l] = if e > sizes[l] { e } else { sizes[l] };
                }
            }
            let mut flat_ok = [true; ROW_LANES];
            for &(c0, c1) in flat {
                for l in 0..ROW_LANES {
                    flat_ok[l] &= !(c1 * (vs[l] - c0) < 0.0);
                }
            }
            for l in 0..ROW_LANES {
                let slack = WIDEN * sizes[l];
                let (first, last) = ((los[l] - slack - wall.x0) * inv_dx, (his[l] + slack - wall.x0) * inv_dx);
                // Clipped to [-1, col_hi + 1] first, then the ceiling and the floor + 1, then to
                // the rectangle's columns: the same run (a start raised to col_lo, an end cut to
                // col_hi; a start clipped to col_hi + 1 leaves the row without one).
                let f = if first > -1.0 { if first < col_hi_f + 1.0 { first } else { col_hi_f + 1.0 } } else { -1.0 };
                let g = if last > -1.0 { if last < col_hi_f + 1.0 { last } else { col_hi_f + 1.0 } } else { -1.0 };
                let (f, g) = (f.ceil(), g.floor() + 1.0);
                let (i0, i1) = (if f > col_lo_f { f } else { col_lo_f }, if g < col_hi_f { g } else { col_hi_f });
                starts[l] = i0;
                ends[l] = i1;
                oks[l] = flat_ok[l] & (first <= last) & (last >= 0.0) & (i0 < i1);
                // Where both ends' centres clear every bound by the slack, the exact test passes
                // there (the slack bounds the exact test's rounding as it bounds the bound's),
                // and so on the whole run: nothing to settle. (u_at of the same integers.)
                clears[l] = (wall.x0 + i0 * wall.dx >= los[l] + slack) & (wall.x0 + (i1 - 1.0) * wall.dx <= his[l] - slack);
            }
        }
        if !oks[lane] {
            continue;
        }
        let v = vs[lane];
        let (mut i0, mut i1) = (starts[lane] as i64, ends[lane] as i64);
        // Otherwise the exact test trims the ends.
        if !clears[lane] {
            while i0 < i1 && !inside([u_at(i0), v]) {
                i0 += 1;
            }
            while i1 > i0 && !inside([u_at(i1 - 1), v]) {
                i1 -= 1;
            }
        }
        if i0 < i1 {
            let row = j * wall.nx;
            let run = &mut mask[row + i0 as usize..row + i1 as usize];
            if run.len() <= SHORT_RUN {
                // (A run of a few cells, a call to memset's dispatch each otherwise.)
                run.iter_mut().for_each(|c| *c = true);
            } else {
                run.fill(true);
            }
        }
    }
}

/// Shadows whose bounding rectangle holds at most this many wall cell centres are filled by
/// testing every one of them ([`fill_small_lanes`]) instead of by row runs: a plant's leaf from one
/// LCD sub-sample covers about 8 rows of 2 cells, where the runs' set-up and the exact tests
/// that settle both ends of every row cost more than the whole rectangle's tests.
const SMALL_RECT_CELLS: usize = 48;

/// Rows whose run bounds [`fill_convex`] forms side by side (two AVX2 registers of f64).
const ROW_LANES: usize = 8;

/// Row runs up to this many cells are set cell by cell, longer ones by `fill`.
const SHORT_RUN: usize = 16;

/// Centres [`fill_small_lanes`] tests side by side.
const LANES: usize = 4;

/// Chunks of LANES centres a row of [`fill_small_lanes`]' rectangle can hold.
const MAX_CHUNKS: usize = SMALL_RECT_CELLS.div_ceil(LANES);

/// Whether [`fill_small_lanes`] tests a rectangle of `n_cols` x `n_rows` cells over its cells in
/// order rather than along each row: where that takes fewer vector operations per edge (along
/// a row 4 per chunk of LANES columns, and the row's factor; over the cells 6 per chunk, each
/// lane's own row).
fn small_by_cells(n_cols: usize, n_rows: usize) -> bool {
    (n_rows * n_cols).div_ceil(LANES) * 6 < n_rows * n_cols.div_ceil(LANES) * 4
}

/// [`fill_convex`]'s exact test at every cell centre of `cols` x `rows` (the polygon `p`'s
/// bounding rectangle, `s` the sign of its area), LANES centres side by side: along each row
/// (the rectangle's columns padded to a multiple of LANES, each edge's factor that does not
/// change along a row taken once per row), or, where fewer lanes are wasted so (a leaf's
/// shadow of 8 rows of 2 cells), over the rectangle's cells in order, rows after rows. Either
/// way the same products in the same order as the exact test's, so the same cells, bit for
/// bit: with each edge's direction multiplied by s = +-1 beforehand, s (a - b) is (s a) - (s b)
/// exactly (negation is exact and rounding to nearest is symmetric; only an exact zero's sign
/// may differ, and both zeros pass the test).
#[inline(always)]
fn fill_small_lanes(p: &[[f64; 2]], s: f64, wall: &Grid, cols: std::ops::Range<usize>, rows: std::ops::Range<usize>, mask: &mut [bool]) {
    let n = p.len();
    // Edge k from p[k] to q: (s (q_u - p_u)) (v - p_v) - (s (q_v - p_v)) (u - p_u) >= 0.
    let (mut du, mut dv, mut pu, mut pv) = ([0.0; MAX_VERTICES], [0.0; MAX_VERTICES], [0.0; MAX_VERTICES], [0.0; MAX_VERTICES]);
    for k in 0..n {
        let q = p[if k + 1 == n { 0 } else { k + 1 }];
        (du[k], dv[k], pu[k], pv[k]) = (s * (q[0] - p[k][0]), s * (q[1] - p[k][1]), p[k][0], p[k][1]);
    }
    let (n_cols, n_rows) = (cols.len().min(SMALL_RECT_CELLS), rows.len());
    // The columns' centres (at most SMALL_RECT_CELLS of them), padded to whole chunks.
    let mut centres = [0.0; MAX_CHUNKS * LANES];
    for (c, u) in centres.iter_mut().enumerate().take(n_cols.div_ceil(LANES) * LANES) {
        *u = wall.x0 + (cols.start + c) as i64 as f64 * wall.dx;
    }
    if small_by_cells(n_cols, n_rows) {
        // Each cell's centre, the rectangle's cells in order (the padding's results dropped).
        let (mut us, mut vs) = ([0.0; MAX_CHUNKS * LANES], [0.0; MAX_CHUNKS * LANES]);
        let mut f = 0;
        for j in rows.clone() {
            let v = wall.y0 + j as i64 as f64 * wall.dy;
            // (At most SMALL_RECT_CELLS cells in all: the caller's rule.)
            for &u in &centres[..n_cols] {
                (us[f], vs[f]) = (u, v);
                f += 1;
            }
        }
        let cells = f;
        let mut hits = [0i64; MAX_CHUNKS * LANES];
        for c in 0..cells.div_ceil(LANES) {
            let (u, v) = (&us[c * LANES..c * LANES + LANES], &vs[c * LANES..c * LANES + LANES]);
            let mut inside = [-1i64; LANES];
            for k in 0..n {
                let (a, d, x, y) = (du[k], dv[k], pu[k], pv[k]);
                for l in 0..LANES {
                    inside[l] &= -((a * (v[l] - y) - d * (u[l] - x) >= 0.0) as i64);
                }
            }
            hits[c * LANES..c * LANES + LANES].copy_from_slice(&inside);
        }
        let mut hit = hits[..cells].iter();
        for j in rows {
            for (cell, &h) in mask[j * wall.nx + cols.start..j * wall.nx + cols.end].iter_mut().zip(hit.by_ref()) {
                *cell |= h != 0;
            }
        }
        return;
    }
    let chunks = n_cols.div_ceil(LANES);
    let mut along = [0.0; MAX_VERTICES];
    for j in rows {
        let v = wall.y0 + j as i64 as f64 * wall.dy;
        for k in 0..n {
            along[k] = du[k] * (v - pv[k]);
        }
        let row = &mut mask[j * wall.nx + cols.start..j * wall.nx + cols.end];
        for c in 0..chunks {
            let u = &centres[c * LANES..c * LANES + LANES];
            // All ones per lane while every edge passes (a comparison's own mask in a register).
            let mut inside = [-1i64; LANES];
            for k in 0..n {
                let (a, d, x) = (along[k], dv[k], pu[k]);
                for l in 0..LANES {
                    inside[l] &= -((a - d * (u[l] - x) >= 0.0) as i64);
                }
            }
            for (cell, &hit) in row[c * LANES..].iter_mut().zip(&inside) {
                *cell |= hit != 0;
            }
        }
    }
}

/// Twice the signed area of the triangle (o, a, b): positive where a -> b turns left about o.
pub fn turn(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// The convex hull of points in a plane, each carrying a tag (Andrew's monotone chain):
/// counter-clockwise, collinear points dropped; fewer than 3 points where they span no area.
pub fn convex_hull<T: Copy>(mut pts: Vec<([f64; 2], T)>) -> Vec<([f64; 2], T)> {
    pts.sort_by(|a, b| a.0[0].total_cmp(&b.0[0]).then(a.0[1].total_cmp(&b.0[1])));
    let mut hull: Vec<([f64; 2], T)> = Vec::with_capacity(pts.len() + 1);
    for pass in 0..2 {
        let floor = hull.len();
        let order: Box<dyn Iterator<Item = &([f64; 2], T)>> = if pass == 0 { Box::new(pts.iter()) } else { Box::new(pts.iter().rev()) };
        for &p in order {
            while hull.len() >= floor + 2 && turn(hull[hull.len() - 2].0, hull[hull.len() - 1].0, p.0) <= 0.0 {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::rig::PlaneSpec;

    /// Every cell centre's exact test of the convex polygon `p`, for comparison.
    pub(crate) fn tested_every_cell(p: &[[f64; 2]], w: &Grid) -> Vec<bool> {
        let n = p.len();
        let area2: f64 = (1..n - 1).map(|k| (p[k][0] - p[0][0]) * (p[k + 1][1] - p[0][1]) - (p[k][1] - p[0][1]) * (p[k + 1][0] - p[0][0])).sum();
        let s = area2.signum();
        (0..w.len())
            .map(|c| {
                let u = w.center(c % w.nx, c / w.nx);
                s != 0.0 && (0..n).all(|k| {
                    let (a, b) = (p[k], p[(k + 1) % n]);
                    s * ((b[0] - a[0]) * (u[1] - a[1]) - (b[1] - a[1]) * (u[0] - a[0])) >= 0.0
                })
            })
            .collect()
    }

    /// Convex polygons of 3 to 16 corners, either orientation, some with an edge along a row or
    /// a column of cell centres and some with a vertex on a centre: the runs mark exactly the
    /// cells the exact test passes.
    #[test]
    fn polygon_runs_match_testing_every_cell() {
        let w = Grid::from_spec(&PlaneSpec { width: 12.0, height: 8.0, center: [0.3, -0.2], cells: [61, 43] });
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut small, mut by_cells, mut runs) = (0, 0, 0);
        for case in 0..800 {
            let n = 3 + case % 14;
            // Every other one small (a leaf's shadow: SMALL_RECT_CELLS or fewer cells in its
            // rectangle, tested cell by cell), the others up to 40 cells across (row runs).
            let size = if case % 2 == 0 { 0.03 + 0.5 * next() } else { 0.2 + 4.0 * next() };
            let (c, r, phase) = ([(next() - 0.5) * 10.0, (next() - 0.5) * 6.0], size, next() * 6.3);
            let mut p: Vec<[f64; 2]> = (0..n).map(|k| {
                let a = phase + std::f64::consts::TAU * (k as f64 + 0.3 * next()) / n as f64;
                [c[0] + r * a.cos() * (1.0 + next()), c[1] + r * a.sin()]
            }).collect();
            // Keep the outline convex: its hull in angular order about the centroid.
            let hull = convex_hull(&p);
            if hull.len() < 3 {
                continue;
            }
            p = hull;
            if case % 3 == 0 {
                p.reverse();
            }
            if case % 5 == 0 {
                // An edge along a row of centres (both ends on row 20's height).
                let v = w.center(0, 20)[1];
                (p[0][1], p[1][1]) = (v, v);
                p = convex_hull(&p);
            }
            if case % 7 == 0 {
                // A vertex on a cell centre.
                p[0] = w.center(30, 21);
                p = convex_hull(&p);
            }
            if p.len() < 3 {
                continue;
            }
            let (lo, hi) = p.iter().fold(([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]), |(lo, hi), q| ([lo[0].min(q[0]), lo[1].min(q[1])], [hi[0].max(q[0]), hi[1].max(q[1])]));
            let (n_cols, n_rows) = (w.cols_within(lo[0], hi[0]).len(), w.rows_within(lo[1], hi[1]).len());
            match n_cols * n_rows {
                0 => {}
                cells if cells <= SMALL_RECT_CELLS => {
                    small += 1;
                    by_cells += small_by_cells(n_cols, n_rows) as usize;
                }
                _ => runs += 1,
            }
            let mut fast = vec![false; w.len()];
            fill_convex(&p, &w, &mut fast);
            // The loops as compiled without AVX2 (what a processor without it runs) agree.
            let mut portable = vec![false; w.len()];
            fill_convex_lanes(&p, &w, &mut portable);
            assert!(portable == fast, "case {case}: the portable loops differ from the dispatched ones");
            let exact = tested_every_cell(&p, &w);
            let differ: Vec<(usize, usize, bool)> = (0..w.len()).filter(|&c| fast[c] != exact[c]).map(|c| (c % w.nx, c / w.nx, exact[c])).collect();
            assert!(differ.is_empty(), "case {case}: {p:?}: cells (column, row, exact) {differ:?}");
        }
        assert!(small >= 150 && runs >= 300, "both ways of filling tried: {small} small, {runs} by runs");
        // (48 and 296 of the 344 small ones.)
        assert!(by_cells >= 20 && small - by_cells >= 100, "both ways of testing the small ones tried: {by_cells} over their cells, {} along rows", small - by_cells);
    }

    /// The convex hull of `pts` ([`super::convex_hull`] without tags).
    fn convex_hull(pts: &[[f64; 2]]) -> Vec<[f64; 2]> {
        super::convex_hull(pts.iter().map(|&p| (p, ())).collect()).into_iter().map(|(p, _)| p).collect()
    }
}

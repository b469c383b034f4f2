//! The products of the explicit f32 B with a few right-hand sides (the colour channels): B x,
//! B^T y and the fused B^T (B x), as one streaming pass over B's rows.
//!
//! A general matrix product would pack (copy) every block of B before multiplying it by a
//! matrix of only C = 1 to 4 columns, doubling the memory traffic of what is a memory-bound
//! pass (B is 1.35 GB at the paper's scale). Here each group of `GROUP` rows is read once from
//! memory: its dot products with the C columns of x, then (for the adjoint) its update of the
//! C accumulators while the rows are still in cache. Vectors are held channel-major (C x K,
//! one contiguous run of K per channel). The loops are written for the compiler to vectorise
//! and compiled for AVX-512 or AVX2 when the processor has them (chosen at run time).

use rayon::prelude::*;

/// Lanes of one partial-sum vector of the dot products.
const LANES: usize = 16;
/// Rows of B handled together (their dot products share each load of x, their updates each
/// load and store of the accumulators).
const GROUP: usize = 4;
/// Rows of B per parallel task (64 rows of K = 10^4 are 2.5 MB).
const TASK_ROWS: usize = 64;

/// What a pass over B computes.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Pass {
    /// t = B x (one value per row and channel).
    Forward,
    /// acc = B^T t, t given per row.
    Adjoint,
    /// t = B x, then acc = B^T t.
    Normal,
}

/// One pass over the rows of B (`data`: `rows` rows of `k` values, row-major). `x` (C x K,
/// channel-major) is read by `Forward` and `Normal`; `t` (N x C, row-major) is written by them
/// and read by `Adjoint`; the returned accumulator (C x K) is B^T t for `Adjoint` and `Normal`.
pub fn pass(data: &[f32], k: usize, channels: usize, x: &[f32], t: &mut [f32], which: Pass) -> Vec<f32> {
    let rows = data.len().checked_div(k).unwrap_or(0);
    assert_eq!(t.len(), rows * channels, "one value per row and channel");
    if which != Pass::Adjoint {
        assert_eq!(x.len(), k * channels, "x holds K values per channel");
    }
    // Channels beyond 4 are taken four at a time (each group is a pass over B of its own).
    if channels > 4 {
        let mut acc = if which == Pass::Forward { Vec::new() } else { vec![0f32; channels * k] };
        for c0 in (0..channels).step_by(4) {
            let cs = (channels - c0).min(4);
            let xg = if which == Pass::Adjoint { Vec::new() } else { x[c0 * k..(c0 + cs) * k].to_vec() };
            let mut tg: Vec<f32> = (0..rows).flat_map(|n| (0..cs).map(move |c| (n, c))).map(|(n, c)| t[n * channels + c0 + c]).collect();
            let a = pass(data, k, cs, &xg, &mut tg, which);
            for n in 0..rows {
                t[n * channels + c0..n * channels + c0 + cs].copy_from_slice(&tg[n * cs..(n + 1) * cs]);
            }
            if which != Pass::Forward {
                acc[c0 * k..(c0 + cs) * k].copy_from_slice(&a);
            }
        }
        return acc;
    }
    match channels {
        0 => Vec::new(),
        1 => dispatch::<1>(data, k, x, t, which),
        2 => dispatch::<2>(data, k, x, t, which),
        3 => dispatch::<3>(data, k, x, t, which),
        _ => dispatch::<4>(data, k, x, t, which),
    }
}

fn dispatch<const C: usize>(data: &[f32], k: usize, x: &[f32], t: &mut [f32], which: Pass) -> Vec<f32> {
    let want_acc = which != Pass::Forward;
    let task = TASK_ROWS * k;
    let fold = |acc: Vec<f32>, (rows, t): (&[f32], &mut [f32])| tasks::<C>(rows, k, x, t, which, acc);
    let zeros = || if want_acc { vec![0f32; C * k] } else { Vec::new() };
    data.par_chunks(task.max(1))
        .zip(t.par_chunks_mut(TASK_ROWS * C))
        .fold(zeros, fold)
        .reduce(zeros, |mut a, b| {
            if a.is_empty() {
                return b;
            }
            a.iter_mut().zip(&b).for_each(|(a, b)| *a += b);
            a
        })
}

/// One task's rows, on the best instruction set the processor has.
fn tasks<const C: usize>(rows: &[f32], k: usize, x: &[f32], t: &mut [f32], which: Pass, mut acc: Vec<f32>) -> Vec<f32> {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx512f") {
            // SAFETY: the processor has AVX-512F (checked just above).
            unsafe { rows_avx512::<C>(rows, k, x, t, which, &mut acc) };
            return acc;
        }
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            // SAFETY: the processor has AVX2 and FMA (checked just above).
            unsafe { rows_avx2::<C>(rows, k, x, t, which, &mut acc) };
            return acc;
        }
    }
    rows_generic::<C, false>(rows, k, x, t, which, &mut acc);
    acc
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,fma")]
unsafe fn rows_avx512<const C: usize>(rows: &[f32], k: usize, x: &[f32], t: &mut [f32], which: Pass, acc: &mut [f32]) {
    rows_generic::<C, true>(rows, k, x, t, which, acc)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn rows_avx2<const C: usize>(rows: &[f32], k: usize, x: &[f32], t: &mut [f32], which: Pass, acc: &mut [f32]) {
    rows_generic::<C, true>(rows, k, x, t, which, acc)
}

#[inline(always)]
fn rows_generic<const C: usize, const FMA: bool>(rows: &[f32], k: usize, x: &[f32], t: &mut [f32], which: Pass, acc: &mut [f32]) {
    let n = rows.len() / k;
    assert!(x.len() >= if which == Pass::Adjoint { 0 } else { C * k } && acc.len() >= if which == Pass::Forward { 0 } else { C * k } && t.len() >= n * C);
    let mut r0 = 0;
    while r0 < n {
        let g = (n - r0).min(GROUP);
        let block = &rows[r0 * k..(r0 + g) * k];
        let tb = &mut t[r0 * C..(r0 + g) * C];
        if g == GROUP {
            group::<C, GROUP, FMA>(block, k, x, tb, which, acc);
        } else {
            for (row, tr) in block.chunks_exact(k).zip(tb.chunks_exact_mut(C)) {
                group::<C, 1, FMA>(row, k, x, tr, which, acc);
            }
        }
        r0 += g;
    }
}

/// a * b + c, fused where the instruction set has it.
#[inline(always)]
fn madd<const FMA: bool>(a: f32, b: f32, c: f32) -> f32 {
    if FMA { a.mul_add(b, c) } else { a * b + c }
}

/// R rows (`block`, R x K) against C channels. The caller guarantees `x` holds C x K values
/// (unless `which` is `Adjoint`) and `acc` C x K (unless `Forward`).
#[inline(always)]
fn group<const C: usize, const R: usize, const FMA: bool>(block: &[f32], k: usize, x: &[f32], t: &mut [f32], which: Pass, acc: &mut [f32]) {
    assert!(block.len() == R * k && t.len() == R * C);
    let rows: [&[f32]; R] = std::array::from_fn(|r| &block[r * k..(r + 1) * k]);
    if which != Pass::Adjoint {
        let xs: [&[f32]; C] = std::array::from_fn(|c| &x[c * k..(c + 1) * k]);
        let mut part = [[[0f32; LANES]; C]; R];
        let full = k / LANES * LANES;
        let mut o = 0;
        while o < full {
            // SAFETY: o + LANES <= full <= k, the length of every row and of every x channel.
            let chunk = |v: &[f32]| unsafe { &*(v.as_ptr().add(o) as *const [f32; LANES]) };
            for c in 0..C {
                let xc = chunk(xs[c]);
                for r in 0..R {
                    let br = chunk(rows[r]);
                    for l in 0..LANES {
                        part[r][c][l] = madd::<FMA>(br[l], xc[l], part[r][c][l]);
                    }
                }
            }
            o += LANES;
        }
        for r in 0..R {
            for c in 0..C {
                let tail: f32 = (full..k).map(|i| rows[r][i] * xs[c][i]).sum();
                t[r * C + c] = part[r][c].iter().sum::<f32>() + tail;
            }
        }
    }
    if which != Pass::Forward {
        let tc: [[f32; R]; C] = std::array::from_fn(|c| std::array::from_fn(|r| t[r * C + c]));
        let accs: [*mut f32; C] = std::array::from_fn(|c| acc[c * k..(c + 1) * k].as_mut_ptr());
        let full = k / LANES * LANES;
        let mut o = 0;
        while o < full {
            // SAFETY: o + LANES <= full <= k, the length of every row and of every channel's
            // accumulator (disjoint runs of `acc`, which the caller lent mutably).
            let br: [&[f32; LANES]; R] = std::array::from_fn(|r| unsafe { &*(rows[r].as_ptr().add(o) as *const [f32; LANES]) });
            for c in 0..C {
                let a = unsafe { &mut *(accs[c].add(o) as *mut [f32; LANES]) };
                for l in 0..LANES {
                    let mut s = a[l];
                    for r in 0..R {
                        s = madd::<FMA>(br[r][l], tc[c][r], s);
                    }
                    a[l] = s;
                }
            }
            o += LANES;
        }
        for c in 0..C {
            for i in full..k {
                acc[c * k + i] += (0..R).map(|r| rows[r][i] * tc[c][r]).sum::<f32>();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn data(n: usize, k: usize) -> Vec<f32> {
        (0..n * k).map(|i| ((i * 7919 % 1013) as f32 / 1013.0) - 0.5).collect()
    }

    fn reference(b: &[f32], k: usize, c: usize, x: &[f32]) -> (Vec<f64>, Vec<f64>) {
        let n = b.len() / k;
        let t: Vec<f64> = (0..n * c).map(|i| (0..k).map(|j| b[(i / c) * k + j] as f64 * x[(i % c) * k + j] as f64).sum()).collect();
        let acc = (0..c * k).map(|i| (0..n).map(|r| b[r * k + i % k] as f64 * t[r * c + i / k]).sum()).collect();
        (t, acc)
    }

    #[test]
    fn every_pass_matches_a_plain_product_for_odd_sizes_and_channel_counts() {
        // Rows not a multiple of the group or the task, K not a multiple of the lanes.
        for (n, k) in [(1, 1), (3, 17), (130, 37), (7, 64)] {
            for c in [1, 2, 3, 4, 5, 9] {
                let b = data(n, k);
                let x: Vec<f32> = (0..c * k).map(|i| ((i * 31 % 97) as f32 / 97.0) - 0.3).collect();
                let (t_ref, acc_ref) = reference(&b, k, c, &x);
                let scale = acc_ref.iter().fold(1.0f64, |m, v| m.max(v.abs()));
                let mut t = vec![0f32; n * c];
                let acc = pass(&b, k, c, &x, &mut t, Pass::Normal);
                for i in 0..n * c {
                    assert!((t[i] as f64 - t_ref[i]).abs() < 1e-4 * scale, "n {n} k {k} c {c} t[{i}]");
                }
                for i in 0..c * k {
                    assert!((acc[i] as f64 - acc_ref[i]).abs() < 1e-4 * scale, "n {n} k {k} c {c} acc[{i}]");
                }
                let mut tf = vec![0f32; n * c];
                assert!(pass(&b, k, c, &x, &mut tf, Pass::Forward).is_empty());
                assert_eq!(tf, t);
                let adj = pass(&b, k, c, &[], &mut t, Pass::Adjoint);
                for i in 0..c * k {
                    assert!((adj[i] - acc[i]).abs() <= 1e-5 * scale as f32);
                }
            }
        }
    }
}

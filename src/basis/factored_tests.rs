//! Tests of the factored B against the dense B made row by row.

use super::*;

/// Largest difference between a and b relative to b's largest entry.
fn max_rel(a: MatRef<'_, f32>, b: &Mat<f64>) -> f64 {
    let cells = || (0..b.nrows()).flat_map(|i| (0..b.ncols()).map(move |j| (i, j)));
    let scale = cells().map(|(i, j)| b[(i, j)].abs()).fold(0.0, f64::max);
    cells().map(|(i, j)| (a[(i, j)] as f64 - b[(i, j)]).abs()).fold(0.0, f64::max) / scale
}

/// The factored products agree with the dense f64 B (made row by row through the scene FFT)
/// to f32 accuracy: odd wall sizes (a row's last cell alone in its FFT, lane padding), 1 to
/// 5 channels and 9 (the matrix-product pass), the column norms, the leading Gram matrix and B^T y.
#[test]
fn products_match_the_dense_matrix() {
    let (t, basis) = crate::basis::tests::sphere_rig([8.0, 6.0], [37, 11], "[0, 0.5]", 301);
    let op = Operator::new(&t, &basis);
    let dense = op.dense();
    for lines in [Lines::Rows, Lines::Columns] {
        check_against_dense(&FactoredB::build_along(&op, lines), &dense, lines);
    }
}

/// One factored B (lines either way) against the dense B.
fn check_against_dense(f: &FactoredB, dense: &Mat<f64>, lines: Lines) {
    assert_eq!((f.rows(), f.cols()), (dense.nrows(), dense.ncols()));
    for c in [1, 3, 5, 9] {
        let x = Mat::<f32>::from_fn(f.cols(), c, |i, ch| ((i * 7 + ch * 13) % 11) as f32 / 11.0 - 0.4);
        let y = Mat::<f32>::from_fn(f.rows(), c, |n, ch| ((n * 5 + ch * 3) % 17) as f32 / 17.0 - 0.5);
        let xd = Mat::<f64>::from_fn(f.cols(), c, |i, ch| x[(i, ch)] as f64);
        let yd = Mat::<f64>::from_fn(f.rows(), c, |n, ch| y[(n, ch)] as f64);
        let mut bx = Mat::zeros(f.rows(), c);
        f.apply(x.as_ref(), bx.as_mut());
        assert!(max_rel(bx.as_ref(), &(dense * &xd)) < 1e-5, "{lines:?}: B x");
        let mut bty = Mat::zeros(f.cols(), c);
        f.apply_adjoint(y.as_ref(), bty.as_mut());
        assert!(max_rel(bty.as_ref(), &(dense.transpose() * &yd)) < 1e-5, "{lines:?}: B^T y");
        let (btbx, bx) = f.apply_normal(x.as_ref());
        let bxd = dense * &xd;
        assert!(max_rel(btbx.as_ref(), &(dense.transpose() * &bxd)) < 1e-5 && max_rel(bx.as_ref(), &bxd) < 1e-5, "{lines:?}: B^T B x");
    }
    let norms = f.column_norms_squared();
    let exact: Vec<f64> = (0..f.cols()).map(|k| (0..f.rows()).map(|n| dense[(n, k)].powi(2)).sum()).collect();
    let top = exact.iter().cloned().fold(0.0, f64::max);
    assert!(norms.iter().zip(&exact).all(|(a, b)| (a - b).abs() < 1e-5 * top), "{lines:?}: column norms");
    let lead = 120;
    let gram = f.leading_gram(lead);
    let top = (0..lead).map(|i| gram[(i, i)]).fold(0.0, f64::max);
    let exact = |i: usize, j: usize| (0..f.rows()).map(|n| dense[(n, i)] * dense[(n, j)]).sum::<f64>();
    assert!((0..lead).all(|i| (0..=i).all(|j| (gram[(i, j)] - exact(i, j)).abs() < 1e-5 * top)), "{lines:?}: leading Gram");
}

/// The vector kernels this processor can run (AVX-512, AVX2 with FMA) agree with the portable
/// loops line by line, forward and adjoint, one and three channels, to f32 rounding; each is
/// called directly, so a processor with AVX-512 tests its AVX2 kernel too (one with neither
/// tests nothing here: the loops are then what every product runs, against the dense B above).
#[test]
fn the_vector_kernels_agree_with_the_loops() {
    let (t, basis) = crate::basis::tests::sphere_rig([8.0, 6.0], [37, 11], "[0, 0.5]", 301);
    let op = Operator::new(&t, &basis);
    let f = FactoredB::build_along(&op, Lines::Rows);
    check_kernels::<1>(&f);
    check_kernels::<3>(&f);
}

/// One channel count of `the_vector_kernels_agree_with_the_loops`.
fn check_kernels<const CH: usize>(f: &FactoredB) {
    type Kernel<const CH: usize> = fn(&FactoredB, &kernels::RowTables<'_>, &mut kernels::RowScratch, Pass);
    let mut vector: Vec<(&str, Kernel<CH>)> = Vec::new();
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx512f") {
            // SAFETY: the processor has AVX-512F (checked just above).
            vector.push(("avx512", |f, t, ws, w| unsafe { f.row_avx512::<CH>(t, ws, w) }));
        }
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            // SAFETY: the processor has AVX2 and FMA (checked just above).
            vector.push(("avx2", |f, t, ws, w| unsafe { f.row_avx2::<CH>(t, ws, w) }));
        }
    }
    let (np, nlp) = (f.pair_bin.len(), f.nlp);
    let scratch = || kernels::RowScratch { z: (0..np * CH).map(|i| [((i * 7) % 13) as f32 / 13.0 - 0.5, ((i * 5) % 11) as f32 / 11.0 - 0.5]).collect(), s: vec![[0.0; 2]; np * CH], row: (0..CH * nlp).map(|i| ((i * 3) % 17) as f32 / 17.0 - 0.5).collect(), m: vec![0.0; 2 * nlp] };
    let rel = |a: &[f32], b: &[f32]| {
        let top = b.iter().fold(0f32, |m, v| m.max(v.abs()));
        a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0f32, f32::max) / top
    };
    let flat = |s: &kernels::RowScratch| s.s.iter().flatten().copied().collect::<Vec<f32>>();
    for (name, kernel) in vector {
        for line in [0, f.n_lines / 2, f.n_lines - 1] {
            let tab = f.tables(line);
            let (mut fast, mut slow) = (scratch(), scratch());
            kernel(f, &tab, &mut fast, Pass::Forward);
            f.row_loops::<CH>(&tab, &mut slow, Pass::Forward);
            assert!(rel(&fast.row, &slow.row) < 1e-5, "{name}, {CH} channels, line {line}: forward");
            let (mut fast, mut slow) = (scratch(), scratch());
            kernel(f, &tab, &mut fast, Pass::Adjoint);
            f.row_loops::<CH>(&tab, &mut slow, Pass::Adjoint);
            assert!(rel(&flat(&fast), &flat(&slow)) < 1e-5, "{name}, {CH} channels, line {line}: adjoint");
        }
    }
}

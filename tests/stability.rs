//! The stiff and extreme cases of `penumbra check-stability`: every output finite, every refusal a
//! clear error, and the behaviour each case calls for.

use penumbra::app::demo::demo_scene;
use penumbra::stability::{cases, run_case, table, Outcome};
use std::collections::HashMap;

#[test]
fn every_case_is_finite_and_behaves() {
    let scene = demo_scene().unwrap();
    let out: HashMap<&str, Outcome> = cases().iter().map(|c| (c.name, run_case(c, &scene))).collect();
    let mut all: Vec<Outcome> = out.values().cloned().collect();
    all.sort_by(|a, b| a.name.cmp(&b.name));
    eprintln!("{}", table(&all));
    for o in &all {
        assert!(o.finite, "{}: non-finite output", o.name);
        assert!(o.error.is_none(), "{}: refused: {:?}", o.name, o.error);
        assert!(o.relative_residual < 1.0, "{}: residual {}", o.name, o.relative_residual);
        // The iterative path agrees with the dense one at the same lambda: the same views to
        // 0.05 dB, the same coefficients to 5% (20% where B^T B is near-singular and the prior
        // alone pins the near-null directions; measured 2.8e-2 and 9.6e-2 at most in session 17;
        // session 34, the AVX2 kernel with fused multiply-adds: noise-free-auto 2.3e-2 -> 3.0e-2,
        // duplicated 1.9e-2 both ways).
        let diff = o.iterative_difference.unwrap_or_else(|| panic!("{}: iterative path refused: {}", o.name, o.iterative_path));
        assert!(diff < if o.name == "duplicated" { 0.2 } else { 0.05 }, "{}: coefficients differ by {diff}", o.name);
        if let (Some(d), Some(c)) = (o.psnr_db, o.iterative_psnr_db) {
            assert!((d - c).abs() < 0.05, "{}: dense {d} dB vs iterative {c} dB", o.name);
        }
    }
    let psnr = |n: &str| out[n].psnr_db.unwrap();
    // s = 0 given does not interpolate the model error: as good as --noise auto.
    assert!(psnr("noise-free-s0") >= psnr("noise-free-auto") - 0.1);
    assert!(!out["noise-free-s0"].warnings.is_empty());
    // 0 dB: little is recovered, but it stays near the prior mean (no blow-up).
    assert!(psnr("very-noisy") > 8.0 && psnr("very-noisy") < psnr("noise-free-auto"));
    // Open rig and fully opaque screen: said, and the mean / prior mean returned.
    assert_eq!(out["no-occluder"].components, 1);
    assert!(out["no-occluder"].warnings.iter().any(|w| w.contains("only the mean")));
    assert!(out["opaque"].warnings.iter().any(|w| w.contains("prior mean")));
    // Extreme scales of the rig and of the values change nothing that matters.
    assert!(psnr("far-field") > 14.0, "far field {}", psnr("far-field"));
    assert!((psnr("tiny-values") - psnr("huge-values")).abs() < 0.01);
    // K = 1 is the mean; K above N is regularised by the prior.
    assert_eq!(out["k-one"].components, 1);
    assert!(out["k-above-n"].components > 96);
    // Duplicated geometry (near-singular B^T B) with s = 0 given stays sensible.
    assert!(psnr("duplicated") > 12.0, "duplicated {}", psnr("duplicated"));
    for n in ["gamma-0", "gamma-4", "prime-sizes", "elongated", "depth-wide", "pinhole", "near-field", "grid-1x1"] {
        assert!(psnr(n) > 10.0, "{n}: {}", psnr(n));
    }
}

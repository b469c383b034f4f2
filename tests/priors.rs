//! End to end: the posterior's error bars and `--prior tv` through the binary.

mod common;

use common::{bin, run_ok, tmp};
use serde_json::Value;
use std::path::{Path, PathBuf};

fn report(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap()
}

/// The `.npy` header's shape, as written.
fn npy_shape(path: &Path) -> String {
    let bytes = std::fs::read(path).unwrap();
    let header = String::from_utf8_lossy(&bytes[10..10 + u16::from_le_bytes([bytes[8], bytes[9]]) as usize]).to_string();
    let start = header.find("'shape': (").unwrap() + 10;
    header[start..start + header[start..].find(')').unwrap()].trim_end_matches(", ").trim_end_matches(',').to_string()
}

/// Simulates the small rig's two squares at 20 dB into `dir/sim`.
fn simulated(dir: &Path) -> PathBuf {
    let rig = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("calibration/small-rig.json");
    let scene = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/two-squares.scene.json");
    run_ok(bin().args(["simulate", "--rig"]).arg(&rig).arg("--scene").arg(scene).args(["--obs-psnr", "20", "--seed", "1", "--out"]).arg(dir.join("sim")));
    rig
}

/// 4-D error bars: a standard deviation per ray, and the predicted view PSNR within 1 dB of the
/// measured one on the small rig's two squares (the model right, K = 2000, the marginal
/// likelihood's noise level: measured 18.68 dB, predicted 19.09 dB). The prediction leaves out
/// the truncation to K (at K = 1200: 18.72 against 20.42 dB).
#[test]
fn error_bars_of_a_light_field_predict_its_psnr() {
    let dir = tmp("bars");
    let rig = simulated(&dir);
    let rec = dir.join("rec");
    run_ok(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(dir.join("sim/observation.npy")).arg("--ground-truth").arg(dir.join("sim/lightfield.npy")).args(["--noise", "evidence", "--out"]).arg(&rec));
    assert_eq!(npy_shape(&rec.join("stddev.npy")), "40, 60, 14, 14, 3");
    assert!(rec.join("center-stddev.png").is_file());
    let r = report(&rec);
    let (measured, predicted) = (r["psnr_db"].as_f64().unwrap(), r["predicted_psnr_db"].as_f64().unwrap());
    eprintln!("K = 2000: measured {measured:.2} dB, predicted {predicted:.2} dB; {}", r["uncertainty"]["method"]);
    assert!((predicted - measured).abs() < 1.0, "predicted {predicted} against measured {measured}");
    assert!(r["uncertainty"]["method"].as_str().unwrap().contains("posterior draws"));
    std::fs::remove_dir_all(&dir).ok();
}

/// `--prior tv` in 2-D: the weight is chosen per channel, the residual stays at the
/// discrepancy target, the scene is non-negative and no worse than the Gaussian MAP's; on the
/// iterative path too (the leading block refined around the conjugate-gradient MAP: measured
/// 13.65 against 13.11 dB on these views of the 4-D truth, dense 14.22).
#[test]
fn total_variation_prior_keeps_the_scene_non_negative_within_the_discrepancy() {
    let dir = tmp("tv");
    let rig = simulated(&dir);
    let obs = dir.join("sim/observation.npy");
    let truth = dir.join("sim/lightfield.npy");
    let common = ["--depth-range", "0.25,0.25", "--components", "400"];
    let (g, t) = (dir.join("gauss"), dir.join("tv"));
    run_ok(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(&obs).arg("--ground-truth").arg(&truth).args(common).arg("--out").arg(&g));
    run_ok(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(&obs).arg("--ground-truth").arg(&truth).args(common).args(["--prior", "tv", "--out"]).arg(&t));
    let (rg, rt) = (report(&g), report(&t));
    let tv = &rt["tv"];
    eprintln!("2-D: Gaussian {:.2} dB, TV {:.2} dB; {tv}", rg["psnr_db"], rt["psnr_db"]);
    assert!(rg["tv"].is_null());
    assert_eq!(npy_shape(&g.join("stddev.npy")), "14, 14, 3");
    assert!(rg["uncertainty"]["method"].as_str().unwrap().starts_with("exact"));
    assert!(tv["converged"].as_bool().unwrap(), "{tv}");
    for c in 0..2 {
        let (w, res, target) = (tv["weight"][c].as_f64().unwrap(), tv["residual"][c].as_f64().unwrap(), tv["target"][c].as_f64().unwrap());
        assert!(w > 0.0 && res <= target * (1.0 + 1e-9) && res > 0.9 * target, "channel {c}: {tv}");
        assert!(tv["total_variation"][1][c].as_f64().unwrap() < 0.8 * tv["total_variation"][0][c].as_f64().unwrap(), "{tv}");
    }
    assert!(rt["psnr_db"].as_f64().unwrap() >= rg["psnr_db"].as_f64().unwrap() - 0.1);
    let bytes = std::fs::read(t.join("scene.npy")).unwrap();
    let data = 10 + u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let min = bytes[data..].chunks(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).fold(f32::INFINITY, f32::min);
    assert!(min >= -1e-3, "TV's scene is non-negative: min {min}");
    let (cg, cg_tv) = (dir.join("cg"), dir.join("cg-tv"));
    run_ok(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(&obs).arg("--ground-truth").arg(&truth).args(common).args(["--solver", "cg", "--out"]).arg(&cg));
    run_ok(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(&obs).arg("--ground-truth").arg(&truth).args(common).args(["--solver", "cg", "--prior", "tv", "--out"]).arg(&cg_tv));
    let (rc, rct) = (report(&cg), report(&cg_tv));
    let tv = &rct["tv"];
    eprintln!("2-D, conjugate gradients: Gaussian {:.2} dB, TV {:.2} dB; {tv}", rc["psnr_db"], rct["psnr_db"]);
    assert!(tv["converged"].as_bool().unwrap(), "{tv}");
    for c in 0..3 {
        let (w, res, target) = (tv["weight"][c].as_f64().unwrap(), tv["residual"][c].as_f64().unwrap(), tv["target"][c].as_f64().unwrap());
        assert!(w > 0.0 && res <= target * (1.0 + 1e-9) && res > 0.9 * target, "channel {c}: {tv}");
    }
    assert!(rct["psnr_db"].as_f64().unwrap() > rc["psnr_db"].as_f64().unwrap() + 0.25, "TV {} against Gaussian {}", rct["psnr_db"], rc["psnr_db"]);
    std::fs::remove_dir_all(&dir).ok();
}

/// `--prior nonneg` in 4-D: the Gaussian MAP kept non-negative on the montage's views, with no
/// weight to choose, beats the Gaussian MAP on the small rig's two squares at 20 dB (measured at
/// K = 1200: 19.89 against 18.73 dB on the montage's views; at the default K = 2000 19.95 against
/// 18.71, where `--prior tv`'s discrepancy weight gave 17.96, and over every third view of the
/// whole light field +1.0 dB, the least +0.28). On the iterative path with a leading block of
/// 600 of the 1200 refined (the rest held at the conjugate-gradient MAP): 19.36 against 18.70 dB.
#[test]
fn non_negativity_alone_lifts_the_light_field_above_the_gaussian_map() {
    let dir = tmp("nonneg");
    let rig = simulated(&dir);
    let obs = dir.join("sim/observation.npy");
    let truth = dir.join("sim/lightfield.npy");
    let (g, n) = (dir.join("gauss"), dir.join("nonneg"));
    let common = ["--components", "1200", "--no-error-bars", "--views", "none"];
    run_ok(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(&obs).arg("--ground-truth").arg(&truth).args(common).arg("--out").arg(&g));
    run_ok(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(&obs).arg("--ground-truth").arg(&truth).args(common).args(["--prior", "nonneg", "--out"]).arg(&n));
    let (rg, rn) = (report(&g), report(&n));
    let (pg, pn) = (rg["psnr_db"].as_f64().unwrap(), rn["psnr_db"].as_f64().unwrap());
    let tv = &rn["tv"];
    eprintln!("4-D, K = 1200: Gaussian {pg:.2} dB, non-negative {pn:.2} dB; {tv}");
    assert!(tv["converged"].as_bool().unwrap() && tv["levels"] == 1, "{tv}");
    assert!(tv["weight"].as_array().unwrap().iter().all(|w| w.as_f64() == Some(0.0)), "{tv}");
    assert!(pn > pg + 0.5, "non-negative {pn} against Gaussian {pg}");
    let (cg, cg_n) = (dir.join("cg"), dir.join("cg-nonneg"));
    let lead = ["--solver", "cg", "--cg-leading", "600"];
    run_ok(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(&obs).arg("--ground-truth").arg(&truth).args(common).args(lead).arg("--out").arg(&cg));
    run_ok(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(&obs).arg("--ground-truth").arg(&truth).args(common).args(lead).args(["--prior", "nonneg", "--out"]).arg(&cg_n));
    let (pc, pcn) = (report(&cg)["psnr_db"].as_f64().unwrap(), report(&cg_n)["psnr_db"].as_f64().unwrap());
    let tv = &report(&cg_n)["tv"];
    eprintln!("4-D, conjugate gradients, leading 600 of 1200: Gaussian {pc:.2} dB, non-negative {pcn:.2} dB; {tv}");
    assert!(tv["converged"].as_bool().unwrap() && tv["levels"] == 1, "{tv}");
    assert!(pcn > pc + 0.4, "non-negative {pcn} against Gaussian {pc} (conjugate gradients)");
    std::fs::remove_dir_all(&dir).ok();
}

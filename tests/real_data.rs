//! The real measurement of docs/real-data.md end to end, with the defaults: the SNLLS wall photo
//! (MATLAB .mat), its STL occluder and the displayed picture as ground truth. Measured: with
//! the defaults (block cross-validation choosing the noise level and a degree-3 background)
//! correlation 0.846 and 14.37 dB after an affine fit, against 9.18 dB for a constant image;
//! the marginal likelihood without a background gave 0.19 and 9.34 dB. Skips without ../shared.

mod common;
use common::{bin, run_ok, tmp};
use serde_json::Value;
use std::path::PathBuf;

fn data() -> Option<PathBuf> {
    let d = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/real/snlls");
    if d.join("real.mat").is_file() && d.join("True_occluder_real_mesh.stl").is_file() { Some(d) } else { None }
}

fn score(scene: &std::path::Path, truth: &std::path::Path) -> Value {
    let o = run_ok(bin().args(["score", "--scene"]).arg(scene).arg("--truth").arg(truth));
    serde_json::from_slice(&o.stdout).expect("score prints JSON")
}

#[test]
fn real_snlls_measurement_with_the_defaults() {
    let Some(d) = data() else {
        eprintln!("skipping: ../shared/data/real/snlls is absent");
        return;
    };
    let dir = tmp("snlls");
    let rig = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("calibration/snlls-rig.json");
    let rec = dir.join("rec");
    run_ok(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(d.join("real.mat")).args(["--orientation", "image", "--out"]).arg(&rec));
    assert!(rec.join("scene.npy").is_file() && rec.join("scene.png").is_file());
    assert!(!rec.join("lightfield.npy").exists(), "one known depth: no 4-D light field");
    let report: Value = serde_json::from_str(&std::fs::read_to_string(rec.join("report.json")).unwrap()).unwrap();
    assert!(report["noise_mode"].as_str().unwrap().contains("cross-validation"), "{}", report["noise_mode"]);
    assert!(report["background_order"].as_u64().is_some(), "a background is chosen on this photo");
    assert!(!report["warnings"].to_string().contains("--orientation"), "the orientation is right: {}", report["warnings"]);
    let s = score(&rec.join("scene.npy"), &d.join("smile.jpg"));
    let (r, psnr, flat) = (s["correlation"].as_f64().unwrap(), s["psnr_affine_db"].as_f64().unwrap(), s["psnr_constant_db"].as_f64().unwrap());
    eprintln!("real case: r {r:.3}, {psnr:.2} dB (constant image {flat:.2} dB)");
    // Measured 0.851 / 14.51 dB (LCD cells sub-sampled 4 x 4, chosen from the geometry; 0.846 /
    // 14.37 at 2 x 2); the targets of the issue are 0.8 and 13 dB.
    assert!(r >= 0.8, "correlation {r}");
    assert!(psnr >= 13.0, "PSNR {psnr}");
    assert!(psnr > flat + 4.0, "{psnr} against a constant image's {flat}");
    // The posterior's error bars come with it: the scene's standard deviation and a prediction.
    assert!(rec.join("stddev.npy").is_file() && rec.join("stddev.png").is_file());
    assert!(report["predicted_psnr_db"].as_f64().is_some_and(f64::is_finite), "{}", report["uncertainty"]);
    // The same photo saved as MATLAB v7.3 (HDF5, chunked and deflated as `save -v7.3` writes it)
    // gives the same scene, bit for bit.
    let m = penumbra::io::mat::read(&d.join("real.mat"), None).unwrap();
    let mut options = hdf5_pure::mat::Options::default();
    options.compression = hdf5_pure::mat::Compression::Deflate { level: 3, shuffle: true };
    options.libver = hdf5_pure::LibVer::V110;
    let mut builder = hdf5_pure::mat::MatBuilder::new(options);
    // Back to MATLAB's column-major order of its size (1 x 128 x 128 x 3).
    let (s0, s1, s2, s3) = (m.shape[0], m.shape[1], m.shape[2], m.shape[3]);
    let column_major: Vec<f32> = (0..s3).flat_map(|l| (0..s2).flat_map(move |k| (0..s1).flat_map(move |j| (0..s0).map(move |i| ((i, j), (k, l))))))
        .map(|((i, j), (k, l))| m.data[((i * s1 + j) * s2 + k) * s3 + l] as f32).collect();
    builder.write_f32("measurement", &m.shape, &column_major).unwrap();
    let v73 = dir.join("real-v73.mat");
    std::fs::write(&v73, builder.finish().unwrap()).unwrap();
    let rec73 = dir.join("rec73");
    run_ok(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(&v73).args(["--orientation", "image", "--out"]).arg(&rec73));
    assert_eq!(std::fs::read(rec73.join("scene.npy")).unwrap(), std::fs::read(rec.join("scene.npy")).unwrap(), "v7.3 and v5 files give the same scene");
    // Total variation with non-negativity on the same physics: measured 0.857 / 14.74 dB
    // against the Gaussian's 0.851 / 14.51 (at 2 x 2 sub-samples: 0.863 / 14.89 against 0.846 /
    // 14.37). The runs are deterministic; the margins are under half the measured gains.
    let tv = dir.join("tv");
    run_ok(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(d.join("real.mat")).args(["--orientation", "image", "--prior", "tv", "--no-error-bars", "--out"]).arg(&tv));
    assert!(!tv.join("stddev.npy").exists(), "--no-error-bars leaves them out");
    let st = score(&tv.join("scene.npy"), &d.join("smile.jpg"));
    let (r_tv, psnr_tv) = (st["correlation"].as_f64().unwrap(), st["psnr_affine_db"].as_f64().unwrap());
    eprintln!("real case, --prior tv: r {r_tv:.3}, {psnr_tv:.2} dB");
    assert!(r_tv >= r + 0.003 && psnr_tv >= psnr + 0.1, "TV r {r_tv} / {psnr_tv} dB against {r} / {psnr} dB");
    // Non-negativity alone (no weight to choose): measured 0.862 / 14.86 dB, above TV's.
    let nonneg = dir.join("nonneg");
    run_ok(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(d.join("real.mat")).args(["--orientation", "image", "--prior", "nonneg", "--no-error-bars", "--out"]).arg(&nonneg));
    let sn = score(&nonneg.join("scene.npy"), &d.join("smile.jpg"));
    let (r_nn, psnr_nn) = (sn["correlation"].as_f64().unwrap(), sn["psnr_affine_db"].as_f64().unwrap());
    eprintln!("real case, --prior nonneg: r {r_nn:.3}, {psnr_nn:.2} dB");
    assert!(r_nn >= r + 0.005 && psnr_nn >= psnr + 0.15, "non-negative r {r_nn} / {psnr_nn} dB against {r} / {psnr} dB");
    std::fs::remove_dir_all(&dir).ok();
}

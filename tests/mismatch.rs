//! `penumbra check-mismatch` end to end: the table's numbers (measured: ambient 19.68 -> 20.28 dB
//! against 20.29 matched, emitter 18.95 -> 20.03 against 20.03 (20.06 fitted to the capture
//! alone, cos^1.12 x cos^16.87), pose 1 cm 20.26 -> 16.61 and
//! 19.84 with the fitted pose (1.8 mm off in depth), the
//! noise level under model error 15.26 dB by the evidence, 15.62 by cross-validation, 15.69 at
//! the best level in hindsight, wall gain 17.52 -> 19.78 against 20.18 by the flat field, photon noise 19.57 ->
//! 19.65 against 19.69 by the fitted Poisson-Gaussian weights, blur of 1.5 cells 14.52 -> 18.50
//! against 18.50 by the fitted blur of 1.45 cells, LCD cells' area 15.66 -> 19.50 with 4 x 4
//! sub-samples chosen from the geometry against 19.55 with the true 6 x 6).

mod common;
use common::{bin, run_ok, tmp};

#[test]
fn mitigations_win_back_what_their_mismatches_cost() {
    let dir = tmp("mismatch");
    let out = dir.join("m");
    run_ok(bin().args(["check-mismatch", "--out"]).arg(&out));
    let rows: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("mismatch.json")).unwrap()).unwrap();
    let get = |name: &str| rows.as_array().unwrap().iter().find(|r| r["name"] == name).unwrap_or_else(|| panic!("{name} missing")).clone();
    let f = |r: &serde_json::Value, k: &str| r[k].as_f64().unwrap();
    for name in ["ambient", "emitter", "emitter (capture)", "pose", "wall gain", "blur", "LCD cell area"] {
        let r = get(name);
        assert!(f(&r, "matched_db") - f(&r, "mismatched_db") > 0.3, "{name}: the mismatch costs something: {r}");
        assert!(f(&r, "recovered_fraction") >= 0.5, "{name}: at least half won back: {r}");
    }
    // Photon noise fitted as white costs little here (0.12 dB: the shadows' contrast is low),
    // so only: the weights do not hurt, and win back something.
    let photon = get("photon noise");
    assert!(f(&photon, "mitigated_db") > f(&photon, "mismatched_db"), "{photon}");
    assert!(f(&photon, "matched_db") >= f(&photon, "mismatched_db"), "{photon}");
    let blur = get("blur");
    assert!(f(&blur, "recovered_fraction") >= 0.8, "the fitted blur is about the true one (measured 1.45 of 1.5 cells, 100 %): {blur}");
    let pose = get("pose");
    assert!(f(&pose, "matched_db") - f(&pose, "mismatched_db") > 1.0, "1 cm of pose costs more than 1 dB: {pose}");
    // When the misfit is model error (a 50 dB capture, blur and emitter unmodelled) the
    // evidence under-regularises (measured: lambda 1.4e-3, 15.26 dB, against 1e-2, 15.69 dB in
    // hindsight, seeds 1-5) and block cross-validation wins most of it back (4.9e-3, 15.61-15.62:
    // 80-84 %), as on the real photo (docs/real-data.md). Its "matched" is the best level in
    // hindsight, so no level choice can exceed it by more than the scan's quarter-decade step.
    let reg = get("regularisation");
    assert!(f(&reg, "matched_db") - f(&reg, "mismatched_db") > 0.2, "the evidence's level costs something here: {reg}");
    assert!(f(&reg, "recovered_fraction") >= 0.5, "cross-validation wins back at least half: {reg}");
    assert!(f(&reg, "mitigated_db") <= f(&reg, "matched_db") + 0.05, "{reg}");
    std::fs::remove_dir_all(&dir).ok();
}

/// Ambient light (`simulate --ambient 0.2`: 20 % of the mean plus a gradient) where no
/// cross-validation runs (conjugate gradients, the marginal likelihood's level): `--background
/// auto` fits a plane per channel where the information criterion says the data pay for it
/// (measured on the small rig, K = 1000, 30 dB: 21.07 dB against 20.36 with `--background
/// none`), and none without the ambient light (21.18 dB, as `--background none`).
#[test]
fn the_iterative_path_fits_the_rooms_light_by_default() {
    let dir = tmp("cg-ambient");
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let rig = root.join("calibration/small-rig.json");
    let solve = |sim: &std::path::Path, name: &str, extra: &[&str]| -> serde_json::Value {
        let out = dir.join(name);
        run_ok(bin().arg("reconstruct").arg("--rig").arg(&rig).arg("--observation").arg(sim.join("observation.npy")).arg("--ground-truth").arg(sim.join("lightfield.npy")).args(["--components", "1000", "--solver", "cg", "--views", "none", "--no-error-bars"]).args(extra).arg("--out").arg(&out));
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap()
    };
    let simulated = |name: &str, ambient: &str| {
        let sim = dir.join(name);
        run_ok(bin().arg("simulate").arg("--rig").arg(&rig).arg("--scene").arg(root.join("fixtures/two-squares.scene.json")).args(["--obs-psnr", "30", "--ambient", ambient, "--out"]).arg(&sim));
        sim
    };
    let lit = simulated("lit", "0.2");
    let (auto, none) = (solve(&lit, "auto", &[]), solve(&lit, "none", &["--background", "none"]));
    let psnr = |r: &serde_json::Value| r["psnr_db"].as_f64().unwrap();
    let mode = |r: &serde_json::Value| r["noise_mode"].as_str().unwrap().to_string();
    eprintln!("conjugate gradients under ambient light: background auto {:.2} dB, none {:.2} dB", psnr(&auto), psnr(&none));
    assert_eq!(auto["background_order"].as_u64(), Some(1), "{}", mode(&auto));
    assert!(mode(&auto).contains("marginal likelihood") && mode(&auto).ends_with("background of degree 1 (information criterion)"), "{}", mode(&auto));
    assert!(psnr(&auto) > psnr(&none) + 0.4, "{} against {}", psnr(&auto), psnr(&none));
    let dark = simulated("dark", "0");
    let plain = solve(&dark, "plain", &[]);
    assert!(plain["background_order"].is_null() && mode(&plain).ends_with("no background (information criterion)"), "{}: {}", plain["background_order"], mode(&plain));
    std::fs::remove_dir_all(&dir).ok();
}

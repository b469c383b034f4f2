//! A real camera's departures from the ideal wall, end to end: `simulate` photographs the wall
//! with an albedo texture, vignetting, blur or photon noise, and `reconstruct` corrects them
//! (--flat-field, --fit-blur, --noise-model). Measured on the demo rig and scene, K = 600, 30 dB:
//! albedo 10 % + vignetting 30 %: 17.84 dB uncorrected, 19.71 with the flat field (ideal wall
//! 20.29); blur 1.5 cells: 14.78 sharp model, 18.74 with the fitted blur (1.45 cells).

mod common;
use common::{assert_clean_error, bin, run, run_ok, tmp};

const RIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/calibration/small-rig.json");
const SCENE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/two-squares.scene.json");

fn report(dir: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap()
}

#[test]
fn a_flat_field_frame_corrects_albedo_and_vignetting() {
    let dir = tmp("camera-flat");
    let sim = dir.join("sim");
    run_ok(bin().args(["simulate", "--rig", RIG, "--scene", SCENE, "--obs-psnr", "30", "--albedo", "0.1", "--vignetting", "0.3", "--out"]).arg(&sim));
    assert!(sim.join("flat-field.npy").exists(), "albedo and vignetting come with a flat-field frame");
    let cam = &report(&sim)["simulated_camera"];
    assert_eq!((cam["albedo"].as_f64(), cam["vignetting"].as_f64()), (Some(0.1), Some(0.3)));
    let solve = |name: &str, extra: &[&str]| {
        let out = dir.join(name);
        run_ok(bin().args(["reconstruct", "--rig", RIG, "--observation"]).arg(sim.join("observation.npy")).arg("--ground-truth").arg(sim.join("lightfield.npy")).args(["--components", "600"]).args(extra).arg("--out").arg(&out));
        report(&out)
    };
    let plain = solve("plain", &[]);
    let flat_arg = sim.join("flat-field.npy");
    let corrected = solve("flat", &["--flat-field", flat_arg.to_str().unwrap()]);
    let (p0, p1) = (plain["psnr_db"].as_f64().unwrap(), corrected["psnr_db"].as_f64().unwrap());
    // Measured 17.84 -> 19.71 dB; the ideal wall gives 20.29.
    assert!(p1 > p0 + 1.0, "flat field {p1} dB against {p0} without");
    assert!(corrected["flat_field"].as_str().unwrap().ends_with("flat-field.npy"));
    // A flat field of the wrong size is refused in one line naming it.
    let bad = dir.join("bad.npy");
    penumbra::io::npy::write_f64(&bad, &[10, 10], &vec![1.0; 100]).unwrap();
    let o = run(bin().args(["reconstruct", "--rig", RIG, "--observation"]).arg(sim.join("observation.npy")).arg("--flat-field").arg(&bad).arg("--out").arg(dir.join("never")));
    assert_clean_error(&o, &["bad.npy"]);
    assert!(!dir.join("never").exists(), "nothing written on a refusal");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_camera_blur_is_fitted_to_the_capture() {
    let dir = tmp("camera-blur");
    let sim = dir.join("sim");
    run_ok(bin().args(["simulate", "--rig", RIG, "--scene", SCENE, "--obs-psnr", "30", "--blur", "1.5", "--out"]).arg(&sim));
    let out = dir.join("rec");
    run_ok(bin().args(["reconstruct", "--rig", RIG, "--observation"]).arg(sim.join("observation.npy")).arg("--ground-truth").arg(sim.join("lightfield.npy")).args(["--components", "600", "--fit-blur", "--out"]).arg(&out));
    let r = report(&out);
    let cells = r["camera_blur_fit"]["camera_blur_cells"].as_f64().unwrap();
    // Measured 1.45 cells (a golden-section search to about 0.02 cells on a 0.5-cell grid).
    assert!((cells - 1.5).abs() < 0.2, "fitted blur {cells} cells");
    // Measured 18.74 dB, the sharp model 14.78.
    assert!(r["psnr_db"].as_f64().unwrap() > 17.5, "{}", r["psnr_db"]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn photon_noise_is_detected_and_white_noise_is_not() {
    let dir = tmp("camera-photons");
    for (name, extra) in [("photons", vec!["--obs-psnr", "40", "--peak-photons", "200"]), ("white", vec!["--obs-psnr", "30"])] {
        let sim = dir.join(name);
        run_ok(bin().args(["simulate", "--rig", RIG, "--scene", SCENE]).args(&extra).arg("--out").arg(&sim));
        let out = dir.join(format!("{name}-rec"));
        run_ok(bin().args(["reconstruct", "--rig", RIG, "--observation"]).arg(sim.join("observation.npy")).args(["--components", "200", "--noise", "evidence", "--out"]).arg(&out));
        let m = &report(&out)["noise_model"];
        let want = if name == "photons" { "poisson-gaussian" } else { "white" };
        assert_eq!(m["model"].as_str(), Some(want), "{name}: {m}");
    }
    // Out-of-range camera settings are refused in one line naming the flag.
    let o = run(bin().args(["simulate", "--rig", RIG, "--scene", SCENE, "--vignetting", "1.5", "--out"]).arg(dir.join("never")));
    assert_clean_error(&o, &["--vignetting"]);
    std::fs::remove_dir_all(&dir).ok();
}

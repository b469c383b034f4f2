//! `penumbra fit-occluder` end to end: a capture simulated through the small rig with its plant
//! moved by (0.30, -0.20, 0.25) in (7.6, 5.1, 6.4 mm), fitted from the rig file. Measured: the
//! fit lands within 0.1 mm of the offset when the capture's visibility sampling is the rig's
//! (docs/pose.md); the test allows the issue's 3 mm.

mod common;
use common::{assert_clean_error, bin, run_ok, tmp};

#[test]
fn fit_occluder_finds_a_moved_plant_and_its_rig_reconstructs() {
    let dir = tmp("fit");
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let stated = root.join("calibration/small-rig.json");
    let mut rig: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&stated).unwrap()).unwrap();
    let truth = [0.30, -0.20, 0.25];
    rig["occluder_pose"] = serde_json::json!({ "translate": truth });
    let moved = dir.join("moved-rig.json");
    std::fs::write(&moved, rig.to_string()).unwrap();
    run_ok(bin().args(["simulate", "--obs-psnr", "30", "--rig"]).arg(&moved).arg("--scene").arg(root.join("fixtures/two-squares.scene.json")).arg("--out").arg(dir.join("sim")));
    let obs = dir.join("sim/observation.npy");
    run_ok(bin().args(["fit-occluder", "--rig"]).arg(&stated).arg("--observation").arg(&obs).arg("--out").arg(dir.join("fit")));
    let pose: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("fit/pose.json")).unwrap()).unwrap();
    let t: Vec<f64> = pose["translate"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let err_mm = (0..3).map(|i| (t[i] - truth[i]).powi(2)).sum::<f64>().sqrt() * 25.4;
    assert!(err_mm < 3.0, "fitted {t:?} against {truth:?}: {err_mm:.2} mm off");
    assert!(pose["score"].as_f64().unwrap() < pose["start_score"].as_f64().unwrap());
    // Every translation's uncertainty is finite, positive and below 3 mm.
    for s in pose["sigma"].as_array().unwrap() {
        let s = s.as_f64().expect("a convex score along every axis");
        assert!(s > 0.0 && s * 25.4 < 3.0, "sigma {s}");
    }
    // Model and capture agree here, so the residual is nearly white noise and the curvature's
    // error bars are barely widened (measured: lag-one correlations 0.03 and 0.02, variance
    // inflation 1.11; each correlation's standard error on this wall is about 0.02).
    let inflation = pose["residual_correlation"]["variance_inflation"].as_f64().expect("the residual at the optimum");
    assert!((1.0..1.5).contains(&inflation), "variance inflation {inflation}");
    assert_eq!(pose["curves"].as_array().unwrap().len(), 3);
    assert!(dir.join("fit/score-curves.png").exists());
    // The fitted rig is a rig: it loads (its mesh-free plant needs no path) and reconstructs.
    run_ok(bin().args(["reconstruct", "--components", "300", "--rig"]).arg(dir.join("fit/fitted-rig.json")).arg("--observation").arg(&obs).arg("--out").arg(dir.join("rec")));
    assert!(dir.join("rec/report.json").exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn fit_occluder_refuses_an_open_rig_and_a_bad_search() {
    let dir = tmp("refuse");
    let rig = dir.join("open.json");
    std::fs::write(&rig, r#"{"units":"inches","distance":45,"wall":{"width":36,"height":24,"cells":[30,20]},"scene":{"width":14,"height":14,"cells":[4,4]},"depth_range":[0,0]}"#).unwrap();
    let obs = dir.join("obs.npy");
    let zeros = vec![0.0f64; 600];
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    let header = "{'descr': '<f8', 'fortran_order': False, 'shape': (20, 30), }";
    let pad = 64 - (10 + header.len() + 1) % 64;
    let h = format!("{header}{}\n", " ".repeat(pad % 64));
    bytes.extend((h.len() as u16).to_le_bytes());
    bytes.extend(h.as_bytes());
    zeros.iter().for_each(|v| bytes.extend(v.to_le_bytes()));
    std::fs::write(&obs, bytes).unwrap();
    let out = common::run(bin().args(["fit-occluder", "--rig"]).arg(&rig).arg("--observation").arg(&obs).arg("--out").arg(dir.join("o")));
    assert_clean_error(&out, &["no occluder"]);
    assert!(!dir.join("o").exists(), "nothing left looking complete");
    let out = common::run(bin().args(["fit-occluder", "--search", "1,2", "--rig"]).arg(&rig).arg("--observation").arg(&obs).arg("--out").arg(dir.join("o")));
    assert_clean_error(&out, &["--search"]);
    std::fs::remove_dir_all(&dir).ok();
}

/// A fit never ends on a pose its own score likes less than the rig file's: on the sphere cloud
/// (`check-pose --occluder spheres`, seed 1, 30 dB) the refinement once ended 10.4 units above
/// the stated pose's score, 23 mm off; the stated pose is now the fallback.
#[test]
fn a_pose_fit_never_ends_scoring_worse_than_the_stated_pose() {
    let dir = tmp("check-pose-spheres");
    run_ok(bin().args(["check-pose", "--occluder", "spheres", "--trials", "2", "--obs-psnr", "30", "--out"]).arg(dir.join("cp")));
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("cp/check-pose.json")).unwrap()).unwrap();
    let trials = report["trials"].as_array().unwrap();
    assert_eq!(trials.len(), 2);
    for t in trials {
        let gain = t["score_gain"].as_f64().expect("a capture fit's score gain");
        assert!(gain >= 0.0, "the fit scores {gain:.2} below the stated pose: {t}");
        assert!(t["variance_inflation"].as_f64().is_some_and(|v| v >= 1.0), "{t}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

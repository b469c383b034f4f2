//! `reconstruct --sequence`: a folder of captures re-solved with one calibration, on both solver
//! paths, against the single-capture solve; and its bad inputs.

use std::path::{Path, PathBuf};

mod common;
use common::{assert_clean_error, bin, run, run_ok, tmp, TINY_RIG};

/// Two simulated captures of the tiny rig (different noise), as frames a, b, a again.
fn frames(dir: &Path) -> (PathBuf, PathBuf) {
    let rig = dir.join("rig.json");
    std::fs::write(&rig, TINY_RIG).unwrap();
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/two-squares.scene.json");
    let seq = dir.join("frames");
    std::fs::create_dir_all(&seq).unwrap();
    for (seed, name) in [("4", "00-a.npy"), ("5", "01-b.npy")] {
        let sim = dir.join(format!("sim{seed}"));
        run_ok(bin().args(["simulate", "--rig"]).arg(&rig).arg("--scene").arg(&scene).args(["--obs-psnr", "30", "--seed", seed, "--out"]).arg(&sim));
        std::fs::copy(sim.join("observation.npy"), seq.join(name)).unwrap();
    }
    std::fs::copy(seq.join("00-a.npy"), seq.join("02-a.npy")).unwrap();
    (rig, seq)
}

fn max_relative(a: &[f64], b: &[f64]) -> f64 {
    let scale = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    a.iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs())) / scale
}

#[test]
fn every_frame_is_solved_as_the_single_capture_would_be() {
    let dir = tmp("paths");
    let (rig, seq) = frames(&dir);
    // The first capture alone, with the sequence's noise model (white).
    let single = dir.join("single");
    run_ok(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(seq.join("00-a.npy")).args(["--components", "400", "--noise-model", "white", "--no-error-bars", "--out"]).arg(&single));
    let lf = penumbra::io::npy::read(&single.join("lightfield.npy")).unwrap();
    // lightfield.npy is (Nv, Nu, My, Mx, C): the centre view is wall cell (15, 10).
    let (nu, m, c) = (30, 64, 3);
    let centre = 10 * nu + 15;
    let view: Vec<f64> = lf.data[centre * m * c..(centre + 1) * m * c].to_vec();
    // The third run: the iterative path with a wall background projected out of every frame.
    for (solver, background, tolerance) in [("dense", "auto", 1e-3), ("cg", "auto", 2e-3), ("cg", "0", 2e-3)] {
        let out = dir.join(format!("seq-{solver}-{background}"));
        run_ok(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--sequence").arg(&seq).args(["--components", "400", "--batch", "2", "--solver", solver, "--background", background, "--out"]).arg(&out));
        let s = penumbra::io::npy::read(&out.join("sequence.npy")).unwrap();
        assert_eq!(s.shape, vec![3, 8, 8, 3], "{solver}");
        let frame = |f: usize| s.data[f * m * c..(f + 1) * m * c].to_vec();
        // Frame 0 is the single solve (f32 output); frame 2, the same capture re-solved at frame
        // 0's level with its factor or search directions, is frame 0 to the f32 adjoint (dense)
        // or the CG tolerance; frame 1, another noise draw, is not.
        let first = max_relative(&view, &frame(0));
        let again = max_relative(&frame(0), &frame(2));
        let other = max_relative(&frame(0), &frame(1));
        if solver == "dense" {
            assert!(first < 1e-5, "{solver}: frame 0 against the single solve {first:.2e}");
        }
        assert!(again < tolerance, "{solver}: the repeated capture {again:.2e}");
        assert!(other > 10.0 * tolerance, "{solver}: the other capture {other:.2e}");
        let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("sequence.json")).unwrap()).unwrap();
        let figures = r["frames"].as_array().unwrap();
        assert_eq!(figures.len(), 3);
        assert_eq!(r["files"].as_array().unwrap().len(), 3);
        assert!(r["lambda_relative"].as_f64().unwrap() > 0.0 && r["frames_per_second"].as_f64().unwrap() > 0.0, "{r}");
        assert!(r["solver"].as_str().unwrap().contains(if solver == "dense" { "dense" } else { "conjugate" }), "{}", r["solver"]);
        // The residual of the repeated capture is the first's.
        let sigma = |f: usize| figures[f]["residual_sigma"][0].as_f64().unwrap();
        assert!(sigma(0) > 0.0 && (sigma(2) / sigma(0) - 1.0).abs() < 0.01, "{} {}", sigma(0), sigma(2));
        assert!(out.join("sequence.gif").exists());
        if background == "0" {
            assert_eq!(r["background_order"].as_u64(), Some(0), "{r}");
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_sequences_end_in_one_clear_error_and_leave_nothing() {
    let dir = tmp("bad");
    let rig = dir.join("rig.json");
    std::fs::write(&rig, TINY_RIG).unwrap();
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    std::fs::write(empty.join("notes.txt"), "not a capture").unwrap();
    let out = dir.join("out");
    let o = run(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--sequence").arg(&empty).arg("--out").arg(&out));
    assert_clean_error(&o, &["empty", "no captures"]);
    assert!(!out.exists());
    // A capture of the wrong shape is named.
    let bad = dir.join("bad");
    std::fs::create_dir_all(&bad).unwrap();
    penumbra::io::npy::write_f64(&bad.join("00.npy"), &[20, 30], &vec![1.0; 600]).unwrap();
    penumbra::io::npy::write_f64(&bad.join("01.npy"), &[19, 30], &vec![1.0; 570]).unwrap();
    let o = run(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--sequence").arg(&bad).arg("--out").arg(&out));
    assert_clean_error(&o, &["01.npy"]);
    assert!(!out.exists());
    // So is one holding a NaN, before anything is solved.
    let mut values = vec![1.0; 600];
    values[17] = f64::NAN;
    penumbra::io::npy::write_f64(&bad.join("01.npy"), &[20, 30], &values).unwrap();
    let o = run(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--sequence").arg(&bad).arg("--out").arg(&out));
    assert_clean_error(&o, &["01.npy", "non-finite"]);
    assert!(!out.exists());
    // Options a sequence cannot take are refused up front.
    let o = run(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--sequence").arg(&bad).args(["--prior", "tv", "--out"]).arg(&out));
    assert_clean_error(&o, &["--prior tv"]);
    std::fs::remove_dir_all(&dir).ok();
}

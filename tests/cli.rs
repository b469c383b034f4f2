//! End-to-end tests of the `penumbra` binary: simulate → reconstruct on a tiny rig, the demo, and
//! bad inputs that must end in one clear error line, a non-zero exit and no panic.

use std::path::{Path, PathBuf};

mod common;
use common::{assert_clean_error, bin, run, run_ok, tmp, TINY_RIG};

fn tiny_inputs(dir: &Path) -> (PathBuf, PathBuf) {
    let rig = dir.join("rig.json");
    std::fs::write(&rig, TINY_RIG).unwrap();
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/two-squares.scene.json");
    (rig, scene)
}

fn report(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap()
}

#[test]
fn simulate_then_reconstruct_reports_every_figure() {
    let dir = tmp("pipeline");
    let (rig, scene) = tiny_inputs(&dir);
    let sim = dir.join("sim");
    run_ok(bin().args(["simulate", "--rig"]).arg(&rig).arg("--scene").arg(&scene).args(["--obs-psnr", "30", "--seed", "4", "--out"]).arg(&sim));
    for f in ["observation.npy", "observation-clean.npy", "observation.png", "lightfield.npy", "views.png", "report.json"] {
        assert!(sim.join(f).exists(), "{f} missing");
    }
    let sigma = report(&sim)["simulated_noise_sigma"].as_f64().unwrap();
    assert!(sigma > 0.0);

    let rec = dir.join("rec");
    run_ok(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(sim.join("observation.npy")).arg("--ground-truth").arg(sim.join("lightfield.npy")).args(["--components", "600", "--out"]).arg(&rec));
    let r = report(&rec);
    for key in ["psnr_db", "views_psnr_db", "components", "noise_sigma", "prior_scale", "timings_s", "peak_rss_bytes", "condition_estimate"] {
        assert!(!r[key].is_null(), "report lacks {key}: {r}");
    }
    for stage in ["transport", "basis", "solve", "synthesis", "total"] {
        assert!(r["timings_s"][stage].as_f64().unwrap() >= 0.0);
    }
    let psnr = r["psnr_db"].as_f64().unwrap();
    assert!(psnr > 14.0 && psnr < 60.0, "view PSNR {psnr}");
    assert_eq!(r["views_psnr_db"].as_array().unwrap().len(), 9);
    assert!(r["components"].as_u64().unwrap() <= 600 && r["components"].as_u64().unwrap() >= 599);
    // The estimated noise level is the right order of magnitude (model error adds to it).
    let est = r["noise_sigma"][0].as_f64().unwrap();
    assert!(est > 0.5 * sigma && est < 20.0 * sigma, "estimated {est} vs true {sigma}");
    // The block cross-validation chose the level, and the orientation check found nothing; the
    // same file read as an image (rows reversed) is caught, and its pictures are worse.
    assert!(r["noise_mode"].as_str().unwrap().contains("cross-validation"), "{}", r["noise_mode"]);
    let said = |r: &serde_json::Value| r["warnings"].as_array().unwrap().iter().any(|w| w.as_str().unwrap().contains("--orientation"));
    assert!(!said(&r), "{}", r["warnings"]);
    let flipped = dir.join("flipped");
    run_ok(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(sim.join("observation.npy")).arg("--ground-truth").arg(sim.join("lightfield.npy")).args(["--components", "600", "--orientation", "image", "--out"]).arg(&flipped));
    let f = report(&flipped);
    assert!(said(&f) && f["warnings"].to_string().contains("rows reversed"), "{}", f["warnings"]);
    assert!(f["psnr_db"].as_f64().unwrap() < psnr - 1.0, "flipped {} vs {psnr}", f["psnr_db"]);
    // lightfield.npy is (Nv, Nu, My, Mx, 3).
    let lf = penumbra::io::npy::read(&rec.join("lightfield.npy")).unwrap();
    assert_eq!(lf.shape, vec![20, 30, 8, 8, 3]);

    // The output is not overwritten without --force, and is with it.
    let again = run(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(sim.join("observation.npy")).arg("--out").arg(&rec));
    assert_clean_error(&again, &["--force", "rec"]);
    run_ok(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(sim.join("observation.npy")).args(["--components", "200", "--depth-range", "0,0", "--force", "--out"]).arg(&rec));
    let r2 = report(&rec);
    assert_eq!(r2["components_angular"].as_u64(), Some(0), "one depth: a 2-D reconstruction");
    assert!(r2["psnr_db"].is_null(), "no ground truth given this time");
    // A K that a cosine-sine pair rounds says so; `--components all` keeps every component the
    // grids allow, as many as a request beyond them gets (with its warning), and says nothing.
    let warned = |r: &serde_json::Value, what: &str| r["warnings"].as_array().unwrap().iter().any(|w| w.as_str().unwrap().contains(what));
    assert_eq!(warned(&r, "K = 600 rounded to"), r["components"].as_u64() != Some(600), "{}", r["warnings"]);
    let (all, beyond) = (dir.join("all"), dir.join("beyond"));
    for (out, k) in [(&all, "all"), (&beyond, "100000")] {
        run_ok(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(sim.join("observation.npy")).args(["--components", k, "--depth-range", "0,0", "--out"]).arg(out));
    }
    let (ra, rb) = (report(&all), report(&beyond));
    let k_all = ra["components"].as_u64().unwrap();
    assert!(k_all >= 32 && k_all == rb["components"].as_u64().unwrap(), "{k_all} vs {}", rb["components"]);
    assert!(warned(&rb, &format!("only {k_all} components have non-zero prior variance")), "{}", rb["warnings"]);
    assert!(!warned(&ra, "components") && !warned(&ra, "rounded"), "{}", ra["warnings"]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn demo_runs_and_recovers_the_two_squares() {
    let dir = tmp("demo");
    let out = dir.join("demo");
    run_ok(bin().args(["demo", "--out"]).arg(&out));
    let r = report(&out);
    let psnr = r["psnr_db"].as_f64().unwrap();
    assert!(psnr > 17.5, "demo view PSNR {psnr}");
    // The run's time is the bench's concern (docs/performance.md), not a test's: here only that
    // every stage was timed and the stages fit inside the whole.
    let t = |k: &str| r["timings_s"][k].as_f64().unwrap_or_else(|| panic!("timings_s.{k} missing: {r}"));
    let stages: f64 = ["transport", "basis", "solve", "synthesis"].iter().map(|k| t(k)).sum();
    assert!(stages.is_finite() && stages > 0.0 && stages <= t("total") * 1.01 + 0.05, "stages {stages} s against total {} s", t("total"));
    for f in ["views.png", "truth-views.png", "center-view.png", "epi.png", "parallax.gif", "lightfield.npy"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    // No staging folder is left behind.
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
    std::fs::remove_dir_all(&dir).ok();
}

/// A scene at a single-depth rig's one depth is simulated as one picture (scene.npy, no 4-D
/// light field of identical views), which `reconstruct --ground-truth` takes for its view PSNR;
/// a rig with a depth range refuses it, saying what it needs.
#[test]
fn a_scene_at_the_rigs_one_depth_is_simulated_as_one_picture() {
    let dir = tmp("one-depth");
    let flat = dir.join("flat.json");
    std::fs::write(&flat, TINY_RIG.replace("\"depth_range\":[0,0.5],", "\"depth_range\":[0,0],")).unwrap();
    let scene = dir.join("flat.scene.json");
    std::fs::write(&scene, r#"{"name":"two squares at one depth","planes":[
        {"depth":0.0,"center":[-2.0,1.5],"size":[6.0,6.0],"color":[0.1,0.9,0.1]},
        {"depth":0.0,"center":[3.25,-1.95],"size":[5.0,5.0],"color":[0.9,0.1,0.1]}]}"#).unwrap();
    let sim = dir.join("sim");
    run_ok(bin().args(["simulate", "--rig"]).arg(&flat).arg("--scene").arg(&scene).args(["--obs-psnr", "30", "--seed", "3", "--out"]).arg(&sim));
    assert!(!sim.join("lightfield.npy").exists() && sim.join("scene.png").exists());
    assert!(report(&sim)["views_written"].as_str().unwrap().starts_with("scene"), "{}", report(&sim)["views_written"]);
    let truth = penumbra::io::npy::read(&sim.join("scene.npy")).unwrap();
    assert_eq!(truth.shape, vec![8, 8, 3]);
    // The green square covers cells on the scene's upper left (row 0 at the smallest y).
    let max_green = truth.data.chunks(3).map(|p| p[1]).fold(0.0, f64::max);
    assert!((max_green - 0.9).abs() < 0.05, "green {max_green}");
    let rec = dir.join("rec");
    run_ok(bin().args(["reconstruct", "--rig"]).arg(&flat).arg("--observation").arg(sim.join("observation.npy")).arg("--ground-truth").arg(sim.join("scene.npy")).args(["--components", "200", "--no-error-bars", "--out"]).arg(&rec));
    let psnr = report(&rec)["psnr_db"].as_f64().unwrap();
    eprintln!("one-depth tiny rig: view PSNR {psnr:.2} dB against scene.npy");
    assert!(psnr > 14.0 && psnr < 60.0, "view PSNR {psnr}");
    let (rig, _) = tiny_inputs(&dir);
    let o = run(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(sim.join("observation.npy")).arg("--ground-truth").arg(sim.join("scene.npy")).args(["--components", "200", "--out"]).arg(dir.join("refused")));
    assert_clean_error(&o, &["scene.npy", "(20, 30, 8, 8, C)"]);
    std::fs::remove_dir_all(&dir).ok();
}

/// `--fit-emitter` on a capture of a directional display through a rig file that calls it
/// Lambertian: report.json carries the fitted exponents, and the run uses them.
#[test]
fn reconstruct_fits_the_display_profile_from_the_capture() {
    let dir = tmp("emitter");
    let (_, scene) = tiny_inputs(&dir);
    let directed = dir.join("directed.json");
    std::fs::write(&directed, TINY_RIG.replace("\"depth_range\":[0,0.5],", "\"depth_range\":[0,0],\"emitter\":{\"exponent_x\":0,\"exponent_y\":18},")).unwrap();
    let flat = dir.join("flat.json");
    std::fs::write(&flat, TINY_RIG.replace("\"depth_range\":[0,0.5],", "\"depth_range\":[0,0],")).unwrap();
    let sim = dir.join("sim");
    run_ok(bin().args(["simulate", "--rig"]).arg(&directed).arg("--scene").arg(&scene).args(["--obs-psnr", "40", "--seed", "5", "--views", "none", "--out"]).arg(&sim));
    let rec = dir.join("rec");
    run_ok(bin().args(["reconstruct", "--rig"]).arg(&flat).arg("--observation").arg(sim.join("observation.npy")).args(["--components", "200", "--fit-emitter", "--no-error-bars", "--out"]).arg(&rec));
    let r = report(&rec);
    let fit = &r["emitter_fit"];
    let (px, py) = (fit["exponent_x"].as_f64().unwrap(), fit["exponent_y"].as_f64().unwrap());
    eprintln!("tiny rig, cos^18 display: fitted cos^{px:.2} x, cos^{py:.2} y, {} profiles", fit["curve"].as_array().unwrap().len());
    assert!((py - 18.0).abs() <= 4.0 && px <= 4.0 && fit["kept_lambertian"] == false, "{fit}");
    std::fs::remove_dir_all(&dir).ok();
}

/// A camera's RGGB mosaic at 4 x 4 sensor cells per wall cell (2 x 2 quads of it per cell),
/// binned by `--cfa rggb --bin 2`, gives the reconstruction of the observation itself; without
/// the flags the refusal says how much finer it is.
#[test]
fn a_colour_mosaic_binned_to_the_wall_gives_the_same_reconstruction() {
    let dir = tmp("mosaic");
    let (rig, scene) = tiny_inputs(&dir);
    let sim = dir.join("sim");
    run_ok(bin().args(["simulate", "--rig"]).arg(&rig).arg("--scene").arg(&scene).args(["--obs-psnr", "30", "--seed", "2", "--out"]).arg(&sim));
    let obs = penumbra::io::npy::read(&sim.join("observation.npy")).unwrap();
    let (ny, nx) = (obs.shape[0], obs.shape[1]);
    // Sensor cell (r, c): wall cell (r / 4, c / 4), quad position (r % 2, c % 2); the two greens
    // of a quad and the quads of a block differ by offsets that average out.
    let (h, w) = (4 * ny, 4 * nx);
    let mosaic: Vec<f64> = (0..h * w)
        .map(|k| {
            let (r, c) = (k / w, k % w);
            let v = |ch: usize| obs.data[((r / 4) * nx + c / 4) * 3 + ch];
            let quad_offset = if (r / 2 + c / 2) % 2 == 0 { 0.01 } else { -0.01 };
            match (r % 2, c % 2) {
                (0, 0) => v(0) + quad_offset,
                (1, 1) => v(2) - quad_offset,
                (0, 1) => v(1) + 0.02,
                _ => v(1) - 0.02,
            }
        })
        .collect();
    let raw = dir.join("mosaic.npy");
    penumbra::io::npy::write_f64(&raw, &[h, w], &mosaic).unwrap();
    let args = ["--components", "200", "--depth-range", "0,0", "--no-error-bars", "--out"];
    let direct = dir.join("direct");
    run_ok(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(sim.join("observation.npy")).args(args).arg(&direct));
    let binned = dir.join("binned");
    run_ok(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(&raw).args(["--cfa", "rggb", "--bin", "2"]).args(args).arg(&binned));
    let (a, b) = (penumbra::io::npy::read(&direct.join("scene.npy")).unwrap(), penumbra::io::npy::read(&binned.join("scene.npy")).unwrap());
    assert_eq!(a.shape, b.shape);
    let peak = a.data.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let diff = a.data.iter().zip(&b.data).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    // The binned means equal the observation to rounding (1e-15 relative); the solve amplifies
    // that by its conditioning at most.
    assert!(diff <= 1e-6 * peak, "binned mosaic's scene differs by {diff:.2e} of {peak:.2e}");
    let o = run(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(&raw).arg("--out").arg(dir.join("no-flags")));
    assert_clean_error(&o, &["mosaic.npy", "4x finer", "--bin 4", "--cfa PATTERN --bin 2"]);
    let o = run(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(&raw).args(["--cfa", "rggb", "--bin", "3", "--out"]).arg(dir.join("bad-bin")));
    assert_clean_error(&o, &["mosaic.npy", "--bin 3 does not divide"]);
    let o = run(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(&raw).args(["--cfa", "rgb", "--out"]).arg(dir.join("bad-cfa")));
    assert_clean_error(&o, &["--cfa", "rggb"]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_inputs_end_in_one_clear_error() {
    let dir = tmp("bad");
    let (rig, scene) = tiny_inputs(&dir);
    let out = dir.join("out");
    // Missing rig file.
    let o = run(bin().args(["simulate", "--rig", "/nonexistent/rig.json", "--scene"]).arg(&scene).arg("--out").arg(&out));
    assert_clean_error(&o, &["/nonexistent/rig.json"]);
    // Occluder behind the wall, malformed JSON, unknown units.
    for (bad, field) in [
        (TINY_RIG.replace("\"min\":[-8,-6,15]", "\"min\":[-8,-6,-5]"), "occluders[0]"),
        (TINY_RIG.replace("\"distance\":45,", "\"distance\":45"), "rig"),
        (TINY_RIG.replace("inches", "cubits"), "cubits"),
        (TINY_RIG.replace("\"cells\":[8,8]", "\"cells\":[0,8]"), "scene.cells"),
    ] {
        let p = dir.join("bad-rig.json");
        std::fs::write(&p, bad).unwrap();
        let o = run(bin().args(["simulate", "--rig"]).arg(&p).arg("--scene").arg(&scene).arg("--out").arg(&out));
        assert_clean_error(&o, &["bad-rig.json", field]);
    }
    // Observations of the wrong shape, with NaN, and not .npy at all.
    let obs = dir.join("obs.npy");
    penumbra::io::npy::write_f64(&obs, &[5, 7, 3], &vec![0.0; 105]).unwrap();
    let o = run(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(&obs).arg("--out").arg(&out));
    assert_clean_error(&o, &["obs.npy", "shape", "(20, 30, 3)"]);
    let mut v = vec![0.5; 20 * 30 * 3];
    v[7] = f64::NAN;
    penumbra::io::npy::write_f64(&obs, &[20, 30, 3], &v).unwrap();
    let o = run(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(&obs).arg("--out").arg(&out));
    assert_clean_error(&o, &["obs.npy", "NaN"]);
    std::fs::write(&obs, b"garbage").unwrap();
    let o = run(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(&obs).arg("--out").arg(&out));
    assert_clean_error(&o, &["obs.npy"]);
    // Bad option values.
    let o = run(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(&obs).args(["--noise", "loud", "--out"]).arg(&out));
    assert_clean_error(&o, &["--noise"]);
    for (flag, value) in [("--background", "7"), ("--orientation", "upside-down"), ("--components", "many")] {
        let o = run(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(&obs).args([flag, value, "--out"]).arg(&out));
        assert_clean_error(&o, &[flag]);
    }
    // A transposed orientation expects the array transposed (30 x 20 here): the shape is named.
    penumbra::io::npy::write_f64(&obs, &[20, 30, 3], &vec![0.5; 1800]).unwrap();
    let o = run(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(&obs).args(["--orientation", "image-transposed", "--out"]).arg(&out));
    assert_clean_error(&o, &["obs.npy", "shape"]);
    // score: a scene of the wrong shape, a picture that is not one.
    let flat = dir.join("flat.npy");
    penumbra::io::npy::write_f64(&flat, &[20, 30], &vec![0.5; 600]).unwrap();
    let o = run(bin().args(["score", "--scene"]).arg(&flat).arg("--truth").arg(&obs));
    assert_clean_error(&o, &["flat.npy", "(My, Mx, 3)"]);
    let scene_npy = dir.join("scene.npy");
    penumbra::io::npy::write_f64(&scene_npy, &[4, 4, 3], &vec![0.5; 48]).unwrap();
    let not_a_picture = dir.join("not-a-picture.png");
    std::fs::write(&not_a_picture, b"this is text, not a PNG").unwrap();
    let o = run(bin().args(["score", "--scene"]).arg(&scene_npy).arg("--truth").arg(&not_a_picture));
    assert_clean_error(&o, &["not-a-picture.png", "picture"]);
    // Unwritable output path.
    penumbra::io::npy::write_f64(&obs, &[20, 30, 3], &vec![0.5; 1800]).unwrap();
    let o = run(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(&obs).args(["--out", "/proc/penumbra-cannot-write/out"]));
    assert_clean_error(&o, &["/proc"]);
    // A ground truth whose channels do not match the observation's.
    let mono = dir.join("mono.npy");
    penumbra::io::npy::write_f64(&mono, &[20, 30], &vec![0.5; 600]).unwrap();
    let truth = dir.join("truth.npy");
    penumbra::io::npy::write_f64(&truth, &[20, 30, 8, 8, 3], &vec![0.5; 20 * 30 * 64 * 3]).unwrap();
    let o = run(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(&mono).arg("--ground-truth").arg(&truth).arg("--out").arg(&out));
    assert_clean_error(&o, &["truth.npy", "channels"]);
    // A header that claims far more values than the file holds.
    let mut bytes = std::fs::read(&mono).unwrap();
    let text = String::from_utf8_lossy(&bytes).replace("(20, 30)", "(99999, 99)");
    bytes = text.into_bytes();
    std::fs::write(&mono, &bytes).unwrap();
    let o = run(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(&mono).arg("--out").arg(&out));
    assert_clean_error(&o, &["mono.npy"]);
    // A rig far too large for memory is refused up front with the estimate.
    let huge = dir.join("huge.json");
    std::fs::write(&huge, TINY_RIG.replace("[30,20]", "[2000,2000]").replace("[8,8]", "[100,100]")).unwrap();
    let o = run(bin().args(["simulate", "--rig"]).arg(&huge).arg("--scene").arg(&scene).arg("--out").arg(&out));
    // Its advice is what simulate can change (it has no solver options).
    assert_clean_error(&o, &["GB", "coarser wall or scene cells"]);
    assert!(!String::from_utf8_lossy(&o.stderr).contains("--solver"), "{}", String::from_utf8_lossy(&o.stderr));
    // The working folder is never an output folder, even with --force.
    let o = run(bin().current_dir(&dir).args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(&obs).args(["--force", "--out", "."]));
    assert_clean_error(&o, &["--out"]);
    assert!(rig.exists() && obs.exists(), "inputs survive");
    // Nothing half-written was left anywhere.
    assert!(!out.exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn check_stability_prints_a_table_and_writes_json() {
    let dir = tmp("stability");
    let out = dir.join("stab");
    let o = run_ok(bin().args(["check-stability", "--out"]).arg(&out));
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(table.lines().next().unwrap().starts_with("case"));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("stability.json")).unwrap()).unwrap();
    let cases = v.as_array().unwrap();
    assert_eq!(cases.len(), 20);
    assert!(cases.iter().all(|c| c["finite"] == true));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn iterative_and_dense_solvers_agree_from_the_command_line() {
    let dir = tmp("solvers");
    let (rig, scene) = tiny_inputs(&dir);
    let sim = dir.join("sim");
    run_ok(bin().args(["simulate", "--rig"]).arg(&rig).arg("--scene").arg(&scene).args(["--obs-psnr", "30", "--out"]).arg(&sim));
    let psnr = |solver: &str| {
        let out = dir.join(solver);
        run_ok(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(sim.join("observation.npy")).arg("--ground-truth").arg(sim.join("lightfield.npy"))
            .args(["--components", "400", "--solver", solver, "--cg-tolerance", "1e-6", "--out"]).arg(&out));
        report(&out)
    };
    let (dense, cg) = (psnr("dense"), psnr("cg"));
    assert!(dense["solver"].as_str().unwrap().starts_with("dense"));
    assert!(cg["solver"].as_str().unwrap().starts_with("conjugate gradients"));
    assert!(cg["iterative"]["converged"].as_bool().unwrap(), "{}", cg["iterative"]);
    // K = 400 is inside the leading block: the noise level is chosen on the same problem, so
    // the two paths solve the same system and agree closely.
    let (d, c) = (dense["psnr_db"].as_f64().unwrap(), cg["psnr_db"].as_f64().unwrap());
    assert!((d - c).abs() < 0.05, "dense {d} dB vs cg {c} dB");
    let o = run(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(sim.join("observation.npy")).args(["--solver", "cg", "--cg-tolerance", "2", "--out"]).arg(dir.join("bad")));
    assert_clean_error(&o, &["--cg-tolerance"]);
}

#[test]
fn bench_writes_records_and_a_plot() {
    let dir = tmp("bench");
    let out = dir.join("bench");
    run_ok(bin().args(["bench", "--scale", "small", "--components", "300,2400", "--tolerances", "1e-3", "--repeats", "1", "--pose-fit", "--out"]).arg(&out));
    let b: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("bench.json")).unwrap()).unwrap();
    let runs = b["runs"].as_array().unwrap();
    // Dense and CG at both K, and non-negativity and TV (dense + --prior nonneg / tv) at K = 300
    // only (the small scale runs them up to K = 1000).
    assert_eq!(runs.len(), 6, "dense and cg at two K, nonneg and tv at one");
    for prior in ["nonneg", "tv"] {
        let at: Vec<_> = runs.iter().filter(|r| r["config"]["solver"] == prior).collect();
        assert_eq!(at.len(), 1, "{prior}");
        assert_eq!(at[0]["config"]["components"], 300, "{prior}");
    }
    for r in runs {
        let psnr = r["psnr_db"].as_f64().unwrap();
        assert!(psnr > 15.0 && psnr < 30.0, "{r}");
        let s = &r["seconds"];
        let sum: f64 = ["transport", "basis", "solve", "synthesis"].iter().map(|k| s[k].as_f64().unwrap()).sum();
        assert!((sum - s["total"].as_f64().unwrap()).abs() < 1e-6 * sum.max(1.0), "stages add up: {s}");
        assert!(r["peak_rss_bytes"].as_u64().unwrap() > 1 << 20);
    }
    // The largest K above the leading block runs real iterations, and its re-solve is recorded.
    let cg = runs.iter().find(|r| r["config"]["solver"] == "cg" && r["config"]["components"] == 2400).unwrap();
    assert!(cg["iterations"].as_u64().unwrap() >= 1);
    assert!(cg["resolve"]["psnr_db"].as_f64().unwrap() > 15.0, "{}", cg["resolve"]);
    assert!(cg["resolve"]["sequence_fps"].as_f64().unwrap() > 0.0, "{}", cg["resolve"]);
    // The largest dense K's re-solve by the first capture's factor: the second capture's views
    // within 0.3 dB of its own full dense solve's (its own noise level; measured 0.02 dB at
    // K = 1000), and the batch of 8 timed; the smaller dense K has none.
    let dense = |k: u64| runs.iter().find(|r| r["config"]["solver"] == "dense" && r["config"]["components"] == k).unwrap();
    let d = &dense(2400)["resolve"];
    assert_eq!(d["iterations"], 0, "{d}");
    assert!((d["psnr_db"].as_f64().unwrap() - d["full_psnr_db"].as_f64().unwrap()).abs() < 0.3, "{d}");
    assert!(d["sequence_fps"].as_f64().unwrap() > 0.0, "{d}");
    assert!(dense(300)["resolve"].is_null(), "{}", dense(300)["resolve"]);
    assert!(b["summary"].as_array().unwrap().iter().any(|s| s.as_str().unwrap().contains("tv takes")), "{}", b["summary"]);
    // The timed pose fit: the occluder 1 cm (0.394 in) off along x. The rig's model samples
    // every LCD cell 4 x 4 (as its geometry asks), the capture's penumbrae are cast from 16 x 16
    // points (a real display's whole cells, to about 0.2 %). Measured: 2.6 mm off (x 1.0, y
    // 0.9, depth 2.2 mm), the views 0.06 dB below the true pose's (docs/pose.md; 5.6 mm with
    // the 8 x 8 captures before session 27, the cell-centre model of session 14 83 mm off in
    // depth). The bounds allow 3.4x the error (x: the issue's 3 mm).
    let fit = &b["pose_fit"];
    let t = &fit["trial"];
    let x_error_mm = (t["fitted_pose"]["translate"][0].as_f64().unwrap() - 0.3937).abs() * 25.4;
    assert!(x_error_mm < 3.0, "{x_error_mm} mm: {fit}");
    assert!(t["translation_error_mm"].as_f64().unwrap() < 9.0, "{fit}");
    assert!(t["fitted_psnr_db"].as_f64().unwrap() > t["true_psnr_db"].as_f64().unwrap() - 0.5, "{fit}");
    assert!(fit["seconds_per_evaluation"].as_f64().unwrap() > 0.0 && fit["trial"]["evaluations"].as_u64().unwrap() > 10, "{fit}");
    // The fit's own translation sigma (curvature, widened for the residual's correlation):
    // measured 1.9 mm against the 2.6 mm error (2.45 mm against 5.6 with 8 x 8 captures); the
    // bounds allow a factor 3 either way and more.
    let sigma_mm = t["sigma_mm"].as_f64().expect("a convex score along every axis");
    assert!(sigma_mm > 0.6 && sigma_mm < 10.0, "{sigma_mm} mm: {fit}");
    assert!(b["summary"].as_array().unwrap().iter().any(|s| s.as_str().unwrap().starts_with("pose fit")), "{}", b["summary"]);
    assert!(!b["summary"].as_array().unwrap().is_empty());
    let png = image::open(out.join("error_vs_time.png")).unwrap();
    assert!(png.width() > 400 && png.height() > 300);
}

#[test]
fn a_run_that_would_not_fit_is_refused_up_front_with_its_estimate() {
    let dir = tmp("memory");
    let (rig, scene) = tiny_inputs(&dir);
    let sim = dir.join("sim");
    run_ok(bin().args(["simulate", "--rig"]).arg(&rig).arg("--scene").arg(&scene).args(["--out"]).arg(&sim));
    // K = 100000 densely on 4x the paper's grids (whose prior has that many components): two
    // K x K matrices of 80 GB each. Refused before the observation is read.
    let big = dir.join("big-rig.json");
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("calibration/paper-rig.json")).unwrap();
    std::fs::write(&big, text.replace("\"cells\": [225, 150]", "\"cells\": [450, 300]").replace("\"cells\": [30, 30]", "\"cells\": [60, 60]")).unwrap();
    let out = dir.join("rec");
    let o = run(bin().args(["reconstruct", "--rig"]).arg(&big).arg("--observation").arg(sim.join("observation.npy")).args(["--components", "100000", "--solver", "dense", "--out"]).arg(&out));
    assert_clean_error(&o, &["would need about", "GB", "--solver cg"]);
    assert!(!out.exists(), "nothing written");
    // The same rig by iterations with its 4-D error bars (about 24.5 GB, 15.6 GB of them the
    // standard deviations): where only the run without them fits, the refusal names the error
    // bars and the flag that leaves them out.
    let budget = penumbra::pipeline::memory_budget_bytes() as f64 / 1e9;
    if (9.5..24.0).contains(&budget) {
        let o = run(bin().args(["reconstruct", "--rig"]).arg(&big).arg("--observation").arg(sim.join("observation.npy")).args(["--components", "100000", "--out"]).arg(&out));
        assert_clean_error(&o, &["error bars", "GB more", "--no-error-bars"]);
        assert!(!out.exists(), "nothing written");
    }
    // The 8x bench (wall 900 x 600, scene 120 x 120, K = 4 x 10^5: about 96 GB) is refused with
    // its estimate in bench.json, where the memory is short (docs/performance.md has the plan).
    if budget < 90.0 {
        let b8 = dir.join("bench-8x");
        run_ok(bin().args(["bench", "--scale", "8x", "--out"]).arg(&b8));
        let b: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(b8.join("bench.json")).unwrap()).unwrap();
        let why = b["runs"][0]["refused"].as_str().unwrap();
        assert!(why.contains("would need about") && why.contains("wall 900 x 600, scene 120 x 120, K = 400000"), "{why}");
    }
}

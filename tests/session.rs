//! Lab sessions end to end through the binary: a simulated recorded session replayed through
//! calibration, capture and reconstruction; an interrupted live calibration (external-command
//! camera and display, stub scripts) resumed without capturing any frame twice; bad sessions.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Output;

mod common;
use common::{assert_clean_error, bin, hand_session, journal_frames, run_ok, same_files, tmp, CALIBRATION_PRODUCTS, TINY_RIG};

use penumbra::io::npy;
use penumbra::rig::Rig;

/// A session simulated on the tiny rig (two squares) with frames of `format`, a `camera`
/// sensor and the `simulate-session` flags `extra`: the rig file and the session folder.
fn simulated(dir: &Path, format: &str, camera: &str, extra: &[&str]) -> (PathBuf, PathBuf) {
    let rig = dir.join("rig.json");
    std::fs::write(&rig, TINY_RIG).unwrap();
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/two-squares.scene.json");
    let sess = dir.join(format!("sess-{format}"));
    run_ok(bin().args(["simulate-session", "--rig"]).arg(&rig).arg("--scene").arg(&scene).args(["--raw", format, "--camera", camera]).args(extra).arg("--out").arg(&sess));
    (rig, sess)
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn replayed_session_calibrates_and_reconstructs_like_the_analytic_transfer() {
    let dir = tmp("replay");
    let (rig, sess) = simulated(&dir, "dng", "256x192", &[]);
    let manifest = json(&sess.join("session.json"));
    let c = &manifest["wall_corners"];
    // A real perspective: the wall's opposite sides are not parallel in the photo.
    let dx = |a: usize, b: usize| c[b][0].as_f64().unwrap() - c[a][0].as_f64().unwrap();
    assert!((dx(0, 1) - dx(3, 2)).abs() > 5.0, "corners {c}");
    assert!(sess.join("impulse/r007-c007.dng").exists() && sess.join("capture-4.dng").exists());

    let out = dir.join("rec");
    let t = std::time::Instant::now();
    run_ok(bin().args(["reconstruct", "--session"]).arg(&sess).arg("--replay").arg(&sess).arg("--ground-truth").arg(sess.join("lightfield.npy")).args(["--components", "600", "--out"]).arg(&out));
    eprintln!("reconstruct --session (calibrate + capture + solve): {:.2} s", t.elapsed().as_secs_f64());

    // Calibrated visibility against the analytic one, over every (scene cell, wall cell) pair.
    let model = penumbra::transport::compute(&Rig::load(&rig).unwrap()).unwrap();
    let vis = npy::read(&out.join("calibration/visibility.npy")).unwrap();
    assert_eq!(vis.shape, vec![20, 30, 8, 8]);
    let same = model.weights.iter().zip(&vis.data).filter(|(w, v)| (**w > 0.0) == (**v > 0.5)).count();
    let agreement = same as f64 / vis.data.len() as f64;
    eprintln!("visibility agreement {:.3}%", 100.0 * agreement);
    assert!(agreement >= 0.98, "agreement {agreement}");
    let transfer = npy::read(&out.join("calibration/transfer.npy")).unwrap();
    assert!(transfer.data.iter().zip(&vis.data).all(|(w, v)| (*w > 0.0) == (*v > 0.0)));
    // The default visibility is fractional: values between 0 and 1 at shadow edges.
    assert!(vis.data.iter().filter(|v| **v > 0.05 && **v < 0.95).count() > vis.data.len() / 100);
    // The display is Lambertian and every LCD cell alike: the emitter fit, its partly shadowed
    // pairs left out, says so (untrimmed, the small rig's fit read cos^-0.14 x cos^0.24 with
    // cell gains 0.94 to 1.04).
    let emitter = &json(&out.join("calibration/calibration.json"))["emitter"];
    let (px, py) = (emitter["profile"]["exponent_x"].as_f64().unwrap(), emitter["profile"]["exponent_y"].as_f64().unwrap());
    let gains: Vec<f64> = emitter["gains"].as_array().unwrap().iter().map(|g| g.as_f64().unwrap()).collect();
    let spread = gains.iter().fold(0.0f64, |a, g| a.max((g - 1.0).abs()));
    eprintln!("emitter cos^{px:.3} x cos^{py:.3}, gains within {spread:.4} of 1");
    assert!(px.abs() < 0.1 && py.abs() < 0.1 && spread < 0.01, "cos^{px} x cos^{py}, gains {spread} from 1");
    assert!(out.join("calibration/masks.png").exists());

    // The processed capture is close to the ideal observation (same units).
    let obs = npy::read(&out.join("capture/observation.npy")).unwrap();
    let ideal = npy::read(&sess.join("observation-ideal.npy")).unwrap();
    assert_eq!(obs.shape, vec![20, 30, 3]);
    let peak = ideal.data.iter().fold(0.0f64, |a, &b| a.max(b));
    let obs_psnr = penumbra::sim::psnr_db(&obs.data, &ideal.data, peak);
    eprintln!("capture vs ideal observation: {obs_psnr:.1} dB");
    assert!(obs_psnr > 30.0, "{obs_psnr} dB");
    // The glint saturates the sensor (it lies in the ignore region, which the mask also covers).
    assert!(json(&out.join("capture/capture.json"))["saturated_pixels"].as_u64().unwrap() > 0);

    // The same observation through the analytic transfer, the LCD cells' area sub-sampled as a
    // rig without `visibility_supersample` has it (the photos integrate over it).
    let analytic = dir.join("analytic");
    let area_rig = dir.join("rig-area.json");
    std::fs::write(&area_rig, TINY_RIG.replace(r#""visibility_supersample":1,"#, "")).unwrap();
    run_ok(bin().args(["reconstruct", "--rig"]).arg(&area_rig).arg("--observation").arg(out.join("capture/observation.npy")).arg("--ground-truth").arg(sess.join("lightfield.npy")).args(["--components", "600", "--out"]).arg(&analytic));
    let p_session = json(&out.join("reconstruction/report.json"))["psnr_db"].as_f64().unwrap();
    let p_analytic = json(&analytic.join("report.json"))["psnr_db"].as_f64().unwrap();
    eprintln!("view PSNR: session {p_session:.2} dB, analytic transfer {p_analytic:.2} dB");
    assert!((p_session - p_analytic).abs() <= 1.0, "session {p_session} dB vs analytic {p_analytic} dB");
    assert!(p_analytic > 15.0, "{p_analytic}");

    // The paper's binary rows from the same frames: a worse model of the wall cells' area
    // averages (every partly lit cell counted whole or not at all).
    let frac = dir.join("binary");
    std::fs::create_dir_all(&frac).unwrap();
    let mut m = manifest.clone();
    m["threshold"]["method"] = "relative".into();
    std::fs::write(frac.join("session.json"), serde_json::to_string(&m).unwrap()).unwrap();
    let frac_out = dir.join("rec-binary");
    run_ok(bin().args(["reconstruct", "--session"]).arg(&frac).arg("--replay").arg(&sess).arg("--ground-truth").arg(sess.join("lightfield.npy")).args(["--components", "600", "--out"]).arg(&frac_out));
    let bv = npy::read(&frac_out.join("calibration/visibility.npy")).unwrap();
    assert!(bv.data.iter().all(|v| *v == 0.0 || *v == 1.0));
    let p_binary = json(&frac_out.join("reconstruction/report.json"))["psnr_db"].as_f64().unwrap();
    eprintln!("view PSNR with binary visibility {p_binary:.2} dB");
    assert!(p_session > p_binary + 0.5, "fraction {p_session} dB vs binary {p_binary} dB");

    // A finished session folder is reused as it is: calibrate again has nothing to do.
    let before = std::fs::read(out.join("calibration/transfer.npy")).unwrap();
    let again = run_ok(bin().args(["calibrate", "--session"]).arg(&sess).arg("--replay").arg(&sess).arg("--out").arg(out.join("calibration")));
    assert!(String::from_utf8_lossy(&again.stderr).contains("nothing to do"));
    assert!(std::fs::read(out.join("calibration/transfer.npy")).unwrap() == before);
    // Another manifest's folder is refused.
    let other = bin().args(["calibrate", "--session"]).arg(&frac).arg("--replay").arg(&sess).arg("--out").arg(out.join("calibration")).output().unwrap();
    assert_clean_error(&other, &["journal.jsonl", "--force"]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn interrupted_live_calibration_resumes_and_captures_nothing_twice() {
    let dir = tmp("resume");
    let (_, sess) = simulated(&dir, "png", "160x120", &[]);
    // A "live" session: the same manifest with a stub camera (copies the recorded frame, logs it)
    // and a stub display (logs the cell).
    let live = dir.join("live");
    std::fs::create_dir_all(&live).unwrap();
    let stub = live.join("camera.sh");
    std::fs::write(&stub, format!("#!/bin/sh\necho \"$1\" >> {log}\ncp {src}/\"$1\" \"$2\"\n", log = live.join("camera.log").display(), src = sess.display())).unwrap();
    let mut m = json(&sess.join("session.json"));
    m["camera"]["backend"] = "command".into();
    m["camera"]["command"] = format!("sh {} {{file}} {{path}}", stub.display()).into();
    m["display"] = serde_json::json!({"backend": "command", "command": format!("echo {{row}} {{col}} {{x}} >> {}", live.join("display.log").display())});
    std::fs::write(live.join("session.json"), serde_json::to_string_pretty(&m).unwrap()).unwrap();
    let frames = m["frames"].as_array().unwrap().iter().filter(|f| f["role"] == "dark" || f["role"] == "impulse").count();
    assert_eq!(frames, 66);

    let cal = dir.join("cal-live");
    let calibrate = |abort: Option<usize>| {
        let mut c = bin();
        c.args(["calibrate", "--session"]).arg(&live).arg("--out").arg(&cal);
        if let Some(n) = abort {
            c.env("PENUMBRA_ABORT_AFTER_FRAMES", n.to_string());
        }
        c.output().unwrap()
    };
    let first = calibrate(Some(20));
    assert!(!first.status.success(), "the abort hook did not fire");
    assert_eq!(journal_frames(&cal).len(), 20);
    assert!(!cal.join("transfer.npy").exists());
    let second = calibrate(Some(25));
    assert!(!second.status.success());
    assert_eq!(journal_frames(&cal).len(), 45);
    ok(calibrate(None));
    let journaled = journal_frames(&cal);
    let mut counts: HashMap<usize, usize> = HashMap::new();
    journaled.iter().for_each(|i| *counts.entry(*i).or_default() += 1);
    assert_eq!(journaled.len(), frames);
    assert!(counts.values().all(|&c| c == 1), "a frame was journaled twice");
    let log = std::fs::read_to_string(live.join("camera.log")).unwrap();
    let mut shot: Vec<&str> = log.lines().collect();
    assert_eq!(shot.len(), frames, "camera ran {} times for {frames} frames", shot.len());
    shot.sort();
    shot.dedup();
    assert_eq!(shot.len(), frames, "a frame was captured twice");
    assert_eq!(std::fs::read_to_string(live.join("display.log")).unwrap().lines().count(), 64);

    // Identical products to an uninterrupted replay.
    let replay = dir.join("cal-replay");
    run_ok(bin().args(["calibrate", "--session"]).arg(&sess).arg("--replay").arg(&sess).arg("--out").arg(&replay));
    same_files(&cal, &replay, CALIBRATION_PRODUCTS, "after the interrupted live calibration");
    // Killed from outside at arbitrary moments until it finishes: the same products, and every
    // frame journaled exactly once.
    let killed = dir.join("cal-killed");
    let mut kills = 0;
    loop {
        let mut child = bin().args(["calibrate", "--session"]).arg(&sess).arg("--replay").arg(&sess).arg("--out").arg(&killed).stderr(std::process::Stdio::piped()).spawn().unwrap();
        std::thread::sleep(std::time::Duration::from_millis(15 + 11 * kills));
        if child.try_wait().unwrap().is_some() {
            ok(child.wait_with_output().unwrap());
            break;
        }
        child.kill().unwrap();
        child.wait().unwrap();
        kills += 1;
        assert!(kills < 60, "never finished");
    }
    eprintln!("calibration finished after {kills} kills");
    let mut journaled = journal_frames(&killed);
    assert_eq!(journaled.len(), frames);
    journaled.sort();
    journaled.dedup();
    assert_eq!(journaled.len(), frames, "a frame was journaled twice");
    same_files(&killed, &replay, CALIBRATION_PRODUCTS, "after kills");

    // The capture stage through the same stub camera.
    let cap = dir.join("cap");
    run_ok(bin().args(["capture", "--session"]).arg(&live).arg("--out").arg(&cap));
    assert_eq!(npy::read(&cap.join("observation.npy")).unwrap().shape, vec![20, 30, 3]);
    std::fs::remove_dir_all(&dir).ok();
}

/// Asserts that a finished run succeeded, showing standard error otherwise.
fn ok(o: Output) -> Output {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    o
}

#[test]
fn bad_sessions_fail_with_one_line_naming_the_file() {
    let dir = tmp("bad");
    let calibrate = |session: &Path, out: &str| bin().args(["calibrate", "--session"]).arg(session).arg("--replay").arg(session.parent().unwrap()).arg("--out").arg(dir.join(out)).output().unwrap();
    // A good hand-written session calibrates.
    let good = dir.join("good");
    std::fs::create_dir_all(&good).unwrap();
    ok(calibrate(&hand_session(&good, [40, 30], |_| {}), "ok"));
    // Wrong frame size.
    let wrong = dir.join("wrong");
    std::fs::create_dir_all(&wrong).unwrap();
    assert_clean_error(&calibrate(&hand_session(&wrong, [20, 10], |_| {}), "w"), &["imp-1-1.npy", "20 x 10"]);
    // A frame the manifest names is missing.
    let missing = dir.join("missing");
    std::fs::create_dir_all(&missing).unwrap();
    let s = hand_session(&missing, [40, 30], |_| {});
    std::fs::remove_file(missing.join("imp-0-1.npy")).unwrap();
    assert_clean_error(&calibrate(&s, "m"), &["imp-0-1.npy"]);
    // Malformed manifests.
    let broken = dir.join("broken");
    std::fs::create_dir_all(&broken).unwrap();
    std::fs::write(broken.join("session.json"), "{\"format\": \"penumbra-session/1\", \"rig\": ").unwrap();
    assert_clean_error(&calibrate(&broken.join("session.json"), "b"), &["session.json", "session"]);
    let crossed = hand_session(&broken, [40, 30], |m| m["wall_corners"] = serde_json::json!([[4, 27], [37, 2], [36, 28], [3, 3]]));
    assert_clean_error(&calibrate(&crossed, "c"), &["session.json", "wall_corners"]);
    let outside = hand_session(&broken, [40, 30], |m| m["frames"][4]["row"] = 5.into());
    assert_clean_error(&calibrate(&outside, "r"), &["session.json", "frames[4].row"]);
    let off_frame = hand_session(&broken, [40, 30], |m| m["wall_corners"] = serde_json::json!([[400, 270], [436, 280], [437, 200], [403, 203]]));
    assert_clean_error(&calibrate(&off_frame, "o"), &["session.json", "wall_corners", "inside the frame"]);
    let no_format = hand_session(&broken, [40, 30], |m| m["format"] = "v0".into());
    assert_clean_error(&calibrate(&no_format, "f"), &["session.json", "format"]);
    // A live run of a recorded session says how to replay it.
    let live = bin().args(["calibrate", "--session"]).arg(good.join("session.json")).arg("--out").arg(dir.join("l")).output().unwrap();
    assert_clean_error(&live, &["camera.backend", "--replay"]);
    // Device backends of a build without their cargo feature say which feature to add.
    let live = |edit: fn(&mut serde_json::Value), out: &str| {
        let d = dir.join(out);
        std::fs::create_dir_all(&d).unwrap();
        let s = hand_session(&d, [40, 30], edit);
        bin().args(["calibrate", "--session"]).arg(&s).arg("--out").arg(d.join("out")).output().unwrap()
    };
    if !cfg!(feature = "camera") {
        assert_clean_error(&live(|m| m["camera"] = serde_json::json!({"backend": "nokhwa", "device": "/dev/video0"}), "nk"), &["camera.backend", "--features camera"]);
    }
    if !cfg!(feature = "window") {
        let window = |m: &mut serde_json::Value| {
            m["camera"] = serde_json::json!({"backend": "command", "command": "true"});
            m["display"] = serde_json::json!({"backend": "window", "monitor": 0});
        };
        assert_clean_error(&live(window, "win"), &["display.backend", "--features window"]);
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// A display the rig file calls Lambertian but that emits cos^1 along x and cos^18 along y (a
/// published LCD model): calibration measures the profile from its impulse frames (measured on
/// the small rig: 0.92 and 17.79) and the reconstruction uses it.
#[test]
fn calibration_measures_a_directional_display() {
    let dir = tmp("emitter");
    // The display photographed is directional; the session's rig states no emitter profile.
    let (_, sess) = simulated(&dir, "png", "256x192", &["--emitter", "1,18"]);
    assert!(json(&sess.join("session.json"))["rig"]["emitter"].is_null());
    let cal = dir.join("cal");
    run_ok(bin().args(["calibrate", "--session"]).arg(&sess).arg("--replay").arg(&sess).arg("--out").arg(&cal));
    let fit = &json(&cal.join("calibration.json"))["emitter"];
    let (px, py) = (fit["profile"]["exponent_x"].as_f64().unwrap(), fit["profile"]["exponent_y"].as_f64().unwrap());
    eprintln!("measured emitter: cos^{px:.2} x, cos^{py:.2} y, log residual {}", fit["rms_log_residual"]);
    assert!((px - 1.0).abs() < 0.4 && (py - 18.0).abs() < 1.8, "px {px}, py {py}");
    let gains = fit["gains"].as_array().unwrap();
    assert_eq!(gains.len(), 64);
    assert!(gains.iter().all(|g| (g.as_f64().unwrap() - 1.0).abs() < 0.1), "{gains:?}");
    // The finished calibration loads with the same profile (a second run has nothing to do).
    run_ok(bin().args(["calibrate", "--session"]).arg(&sess).arg("--replay").arg(&sess).arg("--out").arg(&cal));
    std::fs::remove_dir_all(&dir).ok();
}

/// The display's profile from only five impulse frames (the scene's corners and centre, a
/// few-impulse session): the frames' unoccluded wall cells pin both exponents, and the fitted
/// calibration carries the profile (the cells' own gains stay 1: they do not carry to the cells
/// that were not lit).
#[test]
fn a_few_impulse_calibration_measures_the_display_profile() {
    let dir = tmp("emitter-few");
    // The display photographed is directional (`--emitter`); the session's rig says nothing.
    let (_, sess) = simulated(&dir, "png", "256x192", &["--impulses", "corners", "--emitter", "1,18"]);
    let manifest = json(&sess.join("session.json"));
    assert_eq!(manifest["calibration"], "fit");
    assert!(manifest["rig"]["emitter"].is_null(), "{}", manifest["rig"]);
    let cal = dir.join("cal");
    run_ok(bin().args(["calibrate", "--session"]).arg(&sess).arg("--replay").arg(&sess).arg("--out").arg(&cal));
    let fit = &json(&cal.join("calibration.json"))["emitter"];
    let (px, py) = (fit["profile"]["exponent_x"].as_f64().unwrap(), fit["profile"]["exponent_y"].as_f64().unwrap());
    eprintln!("measured from 5 frames: cos^{px:.2} x, cos^{py:.2} y, log residual {}", fit["rms_log_residual"]);
    assert!((px - 1.0).abs() < 0.25 && (py - 18.0).abs() < 1.0, "px {px}, py {py}"); // measured 1.00, 17.97
    assert!(fit["gains"].as_array().unwrap().iter().all(|g| g.as_f64() == Some(1.0)));
    std::fs::remove_dir_all(&dir).ok();
}

/// Few-impulse calibration: a session of five impulse frames (the scene's corners and centre),
/// photographed with the occluder 7.6 mm, -5.1 mm and 6.4 mm off the rig file's pose (small rig,
/// plant). `calibrate` fits the pose to the frames (measured: within 0.2 mm) and the
/// reconstruction with it beats the stated pose's (measured: 15.53 against 14.54 dB at K = 600;
/// 15.49 with the true pose).
#[test]
fn few_impulse_calibration_fits_the_occluders_pose() {
    let dir = tmp("few-impulses");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let rig = root.join("calibration/small-rig.json");
    let scene = root.join("fixtures/two-squares.scene.json");
    let sess = dir.join("sess");
    run_ok(bin().args(["simulate-session", "--rig"]).arg(&rig).arg("--scene").arg(&scene).args(["--raw", "png", "--camera", "320x240", "--impulses", "corners", "--pose-error=0.30,-0.20,0.25", "--out"]).arg(&sess));
    let manifest = json(&sess.join("session.json"));
    assert_eq!(manifest["calibration"], "fit");
    let impulses = manifest["frames"].as_array().unwrap().iter().filter(|f| f["role"] == "impulse").count();
    assert_eq!(impulses, 5);

    let out = dir.join("rec");
    run_ok(bin().args(["reconstruct", "--session"]).arg(&sess).arg("--replay").arg(&sess).arg("--ground-truth").arg(sess.join("lightfield.npy")).args(["--components", "600", "--out"]).arg(&out));
    let report = json(&out.join("calibration/calibration.json"));
    assert_eq!(report["mode"], "fit");
    assert_eq!(report["impulse_frames"], 5);
    let pose = &report["pose"];
    let t: Vec<f64> = pose["translate"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let err = ((t[0] - 0.30).powi(2) + (t[1] + 0.20).powi(2) + (t[2] - 0.25).powi(2)).sqrt();
    eprintln!("fitted pose {t:?}: {:.2} mm from the truth; sigma {}", err * 25.4, pose["sigma"]);
    assert!(err * 25.4 < 1.0, "fitted {t:?}: {:.2} mm off", err * 25.4);
    assert!(pose["score"].as_f64().unwrap() < pose["start_score"].as_f64().unwrap());
    let vis = npy::read(&out.join("calibration/visibility.npy")).unwrap();
    assert_eq!(vis.shape, vec![40, 60, 14, 14]);

    // The stated pose on the same processed capture.
    let stated = dir.join("stated");
    run_ok(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(out.join("capture/observation.npy")).arg("--ground-truth").arg(sess.join("lightfield.npy")).args(["--components", "600", "--out"]).arg(&stated));
    let p_fit = json(&out.join("reconstruction/report.json"))["psnr_db"].as_f64().unwrap();
    let p_stated = json(&stated.join("report.json"))["psnr_db"].as_f64().unwrap();
    eprintln!("view PSNR: fitted pose {p_fit:.2} dB, stated pose {p_stated:.2} dB");
    assert!(p_fit > p_stated + 0.5, "fitted {p_fit:.2} dB, stated {p_stated:.2} dB");

    // A finished calibration loads its pose again (nothing to do), and a per-cell session
    // missing cells still says what to do.
    let cal = out.join("calibration");
    let again = run_ok(bin().args(["calibrate", "--session"]).arg(&sess).arg("--replay").arg(&sess).arg("--out").arg(&cal));
    assert!(String::from_utf8_lossy(&again.stderr).contains("nothing to do"));
    let mut per_cell = manifest.clone();
    per_cell.as_object_mut().unwrap().remove("calibration");
    std::fs::write(sess.join("session.json"), serde_json::to_string(&per_cell).unwrap()).unwrap();
    let refused = bin().args(["calibrate", "--session"]).arg(&sess).arg("--replay").arg(&sess).arg("--out").arg(dir.join("cal2")).output().unwrap();
    assert_clean_error(&refused, &["session.json", "no impulse frame for scene cell", "\"calibration\": \"fit\""]);
    std::fs::remove_dir_all(&dir).ok();
}

/// Flat-field frames (tiny rig, Lambertian display, the photos with a 10 % albedo texture and
/// 30 % vignetting): calibrate measures the wall's gain and writes it; applied (the manifest's
/// `apply_flat_field`, the default), the emitter fit no longer mistakes the vignetting for a
/// directional display (measured on the small rig: cos^1.95 x cos^1.15 left out, cos^-0.02 x
/// cos^-0.01 applied) and the reconstruction is better than with the gain left out.
#[test]
fn flat_field_frames_measure_the_walls_gain() {
    let dir = tmp("flat");
    let (_, sess) = simulated(&dir, "png", "256x192", &["--albedo", "0.1", "--vignetting", "0.3"]);
    let manifest = json(&sess.join("session.json"));
    let flats = manifest["frames"].as_array().unwrap().iter().filter(|f| f["role"] == "flat-field").count();
    assert_eq!(flats, 2, "the session holds flat-field frames");
    let exponents = |cal: &Path| {
        let c = json(&cal.join("calibration.json"));
        let p = &c["emitter"]["profile"];
        (p["exponent_x"].as_f64().unwrap(), p["exponent_y"].as_f64().unwrap(), c["flat_field"].clone())
    };
    assert_eq!(manifest["apply_flat_field"].as_bool(), Some(true), "simulate-session asks for it");
    let mut left_out = manifest.clone();
    left_out["apply_flat_field"] = serde_json::Value::Bool(false);
    std::fs::write(sess.join("session.json"), serde_json::to_string(&left_out).unwrap()).unwrap();
    let plain = dir.join("plain");
    run_ok(bin().args(["reconstruct", "--session"]).arg(&sess).arg("--replay").arg(&sess).arg("--ground-truth").arg(sess.join("lightfield.npy")).args(["--components", "300", "--out"]).arg(&plain));
    let plain = plain.join("calibration");
    let (px0, py0, ff) = exponents(&plain);
    assert_eq!(ff["applied"].as_bool(), Some(false));
    let gain = npy::read(&plain.join("wall-gain.npy")).unwrap();
    let wall = Rig::from_json(TINY_RIG, Path::new("t.json")).unwrap().wall_grid();
    assert_eq!(gain.data.len(), wall.len());
    // Vignetting of 30 %: the corners' gain is well below the centre's.
    let (corner, centre) = (gain.data[0], gain.data[(wall.ny / 2) * wall.nx + wall.nx / 2]);
    assert!(corner < 0.9 * centre, "corner {corner}, centre {centre}");
    std::fs::write(sess.join("session.json"), serde_json::to_string(&manifest).unwrap()).unwrap();
    let with = dir.join("with");
    run_ok(bin().args(["reconstruct", "--session"]).arg(&sess).arg("--replay").arg(&sess).arg("--ground-truth").arg(sess.join("lightfield.npy")).args(["--components", "300", "--out"]).arg(&with));
    let psnr = |d: &Path| json(&d.join("reconstruction/report.json"))["psnr_db"].as_f64().unwrap();
    let (p0, p1) = (psnr(plain.parent().unwrap()), psnr(&with));
    let with = with.join("calibration");
    let (px1, py1, ff) = exponents(&with);
    assert_eq!(ff["applied"].as_bool(), Some(true));
    eprintln!("emitter without the flat field cos^{px0:.2} x cos^{py0:.2}, with cos^{px1:.2} x cos^{py1:.2}; view PSNR {p0:.2} -> {p1:.2} dB");
    assert!(px1.abs() + py1.abs() < 0.5 * (px0.abs() + py0.abs()), "the display is Lambertian: {px1}, {py1} against {px0}, {py0} without");
    assert!(px1.abs() < 0.2 && py1.abs() < 0.2, "cos^{px1} x cos^{py1}");
    assert!(p1 > p0, "the gain applied: {p1} dB against {p0} left out");
    std::fs::remove_dir_all(&dir).ok();
}

/// Room light that changed between the backgrounds and the captures (`--ambient 0.2`: 20 % of
/// the captures' mean plus a gradient) is left in the background-subtracted capture; the
/// default `--background auto` fits it with the scene (measured: 20.93 dB against 19.82 with
/// `--background none`; 21.22 without the ambient light).
#[test]
fn room_light_the_backgrounds_miss_is_fitted_as_a_background() {
    let dir = tmp("ambient");
    let (_, sess) = simulated(&dir, "png", "256x192", &["--ambient", "0.2"]);
    let solve = |name: &str, extra: &[&str]| {
        let out = dir.join(name);
        run_ok(bin().args(["reconstruct", "--session"]).arg(&sess).arg("--replay").arg(&sess).arg("--ground-truth").arg(sess.join("lightfield.npy")).args(["--components", "600"]).args(extra).arg("--out").arg(&out));
        json(&out.join("reconstruction/report.json"))
    };
    let (fitted, none) = (solve("auto", &[]), solve("none", &["--background", "none"]));
    let psnr = |r: &serde_json::Value| r["psnr_db"].as_f64().unwrap();
    eprintln!("ambient 0.2: background auto {:.2} dB, none {:.2} dB", psnr(&fitted), psnr(&none));
    assert!(fitted["background"].as_array().unwrap().iter().all(|c| !c.as_array().unwrap().is_empty()), "a background is fitted: {}", fitted["background"]);
    assert!(psnr(&fitted) > psnr(&none) + 0.5, "{} against {}", psnr(&fitted), psnr(&none));
    std::fs::remove_dir_all(&dir).ok();
}

/// The camera's blur and shot noise of `simulate-session` show in the processed capture: its
/// misfit to the sharp rig model's ideal observation grows with `--blur 1.5`, and the scatter
/// between two seeds' captures with `--peak-photons 20` (6000 photons otherwise).
#[test]
fn simulated_blur_and_shot_noise_reach_the_capture() {
    let dir = tmp("camera");
    let captured = |name: &str, extra: &[&str]| {
        let sub = dir.join(name);
        std::fs::create_dir_all(&sub).unwrap();
        let (_, sess) = simulated(&sub, "png", "256x192", extra);
        let cap = sub.join("cap");
        run_ok(bin().args(["capture", "--session"]).arg(&sess).arg("--replay").arg(&sess).arg("--out").arg(&cap));
        (npy::read(&cap.join("observation.npy")).unwrap().data, npy::read(&sess.join("observation-ideal.npy")).unwrap().data)
    };
    let rms = |a: &[f64], b: &[f64]| (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len() as f64).sqrt();
    let (plain, ideal) = captured("plain", &[]);
    let (blurred, _) = captured("blur", &["--blur", "1.5"]);
    let (plain2, _) = captured("plain2", &["--seed", "2"]);
    let (photons, _) = captured("photons", &["--peak-photons", "20"]);
    let (photons2, _) = captured("photons2", &["--peak-photons", "20", "--seed", "2"]);
    let (misfit, misfit_blurred) = (rms(&plain, &ideal), rms(&blurred, &ideal));
    let (scatter, scatter_photons) = (rms(&plain, &plain2), rms(&photons, &photons2));
    eprintln!("capture against the ideal observation: {misfit:.3e}, blur 1.5 {misfit_blurred:.3e}; between seeds: {scatter:.3e}, 20 photons {scatter_photons:.3e}");
    assert!(misfit_blurred > 1.5 * misfit, "blur {misfit_blurred} against {misfit}");
    assert!(scatter_photons > 3.0 * scatter, "shot noise {scatter_photons} against {scatter}");
    std::fs::remove_dir_all(&dir).ok();
}

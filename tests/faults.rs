//! Faults a lab meets, end to end through the binary: two runs on one session folder, a journal
//! cut or garbled mid-line, paths naming devices, FIFOs and folders, a broken frame named by the
//! user's file, and a disk that fills up mid-session (docs/reliability.md).

use std::path::{Path, PathBuf};

mod common;
use common::{assert_clean_error, bin, hand_session, journal_frames, run_ok, same_files, tmp, CALIBRATION_PRODUCTS};

fn calibrate(session: &Path, out: &Path) -> std::process::Command {
    let mut c = bin();
    c.args(["calibrate", "--session"]).arg(session).arg("--replay").arg(session.parent().unwrap()).arg("--out").arg(out);
    c
}

#[test]
fn a_second_run_on_a_held_folder_is_refused_naming_it() {
    let dir = tmp("lock");
    let session = hand_session(&dir, [40, 30], |m| m["frames"].as_array_mut().unwrap().push(serde_json::json!({"role": "capture", "file": "cap.npy"})));
    penumbra::io::npy::write_f64(&dir.join("cap.npy"), &[30, 40], &vec![0.5; 1200]).unwrap();
    let cal = dir.join("cal");
    std::fs::create_dir_all(&cal).unwrap();
    // Another run holds the folder: refused before anything is written there.
    let held = penumbra::io::output::FolderLock::acquire(&cal).unwrap();
    let refused = calibrate(&session, &cal).output().unwrap();
    assert_clean_error(&refused, &[&cal.display().to_string(), "another penumbra run holds this folder"]);
    assert_eq!(std::fs::read_dir(&cal).unwrap().count(), 0, "the refused run wrote into the folder");
    let capture = bin().args(["capture", "--session"]).arg(&session).arg("--replay").arg(&dir).arg("--out").arg(&cal).output().unwrap();
    assert_clean_error(&capture, &["another penumbra run holds this folder"]);
    // Once the holder lets go (a killed holder's lock goes with it), the run goes ahead.
    drop(held);
    run_ok(&mut calibrate(&session, &cal));
    assert!(cal.join("transfer.npy").exists());
    std::fs::remove_dir_all(&dir).ok();
}

/// A hand-written session in a fresh folder `name` and its uninterrupted calibration: (folder,
/// manifest, calibration).
fn calibrated(name: &str) -> (PathBuf, PathBuf, PathBuf) {
    let dir = tmp(name);
    let session = hand_session(&dir, [40, 30], |_| {});
    let reference = dir.join("reference");
    run_ok(&mut calibrate(&session, &reference));
    (dir, session, reference)
}

#[test]
fn a_journal_cut_mid_line_is_reported_and_its_frame_captured_again() {
    let (dir, session, reference) = calibrated("journal");
    // Killed after 3 frames, then the journal's last line (frame 2) cut in the middle.
    let cal = dir.join("cal");
    let killed = calibrate(&session, &cal).env("PENUMBRA_ABORT_AFTER_FRAMES", "3").output().unwrap();
    assert!(!killed.status.success());
    let journal = cal.join("journal.jsonl");
    let text = std::fs::read_to_string(&journal).unwrap();
    assert_eq!(text.lines().count(), 4);
    std::fs::write(&journal, &text[..text.len() - 20]).unwrap();
    let resumed = run_ok(&mut calibrate(&session, &cal));
    let err = String::from_utf8_lossy(&resumed.stderr);
    let warning = format!("[calibrate] warning: {}: line 4 is cut short or garbled (a run stopped mid-write); dropped it, and frame 2 it names will be captured again", journal.display());
    assert!(err.lines().any(|l| l == warning), "{err}");
    assert_eq!(journal_frames(&cal), vec![0, 1, 2, 3, 4]);
    same_files(&cal, &reference, CALIBRATION_PRODUCTS, "");
    // A garbled line before the last one is refused, naming it.
    let text = std::fs::read_to_string(&journal).unwrap().replacen("\"event\":\"frame\"", "\"event\":\"fr", 1);
    std::fs::write(&journal, text).unwrap();
    assert_clean_error(&calibrate(&session, &cal).output().unwrap(), &["journal.jsonl", "line 2", "not a journal entry"]);
    std::fs::remove_dir_all(&dir).ok();
}

/// Runs `cmd` to its end, failing the test (not hanging it) when it has not ended within a
/// minute: a run reading a FIFO or a device would otherwise never end.
fn finishes(cmd: &mut std::process::Command) -> std::process::Output {
    let mut child = cmd.stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::piped()).spawn().unwrap();
    for _ in 0..600 {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    child.kill().unwrap();
    panic!("the run did not end within a minute (reading a device or FIFO?)");
}

#[test]
fn devices_fifos_and_folders_are_refused_before_reading() {
    let dir = tmp("special");
    let fifo = |name: &str| {
        let p = dir.join(name);
        assert!(std::process::Command::new("mkfifo").arg(&p).status().unwrap().success());
        p
    };
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/two-squares.scene.json");
    let simulate = |rig: &Path| finishes(bin().args(["simulate", "--rig"]).arg(rig).arg("--scene").arg(&scene).arg("--out").arg(dir.join("sim")));
    let refused = |path: &Path, what: &str| [path.display().to_string(), format!("is not a regular file ({what})")];
    let check = |out: std::process::Output, needles: [String; 2]| assert_clean_error(&out, &[&needles[0], &needles[1]]);
    // Rig files.
    check(simulate(Path::new("/dev/zero")), refused(Path::new("/dev/zero"), "a character device"));
    check(simulate(&dir), refused(&dir, "a folder"));
    let rig_pipe = fifo("rig.json");
    check(simulate(&rig_pipe), refused(&rig_pipe, "a FIFO"));
    // Meshes a rig names: a FIFO, and a link to /dev/zero.
    let mesh_pipe = fifo("leaf.stl");
    std::os::unix::fs::symlink("/dev/zero", dir.join("zero.obj")).unwrap();
    for (mesh, what) in [(&mesh_pipe, "a FIFO"), (&dir.join("zero.obj"), "a character device")] {
        let rig = dir.join("mesh-rig.json");
        let occluder = format!(r#"[{{"type":"mesh","file":"{}","translate":[0,0,20]}}]"#, mesh.file_name().unwrap().to_str().unwrap());
        std::fs::write(&rig, common::SMALL_RIG.replace(r#"[{"type":"sphere","center":[0,0,20],"radius":3}]"#, &occluder)).unwrap();
        check(simulate(&rig), refused(mesh, what));
    }
    // Observations (.npy, .mat) and a session's manifest and frames.
    let rig = dir.join("small-rig.json");
    std::fs::write(&rig, common::SMALL_RIG).unwrap();
    for name in ["obs.npy", "obs.mat"] {
        let obs = fifo(name);
        check(finishes(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(&obs).arg("--out").arg(dir.join("rec"))), refused(&obs, "a FIFO"));
    }
    let sess = dir.join("sess");
    std::fs::create_dir_all(&sess).unwrap();
    let manifest = hand_session(&sess, [40, 30], |_| {});
    std::fs::remove_file(sess.join("imp-0-1.npy")).unwrap();
    assert!(std::process::Command::new("mkfifo").arg(sess.join("imp-0-1.npy")).status().unwrap().success());
    check(finishes(&mut calibrate(&manifest, &dir.join("cal"))), refused(&sess.join("imp-0-1.npy"), "a FIFO"));
    let manifest_pipe = fifo("session.json");
    check(finishes(&mut calibrate(&manifest_pipe, &dir.join("cal2"))), refused(&manifest_pipe, "a FIFO"));
    // RAW files.
    let e = penumbra::formats::raw::decode_raw(Path::new("/dev/zero")).unwrap_err().to_string();
    assert!(e.starts_with("/dev/zero: cannot read the file (is not a regular file (a character device)"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_broken_replayed_frame_is_named_by_the_users_file() {
    let dir = tmp("names");
    let sess = dir.join("sess");
    std::fs::create_dir_all(&sess).unwrap();
    let session = hand_session(&sess, [40, 30], |_| {});
    std::fs::write(sess.join("imp-0-1.npy"), b"not numpy at all").unwrap();
    let out = calibrate(&session, &dir.join("cal")).output().unwrap();
    assert_clean_error(&out, &[&format!("error: {}: not a valid .npy file", sess.join("imp-0-1.npy").display())]);
    assert!(!String::from_utf8_lossy(&out.stderr).contains("frames/imp-0-1.npy"), "names the copy in the output folder");
    std::fs::remove_dir_all(&dir).ok();
}

/// Every file under `dir`, as (path below `dir`, size).
fn files(dir: &Path) -> Vec<(String, u64)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(files(&p).into_iter().map(|(n, s)| (format!("{}/{n}", e.file_name().to_string_lossy()), s)));
        } else {
            out.push((e.file_name().to_string_lossy().into_owned(), p.metadata().unwrap().len()));
        }
    }
    out.sort();
    out
}

#[test]
fn a_full_disk_stops_the_session_resumably_and_keeps_nothing_half_written() {
    let (dir, session, reference) = calibrated("enospc");
    let total: u64 = files(&reference).iter().map(|(_, s)| s).sum();
    assert!(total > 50_000, "{total} bytes");
    // The disk fills at six points spread over the run: in the journal's first line, in frames,
    // in products.
    for k in 0..6 {
        let limit = 7 + k * total / 6;
        let cal = dir.join(format!("cal-{k}"));
        let full = calibrate(&session, &cal).env("PENUMBRA_DISK_FULL_AFTER_BYTES", limit.to_string()).output().unwrap();
        assert_clean_error(&full, &["failed: the disk is full; free some space and run the same command again (a session resumes where it stopped)"]);
        let left = files(&cal);
        assert!(left.iter().all(|(n, _)| !n.contains("tmp-") && !n.contains(".capturing-")), "half-written files left at {limit} bytes: {left:?}");
        assert!(!cal.join("journal.jsonl").exists() || !std::fs::read_to_string(cal.join("journal.jsonl")).unwrap().contains("complete"));
        // Each frame the journal records is there whole.
        let text = std::fs::read_to_string(cal.join("journal.jsonl")).unwrap_or_default();
        for v in text.lines().filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok()).filter(|v| v["event"] == "frame") {
            let f = format!("frames/{}", v["file"].as_str().unwrap());
            assert!(left.contains(&(f.clone(), v["bytes"].as_u64().unwrap())), "{f} is not whole at {limit} bytes");
        }
        // Space freed: the same command finishes with the products of an uninterrupted run.
        run_ok(&mut calibrate(&session, &cal));
        same_files(&cal, &reference, CALIBRATION_PRODUCTS, &format!("after the disk filled at {limit} bytes"));
        assert_eq!(journal_frames(&cal), vec![0, 1, 2, 3, 4], "at {limit} bytes");
    }
    std::fs::remove_dir_all(&dir).ok();
}

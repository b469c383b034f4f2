//! Faults a lab meets, end to end through the binary: two runs on one session folder, a journal
//! cut or garbled mid-line, paths naming devices, FIFOs and folders, a broken frame named by the
//! user's file, and a disk that fills up mid-session (docs/reliability.md).

use std::path::Path;

mod common;
use common::{assert_clean_error, bin, hand_session, run_ok, tmp};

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

/// The frame indices a session folder's journal records, in order.
fn journal_frames(dir: &Path) -> Vec<u64> {
    std::fs::read_to_string(dir.join("journal.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|v| v["event"] == "frame")
        .map(|v| v["index"].as_u64().unwrap())
        .collect()
}

/// Asserts that two calibration folders hold the same products, byte for byte.
fn same_products(a: &Path, b: &Path) {
    for f in ["transfer.npy", "visibility.npy", "wall-mask.npy", "masks.png"] {
        assert!(std::fs::read(a.join(f)).unwrap() == std::fs::read(b.join(f)).unwrap(), "{f} differs between {} and {}", a.display(), b.display());
    }
}

#[test]
fn a_journal_cut_mid_line_is_reported_and_its_frame_captured_again() {
    let dir = tmp("journal");
    let session = hand_session(&dir, [40, 30], |_| {});
    let reference = dir.join("reference");
    run_ok(&mut calibrate(&session, &reference));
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
    same_products(&cal, &reference);
    // A garbled line before the last one is refused, naming it.
    let text = std::fs::read_to_string(&journal).unwrap().replacen("\"event\":\"frame\"", "\"event\":\"fr", 1);
    std::fs::write(&journal, text).unwrap();
    assert_clean_error(&calibrate(&session, &cal).output().unwrap(), &["journal.jsonl", "line 2", "not a journal entry"]);
    std::fs::remove_dir_all(&dir).ok();
}

//! Helpers the end-to-end tests share: running the binary, temporary folders, and the check that a
//! failed run ended in one clear error line. Each test file uses the part it needs.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `penumbra` binary under test.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_penumbra"))
}

/// A fresh temporary folder for one test, named after the test file, the process and `name`.
pub fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("penumbra-{}-{}-{name}", env!("CARGO_CRATE_NAME"), std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs a command to completion.
pub fn run(cmd: &mut Command) -> Output {
    cmd.output().expect("binary runs")
}

/// Runs and asserts success, showing standard error otherwise.
pub fn run_ok(cmd: &mut Command) -> Output {
    let o = run(cmd);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    o
}

/// A small rig: wall 30 x 20, scene 8 x 8, D = 45 in, 12 spheres.
pub const TINY_RIG: &str = r#"{"name":"tiny","units":"inches","distance":45,
  "wall":{"width":36,"height":24,"cells":[30,20]},"scene":{"width":14,"height":14,"cells":[8,8]},
  "depth_range":[0,0.5],"visibility_supersample":1,
  "occluders":[{"type":"sphere_cloud","count":12,"radius":1.2,"min":[-8,-6,15],"max":[8,6,30],"seed":2}]}"#;

/// Asserts a failed run: non-zero exit, no panic, the last stderr line is one "error:" line
/// containing every `needle`.
pub fn assert_clean_error(out: &Output, needles: &[&str]) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "expected failure, stderr: {err}");
    assert!(!err.contains("panicked"), "panic: {err}");
    let errors: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(errors.len(), 1, "want one error line: {err}");
    assert_eq!(err.lines().last(), Some(errors[0]), "the error line comes last: {err}");
    for n in needles {
        assert!(errors[0].contains(n), "error line lacks {n:?}: {}", errors[0]);
    }
}

/// A 6 x 4 wall and a 2 x 2 scene behind one sphere: the rig of [`hand_session`].
pub const SMALL_RIG: &str = r#"{"units":"inches","distance":45,"wall":{"width":36,"height":24,"cells":[6,4]},
  "scene":{"width":14,"height":14,"cells":[2,2]},"depth_range":[0,0.5],"visibility_supersample":1,
  "occluders":[{"type":"sphere","center":[0,0,20],"radius":3}]}"#;

/// A hand-written session of .npy frames (40 x 30 pixels) for a 2 x 2 scene; `edit` changes the
/// manifest before it is written.
pub fn hand_session(dir: &Path, impulse_size: [usize; 2], edit: impl FnOnce(&mut serde_json::Value)) -> PathBuf {
    let mut frames = vec![serde_json::json!({"role": "dark", "file": "dark.npy"})];
    penumbra::io::npy::write_f64(&dir.join("dark.npy"), &[30, 40], &vec![0.0; 1200]).unwrap();
    for (row, col) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
        let f = format!("imp-{row}-{col}.npy");
        let [w, h] = if (row, col) == (1, 1) { impulse_size } else { [40, 30] };
        penumbra::io::npy::write_f64(&dir.join(&f), &[h, w], &vec![1.0; w * h]).unwrap();
        frames.push(serde_json::json!({"role": "impulse", "row": row, "col": col, "file": f}));
    }
    let mut m = serde_json::json!({
        "format": "penumbra-session/1", "rig": serde_json::from_str::<serde_json::Value>(SMALL_RIG).unwrap(),
        "camera": {"backend": "recorded"}, "wall_corners": [[4, 27], [36, 28], [37, 2], [3, 3]],
        "impulse_grid": {"lcd": [20, 20], "origin": [0, 0], "pitch": [10, 10], "cell": [10, 10]},
        "frames": frames
    });
    edit(&mut m);
    let p = dir.join("session.json");
    std::fs::write(&p, serde_json::to_string_pretty(&m).unwrap()).unwrap();
    p
}

/// The frame indices a session folder's journal records, in order.
pub fn journal_frames(dir: &Path) -> Vec<usize> {
    std::fs::read_to_string(dir.join("journal.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|v| v["event"] == "frame")
        .map(|v| v["index"].as_u64().unwrap() as usize)
        .collect()
}

/// Asserts that the files `names` are byte-identical in folders `a` and `b` (`what` says when).
pub fn same_files(a: &Path, b: &Path, names: &[&str], what: &str) {
    for f in names {
        assert!(std::fs::read(a.join(f)).unwrap() == std::fs::read(b.join(f)).unwrap(), "{f} differs between {} and {} {what}", a.display(), b.display());
    }
}

/// The products of a calibration folder.
pub const CALIBRATION_PRODUCTS: &[&str] = &["transfer.npy", "visibility.npy", "wall-mask.npy", "masks.png"];

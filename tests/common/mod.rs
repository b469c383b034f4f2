//! Helpers the end-to-end tests share: running the binary, temporary folders, and the check that a
//! failed run ended in one clear error line. Each test file uses the part it needs.
#![allow(dead_code)]

use std::path::PathBuf;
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
  "depth_range":[0,0.5],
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

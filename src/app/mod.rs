//! The commands behind the `penumbra` binary, as library functions the binary calls with parsed
//! arguments: `simulate`, `reconstruct`, `demo`, `bench` and `reproduce`, and the lab
//! session commands `simulate-session`, `calibrate`, `capture` and `reconstruct --session`.

pub mod arrays;
pub mod baseline;
pub mod bench;
pub mod calibrate;
pub mod capture;
pub mod check_pose;
pub mod demo;
pub mod fit_occluder;
pub mod mismatch;
pub mod reconstruct;
pub mod reproduce;
pub mod score;
pub mod sequence;
pub mod session_reconstruct;
pub mod simulate;
pub mod simulate_session;

use std::path::Path;

use crate::error::Result;
use crate::pipeline::report::Report;
use crate::io::output::{write_atomic, OutputDir};

/// Arguments of `calibrate` and `capture`: a session run, live or replayed, in its working folder.
#[derive(Debug, Clone)]
pub struct SessionRunArgs {
    /// The session manifest (or its folder).
    pub session: std::path::PathBuf,
    /// The run's working folder (frames, journal, products).
    pub out: std::path::PathBuf,
    /// Replay this recorded session folder instead of driving the devices.
    pub replay: Option<std::path::PathBuf>,
    /// Start over in an existing folder.
    pub force: bool,
}

/// The progress reporter of `command`: one line per stage on standard error (a spinner with its
/// elapsed time when that is a terminal, see [`crate::progress`]).
pub fn progress(command: &str) -> impl Fn(&str) + '_ {
    let stages = crate::progress::Stages::new(command);
    move |line: &str| stages.line(line)
}

/// Writes `report.json` into an output folder.
pub fn write_report(out: &OutputDir, report: &Report) -> Result<()> {
    let text = serde_json::to_string_pretty(report).expect("report serialises");
    write_atomic(&out.file("report.json"), text.as_bytes())
}

/// A display name for a file argument.
pub fn shown(path: &Path) -> String {
    path.display().to_string()
}

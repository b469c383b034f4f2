//! The lab's devices behind traits, so a live session and a replayed recording run the same code:
//! a [`Display`] that lights one LCD scene cell (or none), and a [`Camera`] that writes one frame
//! to a file. Replay implementations read a recorded session; external-command implementations
//! drive real hardware through user commands (e.g. `gphoto2 --capture-image-and-download
//! --filename {path}` for a tethered DSLR).

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::error::{Error, Result};
use crate::session::{FrameEntry, ImpulseGrid};

/// What the display shows for one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shown {
    /// Nothing lit (dark frames).
    Blank,
    /// Every scene cell lit (flat-field frames): the LCD rectangle [x, y, w, h] covering them.
    All {
        /// Lit LCD pixels [x, y, w, h].
        rect: [usize; 4],
    },
    /// One scene cell lit: (row, col) and its LCD rectangle [x, y, w, h].
    Cell {
        /// Scene cell row.
        row: usize,
        /// Scene cell column.
        col: usize,
        /// Lit LCD pixels [x, y, w, h].
        rect: [usize; 4],
    },
}

/// A display that lights what a frame needs.
pub trait Display: Send {
    /// Shows `what` and returns once it is on screen.
    fn show(&mut self, what: Shown) -> Result<()>;
}

/// A camera that writes one frame to a file.
pub trait Camera: Send {
    /// Captures the frame `entry` into `dest` (a new file).
    fn capture(&mut self, entry: &FrameEntry, dest: &Path) -> Result<()>;

    /// The user's file that the frame `entry` is a copy of, when there is one (a replay): what
    /// messages about the frame name. `None` (live cameras): the stored frame is the original.
    fn source(&self, _entry: &FrameEntry) -> Option<PathBuf> {
        None
    }
}

/// A display for replays: shows nothing, remembers what it was asked to show.
#[derive(Debug, Default)]
pub struct ReplayDisplay {
    /// Every request, in order.
    pub shown: Vec<Shown>,
}

impl Display for ReplayDisplay {
    fn show(&mut self, what: Shown) -> Result<()> {
        self.shown.push(what);
        Ok(())
    }
}

/// A camera for replays: "captures" a frame by hard-linking (or, across file systems, copying)
/// the recorded file of the same name.
#[derive(Debug, Clone)]
pub struct ReplayCamera {
    /// The recorded session's folder.
    pub dir: PathBuf,
}

impl Camera for ReplayCamera {
    fn capture(&mut self, entry: &FrameEntry, dest: &Path) -> Result<()> {
        let src = self.dir.join(&entry.file);
        crate::input::check_regular(&src).map_err(|e| Error::io(&src, "reading the recorded frame", e))?;
        if std::fs::hard_link(&src, dest).is_err() {
            std::fs::copy(&src, dest).map_err(|e| Error::io(&src, "reading the recorded frame", e))?;
        }
        Ok(())
    }

    fn source(&self, entry: &FrameEntry) -> Option<PathBuf> {
        Some(self.dir.join(&entry.file))
    }
}

/// Quotes a value for `sh` (single quotes, embedded quotes escaped).
pub fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// Runs a shell command line, failing with its status and last stderr line.
fn run_shell(what: &str, line: &str) -> Result<()> {
    let out = Command::new("sh").arg("-c").arg(line).output().map_err(|e| Error::io("sh", "starting the device command", e))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let last = err.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("").trim().to_string();
        return Err(Error::Refused(format!("{what} command `{line}` failed ({}){}", out.status, if last.is_empty() { String::new() } else { format!(": {last}") })));
    }
    Ok(())
}

/// A display driven by another program: `command` with `{row} {col} {x} {y} {w} {h}` replaced
/// lights a cell; `blank_command` (if any) blanks the screen.
#[derive(Debug, Clone)]
pub struct ExternalCommandDisplay {
    /// Template that lights a cell.
    pub command: String,
    /// Template that blanks the display.
    pub blank_command: Option<String>,
}

impl Display for ExternalCommandDisplay {
    fn show(&mut self, what: Shown) -> Result<()> {
        match what {
            Shown::Blank => match &self.blank_command {
                Some(c) => run_shell("display", c),
                None => Ok(()),
            },
            Shown::Cell { row, col, rect } => {
                let line = [("{row}", row), ("{col}", col), ("{x}", rect[0]), ("{y}", rect[1]), ("{w}", rect[2]), ("{h}", rect[3])]
                    .iter()
                    .fold(self.command.clone(), |s, (k, v)| s.replace(k, &v.to_string()));
                run_shell("display", &line)
            }
            // The same template with the whole grid's rectangle; {row} and {col} read "all".
            Shown::All { rect } => {
                let line = [("{x}", rect[0]), ("{y}", rect[1]), ("{w}", rect[2]), ("{h}", rect[3])]
                    .iter()
                    .fold(self.command.replace("{row}", "all").replace("{col}", "all"), |s, (k, v)| s.replace(k, &v.to_string()));
                run_shell("display", &line)
            }
        }
    }
}

/// A camera driven by another program: `command` with `{path}` replaced by the (shell-quoted)
/// file to write, e.g. `gphoto2 --capture-image-and-download --filename {path}`.
#[derive(Debug, Clone)]
pub struct ExternalCommandCamera {
    /// The template.
    pub command: String,
}

impl Camera for ExternalCommandCamera {
    fn capture(&mut self, entry: &FrameEntry, dest: &Path) -> Result<()> {
        let line = self.command.replace("{path}", &shell_quote(&dest.to_string_lossy())).replace("{file}", &shell_quote(&entry.file.to_string_lossy()));
        run_shell("camera", &line)?;
        match std::fs::metadata(dest) {
            Ok(m) if m.len() > 0 => Ok(()),
            _ => Err(Error::Refused(format!("camera command `{line}` succeeded but wrote no frame at {}", dest.display()))),
        }
    }
}

/// What a frame's role asks the display to show (None: leave it as it is).
pub fn shown_for(entry: &FrameEntry, grid: &ImpulseGrid, scene: &crate::rig::Grid) -> Option<Shown> {
    match entry.role {
        crate::session::Role::Dark => Some(Shown::Blank),
        crate::session::Role::Impulse { row, col } => Some(Shown::Cell { row, col, rect: grid.rect(row, col) }),
        crate::session::Role::FlatField => Some(Shown::All { rect: grid.rect_all(scene.ny, scene.nx) }),
        _ => None,
    }
}

//! The append-only journal (`journal.jsonl`) that makes a session resumable: one JSON line per
//! event, each written and fsync'd before the next frame is taken. A frame counts as captured only
//! once its line is in the journal (its file was renamed into place before that), so a session
//! killed at any point and restarted continues from the first frame without a line, and never
//! captures a journaled frame again. A torn last line (killed mid-write) is dropped on reopening.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// One journal line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "lowercase")]
pub enum Entry {
    /// The session began: which manifest (fingerprint) and command.
    Start {
        /// Fingerprint of the manifest's bytes.
        fingerprint: String,
        /// The command ("calibrate", "capture").
        command: String,
    },
    /// A frame was captured and stored.
    Frame {
        /// Index in the manifest's frame list.
        index: usize,
        /// File name under frames/.
        file: PathBuf,
        /// Size in bytes.
        bytes: u64,
        /// FNV-1a 64 of the bytes.
        hash: String,
    },
    /// The products were written.
    Complete,
}

/// An open journal.
pub struct Journal {
    path: PathBuf,
    file: std::fs::File,
    /// Captured frames by manifest index.
    pub frames: BTreeMap<usize, Entry>,
    /// True when a Complete line was read.
    pub complete: bool,
    /// Set when opening dropped a cut or garbled last line: one line naming the journal, the
    /// line number and the frame to capture again, for the caller to show.
    pub warning: Option<String>,
}

/// The entries of a journal's bytes, and where the last line starts when it had to be dropped
/// (its 1-based number and byte offset): cut short (no final newline) or not a journal entry.
/// Any other line that is not a journal entry is refused, naming its number.
fn parse(bytes: &[u8], path: &Path) -> Result<(Vec<Entry>, Option<(usize, usize)>)> {
    let mut entries = Vec::new();
    let mut start = 0;
    let mut number = 0;
    while start < bytes.len() {
        number += 1;
        let end = bytes[start..].iter().position(|&b| b == b'\n').map(|i| start + i);
        // No newline: the last line, cut short.
        let Some(end) = end else { return Ok((entries, Some((number, start)))) };
        match serde_json::from_slice::<Entry>(&bytes[start..end]) {
            Ok(entry) => {
                entries.push(entry);
                start = end + 1;
            }
            Err(_) if end + 1 == bytes.len() => return Ok((entries, Some((number, start)))),
            Err(e) => {
                return Err(Error::invalid(path, format!("line {number}"), format!("not a journal entry ({e}); the folder was edited by hand: use --force to start over")));
            }
        }
    }
    Ok((entries, None))
}

/// The frame index a (possibly cut) frame line names, when its `"index":N` survived.
fn named_frame(line: &[u8]) -> Option<usize> {
    let text = String::from_utf8_lossy(line);
    let rest = text.split_once("\"index\":")?.1.trim_start();
    let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
    // Cut inside the number, the digits read may be a prefix of another index: trust only
    // digits followed by the line's next field.
    rest[digits.len()..].starts_with(',').then(|| digits.parse().ok()).flatten()
}

impl Journal {
    /// Opens (or creates) the journal at `path` for the manifest `fingerprint` and `command`.
    /// Refuses a journal written for another manifest or command, and one with a corrupt line
    /// before the last (naming the line). A last line cut short (no newline: killed mid-write)
    /// or garbled (a power cut can leave zeros) is dropped, the file rewritten without it, and
    /// [`Journal::warning`] says so: the frame it named is captured again.
    pub fn open(path: &Path, fingerprint: &str, command: &str) -> Result<Journal> {
        let mut frames = BTreeMap::new();
        let mut complete = false;
        let mut started = false;
        let mut warning = None;
        if path.exists() {
            let bytes = std::fs::read(path).map_err(|e| Error::io(path, "reading the journal", e))?;
            let (entries, dropped) = parse(&bytes, path)?;
            if let Some((line, start)) = dropped {
                let frame = named_frame(&bytes[start..]).map_or(String::new(), |i| format!(", and frame {i} it names will be captured again"));
                warning = Some(format!("{}: line {line} is cut short or garbled (a run stopped mid-write); dropped it{frame}", path.display()));
                crate::io::output::write_atomic(path, &bytes[..start])?;
            }
            for entry in entries {
                match &entry {
                    Entry::Start { fingerprint: f, command: c } => {
                        if f != fingerprint || c != command {
                            return Err(Error::invalid(path, "start", format!(
                                "this folder holds the `{c}` journal of manifest {f}, not this `{command}` of manifest {fingerprint}; choose another --out, or pass --force to start over"
                            )));
                        }
                        started = true;
                    }
                    Entry::Frame { index, .. } => {
                        frames.insert(*index, entry.clone());
                    }
                    Entry::Complete => complete = true,
                }
            }
        }
        let file = std::fs::OpenOptions::new().create(true).append(true).open(path).map_err(|e| Error::io(path, "opening the journal", e))?;
        let mut j = Journal { path: path.into(), file, frames, complete, warning };
        if !started {
            j.append(&Entry::Start { fingerprint: fingerprint.into(), command: command.into() })?;
        }
        Ok(j)
    }

    /// Appends one line and syncs it to disk.
    pub fn append(&mut self, entry: &Entry) -> Result<()> {
        let mut line = serde_json::to_string(entry).expect("journal entries serialise");
        line.push('\n');
        crate::io::output::write_all_budgeted(&mut self.file, line.as_bytes()).map_err(|e| Error::io(&self.path, "appending to the journal", e))?;
        self.file.sync_data().map_err(|e| Error::io(&self.path, "syncing the journal", e))?;
        if let Entry::Frame { index, .. } = entry {
            self.frames.insert(*index, entry.clone());
        }
        if matches!(entry, Entry::Complete) {
            self.complete = true;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    #[test]
    fn torn_last_line_is_dropped_and_other_manifests_refused() {
        let dir = std::env::temp_dir().join(format!("penumbra-journal-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("journal.jsonl");
        let mut j = Journal::open(&p, "abc", "calibrate").unwrap();
        assert!(j.warning.is_none());
        j.append(&Entry::Frame { index: 3, file: "a.dng".into(), bytes: 10, hash: "00".into() }).unwrap();
        drop(j);
        let mut f = std::fs::OpenOptions::new().append(true).open(&p).unwrap();
        f.write_all(br#"{"event":"frame","index":12,"fi"#).unwrap();
        drop(f);
        let j = Journal::open(&p, "abc", "calibrate").unwrap();
        assert_eq!(j.frames.keys().copied().collect::<Vec<_>>(), vec![3]);
        assert!(!j.complete);
        assert_eq!(j.warning.as_deref(), Some(format!("{}: line 3 is cut short or garbled (a run stopped mid-write); dropped it, and frame 12 it names will be captured again", p.display()).as_str()));
        drop(j);
        assert_eq!(std::fs::read_to_string(&p).unwrap().lines().count(), 2);
        assert!(Journal::open(&p, "abc", "calibrate").unwrap().warning.is_none(), "the file was rewritten without the cut line");
        assert!(Journal::open(&p, "other", "calibrate").is_err());
        assert!(Journal::open(&p, "abc", "capture").is_err());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_garbled_last_line_is_dropped_and_any_other_refused_by_number() {
        let dir = std::env::temp_dir().join(format!("penumbra-journal-garbled-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("journal.jsonl");
        let start = r#"{"event":"start","fingerprint":"abc","command":"capture"}"#;
        let frame = |i: usize| format!(r#"{{"event":"frame","index":{i},"file":"f{i}.png","bytes":4,"hash":"01"}}"#);
        // A complete last line of zeros after the frame's start (what a power cut can leave).
        std::fs::write(&p, format!("{start}\n{}\n{}\0\0\0\n", frame(0), &frame(1)[..30])).unwrap();
        let j = Journal::open(&p, "abc", "capture").unwrap();
        assert_eq!(j.frames.keys().copied().collect::<Vec<_>>(), vec![0]);
        let w = j.warning.clone().unwrap();
        assert!(w.contains("journal.jsonl: line 3 is cut short or garbled") && w.ends_with("frame 1 it names will be captured again"), "{w}");
        drop(j);
        assert_eq!(std::fs::read_to_string(&p).unwrap(), format!("{start}\n{}\n", frame(0)));
        // A cut inside the index names no frame (12 might be 123).
        std::fs::write(&p, format!("{start}\n{}", &frame(12)[..26])).unwrap();
        assert!(Journal::open(&p, "abc", "capture").unwrap().warning.unwrap().ends_with("line 2 is cut short or garbled (a run stopped mid-write); dropped it"));
        // Garbled before the last line: refused, naming the line, and the file left as it is.
        let text = format!("{start}\n{}\n{{garbage\n{}\n", frame(0), frame(1));
        std::fs::write(&p, &text).unwrap();
        let e = Journal::open(&p, "abc", "capture").err().unwrap().to_string();
        assert!(e.starts_with(&format!("{}: field `line 3`: not a journal entry", p.display())) && e.contains("--force"), "{e}");
        assert_eq!(std::fs::read_to_string(&p).unwrap(), text);
        std::fs::remove_dir_all(&dir).ok();
    }
}

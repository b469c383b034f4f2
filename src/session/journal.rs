//! The append-only journal (`journal.jsonl`) that makes a session resumable: one JSON line per
//! event, each written and fsync'd before the next frame is taken. A frame counts as captured only
//! once its line is in the journal (its file was renamed into place before that), so a session
//! killed at any point and restarted continues from the first frame without a line, and never
//! captures a journaled frame again. A torn last line (killed mid-write) is dropped on reopening.

use std::collections::BTreeMap;
use std::io::Write;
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
}

impl Journal {
    /// Opens (or creates) the journal at `path` for the manifest `fingerprint` and `command`.
    /// Refuses a journal written for another manifest or command.
    pub fn open(path: &Path, fingerprint: &str, command: &str) -> Result<Journal> {
        let mut frames = BTreeMap::new();
        let mut complete = false;
        let mut started = false;
        if path.exists() {
            let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, "reading the journal", e))?;
            let complete_len = text.rfind('\n').map_or(0, |i| i + 1);
            if complete_len < text.len() {
                // Killed mid-line: keep the complete lines only.
                crate::io::output::write_atomic(path, &text.as_bytes()[..complete_len])?;
            }
            for (k, line) in text[..complete_len].lines().enumerate() {
                let entry: Entry = serde_json::from_str(line).map_err(|e| Error::invalid(path, format!("line {}", k + 1), format!("not a journal entry ({e}); the folder was edited by hand: use --force to start over")))?;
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
        let mut j = Journal { path: path.into(), file, frames, complete };
        if !started {
            j.append(&Entry::Start { fingerprint: fingerprint.into(), command: command.into() })?;
        }
        Ok(j)
    }

    /// Appends one line and syncs it to disk.
    pub fn append(&mut self, entry: &Entry) -> Result<()> {
        let mut line = serde_json::to_string(entry).expect("journal entries serialise");
        line.push('\n');
        self.file.write_all(line.as_bytes()).map_err(|e| Error::io(&self.path, "appending to the journal", e))?;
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

    #[test]
    fn torn_last_line_is_dropped_and_other_manifests_refused() {
        let dir = std::env::temp_dir().join(format!("penumbra-journal-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("journal.jsonl");
        let mut j = Journal::open(&p, "abc", "calibrate").unwrap();
        j.append(&Entry::Frame { index: 3, file: "a.dng".into(), bytes: 10, hash: "00".into() }).unwrap();
        drop(j);
        let mut f = std::fs::OpenOptions::new().append(true).open(&p).unwrap();
        f.write_all(br#"{"event":"frame","ind"#).unwrap();
        drop(f);
        let j = Journal::open(&p, "abc", "calibrate").unwrap();
        assert_eq!(j.frames.keys().copied().collect::<Vec<_>>(), vec![3]);
        assert!(!j.complete);
        drop(j);
        assert_eq!(std::fs::read_to_string(&p).unwrap().lines().count(), 2);
        assert!(Journal::open(&p, "other", "calibrate").is_err());
        assert!(Journal::open(&p, "abc", "capture").is_err());
        std::fs::remove_dir_all(&dir).ok();
    }
}

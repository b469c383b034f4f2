//! Output folders that never look complete when they are not: files are written into a staging
//! folder beside the target and the folder is renamed into place only when the run succeeds. An
//! existing non-empty folder is replaced only with `--force`. Also: atomic single-file writes,
//! the advisory lock a session folder is held by, and the full-disk test hook
//! ([`DISK_FULL_ENV`]).

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// A staging folder that becomes `target` on [`OutputDir::commit`], and is removed otherwise.
pub struct OutputDir {
    target: PathBuf,
    staging: PathBuf,
    force: bool,
    committed: bool,
}

impl OutputDir {
    /// Checks that `target` may be written (absent, empty, or `force`) and makes the staging folder.
    pub fn create(target: &Path, force: bool) -> Result<OutputDir> {
        // A folder named by `.`, `..` or `/` (no last component) could be the working folder or
        // hold the inputs: never replace it.
        let named = target.components().next_back().is_some_and(|c| matches!(c, std::path::Component::Normal(_)));
        if !named {
            return Err(Error::invalid(target, "--out", "name a new folder (not ., .. or /)"));
        }
        if let (Ok(t), Ok(cwd)) = (target.canonicalize(), std::env::current_dir()) {
            if cwd.starts_with(&t) {
                return Err(Error::invalid(target, "--out", "is the current folder or one above it; name a new folder"));
            }
        }
        if target.exists() {
            if !target.is_dir() {
                return Err(Error::invalid(target, "--out", "exists and is not a folder; choose another --out"));
            }
            if non_empty(target) && !force {
                return Err(Error::OutputExists { path: target.into() });
            }
        }
        let name = target.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
        // (`named` above guarantees a file name, so the staging folder sits beside the target.)
        let parent = target.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, "creating the output's parent folder", e))?;
        let staging = parent.join(format!(".{name}.partial-{}", std::process::id()));
        if staging.exists() {
            std::fs::remove_dir_all(&staging).map_err(|e| Error::io(&staging, "clearing an old staging folder", e))?;
        }
        std::fs::create_dir(&staging).map_err(|e| Error::io(&staging, "creating the staging folder", e))?;
        Ok(OutputDir { target: target.into(), staging, force, committed: false })
    }

    /// Path of a file inside the (staging) output folder.
    pub fn file(&self, name: &str) -> PathBuf {
        self.staging.join(name)
    }

    /// The final folder.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Moves the staging folder into place, replacing the old folder when forced.
    pub fn commit(mut self) -> Result<PathBuf> {
        if self.target.exists() {
            if !self.force && non_empty(&self.target) {
                return Err(Error::OutputExists { path: self.target.clone() });
            }
            std::fs::remove_dir_all(&self.target).map_err(|e| Error::io(&self.target, "replacing the old output folder", e))?;
        }
        std::fs::rename(&self.staging, &self.target).map_err(|e| Error::io(&self.target, "moving the finished output into place", e))?;
        self.committed = true;
        Ok(self.target.clone())
    }
}

impl Drop for OutputDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.staging);
        }
    }
}

/// An advisory lock (`flock`, through `fs4`) on a folder itself, held until dropped, so that a
/// second run on the same session folder is refused instead of interleaving its frames. The
/// kernel releases it when the process dies, however it dies, so a killed run never leaves a
/// stale lock behind.
pub struct FolderLock {
    _dir: std::fs::File,
}

impl FolderLock {
    /// Locks the existing folder `dir`, or fails with [`Error::Locked`] when another open
    /// handle (another run) holds it.
    pub fn acquire(dir: &Path) -> Result<FolderLock> {
        let file = std::fs::File::open(dir).map_err(|e| Error::io(dir, "opening the folder to lock it", e))?;
        match fs4::FileExt::try_lock(&file) {
            Ok(()) => Ok(FolderLock { _dir: file }),
            Err(fs4::TryLockError::WouldBlock) => Err(Error::Locked { path: dir.into() }),
            Err(fs4::TryLockError::Error(e)) => Err(Error::io(dir, "locking the folder", e)),
        }
    }
}

/// True when `dir` holds anything (or cannot be listed, which counts as holding something).
fn non_empty(dir: &Path) -> bool {
    std::fs::read_dir(dir).map(|mut d| d.next().is_some()).unwrap_or(true)
}

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, synced, then
/// renamed into place. On failure (a full disk included) the temporary file is removed, so
/// nothing half-written is left under any name.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = path.with_extension(format!("tmp-{}", std::process::id()));
    let written = std::fs::File::create(&tmp).and_then(|mut f| {
        write_all_budgeted(&mut f, bytes)?;
        f.sync_all()
    });
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(path, "writing", e));
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, "renaming into place", e)
    })
}

/// The environment variable of the full-disk test hook: the session's writes (stored frames,
/// journal lines, products) fail with ENOSPC once this many bytes have been written by the
/// process, the write that crosses the limit writing only what fits, as a full disk does.
pub const DISK_FULL_ENV: &str = "PENUMBRA_DISK_FULL_AFTER_BYTES";

/// How many of the next `len` bytes the full-disk hook ([`DISK_FULL_ENV`]) lets through (all
/// of them without the hook).
pub fn disk_budget(len: usize) -> usize {
    static LIMIT: std::sync::OnceLock<Option<u64>> = std::sync::OnceLock::new();
    static USED: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let Some(limit) = *LIMIT.get_or_init(|| std::env::var(DISK_FULL_ENV).ok().and_then(|v| v.parse().ok())) else { return len };
    let before = USED.fetch_add(len as u64, std::sync::atomic::Ordering::SeqCst);
    limit.saturating_sub(before).min(len as u64) as usize
}

/// The error a full disk gives (ENOSPC).
pub fn disk_full() -> std::io::Error {
    std::io::Error::from(std::io::ErrorKind::StorageFull)
}

/// `write_all` through the full-disk hook: writes what fits, then fails with ENOSPC.
pub fn write_all_budgeted(out: &mut impl std::io::Write, bytes: &[u8]) -> std::io::Result<()> {
    let n = disk_budget(bytes.len());
    out.write_all(&bytes[..n])?;
    if n < bytes.len() {
        return Err(disk_full());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn staging_is_removed_on_failure_and_force_is_needed_to_replace() {
        let root = std::env::temp_dir().join(format!("penumbra-out-{}", std::process::id()));
        let target = root.join("run");
        {
            let out = OutputDir::create(&target, false).unwrap();
            std::fs::write(out.file("a.txt"), "x").unwrap();
            // dropped without commit: nothing appears
        }
        assert!(!target.exists());
        assert_eq!(std::fs::read_dir(&root).unwrap().count(), 0);
        let out = OutputDir::create(&target, false).unwrap();
        std::fs::write(out.file("a.txt"), "x").unwrap();
        out.commit().unwrap();
        assert!(matches!(OutputDir::create(&target, false), Err(Error::OutputExists { .. })));
        let out = OutputDir::create(&target, true).unwrap();
        std::fs::write(out.file("b.txt"), "y").unwrap();
        out.commit().unwrap();
        assert!(target.join("b.txt").exists() && !target.join("a.txt").exists());
        // Folders without a name of their own are refused, never replaced.
        for bad in [".", "..", "/", "x/.."] {
            assert!(OutputDir::create(Path::new(bad), true).is_err(), "{bad}");
        }
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn a_locked_folder_is_refused_until_its_holder_lets_go() {
        let dir = std::env::temp_dir().join(format!("penumbra-lock-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let held = FolderLock::acquire(&dir).unwrap();
        let e = FolderLock::acquire(&dir).err().expect("a second lock on a held folder");
        assert!(matches!(e, Error::Locked { .. }));
        assert_eq!(e.to_string(), format!("{}: another penumbra run holds this folder (it is locked); wait for that run to finish, or choose another --out", dir.display()));
        drop(held);
        assert!(FolderLock::acquire(&dir).is_ok());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

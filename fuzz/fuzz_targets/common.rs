//! Shared by the fuzz targets (included with `#[path]`): the error-message contract.

use std::fmt::Display;
use std::path::Path;

/// A folder that does not exist: origins of fuzzed files live here, so that any path a fuzzed
/// input names relative to its file (a rig, a mesh, a texture) resolves to nothing on disk.
pub const NOWHERE: &str = "/nonexistent-penumbra-fuzz";

/// `NOWHERE/name`.
pub fn origin(name: &str) -> std::path::PathBuf {
    Path::new(NOWHERE).join(name)
}

/// Every error a user can cause is one line that names the file at fault: `file`, or (for a
/// session whose rig is a path) another file in the same folder.
pub fn check_error(e: &impl Display, file: &Path) {
    let msg = e.to_string();
    assert!(!msg.contains('\n'), "error message is not one line: {msg:?}");
    let named = msg.contains(&*file.to_string_lossy()) || msg.contains(&format!("{NOWHERE}/"));
    assert!(named, "error message does not name {}: {msg:?}", file.display());
}

#[allow(dead_code)] // not every target resolves paths
/// True for a path that stays inside the folder it is resolved against (no root, no `..`).
pub fn stays_inside(p: &Path) -> bool {
    p.components().all(|c| matches!(c, std::path::Component::Normal(_)))
}

//! Reading the files a user names (rigs, meshes, scenes, observations, session manifests and
//! frames, RAW files): anything that is not a regular file (a device such as `/dev/zero`, a
//! FIFO, a folder, a socket) is refused before the first byte is read, since reading a device
//! or a FIFO can block or never end.

use std::path::Path;

/// Checks that `path` is a regular file (symbolic links followed), with an error saying
/// "is not a regular file" and what it is otherwise; a missing file gives the system's error.
pub fn check_regular(path: &Path) -> std::io::Result<()> {
    let kind = std::fs::metadata(path)?.file_type();
    if kind.is_file() {
        return Ok(());
    }
    let what = if kind.is_dir() { "a folder" } else { special_kind(&kind) };
    Err(std::io::Error::new(std::io::ErrorKind::InvalidInput, format!("is not a regular file ({what}); name a file")))
}

#[cfg(unix)]
fn special_kind(kind: &std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    match () {
        _ if kind.is_fifo() => "a FIFO",
        _ if kind.is_char_device() => "a character device",
        _ if kind.is_block_device() => "a block device",
        _ if kind.is_socket() => "a socket",
        _ => "not a file",
    }
}

#[cfg(not(unix))]
fn special_kind(_: &std::fs::FileType) -> &'static str {
    "not a file"
}

/// [`std::fs::read`] of a regular file only ([`check_regular`] first).
pub fn read(path: &Path) -> std::io::Result<Vec<u8>> {
    check_regular(path)?;
    std::fs::read(path)
}

/// [`std::fs::read_to_string`] of a regular file only ([`check_regular`] first).
pub fn read_to_string(path: &Path) -> std::io::Result<String> {
    check_regular(path)?;
    std::fs::read_to_string(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn devices_fifos_and_folders_are_refused_without_reading() {
        let dir = std::env::temp_dir().join(format!("penumbra-input-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let fifo = dir.join("pipe");
        assert!(std::process::Command::new("mkfifo").arg(&fifo).status().unwrap().success());
        // Reading any of these would block (the FIFO) or never end (/dev/zero).
        for (path, what) in [(Path::new("/dev/zero"), "a character device"), (fifo.as_path(), "a FIFO"), (dir.as_path(), "a folder")] {
            let e = read(path).unwrap_err();
            assert_eq!(e.to_string(), format!("is not a regular file ({what}); name a file"), "{}", path.display());
            assert!(read_to_string(path).is_err());
        }
        let file = dir.join("a.txt");
        std::fs::write(&file, "abc").unwrap();
        assert_eq!(read_to_string(&file).unwrap(), "abc");
        assert_eq!(read(&dir.join("missing")).unwrap_err().kind(), std::io::ErrorKind::NotFound);
        std::fs::remove_dir_all(&dir).ok();
    }
}

//! The library's error type: every failure a user can cause names the file or field at fault and
//! says what would fix it.

use std::path::PathBuf;

/// Everything that can go wrong in penumbra's library, one variant per concern.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read or written.
    /// (The operating system's error is part of the message and not also a `source`, so that
    /// the binary's one error line does not say it twice.)
    #[error("{path}: {action} failed: {cause}")]
    Io {
        /// The file or folder concerned.
        path: PathBuf,
        /// What was being done ("reading", "writing", "creating the folder").
        action: &'static str,
        /// The operating system's error.
        cause: std::io::Error,
    },
    /// A write failed because the disk is full (ENOSPC). Nothing half-written is kept (writes
    /// are atomic and the journal drops a cut line), so the same command resumes.
    #[error("{path}: {action} failed: the disk is full; free some space and run the same command again (a session resumes where it stopped)")]
    DiskFull {
        /// The file being written.
        path: PathBuf,
        /// What was being done.
        action: &'static str,
    },
    /// A JSON file (rig, scene, manifest) could not be parsed.
    /// (Messages quote the input, e.g. an unknown field's name: control characters in them are
    /// escaped, so the error stays one line.)
    #[error("{path}: not a valid {what} file: {}", one_line(.message))]
    Json {
        /// The JSON file.
        path: PathBuf,
        /// Which kind of file it should have been ("rig", "scene").
        what: &'static str,
        /// serde_json's message, with line and column.
        message: String,
    },
    /// A value in an input file is out of range or contradicts another.
    #[error("{path}: field `{}`: {}", one_line(.field), one_line(.message))]
    Invalid {
        /// The file holding the bad value (or `<built-in>`).
        path: PathBuf,
        /// The JSON path of the field, e.g. `occluders[2].radius`.
        field: String,
        /// What is wrong and what would fix it.
        message: String,
    },
    /// An array file (.npy, image) has the wrong shape, type or contents.
    #[error("{path}: {}", one_line(.message))]
    BadArray {
        /// The array file.
        path: PathBuf,
        /// What is wrong and what would fix it.
        message: String,
    },
    /// A numerical stage produced or received a non-finite value.
    #[error("{stage}: {message}")]
    Numerical {
        /// The pipeline stage ("transport", "basis", "solve", "synthesis").
        stage: &'static str,
        /// What went wrong.
        message: String,
    },
    /// A request that cannot be met with the resources at hand (memory, sizes).
    #[error("{0}")]
    Refused(String),
    /// A camera RAW or DNG file could not be read or written (the message names the file).
    #[error(transparent)]
    Raw(#[from] RawError),
    /// A lab device (display, camera) could not be opened or driven.
    #[error("{device}: {message}")]
    Device {
        /// The device, as the manifest names it (e.g. `camera /dev/video0`, `X11 display :0`).
        device: String,
        /// What failed and what would fix it.
        message: String,
    },
    /// Another run holds the advisory lock on a session folder.
    #[error("{path}: another penumbra run holds this folder (it is locked); wait for that run to finish, or choose another --out")]
    Locked {
        /// The locked folder.
        path: PathBuf,
    },
    /// An output folder exists already.
    #[error("{path}: output folder exists and is not empty; pass --force to replace it or choose another --out")]
    OutputExists {
        /// The folder that would be overwritten.
        path: PathBuf,
    },
}

/// `s` with control characters (a newline inside a quoted JSON key or file name, ...) escaped
/// as `\n`, `\u{1b}`, ..., so that an error message quoting user input stays on one line.
pub fn one_line(s: &str) -> std::borrow::Cow<'_, str> {
    if s.chars().any(char::is_control) {
        s.chars().map(|c| if c.is_control() { c.escape_default().to_string() } else { c.to_string() }).collect::<String>().into()
    } else {
        s.into()
    }
}

/// Shorthand for results of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An I/O error on `path` while doing `action` ([`Error::DiskFull`] when the disk is full).
    pub fn io(path: impl Into<PathBuf>, action: &'static str, source: std::io::Error) -> Self {
        if source.kind() == std::io::ErrorKind::StorageFull {
            return Error::DiskFull { path: path.into(), action };
        }
        Error::Io { path: path.into(), action, cause: source }
    }

    /// An invalid field in `path`.
    pub fn invalid(path: impl Into<PathBuf>, field: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Invalid { path: path.into(), field: field.into(), message: message.into() }
    }

    /// A bad array file.
    pub fn bad_array(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Error::BadArray { path: path.into(), message: message.into() }
    }

    /// A numerical failure at `stage`.
    pub fn numerical(stage: &'static str, message: impl Into<String>) -> Self {
        Error::Numerical { stage, message: message.into() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Found by fuzzing (fuzz_session): serde_json quotes an unknown field's name as written, and
    /// a JSON key may hold an escaped newline, which made the error two lines.
    #[test]
    fn messages_quoting_input_stay_on_one_line() {
        let text = "{\"fsion/\\n/1\": 1}";
        let e = crate::session::Session::from_bytes(text.as_bytes().to_vec(), std::path::Path::new("s.json")).unwrap_err().to_string();
        assert!(!e.contains('\n') && e.starts_with("s.json: not a valid session file: unknown field `fsion/\\n/1`"), "{e}");
        let e = Error::invalid("r.json", "a\tb", "x\ny").to_string();
        assert_eq!(e, "r.json: field `a\\tb`: x\\ny");
        assert_eq!(Error::bad_array("a.npy", "plain").to_string(), "a.npy: plain");
    }
}

/// Checks that every value of a stage's data is finite (the check at each stage boundary).
pub fn check_finite(stage: &'static str, what: &str, values: &[f64]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(Error::numerical(stage, format!("{what} holds a non-finite value at index {i}"))),
        None => Ok(()),
    }
}

/// Errors from reading or writing RAW/DNG files. Every message is one line,
/// starts with the file path, says what is wrong and what to do.
#[derive(Debug, thiserror::Error)]
pub enum RawError {
    /// The file could not be opened or read.
    #[error("{}: cannot read the file ({cause}); check that the path exists and is readable", .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying I/O error (in the message, not a `source`: the error line says it once).
        cause: std::io::Error,
    },
    /// The file has zero bytes.
    #[error("{}: file is empty (0 bytes), not a RAW file; copy it again from the camera or card", .path.display())]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// rawler returned an error (unknown format, unsupported camera, truncated data).
    #[error("{}: not a RAW file rawler can decode (truncated or unsupported camera): {reason}; check the file is complete and from a supported camera", .path.display())]
    Decode {
        /// The file.
        path: PathBuf,
        /// rawler's explanation, flattened to one line.
        reason: String,
    },
    /// rawler panicked while decoding; the panic was caught.
    #[error("{}: not a RAW file rawler can decode (truncated or corrupt: the decoder crashed: {message}); check the file is complete", .path.display())]
    Panic {
        /// The file.
        path: PathBuf,
        /// The panic message, flattened to one line.
        message: String,
    },
    /// The file decoded, but is not a single-channel 2x2 Bayer (R, G, G, B) image.
    #[error("{}: decoded, but not usable as a Bayer frame: {reason}; only 2x2 RGGB-family CFA sensors are supported", .path.display())]
    NotBayer {
        /// The file.
        path: PathBuf,
        /// What was found instead.
        reason: String,
    },
    /// A frame given to the DNG writer is inconsistent.
    #[error("{}: cannot write DNG, the frame is invalid: {reason}", .path.display())]
    InvalidFrame {
        /// The output file.
        path: PathBuf,
        /// What is inconsistent.
        reason: String,
    },
    /// Writing or renaming the output file failed.
    #[error("{}: cannot write the file ({source}); check that the directory exists, is writable and has free space", .path.display())]
    Write {
        /// The output file.
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
}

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
    /// A JSON file (rig, scene, manifest) could not be parsed.
    #[error("{path}: not a valid {what} file: {message}")]
    Json {
        /// The JSON file.
        path: PathBuf,
        /// Which kind of file it should have been ("rig", "scene").
        what: &'static str,
        /// serde_json's message, with line and column.
        message: String,
    },
    /// A value in an input file is out of range or contradicts another.
    #[error("{path}: field `{field}`: {message}")]
    Invalid {
        /// The file holding the bad value (or `<built-in>`).
        path: PathBuf,
        /// The JSON path of the field, e.g. `occluders[2].radius`.
        field: String,
        /// What is wrong and what would fix it.
        message: String,
    },
    /// An array file (.npy, image) has the wrong shape, type or contents.
    #[error("{path}: {message}")]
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
    Raw(#[from] crate::formats::raw::RawError),
    /// A lab device (display, camera) could not be opened or driven.
    #[error("{device}: {message}")]
    Device {
        /// The device, as the manifest names it (e.g. `camera /dev/video0`, `X11 display :0`).
        device: String,
        /// What failed and what would fix it.
        message: String,
    },
    /// An output folder exists already.
    #[error("{path}: output folder exists and is not empty; pass --force to replace it or choose another --out")]
    OutputExists {
        /// The folder that would be overwritten.
        path: PathBuf,
    },
}

/// Shorthand for results of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An I/O error on `path` while doing `action`.
    pub fn io(path: impl Into<PathBuf>, action: &'static str, source: std::io::Error) -> Self {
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

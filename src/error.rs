//! One error type for the whole crate.
//!
//! Messages name the file, the field (or tag) and what was expected, so a user can fix the
//! input without reading the source. Expected outcomes such as "no match" or "too few stems"
//! are *not* errors: they are statuses inside the stage results.

use std::path::{Path, PathBuf};

/// Every failure canopus reports.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Reading or writing a file failed at the OS level.
    #[error("{path}: {source}")]
    Io {
        /// The file being read or written.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// A file was read but its content is not what was expected.
    #[error("{path}: {msg}")]
    Format {
        /// The file whose content is wrong.
        path: PathBuf,
        /// What is wrong, and where in the file.
        msg: String,
    },
    /// A GeoTIFF tag is missing or holds something canopus cannot use.
    #[error("{path}: TIFF tag {tag}: {msg}")]
    Tiff {
        /// The TIFF file.
        path: PathBuf,
        /// Name and number of the tag, e.g. `ModelPixelScaleTag (33550)`.
        tag: String,
        /// What is missing or wrong in the tag.
        msg: String,
    },
    /// A parameter (file or command line) is invalid.
    #[error("parameters{}: {msg}", origin.as_ref().map(|p| format!(" ({})", p.display())).unwrap_or_default())]
    Param {
        /// The params file the parameter came from (`None` for the command line or defaults).
        origin: Option<PathBuf>,
        /// Which parameter is invalid and why.
        msg: String,
    },
    /// The input is valid in form but unusable (e.g. an empty raster).
    #[error("{0}")]
    Invalid(String),
}

/// The crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An I/O error on `path`.
    pub fn io(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        Error::Io { path: path.as_ref().to_path_buf(), source }
    }
    /// A content error on `path`.
    pub fn format(path: impl AsRef<Path>, msg: impl Into<String>) -> Self {
        Error::Format { path: path.as_ref().to_path_buf(), msg: msg.into() }
    }
    /// A TIFF tag error on `path`.
    pub fn tiff(path: impl AsRef<Path>, tag: impl Into<String>, msg: impl Into<String>) -> Self {
        Error::Tiff { path: path.as_ref().to_path_buf(), tag: tag.into(), msg: msg.into() }
    }
    /// A parameter error, optionally from a params file.
    pub fn param(origin: Option<&Path>, msg: impl Into<String>) -> Self {
        Error::Param { origin: origin.map(Path::to_path_buf), msg: msg.into() }
    }
}

//! The errors of this crate.

use std::path::PathBuf;

/// What went wrong in a grid, model, matcher or map file operation.
#[derive(Debug, thiserror::Error)]
pub enum LaserError {
    /// A configuration value is out of its domain.
    #[error("invalid configuration: {0}")]
    InvalidConfig(&'static str),
    /// The scan is unusable (see `LaserScan::problem`) or has no usable beam.
    #[error("invalid scan: {0}")]
    InvalidScan(&'static str),
    /// A pose or point is NaN or infinite.
    #[error("pose is NaN or infinite")]
    NonFinitePose,
    /// The grid holds no known cell where one is needed.
    #[error("the grid has no known cell")]
    EmptyGrid,
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// Encoding a PNG failed.
    #[error("{path}: PNG encoding failed: {source}")]
    Png {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: png::EncodingError,
    },
    /// A map file is malformed.
    #[error("{path}:{line}: {message}")]
    MapFormat {
        /// The file.
        path: PathBuf,
        /// 1-based line (for a PGM, the header line; 0 for the pixel data).
        line: usize,
        /// What was wrong.
        message: String,
    },
}

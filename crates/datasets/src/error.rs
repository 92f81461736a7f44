//! Typed errors of the readers and writers.

use std::path::PathBuf;

/// A problem at one place of an input file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}:{line}:{column}: expected {expected}, found {found}", file.display())]
pub struct ParseError {
    /// The file (or embedded dataset name) being read.
    pub file: PathBuf,
    /// 1-based line number.
    pub line: usize,
    /// 1-based column (character) where the offending token starts.
    pub column: usize,
    /// What the reader expected there.
    pub expected: String,
    /// What it found.
    pub found: String,
}

/// Any failure to read, check or write a dataset.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// A malformed or inconsistent line.
    #[error(transparent)]
    Parse(#[from] ParseError),
    /// The file could not be opened, read or written.
    #[error("{}: {source}", file.display())]
    Io {
        /// The file.
        file: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The input was well formed but holds no data.
    #[error("{}: no data", file.display())]
    Empty {
        /// The file.
        file: PathBuf,
    },
    /// The format could not be recognised, or a dataset name is unknown.
    #[error("{0}")]
    Unrecognised(String),
    /// A structural problem that is not tied to one line.
    #[error("{}: {message}", file.display())]
    Invalid {
        /// The file.
        file: PathBuf,
        /// What is wrong.
        message: String,
    },
}

impl From<diptych_core::InvalidData> for DatasetError {
    fn from(e: diptych_core::InvalidData) -> Self {
        Self::Invalid {
            file: PathBuf::from(e.name),
            message: e.message,
        }
    }
}

//! Errors of the comparison runner and its reports.

use crate::MetricError;
use diptych_core::{EstimatorError, InvalidData};
use diptych_datasets::DatasetError;
use diptych_datasets::simulator::SimConfigError;
use std::path::PathBuf;

/// Why a comparison or its report failed.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// The comparison's configuration cannot be run on this source.
    #[error("comparison configuration: {0}")]
    Config(String),
    /// The stream could not be read.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// The stream or its pose graph is inconsistent.
    #[error(transparent)]
    InvalidData(#[from] InvalidData),
    /// The simulator rejected its configuration.
    #[error(transparent)]
    Simulation(#[from] SimConfigError),
    /// An estimator could not be built for the stream.
    #[error("{estimator}: {message}")]
    EstimatorSetup {
        /// The estimator's name.
        estimator: String,
        /// What went wrong.
        message: String,
    },
    /// An estimator failed on a step.
    #[error(transparent)]
    Estimator(#[from] EstimatorError),
    /// The batch smoother failed.
    #[error("batch smoother: {0}")]
    Smoother(String),
    /// A metric could not be computed.
    #[error(transparent)]
    Metric(#[from] MetricError),
    /// A report file could not be written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A figure could not be drawn or encoded.
    #[error("figure {figure}: {message}")]
    Plot {
        /// The figure's file stem.
        figure: String,
        /// What went wrong.
        message: String,
    },
    /// JSON encoding failed.
    #[error(transparent)]
    Json(#[from] serde_json::Error),
}

impl EvalError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }
}

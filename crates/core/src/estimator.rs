//! The online estimator interface that iSAM2, FastSLAM and EKF-SLAM share.

use crate::association::AssociationError;
use crate::error::InvalidData;
use crate::stream::{Step, Stream};
use diptych_geometry::Se2;
use diptych_models::NoiseError;
use nalgebra::{Matrix2, Matrix3, Vector2};
use serde::{Deserialize, Serialize};

/// One weighted hypothesis of a particle filter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParticleState {
    /// Normalised weight.
    pub weight: f64,
    /// The particle's current pose.
    pub pose: Se2,
}

/// What an online estimator currently believes.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    /// Estimated pose at every step so far (index 0 = initial pose). For a
    /// smoother the smoothed path; for a filter the path of its best
    /// hypothesis.
    pub trajectory: Vec<Se2>,
    /// Estimated landmarks `(id, position)`; ids are the estimator's own
    /// unless association is known.
    pub landmarks: Vec<(u64, Vector2<f64>)>,
    /// Covariance of the current pose over `[x, y, theta]` in the right
    /// tangent, where the estimator has one.
    pub pose_covariance: Option<Matrix3<f64>>,
    /// Covariance of each landmark in `landmarks` order, where known.
    pub landmark_covariances: Option<Vec<Matrix2<f64>>>,
    /// The particles, for particle filters.
    pub particles: Option<Vec<ParticleState>>,
}

/// Why an estimator could not process a step.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{estimator}: step {step}: {message}")]
pub struct EstimatorError {
    /// The estimator's name.
    pub estimator: String,
    /// 1-based index of the step.
    pub step: usize,
    /// What went wrong.
    pub message: String,
}

/// Why an estimator cannot run on a stream: found by
/// [`OnlineEstimator::reset`] (or a constructor that takes a stream), before
/// any step.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SetupError {
    /// A setting of the estimator is out of range.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// The stream breaks an invariant ([`Stream::validate`]).
    #[error(transparent)]
    InvalidStream(#[from] InvalidData),
    /// The stream's sensor covariance is not a valid Gaussian.
    #[error("sensor noise: {0}")]
    Noise(#[from] NoiseError),
    /// The stream's sensor geometry is unusable.
    #[error("sensor: {0}")]
    Sensor(String),
    /// The association setting is invalid or not supported by the estimator.
    #[error(transparent)]
    Association(#[from] AssociationError),
    /// The estimator could not be initialised on the stream's first pose.
    #[error("initial pose: {0}")]
    Initialisation(String),
}

/// An estimator that consumes a [`Stream`] step by step.
///
/// The lifecycle is the same for every estimator: [`OnlineEstimator::reset`]
/// builds the motion and sensor models from the stream (never keeping those
/// of an earlier stream) and starts at its initial pose, or says why it
/// cannot; [`OnlineEstimator::step`] processes one step, and a step before
/// a successful reset, or with a control the stream's motion model does not
/// interpret, is an [`EstimatorError`], never a silent no-op.
pub trait OnlineEstimator {
    /// Short name used in reports ("isam2", "fastslam2", "ekf").
    fn name(&self) -> &str;
    /// Starts from a stream's initial pose, motion model and sensor. On
    /// error the estimator holds no stream: every step is an error until a
    /// reset succeeds.
    fn reset(&mut self, stream: &Stream) -> Result<(), SetupError>;
    /// Processes one step: its controls, then its observations.
    fn step(&mut self, step: &Step) -> Result<(), EstimatorError>;
    /// The current estimate.
    fn estimate(&self) -> Estimate;
}

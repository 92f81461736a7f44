//! Errors of the SE-Sync problem construction and solvers.

use thiserror::Error;

/// Why a pose graph cannot be certified, or a solver failed.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum CertifyError {
    /// The graph has a factor SE-Sync's model does not have.
    #[error(
        "{location}: {what} is not a pose-pose measurement; SE-Sync certifies pose graphs only"
    )]
    UnsupportedFactor {
        /// `line N` of the source file, or `factor N` (0-based) without one.
        location: String,
        /// The factor's type.
        what: &'static str,
    },
    /// SE2 and SE3 measurements in one graph.
    #[error("{location}: mixes SE2 and SE3 measurements")]
    MixedDimensions {
        /// Where the second kind first appears.
        location: String,
    },
    /// A measurement that cannot be turned into SE-Sync weights.
    #[error("{location}: {reason}")]
    BadMeasurement {
        /// Where the measurement is.
        location: String,
        /// What is wrong with it.
        reason: String,
    },
    /// Fewer than two poses or no measurement.
    #[error(
        "the graph has {poses} poses and {measurements} pose-pose measurements; need at least 2 and 1"
    )]
    TooSmall {
        /// Poses found.
        poses: usize,
        /// Measurements found.
        measurements: usize,
    },
    /// The measurement graph is not connected.
    #[error(
        "the pose graph has {components} connected components; SE-Sync needs a connected graph"
    )]
    Disconnected {
        /// Number of components.
        components: usize,
    },
    /// An initial pose is missing or of the wrong kind.
    #[error("initial value of pose {id}: {reason}")]
    BadInitial {
        /// The pose's file id.
        id: u64,
        /// What is wrong.
        reason: String,
    },
    /// The graph is too large for the exact SDP (feature `sdp`), whose
    /// dense `dn x dn` variable costs `O((dn)^6)` per interior-point step.
    #[error(
        "the exact SDP has order d n = {order} (SE{d}, {poses} poses); the limit is {limit} \
         (use the staircase for larger graphs)"
    )]
    TooLargeForSdp {
        /// Dimension `d`.
        d: usize,
        /// Number of poses `n`.
        poses: usize,
        /// `d n`.
        order: usize,
        /// Largest `d n` accepted.
        limit: usize,
    },
    /// The conic solver stopped without a solution.
    #[error("the SDP solver stopped: {0}")]
    SdpSolver(String),
    /// A linear-algebra step failed (not expected on valid input).
    #[error("numerical failure: {0}")]
    Numerical(String),
}

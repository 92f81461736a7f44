//! diptych-smoother: the batch factor-graph smoother.
//!
//! A [`Problem`] holds [`Values`] (variables of any type implementing
//! [`Variable`]: the built-in SE2, SE3, Point2 and Point3, updated by right
//! retraction `x * Exp(delta)`, or a user type; each named by a [`Key`])
//! and factors (residual,
//! Gaussian noise model and optional [`RobustKernel`], kept separate).
//! [`optimize`] runs Gauss-Newton, Levenberg-Marquardt or Powell's Dogleg on
//! faer's sparse Cholesky (or LDLT) of the normal equations with a block
//! fill-reducing ordering, or on faer's sparse QR of the whitened Jacobian
//! with a COLAMD ordering ([`LinearSolverKind`]); symbolic factorisations
//! are reused by every iteration.
//!
//! Conventions:
//! - Cost `0.5 * sum_i r_i^T Omega_i r_i` (GTSAM's `error`); g2o's chi2 is
//!   twice this. Gauge anchors add no term.
//! - SE2 tangent `[x, y, theta]`, SE3 tangent `[omega, v]`; between residual
//!   `Log(z^-1 * x_i^-1 * x_j)`.
//! - A graph without priors has a gauge freedom; by default ([`Gauge`]) the
//!   first pose of every unanchored part is held fixed.

pub mod error;
pub mod factor;
pub mod factors;
pub mod init;
pub mod isam2;
pub mod kernel;
pub mod linear;
pub mod marginals;
pub mod prelude;
pub mod problem;
pub mod solver;
mod system;
pub mod values;

pub use error::{FactorRef, SmootherError};
pub use factor::{
    BinaryFactor, BinaryResidual, GraphFactor, NaryFactor, NaryResidual, UnaryFactor, UnaryResidual,
};
pub use init::{InitChoice, InitStrategy, initialise};
pub use kernel::RobustKernel;
pub use linear::{LeastSquaresSolver, LinearSolver, LinearSolverKind, SolverBackend, SparseQr};
pub use marginals::marginal_covariances;
pub use problem::Problem;
pub use solver::{
    DoglegParams, IterationRecord, LevenbergMarquardtParams, Method, SolveReport, SolverOptions,
    StoppingCriteria, Termination, Timings, optimize, optimize_with_observer,
};
pub use system::{Gauge, LinearSystem};
pub use values::{Key, L, Values, Variable, X};

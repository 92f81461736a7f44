//! Certifiably correct pose-graph optimisation after SE-Sync (Rosen,
//! Carlone, Bandeira and Leonard, IJRR 2019).
//!
//! - [`problem`]: SE-Sync's weights and data matrices for an SE2 or SE3
//!   pose graph, translations eliminated in closed form, the objective.
//! - [`stiefel`]: the relaxation's manifold `St(d, r)^n`.
//! - [`rtr`]: the Riemannian trust-region method at one rank.
//! - [`tangent`]: `Q` restricted to the tangent space as one sparse matrix,
//!   the trust region's preconditioner.
//! - [`verify`]: the certificate `S = Q - SymBlockDiag(Q Y^T Y)`, tested by a
//!   sparse Cholesky of `S + eta I`, with a Lanczos minimum eigenpair when it
//!   fails.
//! - [`staircase`]: the Riemannian staircase, rounding and the report.
//! - `sdp` (feature `sdp`): the exact SDP relaxation on clarabel, for
//!   graphs of a few dozen poses.
//!
//! Conventions: poses are `world_from_body`; rotations are stacked
//! transposed (`X = Y^T`, see [`problem`]); costs are SE-Sync's (no 1/2).

pub mod error;
pub mod problem;
pub mod rtr;
#[cfg(feature = "sdp")]
pub mod sdp;
pub mod staircase;
pub mod stiefel;
pub mod tangent;
pub mod verify;

pub use error::CertifyError;
pub use problem::{Measurement, Poses, Problem};
#[cfg(feature = "sdp")]
pub use sdp::{MAX_SDP_ORDER, SdpOptions, solve_sdp};
pub use staircase::{Report, StaircaseOptions, Status, random_rotations, round, solve};

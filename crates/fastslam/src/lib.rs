//! FastSLAM 1.0 and 2.0 on the shared diptych models.
//!
//! - FastSLAM 1.0 (Montemerlo et al. 2002; Probabilistic Robotics tables
//!   13.1 and 13.2) samples each particle's pose from the motion model;
//!   FastSLAM 2.0 (Montemerlo et al. 2003; table 13.3) samples it from a
//!   Gaussian proposal that includes the step's observations, processed
//!   sequentially. Both weigh with the innovation covariance
//!   `H P H^T + Q` (plus `H_x Sigma H_x^T` for 2.0). Landmarks start from one
//!   observation through the measurement model's inverse and its Jacobian.
//! - Each particle's map is a persistent red-black tree of per-cell
//!   landmark buckets keyed by spatial cell, with a persistent id-to-cell
//!   tree ([`map`]): resampling copies a particle in `O(1)`, an update
//!   copies `O(log K)` nodes and one bucket. Paths live in a shared
//!   ancestry tree ([`path`]).
//! - The pose estimate ([`FastSlam::mean_pose_and_covariance`]) is the
//!   weighted mean and covariance of the particles before each step's
//!   resampling.
//! - Data association per particle ([`diptych_core::association`]): known, maximum
//!   likelihood with the new-landmark threshold `p0`, Monte Carlo, with
//!   optional mutual exclusion (greedy or Hungarian). Negative evidence keeps
//!   a log-odds existence per landmark, lowered for the landmarks inside the
//!   sensor's field of view and evidence range ([`view`]) that are not seen.
//! - Resampling ([`resample`]): multinomial, systematic, stratified,
//!   residual, adaptive on the effective sample size; weights in log space.
//!
//! Conventions: poses are `world_from_body` [`diptych_geometry::Se2`];
//! covariances of poses are over the right tangent `[x, y, theta]`
//! (`pose * Exp(xi)`); landmark positions are world-frame metres;
//! observations are in the order of the stream's sensor kind
//! (`[range, bearing]` or body-frame `[x, y]`).
//!
//! The filter reports estimates ([`diptych_core::OnlineEstimator::estimate`],
//! the best particle's associations); scoring them against ground truth is
//! `diptych-eval`'s job.
//!
//! FastSLAM 2.0 with maximum-likelihood association on the simulator's
//! loop, step by step:
//!
//! ```
//! use diptych_core::OnlineEstimator;
//! use diptych_datasets::simulator::{SimConfig, simulate};
//! use diptych_fastslam::{FastSlam, FastSlamConfig};
//!
//! let stream = simulate(&SimConfig::default()).unwrap();
//! let config = FastSlamConfig { particles: 10, ..FastSlamConfig::default() };
//! let mut filter = FastSlam::from_stream(config, &stream).unwrap();
//! for step in &stream.steps {
//!     filter.step(step).unwrap();
//! }
//! let estimate = filter.estimate();
//! assert_eq!(estimate.trajectory.len(), stream.steps.len() + 1);
//! assert!(!estimate.landmarks.is_empty());
//! ```

pub mod config;
pub mod filter;
pub mod grid;
pub mod map;
pub mod particle;
pub mod path;
pub mod resample;
pub mod view;

pub use config::{FastSlamConfig, FastSlamVersion, LogOddsConfig};
pub use filter::{FastSlam, WeightCollapse};
pub use grid::{GridFastSlam, GridFastSlamConfig, Proposal};
pub use map::{Landmark, LandmarkMap};
pub use particle::Particle;
pub use path::ParticlePath;
pub use resample::ResamplingScheme;

//! EKF-SLAM: the extended Kalman filter over the joint state of the robot
//! pose and every landmark (Smith, Self and Cheeseman 1990; Probabilistic
//! Robotics tables 10.1 and 10.2), the baseline that FastSLAM improves on.
//!
//! Conventions:
//! - State `[x, y, theta, l1x, l1y, l2x, l2y, ...]` in the additive
//!   world-frame parameterisation (`theta` wrapped to (-pi, pi]), with a
//!   dense covariance over the same vector. The shared models linearise on
//!   the right tangent; their Jacobians are converted with
//!   `diptych_models::world` (`J_world = J_right M^-1`, `G = M' F M^-1`,
//!   `Q_world = M' Q M'^T`, `M = blockdiag(R, 1)`).
//! - The pose covariance reported in [`diptych_core::Estimate`] is
//!   converted back to the right tangent at the current pose.
//! - Units: metres, radians, seconds.
//!
//! Cost per step with `K` landmarks and `m` observations: prediction
//! O(K) per control (only the pose rows and columns change), association
//! O(K) per observation (O(mK log(mK)) with mutual exclusion), O(K^2) per
//! observation for the update (one pass over the covariance, no n x n
//! temporaries) and O(K) amortised for a new landmark (the covariance
//! storage keeps room for more). The O(K^2) update is why EKF-SLAM does not
//! scale past a few thousand landmarks.
//!
//! EKF-SLAM with known association over the simulator's loop:
//!
//! ```
//! use diptych_core::OnlineEstimator;
//! use diptych_datasets::simulator::{SimConfig, simulate};
//! use diptych_ekf::{EkfConfig, EkfSlam};
//!
//! let stream = simulate(&SimConfig::default()).unwrap();
//! let mut ekf = EkfSlam::new(EkfConfig::known()).unwrap();
//! ekf.reset(&stream).unwrap();
//! for step in &stream.steps {
//!     ekf.step(step).unwrap();
//! }
//! let estimate = ekf.estimate();
//! assert_eq!(estimate.trajectory.len(), stream.steps.len() + 1);
//! assert!(estimate.pose_covariance.is_some());
//! ```

#![warn(missing_docs)]

mod config;
mod filter;

pub use config::{ConfigError, EkfConfig};
pub use filter::EkfSlam;

//! Motion, measurement and noise models shared by every diptych estimator.
//!
//! A model is written once here; the smoother uses it as a factor (residual
//! and Jacobians), FastSLAM samples it and runs small EKFs on it, and EKF-SLAM
//! linearises it. Conventions:
//! - Poses are `world_from_body` ([`diptych_geometry::Se2`], [`diptych_geometry::Se3`]).
//! - Jacobians with respect to a pose are right-perturbation Jacobians
//!   (`pose * Exp(xi)`), in the group's tangent order (`[x, y, theta]`,
//!   `[omega, v]`). Use `Se2::world_to_tangent` to turn them into Jacobians
//!   with respect to an additive world-frame `[x, y, theta]`
//!   (helpers in [`world`]).
//! - Range-bearing measurements are ordered `[range, bearing]`; bearings are
//!   measured counter-clockwise from the body x axis and wrapped to (-pi, pi].
//! - Units: metres, radians, seconds.

pub mod chi2;
pub mod measurement;
pub mod motion;
pub mod noise;
pub mod world;

pub use chi2::{QuantileError, chi2_cdf, chi2_quantile, normal_quantile};
pub use diptych_geometry::wrap_angle;
pub use measurement::MeasurementModel;
pub use measurement::{
    AnySensorModel, Point3, Position2, RangeBearing2, RelativePose, RelativePose2, RelativePose3,
};
pub use motion::{
    AckermannControl, AckermannGeometry, AckermannModel, AnyMotionModel, Control, IncrementControl,
    MotionError, MotionModel, OdometryControl, OdometryModel, RotTransRotModel, VelocityControl,
    VelocityModel, compound,
};
pub use noise::{Gaussian, NoiseError};

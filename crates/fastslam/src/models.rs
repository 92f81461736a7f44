//! The shared models, chosen from a stream's description.

use crate::config::FastSlamError;
use diptych_core::{Sensor, StreamMotion};
use diptych_models::{AnyMotionModel, Control, MotionModel};

/// A motion model over the dataset-level [`Control`] that can tell which
/// controls it accepts, so a mismatched stream is a typed error.
pub trait StreamMotionModel: MotionModel<Control = Control> {
    /// Whether `u` is of a kind this model consumes.
    fn accepts(&self, u: &Control) -> bool;

    /// Whether every prediction is `pose * increment(u)` with a pose
    /// Jacobian and a covariance (right tangent at the predicted pose) that
    /// do not depend on `pose`. Then a step's controls are compounded once
    /// from the identity and the result serves every particle.
    fn is_pose_independent(&self) -> bool {
        false
    }
}

impl StreamMotionModel for AnyMotionModel {
    fn accepts(&self, u: &Control) -> bool {
        AnyMotionModel::accepts(self, u)
    }

    /// True: odometry, velocity and Ackermann models all right-compose a
    /// body-frame increment of the control alone, with Jacobian
    /// `Ad(increment^-1)` and a control-only covariance.
    fn is_pose_independent(&self) -> bool {
        true
    }
}

/// The motion model a stream's controls are interpreted with.
pub fn motion_model(motion: &StreamMotion) -> Result<AnyMotionModel, FastSlamError> {
    Ok(motion.model()?)
}

/// The measurement model of a stream's sensor.
pub fn sensor_model(sensor: &Sensor) -> Result<SensorModel, FastSlamError> {
    let usable =
        sensor.min_range >= 0.0 && sensor.max_range >= sensor.min_range && sensor.half_fov > 0.0;
    let reliable = sensor.reliable_range.is_none_or(|r| r > 0.0 && !r.is_nan());
    let detection = sensor
        .detection_probability
        .is_none_or(|p| p > 0.0 && p <= 1.0);
    if !(usable && reliable && detection) {
        return Err(FastSlamError::Sensor(format!(
            "needs 0 <= min_range <= max_range, half_fov > 0, reliable_range > 0 and \
             detection_probability in (0, 1], got {sensor:?}"
        )));
    }
    Ok(sensor.model()?)
}

/// The planar point-landmark measurement model of a stream's sensor.
pub use diptych_models::AnySensorModel as SensorModel;

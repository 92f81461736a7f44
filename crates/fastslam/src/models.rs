//! The shared models, chosen from a stream's description.

use diptych_core::{Sensor, SetupError, StreamMotion};
use diptych_models::AnyMotionModel;

/// The motion model a stream's controls are interpreted with.
pub fn motion_model(motion: &StreamMotion) -> Result<AnyMotionModel, SetupError> {
    Ok(motion.model()?)
}

/// The measurement model of a stream's sensor.
pub fn sensor_model(sensor: &Sensor) -> Result<SensorModel, SetupError> {
    let usable =
        sensor.min_range >= 0.0 && sensor.max_range >= sensor.min_range && sensor.half_fov > 0.0;
    let reliable = sensor.reliable_range.is_none_or(|r| r > 0.0 && !r.is_nan());
    let detection = sensor
        .detection_probability
        .is_none_or(|p| p > 0.0 && p <= 1.0);
    if !(usable && reliable && detection) {
        return Err(SetupError::Sensor(format!(
            "needs 0 <= min_range <= max_range, half_fov > 0, reliable_range > 0 and \
             detection_probability in (0, 1], got {sensor:?}"
        )));
    }
    Ok(sensor.model()?)
}

/// The planar point-landmark measurement model of a stream's sensor.
pub use diptych_models::AnySensorModel as SensorModel;

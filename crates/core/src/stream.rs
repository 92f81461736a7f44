//! Step streams: the online view of a dataset, shared by every online
//! estimator (iSAM2, FastSLAM, EKF-SLAM).
//!
//! Pose 0 is [`Stream::initial_pose`]; step `k` (from 1) applies its controls
//! in order to pose `k - 1`, giving pose `k`, from which its observations are
//! made. A trajectory therefore has `steps.len() + 1` poses.

use diptych_geometry::Se2;
use diptych_models::{AnyMotionModel, Control, MotionModel};
use nalgebra::{Matrix2, Matrix3, Vector2};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// What the sensor measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum SensorKind {
    /// `[range, bearing]` of a point landmark.
    RangeBearing,
    /// `[x, y]` of a point landmark in the body frame.
    Position2,
}

/// The landmark sensor of a stream.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sensor {
    /// What is measured.
    pub kind: SensorKind,
    /// Measurement covariance in the order of [`SensorKind`].
    pub covariance: Matrix2<f64>,
    /// Smallest range at which a landmark is detected, m.
    pub min_range: f64,
    /// Largest range at which a landmark is detected, m.
    pub max_range: f64,
    /// Half-angle of the field of view about the body x axis, rad (pi: all round).
    pub half_fov: f64,
    /// Range (m) within which a landmark in view is detected on a look with
    /// probability at least [`Sensor::detection_probability`]; `None`: the
    /// whole range up to `max_range`.
    #[serde(default)]
    pub reliable_range: Option<f64>,
    /// Probability that a look detects a landmark in view within
    /// [`Sensor::reliable_range`]; `None` where not declared.
    #[serde(default)]
    pub detection_probability: Option<f64>,
}

/// One landmark observation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    /// The measurement, in the order of the stream's [`SensorKind`].
    pub z: Vector2<f64>,
    /// The landmark id, where the dataset gives the correspondence. Estimators
    /// with known association use it; the rest must not.
    pub landmark: Option<u64>,
}

/// One step: controls applied in order, then the observations made from the
/// resulting pose.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Step {
    /// Time of the resulting pose, s.
    pub time: f64,
    /// Controls applied in order since the previous step.
    pub controls: Vec<Control>,
    /// Observations made from the resulting pose.
    pub observations: Vec<Observation>,
    /// Whether the sensor looked at this step (took a frame or a scan),
    /// whatever it detected. Only a look that did not detect a landmark in
    /// view is evidence against it; a step without a look (odometry only)
    /// is not. Streams written before this field read as `true`.
    #[serde(default = "looked_by_default")]
    pub looked: bool,
    /// The laser scan taken from the resulting pose, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scan: Option<crate::LaserScan>,
}

fn looked_by_default() -> bool {
    true
}

/// What the dataset knows to be true.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GroundTruth {
    /// True pose at each step, index 0 = initial pose (`None` where unknown).
    pub poses: Vec<Option<Se2>>,
    /// True landmark positions by id.
    pub landmarks: BTreeMap<u64, Vector2<f64>>,
    /// Position fixes `(time s, position)` where only positions are known
    /// (GPS); scored against the estimated trajectory interpolated at
    /// the fix's time.
    pub positions: Vec<(f64, Vector2<f64>)>,
    /// For each step's observations, the true landmark (`None` for clutter),
    /// where known to the evaluator.
    pub associations: Vec<Vec<Option<u64>>>,
}

/// An online dataset: initial pose, motion model, sensor, steps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Stream {
    /// Short name of the dataset.
    pub name: String,
    /// Pose 0.
    pub initial_pose: Se2,
    /// Covariance of pose 0 over `[x, y, theta]` (right tangent).
    pub initial_covariance: Matrix3<f64>,
    /// Time of pose 0, s.
    pub initial_time: f64,
    /// The motion model that interprets the controls, with its noise
    /// parameters; every control is of the kind it consumes.
    pub motion: AnyMotionModel,
    /// The landmark sensor; `None` for a stream without landmark
    /// observations (a laser log).
    pub sensor: Option<Sensor>,
    /// The steps in time order.
    pub steps: Vec<Step>,
    /// Ground truth, where known.
    pub truth: Option<GroundTruth>,
}

/// The numbers of a control, and the duration it is held where it has one.
fn control_values(control: &Control) -> (Vec<f64>, Option<f64>) {
    let pose = |p: &Se2| {
        [
            p.translation.x,
            p.translation.y,
            p.rotation.0.re,
            p.rotation.0.im,
        ]
    };
    match control {
        Control::Odometry(u) => (
            pose(&u.delta)
                .into_iter()
                .chain(u.covariance.iter().copied())
                .collect(),
            None,
        ),
        Control::Velocity(u) => (vec![u.v, u.omega], Some(u.dt)),
        Control::Ackermann(u) => (vec![u.speed, u.steering], Some(u.dt)),
        Control::Increment(u) => (pose(&u.delta).to_vec(), None),
    }
}

fn all_finite<'a>(values: impl IntoIterator<Item = &'a f64>) -> bool {
    values.into_iter().all(|v| v.is_finite())
}

fn pose_finite(pose: &Se2) -> bool {
    all_finite(pose.translation.iter())
        && pose.rotation.0.re.is_finite()
        && pose.rotation.0.im.is_finite()
}

impl Stream {
    /// Dead reckoning: pose 0 the initial pose, then each step's controls
    /// composed through [`Stream::motion`] (world frame, one pose per step
    /// after pose 0).
    pub fn dead_reckoning(&self) -> Vec<Se2> {
        let mut pose = self.initial_pose;
        let mut poses = Vec::with_capacity(self.steps.len() + 1);
        poses.push(pose);
        for step in &self.steps {
            pose = step
                .controls
                .iter()
                .fold(pose, |x, u| self.motion.predict(&x, u));
            poses.push(pose);
        }
        poses
    }

    /// Checks the stream's invariants: every number finite, motion
    /// parameters the model accepts, every control of the kind
    /// [`Stream::motion`] interprets with a non-negative `dt`,
    /// step times non-decreasing from [`Stream::initial_time`], sensor limits
    /// ordered, and ground truth sized to the steps (`poses` empty or
    /// `steps + 1` long, `associations` empty or one entry per observation).
    pub fn validate(&self) -> Result<(), crate::InvalidData> {
        self.check_inputs()
            .and_then(|()| self.truth.as_ref().map_or(Ok(()), |t| self.check_truth(t)))
            .map_err(|message| self.invalid(message))
    }

    /// [`Stream::validate`] without the ground truth: what an estimator
    /// checks when it is reset, since it never reads the truth.
    pub fn validate_inputs(&self) -> Result<(), crate::InvalidData> {
        self.check_inputs().map_err(|message| self.invalid(message))
    }

    /// The landmark sensor, which a landmark estimator needs; a
    /// [`crate::SetupError::Sensor`] for a stream without one.
    pub fn landmark_sensor(&self) -> Result<&Sensor, crate::SetupError> {
        self.sensor.as_ref().ok_or_else(|| {
            crate::SetupError::Sensor(format!(
                "stream `{}` has no landmark sensor (a laser log?)",
                self.name
            ))
        })
    }

    fn invalid(&self, message: String) -> crate::InvalidData {
        crate::InvalidData {
            name: self.name.clone(),
            message,
        }
    }

    fn check_inputs(&self) -> Result<(), String> {
        if !pose_finite(&self.initial_pose)
            || !all_finite(self.initial_covariance.iter())
            || !self.initial_time.is_finite()
        {
            return Err("initial pose, covariance or time is not finite".into());
        }
        let model = self.motion;
        if let Some(s) = &self.sensor {
            Self::check_sensor(s)?;
        }
        let mut previous = self.initial_time;
        for (i, step) in self.steps.iter().enumerate() {
            let n = i + 1;
            if !step.time.is_finite() || step.time < previous {
                return Err(format!("step {n}: time {} is before {previous}", step.time));
            }
            previous = step.time;
            model
                .check_controls(&step.controls)
                .map_err(|e| format!("step {n}: {e}"))?;
            for control in &step.controls {
                let (values, dt) = control_values(control);
                if !all_finite(values.iter()) || dt.is_some_and(|dt| !dt.is_finite() || dt < 0.0) {
                    return Err(format!(
                        "step {n}: control {control:?} is not finite or has a negative dt"
                    ));
                }
            }
            if step.observations.iter().any(|o| !all_finite(o.z.iter())) {
                return Err(format!("step {n}: an observation is not finite"));
            }
            if !step.observations.is_empty() && self.sensor.is_none() {
                return Err(format!(
                    "step {n}: landmark observations in a stream without a landmark sensor"
                ));
            }
            if let Some(problem) = step.scan.as_ref().and_then(|s| s.problem()) {
                return Err(format!("step {n}: {problem}"));
            }
        }
        Ok(())
    }

    fn check_sensor(s: &Sensor) -> Result<(), String> {
        if !all_finite(
            s.covariance
                .iter()
                .chain([&s.min_range, &s.max_range, &s.half_fov]),
        ) || s.min_range < 0.0
            || s.max_range < s.min_range
            || s.half_fov <= 0.0
        {
            return Err("sensor parameters are not finite or not ordered \
                 (0 <= min_range <= max_range, half_fov > 0)"
                .into());
        }
        if s.reliable_range.is_some_and(|r| r.is_nan() || r <= 0.0)
            || s.detection_probability
                .is_some_and(|p| p.is_nan() || p <= 0.0 || p > 1.0)
        {
            return Err(
                "sensor reliable_range must be > 0 and detection_probability in (0, 1]".into(),
            );
        }
        Ok(())
    }

    fn check_truth(&self, truth: &GroundTruth) -> Result<(), String> {
        if !truth.poses.is_empty() && truth.poses.len() != self.steps.len() + 1 {
            return Err(format!(
                "ground truth has {} poses for {} steps (expected steps + 1)",
                truth.poses.len(),
                self.steps.len()
            ));
        }
        if truth.poses.iter().flatten().any(|p| !pose_finite(p))
            || truth.landmarks.values().any(|l| !all_finite(l.iter()))
            || truth
                .positions
                .iter()
                .any(|(t, p)| !t.is_finite() || !all_finite(p.iter()))
        {
            return Err("ground truth has a value that is not finite".into());
        }
        if truth.associations.is_empty() {
            return Ok(());
        }
        if truth.associations.len() != self.steps.len() {
            return Err(format!(
                "ground truth has associations for {} of {} steps",
                truth.associations.len(),
                self.steps.len()
            ));
        }
        match self
            .steps
            .iter()
            .zip(&truth.associations)
            .position(|(s, a)| s.observations.len() != a.len())
        {
            Some(i) => Err(format!(
                "step {}: associations and observations differ in number",
                i + 1
            )),
            None => Ok(()),
        }
    }
}

impl Sensor {
    /// The measurement noise as a [`diptych_models::Gaussian`]; an error if
    /// the covariance is not symmetric positive definite.
    pub fn noise(&self) -> Result<diptych_models::Gaussian<2>, diptych_models::NoiseError> {
        diptych_models::Gaussian::from_covariance(self.covariance)
    }

    /// The shared measurement model of this sensor, with its noise.
    pub fn model(&self) -> Result<diptych_models::AnySensorModel, diptych_models::NoiseError> {
        let noise = self.noise()?;
        Ok(match self.kind {
            SensorKind::RangeBearing => diptych_models::AnySensorModel::RangeBearing(
                diptych_models::RangeBearing2::new(noise),
            ),
            SensorKind::Position2 => {
                diptych_models::AnySensorModel::Position(diptych_models::Position2::new(noise))
            }
        })
    }

    /// Whether a landmark at body-frame position `d` is inside the sensor's
    /// range and field of view.
    pub fn sees(&self, d: &Vector2<f64>) -> bool {
        let range = d.norm();
        range >= self.min_range && range <= self.max_range && d.y.atan2(d.x).abs() <= self.half_fov
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_step_without_the_look_flag_reads_as_a_look() {
        let old = r#"{"time": 1.5, "controls": [], "observations": []}"#;
        let step: Step = serde_json::from_str(old).expect("old step JSON");
        assert!(step.looked);
        let none = r#"{"time": 1.5, "controls": [], "observations": [], "looked": false}"#;
        let step: Step = serde_json::from_str(none).expect("step JSON");
        assert!(!step.looked);
        let sensor = r#"{"kind": "RangeBearing", "covariance": [1.0, 0.0, 0.0, 1.0],
            "min_range": 0.0, "max_range": 10.0, "half_fov": 1.0}"#;
        let sensor: Sensor = serde_json::from_str(sensor).expect("old sensor JSON");
        assert_eq!(sensor.reliable_range, None);
        assert_eq!(sensor.detection_probability, None);
    }
}

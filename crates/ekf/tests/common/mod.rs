//! A tiny seeded world for the filter's tests: a robot driving a circle
//! with noisy odometry among point landmarks seen by a range-bearing sensor.

use diptych_core::{GroundTruth, Observation, Sensor, SensorKind, Step, Stream};
use diptych_geometry::{LieGroup, Se2};
use diptych_models::{
    AnyMotionModel, Control, Gaussian, MeasurementModel, OdometryControl, OdometryModel,
    RangeBearing2,
};
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;

/// Parameters of the test world.
pub struct World {
    /// Landmark positions by id.
    pub landmarks: BTreeMap<u64, Vector2<f64>>,
    /// Radius of the driven circle, m.
    pub radius: f64,
    /// Distance driven per step, m.
    pub step_length: f64,
    /// Number of steps.
    pub steps: usize,
    /// Odometry noise standard deviations `[x, y, theta]` per step.
    pub odometry_sigmas: [f64; 3],
    /// Range and bearing noise standard deviations.
    pub sensor_sigmas: [f64; 2],
    /// Sensor range, m.
    pub max_range: f64,
}

impl World {
    /// Landmarks on rings inside and outside a circle of radius 8 m, at
    /// least 3 m apart; 1.2 loops with moderate noise.
    pub fn loop_world() -> Self {
        let mut landmarks = BTreeMap::new();
        for k in 0..10 {
            let a = k as f64 * std::f64::consts::TAU / 10.0;
            landmarks.insert(k, Vector2::new(11.0 * a.cos(), 11.0 * a.sin()));
        }
        for k in 0..6 {
            let a = (k as f64 + 0.5) * std::f64::consts::TAU / 6.0;
            landmarks.insert(10 + k, Vector2::new(4.5 * a.cos(), 4.5 * a.sin()));
        }
        Self {
            landmarks,
            radius: 8.0,
            step_length: 0.5,
            steps: 120,
            odometry_sigmas: [0.03, 0.01, 0.008],
            sensor_sigmas: [0.1, 0.02],
            max_range: 6.0,
        }
    }

    /// Pairs of landmarks 0.6 m apart along the path and strong odometry
    /// noise: association is ambiguous once the pose is uncertain.
    pub fn ambiguous_world() -> Self {
        let mut landmarks = BTreeMap::new();
        for k in 0..12u64 {
            let a = k as f64 * std::f64::consts::TAU / 12.0;
            let centre = Vector2::new(10.0 * a.cos(), 10.0 * a.sin());
            let along = Vector2::new(-a.sin(), a.cos()) * 0.3;
            landmarks.insert(2 * k, centre + along);
            landmarks.insert(2 * k + 1, centre - along);
        }
        Self {
            landmarks,
            radius: 8.0,
            step_length: 0.5,
            steps: 200,
            odometry_sigmas: [0.15, 0.08, 0.05],
            sensor_sigmas: [0.1, 0.03],
            max_range: 5.0,
        }
    }

    /// The odometry covariance of one step.
    pub fn odometry_covariance(&self) -> Matrix3<f64> {
        Matrix3::from_diagonal(&Vector3::from(self.odometry_sigmas).map(|s| s * s))
    }

    /// Simulates the world with `seed`.
    pub fn simulate(&self, seed: u64) -> Stream {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let sensor = Sensor {
            kind: SensorKind::RangeBearing,
            covariance: Matrix2::from_diagonal(&Vector2::new(
                self.sensor_sigmas[0].powi(2),
                self.sensor_sigmas[1].powi(2),
            )),
            min_range: 0.1,
            max_range: self.max_range,
            half_fov: std::f64::consts::PI,
            reliable_range: None,
            detection_probability: None,
        };
        let model = RangeBearing2::new(Gaussian::from_covariance(sensor.covariance).expect("spd"));
        let odometry = Gaussian::from_covariance(self.odometry_covariance()).expect("spd");
        let true_delta = Se2::exp(&Vector3::new(
            self.step_length,
            0.0,
            self.step_length / self.radius,
        ));
        let start = Se2::new(self.radius, 0.0, std::f64::consts::FRAC_PI_2);
        let mut pose = start;
        let mut poses = vec![Some(pose)];
        let mut steps = Vec::new();
        let mut associations = Vec::new();
        for k in 0..self.steps {
            pose = pose.compose(&true_delta);
            let measured = true_delta.retract(&odometry.sample(&mut rng));
            let mut observations = Vec::new();
            let mut truth_ids = Vec::new();
            for (id, landmark) in &self.landmarks {
                if sensor.sees(&pose.inverse_act(landmark)) {
                    observations.push(Observation {
                        z: model.sample(&pose, landmark, &mut rng),
                        landmark: Some(*id),
                    });
                    truth_ids.push(Some(*id));
                }
            }
            poses.push(Some(pose));
            associations.push(truth_ids);
            steps.push(Step {
                looked: true,
                scan: None,
                time: (k + 1) as f64,
                controls: vec![Control::Odometry(OdometryControl {
                    delta: measured,
                    covariance: self.odometry_covariance(),
                })],
                observations,
            });
        }
        Stream {
            name: "test-circle".into(),
            initial_pose: start,
            initial_covariance: Matrix3::identity() * 1e-10,
            initial_time: 0.0,
            motion: AnyMotionModel::Odometry(OdometryModel),
            sensor: Some(sensor),
            steps,
            truth: Some(GroundTruth {
                poses,
                landmarks: self.landmarks.clone(),
                positions: Vec::new(),
                associations,
            }),
        }
    }
}

/// Root mean square position error of an estimated trajectory against the
/// stream's truth (no alignment: the filter starts at the true pose).
pub fn position_rmse(trajectory: &[Se2], stream: &Stream) -> f64 {
    let truth = &stream.truth.as_ref().expect("simulated").poses;
    let sum: f64 = trajectory
        .iter()
        .zip(truth)
        .map(|(e, t)| (e.translation - t.expect("known").translation).norm_squared())
        .sum();
    (sum / trajectory.len() as f64).sqrt()
}

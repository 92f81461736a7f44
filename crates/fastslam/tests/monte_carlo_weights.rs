//! Monte Carlo association: the weighted particles' association frequencies
//! are the exact posterior over associations.

use diptych_core::{Association, Observation, Sensor, SensorKind, Step};
use diptych_fastslam::{FastSlam, FastSlamConfig, FastSlamVersion, Landmark, LandmarkMap};
use diptych_geometry::{LieGroup, Se2};
use diptych_models::{
    AnyMotionModel, Control, MeasurementModel, OdometryControl, motion::OdometryModel,
};
use nalgebra::{Matrix2, Matrix3, Vector2};

const PARTICLES: usize = 20_000;

fn sensor() -> Sensor {
    Sensor {
        kind: SensorKind::RangeBearing,
        covariance: Matrix2::new(0.1f64.powi(2), 0.0, 0.0, 0.03f64.powi(2)),
        min_range: 0.0,
        max_range: 20.0,
        half_fov: std::f64::consts::PI,
        reliable_range: None,
        detection_probability: None,
    }
}

fn landmark(x: f64, y: f64) -> Landmark {
    Landmark {
        mean: Vector2::new(x, y),
        covariance: Matrix2::identity() * 0.02,
        log_odds: 1.0,
        observations: 1,
    }
}

/// `log N(z; h(pose, m), H_m P H_m^T + Q)` by the measurement model.
fn log_likelihood(sensor: &Sensor, pose: &Se2, l: &Landmark, z: &Vector2<f64>) -> f64 {
    let model = sensor.model().expect("valid sensor");
    let (predicted, _, h) = model.predict_with_jacobians(pose, &l.mean);
    let nu = model.residual(z, &predicted);
    let s = h * l.covariance * h.transpose() + sensor.covariance;
    let m = (nu.transpose() * s.try_inverse().expect("invertible") * nu)[(0, 0)];
    -0.5 * m - 0.5 * s.determinant().ln() - std::f64::consts::TAU.ln()
}

/// Two landmarks 0.5 m apart and one observation between them, nearer the
/// first; the pose barely moves, so the exact posterior over the
/// association is `p(z|n) / (p0 + sum_j p(z|j))`. Returns the weighted
/// frequencies of (landmark 0, landmark 1, new) and the exact ones.
fn frequencies(version: FastSlamVersion) -> ([f64; 3], [f64; 3]) {
    let sensor = sensor();
    let model = sensor.model().expect("valid sensor");
    let start = Se2::identity();
    let landmarks = [landmark(6.0, 0.25), landmark(6.0, -0.25)];
    let z = model.predict(&start, &Vector2::new(6.0, 0.1));
    let logs = [
        log_likelihood(&sensor, &start, &landmarks[0], &z),
        log_likelihood(&sensor, &start, &landmarks[1], &z),
    ];
    // A new landmark about as likely as the second candidate.
    let log_p0 = logs[1] + 0.3;
    let config = FastSlamConfig {
        version,
        particles: PARTICLES,
        association: Association::monte_carlo(),
        new_landmark_log_likelihood: log_p0,
        // No resampling: the weights after the step are the importance weights.
        neff_threshold: 1e-9,
        ..FastSlamConfig::default()
    };
    let motion = AnyMotionModel::Odometry(OdometryModel);
    let mut filter = FastSlam::with_models(config, motion, model, sensor, start).expect("valid");
    let mut map = LandmarkMap::new(config.cell_size());
    for (id, l) in landmarks.iter().enumerate() {
        map.insert(id as u64, *l);
    }
    filter.set_shared_map(&map);
    let step = Step {
        looked: true,
        scan: None,
        time: 1.0,
        controls: vec![Control::Odometry(OdometryControl {
            delta: Se2::identity(),
            covariance: Matrix3::identity() * 1e-12,
        })],
        observations: vec![Observation { z, landmark: None }],
    };
    filter.process(&step).expect("valid step");
    let mut found = [0.0; 3];
    for (p, w) in filter.particles().iter().zip(filter.weights()) {
        let updated = (0..2).find(|&id| p.map().get(id).is_some_and(|l| l.observations == 2));
        match updated {
            Some(id) => found[id as usize] += w,
            None => {
                assert_eq!(p.map().len(), 3, "a new landmark when none was updated");
                found[2] += w;
            }
        }
    }
    let unnormalised = [logs[0].exp(), logs[1].exp(), log_p0.exp()];
    let total: f64 = unnormalised.iter().sum();
    (found, unnormalised.map(|p| p / total))
}

#[test]
fn sampled_associations_are_weighted_once() {
    for version in [FastSlamVersion::V1, FastSlamVersion::V2] {
        let (found, exact) = frequencies(version);
        // Sampling error of a frequency near 0.4 with 20000 equally
        // weighted draws: about 0.0035; the old double weighting was off by
        // more than 0.1 here.
        for (f, e) in found.iter().zip(&exact) {
            assert!(
                (f - e).abs() < 0.02,
                "{version:?}: weighted frequencies {found:?}, exact {exact:?}"
            );
        }
    }
}

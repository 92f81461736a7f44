//! The iSAM2 online estimator on simulated streams with ground truth.

use diptych_datasets::simulator::{ControlKind, SimConfig, simulate};
use diptych_datasets::{OnlineEstimator, SensorKind, Stream};
use diptych_smoother::isam2::{Association, Isam2Estimator, Isam2EstimatorConfig};
use nalgebra::{Matrix2, Vector2};

/// Runs `stream` through a fresh estimator; returns it.
fn run(stream: &Stream, config: Isam2EstimatorConfig) -> Isam2Estimator {
    let mut estimator = Isam2Estimator::new(config);
    estimator.reset(stream);
    for step in &stream.steps {
        estimator.step(step).expect("step");
    }
    estimator
}

/// RMS position error of the trajectory (no alignment: pose 0 is known).
fn position_rmse(stream: &Stream, estimator: &Isam2Estimator) -> f64 {
    let truth = &stream.truth.as_ref().expect("truth").poses;
    let estimate = estimator.estimate().trajectory;
    assert_eq!(estimate.len(), truth.len());
    let sum: f64 = estimate
        .iter()
        .zip(truth)
        .map(|(e, t)| (e.translation - t.expect("true pose").translation).norm_squared())
        .sum();
    (sum / estimate.len() as f64).sqrt()
}

/// Dead-reckoning RMS position error, for comparison.
fn odometry_rmse(stream: &Stream) -> f64 {
    let model = stream.motion.model().expect("model");
    let truth = &stream.truth.as_ref().expect("truth").poses;
    let mut pose = stream.initial_pose;
    let mut sum = 0.0;
    for (step, t) in stream.steps.iter().zip(&truth[1..]) {
        pose = diptych_models::compound(&model, &pose, &step.controls).0;
        sum += (pose.translation - t.expect("true pose").translation).norm_squared();
    }
    (sum / (truth.len() as f64)).sqrt()
}

#[test]
fn known_association_tracks_the_simulated_loop() {
    let stream = simulate(&SimConfig {
        seed: 3,
        ..SimConfig::default()
    })
    .expect("simulate");
    let estimator = run(&stream, Isam2EstimatorConfig::default());
    let rmse = position_rmse(&stream, &estimator);
    let odometry = odometry_rmse(&stream);
    // The MAP error of this world is about 0.7 m (its cost at the truth
    // exceeds the estimate's by about half the number of unknowns, as it
    // should); dead reckoning drifts to 3.6 m.
    assert!(rmse < 1.0, "position RMSE {rmse} m (odometry {odometry} m)");
    assert!(
        rmse < 0.3 * odometry,
        "position RMSE {rmse} m vs odometry {odometry} m"
    );
    let estimate = estimator.estimate();
    let truth = stream.truth.as_ref().expect("truth");
    let covariances = estimate
        .landmark_covariances
        .as_ref()
        .expect("landmark covariances");
    assert_eq!(covariances.len(), estimate.landmarks.len());
    assert!(estimate.landmarks.len() > 40);
    let mut within = 0;
    for ((id, position), cov) in estimate.landmarks.iter().zip(covariances) {
        let error: Vector2<f64> = position - truth.landmarks[id];
        let nees =
            (error.transpose() * cov.try_inverse().expect("positive definite") * error)[(0, 0)];
        within += usize::from(nees < 13.8);
    }
    assert!(
        within as f64 >= 0.9 * estimate.landmarks.len() as f64,
        "{within} of {}",
        estimate.landmarks.len()
    );
    let pose_cov = estimate.pose_covariance.expect("pose covariance");
    assert!(pose_cov.symmetric_eigenvalues().iter().all(|&e| e > 0.0));
}

#[test]
fn nearest_neighbour_association_builds_a_consistent_map() {
    let config = SimConfig {
        seed: 5,
        clutter_rate: 0.0,
        ..SimConfig::default()
    };
    let mut stream = simulate(&config).expect("simulate");
    // The first 200 steps (100 s): half the loop, with re-observations.
    stream.steps.truncate(200);
    if let Some(truth) = stream.truth.as_mut() {
        truth.poses.truncate(201);
    }
    let association = Association::NearestNeighbour {
        gate: 9.21,
        new_landmark_gate: 13.8,
    };
    let estimator = run(
        &stream,
        Isam2EstimatorConfig {
            association,
            ..Isam2EstimatorConfig::default()
        },
    );
    let rmse = position_rmse(&stream, &estimator);
    assert!(rmse < 1.0, "position RMSE {rmse} m");
    let estimate = estimator.estimate();
    let truth = stream.truth.as_ref().expect("truth");
    let seen: std::collections::BTreeSet<u64> = stream
        .steps
        .iter()
        .flat_map(|s| s.observations.iter().filter_map(|o| o.landmark))
        .collect();
    assert!(estimate.landmarks.len() >= seen.len());
    assert!(
        estimate.landmarks.len() <= seen.len() + seen.len() / 5,
        "{} for {}",
        estimate.landmarks.len(),
        seen.len()
    );
    let matched = estimate
        .landmarks
        .iter()
        .filter(|(_, p)| truth.landmarks.values().any(|t| (p - t).norm() < 2.0))
        .count();
    assert!(
        matched as f64 >= 0.9 * estimate.landmarks.len() as f64,
        "{matched} of {}",
        estimate.landmarks.len()
    );
}

#[test]
fn screening_candidates_keeps_the_exact_nearest_neighbour_matches() {
    let config = SimConfig {
        seed: 11,
        ..SimConfig::default()
    };
    let mut stream = simulate(&config).expect("simulate");
    // The whole first lap, with clutter and the loop's re-observations.
    stream.steps.truncate(320);
    let association = Association::NearestNeighbour {
        gate: 9.21,
        new_landmark_gate: 13.8,
    };
    let exact = run(
        &stream,
        Isam2EstimatorConfig {
            association,
            screen_candidates: false,
            ..Isam2EstimatorConfig::default()
        },
    );
    let screened = run(
        &stream,
        Isam2EstimatorConfig {
            association,
            ..Isam2EstimatorConfig::default()
        },
    );
    let matched = exact.associations().iter().flatten().flatten().count();
    assert!(matched > 500, "only {matched} observations associated");
    assert_eq!(exact.associations(), screened.associations());
}

#[test]
fn odometry_controls_and_position_sensing_work_too() {
    let mut config = SimConfig {
        seed: 7,
        control: ControlKind::Odometry,
        ..SimConfig::default()
    };
    config.sensor.kind = SensorKind::Position2;
    config.sensor.covariance = Matrix2::identity() * 0.01;
    let stream = simulate(&config).expect("simulate");
    let estimator = run(&stream, Isam2EstimatorConfig::default());
    let (rmse, odometry) = (position_rmse(&stream, &estimator), odometry_rmse(&stream));
    // About 1.4 m: the heading noise of the odometry dominates; its cost
    // at the truth is consistent with the noise model.
    assert!(
        rmse < 2.0 && rmse < 0.5 * odometry,
        "position RMSE {rmse} m (odometry {odometry} m)"
    );
}

#[test]
fn a_step_before_reset_is_an_error_not_a_panic() {
    let stream = simulate(&SimConfig::default()).expect("simulate");
    let mut estimator = Isam2Estimator::new(Isam2EstimatorConfig::default());
    assert!(estimator.step(&stream.steps[0]).is_err());
    assert_eq!(estimator.estimate().trajectory.len(), 0);
}

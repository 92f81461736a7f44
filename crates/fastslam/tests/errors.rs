//! Bad input gives typed errors.

use diptych_core::{Association, OnlineEstimator, SetupError};
use diptych_datasets::simulator::{ControlKind, SimConfig, simulate};
use diptych_fastslam::{FastSlam, FastSlamConfig};
use diptych_models::{AnyMotionModel, OdometryModel};

#[test]
fn invalid_configs_and_sensors_are_rejected() {
    let stream = simulate(&SimConfig::default()).expect("valid simulation");
    let zero = FastSlamConfig {
        particles: 0,
        ..FastSlamConfig::default()
    };
    assert!(matches!(
        FastSlam::from_stream(zero, &stream),
        Err(SetupError::Config(_))
    ));
    let mut bad_sensor = stream.clone();
    bad_sensor
        .sensor
        .as_mut()
        .expect("landmark sensor")
        .covariance[(0, 0)] = -1.0;
    assert!(matches!(
        FastSlam::from_stream(FastSlamConfig::default(), &bad_sensor),
        Err(SetupError::Noise(_))
    ));
    let mut bad_motion = stream.clone();
    bad_motion.motion = AnyMotionModel::Odometry(OdometryModel);
    assert!(matches!(
        FastSlam::from_stream(FastSlamConfig::default(), &bad_motion),
        Err(SetupError::InvalidStream(_))
    ));
}

#[test]
fn bad_steps_are_errors_not_panics() {
    let stream = simulate(&SimConfig::default()).expect("valid simulation");
    let known = FastSlamConfig {
        particles: 2,
        association: Association::known(),
        ..FastSlamConfig::default()
    };
    let mut filter = FastSlam::from_stream(known, &stream).expect("valid");
    let mut clutter = stream.steps[5].clone();
    clutter
        .observations
        .iter_mut()
        .for_each(|o| o.landmark = None);
    if !clutter.observations.is_empty() {
        assert!(filter.step(&clutter).is_err());
    }
    let odometry = simulate(&SimConfig {
        control: ControlKind::Odometry,
        ..SimConfig::default()
    })
    .expect("valid simulation");
    let err = filter
        .step(&odometry.steps[0])
        .expect_err("odometry control on a velocity model");
    assert_eq!(err.step, 1);
    let mut nan = stream.steps[0].clone();
    nan.observations.push(diptych_core::Observation {
        z: nalgebra::Vector2::new(f64::NAN, 0.0),
        landmark: Some(1),
    });
    assert!(filter.step(&nan).is_err());
}

#[test]
fn a_step_that_zeroes_every_weight_is_reported() {
    let stream = simulate(&SimConfig::default()).expect("valid simulation");
    // Two new landmarks at ln p0 = -1e308 each: the step's log factor is
    // minus infinity for every particle.
    let config = FastSlamConfig {
        particles: 4,
        association: Association::maximum_likelihood(),
        new_landmark_log_likelihood: -1e308,
        ..FastSlamConfig::default()
    };
    let (k, step) = stream
        .steps
        .iter()
        .enumerate()
        .find(|(_, s)| s.observations.len() >= 2)
        .expect("a step with two observations");
    let mut filter = FastSlam::from_stream(config, &stream).expect("valid");
    for earlier in &stream.steps[..k] {
        filter.step(earlier).expect("valid step");
    }
    assert!(filter.weight_collapses().is_empty());
    filter.step(step).expect("valid step");
    let collapses = filter.weight_collapses();
    assert_eq!(collapses.len(), 1, "{collapses:?}");
    assert_eq!(collapses[0].step, k + 1);
    assert_eq!(collapses[0].minus_infinity, 4);
    assert_eq!(collapses[0].not_a_number, 0);
    assert!(
        collapses[0]
            .to_string()
            .contains("every particle's weight is zero")
    );
    // The filter carries on from uniform weights.
    assert!(filter.weights().iter().all(|&w| (w - 0.25).abs() < 1e-12));
}

//! Every online estimator follows one lifecycle: reset builds the models
//! from the stream or says why it cannot, a step before a successful reset
//! is an error, a control the motion model does not interpret is an error,
//! and a reset to another stream takes that stream's models.

use diptych_core::{OnlineEstimator, SetupError, Stream};
use diptych_datasets::simulator::{ControlKind, SimConfig, simulate};
use diptych_ekf::{EkfConfig, EkfSlam};
use diptych_fastslam::{FastSlam, FastSlamConfig};
use diptych_models::{AnyMotionModel, OdometryModel};
use diptych_smoother::isam2::{Isam2Estimator, Isam2EstimatorConfig};

fn stream(control: ControlKind) -> Stream {
    simulate(&SimConfig {
        control,
        ..SimConfig::default()
    })
    .expect("simulate")
}

/// Fresh estimators of every kind; FastSLAM is built on `built_on`.
fn estimators(built_on: &Stream) -> Vec<Box<dyn OnlineEstimator>> {
    let fastslam = FastSlamConfig {
        particles: 10,
        ..FastSlamConfig::default()
    };
    vec![
        Box::new(Isam2Estimator::new(Isam2EstimatorConfig::default())),
        Box::new(EkfSlam::new(EkfConfig::known()).expect("config")),
        Box::new(FastSlam::from_stream(fastslam, built_on).expect("filter")),
    ]
}

#[test]
fn a_stream_whose_controls_its_motion_model_does_not_consume_fails_reset_and_every_later_step() {
    let good = stream(ControlKind::Velocity);
    let mut bad = good.clone();
    bad.motion = AnyMotionModel::Odometry(OdometryModel);
    for mut estimator in estimators(&good) {
        let name = estimator.name().to_string();
        let error = estimator.reset(&bad).expect_err(&name);
        assert!(
            matches!(error, SetupError::InvalidStream(_)),
            "{name}: {error}"
        );
        assert!(estimator.step(&good.steps[0]).is_err(), "{name}");
    }
}

#[test]
fn a_step_before_reset_is_an_error() {
    let good = stream(ControlKind::Velocity);
    let mut isam2 = Isam2Estimator::new(Isam2EstimatorConfig::default());
    assert!(isam2.step(&good.steps[0]).is_err());
    let mut ekf = EkfSlam::new(EkfConfig::known()).expect("config");
    assert!(ekf.step(&good.steps[0]).is_err());
}

#[test]
fn a_control_the_motion_model_does_not_interpret_is_an_error_not_a_pose_left_unchanged() {
    let velocity = stream(ControlKind::Velocity);
    let odometry = stream(ControlKind::Odometry);
    for mut estimator in estimators(&velocity) {
        let name = estimator.name().to_string();
        estimator.reset(&velocity).expect(&name);
        let error = estimator
            .step(&odometry.steps[0])
            .expect_err("an odometry control under a velocity model");
        assert!(error.message.contains("does not match"), "{name}: {error}");
        assert_eq!(estimator.estimate().trajectory.len(), 1, "{name}");
    }
}

#[test]
fn a_reset_to_another_stream_takes_that_streams_models() {
    let velocity = stream(ControlKind::Velocity);
    let odometry = stream(ControlKind::Odometry);
    for mut estimator in estimators(&velocity) {
        let name = estimator.name().to_string();
        estimator.reset(&odometry).expect(&name);
        for step in &odometry.steps[..20] {
            estimator.step(step).expect(&name);
        }
        assert_eq!(estimator.estimate().trajectory.len(), 21, "{name}");
    }
}

//! EKF-SLAM on simulated worlds with known ground truth.

mod common;

use common::{World, position_rmse};
use diptych_core::{Association, Exclusion, Gates};
use diptych_core::{Observation, OnlineEstimator, SetupError, Step, Stream};
use diptych_ekf::{EkfConfig, EkfSlam};
use diptych_geometry::{LieGroup, Se2};
use diptych_models::{Control, VelocityControl};
use nalgebra::{SymmetricEigen, Vector2};
use std::collections::{BTreeMap, BTreeSet};

fn run(config: EkfConfig, stream: &Stream) -> EkfSlam {
    let mut ekf = EkfSlam::new(config).expect("valid config");
    ekf.reset(stream).expect("reset");
    for step in &stream.steps {
        ekf.step(step).expect("step");
    }
    ekf
}

fn truth_pose(stream: &Stream, k: usize) -> Se2 {
    stream.truth.as_ref().expect("simulated").poses[k].expect("known")
}

fn observed_landmarks(stream: &Stream) -> BTreeSet<u64> {
    stream
        .steps
        .iter()
        .flat_map(|s| s.observations.iter().filter_map(|o| o.landmark))
        .collect()
}

/// Maximum likelihood with the new-landmark gate at the `1 - 1e-4`
/// quantile of `chi^2(2)` (18.4) instead of the default 0.999 (13.8): over
/// the 408 sightings of these worlds the default gate starts about one
/// duplicate landmark per run, and these tests check the association
/// logic, not the choice of gate.
fn ml(exclusion: Exclusion) -> EkfConfig {
    let gates = Gates::chi_square(0.99, 1.0 - 1e-4, 2.0).expect("valid probabilities");
    EkfConfig::with(Association {
        gates,
        ..Association::maximum_likelihood().with_exclusion(exclusion)
    })
}

/// 95% band of the average NEES of a 3-dof pose over 10 runs:
/// chi-square(30) quantiles 16.791 and 46.979 (tables), divided by 10.
const NEES_BAND_10_RUNS: (f64, f64) = (1.6791, 4.6979);

#[test]
fn known_association_loop_is_accurate_and_consistent() {
    let world = World::loop_world();
    let mut nees_sum = 0.0;
    for seed in 1..=10 {
        let stream = world.simulate(seed);
        let ekf = run(EkfConfig::known(), &stream);
        let estimate = ekf.estimate();
        assert_eq!(estimate.trajectory.len(), stream.steps.len() + 1);
        let rmse = position_rmse(&estimate.trajectory, &stream);
        assert!(rmse < 0.5, "seed {seed}: position RMSE {rmse} m");
        let last = *estimate.trajectory.last().expect("poses");
        let truth = truth_pose(&stream, stream.steps.len());
        let error = last.local(&truth);
        let covariance = estimate.pose_covariance.expect("ekf has a covariance");
        let nees = error.dot(&(covariance.try_inverse().expect("invertible") * error));
        nees_sum += nees;
        assert_eq!(estimate.landmarks.len(), observed_landmarks(&stream).len());
        for (id, position) in &estimate.landmarks {
            let true_position = world.landmarks[id];
            assert!(
                (position - true_position).norm() < 1.0,
                "seed {seed}: landmark {id}"
            );
        }
    }
    let average = nees_sum / 10.0;
    assert!(
        average > NEES_BAND_10_RUNS.0 && average < NEES_BAND_10_RUNS.1,
        "average NEES {average} outside {NEES_BAND_10_RUNS:?}"
    );
}

#[test]
fn maximum_likelihood_recovers_well_separated_landmarks() {
    let world = World::loop_world();
    let cases = [
        (3, Exclusion::Greedy),
        (4, Exclusion::Off),
        (3, Exclusion::Optimal),
    ];
    for (seed, exclusion) in cases {
        let stream = world.simulate(seed);
        let ekf = run(ml(exclusion), &stream);
        assert_eq!(
            ekf.landmark_count(),
            observed_landmarks(&stream).len(),
            "seed {seed}"
        );
        let truth = &stream.truth.as_ref().expect("simulated").associations;
        let mut mapping: BTreeMap<u64, BTreeSet<u64>> = BTreeMap::new();
        let (mut rejected, mut total) = (0, 0);
        for (estimated, true_ids) in ekf.associations().iter().zip(truth) {
            for (e, t) in estimated.iter().zip(true_ids) {
                total += 1;
                match e {
                    Some(e) => {
                        mapping
                            .entry(*e)
                            .or_default()
                            .insert(t.expect("no clutter"));
                    }
                    None => rejected += 1,
                }
            }
        }
        assert!(
            mapping.values().all(|t| t.len() == 1),
            "an estimated landmark took two true ones"
        );
        // The 0.99 gate rejects about 1% of correct observations (those
        // between the gate and the new-landmark threshold).
        assert!(
            rejected * 100 < 3 * total,
            "seed {seed}: {rejected} of {total} rejected"
        );
        let rmse = position_rmse(&ekf.estimate().trajectory, &stream);
        eprintln!(
            "ml seed {seed} {exclusion}: {} landmarks, {rejected} of {total} rejected, RMSE {rmse:.4} m",
            ekf.landmark_count()
        );
        assert!(rmse < 0.5, "seed {seed}: position RMSE {rmse} m");
    }
}

fn assert_symmetric_psd(ekf: &EkfSlam, step: usize) {
    let p = ekf.covariance().expect("reset").clone_owned();
    let asymmetry = (&p - p.transpose()).amax();
    assert!(
        asymmetry < 1e-12 * p.amax().max(1.0),
        "step {step}: asymmetry {asymmetry}"
    );
    let eigen = SymmetricEigen::new(p.clone());
    let smallest = eigen.eigenvalues.min();
    assert!(smallest > -1e-9, "step {step}: eigenvalue {smallest}");
}

#[test]
fn covariance_stays_symmetric_positive_semidefinite() {
    let stream = World::loop_world().simulate(5);
    let mut ekf = EkfSlam::new(ml(Exclusion::Greedy)).expect("valid config");
    ekf.reset(&stream).expect("reset");
    for (k, step) in stream.steps.iter().enumerate() {
        ekf.step(step).expect("step");
        assert_symmetric_psd(&ekf, k + 1);
    }
}

/// The stream with one observation 100 sigma (10 m in range) from the
/// truth added at step 60, claiming to be of a landmark seen there.
fn with_outlier(stream: &Stream) -> (Stream, usize) {
    let mut stream = stream.clone();
    let step = &mut stream.steps[59];
    let first = step.observations[0];
    step.observations.push(Observation {
        z: first.z + Vector2::new(10.0, 0.0),
        landmark: first.landmark,
    });
    let index = step.observations.len() - 1;
    (stream, index)
}

#[test]
fn an_observation_100_sigma_away_is_gated() {
    let clean = World::loop_world().simulate(6);
    let (stream, outlier) = with_outlier(&clean);
    let known = run(EkfConfig::known_gated(), &stream);
    assert_eq!(
        known.associations()[59][outlier],
        None,
        "known association gates the outlier"
    );
    let ungated = run(EkfConfig::known(), &stream);
    assert_eq!(
        ungated.associations()[59][outlier],
        stream.steps[59].observations[outlier].landmark,
        "without a gate every observation with an id is used"
    );
    let rmse = position_rmse(&known.estimate().trajectory, &stream);
    assert!(rmse < 0.5, "position RMSE {rmse}");

    let unknown = run(ml(Exclusion::Greedy), &stream);
    let estimate = unknown.estimate();
    assert!(
        estimate
            .trajectory
            .iter()
            .all(|p| p.to_vector().iter().all(|v| v.is_finite()))
    );
    assert!(
        unknown
            .covariance()
            .expect("reset")
            .iter()
            .all(|v| v.is_finite())
    );
    let true_count = observed_landmarks(&clean).len();
    assert!(
        unknown.landmark_count() <= true_count + 1,
        "{}",
        unknown.landmark_count()
    );
    let outlier_id = unknown.associations()[59][outlier];
    let matched_ids: BTreeSet<u64> = unknown.associations()[59][..outlier]
        .iter()
        .flatten()
        .copied()
        .collect();
    assert!(
        outlier_id.is_none_or(|id| !matched_ids.contains(&id)),
        "outlier merged into a seen landmark"
    );
    let rmse = position_rmse(&estimate.trajectory, &stream);
    eprintln!(
        "outlier: {} landmarks of {true_count}, outlier id {outlier_id:?}, RMSE {rmse:.4} m",
        unknown.landmark_count()
    );
    assert!(rmse < 0.5);
}

/// Expected baseline behaviour, not a defect: with strong odometry noise
/// and landmarks in close pairs, maximum-likelihood association makes
/// wrong, irreversible matches and EKF-SLAM diverges (Montemerlo et al.
/// 2003 show FastSLAM with per-particle association surviving this), while
/// the same filter with the true correspondences stays close.
#[test]
fn high_odometry_noise_with_ambiguous_association_diverges() {
    let world = World::ambiguous_world();
    let runs = 6;
    let mut diverged = 0;
    let mut known_errors = Vec::new();
    for seed in 1..=runs {
        let stream = world.simulate(seed);
        let known = position_rmse(
            &run(EkfConfig::known(), &stream).estimate().trajectory,
            &stream,
        );
        let unknown = position_rmse(
            &run(ml(Exclusion::Greedy), &stream).estimate().trajectory,
            &stream,
        );
        known_errors.push(known);
        eprintln!("ambiguous seed {seed}: known RMSE {known:.3} m, ml RMSE {unknown:.3} m");
        if unknown > 2.0 && unknown > 3.0 * known {
            diverged += 1;
        }
    }
    known_errors.sort_by(f64::total_cmp);
    let median_known = 0.5 * (known_errors[2] + known_errors[3]);
    assert!(
        median_known < 1.0,
        "known association median RMSE {median_known} m"
    );
    assert!(diverged >= 4, "only {diverged} of {runs} runs diverged");
}

#[test]
fn bad_input_gives_typed_errors() {
    let stream = World::loop_world().simulate(7);
    let mut ekf = EkfSlam::new(EkfConfig::known()).expect("valid config");
    assert!(ekf.step(&stream.steps[0]).is_err(), "step before reset");
    ekf.reset(&stream).expect("reset");
    let wrong_control = Step {
        looked: true,
        scan: None,
        time: 1.0,
        controls: vec![Control::Velocity(VelocityControl {
            v: 1.0,
            omega: 0.0,
            dt: 0.1,
        })],
        observations: Vec::new(),
    };
    let error = ekf
        .step(&wrong_control)
        .expect_err("velocity control on an odometry stream");
    assert_eq!(error.step, 1);
    let mut not_finite = stream.steps[0].clone();
    not_finite.observations.push(Observation {
        z: Vector2::new(f64::NAN, 0.0),
        landmark: Some(1),
    });
    assert!(ekf.step(&not_finite).is_err());
    let mut bad_sensor = stream.clone();
    bad_sensor
        .sensor
        .as_mut()
        .expect("landmark sensor")
        .covariance[(0, 0)] = -1.0;
    assert!(matches!(ekf.reset(&bad_sensor), Err(SetupError::Noise(_))));
    assert!(ekf.step(&stream.steps[0]).is_err());
    assert_eq!(ekf.estimate().trajectory.len(), 0);
    ekf.reset(&stream).expect("reset");
    ekf.step(&stream.steps[0]).expect("a fresh reset recovers");
    let negative = EkfConfig {
        known_gate: Some(-1.0),
        ..EkfConfig::known()
    };
    assert!(EkfSlam::new(negative).is_err());
}

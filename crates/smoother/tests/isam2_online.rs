//! The iSAM2 online estimator on simulated streams with ground truth.

use diptych_core::{Association, Exclusion, OnlineEstimator, SensorKind, Stream};
use diptych_datasets::simulator::{ControlKind, SimConfig, simulate};
use diptych_smoother::isam2::{GatingCache, Isam2Estimator, Isam2EstimatorConfig};
use diptych_smoother::{L, X};
use nalgebra::{Matrix2, Vector2};

/// Runs `stream` through a fresh estimator; returns it.
fn run(stream: &Stream, config: Isam2EstimatorConfig) -> Isam2Estimator {
    let mut estimator = Isam2Estimator::new(config);
    estimator.reset(stream).expect("reset");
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
    let model = stream.motion;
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
    let association = Association::maximum_likelihood();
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
    let association = Association::maximum_likelihood();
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

/// Largest absolute difference of two matrices over the largest entry of the first.
fn relative_difference(a: &nalgebra::DMatrix<f64>, b: &nalgebra::DMatrix<f64>) -> f64 {
    assert_eq!(a.shape(), b.shape());
    (a - b).amax() / a.amax()
}

#[test]
fn pairwise_marginals_from_checkpoints_equal_the_joint_marginals() {
    let config = SimConfig {
        seed: 11,
        ..SimConfig::default()
    };
    let mut stream = simulate(&config).expect("simulate");
    // The first lap, its loop closure and relinearisations included.
    stream.steps.truncate(320);
    let mut estimator = Isam2Estimator::new(Isam2EstimatorConfig::default());
    estimator.reset(&stream).expect("reset");
    let mut cache = GatingCache::new();
    let (mut walked_cached, mut walked_fresh, mut compared) = (0, 0, 0);
    for (k, step) in stream.steps.iter().enumerate() {
        estimator.step(step).expect("step");
        let isam = estimator.isam();
        let pose = estimator.latest_pose_key();
        let ids: Vec<u64> = estimator.estimate().landmarks.iter().map(|l| l.0).collect();
        let keys: Vec<_> = ids.iter().map(|&id| L(id)).collect();
        let cached = isam
            .pose_landmark_marginals(pose, &keys, &mut cache)
            .expect("marginals");
        walked_cached += cache.cliques_walked();
        let mut fresh_cache = GatingCache::new();
        let fresh = isam
            .pose_landmark_marginals(pose, &keys, &mut fresh_cache)
            .expect("marginals");
        walked_fresh += fresh_cache.cliques_walked();
        assert_eq!(cached.with.len(), keys.len());
        assert!(relative_difference(&fresh.pose, &cached.pose) < 1e-12);
        for (f, c) in fresh.with.iter().zip(&cached.with) {
            assert!(relative_difference(&f.1, &c.1) < 1e-9, "step {k}");
            assert!((&f.0 - &c.0).amax() < 1e-9 * f.1.amax().max(fresh.pose.amax()));
        }
        if k % 8 != 0 {
            continue;
        }
        let pose_cov = isam.marginal_covariance(pose).expect("pose marginal");
        assert!(
            relative_difference(&pose_cov, &cached.pose) < 1e-9,
            "step {k}"
        );
        for (key, (cross, own)) in keys.iter().zip(&cached.with) {
            let joint = isam.joint_covariance(&[pose, *key]).expect("joint");
            let scale = joint.amax();
            let expected_cross = joint.view((3, 0), (2, 3)).into_owned();
            let expected_own = joint.view((3, 3), (2, 2)).into_owned();
            assert!(
                (&expected_cross - cross).amax() < 1e-9 * scale,
                "step {k} {key:?}"
            );
            assert!(
                (&expected_own - own).amax() < 1e-9 * scale,
                "step {k} {key:?}"
            );
            compared += 1;
        }
    }
    assert!(compared > 1000, "only {compared} joints compared");
    // The checkpoints spare most of the walk up the tree.
    assert!(
        2 * walked_cached < walked_fresh,
        "walked {walked_cached} cliques with checkpoints, {walked_fresh} without"
    );
    assert!(
        isam_marginals_reject_a_fixed_or_unknown_key(&estimator),
        "an unknown key is an error"
    );
}

fn isam_marginals_reject_a_fixed_or_unknown_key(estimator: &Isam2Estimator) -> bool {
    let mut cache = GatingCache::new();
    let pose = estimator.latest_pose_key();
    estimator
        .isam()
        .pose_landmark_marginals(pose, &[L(1_000_000)], &mut cache)
        .is_err()
        && estimator
            .isam()
            .pose_landmark_marginals(X(1_000_000), &[], &mut cache)
            .is_err()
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

#[test]
fn mutual_exclusion_gives_each_landmark_to_one_observation_of_a_step() {
    let config = SimConfig {
        seed: 11,
        ..SimConfig::default()
    };
    let mut stream = simulate(&config).expect("simulate");
    stream.steps.truncate(320);
    for exclusion in [Exclusion::Greedy, Exclusion::Optimal] {
        let estimator = run(
            &stream,
            Isam2EstimatorConfig {
                association: Association::maximum_likelihood().with_exclusion(exclusion),
                ..Isam2EstimatorConfig::default()
            },
        );
        let matched = estimator.associations().iter().flatten().flatten().count();
        assert!(matched > 500, "{exclusion}: only {matched} associated");
        for (k, step) in estimator.associations().iter().enumerate() {
            let mut ids: Vec<u64> = step.iter().flatten().copied().collect();
            let all = ids.len();
            ids.sort_unstable();
            ids.dedup();
            assert_eq!(ids.len(), all, "{exclusion}: a landmark twice at step {k}");
        }
    }
    let mut sampled = Isam2Estimator::new(Isam2EstimatorConfig {
        association: Association::monte_carlo(),
        ..Isam2EstimatorConfig::default()
    });
    let error = sampled.reset(&stream).expect_err("no Monte Carlo");
    assert!(error.to_string().contains("Monte Carlo"), "{error}");
}

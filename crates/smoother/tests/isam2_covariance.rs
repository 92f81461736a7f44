//! iSAM2's covariances at the estimate `theta (+) delta`, not at the
//! linearisation point `theta`.

use diptych_core::{FactorKind, OnlineEstimator, VarId};
use diptych_datasets::simulator::{SimConfig, simulate};
use diptych_geometry::{LieGroup, Se2};
use diptych_smoother::factors::from_kind;
use diptych_smoother::isam2::{Isam2, Isam2Estimator, Isam2EstimatorConfig, Isam2Params};
use diptych_smoother::{Values, X};
use nalgebra::{DMatrix, Matrix3, Vector3};

/// Largest entry of `a - b` over the largest entry of `b`.
fn relative_difference(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).amax() / b.amax()
}

#[test]
fn a_pose_held_by_a_prior_has_the_priors_covariance_at_its_estimate() {
    // One pose, initialised 0.4 rad and a metre or so away from the mean of
    // its prior, never relinearised: the Gauss-Newton step lands on the
    // prior's mean (`delta = -Log(z^-1 theta)`), where the posterior
    // covariance in the right tangent is the prior's own, `Omega^-1`.
    let z = Se2::new(2.0, -1.0, 0.3);
    let theta = z.compose(&Se2::new(0.8, 0.6, 0.4));
    let sigmas = Vector3::new(0.2, 0.1, 0.05);
    let information = Matrix3::from_diagonal(&sigmas.map(|s| 1.0 / (s * s)));
    let mut isam = Isam2::new(Isam2Params {
        relinearize_skip: 0,
        ..Isam2Params::default()
    });
    let mut values = Values::new();
    values.insert(X(0), theta).expect("finite");
    let prior = FactorKind::Prior2 {
        var: VarId::Pose(0),
        z,
        information,
    };
    isam.update(vec![from_kind(&prior, None).expect("valid")], &values, &[])
        .expect("update");
    let Some(estimate) = isam.estimate_of::<Se2, 3>(X(0)) else {
        panic!("a pose");
    };
    assert!(z.between(&estimate).log().amax() < 1e-12);
    let truth = DMatrix::from_fn(
        3,
        3,
        |i, j| if i == j { sigmas[i] * sigmas[i] } else { 0.0 },
    );
    let at_estimate = isam
        .marginal_covariance_at_estimate(X(0))
        .expect("covariance");
    let at_theta = isam.marginal_covariance(X(0)).expect("covariance");
    // First order in delta: the rest is of the order of |delta|^2.
    let error = relative_difference(&at_estimate, &truth);
    let before = relative_difference(&at_theta, &truth);
    assert!(error < 0.05, "at the estimate: {error}");
    assert!(
        before > 4.0 * error,
        "at theta: {before}, at the estimate: {error}"
    );
}

#[test]
fn the_estimators_pose_covariance_is_taken_at_the_estimate() {
    let stream = simulate(&SimConfig {
        seed: 5,
        ..SimConfig::default()
    })
    .expect("simulate");
    let mut estimator = Isam2Estimator::new(Isam2EstimatorConfig {
        landmark_covariances: false,
        ..Isam2EstimatorConfig::default()
    });
    estimator.reset(&stream).expect("reset");
    let mut moved = 0;
    for step in &stream.steps {
        estimator.step(step).expect("step");
        let key = estimator.latest_pose_key();
        let isam = estimator.isam();
        let delta = Vector3::from_column_slice(isam.delta_of(key).expect("a free pose"));
        let p = isam.marginal_covariance(key).expect("covariance");
        let p = Matrix3::from_fn(|i, j| p[(i, j)]);
        let jacobian = Se2::right_jacobian(&delta);
        let expected = jacobian * p * jacobian.transpose();
        let reported = estimator.estimate().pose_covariance.expect("a covariance");
        assert!(
            (reported - expected).amax() <= 1e-12 * expected.amax(),
            "{reported} against {expected}"
        );
        if (expected - p).amax() > 1e-3 * p.amax() {
            moved += 1;
        }
    }
    // The comparison is not empty: on many steps the newest pose's delta
    // moves its covariance by more than 0.1%.
    assert!(moved > stream.steps.len() / 10, "{moved} steps");
}

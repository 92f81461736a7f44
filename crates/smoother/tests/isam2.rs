//! iSAM2 against batch Gauss-Newton and dense linear algebra on random
//! small graphs: estimates, factor removal, marginals, unconstrained poses,
//! with both clique factorisations.

mod isam2_common;

use diptych_core::{FactorKind, Value, VarId};
use diptych_geometry::{LieGroup, Se2};
use diptych_smoother::factors::from_kind;
use diptych_smoother::isam2::{Factorization, Isam2, Isam2Error, Isam2Params};
use diptych_smoother::{
    GraphFactor, L, Method, Problem, SmootherError, SolverOptions, StoppingCriteria, Values, X,
    optimize,
};
use isam2_common::{
    dense_system, estimate_value, feed, gauss_newton_step, max_difference, random_world,
};
use nalgebra::DMatrix;

/// Both clique factorisations.
const FACTORIZATIONS: [Factorization; 2] = [Factorization::Cholesky, Factorization::Qr];

/// Exact parameters (every update a Gauss-Newton step) with `factorization`.
fn exact(factorization: Factorization) -> Isam2Params {
    Isam2Params {
        factorization,
        ..Isam2Params::exact()
    }
}

/// Batch Gauss-Newton to convergence on `factors` from `initial`.
fn batch_optimum(factors: &[FactorKind], initial: &Values) -> Values {
    let mut problem = Problem::new(initial.clone());
    for kind in factors {
        problem
            .add_factor(from_kind(kind, None).expect("valid"))
            .expect("factor");
    }
    let options = SolverOptions {
        method: Method::GaussNewton,
        stopping: StoppingCriteria {
            max_iterations: 50,
            relative_error_tol: 1e-14,
            absolute_error_tol: 1e-14,
            error_tol: 0.0,
        },
        ..SolverOptions::default()
    };
    optimize(&mut problem, &options).expect("batch solve");
    problem.values().clone()
}

/// Empty updates with exact parameters until the estimate stops moving.
fn iterate_to_convergence(isam: &mut Isam2) {
    for _ in 0..30 {
        let before = isam.calculate_estimate();
        isam.update(Vec::new(), &Values::new(), &[])
            .expect("update");
        if max_difference(&before, &isam.calculate_estimate()) < 1e-13 {
            return;
        }
    }
}

/// The estimate in the slot order of `reference`.
fn reordered(estimate: &Values, reference: &Values) -> Values {
    reference
        .keys()
        .map(|k| (k, estimate.value(k).expect("present")))
        .collect()
}

#[test]
fn every_exact_update_is_one_gauss_newton_step_of_the_whole_graph() {
    for (factorization, (seed, landmarks)) in FACTORIZATIONS
        .into_iter()
        .flat_map(|f| [(1, 0), (2, 6), (3, 10)].map(|world| (f, world)))
    {
        let world = random_world(seed, 25, 0.3, landmarks);
        let mut isam = Isam2::new(exact(factorization));
        let mut all = Vec::new();
        for step in &world.steps {
            feed(&mut isam, &step.factors);
            all.extend(step.factors.iter().copied());
            let expected = gauss_newton_step(&all, isam.linearization_point());
            let difference = max_difference(&expected, &isam.calculate_estimate());
            assert!(
                difference < 1e-9,
                "{factorization:?}, seed {seed}: {difference:e}"
            );
        }
    }
}

#[test]
fn exact_isam2_equals_a_batch_solve_after_every_step() {
    for (factorization, (seed, landmarks)) in FACTORIZATIONS
        .into_iter()
        .flat_map(|f| [(4, 0), (5, 8)].map(|world| (f, world)))
    {
        let world = random_world(seed, 20, 0.35, landmarks);
        let mut isam = Isam2::new(exact(factorization));
        let mut all = Vec::new();
        let mut loops = 0;
        for step in &world.steps {
            feed(&mut isam, &step.factors);
            all.extend(step.factors.iter().copied());
            loops += step.factors.iter().filter(|f| matches!(f, FactorKind::Between2 { from, to, .. } if keys_apart(*from, *to))).count();
            iterate_to_convergence(&mut isam);
            let estimate = isam.calculate_estimate();
            let batch = batch_optimum(&all, &estimate);
            let difference = max_difference(&batch, &estimate);
            assert!(
                difference < 1e-9,
                "{factorization:?}, seed {seed}: {difference:e}"
            );
        }
        assert!(loops > 0, "seed {seed} has loop closures");
    }
}

fn keys_apart(a: diptych_core::VarId, b: diptych_core::VarId) -> bool {
    match (a, b) {
        (diptych_core::VarId::Pose(i), diptych_core::VarId::Pose(j)) => j > i + 1,
        _ => false,
    }
}

#[test]
fn default_parameters_stay_close_to_the_batch_optimum() {
    let world = random_world(6, 60, 0.25, 8);
    let mut isam = Isam2::new(Isam2Params::default());
    let mut all = Vec::new();
    for step in &world.steps {
        feed(&mut isam, &step.factors);
        all.extend(step.factors.iter().copied());
    }
    let estimate = isam.calculate_estimate();
    let batch = batch_optimum(&all, &estimate);
    let cost = |values: &Values| {
        let mut problem = Problem::new(values.clone());
        for kind in &all {
            problem
                .add_factor(from_kind(kind, None).expect("valid"))
                .expect("factor");
        }
        problem.cost().expect("cost")
    };
    let (incremental, optimum) = (cost(&reordered(&estimate, &batch)), cost(&batch));
    assert!(incremental >= optimum - 1e-9);
    assert!(
        (incremental - optimum) / optimum < 0.01,
        "{incremental} vs {optimum}"
    );
    let difference = max_difference(&batch, &estimate);
    assert!(difference < 0.05, "{difference}");
}

#[test]
fn removing_a_wrong_loop_closure_equals_a_batch_solve_without_it() {
    for factorization in FACTORIZATIONS {
        remove_a_wrong_loop_closure(factorization);
    }
}

/// A wrong loop closure added, then removed, leaves the batch optimum of
/// the graph without it (with exact parameters and `factorization`).
fn remove_a_wrong_loop_closure(factorization: Factorization) {
    let world = random_world(7, 20, 0.3, 4);
    let mut isam = Isam2::new(exact(factorization));
    let mut kept = Vec::new();
    for step in &world.steps[..15] {
        feed(&mut isam, &step.factors);
        kept.extend(step.factors.iter().copied());
    }
    let wrong = FactorKind::Between2 {
        from: VarId::Pose(2),
        to: VarId::Pose(14),
        z: diptych_geometry::Se2::new(3.0, -2.0, 1.0),
        information: world.odometry_information,
    };
    let index = feed(&mut isam, &[wrong])[0];
    iterate_to_convergence(&mut isam);
    let with_wrong = isam.calculate_estimate();
    let result = isam
        .update(Vec::new(), &Values::new(), &[index])
        .expect("removal");
    assert!(result.cliques_reeliminated > 0);
    assert!(isam.factor(index).is_none());
    for step in &world.steps[15..] {
        feed(&mut isam, &step.factors);
        kept.extend(step.factors.iter().copied());
    }
    iterate_to_convergence(&mut isam);
    let estimate = isam.calculate_estimate();
    let batch = batch_optimum(&kept, &estimate);
    assert!(max_difference(&batch, &estimate) < 1e-9);
    assert!(
        max_difference(&with_wrong, &batch) > 0.1,
        "the wrong closure had moved the estimate"
    );
    assert_eq!(
        isam.update(Vec::new(), &Values::new(), &[index]),
        Err(Isam2Error::UnknownFactor(index))
    );
}

/// The dense covariance at the linearisation point and the rows of `key`.
fn dense_covariance(isam: &Isam2, factors: &[FactorKind]) -> (DMatrix<f64>, Vec<usize>) {
    let (h, _, offsets) = dense_system(factors, isam.linearization_point());
    (h.try_inverse().expect("invertible"), offsets)
}

fn block(cov: &DMatrix<f64>, offsets: &[usize], slots: &[usize]) -> DMatrix<f64> {
    let rows: Vec<usize> = slots
        .iter()
        .flat_map(|&s| offsets[s]..offsets[s + 1])
        .collect();
    DMatrix::from_fn(rows.len(), rows.len(), |i, j| cov[(rows[i], rows[j])])
}

#[test]
fn marginals_from_the_bayes_tree_match_the_dense_inverse() {
    for params in FACTORIZATIONS.into_iter().flat_map(|factorization| {
        [
            exact(factorization),
            Isam2Params {
                factorization,
                ..Isam2Params::default()
            },
        ]
    }) {
        let world = random_world(8, 30, 0.3, 8);
        let mut isam = Isam2::new(params);
        let mut all = Vec::new();
        for step in &world.steps {
            feed(&mut isam, &step.factors);
            all.extend(step.factors.iter().copied());
        }
        let (cov, offsets) = dense_covariance(&isam, &all);
        let theta = isam.linearization_point();
        let keys: Vec<_> = theta.keys().collect();
        let mut checked = 0;
        for (i, &a) in keys.iter().enumerate() {
            let marginal = isam.marginal_covariance(a).expect("marginal");
            let expected = block(&cov, &offsets, &[i]);
            assert!(
                (&marginal - &expected).norm() <= 1e-8 * expected.norm(),
                "{a:?}"
            );
            for (j, &b) in keys.iter().enumerate().skip(i + 1).step_by(7) {
                let joint = isam.joint_marginal_covariance(a, b).expect("joint");
                let expected = block(&cov, &offsets, &[i, j]);
                assert!(
                    (&joint - &expected).norm() <= 1e-8 * expected.norm(),
                    "{a:?}, {b:?}"
                );
                checked += 1;
            }
        }
        assert!(checked > 20);
        assert!(isam.marginal_covariance(L(999)).is_err());
    }
}

#[test]
fn a_pose_constrained_only_by_a_later_factor_is_held_and_named() {
    for factorization in FACTORIZATIONS {
        hold_a_late_constrained_pose(factorization);
    }
}

/// A pose that arrives without a factor (CSAIL-like ordering) is held at
/// its initial value and named, until a later factor constrains it; then
/// the estimate is the batch optimum (with exact parameters and
/// `factorization`).
fn hold_a_late_constrained_pose(factorization: Factorization) {
    let world = random_world(9, 12, 0.0, 0);
    let mut isam = Isam2::new(exact(factorization));
    let mut all = Vec::new();
    for step in &world.steps[..5] {
        feed(&mut isam, &step.factors);
        all.extend(step.factors.iter().copied());
    }
    // X(5) arrives without any factor (its odometry is listed with X(6)).
    let x5 = diptych_geometry::Se2::new(5.0, 0.5, 0.2);
    let values: Values = [(X(5), Value::Pose2(x5))].into_iter().collect();
    let result = isam
        .update(Vec::new(), &values, &[])
        .expect("an unconstrained pose is accepted");
    assert_eq!(result.regularized, vec![X(5)]);
    assert_eq!(isam.estimate_of::<Se2, 3>(X(5)), Some(x5));
    let late: Vec<FactorKind> = world.steps[5]
        .factors
        .iter()
        .chain(&world.steps[6].factors)
        .copied()
        .collect();
    let boxed: Vec<Box<dyn GraphFactor>> = late
        .iter()
        .map(|k| from_kind(k, None).expect("valid"))
        .collect();
    let x6 = diptych_geometry::Se2::new(6.0, 0.5, 0.2);
    let values: Values = [(X(6), Value::Pose2(x6))].into_iter().collect();
    let result = isam.update(boxed, &values, &[]).expect("update");
    assert!(result.regularized.is_empty(), "{:?}", result.regularized);
    all.extend(late);
    iterate_to_convergence(&mut isam);
    let estimate = isam.calculate_estimate();
    assert!(max_difference(&batch_optimum(&all, &estimate), &estimate) < 1e-9);
}

#[test]
fn bad_updates_are_typed_errors_and_change_nothing() {
    let world = random_world(10, 5, 0.0, 0);
    let mut isam = Isam2::new(Isam2Params::default());
    for step in &world.steps {
        feed(&mut isam, &step.factors);
    }
    let (factors, variables, before) = (
        isam.num_factors(),
        isam.num_variables(),
        isam.calculate_estimate(),
    );
    let dangling = from_kind(
        &FactorKind::Between2 {
            from: VarId::Pose(4),
            to: VarId::Pose(9),
            z: diptych_geometry::Se2::identity(),
            information: world.odometry_information,
        },
        None,
    )
    .expect("valid");
    let err = isam
        .update(vec![dangling], &Values::new(), &[])
        .expect_err("missing variable");
    assert!(
        matches!(err, Isam2Error::Smoother(SmootherError::MissingVariable { var, .. }) if var == X(9)),
        "{err}"
    );
    let again: Values = [(X(3), Value::Pose2(diptych_geometry::Se2::identity()))]
        .into_iter()
        .collect();
    assert_eq!(
        isam.update(Vec::new(), &again, &[]),
        Err(Isam2Error::Smoother(SmootherError::VariableExists {
            var: X(3)
        }))
    );
    let point: Values = [(X(7), Value::Point2(nalgebra::Vector2::new(1.0, 2.0)))]
        .into_iter()
        .collect();
    let mistyped = from_kind(
        &FactorKind::Between2 {
            from: VarId::Pose(4),
            to: VarId::Pose(7),
            z: diptych_geometry::Se2::identity(),
            information: world.odometry_information,
        },
        None,
    )
    .expect("valid");
    assert!(isam.update(vec![mistyped], &point, &[]).is_err());
    assert_eq!(
        isam.update(Vec::new(), &Values::new(), &[99]),
        Err(Isam2Error::UnknownFactor(99))
    );
    assert_eq!(
        (isam.num_factors(), isam.num_variables()),
        (factors, variables)
    );
    assert_eq!(isam.calculate_estimate(), before);
}

#[test]
fn relinearisation_follows_the_threshold_and_the_skip() {
    let world = random_world(11, 40, 0.3, 0);
    let params = Isam2Params {
        relinearize_skip: 5,
        ..Isam2Params::default()
    };
    let mut isam = Isam2::new(params);
    let mut checked = Vec::new();
    for step in &world.steps {
        feed(&mut isam, &step.factors);
        let result = isam
            .update(Vec::new(), &Values::new(), &[])
            .expect("update");
        checked.push(result.relinearization_checked);
        if !result.relinearization_checked {
            assert_eq!(result.variables_relinearized, 0);
        }
    }
    // Updates 2, 4, ..., 80 are the empty ones; 10, 20, ..., 80 check.
    assert_eq!(checked.iter().filter(|&&c| c).count(), 8);
    let estimate = isam.calculate_best_estimate();
    assert!(isam.cost_at(&estimate).expect("cost").is_finite());
}

#[test]
fn marginals_from_the_bayes_tree_match_the_batch_marginals() {
    use diptych_core::{Factor, PoseGraph};
    use diptych_smoother::marginals::marginal_covariances;
    use diptych_smoother::{Problem, Values};
    let world = random_world(21, 40, 0.25, 6);
    let mut isam = Isam2::new(Isam2Params::default());
    let mut graph = PoseGraph::default();
    for step in &world.steps {
        feed(&mut isam, &step.factors);
        graph
            .factors
            .extend(step.factors.iter().map(|&kind| Factor { kind, line: None }));
    }
    let theta: Values = isam.linearization_point().clone();
    graph.values = theta.to_map();
    let problem = Problem::from_graph(&graph).expect("problem");
    let keys: Vec<_> = theta.keys().collect();
    let batch = marginal_covariances(&problem, &keys).expect("batch marginals");
    for key in keys {
        let expected = &batch[&key];
        let marginal = isam.marginal_covariance(key).expect("marginal");
        assert!(
            (&marginal - expected).norm() <= 1e-8 * expected.norm(),
            "{key:?}: {marginal} vs {expected}"
        );
    }
}

/// The factors of `factors` boxed for an update.
fn boxed(factors: &[FactorKind]) -> Vec<Box<dyn GraphFactor>> {
    factors
        .iter()
        .map(|k| from_kind(k, None).expect("valid"))
        .collect()
}

#[test]
fn deferred_updates_back_substitute_to_the_same_estimate() {
    // Without relinearisation and with no wildfire cut-off, the estimate is
    // the solution of the Bayes tree, however late the back-substitution.
    let params = Isam2Params {
        relinearize_skip: 0,
        wildfire_threshold: 0.0,
        ..Isam2Params::default()
    };
    for (seed, landmarks) in [(31, 0), (32, 6)] {
        let world = random_world(seed, 30, 0.3, landmarks);
        let mut eager = Isam2::new(params);
        let mut deferred = Isam2::new(params);
        for (k, step) in world.steps.iter().enumerate() {
            let mut fresh = Values::new();
            for kind in &step.factors {
                for key in isam2_common::keys_of(kind) {
                    if estimate_value(&eager, key).is_none() && !fresh.contains(key) {
                        let lookup = |q| fresh.value(q).or_else(|| estimate_value(&eager, q));
                        let value = isam2_common::initial_value(kind, key, &lookup)
                            .expect("an initial value");
                        fresh.extend([(key, value)]);
                    }
                }
            }
            eager
                .update(boxed(&step.factors), &fresh, &[])
                .expect("eager update");
            let result = deferred
                .update_deferred(boxed(&step.factors), &fresh, &[])
                .expect("deferred update");
            assert_eq!(result.variables_recomputed, 0, "nothing solved yet");
            let expected = eager.calculate_estimate();
            // A copy back-substituted, then the path of each variable alone.
            let difference = max_difference(&expected, &deferred.calculate_estimate());
            assert!(difference < 1e-10, "seed {seed}: {difference:e}");
            for key in expected.keys() {
                let var = key.var_id().expect("a pose or a landmark");
                let single: Values = [(key, estimate_value(&deferred, var).expect("known"))]
                    .into_iter()
                    .collect();
                let reference: Values = [(key, expected.value(key).expect("built-in"))]
                    .into_iter()
                    .collect();
                let difference = max_difference(&reference, &single);
                assert!(difference < 1e-10, "seed {seed} {key:?}: {difference:e}");
            }
            if k % 7 == 6 {
                assert!(deferred.update_delta() > 0);
                assert_eq!(deferred.update_delta(), 0, "already up to date");
                let difference = max_difference(&expected, &deferred.calculate_estimate());
                assert!(difference < 1e-10, "seed {seed}: {difference:e}");
            }
        }
    }
}

#[test]
fn a_failed_deferred_check_leaves_the_pending_back_substitution_pending() {
    let params = Isam2Params {
        relinearize_skip: 2,
        ..Isam2Params::default()
    };
    let world = random_world(33, 6, 0.0, 0);
    let mut isam = Isam2::new(params);
    let first = &world.steps[0].factors;
    let mut fresh = Values::new();
    for kind in first {
        for key in isam2_common::keys_of(kind) {
            if !fresh.contains(key) {
                let lookup = |q| fresh.value(q);
                let value =
                    isam2_common::initial_value(kind, key, &lookup).expect("an initial value");
                fresh.extend([(key, value)]);
            }
        }
    }
    isam.update_deferred(boxed(first), &fresh, &[])
        .expect("first update");
    let before = isam.calculate_estimate();
    let delta_before: Vec<Vec<f64>> = before
        .keys()
        .map(|k| isam.delta_of(k).expect("known").to_vec())
        .collect();
    // The second update is a relinearisation check; its factor names a
    // variable that exists nowhere, so it fails before changing anything.
    let orphan = FactorKind::Prior2 {
        var: VarId::Pose(999),
        z: diptych_geometry::Se2::identity(),
        information: nalgebra::Matrix3::identity(),
    };
    let error = isam
        .update_deferred(boxed(&[orphan]), &Values::new(), &[])
        .expect_err("missing variable");
    assert!(matches!(
        error,
        Isam2Error::Smoother(SmootherError::MissingVariable { .. })
    ));
    assert_eq!(isam.calculate_estimate(), before);
    let delta_after: Vec<Vec<f64>> = before
        .keys()
        .map(|k| isam.delta_of(k).expect("known").to_vec())
        .collect();
    assert_eq!(delta_after, delta_before);
    assert!(
        isam.update_delta() > 0,
        "the back-substitution is still due"
    );
}

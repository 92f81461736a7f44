//! Error reporting, marginals, solver agreement and robust kernels.

mod common;

use common::graph;
use diptych_core::{Factor, FactorKind, PoseGraph, Value, VarId};
use diptych_geometry::{LieGroup, Se2};
use diptych_smoother::{
    DoglegParams, Gauge, Key, L, LevenbergMarquardtParams, Method, Problem, RobustKernel,
    SmootherError, SolverOptions, StoppingCriteria, X, marginal_covariances,
    marginals::dense_information, optimize,
};
use nalgebra::{Matrix3, Vector2};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn between(from: u64, to: u64, z: Se2, information: Matrix3<f64>) -> Factor {
    Factor {
        kind: FactorKind::Between2 {
            from: VarId::Pose(from),
            to: VarId::Pose(to),
            z,
            information,
        },
        line: Some(from as usize + 1),
    }
}

/// A simulated planar grid walk: `n` poses along a lawn-mower path, odometry
/// and loop closures to the pose of the previous row, with seeded noise.
fn grid_walk(rows: usize, cols: usize, seed: u64) -> (PoseGraph, Vec<Se2>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut truth = Vec::new();
    for r in 0..rows {
        for c in 0..cols {
            let x = if r % 2 == 0 { c } else { cols - 1 - c } as f64;
            let heading = if r % 2 == 0 {
                0.0
            } else {
                std::f64::consts::PI
            };
            truth.push(Se2::new(x, r as f64, heading));
        }
    }
    let sigma = [0.05, 0.05, 0.02];
    let info = Matrix3::from_diagonal(&nalgebra::Vector3::new(
        1.0 / 0.0025,
        1.0 / 0.0025,
        1.0 / 0.0004,
    ));
    let noisy = |z: Se2, rng: &mut ChaCha8Rng| {
        let d = nalgebra::Vector3::from_fn(|i, _| sigma[i] * (rng.random::<f64>() - 0.5) * 3.4);
        z.retract(&d)
    };
    let mut graph = PoseGraph::default();
    let mut factors = Vec::new();
    for i in 1..truth.len() {
        factors.push(between(
            i as u64 - 1,
            i as u64,
            noisy(truth[i - 1].between(&truth[i]), &mut rng),
            info,
        ));
    }
    for i in cols..truth.len() {
        let r = i / cols;
        let c = i % cols;
        let j = (r - 1) * cols + (cols - 1 - c);
        factors.push(between(
            j as u64,
            i as u64,
            noisy(truth[j].between(&truth[i]), &mut rng),
            info,
        ));
    }
    let mut pose = truth[0];
    graph.values.insert(VarId::Pose(0), Value::Pose2(pose));
    for (k, f) in factors.iter().take(truth.len() - 1).enumerate() {
        if let FactorKind::Between2 { z, .. } = f.kind {
            pose = pose.compose(&z);
            graph
                .values
                .insert(VarId::Pose(k as u64 + 1), Value::Pose2(pose));
        }
    }
    graph.factors = factors;
    (graph, truth)
}

fn positions(problem: &Problem, n: usize) -> Vec<Vector2<f64>> {
    (0..n as u64)
        .map(|i| {
            problem
                .values()
                .get::<Se2, 3>(X(i))
                .copied()
                .expect("pose")
                .translation
        })
        .collect()
}

/// Mean position error after the best rigid 2D alignment of `a` onto `b`.
fn ate(a: &[Vector2<f64>], b: &[Vector2<f64>]) -> f64 {
    let n = a.len() as f64;
    let ca = a.iter().sum::<Vector2<f64>>() / n;
    let cb = b.iter().sum::<Vector2<f64>>() / n;
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for (p, q) in a.iter().zip(b) {
        let (p, q) = (p - ca, q - cb);
        sxx += p.dot(&q);
        sxy += p.x * q.y - p.y * q.x;
    }
    let angle = sxy.atan2(sxx);
    let rot = nalgebra::Rotation2::new(angle);
    a.iter()
        .zip(b)
        .map(|(p, q)| (rot * (p - ca) + cb - q).norm())
        .sum::<f64>()
        / n
}

#[test]
fn robust_kernels_resist_wrong_loop_closures() {
    let (clean, _) = grid_walk(8, 10, 3);
    let n = clean.values.len();
    let mut clean_problem = Problem::from_graph(&clean).expect("problem");
    optimize(&mut clean_problem, &SolverOptions::default()).expect("clean solve");
    let reference = positions(&clean_problem, n);
    let mut corrupted = clean.clone();
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let info = Matrix3::from_diagonal(&nalgebra::Vector3::new(400.0, 400.0, 2500.0));
    for _ in 0..8 {
        let i = rng.random_range(0..n as u64);
        let j = rng.random_range(0..n as u64);
        if i.abs_diff(j) > 5 {
            corrupted.factors.push(between(
                i,
                j,
                Se2::new(rng.random_range(-1.0..1.0), 0.0, 0.5),
                info,
            ));
        }
    }
    let mut plain = Problem::from_graph(&corrupted).expect("problem");
    optimize(&mut plain, &SolverOptions::default()).expect("plain solve");
    let plain_ate = ate(&positions(&plain, n), &reference);
    // Redescending kernels with a hard cut-off (Geman-McClure, Tukey) need a
    // start near the optimum; from the odometry chain they are not tested here.
    for kernel in [RobustKernel::Cauchy(1.0), RobustKernel::Dcs(1.0)] {
        let mut robust =
            Problem::from_graph_with_kernel(&corrupted, Some(kernel)).expect("problem");
        optimize(&mut robust, &SolverOptions::default()).expect("robust solve");
        let robust_ate = ate(&positions(&robust, n), &reference);
        println!("{kernel:?}: ATE {robust_ate}, least squares {plain_ate}");
        assert!(
            robust_ate < 0.1,
            "{kernel:?}: ATE {robust_ate} vs the clean optimum"
        );
        assert!(
            plain_ate > 10.0 * robust_ate,
            "plain {plain_ate} should be pulled away ({kernel:?} {robust_ate})"
        );
    }
    assert!(plain_ate > 1.0, "least squares ATE {plain_ate}");
}

#[test]
fn gauss_newton_lm_and_dogleg_agree_at_convergence() {
    let (g, _) = grid_walk(4, 6, 5);
    let strict = StoppingCriteria {
        relative_error_tol: 1e-12,
        absolute_error_tol: 1e-14,
        ..StoppingCriteria::default()
    };
    let mut costs = Vec::new();
    let mut solutions = Vec::new();
    for method in [
        Method::GaussNewton,
        Method::LevenbergMarquardt(LevenbergMarquardtParams::default()),
        Method::Dogleg(DoglegParams::default()),
    ] {
        let mut problem = Problem::from_graph(&g).expect("problem");
        let report = optimize(
            &mut problem,
            &SolverOptions {
                method,
                stopping: strict,
                ..SolverOptions::default()
            },
        )
        .expect("solve");
        costs.push(report.final_cost);
        solutions.push(positions(&problem, g.values.len()));
    }
    for k in 1..costs.len() {
        assert!((costs[k] - costs[0]).abs() < 1e-9 * costs[0], "{costs:?}");
        let diff = solutions[k]
            .iter()
            .zip(&solutions[0])
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
        assert!(diff < 1e-6, "solution {k} differs by {diff}");
    }
}

#[test]
fn marginals_match_the_dense_inverse() {
    for name in ["pose2example", "tinygrid3d"] {
        let mut problem = Problem::from_graph(&graph(name)).expect("problem");
        optimize(&mut problem, &SolverOptions::default()).expect("solve");
        let keys: Vec<Key> = problem
            .values()
            .keys()
            .filter(|&k| !problem.is_fixed(k) && k != X(0))
            .collect();
        let marginals = marginal_covariances(&problem, &keys).expect("marginals");
        let (dense, starts) = dense_information(&problem, &keys).expect("dense");
        let inverse = dense.clone().try_inverse().expect("invertible");
        for (key, start) in keys.iter().zip(starts) {
            let m = &marginals[key];
            let d = m.nrows();
            let reference = inverse.view((start, start), (d, d));
            let rel = (m - reference).norm() / reference.norm();
            assert!(rel < 1e-9, "{name} {key:?}: relative {rel:e}");
        }
    }
}

#[test]
fn a_variable_nothing_constrains_is_named() {
    let mut g = graph("pose2example");
    g.values
        .insert(VarId::Pose(77), Value::Pose2(Se2::new(1.0, 2.0, 0.0)));
    let mut problem = Problem::from_graph(&g).expect("problem");
    let err = optimize(&mut problem, &SolverOptions::default()).expect_err("free variable");
    assert_eq!(err, SmootherError::Unconstrained { vars: vec![X(77)] });
    assert!(err.to_string().contains("x77"), "{err}");
}

#[test]
fn a_gauge_freedom_is_anchored_or_reported() {
    let g = graph("pose2example");
    let mut problem = Problem::from_graph(&g).expect("problem");
    let report = optimize(&mut problem, &SolverOptions::default()).expect("anchored");
    assert_eq!(report.anchored, vec![X(0)]);
    let mut problem = Problem::from_graph(&g).expect("problem");
    let strict = SolverOptions {
        gauge: Gauge::Error,
        ..SolverOptions::default()
    };
    let err = optimize(&mut problem, &strict).expect_err("gauge");
    assert_eq!(err, SmootherError::GaugeFreedom { vars: vec![X(0)] });
}

#[test]
fn a_rank_deficient_system_names_the_variable() {
    // A landmark seen by one range measurement only: its position is not determined.
    let mut g = graph("pose2example");
    g.values
        .insert(VarId::Landmark(5), Value::Point2(Vector2::new(3.0, 4.0)));
    let mut problem = Problem::from_graph(&g).expect("problem");
    let factor = diptych_smoother::BinaryFactor::new(
        X(3),
        VarId::Landmark(5),
        diptych_smoother::factors::Range2 { range: 2.0 },
        diptych_models::Gaussian::from_sigmas([0.1]).expect("noise"),
    );
    problem.add_factor(Box::new(factor)).expect("factor");
    let gn = SolverOptions {
        method: Method::GaussNewton,
        ..SolverOptions::default()
    };
    let err = optimize(&mut problem, &gn).expect_err("rank deficient");
    assert_eq!(err, SmootherError::RankDeficient { vars: vec![L(5)] });
}

#[test]
fn nan_measurements_and_values_are_reported_with_the_factor() {
    let mut g = graph("pose2example");
    if let FactorKind::Between2 { z, .. } = &mut g.factors[4].kind {
        z.translation.x = f64::NAN;
    }
    let line = g.factors[4].line;
    let err = Problem::from_graph(&g).expect_err("nan");
    assert_eq!(
        err,
        SmootherError::NonFiniteFactor {
            factor: diptych_smoother::FactorRef { index: 4, line },
            what: "measurement"
        }
    );
    let mut g = graph("pose2example");
    if let FactorKind::Between2 { information, .. } = &mut g.factors[2].kind {
        information[(0, 0)] = f64::INFINITY;
    }
    assert!(matches!(
        Problem::from_graph(&g),
        Err(SmootherError::NonFiniteFactor {
            what: "information",
            ..
        })
    ));
    let mut g = graph("pose2example");
    g.values
        .insert(VarId::Pose(3), Value::Pose2(Se2::new(f64::NAN, 0.0, 0.0)));
    assert_eq!(
        Problem::from_graph(&g).expect_err("nan value"),
        SmootherError::NonFiniteValue { var: X(3) }
    );
}

/// M3500 with `count` seeded wrong loop closures: random pose pairs far
/// apart along the trajectory, random relative poses, the information of
/// the dataset's own edges.
fn m3500_with_wrong_loop_closures(count: usize, seed: u64) -> PoseGraph {
    let mut graph = graph("m3500");
    let n = graph.values.len() as u64;
    let information = match graph.factors[0].kind {
        FactorKind::Between2 { information, .. } => information,
        _ => Matrix3::identity(),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut added = 0;
    while added < count {
        let i = rng.random_range(0..n);
        let j = rng.random_range(0..n);
        if i.abs_diff(j) < 100 {
            continue;
        }
        let z = Se2::new(
            rng.random_range(-5.0..5.0),
            rng.random_range(-5.0..5.0),
            rng.random_range(-3.0..3.0),
        );
        graph.factors.push(between(i, j, z, information));
        added += 1;
    }
    graph
}

#[test]
fn robust_kernels_keep_m3500_near_its_clean_optimum_despite_wrong_loop_closures() {
    let clean = graph("m3500");
    let n = clean.values.len();
    let mut clean_problem = Problem::from_graph(&clean).expect("problem");
    optimize(&mut clean_problem, &SolverOptions::default()).expect("clean solve");
    let reference = positions(&clean_problem, n);
    let corrupted = m3500_with_wrong_loop_closures(30, 7);
    let mut plain = Problem::from_graph(&corrupted).expect("problem");
    optimize(&mut plain, &SolverOptions::default()).expect("plain solve");
    let plain_ate = ate(&positions(&plain, n), &reference);
    // From M3500's file values (initial cost 1.3e6) Cauchy and Huber stay
    // metres away (Cauchy(1) 6.8 m, Huber(1) 28 m); DCS, which leaves small
    // errors at full weight, recovers the clean optimum.
    for kernel in [RobustKernel::Dcs(1.0), RobustKernel::Dcs(10.0)] {
        let mut robust =
            Problem::from_graph_with_kernel(&corrupted, Some(kernel)).expect("problem");
        let report = optimize(&mut robust, &SolverOptions::default()).expect("robust solve");
        let robust_ate = ate(&positions(&robust, n), &reference);
        println!(
            "{kernel:?}: ATE {robust_ate} m ({} iterations), least squares {plain_ate} m",
            report.iterations
        );
        assert!(
            robust_ate < 0.01,
            "{kernel:?}: ATE {robust_ate} m from the clean optimum"
        );
        assert!(
            plain_ate > 100.0 * robust_ate,
            "least squares {plain_ate} m should be pulled away ({kernel:?}: {robust_ate} m)"
        );
    }
    assert!(plain_ate > 1.0, "least squares ATE {plain_ate} m");
}

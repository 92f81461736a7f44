//! The QR path (sparse QR of the whitened Jacobian): the same optima as
//! Cholesky on the shared datasets, an answer where Cholesky of `H` gives
//! up, and rank deficiency named by variable.

mod common;

use common::{assert_relative, graph};
use diptych_core::{Factor, FactorKind, PoseGraph, Value, VarId};
use diptych_geometry::{LieGroup, Se2};
use diptych_smoother::{
    DoglegParams, Gauge, InitStrategy, L, LevenbergMarquardtParams, LinearSolverKind, LinearSystem,
    Method, Problem, RobustKernel, SmootherError, SolveReport, SolverOptions, X, initialise,
    optimize,
};
use nalgebra::{Matrix3, Rotation2, Vector2, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn solve_with(
    graph: &PoseGraph,
    method: Method,
    kind: LinearSolverKind,
) -> Result<(Problem, SolveReport), SmootherError> {
    let mut problem = Problem::from_graph(graph)?;
    let options = SolverOptions {
        method,
        linear_solver: kind,
        ..SolverOptions::default()
    };
    let report = optimize(&mut problem, &options)?;
    Ok((problem, report))
}

/// QR and Cholesky with `method` on `graph`: both converge, QR to the
/// reference optimum within `tol`, and to Cholesky's cost within `1e-9`.
fn agree(graph: &PoseGraph, method: Method, reference: f64, tol: f64, what: &str) {
    let (_, cholesky) = solve_with(graph, method, LinearSolverKind::Cholesky).expect("cholesky");
    let (_, qr) = solve_with(graph, method, LinearSolverKind::Qr).expect("qr");
    println!(
        "{what}: cholesky {:.12} in {} its ({:.3} s), qr {:.12} in {} its ({:.3} s)",
        cholesky.final_cost,
        cholesky.iterations,
        cholesky.timings.total_s,
        qr.final_cost,
        qr.iterations,
        qr.timings.total_s
    );
    assert!(qr.converged, "{what}: {qr:?}");
    assert_relative(qr.final_cost, reference, tol, what);
    assert_relative(qr.final_cost, cholesky.final_cost, 1e-9, what);
}

#[test]
fn qr_reaches_the_gtsam_optimum_of_pose2example_and_small_grid_3d() {
    let lm = Method::default();
    agree(
        &graph("pose2example"),
        lm,
        0.549486452,
        1e-8,
        "pose2example",
    );
    agree(
        &graph("smallgrid3d"),
        lm,
        517.925334677,
        1e-9,
        "smallGrid3D",
    );
}

#[test]
fn qr_reaches_the_gtsam_optimum_of_m3500() {
    agree(
        &graph("m3500"),
        Method::default(),
        68.957439133,
        1e-9,
        "M3500",
    );
}

#[test]
fn qr_reaches_the_gtsam_optimum_of_garage() {
    agree(
        &graph("garage"),
        Method::default(),
        0.634192400,
        1e-8,
        "garage",
    );
}

#[test]
fn qr_reaches_the_gtsam_optimum_of_sphere2500() {
    agree(
        &graph("sphere2500"),
        Method::default(),
        675.700963,
        1e-8,
        "sphere2500",
    );
}

/// Intel's optimum (see `optima.rs`).
const INTEL_OPTIMUM: f64 = 107.919060574;

#[test]
fn qr_reaches_the_intel_optimum_with_lm_and_with_dogleg() {
    let g = graph("intel");
    let (values, _) = initialise(&g, InitStrategy::Chordal).expect("init");
    let mut chordal = g.clone();
    chordal.values = values.to_map();
    agree(&chordal, Method::default(), INTEL_OPTIMUM, 1e-9, "intel LM");
    // Dogleg from the file's values: the undamped Jacobian (no extra rows).
    let dogleg = Method::Dogleg(DoglegParams::default());
    agree(&g, dogleg, INTEL_OPTIMUM, 1e-9, "intel Dogleg");
}

#[test]
fn qr_with_gauss_newton_and_diagonal_damping_matches_cholesky() {
    let g = graph("m3500");
    let gn = Method::GaussNewton;
    agree(&g, gn, 68.957439133, 1e-9, "M3500 GN");
    let diagonal = Method::LevenbergMarquardt(LevenbergMarquardtParams {
        diagonal_damping: true,
        ..LevenbergMarquardtParams::default()
    });
    agree(
        &graph("garage"),
        diagonal,
        0.634192400,
        1e-8,
        "garage diagonal LM",
    );
}

#[test]
fn one_qr_step_equals_the_cholesky_step() {
    let problem = Problem::from_graph(&graph("m3500")).expect("problem");
    let mut cholesky =
        LinearSystem::new(&problem, Gauge::default(), LinearSolverKind::Cholesky).expect("chol");
    let mut qr = LinearSystem::new(&problem, Gauge::default(), LinearSolverKind::Qr).expect("qr");
    let c0 = cholesky.linearize(&problem).expect("linearize");
    let c1 = qr.linearize(&problem).expect("linearize");
    assert_eq!(c0, c1);
    for lambda in [0.0, 1e-5, 1.0, 1e3] {
        let a = cholesky.solve_step(lambda).expect("cholesky step").to_vec();
        let b = qr.solve_step(lambda).expect("qr step");
        let diff: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
        let norm: f64 = a.iter().map(|x| x * x).sum();
        let rel = (diff / norm).sqrt();
        assert!(rel < 1e-8, "lambda {lambda}: relative difference {rel:e}");
    }
}

#[test]
fn qr_matches_cholesky_under_robust_kernels() {
    // Four wrong loop closures in M3500; Tukey's weight is zero on them at
    // the optimum, so their rows of the whitened Jacobian vanish.
    let mut g = graph("m3500");
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let n = g.values.len() as u64;
    let information = Matrix3::from_diagonal(&Vector3::new(100.0, 100.0, 400.0));
    for _ in 0..4 {
        let from = rng.random_range(0..n / 2);
        let to = rng.random_range(n / 2..n);
        let z = Se2::new(rng.random::<f64>() * 10.0, rng.random::<f64>() * 10.0, 1.0);
        g.factors.push(Factor {
            kind: FactorKind::Between2 {
                from: VarId::Pose(from),
                to: VarId::Pose(to),
                z,
                information,
            },
            line: None,
        });
    }
    for kernel in [RobustKernel::Cauchy(1.0), RobustKernel::Tukey(4.685)] {
        let mut costs = Vec::new();
        for kind in [LinearSolverKind::Cholesky, LinearSolverKind::Qr] {
            let mut problem = Problem::from_graph_with_kernel(&g, Some(kernel)).expect("problem");
            let options = SolverOptions {
                linear_solver: kind,
                ..SolverOptions::default()
            };
            let report = optimize(&mut problem, &options).expect("solve");
            costs.push(report.final_cost);
        }
        assert_relative(costs[1], costs[0], 1e-9, &format!("{kernel:?}"));
    }
}

/// Standard deviations of the corridor's measurements: translation along
/// the stiff and the weak direction (metres), heading (radians).
const STIFF: f64 = 5e-7;
const WEAK: f64 = 1.0;
const HEADING: f64 = 1e-3;

/// A straight corridor of `n` poses one metre apart along x, with odometry
/// and a loop closure every five poses. The translational information is
/// `1 / STIFF^2 = 4e12` along the stiff direction and `1 / WEAK^2 = 1`
/// across it (eigenvalue ratio 4e12): the pivots of `H` fall below 1e-12
/// of its diagonal, where Cholesky gives up, and so does `R_jj^2` relative
/// to the squared column norms of the Jacobian (5e-13 in QR's order), which
/// QR computes accurately. Measurement noise is seeded and
/// uniform: standard deviation `STIFF / sqrt(3)` along the stiff direction,
/// `0.01 / sqrt(3)` m across it (less than the model's), and
/// `HEADING / sqrt(3)` in heading. Returns the graph (values: the noisy
/// odometry chain) and the truth.
fn lopsided_corridor(n: usize, seed: u64) -> (PoseGraph, Vec<Se2>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let truth: Vec<Se2> = (0..n).map(|i| Se2::new(i as f64, 0.0, 0.0)).collect();
    // The stiff direction, at 45 degrees in the body frame.
    let stiff = Rotation2::new(std::f64::consts::FRAC_PI_4) * Vector2::x();
    let weak = Vector2::new(-stiff.y, stiff.x);
    let mut information = Matrix3::zeros();
    let translation =
        stiff * stiff.transpose() / (STIFF * STIFF) + weak * weak.transpose() / (WEAK * WEAK);
    information
        .fixed_view_mut::<2, 2>(0, 0)
        .copy_from(&translation);
    information[(2, 2)] = 1.0 / (HEADING * HEADING);
    let mut measure = |i: usize, j: usize| {
        let mut uniform = || 2.0 * rng.random::<f64>() - 1.0;
        let noise = stiff * (STIFF * uniform()) + weak * (0.01 * uniform());
        let d = Vector3::new(noise.x, noise.y, HEADING * uniform());
        Factor {
            kind: FactorKind::Between2 {
                from: VarId::Pose(i as u64),
                to: VarId::Pose(j as u64),
                z: truth[i].between(&truth[j]).retract(&d),
                information,
            },
            line: None,
        }
    };
    let mut factors: Vec<Factor> = (1..n).map(|i| measure(i - 1, i)).collect();
    for i in (5..n).step_by(5) {
        factors.push(measure(i - 5, i));
    }
    let mut g = PoseGraph::default();
    let mut pose = truth[0];
    g.values.insert(VarId::Pose(0), Value::Pose2(pose));
    for (i, f) in factors.iter().take(n - 1).enumerate() {
        if let FactorKind::Between2 { z, .. } = f.kind {
            pose = pose.compose(&z);
        }
        g.values
            .insert(VarId::Pose(i as u64 + 1), Value::Pose2(pose));
    }
    g.factors = factors;
    (g, truth)
}

fn pose(problem: &Problem, i: u64) -> Se2 {
    problem.values().get::<Se2, 3>(X(i)).copied().expect("pose")
}

#[test]
fn qr_solves_an_ill_conditioned_graph_that_cholesky_rejects() {
    let n = 40;
    let (g, truth) = lopsided_corridor(n, 2);
    // Gauss-Newton until the cost stops decreasing in floating point: the
    // optimum is then as well determined as the problem allows (about
    // 1e-6 m along the weak direction, where the cost is flat to 1e-12).
    let solve = |kind| {
        let mut problem = Problem::from_graph(&g)?;
        let mut options = SolverOptions {
            method: Method::GaussNewton,
            linear_solver: kind,
            ..SolverOptions::default()
        };
        options.stopping.relative_error_tol = 1e-15;
        options.stopping.absolute_error_tol = 1e-15;
        options.stopping.max_iterations = 30;
        optimize(&mut problem, &options).map(|report| (problem, report))
    };
    let err = solve(LinearSolverKind::Cholesky).expect_err("cholesky gives up");
    assert!(
        matches!(err, SmootherError::RankDeficient { .. }),
        "{err:?}"
    );
    let (ldlt, ldlt_report) = solve(LinearSolverKind::Ldlt).expect("ldlt");
    let (qr, qr_report) = solve(LinearSolverKind::Qr).expect("qr");
    println!("ldlt {ldlt_report:?}\nqr {qr_report:?}");
    assert!(qr_report.iterations > 3, "{qr_report:?}");
    assert!(qr_report.final_cost < 1e-6 * qr_report.initial_cost);
    assert_relative(qr_report.final_cost, ldlt_report.final_cost, 1e-10, "cost");
    // Heading: a random walk of n steps of standard deviation
    // HEADING / sqrt(3) bounds the drift; allow four of its sigmas.
    let heading_bound = 4.0 * HEADING / 3f64.sqrt() * (n as f64).sqrt();
    for i in 0..n as u64 {
        let (a, b) = (pose(&qr, i), pose(&ldlt, i));
        let gap = (a.translation - b.translation).norm()
            + (a.rotation.angle() - b.rotation.angle()).abs();
        assert!(gap < 2e-6, "x{i}: qr {a:?} vs ldlt {b:?}");
        let truth_i = truth[i as usize];
        assert!(
            (a.rotation.angle() - truth_i.rotation.angle()).abs() < heading_bound,
            "x{i} heading {a:?}"
        );
        // The weak direction is known to WEAK per measurement only.
        assert!(
            (a.translation - truth_i.translation).norm() < 3.0 * WEAK,
            "x{i} position {a:?}"
        );
    }
}

#[test]
fn a_rank_deficient_jacobian_names_the_variable() {
    // A landmark seen by one range measurement only: its position is not
    // determined; the Jacobian has a dependent column.
    let range_to = |problem: &mut Problem, pose: u64| {
        let factor = diptych_smoother::BinaryFactor::new(
            X(pose),
            VarId::Landmark(5),
            diptych_smoother::factors::Range2 { range: 2.0 },
            diptych_models::Gaussian::from_sigmas([0.1]).expect("noise"),
        );
        problem.add_factor(Box::new(factor)).expect("factor");
    };
    let qr_gn = SolverOptions {
        method: Method::GaussNewton,
        linear_solver: LinearSolverKind::Qr,
        ..SolverOptions::default()
    };
    let expected = SmootherError::RankDeficient { vars: vec![L(5)] };
    let mut g = graph("pose2example");
    g.values
        .insert(VarId::Landmark(5), Value::Point2(Vector2::new(3.0, 4.0)));
    let mut problem = Problem::from_graph(&g).expect("problem");
    range_to(&mut problem, 3);
    assert_eq!(optimize(&mut problem, &qr_gn), Err(expected.clone()));
    // Fewer rows than unknowns: two poses, one odometry factor, and the
    // landmark (4 rows, 5 unknowns once x0 is anchored).
    let mut small = PoseGraph::default();
    small
        .values
        .insert(VarId::Pose(0), Value::Pose2(Se2::new(0.0, 0.0, 0.0)));
    small
        .values
        .insert(VarId::Pose(1), Value::Pose2(Se2::new(1.0, 0.0, 0.0)));
    small
        .values
        .insert(VarId::Landmark(5), Value::Point2(Vector2::new(1.0, 3.0)));
    small.factors.push(Factor {
        kind: FactorKind::Between2 {
            from: VarId::Pose(0),
            to: VarId::Pose(1),
            z: Se2::new(1.0, 0.0, 0.0),
            information: Matrix3::identity(),
        },
        line: None,
    });
    let mut problem = Problem::from_graph(&small).expect("problem");
    range_to(&mut problem, 1);
    assert_eq!(optimize(&mut problem, &qr_gn), Err(expected));
}

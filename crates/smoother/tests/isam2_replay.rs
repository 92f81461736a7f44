//! Pose-graph replay through iSAM2: small graphs against the batch
//! optimum, and M3500 against its known optimum.

mod isam2_common;

use diptych_core::{Factor, FactorKind, PoseGraph, Value, VarId};
use diptych_smoother::isam2::{Isam2Params, ReplayOptions, replay_graph, replay_graph_with};
use diptych_smoother::{Method, Problem, SolverOptions, StoppingCriteria, optimize};
use isam2_common::random_world;

/// Batch optimum of M3500 (GTSAM's and the batch smoother's cost convention).
const M3500_OPTIMUM: f64 = 68.957439133;

/// A pose graph of a random world, without its prior (a gauge freedom the
/// replay anchors), initial values from the true poses perturbed.
fn world_graph(seed: u64, poses: usize, landmarks: usize) -> PoseGraph {
    let world = random_world(seed, poses, 0.3, landmarks);
    let mut graph = PoseGraph::default();
    for (k, pose) in world.truth.iter().enumerate() {
        graph
            .values
            .insert(VarId::Pose(k as u64), Value::Pose2(*pose));
    }
    for (j, l) in world.landmarks.iter().enumerate() {
        graph
            .values
            .insert(VarId::Landmark(j as u64), Value::Point2(*l));
    }
    for step in &world.steps {
        for kind in &step.factors {
            if !matches!(kind, FactorKind::Prior2 { .. }) {
                graph.factors.push(Factor {
                    kind: *kind,
                    line: None,
                });
            }
        }
    }
    graph.values.retain(|k, _| {
        graph
            .factors
            .iter()
            .any(|f| isam2_common::keys_of(&f.kind).contains(k))
    });
    graph
}

fn batch_cost(graph: &PoseGraph) -> f64 {
    let mut problem = Problem::from_graph(graph).expect("problem");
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
    optimize(&mut problem, &options).expect("batch").final_cost
}

#[test]
fn replay_reaches_the_batch_optimum_after_a_final_relinearisation() {
    for (seed, landmarks) in [(21, 0), (22, 6)] {
        let graph = world_graph(seed, 40, landmarks);
        let mut steps = Vec::new();
        let options = ReplayOptions {
            step_costs: true,
            final_relinearizations: 20,
        };
        let report = replay_graph_with(&graph, &Isam2Params::default(), &options, &mut |s| {
            steps.push(s.clone())
        })
        .expect("replay");
        let optimum = batch_cost(&graph);
        assert_eq!(report.steps, 40);
        assert_eq!(steps.len(), 40);
        assert_eq!(report.anchored, vec![VarId::Pose(0)]);
        assert_eq!(report.factors, graph.factors.len());
        assert!(steps.iter().all(|s| s.cost.is_some_and(f64::is_finite)));
        assert!(report.final_cost >= optimum * (1.0 - 1e-9));
        assert!(
            (report.final_cost - optimum) / optimum < 0.05,
            "{} vs {optimum}",
            report.final_cost
        );
        let relinearized = report.relinearized_cost.expect("asked for");
        assert!(
            (relinearized - optimum).abs() <= 1e-9 * optimum,
            "{relinearized} vs {optimum}"
        );
        assert!(report.max_step_ms >= report.p99_step_ms && report.p99_step_ms > 0.0);
        assert!(report.regularized.is_empty());
    }
}

#[test]
fn replay_of_a_graph_with_a_late_constraint_does_not_fail() {
    // Odometry listed out of order: pose 3 has no factor to 0..2, only to 4.
    let mut graph = world_graph(23, 8, 0);
    graph.factors.retain(|f| !matches!(f.kind, FactorKind::Between2 { from, to, .. } if from == VarId::Pose(2) && to == VarId::Pose(3)));
    let bridge = FactorKind::Between2 {
        from: VarId::Pose(2),
        to: VarId::Pose(4),
        z: diptych_geometry::Se2::new(2.0, 0.0, 0.0),
        information: nalgebra::Matrix3::identity() * 100.0,
    };
    graph.factors.push(Factor {
        kind: bridge,
        line: None,
    });
    let report = replay_graph(&graph, &Isam2Params::default(), &mut |_| {}).expect("replay");
    assert_eq!(report.regularized, vec![VarId::Pose(3)]);
    assert!(report.final_cost.is_finite());
}

#[test]
fn m3500_replay_is_close_to_the_batch_optimum() {
    let graph = diptych_datasets::embedded::read("m3500")
        .expect("embedded")
        .0;
    let options = ReplayOptions {
        step_costs: false,
        final_relinearizations: 10,
    };
    // The opt-in model error test relinearises the stiff factors whose
    // `delta` stays below the threshold.
    let with_model_test = Isam2Params {
        model_error_threshold: 0.1,
        ..Isam2Params::default()
    };
    let report =
        replay_graph_with(&graph, &with_model_test, &options, &mut |_| {}).expect("replay");
    println!(
        "m3500: final {:.9} relinearised {:?} total {:.3} s mean {:.3} ms p99 {:.3} ms max {:.3} ms relinearised {}",
        report.final_cost,
        report.relinearized_cost,
        report.total_s,
        report.mean_step_ms,
        report.p99_step_ms,
        report.max_step_ms,
        report.relinearized_total
    );
    assert!(
        (report.final_cost - M3500_OPTIMUM) / M3500_OPTIMUM < 1e-3,
        "{}",
        report.final_cost
    );
    let relinearized = report.relinearized_cost.expect("asked for");
    assert!(
        (relinearized - M3500_OPTIMUM).abs() < 1e-6 * M3500_OPTIMUM,
        "{relinearized}"
    );
}

/// Cost of the Intel dataset at its optimum, as iSAM2 with fine
/// relinearisation and final full relinearisations reaches it.
const INTEL_OPTIMUM: f64 = 107.91906;

#[test]
fn intel_replay_stays_finite_and_reaches_its_optimum() {
    // Intel's information matrices are nearly singular (condition numbers
    // up to 1e11, pose 160 to 161 the worst): cancellation left pivots of
    // Poses 160 and 161 below the tolerance, and replacing them by a unit
    // information made later pivots negative and the estimate NaN at pose 164.
    let graph = diptych_datasets::embedded::read("intel")
        .expect("embedded")
        .0;
    let report = replay_graph(&graph, &Isam2Params::default(), &mut |_| {}).expect("replay");
    assert!(report.final_cost.is_finite());
    assert!(report.values.to_map().values().all(|v| match v {
        diptych_core::Value::Pose2(p) => [p.x(), p.y(), p.theta()].iter().all(|c| c.is_finite()),
        _ => false,
    }));
    let options = ReplayOptions {
        step_costs: false,
        final_relinearizations: 5,
    };
    // The opt-in model error test relinearises the stiff factors whose
    // `delta` stays below the threshold.
    let with_model_test = Isam2Params {
        model_error_threshold: 0.1,
        ..Isam2Params::default()
    };
    let report =
        replay_graph_with(&graph, &with_model_test, &options, &mut |_| {}).expect("replay");
    // The replay's estimate keeps the wildfire back-substitution's
    // tolerance (a clique keeps its delta until it would move by 0.001),
    // which on Intel's stiff factors costs several percent (117.8, 9% above
    // the optimum); the final relinearisations then reach the optimum.
    assert!(
        (report.final_cost - INTEL_OPTIMUM) / INTEL_OPTIMUM < 0.1,
        "{}",
        report.final_cost
    );
    let relinearized = report.relinearized_cost.expect("asked for");
    assert!(
        (relinearized - INTEL_OPTIMUM).abs() < 1e-5 * INTEL_OPTIMUM,
        "{relinearized}"
    );
}

//! iSAM2 and the batch smoother minimise one objective on a stream: both
//! take their factors from `diptych_core::stream_graph`, so with exact
//! updates (threshold 0, skip 1) iSAM2's estimate is the batch optimum and
//! the batch graph's cost scores it against the objective it minimised.

use diptych_core::stream_graph::stream_to_pose_graph;
use diptych_core::{OnlineEstimator, Stream};
use diptych_datasets::simulator::{SimConfig, simulate};
use diptych_smoother::isam2::{Isam2Estimator, Isam2EstimatorConfig, Isam2Params};
use diptych_smoother::{Problem, SolverOptions, StoppingCriteria, optimize};
use nalgebra::Matrix3;

/// The batch optimum's cost and the cost of iSAM2's final estimate, both
/// on the stream's batch graph.
fn batch_and_isam2_costs(stream: &Stream) -> (f64, f64) {
    let graph = stream_to_pose_graph(stream).expect("graph");
    let mut problem = Problem::from_graph(&graph).expect("problem");
    let options = SolverOptions {
        stopping: StoppingCriteria {
            relative_error_tol: 1e-12,
            absolute_error_tol: 1e-12,
            ..StoppingCriteria::default()
        },
        ..SolverOptions::default()
    };
    let report = optimize(&mut problem, &options).expect("batch solve");
    assert!(report.converged, "{report:?}");

    let mut isam2 = Isam2Estimator::new(Isam2EstimatorConfig {
        params: Isam2Params::exact(),
        ..Isam2EstimatorConfig::default()
    });
    isam2.reset(stream).expect("reset");
    for step in &stream.steps {
        isam2.step(step).expect("iSAM2 step");
    }
    for _ in 0..5 {
        isam2.iterate().expect("iSAM2 iteration");
    }
    problem
        .set_values(&isam2.isam().calculate_estimate())
        .expect("iSAM2 estimates every variable of the graph");
    let online = problem.cost().expect("cost at the iSAM2 estimate");
    (report.final_cost, online)
}

fn landmark_stream(seed: u64) -> Stream {
    let stream = simulate(&SimConfig {
        seed,
        ..SimConfig::default()
    })
    .expect("simulate");
    let observed = stream.steps.iter().flat_map(|s| &s.observations).count();
    assert!(observed > 100, "{observed} observations");
    stream
}

#[test]
fn exact_isam2_reaches_the_batch_optimum_on_a_stream_with_landmarks() {
    for seed in [1, 2, 3] {
        let (batch, online) = batch_and_isam2_costs(&landmark_stream(seed));
        assert!(
            (online - batch).abs() <= 1e-6 * batch,
            "seed {seed}: iSAM2 {online} against batch {batch}"
        );
    }
}

#[test]
fn an_exactly_known_start_is_held_fixed_by_both() {
    let mut stream = landmark_stream(4);
    stream.initial_covariance = Matrix3::zeros();
    let graph = stream_to_pose_graph(&stream).expect("graph");
    assert!(graph.fixed.contains(&diptych_core::VarId::Pose(0)));
    let (batch, online) = batch_and_isam2_costs(&stream);
    assert!(
        (online - batch).abs() <= 1e-6 * batch,
        "iSAM2 {online} against batch {batch}"
    );
}

//! One run of the laser pose graph over a laser stream, timed and scored
//! by the relations metric: the path that `diptych laserslam` shares with
//! any other caller (the Python package, the comparison runner).

use crate::EvalError;
use crate::grid_slam::laser_run_ate;
use crate::relations::{RelationsScore, relations_score};
use crate::results::TrajectoryScore;
use crate::scoring::pose_times;
use diptych_core::{Estimate, OnlineEstimator, Stream};
use diptych_datasets::relations::Relation;
use diptych_laser_graph::{LaserPoseGraph, LaserPoseGraphConfig};
use diptych_smoother::SolveReport;
use std::time::Instant;

/// A finished run.
pub struct LaserSlamRun {
    /// The pose graph after the final batch solve (its nodes, closures,
    /// counts and times).
    pub graph: LaserPoseGraph,
    /// The final estimate: the pose at every step, pose 0 first.
    pub estimate: Estimate,
    /// The final batch solve.
    pub batch: SolveReport,
    /// The time of each pose of the trajectory, s.
    pub times: Vec<f64>,
    /// Wall-clock time of the steps and the final solve, s.
    pub time_s: f64,
    /// The relations metric of the trajectory, when relations were given.
    pub relations: Option<RelationsScore>,
    /// The relations metric of scan-matching odometry alone (the front
    /// end's poses), when relations were given.
    pub local_relations: Option<RelationsScore>,
    /// The trajectory's ATE, where the stream has true poses (a
    /// simulated world).
    pub ate: Option<TrajectoryScore>,
    /// Loop closures retracted from the graph (their robust weight fell
    /// below `LaserPoseGraphConfig::retract_weight`), online or in the
    /// final solve.
    pub loop_closures_retracted: usize,
}

/// Runs the laser pose graph with `config` over `stream`, calling
/// `on_step` after each step with its index and the graph, solves the
/// whole graph at the end and scores the trajectory (and the front end's)
/// against `relations`.
///
/// Errors: invalid settings or stream ([`EvalError::EstimatorSetup`]), a
/// step the graph rejects, a failed final solve, relations the trajectory
/// cannot be scored on.
pub fn run_laser_pose_graph(
    stream: &Stream,
    config: LaserPoseGraphConfig,
    relations: Option<&[Relation]>,
    mut on_step: impl FnMut(usize, &LaserPoseGraph),
) -> Result<LaserSlamRun, EvalError> {
    let setup = |message: String| EvalError::EstimatorSetup {
        estimator: format!("laserslam-{}", config.backend.name()),
        message,
    };
    let mut graph = LaserPoseGraph::new(config).map_err(|e| setup(e.to_string()))?;
    graph.reset(stream).map_err(|e| setup(e.to_string()))?;
    let start = Instant::now();
    for (k, step) in stream.steps.iter().enumerate() {
        graph.step(step)?;
        on_step(k, &graph);
    }
    let batch = graph.finish().map_err(EvalError::Smoother)?;
    let time_s = start.elapsed().as_secs_f64();
    let estimate = graph.estimate();
    let times = pose_times(stream);
    let score = |trajectory: &[diptych_geometry::Se2]| {
        relations
            .map(|r| relations_score(&times, trajectory, r))
            .transpose()
    };
    let relations_metric = score(&estimate.trajectory)?;
    let local_relations = score(&graph.local_trajectory())?;
    let ate = laser_run_ate(stream, &estimate.trajectory)?;
    let loop_closures_retracted = graph.counts().closures_retracted;
    Ok(LaserSlamRun {
        graph,
        estimate,
        batch,
        times,
        time_s,
        relations: relations_metric,
        local_relations,
        ate,
        loop_closures_retracted,
    })
}

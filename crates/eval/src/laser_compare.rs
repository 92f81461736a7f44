//! Every laser estimator on the same laser stream, scored the same way: raw
//! odometry (dead reckoning), scan-matching odometry alone (the pose graph's
//! front end, without its loop closures), grid FastSLAM
//! ([`run_grid_fastslam`]) and the laser pose graph ([`run_laser_pose_graph`]:
//! iSAM2 online, a batch solve of the whole graph at the end; both its
//! online estimate at the last step and the batch solution are scored).
//! The pose graph runs first, so that grid FastSLAM's particles can be
//! recorded around the pose graph's largest loop closure
//! ([`crate::laser_views`]). Each
//! trajectory is scored by the relations metric ([`RelationsScore`], when
//! relations are given) and by the ATE ([`TrajectoryScore`], where the
//! stream has true poses). What `diptych compare` does on a laser log.
//!
//! Conventions: poses are `world_from_body` in the stream's world frame,
//! one per step plus the initial pose (pose 0 first, at
//! [`crate::pose_times`]); metres, radians (degrees in the relations
//! metric, as its fields say), seconds.

use crate::EvalError;
use crate::closure_precision::{
    ClosurePrecision, ClosurePrecisionSettings, graph_closure_precision,
};
use crate::grid_slam::{laser_run_ate, run_grid_fastslam};
use crate::laser_slam::run_laser_pose_graph;
use crate::laser_views::{ClosureView, FilterFrame, GraphFrame, GraphRecorder, GridRecorder};
use crate::relations::{RelationsScore, relations_score};
use crate::resources::{PeakMeter, peak_memory_bytes};
use crate::results::TrajectoryScore;
use crate::scoring::pose_times;
use diptych_core::{OnlineEstimator, Stream};
use diptych_datasets::relations::Relation;
use diptych_fastslam::GridFastSlamConfig;
use diptych_geometry::Se2;
use diptych_laser::OccupancyGrid;
use diptych_laser_graph::{BackendTimes, LaserGraphCounts, LaserPoseGraphConfig};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::time::Instant;

/// An estimator of the laser comparison.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LaserEstimator {
    /// Dead reckoning: the controls composed through the stream's motion
    /// model from the initial pose.
    Odometry,
    /// Scan-matching odometry alone: the pose graph's front end (each scan
    /// matched against the current submap), before any loop closure.
    ScanMatching,
    /// Grid FastSLAM: the best particle's trajectory.
    #[serde(rename = "grid-fastslam")]
    GridFastSlam,
    /// The laser pose graph's online estimate: iSAM2's after the last
    /// step, before the final batch solve.
    PoseGraphOnline,
    /// The laser pose graph: iSAM2 online, a batch solve at the end.
    PoseGraph,
}

impl LaserEstimator {
    /// Every estimator, in report order.
    pub const ALL: [LaserEstimator; 5] = [
        LaserEstimator::Odometry,
        LaserEstimator::ScanMatching,
        LaserEstimator::GridFastSlam,
        LaserEstimator::PoseGraphOnline,
        LaserEstimator::PoseGraph,
    ];

    /// The name in tables, file names and JSON.
    pub fn name(self) -> &'static str {
        match self {
            Self::Odometry => "odometry",
            Self::ScanMatching => "scan-matching",
            Self::GridFastSlam => "grid-fastslam",
            Self::PoseGraphOnline => "pose-graph-online",
            Self::PoseGraph => "pose-graph",
        }
    }
}

impl fmt::Display for LaserEstimator {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The settings of the estimators (the same as `diptych gridslam` and
/// `diptych laserslam` take).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LaserCompareConfig {
    /// Grid FastSLAM.
    pub grid: GridFastSlamConfig,
    /// The pose graph; its front end is the scan-matching odometry.
    pub graph: LaserPoseGraphConfig,
}

/// One estimator's run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LaserEntry {
    /// Which estimator.
    pub estimator: LaserEstimator,
    /// The relations metric of its trajectory, when relations were given.
    pub relations: Option<RelationsScore>,
    /// Its ATE against the stream's true poses (a simulated world).
    pub ate: Option<TrajectoryScore>,
    /// Wall-clock time, s, without the report's recording. Scan matching
    /// shares its run with the pose graph: its time is the graph's less
    /// the back end's (iSAM2, closure searches, final batch solve); the
    /// online estimate's is the graph's less the final batch solve.
    pub time_s: f64,
    /// `time_s` over the scans of the stream, s.
    pub time_per_scan_s: f64,
    /// The rise of the process's peak resident memory over its run above
    /// the resident size at its start, bytes ([`PeakMeter`]; `None` where
    /// it cannot be read, and for the estimators that share another's
    /// run: scan matching and the online estimate share the pose graph's).
    pub memory_bytes: Option<u64>,
    /// The trajectory (see the module documentation for its frame).
    #[serde(skip)]
    pub trajectory: Vec<Se2>,
    /// Each step's processing time, s (empty for an estimator that is not
    /// run step by step on its own: odometry, scan matching, the online
    /// estimate).
    #[serde(skip)]
    pub step_time_s: Vec<f64>,
}

/// A loop closure of the pose graph, as the report draws it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClosureEdge {
    /// The anchor node (the constraint is `anchor_from_node`).
    pub anchor: usize,
    /// The node whose scan was matched.
    pub node: usize,
    /// The robust kernel's weight at the final solve (or when retracted).
    pub weight: f64,
    /// Whether it was retracted from the graph.
    pub retracted: bool,
}

/// The result of a laser comparison.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LaserComparison {
    /// The log's name.
    pub source: String,
    /// Steps of the stream.
    pub steps: usize,
    /// Steps that carry a scan.
    pub scans: usize,
    /// Relations scored against (`None`: none given).
    pub relations: Option<usize>,
    /// The estimators' settings.
    pub config: LaserCompareConfig,
    /// One entry per estimator, in [`LaserEstimator::ALL`] order.
    pub entries: Vec<LaserEntry>,
    /// The time of each pose of the trajectories, s.
    #[serde(skip)]
    pub pose_times: Vec<f64>,
    /// The best particle's map (grid FastSLAM).
    #[serde(skip)]
    pub grid_map: Option<OccupancyGrid>,
    /// The pose graph's map: every node's scan at its final pose.
    #[serde(skip)]
    pub graph_map: Option<OccupancyGrid>,
    /// The process's peak resident memory at the end of the comparison,
    /// bytes (`None` where it cannot be read).
    pub peak_memory_bytes: Option<u64>,
    /// The pose graph's counts (nodes, submaps, searches, closures).
    pub graph_counts: LaserGraphCounts,
    /// The pose graph's back-end times.
    pub graph_times: BackendTimes,
    /// Its accepted loop closures checked against the relations they
    /// overlap (default settings), when relations were given.
    pub closure_precision: Option<ClosurePrecision>,
    /// The pose graph's final node poses.
    #[serde(skip)]
    pub graph_nodes: Vec<Se2>,
    /// Its accepted loop closures (kept and retracted).
    #[serde(skip)]
    pub closures: Vec<ClosureEdge>,
    /// Its largest loop closure with both estimators around it.
    #[serde(skip)]
    pub largest_closure: Option<ClosureView>,
    /// The slider's frames of the pose graph ...
    #[serde(skip)]
    pub graph_frames: Vec<GraphFrame>,
    /// ... and of grid FastSLAM, at the same steps.
    #[serde(skip)]
    pub particle_frames: Vec<FilterFrame>,
}

impl LaserComparison {
    /// The entry of `estimator`.
    pub fn entry(&self, estimator: LaserEstimator) -> Option<&LaserEntry> {
        self.entries.iter().find(|e| e.estimator == estimator)
    }
}

/// Runs every [`LaserEstimator`] on `stream` (named `source`) with
/// `config` and scores each against `relations` and the stream's true
/// poses.
///
/// Errors: a stream without scans ([`EvalError::Config`]), settings or a
/// stream an estimator rejects, relations a trajectory cannot be scored on.
pub fn compare_laser(
    source: &str,
    stream: &Stream,
    config: &LaserCompareConfig,
    relations: Option<&[Relation]>,
) -> Result<LaserComparison, EvalError> {
    let scans = stream.steps.iter().filter(|s| s.scan.is_some()).count();
    if scans == 0 {
        return Err(EvalError::Config(format!(
            "{source}: no laser scans; the laser comparison needs a laser log"
        )));
    }
    let times = pose_times(stream);
    let entry = |estimator,
                 relations: Option<RelationsScore>,
                 trajectory: Vec<Se2>,
                 time_s: f64|
     -> Result<_, EvalError> {
        Ok(LaserEntry {
            estimator,
            relations,
            ate: laser_run_ate(stream, &trajectory)?,
            time_s,
            time_per_scan_s: time_s / scans as f64,
            memory_bytes: None,
            trajectory,
            step_time_s: Vec::new(),
        })
    };
    let start = Instant::now();
    let odometry = stream.dead_reckoning();
    let odometry_s = start.elapsed().as_secs_f64();
    let odometry_relations = relations
        .map(|r| relations_score(&times, &odometry, r))
        .transpose()?;

    let meter = PeakMeter::start();
    let mut graph_record = GraphRecorder::new(stream.steps.len());
    let mut online = Vec::new();
    let graph_started = Instant::now();
    let graph = run_laser_pose_graph(stream, config.graph, relations, |k, g| {
        graph_record.on_step(k, g, graph_started);
        if k + 1 == stream.steps.len() {
            online = g.estimate().trajectory;
        }
    })?;
    if let Some(e) = graph_record.error() {
        return Err(EvalError::Config(format!(
            "{source}: the pose graph's state could not be recorded: {e}"
        )));
    }
    let graph_memory = meter.and_then(|m| m.peak_rise());
    let graph_s = (graph.time_s - graph_record.recording_s).max(0.0);
    let back_end = graph.graph.times();
    let front_end_s = (graph_s - back_end.isam2_s - back_end.search_s - back_end.batch_s).max(0.0);
    let graph_map = graph.graph.render_map().map_err(|e| EvalError::Plot {
        figure: format!("{}-map", LaserEstimator::PoseGraph),
        message: e.to_string(),
    })?;
    let online_relations = relations
        .map(|r| relations_score(&times, &online, r))
        .transpose()?;

    let closure_step = graph_record.closure.as_ref().map(|c| c.step);
    let meter = PeakMeter::start();
    let mut grid_record = GridRecorder::new(stream.steps.len(), closure_step);
    let grid_started = Instant::now();
    let grid = run_grid_fastslam(stream, config.grid, relations, |k, f| {
        grid_record.on_step(k, f, grid_started)
    })?;
    let grid_memory = meter.and_then(|m| m.peak_rise());
    let grid_s = (grid.time_s - grid_record.recording_s).max(0.0);
    let mut largest_closure = graph_record.closure;
    if let Some(view) = &mut largest_closure {
        view.particles = grid_record.around_closure;
    }
    let closure_precision = relations
        .map(|r| {
            graph_closure_precision(
                &graph.graph,
                &times,
                &graph.estimate.trajectory,
                r,
                &ClosurePrecisionSettings::default(),
            )
        })
        .transpose()?;
    let closures = graph
        .graph
        .closures()
        .iter()
        .map(|c| ClosureEdge {
            anchor: c.anchor,
            node: c.node,
            weight: c.weight,
            retracted: c.retracted,
        })
        .collect();

    let entries = vec![
        entry(
            LaserEstimator::Odometry,
            odometry_relations,
            odometry,
            odometry_s,
        )?,
        entry(
            LaserEstimator::ScanMatching,
            graph.local_relations.clone(),
            graph.graph.local_trajectory(),
            front_end_s,
        )?,
        LaserEntry {
            estimator: LaserEstimator::GridFastSlam,
            relations: grid.relations,
            ate: grid.ate,
            time_s: grid_s,
            time_per_scan_s: grid_s / scans as f64,
            memory_bytes: grid_memory,
            trajectory: grid.estimate.trajectory,
            step_time_s: grid_record.step_time_s,
        },
        entry(
            LaserEstimator::PoseGraphOnline,
            online_relations,
            online,
            (graph_s - back_end.batch_s).max(0.0),
        )?,
        LaserEntry {
            estimator: LaserEstimator::PoseGraph,
            relations: graph.relations,
            ate: graph.ate,
            time_s: graph_s,
            time_per_scan_s: graph_s / scans as f64,
            memory_bytes: graph_memory,
            trajectory: graph.estimate.trajectory,
            step_time_s: graph_record.step_time_s,
        },
    ];
    Ok(LaserComparison {
        source: source.to_string(),
        steps: stream.steps.len(),
        scans,
        relations: relations.map(<[Relation]>::len),
        config: *config,
        entries,
        pose_times: times,
        grid_map: grid.filter.best().map(|p| p.map.clone()),
        graph_map: Some(graph_map),
        peak_memory_bytes: peak_memory_bytes(),
        graph_counts: graph.graph.counts(),
        graph_times: back_end,
        closure_precision,
        graph_nodes: graph.graph.node_poses(),
        closures,
        largest_closure,
        graph_frames: graph_record.frames,
        particle_frames: grid_record.frames,
    })
}

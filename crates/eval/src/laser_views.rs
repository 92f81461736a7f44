//! What the laser report shows of a run beyond its final trajectory,
//! recorded while grid FastSLAM and the pose graph step through the log:
//! the step slider's frames (decimated), the largest loop closure of the
//! pose graph with both estimators' state just before and just after it,
//! and every step's processing time. Only what the report draws is kept
//! (a few hundred frames, each path decimated), not every step's state of
//! every particle, so the recording stays small beside the maps.
//!
//! Conventions: steps are indices into `Stream::steps`; the state after
//! step `k` is that of trajectory pose `k + 1` (pose 0 is the initial
//! pose). Poses are `world_from_body` in the stream's world frame;
//! covariances are over the right tangent `[x, y, theta]` of their pose;
//! metres, radians, seconds.

use diptych_fastslam::GridFastSlam;
use diptych_geometry::Se2;
use diptych_laser_graph::{LaserPoseGraph, NodeBelief};
use nalgebra::Vector2;
use std::time::Instant;

/// Frames of the step slider.
pub const SLIDER_FRAMES: usize = 120;

/// Most points of a path drawn in one slider frame.
pub const FRAME_PATH_POINTS: usize = 400;

/// Whether the slider shows the state after step `k` of `steps`: about
/// [`SLIDER_FRAMES`] evenly spaced steps, the last one always.
pub fn is_frame_step(k: usize, steps: usize) -> bool {
    let stride = steps.div_ceil(SLIDER_FRAMES).max(1);
    k.is_multiple_of(stride) || k + 1 == steps
}

/// At most `max` points of `path`, evenly spaced, the last one always.
pub fn decimate(
    path: impl ExactSizeIterator<Item = Vector2<f64>>,
    max: usize,
) -> Vec<Vector2<f64>> {
    let len = path.len();
    let stride = len.div_ceil(max.max(1)).max(1);
    path.enumerate()
        .filter(|(i, _)| i.is_multiple_of(stride) || i + 1 == len)
        .map(|(_, p)| p)
        .collect()
}

/// The pose graph after one step, as the slider draws it.
#[derive(Clone, Debug, PartialEq)]
pub struct GraphFrame {
    /// The step.
    pub step: usize,
    /// The node poses' positions at that step (iSAM2's estimate),
    /// decimated to [`FRAME_PATH_POINTS`].
    pub path: Vec<Vector2<f64>>,
    /// The newest node's belief (pose and marginal), if any node exists.
    pub newest: Option<NodeBelief>,
}

/// Grid FastSLAM after one step, as the slider draws it.
#[derive(Clone, Debug, PartialEq)]
pub struct FilterFrame {
    /// The step.
    pub step: usize,
    /// Every particle's current pose.
    pub particles: Vec<Se2>,
    /// The best particle's path at the processed scans, decimated to
    /// [`FRAME_PATH_POINTS`].
    pub best_path: Vec<Vector2<f64>>,
}

/// Both estimators around the pose graph's largest loop closure: the one
/// that moved its node's estimate the most when it was added.
#[derive(Clone, Debug, PartialEq)]
pub struct ClosureView {
    /// The step whose scan closed the loop.
    pub step: usize,
    /// The node closed.
    pub node: usize,
    /// How far the closure moved the node's position estimate, m.
    pub correction_m: f64,
    /// The node poses just before the closure (iSAM2's estimate).
    pub graph_before: Vec<Se2>,
    /// ... and just after it.
    pub graph_after: Vec<Se2>,
    /// The node's belief just before the closure (what its search window
    /// came from) ...
    pub belief_before: NodeBelief,
    /// ... and just after it.
    pub belief_after: NodeBelief,
    /// Grid FastSLAM around the same step: just before it, and after it
    /// once the filter has resampled (or [`AFTER_STEPS`] steps later).
    pub particles: Option<[ParticlePaths; 2]>,
}

/// Steps after the closing step within which grid FastSLAM's "after"
/// snapshot is taken at its first resampling.
pub const AFTER_STEPS: usize = 200;

/// Every particle's path after one step.
#[derive(Clone, Debug, PartialEq)]
pub struct ParticlePaths {
    /// The step.
    pub step: usize,
    /// Per particle, its poses at the processed scans then its current
    /// pose.
    pub paths: Vec<Vec<Se2>>,
}

/// Records the pose graph's frames, step times and largest closure; its
/// [`GraphRecorder::on_step`] is the run's step callback.
pub struct GraphRecorder {
    steps: usize,
    /// Time between the end of the previous callback and this one: the
    /// step's own time, s.
    pub step_time_s: Vec<f64>,
    /// The slider's frames.
    pub frames: Vec<GraphFrame>,
    /// The largest closure so far (without particles).
    pub closure: Option<ClosureView>,
    /// Time spent recording, s (to leave out of the run's time).
    pub recording_s: f64,
    last_end: Option<Instant>,
    closures_seen: usize,
    nodes_seen: usize,
    previous_nodes: Vec<Se2>,
    error: Option<String>,
}

impl GraphRecorder {
    /// A recorder for a stream of `steps` steps.
    pub fn new(steps: usize) -> Self {
        Self {
            steps,
            step_time_s: Vec::with_capacity(steps),
            frames: Vec::new(),
            closure: None,
            recording_s: 0.0,
            last_end: None,
            closures_seen: 0,
            nodes_seen: 0,
            previous_nodes: Vec::new(),
            error: None,
        }
    }

    /// Called after step `k` with the graph, `started` being the time the
    /// run's steps began (for the first step's time).
    pub fn on_step(&mut self, k: usize, graph: &LaserPoseGraph, started: Instant) {
        let now = Instant::now();
        self.step_time_s
            .push((now - self.last_end.unwrap_or(started)).as_secs_f64());
        if let Err(e) = self.record(k, graph) {
            self.error.get_or_insert(e);
        }
        let end = Instant::now();
        self.recording_s += (end - now).as_secs_f64();
        self.last_end = Some(end);
    }

    /// The first failure to read the graph's state, if any.
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    fn record(&mut self, k: usize, graph: &LaserPoseGraph) -> Result<(), String> {
        let closures = graph.closures();
        if closures.len() > self.closures_seen {
            let node = closures[self.closures_seen].node;
            let before = closures[self.closures_seen].prior;
            let after_pose = graph.node_pose(node).ok_or("a closure of no node")?;
            let correction_m = (after_pose.translation - before.pose.translation).norm();
            if self
                .closure
                .as_ref()
                .is_none_or(|c| correction_m > c.correction_m)
            {
                let mut graph_before = self.previous_nodes.clone();
                graph_before.truncate(node);
                graph_before.push(before.pose);
                self.closure = Some(ClosureView {
                    step: k,
                    node,
                    correction_m,
                    graph_before,
                    graph_after: graph.node_poses(),
                    belief_before: before,
                    belief_after: NodeBelief {
                        pose: after_pose,
                        covariance: graph.marginal_covariance(node)?,
                    },
                    particles: None,
                });
            }
            self.closures_seen = closures.len();
        }
        let nodes = graph.counts().nodes;
        if nodes != self.nodes_seen {
            self.previous_nodes = graph.node_poses();
            self.nodes_seen = nodes;
        }
        if is_frame_step(k, self.steps) {
            let newest = match nodes.checked_sub(1) {
                Some(n) => Some(NodeBelief {
                    pose: graph.node_pose(n).ok_or("no newest node")?,
                    covariance: graph.marginal_covariance(n)?,
                }),
                None => None,
            };
            self.frames.push(GraphFrame {
                step: k,
                path: decimate(
                    self.previous_nodes.iter().map(|p| p.translation),
                    FRAME_PATH_POINTS,
                ),
                newest,
            });
        }
        Ok(())
    }
}

/// Records grid FastSLAM's frames, step times and its particles around a
/// chosen step (the pose graph's largest closure).
pub struct GridRecorder {
    steps: usize,
    /// The step's own time, s (as [`GraphRecorder::step_time_s`]).
    pub step_time_s: Vec<f64>,
    /// The slider's frames.
    pub frames: Vec<FilterFrame>,
    /// Time spent recording, s.
    pub recording_s: f64,
    closure_step: Option<usize>,
    before: Option<(ParticlePaths, usize)>,
    /// The paths just before and after `closure_step`, once taken.
    pub around_closure: Option<[ParticlePaths; 2]>,
    last_end: Option<Instant>,
}

impl GridRecorder {
    /// A recorder for `steps` steps that snapshots the particles around
    /// `closure_step`.
    pub fn new(steps: usize, closure_step: Option<usize>) -> Self {
        Self {
            steps,
            step_time_s: Vec::with_capacity(steps),
            frames: Vec::new(),
            recording_s: 0.0,
            closure_step,
            before: None,
            around_closure: None,
            last_end: None,
        }
    }

    /// Called after step `k` with the filter (see
    /// [`GraphRecorder::on_step`]).
    pub fn on_step(&mut self, k: usize, filter: &GridFastSlam, started: Instant) {
        let now = Instant::now();
        self.step_time_s
            .push((now - self.last_end.unwrap_or(started)).as_secs_f64());
        self.record(k, filter);
        let end = Instant::now();
        self.recording_s += (end - now).as_secs_f64();
        self.last_end = Some(end);
    }

    fn paths(k: usize, filter: &GridFastSlam) -> ParticlePaths {
        ParticlePaths {
            step: k,
            paths: filter
                .particles()
                .iter()
                .map(|p| {
                    let mut path = p.path.poses();
                    path.push(p.pose);
                    path
                })
                .collect(),
        }
    }

    fn record(&mut self, k: usize, filter: &GridFastSlam) {
        if let Some(c) = self.closure_step {
            let resamplings = filter.counts().resamplings;
            if k + 1 == c {
                self.before = Some((Self::paths(k, filter), resamplings));
            }
            if let Some((_, seen)) = &self.before
                && self.around_closure.is_none()
                && k >= c
                && (resamplings > *seen || k >= c + AFTER_STEPS || k + 1 == self.steps)
            {
                let (before, _) = self.before.take().expect("checked above");
                self.around_closure = Some([before, Self::paths(k, filter)]);
            }
        }
        if is_frame_step(k, self.steps) {
            self.frames.push(FilterFrame {
                step: k,
                particles: filter.particles().iter().map(|p| p.pose).collect(),
                best_path: filter.best().map_or_else(Vec::new, |b| {
                    let poses = b.path.poses();
                    decimate(poses.iter().map(|p| p.translation), FRAME_PATH_POINTS)
                }),
            });
        }
    }
}

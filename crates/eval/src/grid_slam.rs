//! One run of grid FastSLAM over a laser stream, timed and scored by the
//! relations metric (and by the ATE on a simulated world): the path that
//! `diptych gridslam` and the Python package share.

use crate::EvalError;
use crate::ScoreSettings;
use crate::relations::{RelationsScore, relations_score};
use crate::results::TrajectoryScore;
use crate::scoring::{pose_times, score_estimate};
use diptych_core::{Estimate, OnlineEstimator, Stream};
use diptych_datasets::relations::Relation;
use diptych_fastslam::{GridFastSlam, GridFastSlamConfig};
use diptych_geometry::Se2;
use std::time::Instant;

/// A finished run.
pub struct GridSlamRun {
    /// The filter after the last step (its particles, maps and counts).
    pub filter: GridFastSlam,
    /// Its final estimate: the best particle's pose at every step, pose 0
    /// first.
    pub estimate: Estimate,
    /// The time of each pose of the trajectory, s.
    pub times: Vec<f64>,
    /// Wall-clock time of the steps, s.
    pub time_s: f64,
    /// The relations metric of the trajectory, when relations were given.
    pub relations: Option<RelationsScore>,
    /// The trajectory's ATE, where the stream has true poses (a
    /// simulated world).
    pub ate: Option<TrajectoryScore>,
}

/// The ATE of a laser run's trajectory against the stream's true poses
/// (`None` without them), scored as every other estimate is.
pub(crate) fn laser_run_ate(
    stream: &Stream,
    trajectory: &[Se2],
) -> Result<Option<TrajectoryScore>, EvalError> {
    Ok(score_estimate(stream, trajectory, &[], None, &ScoreSettings::default())?.ate)
}

/// A grid FastSLAM filter with `config`, reset on `stream` and ready for
/// its first step: how [`run_grid_fastslam`] and a caller that steps the
/// filter itself (the Python package's `GridFastSlam`) start, so that both
/// give the same particles step for step.
///
/// Errors: invalid settings or stream ([`EvalError::EstimatorSetup`]).
pub fn start_grid_fastslam(
    stream: &Stream,
    config: GridFastSlamConfig,
) -> Result<GridFastSlam, EvalError> {
    let setup = |message: String| EvalError::EstimatorSetup {
        estimator: format!("gridslam-{}", config.proposal.name()),
        message,
    };
    let mut filter = GridFastSlam::new(config).map_err(|e| setup(e.to_string()))?;
    filter.reset(stream).map_err(|e| setup(e.to_string()))?;
    Ok(filter)
}

/// Runs grid FastSLAM with `config` over `stream` (started by
/// [`start_grid_fastslam`]), calling `on_step` after each step with its
/// index and the filter, and scores the final trajectory against
/// `relations`.
///
/// Errors: invalid settings or stream ([`EvalError::EstimatorSetup`]), a
/// step the filter rejects, relations the trajectory cannot be scored on.
pub fn run_grid_fastslam(
    stream: &Stream,
    config: GridFastSlamConfig,
    relations: Option<&[Relation]>,
    mut on_step: impl FnMut(usize, &GridFastSlam),
) -> Result<GridSlamRun, EvalError> {
    let mut filter = start_grid_fastslam(stream, config)?;
    let start = Instant::now();
    for (k, step) in stream.steps.iter().enumerate() {
        filter.step(step)?;
        on_step(k, &filter);
    }
    let time_s = start.elapsed().as_secs_f64();
    let estimate = filter.estimate();
    let times = pose_times(stream);
    let relations = relations
        .map(|r| relations_score(&times, &estimate.trajectory, r))
        .transpose()?;
    let ate = laser_run_ate(stream, &estimate.trajectory)?;
    Ok(GridSlamRun {
        filter,
        estimate,
        times,
        time_s,
        relations,
        ate,
    })
}

//! Scoring one final estimate against a stream's ground truth: the ATE,
//! the RPE, the map error and the association accuracy, each by its
//! function in this crate. What the comparison runner records for every
//! (estimator, run), and what every command that prints one of these
//! metrics for a single run calls, so that the same label means the same
//! number everywhere.
//!
//! Conventions: a trajectory has one pose per pose time of the stream
//! ([`pose_times`]: the initial time, then each step's time), poses
//! `world_from_body`; landmarks are `(id, position)` in the estimate's
//! world frame with the estimator's own ids; `associations[k][i]` is the
//! id the estimator gave observation `i` of step `k + 1` (`None`: ignored).

use crate::results::{MapScore, RelativeScore, TrajectoryScore};
use crate::{
    AlignmentMode, Ate, EvalError, MetricError, RpeDelta, Similarity, association_accuracy,
    ate_positions, ate_se2, map_error, pair_fixes_by_interpolation, pair_with_truth, rpe_se2,
};
use diptych_core::{GroundTruth, Stream};
use diptych_geometry::Se2;
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};

/// The settings of the final-estimate metrics.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScoreSettings {
    /// Pose pairs of the RPE.
    pub rpe_delta: RpeDelta,
    /// Gate of the landmark assignment of the map error, m.
    pub map_gate: f64,
}

impl Default for ScoreSettings {
    /// RPE over 10 frames, a 3 m map gate.
    fn default() -> Self {
        Self {
            rpe_delta: RpeDelta::Frames(10),
            map_gate: 3.0,
        }
    }
}

/// The final-estimate metrics of one estimate; `None` where the stream's
/// ground truth cannot give one.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EstimateScore {
    /// ATE after a rigid SE2 alignment ([`ate_se2`]) against the true
    /// poses, paired by index; without true poses, against the position
    /// fixes ([`ate_positions`]), each paired with the trajectory
    /// interpolated at its time ([`pair_fixes_by_interpolation`]).
    pub ate: Option<TrajectoryScore>,
    /// RPE against the true poses ([`rpe_se2`]).
    pub rpe: Option<RelativeScore>,
    /// Map error ([`map_error`]) against the true landmarks the stream
    /// observes, in the frame of the ATE alignment (the estimate's own frame
    /// without one).
    pub map: Option<MapScore>,
    /// Association accuracy ([`association_accuracy`]) against the true
    /// associations, where the estimator reports its own.
    pub association_accuracy: Option<f64>,
}

/// Scores a final estimate of `stream` (see the module documentation for
/// the conventions and [`EstimateScore`] for each metric).
///
/// Errors: a metric's inputs are inconsistent (e.g. a trajectory of another
/// length than the true poses, associations of another shape than the
/// observations, non-finite values); too few pairs for a metric is not an
/// error but a `None`.
pub fn score_estimate(
    stream: &Stream,
    trajectory: &[Se2],
    landmarks: &[(u64, Vector2<f64>)],
    associations: Option<&[Vec<Option<u64>>]>,
    settings: &ScoreSettings,
) -> Result<EstimateScore, EvalError> {
    let Some(truth) = stream.truth.as_ref() else {
        return Ok(EstimateScore::default());
    };
    let ate = trajectory_ate(trajectory, &pose_times(stream), truth)?;
    let rpe = relative_error(trajectory, &truth.poses, settings.rpe_delta)?;
    let map = if truth.landmarks.is_empty() {
        None
    } else {
        let identity = Similarity::identity();
        let alignment = ate.as_ref().map_or(&identity, |(a, _)| &a.alignment);
        let m = map_error(
            landmarks,
            &observed_landmarks(stream, truth),
            settings.map_gate,
            Some(alignment),
        )?;
        Some(MapScore {
            rmse: m.rmse,
            matched: m.matches.len(),
            missed: m.missed,
            spurious: m.spurious,
        })
    };
    let association = match associations {
        Some(chosen) if !truth.associations.is_empty() => {
            association_accuracy(chosen, &truth.associations)?.accuracy
        }
        _ => None,
    };
    Ok(EstimateScore {
        ate: ate.as_ref().map(|(a, outside)| TrajectoryScore {
            rmse: a.rmse,
            mean: a.mean,
            median: a.median,
            max: a.max,
            pairs: a.errors.len(),
            outside: *outside,
        }),
        rpe,
        map,
        association_accuracy: association,
    })
}

/// The time of every pose of `stream`: the initial time, then each step's.
pub fn pose_times(stream: &Stream) -> Vec<f64> {
    std::iter::once(stream.initial_time)
        .chain(stream.steps.iter().map(|s| s.time))
        .collect()
}

/// Too few pairs is "not available", any other metric error is a failure.
fn optional<T>(r: Result<T, MetricError>) -> Result<Option<T>, EvalError> {
    match r {
        Ok(v) => Ok(Some(v)),
        Err(MetricError::TooFew { .. }) => Ok(None),
        Err(e) => Err(e.into()),
    }
}

/// ATE of a final trajectory: against the true poses where known, else
/// against the position fixes, each paired with the trajectory interpolated
/// at its time; with the number of fixes outside the trajectory's time span
/// (not scored).
fn trajectory_ate(
    trajectory: &[Se2],
    times: &[f64],
    truth: &GroundTruth,
) -> Result<Option<(Ate<2>, usize)>, EvalError> {
    if truth.poses.iter().any(Option::is_some) {
        let (estimated, true_poses) = pair_with_truth(trajectory, &truth.poses)?;
        return Ok(
            optional(ate_se2(&estimated, &true_poses, AlignmentMode::Rigid))?.map(|a| (a, 0)),
        );
    }
    if truth.positions.is_empty() {
        return Ok(None);
    }
    let pairs = pair_fixes_by_interpolation(times, trajectory, &truth.positions)?;
    Ok(optional(ate_positions(
        &pairs.estimated,
        &pairs.fixes,
        AlignmentMode::Rigid,
    ))?
    .map(|a| (a, pairs.outside)))
}

fn relative_error(
    trajectory: &[Se2],
    truth: &[Option<Se2>],
    delta: RpeDelta,
) -> Result<Option<RelativeScore>, EvalError> {
    if truth.iter().all(Option::is_none) {
        return Ok(None);
    }
    let (estimated, true_poses) = pair_with_truth(trajectory, truth)?;
    Ok(
        optional(rpe_se2(&estimated, &true_poses, delta))?.map(|r| RelativeScore {
            translation_rmse: r.translation_rmse,
            rotation_rmse: r.rotation_rmse,
            pairs: r.translation_errors.len(),
        }),
    )
}

/// The true landmarks the stream observes at least once (by the true
/// associations, else the observations' known ids; all of them when neither
/// is known): a landmark never seen cannot be mapped, so it is not counted
/// as missed.
fn observed_landmarks(stream: &Stream, truth: &GroundTruth) -> BTreeMap<u64, Vector2<f64>> {
    let mut seen: BTreeSet<u64> = truth
        .associations
        .iter()
        .flatten()
        .flatten()
        .copied()
        .collect();
    if seen.is_empty() {
        seen = stream
            .steps
            .iter()
            .flat_map(|s| s.observations.iter().filter_map(|o| o.landmark))
            .collect();
    }
    if seen.is_empty() {
        return truth.landmarks.clone();
    }
    truth
        .landmarks
        .iter()
        .filter(|(id, _)| seen.contains(id))
        .map(|(&id, &p)| (id, p))
        .collect()
}

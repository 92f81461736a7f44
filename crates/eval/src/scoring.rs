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

use crate::estimators::TrackedEstimator;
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

/// Scores the final estimate of an online estimator that has run over
/// `stream`: [`score_estimate`] of its
/// [`OnlineEstimator::estimate`](diptych_core::OnlineEstimator::estimate)
/// and its [`TrackedEstimator::chosen_associations`].
pub fn score_online(
    stream: &Stream,
    estimator: &dyn TrackedEstimator,
    settings: &ScoreSettings,
) -> Result<EstimateScore, EvalError> {
    let estimate = estimator.estimate();
    let associations = estimator.chosen_associations();
    score_estimate(
        stream,
        &estimate.trajectory,
        &estimate.landmarks,
        associations.as_deref(),
        settings,
    )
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

#[cfg(test)]
mod tests {
    use super::*;
    use diptych_core::{Observation, Sensor, SensorKind, Step};
    use diptych_geometry::LieGroup;
    use diptych_models::{AnyMotionModel, OdometryModel};
    use nalgebra::{Matrix2, Matrix3};

    const D: f64 = 0.1;

    /// A stream of 3 steps (times 1, 2, 3) whose observations carry the
    /// given true landmark ids (`None`: clutter), with `truth`.
    fn stream(ids: &[Vec<Option<u64>>], truth: GroundTruth) -> Stream {
        let steps = ids
            .iter()
            .enumerate()
            .map(|(k, ids)| Step {
                time: (k + 1) as f64,
                controls: Vec::new(),
                observations: ids
                    .iter()
                    .map(|&landmark| Observation {
                        z: Vector2::new(1.0, 0.0),
                        landmark,
                    })
                    .collect(),
                looked: true,
                scan: None,
            })
            .collect();
        Stream {
            name: "hand-made".into(),
            initial_pose: Se2::identity(),
            initial_covariance: Matrix3::identity() * 1e-6,
            initial_time: 0.0,
            motion: AnyMotionModel::Odometry(OdometryModel),
            sensor: Some(Sensor {
                kind: SensorKind::RangeBearing,
                covariance: Matrix2::identity() * 0.01,
                min_range: 0.0,
                max_range: 20.0,
                half_fov: std::f64::consts::PI,
                reliable_range: None,
                detection_probability: None,
            }),
            steps,
            truth: Some(truth),
        }
    }

    fn true_ids() -> Vec<Vec<Option<u64>>> {
        vec![vec![Some(1), None], vec![Some(2)], vec![Some(1), Some(2)]]
    }

    fn along_x() -> Vec<Se2> {
        (0..4).map(|k| Se2::new(f64::from(k), 0.0, 0.0)).collect()
    }

    /// The true poses along x, each estimated `D` off sideways in the
    /// pattern `+, -, -, +`: the offsets have zero mean and are uncorrelated
    /// with x, so the best rigid alignment is the identity and every
    /// aligned error is `D`.
    fn offset_estimate() -> Vec<Se2> {
        along_x()
            .iter()
            .zip([D, -D, -D, D])
            .map(|(p, dy)| Se2::new(p.x(), p.y() + dy, 0.0))
            .collect()
    }

    #[test]
    fn a_hand_made_run_scores_its_known_metrics() {
        let truth = GroundTruth {
            poses: along_x().into_iter().map(Some).collect(),
            landmarks: BTreeMap::from([
                (1, Vector2::new(0.0, 5.0)),
                (2, Vector2::new(3.0, 5.0)),
                // Never observed: not counted as missed.
                (3, Vector2::new(10.0, 10.0)),
            ]),
            positions: Vec::new(),
            associations: true_ids(),
        };
        let stream = stream(&true_ids(), truth);
        let landmarks = [
            (100, Vector2::new(0.0, 5.0 + 2.0 * D)),
            (101, Vector2::new(3.0, 5.0)),
            (102, Vector2::new(50.0, 50.0)),
        ];
        // 100 is true 1 (twice) and once wrongly given to true 2; the clutter
        // is rejected, which counts as correct.
        let chosen = vec![
            vec![Some(100), None],
            vec![Some(101)],
            vec![Some(100), Some(100)],
        ];
        let settings = ScoreSettings {
            rpe_delta: RpeDelta::Frames(1),
            map_gate: 1.0,
        };
        let score = score_estimate(
            &stream,
            &offset_estimate(),
            &landmarks,
            Some(&chosen),
            &settings,
        )
        .expect("scores");
        let ate = score.ate.expect("true poses");
        for (name, value) in [
            ("rmse", ate.rmse),
            ("mean", ate.mean),
            ("median", ate.median),
            ("max", ate.max),
        ] {
            assert!((value - D).abs() < 1e-12, "ATE {name} {value}");
        }
        assert_eq!((ate.pairs, ate.outside), (4, 0));
        // Consecutive translations err by 2D, 0, 2D.
        let rpe = score.rpe.expect("true poses");
        assert!((rpe.translation_rmse - 2.0 * D * (2.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!(rpe.rotation_rmse.abs() < 1e-12);
        assert_eq!(rpe.pairs, 3);
        let map = score.map.expect("true landmarks");
        assert_eq!((map.matched, map.missed, map.spurious), (2, 0, 1));
        let map_rmse = map.rmse.expect("matches");
        assert!((map_rmse - (2.0 * D) / 2.0f64.sqrt()).abs() < 1e-12);
        assert_eq!(score.association_accuracy, Some(4.0 / 5.0));
    }

    #[test]
    fn fixes_are_paired_with_the_interpolated_trajectory() {
        // Fixes between and at poses, 2D off sideways in the pattern
        // `+, -, -, +` (zero mean, uncorrelated with x: the best alignment
        // is the identity), and one after the end of the trajectory.
        let fix = |t: f64, dy: f64| (t, Vector2::new(t, dy));
        let truth = GroundTruth {
            positions: vec![
                fix(0.5, 2.0 * D),
                fix(1.5, -2.0 * D),
                fix(2.0, -2.0 * D),
                fix(3.0, 2.0 * D),
                fix(9.0, 0.0),
            ],
            ..GroundTruth::default()
        };
        let stream = stream(&true_ids(), truth);
        let score = score_estimate(&stream, &along_x(), &[], None, &ScoreSettings::default())
            .expect("scores");
        let ate = score.ate.expect("fixes");
        assert_eq!((ate.pairs, ate.outside), (4, 1));
        assert!((ate.rmse - 2.0 * D).abs() < 1e-12, "{ate:?}");
        assert!((ate.max - 2.0 * D).abs() < 1e-12, "{ate:?}");
        assert_eq!(
            (score.rpe, score.map, score.association_accuracy),
            (None, None, None)
        );
    }

    #[test]
    fn without_truth_nothing_is_scored() {
        let mut stream = stream(&true_ids(), GroundTruth::default());
        stream.truth = None;
        let score = score_estimate(&stream, &along_x(), &[], None, &ScoreSettings::default())
            .expect("scores");
        assert_eq!(score, EstimateScore::default());
    }

    #[test]
    fn a_trajectory_of_another_length_is_an_error() {
        let truth = GroundTruth {
            poses: along_x().into_iter().map(Some).collect(),
            ..GroundTruth::default()
        };
        let stream = stream(&true_ids(), truth);
        let short = &along_x()[..3];
        assert!(score_estimate(&stream, short, &[], None, &ScoreSettings::default()).is_err());
    }
}

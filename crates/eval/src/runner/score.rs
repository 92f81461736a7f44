//! Scoring: the metrics of one estimator's outcome on one run, and the
//! run-averaged NEES over runs.

use super::config::CompareConfig;
use super::online::{OnlineOutcome, Produced};
use crate::nees::sample_covariance_is_degenerate;
use crate::results::{
    ComparisonResult, NeesOverTime, OnlineState, RunMetrics, RunRecord, RunStatus,
};
use crate::scoring::{EstimateScore, score_estimate};
use crate::{EvalError, NeesBand, average_nees_band, pose_nees_se2, time_stats};
use diptych_core::{Stream, Value, VarId};
use diptych_geometry::Se2;
use diptych_smoother::{Problem, Values};
use std::collections::BTreeMap;
use std::time::Duration;

/// The cost of an estimate in the stream's pose graph (see
/// [`RunMetrics::graph_cost`]); `None` where the estimate does not fit it.
pub(super) fn graph_cost(problem: &mut Problem, outcome: &OnlineOutcome) -> Option<f64> {
    let present = |key: VarId| problem.values().contains(key);
    let poses = (0u64..)
        .zip(&outcome.trajectory)
        .map(|(k, p)| (VarId::Pose(k), Value::Pose2(*p)));
    let landmarks = outcome
        .landmarks
        .iter()
        .map(|(id, p)| (VarId::Landmark(*id), Value::Point2(*p)));
    let values: Values = poses
        .chain(landmarks)
        .filter(|(k, _)| present(*k))
        .collect();
    problem.set_values(&values).ok()?;
    problem.cost().ok()
}

/// Scores one estimator's outcome on one run.
pub(super) fn score(
    stream: &Stream,
    config: &CompareConfig,
    run: usize,
    produced: Produced,
    graph_cost: Option<f64>,
) -> Result<RunRecord, EvalError> {
    let Produced {
        kind,
        outcome,
        solve,
        peak_memory_bytes,
    } = produced;
    let completed = outcome.status == RunStatus::Completed;
    let true_poses: &[Option<Se2>] = stream.truth.as_ref().map_or(&[], |t| &t.poses);
    let scores = if completed {
        score_estimate(
            stream,
            &outcome.trajectory,
            &outcome.landmarks,
            outcome.associations.as_deref(),
            &config.score_settings(),
        )?
    } else {
        EstimateScore::default()
    };
    let current: Vec<Se2> = if outcome.online.is_empty() {
        outcome.trajectory.clone()
    } else {
        outcome.online.iter().map(|s| s.pose).collect()
    };
    let truth_at = |k: usize| true_poses.get(k).copied().flatten();
    let position_errors: Vec<Option<f64>> = (0..current.len())
        .map(|k| truth_at(k).map(|t| (t.translation - current[k].translation).norm()))
        .collect();
    let (nees, nees_degenerate) = pose_nees_series(&outcome.online, true_poses);
    let nees_values: Vec<f64> = nees.iter().flatten().copied().collect();
    let has_covariance = outcome.online.iter().any(|s| s.covariance.is_some());
    let durations: Vec<Duration> = outcome
        .step_seconds
        .iter()
        .map(|s| Duration::from_secs_f64(*s))
        .collect();
    let metrics = RunMetrics {
        ate: scores.ate,
        rpe: scores.rpe,
        map: scores.map,
        nees_mean: (!nees_values.is_empty())
            .then(|| nees_values.iter().sum::<f64>() / nees_values.len() as f64),
        nees_degenerate_steps: has_covariance.then_some(nees_degenerate.len()),
        association_accuracy: scores.association_accuracy,
        landmarks: outcome.landmarks.len(),
        graph_cost,
        time: time_stats(&durations).ok(),
        peak_memory_bytes,
    };
    Ok(RunRecord {
        estimator: kind,
        run,
        metrics,
        trajectory: outcome.trajectory,
        landmarks: outcome.landmarks,
        online: outcome.online,
        position_errors,
        nees,
        nees_degenerate,
        step_seconds: outcome.step_seconds,
        particle_frames: outcome.frames,
        solve,
        status: outcome.status,
    })
}

/// Degrees of freedom of an SE2 pose error.
const POSE_DOF: usize = 3;

/// The pose NEES at every pose of `online` against `truth` (see
/// [`RunRecord::nees`]) and the poses whose covariance is degenerate
/// ([`RunRecord::nees_degenerate`]): too few effective samples, or a
/// covariance [`pose_nees_se2`] rejects (not finite, not positive definite,
/// numerically singular).
fn pose_nees_series(
    online: &[OnlineState],
    truth: &[Option<Se2>],
) -> (Vec<Option<f64>>, Vec<usize>) {
    let mut degenerate = Vec::new();
    let nees = online
        .iter()
        .enumerate()
        .map(|(k, state)| {
            let (Some(true_pose), Some(covariance)) =
                (truth.get(k).copied().flatten(), state.covariance)
            else {
                return None;
            };
            if k == 0 {
                return None;
            }
            let scored = match state.effective_samples {
                Some(n) if sample_covariance_is_degenerate(n, POSE_DOF) => None,
                _ => pose_nees_se2(&state.mean, &covariance, &true_pose).ok(),
            };
            if scored.is_none() {
                degenerate.push(k);
            }
            scored
        })
        .collect();
    (nees, degenerate)
}

/// Run-averaged NEES per pose for each estimator that has a covariance:
/// at pose `k`, the mean of the NEES of the runs that have one there
/// (`N_k` runs), in the band of `N_k` runs.
pub(super) fn nees_over_time(result: &ComparisonResult) -> Result<Vec<NeesOverTime>, EvalError> {
    let confidence = result.config.nees_confidence;
    let band = average_nees_band(POSE_DOF, result.config.runs, confidence)?;
    let mut bands: BTreeMap<usize, NeesBand> = BTreeMap::new();
    let mut out = Vec::new();
    for estimator in result.estimators() {
        let records: Vec<&RunRecord> = result.records_of(estimator).collect();
        if records
            .iter()
            .all(|r| r.nees.iter().all(Option::is_none) && r.nees_degenerate.is_empty())
        {
            continue;
        }
        let poses = records.iter().map(|r| r.nees.len()).max().unwrap_or(0);
        let mut average = Vec::with_capacity(poses);
        let mut scored = Vec::with_capacity(poses);
        let mut degenerate = vec![0; poses];
        for r in &records {
            for &k in &r.nees_degenerate {
                degenerate[k] += 1;
            }
        }
        let (mut with_value, mut inside) = (0usize, 0usize);
        for k in 0..poses {
            let values: Vec<f64> = records
                .iter()
                .filter_map(|r| r.nees.get(k).copied().flatten())
                .collect();
            scored.push(values.len());
            if values.is_empty() {
                average.push(None);
                continue;
            }
            let mean = values.iter().sum::<f64>() / values.len() as f64;
            let band_k = match bands.get(&values.len()) {
                Some(b) => *b,
                None => {
                    let b = average_nees_band(POSE_DOF, values.len(), confidence)?;
                    bands.insert(values.len(), b);
                    b
                }
            };
            with_value += 1;
            inside += usize::from(band_k.contains(mean));
            average.push(Some(mean));
        }
        out.push(NeesOverTime {
            estimator,
            band,
            fraction_in_band: (with_value > 0).then(|| inside as f64 / with_value as f64),
            average,
            scored,
            degenerate,
        });
    }
    Ok(out)
}

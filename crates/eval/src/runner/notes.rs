//! The prose notes of a comparison: what the data cannot give, where the
//! batch solves started, local minima, time limits, degenerate covariances.

use super::config::CompareConfig;
use super::prepare::has_ids;
use crate::estimators::EstimatorKind;
use crate::results::{BatchStart, ComparisonResult, RunStatus};
use diptych_core::Rule;
use diptych_core::Stream;
use std::collections::BTreeMap;

pub(super) fn notes(stream: &Stream, config: &CompareConfig) -> Vec<String> {
    let mut notes = Vec::new();
    let truth = stream.truth.as_ref();
    if truth.is_none_or(|t| t.poses.iter().all(Option::is_none)) {
        notes.push("no true poses: no RPE, NEES or error over time".into());
        if truth.is_some_and(|t| !t.positions.is_empty()) {
            notes.push("ATE against the position fixes (GPS), paired by time".into());
        }
    }
    if truth.is_none_or(|t| t.landmarks.is_empty()) {
        notes.push("no true landmarks: no map error".into());
    }
    let batch_takes_isam2_ids =
        config.association.rule != Rule::Known && config.estimators.contains(&EstimatorKind::Isam2);
    if config.estimators.contains(&EstimatorKind::Batch) {
        if batch_takes_isam2_ids {
            notes.push(
                "the batch smoother's landmarks are those iSAM2's association chose (the dataset's if iSAM2 did not complete)".into(),
            );
        } else if !has_ids(stream) {
            notes.push(
                "the stream has no landmark ids: the batch smoother's graph holds odometry only"
                    .into(),
            );
        }
    }
    if config.association.rule != Rule::Known {
        notes.push("graph cost is scored under known association only".into());
    }
    notes
}

/// A note for each run whose batch optimum costs more in the graph than an
/// online estimate: a local minimum.
pub(super) fn local_minimum_notes(result: &ComparisonResult) -> Vec<String> {
    result
        .records_of(EstimatorKind::Batch)
        .filter_map(|batch| {
            let cost = batch.metrics.graph_cost?;
            let cheaper: Vec<String> = result
                .runs
                .iter()
                .filter(|r| r.run == batch.run && r.estimator.is_online())
                .filter(|r| r.metrics.graph_cost.is_some_and(|c| c < cost))
                .map(|r| r.estimator.to_string())
                .collect();
            let start = match batch.solve.as_ref().map(|s| s.start) {
                Some(BatchStart::Estimate(kind)) => format!("{kind}'s estimate"),
                _ => "dead reckoning".to_string(),
            };
            (!cheaper.is_empty()).then(|| {
                format!(
                    "run {}: the batch optimum from {start} (cost {cost:.1}) is a local minimum: {} cost less",
                    batch.run,
                    cheaper.join(", ")
                )
            })
        })
        .collect()
}

/// One note on where the batch solves started, e.g. `batch started from
/// isam2's estimate in 2 of 2 runs (dead reckoning in 0)`.
pub(super) fn warm_start_notes(result: &ComparisonResult) -> Vec<String> {
    let mut starts: BTreeMap<String, usize> = BTreeMap::new();
    let mut total = 0;
    for solve in result
        .records_of(EstimatorKind::Batch)
        .filter_map(|b| b.solve.as_ref())
    {
        total += 1;
        let name = match solve.start {
            BatchStart::Estimate(kind) => format!("{kind}'s estimate"),
            BatchStart::DeadReckoning => "dead reckoning".to_string(),
        };
        *starts.entry(name).or_default() += 1;
    }
    if total == 0 {
        return Vec::new();
    }
    let parts: Vec<String> = starts
        .iter()
        .map(|(name, n)| format!("{name} in {n}"))
        .collect();
    vec![format!(
        "batch started from the cheapest initial values of {total} run(s): {}",
        parts.join(", ")
    )]
}

/// One note per estimator stopped at the time limit in some run.
pub(super) fn time_limit_notes(result: &ComparisonResult) -> Vec<String> {
    let Some(limit) = result.config.time_limit else {
        return Vec::new();
    };
    result
        .estimators()
        .into_iter()
        .filter_map(|kind| {
            let stopped: Vec<usize> = result
                .records_of(kind)
                .filter_map(|r| match r.status {
                    RunStatus::TimedOut {
                        completed_steps, ..
                    } => Some(completed_steps),
                    RunStatus::Completed => None,
                })
                .collect();
            let (&fewest, &most) = (stopped.iter().min()?, stopped.iter().max()?);
            let runs = result.records_of(kind).count();
            let reach = if kind.is_online() {
                format!(", after {fewest} to {most} of {} steps", result.steps)
            } else {
                String::new()
            };
            Some(format!(
                "{kind} timed out (limit {limit} s) in {} of {runs} run(s){reach}; \
                 its final-estimate metrics cover the completed runs only",
                stopped.len()
            ))
        })
        .collect()
}

/// One note per estimator with degenerate pose covariances, counted over
/// the steps of its NEES series (one per pose, as its online states).
pub(super) fn degenerate_nees_notes(result: &ComparisonResult) -> Vec<String> {
    result
        .estimators()
        .into_iter()
        .filter_map(|kind| {
            let (degenerate, total) = result.records_of(kind).fold((0, 0), |(d, t), r| {
                (
                    d + r.nees_degenerate.len(),
                    t + r.nees.len().saturating_sub(1),
                )
            });
            (degenerate > 0).then(|| {
                format!(
                    "{kind}: pose covariance degenerate at {degenerate} of {total} steps \
                     (no NEES there; see nees_degenerate_steps)"
                )
            })
        })
        .collect()
}

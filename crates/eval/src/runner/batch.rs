//! The batch smoother on a run: which landmark ids its graph uses (the
//! relabelling policy) and which initial values it starts from (the warm
//! start).

use super::online::{OnlineOutcome, Produced};
use crate::EvalError;
use crate::estimators::EstimatorKind;
use crate::results::{BatchStart, RunStatus, SolveSummary};
use diptych_core::stream_graph::stream_to_pose_graph;
use diptych_core::{Association, Rule};
use diptych_core::{PoseGraph, Stream, Value, VarId, initialise_by_chaining};
use diptych_geometry::Se2;
use diptych_smoother::{Problem, SolverOptions, Values, optimize};
use std::time::{Duration, Instant};

pub(super) fn smoother_error(e: impl std::fmt::Display) -> EvalError {
    EvalError::Smoother(e.to_string())
}

/// Initial values of the stream's graph taken from an online estimate:
/// its poses, its landmarks when `shared_ids` (their ids are the graph's:
/// known association, or the graph built from this estimator's own
/// associations), and every other landmark from its first observation at
/// the estimated poses. `None` if the trajectory does not cover every pose.
fn warm_start(graph: &PoseGraph, outcome: &OnlineOutcome, shared_ids: bool) -> Option<Values> {
    let poses = graph
        .values
        .keys()
        .filter(|k| matches!(k, VarId::Pose(_)))
        .count();
    if outcome.trajectory.len() != poses {
        return None;
    }
    let mut warm = graph.clone();
    warm.values.retain(|k, _| !matches!(k, VarId::Landmark(_)));
    for (k, pose) in (0u64..).zip(&outcome.trajectory) {
        warm.values.insert(VarId::Pose(k), Value::Pose2(*pose));
    }
    if shared_ids {
        for (id, p) in &outcome.landmarks {
            if graph.values.contains_key(&VarId::Landmark(*id)) {
                warm.values.insert(VarId::Landmark(*id), Value::Point2(*p));
            }
        }
    }
    initialise_by_chaining(&mut warm)
        .uninitialised
        .is_empty()
        .then(|| warm.values.into_iter().collect())
}

/// `stream` with each observation's landmark id replaced by the one an
/// estimator chose for it (`chosen[k][i]` for observation `i` of step `k`,
/// `None` where it ignored the observation), or `None` if `chosen` does not
/// have one entry per observation of every step. Run with known
/// association, the relabelled stream gives an estimator the graph its own
/// association built (the batch smoother's graph under maximum-likelihood
/// association; iSAM2's known-association replay).
pub fn relabel_stream(stream: &Stream, chosen: &[Vec<Option<u64>>]) -> Option<Stream> {
    if chosen.len() != stream.steps.len()
        || stream
            .steps
            .iter()
            .zip(chosen)
            .any(|(step, ids)| step.observations.len() != ids.len())
    {
        return None;
    }
    let mut relabelled = stream.clone();
    for (step, ids) in relabelled.steps.iter_mut().zip(chosen) {
        for (observation, id) in step.observations.iter_mut().zip(ids) {
            observation.landmark = *id;
        }
    }
    Some(relabelled)
}

/// The stream with the landmark ids that the completed iSAM2 run of
/// `online` gave its observations ([`relabel_stream`]), or `None` if there
/// is no such run or its associations do not cover the stream.
fn relabelled_by_isam2(stream: &Stream, online: &[Produced]) -> Option<Stream> {
    let chosen = online
        .iter()
        .find(|p| p.kind == EstimatorKind::Isam2 && p.outcome.status == RunStatus::Completed)?
        .outcome
        .associations
        .as_ref()?;
    relabel_stream(stream, chosen)
}

/// Where the batch solve starts: the cheapest (in `problem`, the graph's
/// problem at its own initial values) of the dead-reckoned values and a
/// warm start ([`warm_start`]) from each completed online estimate in
/// `online`; ties go to the earlier candidate, dead reckoning first. An
/// estimate's landmarks are used when its ids are the graph's: under known
/// association, and for iSAM2 when the graph was built from its
/// associations (`relabelled`). Returns the start, the dead-reckoning cost
/// and the values to set (`None`: keep the dead-reckoned ones).
pub(super) fn cheapest_start(
    graph: &PoseGraph,
    problem: &Problem,
    online: &[Produced],
    association: Association,
    relabelled: bool,
) -> Result<(BatchStart, f64, Option<Values>), EvalError> {
    let dead_reckoning_cost = problem.cost().map_err(smoother_error)?;
    let mut start = (BatchStart::DeadReckoning, dead_reckoning_cost, None);
    for p in online
        .iter()
        .filter(|p| p.outcome.status == RunStatus::Completed)
    {
        let shared_ids =
            association.rule == Rule::Known || (relabelled && p.kind == EstimatorKind::Isam2);
        let Some(values) = warm_start(graph, &p.outcome, shared_ids) else {
            continue;
        };
        if let Ok(cost) = problem.cost_at(&values)
            && cost.is_finite()
            && cost < start.1
        {
            start = (BatchStart::Estimate(p.kind), cost, Some(values));
        }
    }
    Ok((start.0, dead_reckoning_cost, start.2))
}

/// The batch smoother on the stream's pose graph, started from
/// [`cheapest_start`]. Under known association the graph's landmarks are
/// the dataset's; under maximum-likelihood association they are those
/// iSAM2 chose, when it completed the run ([`relabelled_by_isam2`]; the
/// smoother does not associate by itself), and the dataset's otherwise. A
/// solve longer than `time_limit` is marked timed out.
pub(super) fn run_batch(
    stream: &Stream,
    online: &[Produced],
    association: Association,
    time_limit: Option<Duration>,
) -> Result<(OnlineOutcome, SolveSummary), EvalError> {
    let relabelled = match association.rule {
        Rule::Known => None,
        Rule::MaximumLikelihood | Rule::MonteCarlo => relabelled_by_isam2(stream, online),
    };
    let graph = stream_to_pose_graph(relabelled.as_ref().unwrap_or(stream))?;
    let mut problem = Problem::from_graph(&graph).map_err(smoother_error)?;
    let (start, dead_reckoning_cost, values) =
        cheapest_start(&graph, &problem, online, association, relabelled.is_some())?;
    if let Some(values) = &values {
        problem.set_values(values).map_err(smoother_error)?;
    }
    let started = Instant::now();
    let report = optimize(&mut problem, &SolverOptions::default()).map_err(smoother_error)?;
    let elapsed = started.elapsed();
    let seconds = elapsed.as_secs_f64();
    let status = if time_limit.is_some_and(|limit| elapsed > limit) {
        RunStatus::TimedOut {
            completed_steps: 0,
            seconds,
        }
    } else {
        RunStatus::Completed
    };
    let values = problem.values();
    let trajectory = (0..=stream.steps.len() as u64)
        .map(|k| {
            values
                .get::<Se2, 3>(VarId::Pose(k))
                .copied()
                .ok_or_else(|| {
                    EvalError::Smoother(format!("pose {k} is missing from the solution"))
                })
        })
        .collect::<Result<Vec<Se2>, EvalError>>()?;
    let landmarks = values
        .to_map()
        .into_iter()
        .filter_map(|(key, value)| match (key, value) {
            (VarId::Landmark(id), Value::Point2(p)) => Some((id, p)),
            _ => None,
        })
        .collect();
    let completed = status == RunStatus::Completed;
    let outcome = OnlineOutcome {
        online: Vec::new(),
        step_seconds: vec![seconds],
        frames: Vec::new(),
        trajectory: if completed { trajectory } else { Vec::new() },
        landmarks: if completed { landmarks } else { Vec::new() },
        associations: None,
        status,
    };
    let solve = SolveSummary {
        start,
        dead_reckoning_cost,
        initial_cost: report.initial_cost,
        final_cost: report.final_cost,
        iterations: report.iterations,
        converged: report.converged,
    };
    Ok((outcome, solve))
}

#[cfg(test)]
mod tests {
    use super::*;
    use diptych_datasets::simulator::{SimConfig, simulate};
    use diptych_datasets::source::truncated;
    use nalgebra::Vector2;

    /// The first 30 steps of the default simulated loop, clutter dropped.
    fn short_stream() -> Stream {
        let stream = simulate(&SimConfig {
            clutter_rate: 0.0,
            ..SimConfig::default()
        })
        .expect("valid simulation");
        truncated(stream, Some(30))
    }

    fn produced(kind: EstimatorKind, outcome: OnlineOutcome) -> Produced {
        Produced {
            kind,
            outcome,
            solve: None,
            peak_memory_bytes: None,
        }
    }

    fn outcome(
        trajectory: Vec<Se2>,
        landmarks: Vec<(u64, Vector2<f64>)>,
        associations: Option<Vec<Vec<Option<u64>>>>,
        status: RunStatus,
    ) -> OnlineOutcome {
        OnlineOutcome {
            online: Vec::new(),
            step_seconds: Vec::new(),
            frames: Vec::new(),
            trajectory,
            landmarks,
            associations,
            status,
        }
    }

    /// The batch optimum of `stream` under known association.
    fn optimum(stream: &Stream) -> OnlineOutcome {
        run_batch(stream, &[], Association::known(), None)
            .expect("batch solves")
            .0
    }

    fn ids_of(stream: &Stream) -> Vec<Vec<Option<u64>>> {
        stream
            .steps
            .iter()
            .map(|s| s.observations.iter().map(|o| o.landmark).collect())
            .collect()
    }

    #[test]
    fn relabelling_replaces_every_id_or_refuses_a_shape_mismatch() {
        let stream = short_stream();
        let chosen: Vec<Vec<Option<u64>>> = ids_of(&stream)
            .iter()
            .map(|ids| ids.iter().map(|id| id.map(|i| i + 1000)).collect())
            .collect();
        let relabelled = relabel_stream(&stream, &chosen).expect("same shape");
        assert_eq!(ids_of(&relabelled), chosen);
        assert_eq!(relabelled.truth, stream.truth);
        let mut short = chosen.clone();
        short.pop();
        assert!(relabel_stream(&stream, &short).is_none());
        let mut ragged = chosen;
        let step = ragged
            .iter()
            .position(|ids| !ids.is_empty())
            .expect("observations");
        ragged[step].pop();
        assert!(relabel_stream(&stream, &ragged).is_none());
    }

    #[test]
    fn the_graph_takes_the_ids_of_a_completed_isam2_run_only() {
        let stream = short_stream();
        let shifted: Vec<Vec<Option<u64>>> = ids_of(&stream)
            .iter()
            .map(|ids| ids.iter().map(|id| id.map(|i| i + 1000)).collect())
            .collect();
        let with = |kind, status| {
            produced(
                kind,
                outcome(Vec::new(), Vec::new(), Some(shifted.clone()), status),
            )
        };
        let timed_out = RunStatus::TimedOut {
            completed_steps: 3,
            seconds: 1.0,
        };
        let isam2 = relabelled_by_isam2(
            &stream,
            &[
                with(EstimatorKind::FastSlam2, RunStatus::Completed),
                with(EstimatorKind::Isam2, RunStatus::Completed),
            ],
        )
        .expect("iSAM2 completed");
        assert_eq!(ids_of(&isam2), shifted);
        for others in [
            vec![with(EstimatorKind::FastSlam2, RunStatus::Completed)],
            vec![with(EstimatorKind::Isam2, timed_out)],
            vec![produced(
                EstimatorKind::Isam2,
                outcome(Vec::new(), Vec::new(), None, RunStatus::Completed),
            )],
        ] {
            assert!(relabelled_by_isam2(&stream, &others).is_none());
        }
    }

    #[test]
    fn the_batch_starts_from_the_cheapest_completed_estimate() {
        let stream = short_stream();
        let graph = stream_to_pose_graph(&stream).expect("graph");
        let problem = Problem::from_graph(&graph).expect("problem");
        let dead_reckoning = problem.cost().expect("cost");
        let best = optimum(&stream);
        let far: Vec<Se2> = best
            .trajectory
            .iter()
            .enumerate()
            .map(|(k, p)| Se2::new(p.x() + k as f64, p.y(), p.theta()))
            .collect();
        let candidates = vec![
            // Completed but far off: dearer than dead reckoning.
            produced(
                EstimatorKind::Ekf,
                outcome(far, Vec::new(), None, RunStatus::Completed),
            ),
            // The optimum, but stopped at the time limit: not a candidate.
            produced(
                EstimatorKind::Isam2,
                outcome(
                    best.trajectory.clone(),
                    best.landmarks.clone(),
                    None,
                    RunStatus::TimedOut {
                        completed_steps: 30,
                        seconds: 1.0,
                    },
                ),
            ),
            // Too short to cover the graph's poses: not a candidate.
            produced(
                EstimatorKind::FastSlam1,
                outcome(
                    best.trajectory[..10].to_vec(),
                    Vec::new(),
                    None,
                    RunStatus::Completed,
                ),
            ),
            // The optimum twice: the earlier one wins the tie.
            produced(
                EstimatorKind::FastSlam2,
                outcome(
                    best.trajectory.clone(),
                    best.landmarks.clone(),
                    None,
                    RunStatus::Completed,
                ),
            ),
            produced(
                EstimatorKind::Isam2,
                outcome(
                    best.trajectory.clone(),
                    best.landmarks.clone(),
                    None,
                    RunStatus::Completed,
                ),
            ),
        ];
        let (start, cost, values) =
            cheapest_start(&graph, &problem, &candidates, Association::known(), false)
                .expect("costs");
        assert_eq!(start, BatchStart::Estimate(EstimatorKind::FastSlam2));
        assert_eq!(cost, dead_reckoning);
        let values = values.expect("warm start");
        let warm = problem.cost_at(&values).expect("cost");
        assert!(warm < dead_reckoning, "{warm} against {dead_reckoning}");
        // Without a cheaper candidate the dead-reckoned values stay.
        let (start, _, values) = cheapest_start(
            &graph,
            &problem,
            &candidates[..3],
            Association::known(),
            false,
        )
        .expect("costs");
        assert_eq!((start, values), (BatchStart::DeadReckoning, None));
    }

    #[test]
    fn an_estimate_s_landmarks_are_used_only_where_its_ids_are_the_graph_s() {
        let stream = short_stream();
        let graph = stream_to_pose_graph(&stream).expect("graph");
        let problem = Problem::from_graph(&graph).expect("problem");
        let best = optimum(&stream);
        // The optimal path with every landmark 50 m off: dearer than dead
        // reckoning when its landmarks are taken, cheaper when they are
        // initialised from the path.
        let moved: Vec<(u64, Vector2<f64>)> = best
            .landmarks
            .iter()
            .map(|(id, p)| (*id, p + Vector2::new(50.0, 0.0)))
            .collect();
        let isam2 = [produced(
            EstimatorKind::Isam2,
            outcome(best.trajectory.clone(), moved, None, RunStatus::Completed),
        )];
        let start = |association, relabelled| {
            cheapest_start(&graph, &problem, &isam2, association, relabelled)
                .expect("costs")
                .0
        };
        let own = BatchStart::Estimate(EstimatorKind::Isam2);
        assert_eq!(
            start(Association::known(), false),
            BatchStart::DeadReckoning
        );
        assert_eq!(
            start(Association::maximum_likelihood(), true),
            BatchStart::DeadReckoning
        );
        assert_eq!(start(Association::maximum_likelihood(), false), own);
    }
}

//! The side-by-side runner: every chosen estimator on the same steps, Monte
//! Carlo runs in parallel, metrics per estimator and run.
//!
//! Run `r` gets its stream from [`StreamSource::stream_for_run`] (seed
//! `seed + r`); under known association ([`diptych_core::Rule::Known`]) observations without a
//! landmark id are then dropped. Every online estimator of the run consumes
//! that same stream step by step (their own randomness is seeded with
//! `seed + r` too), recording after each step the [`Snapshot`] of its
//! current pose and the step's wall-clock time; particle filters also keep
//! their particles at the recorded steps of run 0 (a decimated set for the
//! report's slider, and the steps just before and at the loop closure). The
//! batch smoother then solves the whole stream's pose graph
//! ([`stream_to_pose_graph`]) once, by Levenberg-Marquardt started from the
//! cheapest initial values available in that graph: dead reckoning, or the
//! final estimate of one of the run's online estimators (usually iSAM2's)
//! as a warm start ([`BatchStart`]). From dead reckoning alone the solve can
//! land in a local minimum on long real runs (MRCLAM), and chordal
//! initialisation does not help there: on a landmark graph it sees only the
//! odometry chain, which is dead reckoning again. The batch time is that of
//! the solve alone, not of the estimator that gave the warm start.
//!
//! Runs, and the online estimators of each run, execute in parallel
//! (rayon), so step times include contention; a run's metrics do not
//! depend on the thread count. With [`CompareConfig::sequential`] they run
//! one after another instead (each estimator keeps its own internal
//! parallelism), which is slower but measures each estimator's peak memory
//! ([`RunMetrics::peak_memory_bytes`]) and times it without contention from
//! the others. [`CompareConfig::time_limit`] caps each estimator's
//! wall-clock time on a run ([`RunStatus::TimedOut`]).
//!
//! Pose NEES ([`RunRecord::nees`]): at pose `k` of a run,
//! `e^T P^-1 e` with `e = Log(mean^-1 truth_k)` in the right tangent
//! `[x, y, theta]` and `P` the estimator's covariance at `mean` (iSAM2: the
//! Bayes-tree marginal of the newest pose moved to its estimate; FastSLAM:
//! the weighted sample covariance of the particle poses after the update,
//! before resampling; EKF-SLAM: its pose block). A degenerate covariance
//! gives no NEES ([`RunRecord::nees_degenerate`]). Over runs, the NEES at
//! each pose is averaged over the runs that have one ([`NeesOverTime`]).
//!
//! A comparison can be cut by runs: [`run_part`] runs some of them (run
//! `r` depends on `seed + r` only) and [`merge_parts`] joins parts into the
//! result of all runs, which [`run_comparison`] is ([`crate::sweep`] runs
//! shards of a plan this way).
//!
//! One job per file: `config` (what to run), `progress` (how progress
//! is shown), `prepare` (each run's stream), `online` (driving an online
//! estimator, metering its memory), `batch` (the batch smoother's graph
//! and warm start), `score` (the metrics of a run) and `notes` (the prose
//! notes of a result).
//!
//! [`Snapshot`]: crate::estimators::Snapshot
//! [`BatchStart`]: crate::results::BatchStart
//! [`RunMetrics::peak_memory_bytes`]: crate::results::RunMetrics::peak_memory_bytes
//! [`NeesOverTime`]: crate::results::NeesOverTime

mod batch;
mod config;
mod notes;
mod online;
mod prepare;
mod progress;
mod score;

pub use batch::relabel_stream;
pub use config::CompareConfig;
pub use progress::{Progress, ProgressCallback, ProgressEvent};

use crate::EvalError;
use crate::estimators::{EstimatorKind, EstimatorSettings, online_estimator};
use crate::loop_closure::find_loop_closure;
use crate::peak_memory_bytes;
use crate::results::{ComparisonPart, ComparisonResult, RunRecord, RunStatus};
use crate::scoring::pose_times;
use crate::source::StreamSource;
use batch::{run_batch, smoother_error};
use diptych_core::Rule;
use diptych_core::Stream;
use diptych_core::stream_graph::stream_to_pose_graph;
use diptych_smoother::Problem;
use notes::{
    degenerate_nees_notes, local_minimum_notes, notes, time_limit_notes, warm_start_notes,
};
use online::{Produced, metered, recorded_steps, run_online};
use prepare::prepare_stream;
use progress::Reporter;
use rayon::prelude::*;
use score::{graph_cost, nees_over_time, score};
use std::collections::BTreeSet;
use std::time::Duration;

/// Runs every estimator of `config` on `source`: the one part of all runs
/// ([`run_part`]) made whole ([`merge_parts`]).
///
/// Errors: an invalid configuration or source, an estimator failing on a
/// step, the smoother failing. Metrics that the data cannot give are `None`
/// (see [`ComparisonResult::notes`]).
pub fn run_comparison(
    source: &StreamSource,
    config: &CompareConfig,
    progress: &Progress,
) -> Result<ComparisonResult, EvalError> {
    let all: Vec<usize> = (0..config.runs).collect();
    merge_parts(vec![run_part(source, config, &all, progress)?])
}

/// Runs only the runs `runs` of the comparison (each at most once, each
/// below [`CompareConfig::runs`]): their records are those the whole
/// comparison gives, since run `r` depends on `seed + r` alone, and the
/// part carries what the comparison takes from run 0's stream whichever
/// runs it holds (run 0's stream is prepared for that). Parts covering
/// every run once are joined by [`merge_parts`].
///
/// Errors: those of [`run_comparison`], and runs out of range or repeated.
pub fn run_part(
    source: &StreamSource,
    config: &CompareConfig,
    runs: &[usize],
    progress: &Progress,
) -> Result<ComparisonPart, EvalError> {
    config.validate()?;
    let distinct: BTreeSet<usize> = runs.iter().copied().collect();
    if distinct.len() != runs.len() || distinct.iter().any(|&r| r >= config.runs) {
        return Err(EvalError::Config(format!(
            "runs {runs:?}: each at most once and below {}",
            config.runs
        )));
    }
    let first = prepare_stream(source, config, 0)?;
    // Run 0 reads `first` itself: a recorded drive is not copied once more.
    let others: Vec<Option<Stream>> = runs
        .par_iter()
        .map(|&r| {
            (r != 0)
                .then(|| prepare_stream(source, config, r))
                .transpose()
        })
        .collect::<Result<_, _>>()?;
    let streams: Vec<&Stream> = others
        .iter()
        .map(|s| s.as_ref().unwrap_or(&first))
        .collect();
    let steps = first.steps.len();
    if streams.iter().any(|s| s.steps.len() != steps) {
        return Err(EvalError::Config("runs differ in number of steps".into()));
    }
    let loop_closure = find_loop_closure(&first, config.loop_min_gap, 3.0);
    let keep = recorded_steps(steps, config.slider_frames, loop_closure.as_ref());
    let reporter = Reporter::new(progress, config, runs.len(), steps);
    let one = |(run, stream): (usize, &Stream)| {
        run_one(stream, config, run, (run == 0).then_some(&keep), &reporter)
    };
    let per_run: Vec<Vec<RunRecord>> = if config.sequential {
        runs.iter()
            .copied()
            .zip(streams.iter().copied())
            .map(one)
            .collect::<Result<_, _>>()?
    } else {
        runs.par_iter()
            .copied()
            .zip(streams.par_iter().copied())
            .map(one)
            .collect::<Result<_, _>>()?
    };
    reporter.finish();
    let mut records: Vec<RunRecord> = per_run.into_iter().flatten().collect();
    records.sort_by_key(|r| (r.estimator, r.run));
    Ok(ComparisonPart {
        source: source.name(),
        config: config.clone(),
        steps,
        loop_closure,
        stream_notes: notes(&first, config),
        truth: first.truth.clone(),
        pose_times: pose_times(&first),
        runs: records,
    })
}

/// Joins parts of one comparison ([`run_part`]) into its result: the
/// records of every (estimator, run) in [`EstimatorKind`] order, then runs,
/// and what is computed over runs (the NEES over time, the notes) from all
/// of them, so that the result does not depend on how the runs were split.
/// [`ComparisonResult::process_peak_memory_bytes`] is this process's.
///
/// Errors: no part, parts of different comparisons (source, configuration
/// or run 0's stream), a run missing or given twice.
pub fn merge_parts(parts: Vec<ComparisonPart>) -> Result<ComparisonResult, EvalError> {
    let mut parts = parts.into_iter();
    let Some(mut whole) = parts.next() else {
        return Err(EvalError::Config("no part of a comparison to merge".into()));
    };
    for part in parts {
        if !whole.same_comparison(&part) {
            return Err(EvalError::Config(format!(
                "parts of different comparisons ({} and {}, or their settings or streams differ)",
                whole.source, part.source
            )));
        }
        whole.runs.extend(part.runs);
    }
    whole.runs.sort_by_key(|r| (r.estimator, r.run));
    check_runs(&whole)?;
    let mut result = ComparisonResult {
        source: whole.source,
        config: whole.config,
        steps: whole.steps,
        loop_closure: whole.loop_closure,
        runs: whole.runs,
        nees: Vec::new(),
        notes: whole.stream_notes,
        truth: whole.truth,
        pose_times: whole.pose_times,
        process_peak_memory_bytes: peak_memory_bytes(),
    };
    result.nees = nees_over_time(&result)?;
    result.notes.extend(warm_start_notes(&result));
    result.notes.extend(local_minimum_notes(&result));
    result.notes.extend(time_limit_notes(&result));
    result.notes.extend(degenerate_nees_notes(&result));
    Ok(result)
}

/// Every estimator of the configuration on every run exactly once
/// (`part.runs` sorted by estimator, then run).
fn check_runs(part: &ComparisonPart) -> Result<(), EvalError> {
    let mut estimators = part.config.estimators.clone();
    estimators.sort();
    let expected: Vec<(EstimatorKind, usize)> = estimators
        .iter()
        .flat_map(|&e| (0..part.config.runs).map(move |r| (e, r)))
        .collect();
    let found: Vec<(EstimatorKind, usize)> =
        part.runs.iter().map(|r| (r.estimator, r.run)).collect();
    if found == expected {
        return Ok(());
    }
    if let Some(w) = found.windows(2).find(|w| w[0] == w[1]) {
        let (estimator, run) = w[0];
        return Err(EvalError::Config(format!(
            "{estimator} on run {run} given twice"
        )));
    }
    let present: BTreeSet<&(EstimatorKind, usize)> = found.iter().collect();
    let problem = match expected.iter().find(|k| !present.contains(k)) {
        Some((estimator, run)) => format!("{estimator} on run {run} missing"),
        None => "records of estimators or runs outside the configuration".to_string(),
    };
    Err(EvalError::Config(problem))
}

fn run_one(
    stream: &Stream,
    config: &CompareConfig,
    run: usize,
    keep_particles: Option<&BTreeSet<usize>>,
    reporter: &Reporter,
) -> Result<Vec<RunRecord>, EvalError> {
    let settings = EstimatorSettings {
        particles: config.particles,
        association: config.association,
        seed: config.seed.wrapping_add(run as u64),
    };
    let time_limit = config.time_limit.map(Duration::from_secs_f64);
    let online_one = |kind: EstimatorKind| -> Result<Produced, EvalError> {
        let (outcome, peak_memory_bytes) = metered(config.sequential, || {
            let estimator = online_estimator(kind, &settings, stream)?
                .ok_or_else(|| EvalError::Config(format!("{kind} is not an online estimator")))?;
            run_online(
                estimator,
                kind,
                stream,
                (run, time_limit),
                keep_particles,
                reporter,
            )
        })?;
        Ok(Produced {
            kind,
            outcome,
            solve: None,
            peak_memory_bytes,
        })
    };
    let online_kinds = config.estimators.iter().copied().filter(|k| k.is_online());
    let mut produced: Vec<Produced> = if config.sequential {
        online_kinds.map(online_one).collect::<Result<_, _>>()?
    } else {
        let kinds: Vec<EstimatorKind> = online_kinds.collect();
        kinds
            .into_par_iter()
            .map(online_one)
            .collect::<Result<_, _>>()?
    };
    let wants_batch = config.estimators.contains(&EstimatorKind::Batch);
    if wants_batch {
        let ((outcome, solve), peak_memory_bytes) = metered(config.sequential, || {
            run_batch(stream, &produced, config.association, time_limit)
        })?;
        reporter.tick(ProgressEvent {
            estimator: EstimatorKind::Batch,
            run,
            step: 1,
            steps: 1,
        });
        produced.push(Produced {
            kind: EstimatorKind::Batch,
            outcome,
            solve: Some(solve),
            peak_memory_bytes,
        });
    }
    let mut cost_problem = if config.association.rule == Rule::Known {
        let graph = stream_to_pose_graph(stream)?;
        Some(Problem::from_graph(&graph).map_err(smoother_error)?)
    } else {
        None
    };
    produced
        .into_iter()
        .map(|p| {
            let cost = match (&p.solve, cost_problem.as_mut()) {
                _ if p.outcome.status != RunStatus::Completed => None,
                (Some(solve), _) => Some(solve.final_cost),
                (None, Some(problem)) => graph_cost(problem, &p.outcome),
                (None, None) => None,
            };
            score(stream, config, run, p, cost)
        })
        .collect()
}

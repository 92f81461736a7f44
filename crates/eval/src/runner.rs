//! The side-by-side runner: every chosen estimator on the same steps, Monte
//! Carlo runs in parallel, metrics per estimator and run.
//!
//! Run `r` gets its stream from [`StreamSource::stream_for_run`] (seed
//! `seed + r`); under [`AssociationMode::Known`] observations without a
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

use crate::estimators::{
    AssociationMode, EstimatorKind, EstimatorSettings, Snapshot, TrackedEstimator, online_estimator,
};
use crate::loop_closure::{LoopClosure, find_loop_closure};
use crate::nees::sample_covariance_is_degenerate;
use crate::resources::PeakMeter;
use crate::results::{
    BatchStart, ComparisonResult, MapScore, NeesOverTime, OnlineState, ParticleFrame,
    RelativeScore, RunMetrics, RunRecord, RunStatus, SolveSummary, TrajectoryScore,
};
use crate::source::StreamSource;
use crate::{
    AlignmentMode, Ate, EvalError, MetricError, NeesBand, RpeDelta, Similarity,
    association_accuracy, ate_positions, ate_se2, average_nees_band, map_error,
    pair_fixes_by_interpolation, pair_with_truth, peak_memory_bytes, pose_nees_se2, rpe_se2,
    time_stats,
};
use diptych_core::stream_graph::stream_to_pose_graph;
use diptych_core::{GroundTruth, PoseGraph, Stream, Value, VarId, initialise_by_chaining};
use diptych_geometry::Se2;
use diptych_smoother::{Problem, SolverOptions, Values, optimize};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use nalgebra::Vector2;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// What to compare and how.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CompareConfig {
    /// The estimators, each at most once.
    pub estimators: Vec<EstimatorKind>,
    /// Particles of FastSLAM.
    pub particles: usize,
    /// Monte Carlo runs (>= 1).
    pub runs: usize,
    /// Base seed: run `r` uses `seed + r`.
    pub seed: u64,
    /// Multiplier of the motion noise actually applied (see [`crate::source`]).
    pub noise_scale: f64,
    /// Data association of the online estimators.
    pub association: AssociationMode,
    /// Pose pairs of the RPE.
    pub rpe_delta: RpeDelta,
    /// Gate of the landmark assignment of the map error, m.
    pub map_gate: f64,
    /// A loop closes at the first re-observation of a landmark first seen
    /// more than this many steps before.
    pub loop_min_gap: usize,
    /// Particle frames kept for the report's step slider (about).
    pub slider_frames: usize,
    /// Two-sided confidence of the NEES band.
    pub nees_confidence: f64,
    /// Wall-clock limit of one estimator on one run, s (`None`: no limit);
    /// an estimator over it is stopped and reported as timed out
    /// ([`RunStatus::TimedOut`]).
    #[serde(default)]
    pub time_limit: Option<f64>,
    /// Runs, and the estimators of each run, one after another rather than
    /// in parallel; needed for [`RunMetrics::peak_memory_bytes`].
    #[serde(default)]
    pub sequential: bool,
}

impl Default for CompareConfig {
    /// Every estimator, 100 particles, 20 runs, seed 1, nominal noise, known
    /// association, RPE over 10 frames, a 3 m map gate, 0.5 s GPS pairing,
    /// loops of at least 100 steps, about 150 slider frames, a 95% band,
    /// no time limit, runs in parallel.
    fn default() -> Self {
        Self {
            estimators: EstimatorKind::ALL.to_vec(),
            particles: 100,
            runs: 20,
            seed: 1,
            noise_scale: 1.0,
            association: AssociationMode::Known,
            rpe_delta: RpeDelta::Frames(10),
            map_gate: 3.0,
            loop_min_gap: 100,
            slider_frames: 150,
            nees_confidence: 0.95,
            time_limit: None,
            sequential: false,
        }
    }
}

impl CompareConfig {
    /// Checks the settings.
    pub fn validate(&self) -> Result<(), EvalError> {
        let bad = |m: &str| Err(EvalError::Config(m.to_string()));
        let distinct: BTreeSet<_> = self.estimators.iter().collect();
        if self.estimators.is_empty() || distinct.len() != self.estimators.len() {
            return bad("name each estimator at least once and at most once");
        }
        if self.runs == 0 || self.particles == 0 {
            return bad("runs and particles must be at least 1");
        }
        if !(self.noise_scale.is_finite() && self.noise_scale >= 0.0) {
            return bad("noise scale must be finite and non-negative");
        }
        if !(self.map_gate > 0.0 && self.map_gate.is_finite()) {
            return bad("map gate must be positive and finite");
        }
        if !(self.nees_confidence > 0.0 && self.nees_confidence < 1.0) {
            return bad("NEES confidence must lie in (0, 1)");
        }
        if self.time_limit.is_some_and(|t| !(t > 0.0 && t.is_finite())) {
            return bad("time limit must be positive and finite");
        }
        Ok(())
    }
}

/// One step of progress: `estimator` finished step `step` of `steps` of run `run`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ProgressEvent {
    /// The estimator.
    pub estimator: EstimatorKind,
    /// The run.
    pub run: usize,
    /// Steps done in this run (the batch smoother reports one step).
    pub step: usize,
    /// Steps of the run.
    pub steps: usize,
}

/// A progress callback, called from any thread.
pub type ProgressCallback = Arc<dyn Fn(&ProgressEvent) + Send + Sync>;

/// How progress is shown.
#[derive(Clone, Default)]
pub enum Progress {
    /// Not at all.
    #[default]
    Quiet,
    /// One bar per estimator (over all runs) in this set of bars.
    Bars(MultiProgress),
    /// A callback after every step of every estimator (from any thread).
    Callback(ProgressCallback),
}

/// The runner's side of [`Progress`].
struct Reporter {
    bars: BTreeMap<EstimatorKind, ProgressBar>,
    callback: Option<ProgressCallback>,
}

impl Reporter {
    fn new(progress: &Progress, config: &CompareConfig, steps: usize) -> Self {
        let mut reporter = Self {
            bars: BTreeMap::new(),
            callback: None,
        };
        match progress {
            Progress::Quiet => {}
            Progress::Callback(f) => reporter.callback = Some(f.clone()),
            Progress::Bars(multi) => {
                let style = ProgressStyle::with_template(
                    "{prefix:>10} [{bar:30}] {pos}/{len} steps {elapsed}<{eta}",
                )
                .map(|s| s.progress_chars("=> "))
                .unwrap_or_else(|_| ProgressStyle::default_bar());
                for &kind in &config.estimators {
                    let per_run = if kind.is_online() { steps } else { 1 };
                    let bar = multi.add(ProgressBar::new((per_run * config.runs) as u64));
                    bar.set_style(style.clone());
                    bar.set_prefix(kind.name());
                    reporter.bars.insert(kind, bar);
                }
            }
        }
        reporter
    }

    fn tick(&self, event: ProgressEvent) {
        if let Some(bar) = self.bars.get(&event.estimator) {
            bar.inc(1);
        }
        if let Some(f) = &self.callback {
            f(&event);
        }
    }

    fn finish(&self) {
        for bar in self.bars.values() {
            bar.finish();
        }
    }
}

/// Drops observations without a landmark id (and their truth entries).
fn keep_identified(stream: &mut Stream) {
    let keep: Vec<Vec<bool>> = stream
        .steps
        .iter()
        .map(|s| {
            s.observations
                .iter()
                .map(|o| o.landmark.is_some())
                .collect()
        })
        .collect();
    for (step, keep) in stream.steps.iter_mut().zip(&keep) {
        let mut flags = keep.iter();
        step.observations
            .retain(|_| flags.next().copied().unwrap_or(false));
    }
    if let Some(truth) = &mut stream.truth
        && truth.associations.len() == keep.len()
    {
        for (associations, keep) in truth.associations.iter_mut().zip(&keep) {
            let mut flags = keep.iter();
            associations.retain(|_| flags.next().copied().unwrap_or(false));
        }
    }
}

fn has_ids(stream: &Stream) -> bool {
    stream
        .steps
        .iter()
        .flat_map(|s| &s.observations)
        .any(|o| o.landmark.is_some())
}

fn has_observations(stream: &Stream) -> bool {
    stream.steps.iter().any(|s| !s.observations.is_empty())
}

/// The stream of run `run`, ready for the estimators.
fn prepare_stream(
    source: &StreamSource,
    config: &CompareConfig,
    run: usize,
) -> Result<Stream, EvalError> {
    let mut stream = source.stream_for_run(config.seed, run, config.noise_scale)?;
    stream.validate()?;
    if config.association == AssociationMode::Known {
        if has_observations(&stream) && !has_ids(&stream) {
            return Err(EvalError::Config(format!(
                "`{}` has no landmark ids: use maximum-likelihood association",
                stream.name
            )));
        }
        keep_identified(&mut stream);
    }
    Ok(stream)
}

/// Steps of run 0 whose particles are kept: about `frames` evenly spaced
/// steps, the last one, and the two around the loop closure.
fn recorded_steps(
    steps: usize,
    frames: usize,
    loop_closure: Option<&LoopClosure>,
) -> BTreeSet<usize> {
    let stride = steps.div_ceil(frames.max(1)).max(1);
    let mut set: BTreeSet<usize> = (0..=steps).step_by(stride).collect();
    set.insert(steps);
    if let Some(lc) = loop_closure {
        set.insert(lc.step - 1);
        set.insert(lc.step);
    }
    set
}

/// What an online estimator left after a run.
struct OnlineOutcome {
    online: Vec<OnlineState>,
    step_seconds: Vec<f64>,
    frames: Vec<ParticleFrame>,
    trajectory: Vec<Se2>,
    landmarks: Vec<(u64, Vector2<f64>)>,
    associations: Option<Vec<Vec<Option<u64>>>>,
    status: RunStatus,
}

/// Everything one estimator produced on one run, before scoring.
struct Produced {
    kind: EstimatorKind,
    outcome: OnlineOutcome,
    solve: Option<SolveSummary>,
    peak_memory_bytes: Option<u64>,
}

fn state(snapshot: &Snapshot) -> OnlineState {
    OnlineState {
        pose: snapshot.pose,
        mean: snapshot.mean,
        covariance: snapshot.covariance,
        effective_samples: snapshot.effective_samples,
    }
}

/// `work` and, when `measure`, its peak memory ([`PeakMeter`]).
fn metered<T>(
    measure: bool,
    work: impl FnOnce() -> Result<T, EvalError>,
) -> Result<(T, Option<u64>), EvalError> {
    let meter = measure.then(PeakMeter::start).flatten();
    let value = work()?;
    Ok((value, meter.and_then(|m| m.peak_rise())))
}

/// Runs one online estimator over the stream, stopping at the first step
/// boundary past `time_limit` (from the start of its first step).
fn run_online(
    mut estimator: Box<dyn TrackedEstimator>,
    kind: EstimatorKind,
    stream: &Stream,
    (run, time_limit): (usize, Option<Duration>),
    keep_particles: Option<&BTreeSet<usize>>,
    reporter: &Reporter,
) -> Result<OnlineOutcome, EvalError> {
    let wants =
        |k: usize| kind.is_particle_filter() && keep_particles.is_some_and(|s| s.contains(&k));
    let mut online = Vec::with_capacity(stream.steps.len() + 1);
    let mut step_seconds = Vec::with_capacity(stream.steps.len());
    let mut frames = Vec::new();
    let mut record = |k: usize, snapshot: Snapshot, frames: &mut Vec<ParticleFrame>| {
        online.push(state(&snapshot));
        if let Some(particles) = snapshot.particles {
            frames.push(ParticleFrame { step: k, particles });
        }
    };
    record(0, estimator.snapshot(wants(0)), &mut frames);
    let started = Instant::now();
    let mut status = RunStatus::Completed;
    for (i, step) in stream.steps.iter().enumerate() {
        let start = Instant::now();
        estimator.step(step)?;
        step_seconds.push(start.elapsed().as_secs_f64());
        record(i + 1, estimator.snapshot(wants(i + 1)), &mut frames);
        reporter.tick(ProgressEvent {
            estimator: kind,
            run,
            step: i + 1,
            steps: stream.steps.len(),
        });
        let elapsed = started.elapsed();
        if time_limit.is_some_and(|limit| elapsed > limit) {
            status = RunStatus::TimedOut {
                completed_steps: i + 1,
                seconds: elapsed.as_secs_f64(),
            };
            break;
        }
    }
    let estimate = estimator.estimate();
    Ok(OnlineOutcome {
        online,
        step_seconds,
        frames,
        trajectory: estimate.trajectory,
        landmarks: estimate.landmarks,
        associations: estimator.chosen_associations(),
        status,
    })
}

fn smoother_error(e: impl std::fmt::Display) -> EvalError {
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

/// The batch smoother on the stream's pose graph, started from the
/// cheapest (in that graph) of: the dead-reckoned values and a warm start
/// ([`warm_start`]) from each completed online estimate in `online` (ties
/// go to the earlier candidate, dead reckoning first). Under known
/// association the graph's landmarks are the dataset's; under
/// maximum-likelihood association they are those iSAM2 chose, when it
/// completed the run ([`relabelled_by_isam2`]; the smoother does not
/// associate by itself), and the dataset's otherwise. A solve longer than
/// `time_limit` is marked timed out.
fn run_batch(
    stream: &Stream,
    online: &[Produced],
    association: AssociationMode,
    time_limit: Option<Duration>,
) -> Result<(OnlineOutcome, SolveSummary), EvalError> {
    let relabelled = match association {
        AssociationMode::Known => None,
        AssociationMode::MaximumLikelihood => relabelled_by_isam2(stream, online),
    };
    let graph = stream_to_pose_graph(relabelled.as_ref().unwrap_or(stream))?;
    let mut problem = Problem::from_graph(&graph).map_err(smoother_error)?;
    let dead_reckoning_cost = problem.cost().map_err(smoother_error)?;
    let mut start = (BatchStart::DeadReckoning, dead_reckoning_cost, None);
    for p in online
        .iter()
        .filter(|p| p.outcome.status == RunStatus::Completed)
    {
        let shared_ids = association == AssociationMode::Known
            || (relabelled.is_some() && p.kind == EstimatorKind::Isam2);
        let Some(values) = warm_start(&graph, &p.outcome, shared_ids) else {
            continue;
        };
        if let Ok(cost) = problem.cost_at(&values)
            && cost.is_finite()
            && cost < start.1
        {
            start = (BatchStart::Estimate(p.kind), cost, Some(values));
        }
    }
    if let Some(values) = &start.2 {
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
        start: start.0,
        dead_reckoning_cost,
        initial_cost: report.initial_cost,
        final_cost: report.final_cost,
        iterations: report.iterations,
        converged: report.converged,
    };
    Ok((outcome, solve))
}

/// The cost of an estimate in the stream's pose graph (see
/// [`RunMetrics::graph_cost`]); `None` where the estimate does not fit it.
fn graph_cost(problem: &mut Problem, outcome: &OnlineOutcome) -> Option<f64> {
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

/// Runs every estimator of `config` on `source`.
///
/// Errors: an invalid configuration or source, an estimator failing on a
/// step, the smoother failing. Metrics that the data cannot give are `None`
/// (see [`ComparisonResult::notes`]).
pub fn run_comparison(
    source: &StreamSource,
    config: &CompareConfig,
    progress: &Progress,
) -> Result<ComparisonResult, EvalError> {
    config.validate()?;
    let streams: Vec<Stream> = (0..config.runs)
        .into_par_iter()
        .map(|r| prepare_stream(source, config, r))
        .collect::<Result<_, _>>()?;
    let first = &streams[0];
    let steps = first.steps.len();
    if streams.iter().any(|s| s.steps.len() != steps) {
        return Err(EvalError::Config("runs differ in number of steps".into()));
    }
    let loop_closure = find_loop_closure(first, config.loop_min_gap, 3.0);
    let keep = recorded_steps(steps, config.slider_frames, loop_closure.as_ref());
    let reporter = Reporter::new(progress, config, steps);
    let one = |(run, stream): (usize, &Stream)| {
        run_one(stream, config, run, (run == 0).then_some(&keep), &reporter)
    };
    let per_run: Vec<Vec<RunRecord>> = if config.sequential {
        streams
            .iter()
            .enumerate()
            .map(one)
            .collect::<Result<_, _>>()?
    } else {
        streams
            .par_iter()
            .enumerate()
            .map(one)
            .collect::<Result<_, _>>()?
    };
    reporter.finish();
    let mut runs: Vec<RunRecord> = per_run.into_iter().flatten().collect();
    runs.sort_by_key(|r| (r.estimator, r.run));
    let mut result = ComparisonResult {
        source: source.name(),
        config: config.clone(),
        steps,
        loop_closure,
        runs,
        nees: Vec::new(),
        notes: notes(first, config),
        truth: first.truth.clone(),
        pose_times: pose_times(first),
        process_peak_memory_bytes: peak_memory_bytes(),
    };
    result.nees = nees_over_time(&result)?;
    result.notes.extend(warm_start_notes(&result));
    result.notes.extend(local_minimum_notes(&result));
    result.notes.extend(time_limit_notes(&result));
    result.notes.extend(degenerate_nees_notes(&result));
    Ok(result)
}

/// One note per estimator stopped at the time limit in some run.
fn time_limit_notes(result: &ComparisonResult) -> Vec<String> {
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

/// One note per estimator with degenerate pose covariances.
fn degenerate_nees_notes(result: &ComparisonResult) -> Vec<String> {
    result
        .estimators()
        .into_iter()
        .filter_map(|kind| {
            let (degenerate, total) = result.records_of(kind).fold((0, 0), |(d, t), r| {
                (
                    d + r.nees_degenerate.len(),
                    t + r.online.len().saturating_sub(1),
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

fn pose_times(stream: &Stream) -> Vec<f64> {
    std::iter::once(stream.initial_time)
        .chain(stream.steps.iter().map(|s| s.time))
        .collect()
}

fn notes(stream: &Stream, config: &CompareConfig) -> Vec<String> {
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
    let batch_takes_isam2_ids = config.association == AssociationMode::MaximumLikelihood
        && config.estimators.contains(&EstimatorKind::Isam2);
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
    if config.association == AssociationMode::MaximumLikelihood {
        notes.push("graph cost is scored under known association only".into());
    }
    notes
}

/// A note for each run whose batch optimum costs more in the graph than an
/// online estimate: a local minimum.
fn local_minimum_notes(result: &ComparisonResult) -> Vec<String> {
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
fn warm_start_notes(result: &ComparisonResult) -> Vec<String> {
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
    let mut cost_problem = if config.association == AssociationMode::Known {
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

/// Scores one estimator's outcome on one run.
fn score(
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
    let times = pose_times(stream);
    let truth = stream.truth.as_ref();
    let true_poses: Vec<Option<Se2>> = truth.map(|t| t.poses.clone()).unwrap_or_default();
    let ate = if completed {
        trajectory_ate(&outcome.trajectory, &times, stream)?
    } else {
        None
    };
    let rpe = if completed {
        relative_error(&outcome.trajectory, &true_poses, config.rpe_delta)?
    } else {
        None
    };
    let map = match truth {
        Some(t) if completed && !t.landmarks.is_empty() => {
            let identity = Similarity::identity();
            let alignment = ate.as_ref().map_or(&identity, |(a, _)| &a.alignment);
            let m = map_error(
                &outcome.landmarks,
                &observed_landmarks(stream, t),
                config.map_gate,
                Some(alignment),
            )?;
            Some(MapScore {
                rmse: m.rmse,
                matched: m.matches.len(),
                missed: m.missed,
                spurious: m.spurious,
            })
        }
        _ => None,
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
    let (nees, nees_degenerate) = pose_nees_series(&outcome.online, &true_poses);
    let nees_values: Vec<f64> = nees.iter().flatten().copied().collect();
    let has_covariance = outcome.online.iter().any(|s| s.covariance.is_some());
    let association = match (truth, &outcome.associations) {
        (Some(t), Some(chosen)) if completed && !t.associations.is_empty() => {
            association_accuracy(chosen, &t.associations)?.accuracy
        }
        _ => None,
    };
    let durations: Vec<Duration> = outcome
        .step_seconds
        .iter()
        .map(|s| Duration::from_secs_f64(*s))
        .collect();
    let metrics = RunMetrics {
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
        nees_mean: (!nees_values.is_empty())
            .then(|| nees_values.iter().sum::<f64>() / nees_values.len() as f64),
        nees_degenerate_steps: has_covariance.then_some(nees_degenerate.len()),
        association_accuracy: association,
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
    stream: &Stream,
) -> Result<Option<(Ate<2>, usize)>, EvalError> {
    let Some(truth) = &stream.truth else {
        return Ok(None);
    };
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

/// Run-averaged NEES per pose for each estimator that has a covariance:
/// at pose `k`, the mean of the NEES of the runs that have one there
/// (`N_k` runs), in the band of `N_k` runs.
fn nees_over_time(result: &ComparisonResult) -> Result<Vec<NeesOverTime>, EvalError> {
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

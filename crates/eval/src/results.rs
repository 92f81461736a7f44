//! What a comparison produced: per-run records with their metrics, and the
//! summaries over runs.

use crate::estimators::EstimatorKind;
use crate::loop_closure::LoopClosure;
use crate::runner::CompareConfig;
use crate::{NeesBand, TimeStats};
use diptych_core::{GroundTruth, ParticleState};
use diptych_geometry::Se2;
use nalgebra::{Matrix3, Vector2};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Absolute trajectory error after a rigid (SE2) alignment.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryScore {
    /// RMSE of the aligned position errors, m.
    pub rmse: f64,
    /// Mean, m.
    pub mean: f64,
    /// Median, m.
    pub median: f64,
    /// Largest, m.
    pub max: f64,
    /// Number of (estimate, truth) pairs scored.
    pub pairs: usize,
    /// Truth items not scored: position fixes outside the trajectory's time
    /// span (always 0 against true poses).
    #[serde(default)]
    pub outside: usize,
}

/// Relative pose error (see [`crate::rpe_se2`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RelativeScore {
    /// Translation RMSE, m.
    pub translation_rmse: f64,
    /// Rotation RMSE, rad.
    pub rotation_rmse: f64,
    /// Number of pose pairs.
    pub pairs: usize,
}

/// Landmark map error (see [`crate::map_error`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MapScore {
    /// RMSE of the matched landmarks, m (`None` without matches).
    pub rmse: Option<f64>,
    /// Matched landmarks.
    pub matched: usize,
    /// True landmarks without an estimate.
    pub missed: usize,
    /// Estimated landmarks without a true one.
    pub spurious: usize,
}

/// Every metric of one estimator on one run; `None` where the data cannot
/// give it.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RunMetrics {
    /// ATE of the final trajectory against the true poses (or GPS fixes).
    pub ate: Option<TrajectoryScore>,
    /// RPE of the final trajectory against the true poses.
    pub rpe: Option<RelativeScore>,
    /// Map error against the true landmarks, after the ATE alignment.
    pub map: Option<MapScore>,
    /// Time average of the pose NEES of the online estimate over the steps
    /// where it is defined (see [`RunRecord::nees`]).
    pub nees_mean: Option<f64>,
    /// Steps whose pose covariance was degenerate, so that they have no
    /// NEES (see [`RunRecord::nees_degenerate`]); `None` for an estimator
    /// without a covariance.
    pub nees_degenerate_steps: Option<usize>,
    /// Data-association accuracy against the true associations.
    pub association_accuracy: Option<f64>,
    /// Landmarks in the final estimate.
    pub landmarks: usize,
    /// The cost `0.5 sum r^T Omega r` of the final estimate in the stream's
    /// pose graph (known association only; landmarks the estimate lacks
    /// keep the graph's initial value).
    pub graph_cost: Option<f64>,
    /// Time per step (the batch smoother: one entry, its whole solve), s.
    pub time: Option<TimeStats>,
    /// Peak memory of this estimator on this run, bytes: the rise of the
    /// process's resident-set high-water mark (`VmHWM`) over its resident
    /// size (`VmRSS`) when the estimator started, the allocator's free
    /// memory having been released and the mark reset to the resident size
    /// then ([`crate::PeakMeter`]). Measured only when the comparison runs
    /// sequentially ([`CompareConfig::sequential`]) on Linux, else `None`:
    /// with estimators running side by side the mark is shared. It counts
    /// the pages the estimator (and the runner's per-step records of it)
    /// made resident; freed memory the allocator could not release is
    /// reused without being counted, so it is a lower bound of the
    /// estimator's own peak. See
    /// [`ComparisonResult::process_peak_memory_bytes`] for the whole process.
    pub peak_memory_bytes: Option<u64>,
}

/// A named scalar of [`RunMetrics`], as a CSV column and a summary entry.
pub type MetricColumn = (&'static str, fn(&RunMetrics) -> Option<f64>);

/// The scalar metrics, in CSV order.
pub const METRIC_COLUMNS: &[MetricColumn] = &[
    ("ate_rmse_m", |m| m.ate.map(|a| a.rmse)),
    ("ate_mean_m", |m| m.ate.map(|a| a.mean)),
    ("ate_max_m", |m| m.ate.map(|a| a.max)),
    ("rpe_trans_rmse_m", |m| m.rpe.map(|r| r.translation_rmse)),
    ("rpe_rot_rmse_rad", |m| m.rpe.map(|r| r.rotation_rmse)),
    ("map_rmse_m", |m| m.map.and_then(|p| p.rmse)),
    ("map_matched", |m| m.map.map(|p| p.matched as f64)),
    ("map_missed", |m| m.map.map(|p| p.missed as f64)),
    ("map_spurious", |m| m.map.map(|p| p.spurious as f64)),
    ("nees_mean", |m| m.nees_mean),
    ("nees_degenerate_steps", |m| {
        m.nees_degenerate_steps.map(|n| n as f64)
    }),
    ("association_accuracy", |m| m.association_accuracy),
    ("landmarks", |m| Some(m.landmarks as f64)),
    ("graph_cost", |m| m.graph_cost),
    ("time_mean_s", |m| m.time.map(|t| t.mean)),
    ("time_p99_s", |m| m.time.map(|t| t.p99)),
    ("time_max_s", |m| m.time.map(|t| t.max)),
    ("time_total_s", |m| m.time.map(|t| t.total)),
    ("peak_memory_bytes", |m| {
        m.peak_memory_bytes.map(|b| b as f64)
    }),
];

/// Where the batch smoother's solve started.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BatchStart {
    /// The graph's own initial values: poses by dead reckoning, landmarks
    /// from their first observation.
    DeadReckoning,
    /// The final estimate of this online estimator of the same run (see
    /// [`crate::runner`]).
    Estimate(EstimatorKind),
}

/// The batch smoother's solve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolveSummary {
    /// Where the solve started: the cheapest of the candidate initial values.
    pub start: BatchStart,
    /// Cost of the dead-reckoned initial values (whatever the start).
    pub dead_reckoning_cost: f64,
    /// Cost at the chosen initial values.
    pub initial_cost: f64,
    /// Cost at the optimum.
    pub final_cost: f64,
    /// Iterations.
    pub iterations: usize,
    /// Whether a convergence test was met.
    pub converged: bool,
}

/// An online estimate after a step.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct OnlineState {
    /// The pose estimate.
    pub pose: Se2,
    /// Centre of the covariance (see [`crate::Snapshot::mean`]).
    pub mean: Se2,
    /// Pose covariance over the right tangent `[x, y, theta]` at `mean`.
    pub covariance: Option<Matrix3<f64>>,
    /// Effective sample size of the weights the covariance was estimated
    /// from (see [`crate::Snapshot::effective_samples`]).
    #[serde(default)]
    pub effective_samples: Option<f64>,
}

/// How an estimator's run ended.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "status")]
pub enum RunStatus {
    /// Every step was processed (the batch smoother: its solve finished)
    /// within the time limit, if any.
    #[default]
    Completed,
    /// Over the time limit ([`CompareConfig::time_limit`]). An online
    /// estimator is stopped at the first step boundary at which its
    /// wall-clock time on the run (its steps and the runner's snapshots)
    /// exceeds the limit, so it overshoots by at most one step (when that
    /// is the last step, the run counts as timed out all the same); its
    /// per-step series cover the completed steps and its final-estimate
    /// metrics (ATE, RPE, map, association, graph cost) are not computed.
    /// The batch solve cannot be interrupted: one that took longer than the
    /// limit is reported here and not scored.
    TimedOut {
        /// Steps processed before stopping (0 for the batch smoother).
        completed_steps: usize,
        /// Wall-clock time spent, s.
        seconds: f64,
    },
}

/// A particle filter's particles after a step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParticleFrame {
    /// The step (0 = initial).
    pub step: usize,
    /// The particles with their weights.
    pub particles: Vec<ParticleState>,
}

/// One estimator on one Monte Carlo run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// The estimator.
    pub estimator: EstimatorKind,
    /// The run (0-based).
    pub run: usize,
    /// Its metrics.
    pub metrics: RunMetrics,
    /// The final trajectory, pose 0 first (a filter's best path, the
    /// smoother's optimum).
    pub trajectory: Vec<Se2>,
    /// The final landmarks `(id, position)`.
    pub landmarks: Vec<(u64, Vector2<f64>)>,
    /// The online estimate after every step, pose 0 first (empty for the
    /// batch smoother).
    pub online: Vec<OnlineState>,
    /// Position error of the online estimate (the final trajectory for the
    /// batch smoother) at each pose against the true pose, unaligned, m.
    pub position_errors: Vec<Option<f64>>,
    /// Pose NEES of the online estimate at each pose,
    /// `e^T P^-1 e` with `e = Log(mean^-1 truth)` over `[x, y, theta]` (the
    /// heading difference wrapped by the SE2 logarithm) and `P` the
    /// estimator's covariance at `mean` ([`OnlineState`]); `None` at pose 0
    /// (anchored), where the truth or the covariance is missing, and where
    /// the covariance is degenerate ([`RunRecord::nees_degenerate`]).
    pub nees: Vec<Option<f64>>,
    /// The poses whose covariance is degenerate: not positive definite,
    /// numerically singular ([`crate::nees::MIN_CORRELATION_CONDITION`]), or
    /// estimated from fewer effective samples than it has dimensions plus
    /// one ([`crate::nees::sample_covariance_is_degenerate`]). The
    /// estimator claims (near) certainty there; the NEES is undefined
    /// rather than huge.
    #[serde(default)]
    pub nees_degenerate: Vec<usize>,
    /// Wall-clock time of each step, s (one entry for the batch smoother).
    pub step_seconds: Vec<f64>,
    /// Particles at the recorded steps (run 0 of particle filters only).
    pub particle_frames: Vec<ParticleFrame>,
    /// The batch smoother's solve.
    pub solve: Option<SolveSummary>,
    /// Whether the run completed or was stopped at the time limit.
    #[serde(default)]
    pub status: RunStatus,
}

/// The NEES of one estimator averaged over the runs, step by step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NeesOverTime {
    /// The estimator.
    pub estimator: EstimatorKind,
    /// The two-sided band of the average over all runs of a consistent
    /// estimator.
    pub band: NeesBand,
    /// Mean NEES over the runs that have one at each pose (`None` where no
    /// run has one).
    pub average: Vec<Option<f64>>,
    /// Runs averaged at each pose.
    #[serde(default)]
    pub scored: Vec<usize>,
    /// Runs whose covariance was degenerate at each pose. They are not
    /// averaged: such a covariance claims (near) certainty in some
    /// direction, so leaving them out biases the average down, towards
    /// consistency.
    #[serde(default)]
    pub degenerate: Vec<usize>,
    /// Fraction of the poses with a value whose average lies in the band
    /// for the number of runs averaged there.
    pub fraction_in_band: Option<f64>,
}

/// Mean and median over runs of every [`METRIC_COLUMNS`] entry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EstimatorSummary {
    /// The estimator.
    pub estimator: EstimatorKind,
    /// Runs summarised.
    pub runs: usize,
    /// Runs stopped at the time limit.
    #[serde(default)]
    pub timed_out: usize,
    /// Mean over the runs that have the metric.
    pub mean: BTreeMap<String, f64>,
    /// Median over the runs that have the metric.
    pub median: BTreeMap<String, f64>,
}

/// Everything a comparison produced.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ComparisonResult {
    /// Name of the source.
    pub source: String,
    /// The configuration it ran with.
    pub config: CompareConfig,
    /// Steps per run.
    pub steps: usize,
    /// The first loop closure of run 0, if found.
    pub loop_closure: Option<LoopClosure>,
    /// Every (estimator, run), estimators in [`EstimatorKind`] order, then runs.
    pub runs: Vec<RunRecord>,
    /// NEES over time of each estimator with a covariance.
    pub nees: Vec<NeesOverTime>,
    /// Remarks on what could not be scored and why.
    pub notes: Vec<String>,
    /// Ground truth of run 0 (for figures and TUM files).
    pub truth: Option<GroundTruth>,
    /// Time of each pose of run 0, s.
    pub pose_times: Vec<f64>,
    /// Peak resident memory (`VmHWM`) of the whole process when the
    /// comparison ended, bytes, on Linux: every estimator and run together,
    /// the streams, and whatever else the process holds.
    pub process_peak_memory_bytes: Option<u64>,
}

/// Some runs of a comparison ([`crate::runner::run_part`]): their records
/// and what the comparison takes from run 0's stream, so that parts can be
/// run apart (in other processes, on other machines) and joined
/// ([`crate::runner::merge_parts`]) into the [`ComparisonResult`] of all
/// runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ComparisonPart {
    /// Name of the source.
    pub source: String,
    /// The configuration of the whole comparison.
    pub config: CompareConfig,
    /// Steps per run.
    pub steps: usize,
    /// The first loop closure of run 0, if found.
    pub loop_closure: Option<LoopClosure>,
    /// The notes on what run 0's stream cannot give (the notes computed
    /// over runs are added by the merge).
    pub stream_notes: Vec<String>,
    /// Ground truth of run 0.
    pub truth: Option<GroundTruth>,
    /// Time of each pose of run 0, s.
    pub pose_times: Vec<f64>,
    /// The records of this part's runs, estimators in [`EstimatorKind`]
    /// order, then runs.
    pub runs: Vec<RunRecord>,
}

impl ComparisonPart {
    /// Whether `other` is a part of the same comparison: everything but the
    /// records equal.
    pub fn same_comparison(&self, other: &Self) -> bool {
        self.source == other.source
            && self.config == other.config
            && self.steps == other.steps
            && self.loop_closure == other.loop_closure
            && self.stream_notes == other.stream_notes
            && self.truth == other.truth
            && self.pose_times == other.pose_times
    }
}

/// The [`METRIC_COLUMNS`] that are the machine's rather than the data's and
/// the seeds': wall-clock times and memory. Everything else a comparison
/// reports is deterministic for its configuration (without a time limit).
pub const RESOURCE_COLUMNS: &[&str] = &[
    "time_mean_s",
    "time_p99_s",
    "time_max_s",
    "time_total_s",
    "peak_memory_bytes",
];

/// Mean of the values; `None` when empty.
fn mean(values: &[f64]) -> Option<f64> {
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

/// Median of the values; `None` when empty.
pub(crate) fn median(values: &[f64]) -> Option<f64> {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(sorted[n / 2]),
        _ => Some(0.5 * (sorted[n / 2 - 1] + sorted[n / 2])),
    }
}

impl ComparisonResult {
    /// The records of one estimator, by run.
    pub fn records_of(&self, estimator: EstimatorKind) -> impl Iterator<Item = &RunRecord> {
        self.runs.iter().filter(move |r| r.estimator == estimator)
    }

    /// The record of `estimator` on run `run`.
    pub fn record(&self, estimator: EstimatorKind, run: usize) -> Option<&RunRecord> {
        self.runs
            .iter()
            .find(|r| r.estimator == estimator && r.run == run)
    }

    /// The estimators that ran, in report order.
    pub fn estimators(&self) -> Vec<EstimatorKind> {
        let mut kinds: Vec<EstimatorKind> = self.runs.iter().map(|r| r.estimator).collect();
        kinds.sort();
        kinds.dedup();
        kinds
    }

    /// Mean and median over runs of every metric, per estimator.
    pub fn summaries(&self) -> Vec<EstimatorSummary> {
        self.estimators()
            .into_iter()
            .map(|estimator| {
                let records: Vec<&RunRecord> = self.records_of(estimator).collect();
                let mut summary = EstimatorSummary {
                    estimator,
                    runs: records.len(),
                    timed_out: records
                        .iter()
                        .filter(|r| matches!(r.status, RunStatus::TimedOut { .. }))
                        .count(),
                    mean: BTreeMap::new(),
                    median: BTreeMap::new(),
                };
                for (name, get) in METRIC_COLUMNS {
                    let values: Vec<f64> = records.iter().filter_map(|r| get(&r.metrics)).collect();
                    if let (Some(m), Some(d)) = (mean(&values), median(&values)) {
                        summary.mean.insert(name.to_string(), m);
                        summary.median.insert(name.to_string(), d);
                    }
                }
                summary
            })
            .collect()
    }

    /// The same result without what depends on the machine: the
    /// [`RESOURCE_COLUMNS`] ([`RunMetrics::time`],
    /// [`RunMetrics::peak_memory_bytes`]), [`RunRecord::step_seconds`] and
    /// [`ComparisonResult::process_peak_memory_bytes`] emptied. Without a
    /// time limit its report files are the same, byte for byte, on any
    /// machine and however the runs were split; the `seconds` of a run
    /// stopped at a time limit are kept (a time limit makes the result the
    /// machine's anyway).
    pub fn without_resources(&self) -> Self {
        let mut result = self.clone();
        result.process_peak_memory_bytes = None;
        for r in &mut result.runs {
            r.metrics.time = None;
            r.metrics.peak_memory_bytes = None;
            r.step_seconds.clear();
        }
        result
    }

    /// Mean over runs of one metric column of one estimator.
    pub fn mean_metric(&self, estimator: EstimatorKind, column: &str) -> Option<f64> {
        let (_, get) = METRIC_COLUMNS.iter().find(|(n, _)| *n == column)?;
        let values: Vec<f64> = self
            .records_of(estimator)
            .filter_map(|r| get(&r.metrics))
            .collect();
        mean(&values)
    }
}

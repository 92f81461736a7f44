//! Driving one online estimator over a run's stream: the per-step state and
//! time, the particles kept for the report, the time limit and the memory
//! meter.

use super::progress::{ProgressEvent, Reporter};
use crate::EvalError;
use crate::estimators::{EstimatorKind, Snapshot, TrackedEstimator};
use crate::loop_closure::LoopClosure;
use crate::resources::PeakMeter;
use crate::results::{OnlineState, ParticleFrame, RunStatus, SolveSummary};
use diptych_core::Stream;
use diptych_geometry::Se2;
use nalgebra::Vector2;
use std::collections::BTreeSet;
use std::time::{Duration, Instant};

/// Steps of run 0 whose particles are kept: about `frames` evenly spaced
/// steps, the last one, and the two around the loop closure.
pub(super) fn recorded_steps(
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
pub(super) struct OnlineOutcome {
    pub(super) online: Vec<OnlineState>,
    pub(super) step_seconds: Vec<f64>,
    pub(super) frames: Vec<ParticleFrame>,
    pub(super) trajectory: Vec<Se2>,
    pub(super) landmarks: Vec<(u64, Vector2<f64>)>,
    pub(super) associations: Option<Vec<Vec<Option<u64>>>>,
    pub(super) status: RunStatus,
}

/// Everything one estimator produced on one run, before scoring.
pub(super) struct Produced {
    pub(super) kind: EstimatorKind,
    pub(super) outcome: OnlineOutcome,
    pub(super) solve: Option<SolveSummary>,
    pub(super) peak_memory_bytes: Option<u64>,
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
pub(super) fn metered<T>(
    measure: bool,
    work: impl FnOnce() -> Result<T, EvalError>,
) -> Result<(T, Option<u64>), EvalError> {
    let meter = measure.then(PeakMeter::start).flatten();
    let value = work()?;
    Ok((value, meter.and_then(|m| m.peak_rise())))
}

/// Runs one online estimator over the stream, stopping at the first step
/// boundary past `time_limit` (from the start of its first step).
pub(super) fn run_online(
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

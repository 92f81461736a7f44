//! Finding the step at which a stream closes its first loop, and what an
//! online estimator believes just before it, at it and at the end.

use crate::EvalError;
use diptych_core::{Estimate, OnlineEstimator, Stream};
use diptych_geometry::Se2;
use diptych_models::chi2::chi2_quantile;
use std::collections::{BTreeMap, BTreeSet};

/// How a loop closure was found.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum LoopClosureEvidence {
    /// A landmark was re-observed long after it was first seen.
    Reobservation {
        /// The landmark's id.
        landmark: u64,
        /// The step that first saw it.
        first_seen: usize,
    },
    /// The true path came back near its start.
    ReturnToStart,
}

/// The first loop closure of a stream.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LoopClosure {
    /// 1-based index of the step (its observations close the loop).
    pub step: usize,
    /// How it was found.
    pub evidence: LoopClosureEvidence,
}

/// The first step `k` that observes a landmark first observed at a step
/// `j < k - min_gap`, by the true associations where the stream has them and
/// by the observations' own ids otherwise. Without any ids: the first step
/// whose true position is within `radius` m of the true start after the path
/// has been farther than `2 radius` from it. `None` when neither happens.
pub fn find_loop_closure(stream: &Stream, min_gap: usize, radius: f64) -> Option<LoopClosure> {
    let ids = observed_ids(stream);
    let mut first_seen: BTreeMap<u64, usize> = BTreeMap::new();
    for (i, step_ids) in ids.iter().enumerate() {
        let k = i + 1;
        for &id in step_ids.iter().flatten() {
            let first = *first_seen.entry(id).or_insert(k);
            if k > first + min_gap {
                return Some(LoopClosure {
                    step: k,
                    evidence: LoopClosureEvidence::Reobservation {
                        landmark: id,
                        first_seen: first,
                    },
                });
            }
        }
    }
    return_to_start(stream, radius).map(|step| LoopClosure {
        step,
        evidence: LoopClosureEvidence::ReturnToStart,
    })
}

/// Per step, the landmark of each observation: the truth's where known.
fn observed_ids(stream: &Stream) -> Vec<Vec<Option<u64>>> {
    match &stream.truth {
        Some(truth) if truth.associations.len() == stream.steps.len() => truth.associations.clone(),
        _ => stream
            .steps
            .iter()
            .map(|s| s.observations.iter().map(|o| o.landmark).collect())
            .collect(),
    }
}

fn return_to_start(stream: &Stream, radius: f64) -> Option<usize> {
    let poses = &stream.truth.as_ref()?.poses;
    let start = poses.first().copied().flatten()?.translation;
    let mut left = false;
    for (k, pose) in poses.iter().enumerate().skip(1) {
        let Some(pose) = pose else { continue };
        let distance = (pose.translation - start).norm();
        if distance > 2.0 * radius {
            left = true;
        } else if left && distance < radius {
            return Some(k);
        }
    }
    None
}

/// What an online estimator believes after one step, scored against the
/// true poses. Positions in the world frame, m.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct ClosureBelief {
    /// Unaligned position RMSE over the poses before the closure step (the
    /// same poses at every time, so that a correction of the past shows).
    pub path_rmse: f64,
    /// Position error of the current pose.
    pub pose_error: f64,
    /// Area of the 95% ellipse of the current position from the estimate's
    /// pose covariance (a particle filter's: its particles' weighted sample
    /// covariance), m^2; `None` without one.
    pub ellipse95_area: Option<f64>,
    /// Distinct particle poses; `None` for a Gaussian estimator. After a
    /// resampling these are the particles that survived it.
    pub distinct_particles: Option<usize>,
    /// Weighted RMS distance of the particles from their weighted mean.
    pub particle_spread: Option<f64>,
}

/// An estimator's beliefs around a stream's loop closure: after the step
/// before it, after it, and after the last step.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct AroundClosure {
    /// After step `closure - 1`.
    pub before: ClosureBelief,
    /// After step `closure` (its observations close the loop).
    pub at: ClosureBelief,
    /// After the last step.
    pub end: ClosureBelief,
    /// Unaligned position RMSE over every pose at the end, m.
    pub final_path_rmse: f64,
}

/// RMS distance between the first `poses` estimated and true positions.
fn path_rmse(path: &[Se2], truth: &[Option<Se2>], poses: usize) -> f64 {
    let squares: Vec<f64> = path
        .iter()
        .zip(truth)
        .take(poses)
        .filter_map(|(p, t)| t.map(|t| (p.translation - t.translation).norm_squared()))
        .collect();
    (squares.iter().sum::<f64>() / squares.len().max(1) as f64).sqrt()
}

/// The belief held in `estimate` after step `step` (pose `step` of its
/// trajectory), its path scored over poses `0..poses`.
pub fn closure_belief(
    estimate: &Estimate,
    truth: &[Option<Se2>],
    step: usize,
    poses: usize,
) -> Result<ClosureBelief, EvalError> {
    let pose = estimate
        .trajectory
        .get(step)
        .ok_or_else(|| EvalError::Config(format!("the path is shorter than {step} steps")))?;
    let true_pose =
        truth.get(step).copied().flatten().ok_or_else(|| {
            EvalError::Config(format!("the stream has no true pose at step {step}"))
        })?;
    let chi2 = chi2_quantile(0.95, 2.0).map_err(crate::MetricError::from)?;
    let ellipse95_area = estimate.pose_covariance.map(|c| {
        let det = c[(0, 0)] * c[(1, 1)] - c[(0, 1)] * c[(1, 0)];
        std::f64::consts::PI * chi2 * det.max(0.0).sqrt()
    });
    let (distinct_particles, particle_spread) = match &estimate.particles {
        Some(particles) => {
            let distinct: BTreeSet<[u64; 3]> = particles
                .iter()
                .map(|p| {
                    let t = p.pose.translation;
                    [t.x.to_bits(), t.y.to_bits(), p.pose.theta().to_bits()]
                })
                .collect();
            let mean = particles.iter().fold(nalgebra::Vector2::zeros(), |m, p| {
                m + p.pose.translation * p.weight
            });
            let spread = particles
                .iter()
                .map(|p| p.weight * (p.pose.translation - mean).norm_squared())
                .sum::<f64>()
                .sqrt();
            (Some(distinct.len()), Some(spread))
        }
        None => (None, None),
    };
    Ok(ClosureBelief {
        path_rmse: path_rmse(&estimate.trajectory, truth, poses),
        pose_error: (pose.translation - true_pose.translation).norm(),
        ellipse95_area,
        distinct_particles,
        particle_spread,
    })
}

/// Runs `estimator` (already reset to `stream`) over every step of
/// `stream` and records its beliefs around the loop closure at step
/// `closure` (1-based, as [`LoopClosure::step`]). Needs the stream's true
/// poses.
pub fn beliefs_around_closure(
    estimator: &mut dyn OnlineEstimator,
    stream: &Stream,
    closure: usize,
) -> Result<AroundClosure, EvalError> {
    let truth = &stream
        .truth
        .as_ref()
        .ok_or_else(|| EvalError::Config("the stream has no ground truth".to_string()))?
        .poses;
    let last = stream.steps.len();
    if closure < 2 || closure > last {
        return Err(EvalError::Config(format!(
            "the closure step {closure} is not between 2 and the last step {last}"
        )));
    }
    let mut before = None;
    let mut at = None;
    for (i, step) in stream.steps.iter().enumerate() {
        estimator.step(step)?;
        let k = i + 1;
        if k == closure - 1 {
            before = Some(closure_belief(&estimator.estimate(), truth, k, closure)?);
        }
        if k == closure {
            at = Some(closure_belief(&estimator.estimate(), truth, k, closure)?);
        }
    }
    let estimate = estimator.estimate();
    let end = closure_belief(&estimate, truth, last, closure)?;
    match (before, at) {
        (Some(before), Some(at)) => Ok(AroundClosure {
            before,
            at,
            end,
            final_path_rmse: path_rmse(&estimate.trajectory, truth, truth.len()),
        }),
        _ => Err(EvalError::Config(format!(
            "the stream has no steps {} and {closure}",
            closure - 1
        ))),
    }
}

/// `stream` without its observations that carry no landmark id (clutter),
/// as known association requires; the true associations are kept in step
/// with the observations.
pub fn identified_only(mut stream: Stream) -> Stream {
    if let Some(truth) = stream.truth.as_mut() {
        for (step, associations) in stream.steps.iter().zip(truth.associations.iter_mut()) {
            let mut observations = step.observations.iter();
            associations.retain(|_| observations.next().is_some_and(|o| o.landmark.is_some()));
        }
    }
    for step in &mut stream.steps {
        step.observations.retain(|o| o.landmark.is_some());
    }
    stream
}

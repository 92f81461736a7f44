//! Running a filter over a whole stream, and the run's summary with its
//! error figures where the stream has ground truth.

use crate::filter::{FastSlam, WeightCollapse};
use diptych_core::{EstimatorError, GroundTruth, OnlineEstimator, Stream};
use diptych_geometry::Se2;
use nalgebra::{Rotation2, Vector2};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::time::Instant;

/// What a run did, how fast, and how well.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// Steps processed.
    pub steps: usize,
    /// Number of particles.
    pub particles: usize,
    /// Landmarks in the best particle's map at the end.
    pub landmarks: usize,
    /// Wall-clock time of the steps, s.
    pub time_s: f64,
    /// Steps per second.
    pub steps_per_s: f64,
    /// Steps at which the particles were resampled.
    pub resamples: usize,
    /// Smallest effective sample size seen.
    pub neff_min: f64,
    /// Mean effective sample size.
    pub neff_mean: f64,
    /// RMS position error (m) of the best particle's path after SE2 rigid
    /// alignment, where the stream has true poses or position fixes.
    pub ate_m: Option<f64>,
    /// Fraction of true-landmark observations whose chosen landmark (in the
    /// best particle's history) maps to their true landmark under the
    /// majority mapping from estimated to true ids; where known.
    pub association_accuracy: Option<f64>,
    /// The steps after which every particle's weight was zero (the filter
    /// carried on from uniform weights), in order.
    #[serde(default)]
    pub weight_collapses: Vec<WeightCollapse>,
}

/// Resets `filter` to `stream` and runs every step, calling
/// `progress(done, total)` after each one.
pub fn run(
    filter: &mut FastSlam,
    stream: &Stream,
    mut progress: impl FnMut(usize, usize),
) -> Result<RunSummary, EstimatorError> {
    filter.reset(stream).map_err(|e| EstimatorError {
        estimator: filter.name().to_string(),
        step: 0,
        message: e.to_string(),
    })?;
    let total = stream.steps.len();
    let start = Instant::now();
    for (k, step) in stream.steps.iter().enumerate() {
        filter.step(step)?;
        progress(k + 1, total);
    }
    let time_s = start.elapsed().as_secs_f64();
    let best = filter.best();
    let neff = filter.neff_history();
    let (ate_m, association_accuracy) = match &stream.truth {
        Some(truth) => {
            let times: Vec<f64> = std::iter::once(stream.initial_time)
                .chain(stream.steps.iter().map(|s| s.time))
                .collect();
            let chosen = best.path().associations();
            (
                trajectory_error(&best.path().poses(), &times, truth),
                association_accuracy(&chosen, &truth.associations),
            )
        }
        None => (None, None),
    };
    Ok(RunSummary {
        steps: total,
        particles: filter.particles().len(),
        landmarks: best.map().len(),
        time_s,
        steps_per_s: if time_s > 0.0 {
            total as f64 / time_s
        } else {
            f64::INFINITY
        },
        resamples: filter.resamples(),
        neff_min: neff.iter().copied().fold(f64::INFINITY, f64::min),
        neff_mean: neff.iter().sum::<f64>() / neff.len().max(1) as f64,
        ate_m,
        association_accuracy,
        weight_collapses: filter.weight_collapses().to_vec(),
    })
}

/// ATE of a path against ground truth: true poses where given (index-aligned
/// with the path), otherwise position fixes matched to the path pose nearest
/// in time (`times[k]` is the time of `path[k]`).
pub fn trajectory_error(path: &[Se2], times: &[f64], truth: &GroundTruth) -> Option<f64> {
    let mut pairs: Vec<(Vector2<f64>, Vector2<f64>)> = path
        .iter()
        .zip(&truth.poses)
        .filter_map(|(e, t)| t.map(|t| (e.translation, t.translation)))
        .collect();
    if pairs.is_empty() && !times.is_empty() {
        pairs = truth
            .positions
            .iter()
            .filter_map(|(t, p)| {
                nearest_in_time(times, *t)
                    .and_then(|k| path.get(k))
                    .map(|e| (e.translation, *p))
            })
            .collect();
    }
    aligned_rms(&pairs)
}

fn nearest_in_time(times: &[f64], t: f64) -> Option<usize> {
    let after = times.partition_point(|&s| s < t);
    [after.checked_sub(1), (after < times.len()).then_some(after)]
        .into_iter()
        .flatten()
        .min_by(|&a, &b| (times[a] - t).abs().total_cmp(&(times[b] - t).abs()))
}

/// The rigid planar motion `(R, t)` minimising `sum |R e + t - g|^2` over
/// `(e, g)` pairs (Kabsch in 2D); `None` without pairs.
pub fn rigid_alignment(
    pairs: &[(Vector2<f64>, Vector2<f64>)],
) -> Option<(Rotation2<f64>, Vector2<f64>)> {
    if pairs.is_empty() {
        return None;
    }
    let n = pairs.len() as f64;
    let mean_e = pairs.iter().map(|(e, _)| e).sum::<Vector2<f64>>() / n;
    let mean_g = pairs.iter().map(|(_, g)| g).sum::<Vector2<f64>>() / n;
    let (mut dot, mut cross) = (0.0, 0.0);
    for (e, g) in pairs {
        let (a, b) = (e - mean_e, g - mean_g);
        dot += a.dot(&b);
        cross += a.x * b.y - a.y * b.x;
    }
    let rotation = Rotation2::new(cross.atan2(dot));
    Some((rotation, mean_g - rotation * mean_e))
}

/// RMS of `|R e + t - g|` over `(e, g)` pairs after [`rigid_alignment`];
/// `None` without pairs.
pub fn aligned_rms(pairs: &[(Vector2<f64>, Vector2<f64>)]) -> Option<f64> {
    let (rotation, shift) = rigid_alignment(pairs)?;
    let sum_sq: f64 = pairs
        .iter()
        .map(|(e, g)| (rotation * e + shift - g).norm_squared())
        .sum();
    Some((sum_sq / pairs.len() as f64).sqrt())
}

/// Association accuracy: over the observations of a true landmark (clutter
/// excluded), the fraction whose chosen estimated id maps to it, each
/// estimated id being mapped to the true id it was most often chosen for.
/// `chosen[k]` and `truth[k]` are the observations of step `k + 1`. `None`
/// if there is no observation of a true landmark, or the shapes differ.
pub fn association_accuracy(
    chosen: &[Vec<Option<u64>>],
    truth: &[Vec<Option<u64>>],
) -> Option<f64> {
    if chosen.len() != truth.len() || chosen.iter().zip(truth).any(|(c, t)| c.len() != t.len()) {
        return None;
    }
    let pairs: Vec<(Option<u64>, u64)> = chosen
        .iter()
        .flatten()
        .zip(truth.iter().flatten())
        .filter_map(|(c, t)| t.map(|t| (*c, t)))
        .collect();
    if pairs.is_empty() {
        return None;
    }
    let mut votes: BTreeMap<u64, BTreeMap<u64, usize>> = BTreeMap::new();
    for (c, t) in &pairs {
        if let Some(c) = c {
            *votes.entry(*c).or_default().entry(*t).or_default() += 1;
        }
    }
    let majority: BTreeMap<u64, u64> = votes
        .into_iter()
        .filter_map(|(c, counts)| {
            let best = counts
                .into_iter()
                .max_by(|a, b| a.1.cmp(&b.1).then(b.0.cmp(&a.0)))?;
            Some((c, best.0))
        })
        .collect();
    let correct = pairs
        .iter()
        .filter(|(c, t)| c.and_then(|c| majority.get(&c)) == Some(t))
        .count();
    Some(correct as f64 / pairs.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alignment_removes_a_rigid_motion_exactly() {
        let truth = [
            Vector2::new(0.0, 0.0),
            Vector2::new(3.0, 0.0),
            Vector2::new(3.0, 4.0),
            Vector2::new(-1.0, 2.0),
        ];
        let rotation = Rotation2::new(0.7);
        let shift = Vector2::new(5.0, -2.0);
        let pairs: Vec<_> = truth.iter().map(|g| (rotation * g + shift, *g)).collect();
        assert!(aligned_rms(&pairs).is_some_and(|e| e < 1e-12));
        let mut noisy = pairs.clone();
        noisy[0].0 += Vector2::new(1.0, 0.0);
        let e = aligned_rms(&noisy).unwrap_or(f64::NAN);
        assert!(e > 0.1 && e < 1.0, "{e}");
    }

    #[test]
    fn association_accuracy_uses_the_majority_mapping() {
        // Estimated 10 is mostly true 1; estimated 11 is true 2; one error
        // (10 chosen for true 2) and one rejected observation of true 1.
        let chosen = vec![
            vec![Some(10), Some(11)],
            vec![Some(10), Some(10)],
            vec![None, Some(11), Some(10)],
        ];
        let truth = vec![
            vec![Some(1), Some(2)],
            vec![Some(1), Some(2)],
            vec![Some(1), Some(2), None],
        ];
        let accuracy = association_accuracy(&chosen, &truth);
        assert_eq!(accuracy, Some(4.0 / 6.0));
        assert_eq!(association_accuracy(&chosen[..1], &truth), None);
    }
}

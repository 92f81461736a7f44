//! Finding the step at which a stream closes its first loop.

use diptych_core::Stream;
use std::collections::BTreeMap;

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

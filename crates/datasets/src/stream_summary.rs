//! Counts describing a step stream (what `diptych info` prints for one).

use diptych_core::stream::Stream;
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};

/// Counts describing a step stream, in the same terms as
/// [`diptych_core::graph_ops::GraphSummary`] where they apply.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StreamSummary {
    /// Name of the format it was read from.
    pub format: String,
    /// Poses: one per step plus the initial pose.
    pub poses: usize,
    /// Landmarks: the true ones where ground truth has them, else the
    /// distinct known landmark ids of the observations.
    pub landmarks: usize,
    /// Measurements: one motion link per step and every observation.
    pub factors: usize,
    /// `motion` and `observation` counts.
    pub factors_by_type: BTreeMap<String, usize>,
    /// A stream has no pose-pose measurements between non-consecutive poses.
    pub loop_closures: usize,
    /// A stream's motion links chain every pose: one component.
    pub components: usize,
    /// Whether ground truth (poses, landmarks or position fixes) is present.
    pub ground_truth: bool,
    /// Steps.
    pub steps: usize,
    /// Landmark observations.
    pub observations: usize,
    /// Control inputs over all steps.
    pub controls: usize,
    /// Observations that carry a known landmark id.
    pub known_associations: usize,
    /// Time from the initial pose to the last step, s.
    pub duration_s: f64,
    /// Position fixes (GPS) in the ground truth.
    pub position_fixes: usize,
}

/// Summarises a stream read in `format`.
pub fn summarise_stream(stream: &Stream, format: &str) -> StreamSummary {
    let observations: usize = stream.steps.iter().map(|s| s.observations.len()).sum();
    let known_ids: BTreeSet<u64> = stream
        .steps
        .iter()
        .flat_map(|s| s.observations.iter().filter_map(|o| o.landmark))
        .collect();
    let known_associations = stream
        .steps
        .iter()
        .flat_map(|s| &s.observations)
        .filter(|o| o.landmark.is_some())
        .count();
    let truth = stream.truth.as_ref();
    let true_landmarks = truth.map_or(0, |t| t.landmarks.len());
    let ground_truth = truth.is_some_and(|t| {
        t.poses.iter().any(Option::is_some) || !t.landmarks.is_empty() || !t.positions.is_empty()
    });
    let steps = stream.steps.len();
    let factors_by_type = BTreeMap::from([
        ("motion".to_string(), steps),
        ("observation".to_string(), observations),
    ]);
    StreamSummary {
        format: format.to_string(),
        poses: steps + 1,
        landmarks: if true_landmarks > 0 {
            true_landmarks
        } else {
            known_ids.len()
        },
        factors: steps + observations,
        factors_by_type,
        loop_closures: 0,
        components: 1,
        ground_truth,
        steps,
        observations,
        controls: stream.steps.iter().map(|s| s.controls.len()).sum(),
        known_associations,
        duration_s: stream
            .steps
            .last()
            .map_or(0.0, |s| s.time - stream.initial_time),
        position_fixes: truth.map_or(0, |t| t.positions.len()),
    }
}

//! The qualitative claims of `papers/negative-evidence/`, on reduced runs:
//! negative evidence removes most clutter landmarks while keeping the true
//! ones, and on MRCLAM (a camera that detects a landmark in view on a
//! quarter to a half of its frames) it no longer deletes real landmarks.

use diptych::core::Association;
use diptych::core::{OnlineEstimator, Stream};
use diptych::datasets::simulator::{SimConfig, simulate};
use diptych::datasets::stream_embedded::embedded_stream;
use diptych::eval::{AlignmentMode, ate_se2, map_error, pair_with_truth};
use diptych::fastslam::{FastSlam, FastSlamConfig, FastSlamVersion, run};
use std::collections::BTreeMap;

/// Matched and spurious landmarks of the best particle (one-to-one
/// assignment gated at 3 m after aligning the path to the true poses, as
/// the reproduction scores them) and the ATE.
fn scored(stream: &Stream, config: FastSlamConfig) -> (usize, usize, f64) {
    let mut filter = FastSlam::from_stream(config, stream).expect("valid config");
    run(&mut filter, stream, |_, _| {}).expect("stream runs");
    let estimate = filter.estimate();
    let truth = stream.truth.as_ref().expect("simulated truth");
    let (estimated, true_poses) =
        pair_with_truth(&estimate.trajectory, &truth.poses).expect("poses");
    let ate = ate_se2(&estimated, &true_poses, AlignmentMode::Rigid).expect("ate");
    let seen: BTreeMap<_, _> = truth
        .landmarks
        .iter()
        .filter(|(id, _)| {
            truth
                .associations
                .iter()
                .flatten()
                .any(|a| *a == Some(**id))
        })
        .map(|(&id, &p)| (id, p))
        .collect();
    let map = map_error(&estimate.landmarks, &seen, 3.0, Some(&ate.alignment)).expect("map");
    (map.matches.len(), map.spurious, ate.rmse)
}

#[test]
fn negative_evidence_removes_clutter_and_keeps_true_landmarks() {
    for seed in [1, 2] {
        let stream = simulate(&SimConfig {
            seed,
            clutter_rate: 1.0,
            ..SimConfig::default()
        })
        .expect("valid simulation");
        let config = FastSlamConfig {
            particles: 30,
            seed,
            ..FastSlamConfig::default()
        };
        let (matched_without, spurious_without, _) = scored(&stream, config);
        let (matched_with, spurious_with, _) = scored(
            &stream,
            FastSlamConfig {
                negative_evidence: true,
                ..config
            },
        );
        assert!(
            spurious_without >= 20,
            "seed {seed}: clutter must leave landmarks, {spurious_without}"
        );
        // The paper's mechanism: most clutter landmarks go.
        assert!(
            (spurious_with as f64) <= 0.5 * spurious_without as f64,
            "seed {seed}: spurious {spurious_with} with, {spurious_without} without"
        );
        assert!(
            matched_with as f64 >= 0.9 * matched_without as f64,
            "seed {seed}: matched {matched_with} with, {matched_without} without"
        );
    }
}

#[test]
fn negative_evidence_keeps_the_mrclam_landmarks() {
    let stream = embedded_stream("mrclam7-r1")
        .expect("embedded MRCLAM dataset 7")
        .expect("reads");
    let config = FastSlamConfig {
        version: FastSlamVersion::V2,
        particles: 20,
        association: Association::known(),
        ..FastSlamConfig::default()
    };
    let landmarks_and_ate = |negative_evidence| {
        let mut filter = FastSlam::from_stream(
            FastSlamConfig {
                negative_evidence,
                ..config
            },
            &stream,
        )
        .expect("valid config");
        let summary = run(&mut filter, &stream, |_, _| {}).expect("stream runs");
        (summary.landmarks, summary.ate_m.expect("Vicon truth"))
    };
    let (without, ate_without) = landmarks_and_ate(false);
    let (with, ate_with) = landmarks_and_ate(true);
    assert_eq!(without, 15);
    // Counting every unseen landmark in view as missed at the 8.5 m range
    // with a miss of -0.5 left 10 of the 15 (ATE 1.6 m against 0.48 m).
    assert!(with >= 14, "{with} of 15 landmarks kept");
    assert!(
        ate_with <= ate_without + 0.3,
        "ATE {ate_with} m with, {ate_without} m without"
    );
}

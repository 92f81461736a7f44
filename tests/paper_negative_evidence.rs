//! The qualitative claims of `papers/negative-evidence/`, on reduced runs:
//! negative evidence removes most clutter landmarks while keeping the true
//! ones, and on MRCLAM (a camera that detects a landmark in view on a
//! quarter to a half of its frames) it no longer deletes real landmarks.

use diptych::core::Association;
use diptych::core::{OnlineEstimator, Stream};
use diptych::datasets::simulator::{SimConfig, simulate};
use diptych::datasets::stream_embedded::embedded_stream;
use diptych::eval::{ScoreSettings, score_online};
use diptych::fastslam::{FastSlam, FastSlamConfig, FastSlamVersion};

/// A filter of `config` run over every step of `stream`.
fn run(stream: &Stream, config: FastSlamConfig) -> FastSlam {
    let mut filter = FastSlam::from_stream(config, stream).expect("valid config");
    for step in &stream.steps {
        filter.step(step).expect("stream runs");
    }
    filter
}

/// Matched and spurious landmarks of the best particle (one-to-one
/// assignment gated at 3 m after aligning the path to the true poses, as
/// the reproduction scores them) and the ATE.
fn scored(stream: &Stream, config: FastSlamConfig) -> (usize, usize, f64) {
    let filter = run(stream, config);
    let scores = score_online(stream, &filter, &ScoreSettings::default()).expect("scores");
    let map = scores.map.expect("simulated landmarks");
    let ate = scores.ate.expect("simulated poses");
    (map.matched, map.spurious, ate.rmse)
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
        let filter = run(
            &stream,
            FastSlamConfig {
                negative_evidence,
                ..config
            },
        );
        let scores = score_online(&stream, &filter, &ScoreSettings::default()).expect("scores");
        let ate = scores.ate.expect("Vicon truth").rmse;
        (filter.best().map().len(), ate)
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

//! FastSLAM 2.0 under maximum-likelihood association with vague odometry.
//! Deciding the association at the predicted pose with the pose-marginal
//! likelihood (the pose covariance inside the innovation covariance) made
//! re-observed landmarks look unlikely once the odometry was vague, so 2.0
//! mapped them again; Probabilistic Robotics table 13.3 scores each
//! candidate at a pose drawn from its own proposal.

use diptych::core::{Association, OnlineEstimator};
use diptych::datasets::simulator::{ControlKind, SimConfig, simulate};
use diptych::eval::{ScoreSettings, score_online};
use diptych::fastslam::{FastSlam, FastSlamConfig, FastSlamVersion};

/// Spurious landmarks and ATE (m) of `version` on `sim:loop` with odometry
/// increments whose noise is `scale` times the simulator's nominal, applied
/// and declared alike; maximum-likelihood association, 30 particles.
fn run(version: FastSlamVersion, scale: f64, seed: u64) -> (usize, f64) {
    let nominal = SimConfig::default();
    let stream = simulate(&SimConfig {
        seed,
        control: ControlKind::Odometry,
        odometry_sigmas: nominal.odometry_sigmas.map(|s| s * scale),
        clutter_rate: 0.0,
        ..nominal
    })
    .expect("valid simulation");
    let config = FastSlamConfig {
        version,
        particles: 30,
        association: Association::maximum_likelihood(),
        seed,
        ..FastSlamConfig::default()
    };
    let mut filter = FastSlam::from_stream(config, &stream).expect("valid config");
    for step in &stream.steps {
        filter.step(step).expect("stream runs");
    }
    let scores = score_online(&stream, &filter, &ScoreSettings::default()).expect("scores");
    let map = scores.map.expect("simulated landmarks");
    (map.spurious, scores.ate.expect("simulated poses").rmse)
}

#[test]
fn fastslam2_scores_each_candidate_at_its_own_proposal_under_vague_odometry() {
    // Six times the nominal odometry noise, eight seeds. With the
    // association decided at the predicted pose, 2.0 averaged 9.2 spurious
    // landmarks and 1.95 m ATE here; table 13.3 gives 6.6 and 1.49 m
    // (FastSLAM 1.0: 19.5 and 2.35 m).
    let seeds = 1..=8u64;
    let runs: Vec<(usize, f64)> = seeds
        .map(|seed| run(FastSlamVersion::V2, 6.0, seed))
        .collect();
    let n = runs.len() as f64;
    let spurious = runs.iter().map(|r| r.0 as f64).sum::<f64>() / n;
    let ate = runs.iter().map(|r| r.1).sum::<f64>() / n;
    assert!(
        spurious < 8.0,
        "mean spurious landmarks {spurious} ({runs:?})"
    );
    assert!(ate < 1.7, "mean ATE {ate} m ({runs:?})");
}

//! FastSLAM's accuracy on simulated worlds with ground truth, scored by
//! this crate's metrics ([`score_online`]) as `diptych compare` and
//! `diptych fastslam` score it.

use diptych_core::{Association, Exclusion, OnlineEstimator, Stream};
use diptych_datasets::simulator::{LandmarkField, Route, SimConfig, SimWorld, simulate};
use diptych_eval::{
    AlignmentMode, EstimateScore, ScoreSettings, ate_se2, pair_with_truth, score_online,
};
use diptych_fastslam::{FastSlam, FastSlamConfig, FastSlamVersion, LogOddsConfig};
use nalgebra::Vector2;

/// A filter of `config` run over every step of `stream`, and its scores.
fn run_config(stream: &Stream, config: FastSlamConfig) -> (FastSlam, EstimateScore) {
    let mut filter = FastSlam::from_stream(config, stream).expect("valid config");
    for step in &stream.steps {
        filter.step(step).expect("stream runs");
    }
    let scores = score_online(stream, &filter, &ScoreSettings::default()).expect("scores");
    (filter, scores)
}

fn ate(scores: &EstimateScore) -> f64 {
    scores.ate.expect("ground truth").rmse
}

/// The `loop` world with a quarter of the default motion noise variance and
/// half the measurement noise standard deviations, no clutter.
fn low_noise_loop(seed: u64) -> Stream {
    let mut sim = SimConfig {
        seed,
        clutter_rate: 0.0,
        ..SimConfig::default()
    };
    sim.alphas = sim.alphas.map(|a| a / 4.0);
    sim.sensor.covariance /= 4.0;
    simulate(&sim).expect("valid simulation")
}

fn known(version: FastSlamVersion, particles: usize) -> FastSlamConfig {
    FastSlamConfig {
        version,
        particles,
        association: Association::known(),
        ..FastSlamConfig::default()
    }
}

/// ATE bound of the known-association, low-noise loop (m).
const LOW_NOISE_ATE: f64 = 0.6;

#[test]
fn fastslam2_with_one_particle_tracks_a_low_noise_loop() {
    let stream = low_noise_loop(1);
    let (_, scores) = run_config(&stream, known(FastSlamVersion::V2, 1));
    let ate = ate(&scores);
    assert!(ate < LOW_NOISE_ATE, "FastSLAM 2.0, 1 particle: ATE {ate}");
    assert_eq!(scores.association_accuracy, Some(1.0));
}

#[test]
fn fastslam1_needs_more_particles_for_the_same_bound() {
    let stream = low_noise_loop(1);
    let (_, one) = run_config(&stream, known(FastSlamVersion::V1, 1));
    let (_, many) = run_config(&stream, known(FastSlamVersion::V1, 40));
    let (ate_one, ate_many) = (ate(&one), ate(&many));
    assert!(
        ate_one > LOW_NOISE_ATE,
        "FastSLAM 1.0, 1 particle: ATE {ate_one}"
    );
    assert!(
        ate_many < LOW_NOISE_ATE,
        "FastSLAM 1.0, 40 particles: ATE {ate_many}"
    );
}

/// One lap of a figure eight of 8 m circles with 16 pairs of landmarks
/// 0.8 m apart, stepping at 1 Hz.
fn close_pairs_world() -> Stream {
    let sim = SimConfig {
        seed: 3,
        world: SimWorld {
            name: "pairs".into(),
            route: Route::FigureEight {
                radius: 8.0,
                laps: 1,
            },
            landmarks: LandmarkField::ClosePairs {
                pairs: 16,
                separation: 0.8,
            },
            margin: 6.0,
        },
        dt: 1.0,
        clutter_rate: 0.0,
        ..SimConfig::default()
    };
    simulate(&sim).expect("valid simulation")
}

#[test]
fn unknown_association_resolves_close_landmark_pairs() {
    let stream = close_pairs_world();
    let config = FastSlamConfig {
        particles: 100,
        association: Association::maximum_likelihood().with_exclusion(Exclusion::Optimal),
        ..FastSlamConfig::default()
    };
    let (_, scores) = run_config(&stream, config);
    let accuracy = scores.association_accuracy.expect("truth");
    let ate = ate(&scores);
    assert!(accuracy >= 0.95, "association accuracy {accuracy}");
    assert!(ate < 0.5, "ATE {ate}");
}

/// Landmarks of the best particle farther than 1 m from every true one, and
/// true landmarks seen at least 3 times with no estimate within 1 m.
fn spurious_and_lost(stream: &Stream, filter: &FastSlam) -> (usize, usize) {
    let truth = stream.truth.as_ref().expect("truth");
    let estimate = filter.estimate();
    // Compare maps in the frame that best aligns the path with the truth.
    let (estimated, true_poses) =
        pair_with_truth(&estimate.trajectory, &truth.poses).expect("poses");
    let alignment = ate_se2(&estimated, &true_poses, AlignmentMode::Rigid)
        .expect("poses")
        .alignment;
    let near = |a: &Vector2<f64>, b: &Vector2<f64>| (alignment.apply(a) - b).norm() < 1.0;
    let spurious = estimate
        .landmarks
        .iter()
        .filter(|(_, e)| !truth.landmarks.values().any(|t| near(e, t)))
        .count();
    let lost = truth
        .landmarks
        .iter()
        .filter(|(id, _)| {
            let sightings = truth
                .associations
                .iter()
                .flatten()
                .filter(|a| **a == Some(**id))
                .count();
            sightings >= 3
        })
        .filter(|(_, t)| !estimate.landmarks.iter().any(|(_, e)| near(e, t)))
        .count();
    (spurious, lost)
}

#[test]
fn negative_evidence_removes_clutter_landmarks() {
    let sim = SimConfig {
        seed: 5,
        clutter_rate: 1.0,
        dt: 1.0,
        ..SimConfig::default()
    };
    let stream = simulate(&sim).expect("valid simulation");
    let base = FastSlamConfig {
        particles: 20,
        association: Association::maximum_likelihood().with_exclusion(Exclusion::Greedy),
        ..FastSlamConfig::default()
    };
    let (without, _) = run_config(&stream, base);
    let (with, _) = run_config(
        &stream,
        FastSlamConfig {
            negative_evidence: true,
            log_odds: LogOddsConfig {
                miss: -0.25,
                ..LogOddsConfig::default()
            },
            ..base
        },
    );
    let (spurious_without, lost_without) = spurious_and_lost(&stream, &without);
    let (spurious_with, lost_with) = spurious_and_lost(&stream, &with);
    assert!(
        spurious_without >= 10,
        "the clutter must leave landmarks: {spurious_without}"
    );
    assert!(
        (spurious_with as f64) <= 0.7 * spurious_without as f64,
        "spurious landmarks: {spurious_with} with vs {spurious_without} without"
    );
    assert!(
        lost_with <= lost_without + 3,
        "true landmarks lost: {lost_with} with vs {lost_without} without"
    );
}

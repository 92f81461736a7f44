//! The qualitative claim of `papers/fastslam2-vs-1/`, on a reduced run:
//! with very few particles FastSLAM 2.0 is far more accurate than 1.0, and
//! 2.0 with one particle is about as accurate as 1.0 with many.

use diptych::core::{Association, OnlineEstimator};
use diptych::datasets::simulator::{SimConfig, simulate};
use diptych::eval::{ScoreSettings, score_online};
use diptych::fastslam::{FastSlam, FastSlamConfig, FastSlamVersion};

/// Mean ATE (m) over seeds 1 to 4 on `sim:loop`, known association.
fn mean_ate(version: FastSlamVersion, particles: usize) -> f64 {
    let seeds = 1..=4u64;
    let total: f64 = seeds
        .clone()
        .map(|seed| {
            let stream = simulate(&SimConfig {
                seed,
                clutter_rate: 0.0,
                ..SimConfig::default()
            })
            .expect("valid simulation");
            let config = FastSlamConfig {
                version,
                particles,
                association: Association::known(),
                seed,
                ..FastSlamConfig::default()
            };
            let mut filter = FastSlam::from_stream(config, &stream).expect("valid config");
            for step in &stream.steps {
                filter.step(step).expect("stream runs");
            }
            let scores = score_online(&stream, &filter, &ScoreSettings::default()).expect("scores");
            scores.ate.expect("simulated truth").rmse
        })
        .sum();
    total / seeds.count() as f64
}

#[test]
fn fastslam2_needs_far_fewer_particles_than_fastslam1() {
    let v1_one = mean_ate(FastSlamVersion::V1, 1);
    let v2_one = mean_ate(FastSlamVersion::V2, 1);
    let v1_thirty = mean_ate(FastSlamVersion::V1, 30);
    // Published (20 runs): 3.57 m against 0.81 m with one particle, and
    // 0.79 m for 1.0 with 30 particles.
    assert!(
        v2_one < 0.5 * v1_one,
        "one particle: 2.0 {v2_one} m, 1.0 {v1_one} m"
    );
    assert!(
        v2_one < 1.5 * v1_thirty,
        "2.0 with one particle {v2_one} m, 1.0 with 30 {v1_thirty} m"
    );
}

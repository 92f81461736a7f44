//! Grid FastSLAM on the simulated corridor loop (58 m round a block, odometry
//! noise three times the declared one), scored by the relations metric
//! against relations built from the true poses: the improved proposal
//! closes the loop, beats the motion proposal at the same particle count
//! and raw odometry; scan-matched odometry beats raw odometry.

mod corridor;

use corridor::{corridor, loop_relations_error as relations_error};
use diptych_core::{OnlineEstimator, Stream};
use diptych_fastslam::{GridFastSlam, GridFastSlamConfig, Proposal};
use diptych_geometry::Se2;

fn run(stream: &Stream, proposal: Proposal, particles: usize, seed: u64) -> Vec<Se2> {
    let config = GridFastSlamConfig {
        particles,
        proposal,
        seed,
        ..GridFastSlamConfig::default()
    };
    let mut filter = GridFastSlam::new(config).expect("valid config");
    filter.reset(stream).expect("laser stream");
    for step in &stream.steps {
        filter.step(step).expect("step");
    }
    filter.estimate().trajectory
}

#[test]
fn the_improved_proposal_closes_the_loop_and_beats_motion_and_odometry() {
    let stream = corridor(3, 3.0);
    let raw = relations_error(&stream, &stream.dead_reckoning());
    let improved = relations_error(&stream, &run(&stream, Proposal::Improved, 30, 1));
    let motion = relations_error(&stream, &run(&stream, Proposal::Motion, 30, 1));
    assert!(improved < 0.15, "improved {improved} m (odometry {raw} m)");
    assert!(
        improved < 0.5 * raw,
        "improved {improved} m, odometry {raw} m"
    );
    assert!(
        improved < motion,
        "improved {improved} m, motion {motion} m"
    );
}

#[test]
fn scan_matched_odometry_beats_raw_odometry() {
    let stream = corridor(4, 3.0);
    let raw = relations_error(&stream, &stream.dead_reckoning());
    let scan_odometry = relations_error(&stream, &run(&stream, Proposal::ScanOdometry, 30, 2));
    assert!(
        scan_odometry < raw,
        "scan odometry {scan_odometry} m, odometry {raw} m"
    );
}

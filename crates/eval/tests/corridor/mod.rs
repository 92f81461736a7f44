//! The simulated corridor loop (58 m round a block) and its loop-closure
//! score, shared by the laser estimators' tests.

use diptych_core::Stream;
use diptych_datasets::laser_simulator::{
    LaserSimConfig, LaserWorld, simulate_laser, truth_relations,
};
use diptych_datasets::relations::Relation;
use diptych_eval::{pose_times, relations_score};
use diptych_geometry::Se2;

/// The corridor loop with odometry noise `noise_scale` times the declared.
pub fn corridor(seed: u64, noise_scale: f64) -> Stream {
    let config = LaserSimConfig {
        seed,
        noise_scale,
        ..LaserSimConfig::default()
    };
    simulate_laser(&LaserWorld::corridor_loop(), &config).expect("simulates")
}

/// The simulator's exact relations that span at least 60 s (the revisits
/// within 1 m: the loop closure).
pub fn loop_relations(stream: &Stream) -> Vec<Relation> {
    let mut relations = truth_relations(stream, 60.0, 1.0);
    relations.retain(|r| r.t2 - r.t1 >= 60.0);
    assert!(relations.len() > 20, "{} loop relations", relations.len());
    relations
}

/// Mean absolute translational relations error (m) of `trajectory` over
/// [`loop_relations`].
pub fn loop_relations_error(stream: &Stream, trajectory: &[Se2]) -> f64 {
    relations_score(&pose_times(stream), trajectory, &loop_relations(stream))
        .expect("scores")
        .abs_translation_m
        .mean
}

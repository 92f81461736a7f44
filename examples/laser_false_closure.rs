//! Laser pose-graph SLAM closing a loop: the simulated corridor loop (a
//! 1.5 m corridor 58 m round a block, odometry noise three times what the
//! stream's motion model declares), through the laser pose graph (local
//! SLAM against submaps, loop closures found by branch and bound, iSAM2
//! online, a final Levenberg-Marquardt solve), searching for closures from
//! every third node.
//!
//! Halfway round, a false closure is added by hand, saying that two nodes
//! some 25 m apart along the route are 0.5 m apart; the robust kernel (DCS) gives
//! it no weight and the graph retracts it, while the closures the search
//! finds on the way back to the start stay. The example prints the
//! closures (accepted by the search, rejected by it, retracted by the back
//! end, with their kernel weights at the end) and the error against ground
//! truth before loop closure (scan-matching odometry alone, the front
//! end's poses) and after it (the final solution): the mean translational
//! error of the relations between revisits (poses at least 60 s apart and
//! within 1 m: the loop) and the ATE over the whole trajectory.
//!
//! Run with `cargo run --release --example laser_false_closure` (a few
//! seconds).

use diptych::core::{OnlineEstimator, Stream};
use diptych::datasets::laser_simulator::{LaserSimConfig, LaserWorld, simulate_laser};
use diptych::datasets::laser_source::{SIM_LOOP_GAP, SIM_LOOP_RADIUS};
use diptych::datasets::relations::Relation;
use diptych::eval::{ScoreSettings, pose_times, relations_score, score_estimate};
use diptych::geometry::Se2;
use diptych::laser::RelativeConstraint;
use diptych::laser_graph::{ClosureOrigin, LaserPoseGraph, LaserPoseGraphConfig};
use nalgebra::{Matrix3, Vector3};
use std::time::Instant;

type Error = Box<dyn std::error::Error>;

/// The simulator's exact relations between revisits: pose pairs at least
/// `SIM_LOOP_GAP` s apart whose true positions are within
/// `SIM_LOOP_RADIUS` m.
fn loop_relations(stream: &Stream) -> Vec<Relation> {
    let mut relations =
        diptych::datasets::laser_simulator::truth_relations(stream, SIM_LOOP_GAP, SIM_LOOP_RADIUS);
    relations.retain(|r| r.t2 - r.t1 >= SIM_LOOP_GAP);
    relations
}

/// Mean translational error over the loop relations (m) and ATE RMSE (m)
/// of `trajectory` (pose 0 first, one pose per step after it).
fn errors(stream: &Stream, trajectory: &[Se2]) -> Result<(f64, f64), Error> {
    let relations = relations_score(&pose_times(stream), trajectory, &loop_relations(stream))?;
    let ate = score_estimate(stream, trajectory, &[], None, &ScoreSettings::default())?
        .ate
        .ok_or("the simulated stream has true poses")?
        .rmse;
    Ok((relations.abs_translation_m.mean, ate))
}

/// Runs the pose graph over `stream`, adding the false closure halfway;
/// prints its closures and errors.
fn run(stream: &Stream) -> Result<(), Error> {
    let start = Instant::now();
    // The closure search is most of the time; searching from every third
    // node still finds the loop.
    let config = LaserPoseGraphConfig {
        closure_every: 3,
        ..LaserPoseGraphConfig::default()
    };
    let mut graph = LaserPoseGraph::new(config)?;
    graph.reset(stream)?;
    let half = stream.steps.len() / 2;
    for (k, step) in stream.steps.iter().enumerate() {
        if k == half {
            // Node n/4 and the newest node, some 25 m apart along the
            // route, said to be 0.5 m apart with sigmas of 5 cm, 5 cm and 0.02 rad.
            let n = graph.counts().nodes;
            let constraint = RelativeConstraint {
                measured: Se2::new(0.5, 0.0, 0.0),
                covariance: Matrix3::from_diagonal(&Vector3::new(
                    0.05f64.powi(2),
                    0.05f64.powi(2),
                    0.02f64.powi(2),
                )),
            };
            graph.add_closure(n / 4, n - 1, constraint)?;
        }
        graph.step(step)?;
    }
    graph.finish()?;
    let seconds = start.elapsed().as_secs_f64();
    let counts = graph.counts();
    let times = graph.times();
    println!(
        "{} nodes, {} submaps, {} searches: {} closures accepted and {} rejected by the search, \
         1 added by hand; {} retracted, {} down-weighted",
        counts.nodes,
        counts.submaps,
        counts.searches,
        counts.closures_accepted,
        counts.closures_rejected,
        counts.closures_retracted,
        counts.closures_downweighted,
    );
    println!(
        "{seconds:.1} s: closure search {:.1} s, iSAM2 {:.1} s, final batch {:.2} s",
        times.search_s, times.isam2_s, times.batch_s
    );
    for c in graph.closures() {
        let origin = match c.origin {
            ClosureOrigin::Search {
                submap,
                mean_log_likelihood,
            } => format!("submap {submap}, score {mean_log_likelihood:.2}"),
            ClosureOrigin::Manual => "by hand".to_string(),
        };
        println!(
            "  node {:3} to anchor {:3} ({origin}): weight {:.2e}{}",
            c.node,
            c.anchor,
            c.weight,
            if c.retracted { ", retracted" } else { "" }
        );
    }
    let (loop_before, ate_before) = errors(stream, &graph.local_trajectory())?;
    let (loop_after, ate_after) = errors(stream, &graph.estimate().trajectory)?;
    println!(
        "  before closure (scan matching alone): loop relations {loop_before:.3} m, ATE {ate_before:.3} m"
    );
    println!(
        "  after closure (the pose graph):       loop relations {loop_after:.3} m, ATE {ate_after:.3} m"
    );
    Ok(())
}

fn main() -> Result<(), Error> {
    let config = LaserSimConfig {
        seed: 3,
        noise_scale: 3.0,
        ..LaserSimConfig::default()
    };
    let stream = simulate_laser(&LaserWorld::corridor_loop(), &config)?;
    println!(
        "{}: {} scans, {} loop relations",
        stream.name,
        stream.steps.len(),
        loop_relations(&stream).len()
    );
    run(&stream)
}

//! The Intel lab's loops closed twice, by filtering and by smoothing: the
//! embedded Intel Research Lab log (2691 s, 13631 scans) through grid
//! FastSLAM (30 particles, the improved proposal) and through the laser
//! pose graph (local SLAM against submaps, loop closures by branch and
//! bound within iSAM2's marginal window, iSAM2 online, a final batch
//! solve), beside raw odometry and scan matching alone, each scored by
//! Kümmerle et al.'s relations for the log.
//!
//! The example writes the comparison's report (default `out/intel`, or
//! the first argument): `report.html` with the table, the two maps side by
//! side, the pose graph with its loop-closure edges, grid FastSLAM's
//! particle paths around the pose graph's largest loop closure beside the
//! node's marginal ellipse, the relations error and time per scan of each
//! estimator and a step slider; the metrics as JSON and CSV, TUM
//! trajectories and the maps for ROS `map_server`. It prints the table
//! and the largest loop closure.
//!
//! The pose graph searches for closures at every fifth node (as
//! `diptych compare intel --closure-every 5`), which keeps it well above
//! real time. Run with `cargo run --release --example laser_loop_closure`
//! (about a minute on two cores; `diptych compare intel --closure-every 5
//! --report out/intel` does the same).

use diptych::datasets::laser_source::{LaserSourceOptions, open_laser};
use diptych::eval::{LaserCompareConfig, compare_laser, write_laser_report};
use diptych::fastslam::GridFastSlamConfig;
use diptych::laser_graph::LaserPoseGraphConfig;
use std::path::PathBuf;

type Error = Box<dyn std::error::Error>;

fn main() -> Result<(), Error> {
    let dir = std::env::args()
        .nth(1)
        .map_or_else(|| PathBuf::from("out/intel"), PathBuf::from);
    let log = open_laser("intel", &LaserSourceOptions::default())?;
    let defaults = LaserCompareConfig::default();
    // As `diptych compare intel --closure-every 5`: grid FastSLAM's seed
    // is the command's default, 1.
    let config = LaserCompareConfig {
        grid: GridFastSlamConfig {
            seed: 1,
            ..defaults.grid
        },
        graph: LaserPoseGraphConfig {
            closure_every: 5,
            ..defaults.graph
        },
    };
    eprintln!(
        "intel: {} scans, {} relations; grid FastSLAM ({} particles) and the pose graph",
        log.stream.steps.iter().filter(|s| s.scan.is_some()).count(),
        log.relations.as_ref().map_or(0, Vec::len),
        config.grid.particles
    );
    let result = compare_laser(&log.name, &log.stream, &config, log.relations.as_deref())?;
    write_laser_report(&result, &log.stream, &dir)?;
    println!("{}", result.summary_table().trim_end());
    if let Some(closure) = &result.largest_closure {
        println!(
            "largest loop closure: step {} (node {}), moving the node {:.3} m",
            closure.step, closure.node, closure.correction_m
        );
    }
    println!("report: {}", dir.join("report.html").display());
    Ok(())
}

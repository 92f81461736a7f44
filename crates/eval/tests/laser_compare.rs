//! The laser comparison on the simulated corridor loop (odometry noise three
//! times the declared one, as the pose graph's and grid FastSLAM's own tests
//! use): every estimator is there and scored, the pose graph's loop error is
//! below scan matching's, which is below raw odometry's, and the report is
//! written whole.

mod corridor;

use corridor::{corridor, loop_relations, loop_relations_error};
use diptych_datasets::simulator::{SimConfig, simulate};
use diptych_eval::{
    LaserCompareConfig, LaserComparison, LaserEstimator, compare_laser, write_laser_report,
};

#[test]
fn the_pose_graph_beats_scan_matching_beats_odometry_and_the_report_is_whole() {
    let stream = corridor(3, 3.0);
    let relations = loop_relations(&stream);
    let result = compare_laser(
        "sim:corridor-loop",
        &stream,
        &LaserCompareConfig::default(),
        Some(&relations),
    )
    .expect("compares");
    assert_eq!(
        result
            .entries
            .iter()
            .map(|e| e.estimator)
            .collect::<Vec<_>>(),
        LaserEstimator::ALL
    );
    assert_eq!(result.relations, Some(relations.len()));
    let error = |estimator| {
        let entry = result.entry(estimator).expect("entry");
        assert_eq!(
            entry.trajectory.len(),
            stream.steps.len() + 1,
            "{estimator}"
        );
        assert!(entry.ate.is_some(), "{estimator}: no ATE");
        assert!(entry.time_s >= 0.0 && entry.time_per_scan_s >= 0.0);
        let mean = entry
            .relations
            .as_ref()
            .expect("relations")
            .abs_translation_m
            .mean;
        // The same metric as every other laser test's.
        assert_eq!(mean, loop_relations_error(&stream, &entry.trajectory));
        mean
    };
    let odometry = error(LaserEstimator::Odometry);
    let scan_matching = error(LaserEstimator::ScanMatching);
    let grid = error(LaserEstimator::GridFastSlam);
    let online = error(LaserEstimator::PoseGraphOnline);
    let graph = error(LaserEstimator::PoseGraph);
    let all = format!(
        "odometry {odometry} m, scan matching {scan_matching} m, grid FastSLAM {grid} m, pose graph online {online} m, pose graph {graph} m"
    );
    // The bounds of the pose graph's and grid FastSLAM's own tests on this
    // drive.
    assert!(graph < 0.1, "{all}");
    assert!(graph < 0.5 * scan_matching, "{all}");
    assert!(scan_matching < odometry, "{all}");
    assert!(grid < 0.15, "{all}");
    assert!(grid < 0.5 * odometry, "{all}");
    // iSAM2 follows the closures online (the relinearisations after each).
    assert!(online < 0.5 * scan_matching, "{all}");

    // What the report draws beyond the trajectories.
    let closure = result.largest_closure.as_ref().expect("a loop closure");
    assert!(closure.correction_m > 0.0);
    assert_eq!(
        closure.graph_after.len(),
        result.graph_nodes.len().min(closure.graph_after.len())
    );
    assert!(
        closure.belief_before.covariance.is_some() && closure.belief_after.covariance.is_some()
    );
    let around = closure
        .particles
        .as_ref()
        .expect("particles around the closure");
    assert!(around[0].step < closure.step && around[1].step >= closure.step);
    for side in around {
        assert_eq!(side.paths.len(), result.config.grid.particles);
    }
    assert!(!result.closures.is_empty());
    assert_eq!(result.graph_frames.len(), result.particle_frames.len());
    assert!(result.graph_frames.len() >= 2);
    for (g, f) in result.graph_frames.iter().zip(&result.particle_frames) {
        assert_eq!(g.step, f.step);
        assert_eq!(f.particles.len(), result.config.grid.particles);
    }
    for estimator in [LaserEstimator::GridFastSlam, LaserEstimator::PoseGraph] {
        let times = &result.entry(estimator).expect("entry").step_time_s;
        assert_eq!(times.len(), stream.steps.len(), "{estimator}");
        assert!(times.iter().all(|t| *t >= 0.0));
    }

    let dir = std::env::temp_dir().join(format!("diptych-laser-report-{}", std::process::id()));
    write_laser_report(&result, &stream, &dir).expect("writes");
    let mut files: Vec<String> = ["metrics.json", "metrics.csv", "summary.txt", "report.html"]
        .map(String::from)
        .to_vec();
    files.extend(LaserEstimator::ALL.map(|e| format!("{e}.tum")));
    files.push("truth.tum".into());
    for map in ["grid-fastslam-map", "pose-graph-map"] {
        files.extend(["pgm", "yaml", "png"].map(|ext| format!("{map}.{ext}")));
    }
    for figure in [
        "trajectories",
        "pose_graph",
        "loop_closure",
        "relations",
        "time_per_scan",
    ] {
        files.extend(["svg", "png"].map(|ext| format!("{figure}.{ext}")));
    }
    for file in &files {
        let len = std::fs::metadata(dir.join(file)).map_or(0, |m| m.len());
        assert!(len > 0, "{file}: {len} bytes");
    }
    let mut written: Vec<String> = std::fs::read_dir(&dir)
        .expect("lists")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    written.sort();
    files.sort();
    assert_eq!(written, files);
    let html = std::fs::read_to_string(dir.join("report.html")).expect("reads");
    assert_eq!(html.matches("<img src=\"data:image/png;base64,").count(), 2);
    assert!(!html.contains("src=\"http") && !html.contains("href=\"http"));
    for e in LaserEstimator::ALL {
        assert!(html.contains(&format!("<td>{e}</td>")), "{e}");
    }
    let json = std::fs::read_to_string(dir.join("metrics.json")).expect("reads");
    let back: LaserComparison = serde_json::from_str(&json).expect("parses");
    for (a, b) in back.entries.iter().zip(&result.entries) {
        assert_eq!(
            (a.estimator, &a.relations, a.ate),
            (b.estimator, &b.relations, b.ate)
        );
    }
    assert_eq!(back.config, result.config);
    std::fs::remove_dir_all(&dir).expect("clean up");
}

#[test]
fn a_stream_without_scans_is_refused() {
    let stream = simulate(&SimConfig::default()).expect("simulates");
    let e = compare_laser("sim:loop", &stream, &LaserCompareConfig::default(), None)
        .expect_err("no scans");
    assert!(e.to_string().contains("no laser scans"), "{e}");
}

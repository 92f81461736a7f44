//! The comparison runner and its report on a short simulated loop with
//! known association and the simulator's nominal (moderate) noise.

use diptych_core::stream_graph::stream_to_pose_graph;
use diptych_core::{Association, Rule};
use diptych_datasets::simulator::{LandmarkField, Route, SimConfig, SimWorld, simulate};
use diptych_datasets::tum::read_trajectory_file;
use diptych_eval::loop_closure::LoopClosureEvidence;
use diptych_eval::{
    AlignmentMode, BatchStart, CompareConfig, ComparisonPart, ComparisonResult, EstimatorKind,
    EvalError, Progress, ProgressEvent, RunStatus, StreamSource, ate_positions, compare,
    merge_parts, run_comparison, run_part,
};
use diptych_smoother::{Problem, SolverOptions, optimize};
use nalgebra::Vector2;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

fn small_loop() -> SimConfig {
    SimConfig {
        seed: 1,
        world: SimWorld {
            name: "small-loop".into(),
            route: Route::Loop {
                length: 16.0,
                width: 8.0,
                corner_radius: 2.0,
                laps: 1,
            },
            landmarks: LandmarkField::Uniform { count: 25 },
            margin: 4.0,
        },
        ..SimConfig::default()
    }
}

fn config(estimators: Vec<EstimatorKind>) -> CompareConfig {
    CompareConfig {
        estimators,
        particles: 20,
        runs: 2,
        seed: 5,
        loop_min_gap: 40,
        slider_frames: 30,
        ..CompareConfig::default()
    }
}

fn run_all() -> ComparisonResult {
    let source = StreamSource::Simulated(small_loop());
    run_comparison(
        &source,
        &config(EstimatorKind::ALL.to_vec()),
        &Progress::Quiet,
    )
    .expect("comparison runs")
}

fn scratch_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("diptych-eval-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Bounds on the mean ATE over runs (m) on a 45 m loop with 25 landmarks.
#[test]
fn every_estimator_is_accurate_and_the_batch_optimum_is_cheapest() {
    let result = run_all();
    assert_eq!(result.runs.len(), 5 * 2);
    let bounds = [
        (EstimatorKind::Batch, 0.15),
        (EstimatorKind::Isam2, 0.15),
        (EstimatorKind::Ekf, 0.3),
        (EstimatorKind::FastSlam2, 0.3),
        (EstimatorKind::FastSlam1, 0.5),
    ];
    for (kind, bound) in bounds {
        let ate = result.mean_metric(kind, "ate_rmse_m").expect("truth poses");
        assert!(ate < bound, "{kind}: ATE {ate} m >= {bound} m");
        let accuracy = result.mean_metric(kind, "association_accuracy");
        if kind.is_online() {
            assert!(accuracy.is_some_and(|a| a > 0.99), "{kind}: {accuracy:?}");
        }
        let map = result
            .mean_metric(kind, "map_rmse_m")
            .expect("true landmarks");
        assert!(map < 2.0 * bound, "{kind}: map RMSE {map}");
    }
    // The batch smoother minimises the graph's cost: no online estimate of
    // the same run may cost less in that graph (it starts from the cheapest
    // of them, and Levenberg-Marquardt never accepts a step that raises
    // the cost).
    for run in 0..2 {
        let batch = result
            .record(EstimatorKind::Batch, run)
            .and_then(|r| r.metrics.graph_cost)
            .expect("batch cost");
        for kind in [
            EstimatorKind::Isam2,
            EstimatorKind::Ekf,
            EstimatorKind::FastSlam1,
            EstimatorKind::FastSlam2,
        ] {
            let cost = result
                .record(kind, run)
                .and_then(|r| r.metrics.graph_cost)
                .expect("cost under known association");
            assert!(
                batch <= cost + 1e-9,
                "run {run}: batch {batch} > {kind} {cost}"
            );
        }
    }
    // iSAM2's estimate is the cheapest start: the batch solve warm-starts
    // from it, below the dead-reckoned cost.
    for run in 0..2 {
        let solve = result
            .record(EstimatorKind::Batch, run)
            .and_then(|r| r.solve.clone())
            .expect("batch solve");
        assert_eq!(solve.start, BatchStart::Estimate(EstimatorKind::Isam2));
        assert!(solve.initial_cost < solve.dead_reckoning_cost);
        assert!(solve.final_cost <= solve.initial_cost);
    }
    // The smoothed optimum is at least as accurate as the filter on average.
    let batch = result.mean_metric(EstimatorKind::Batch, "ate_rmse_m");
    let ekf = result.mean_metric(EstimatorKind::Ekf, "ate_rmse_m");
    assert!(batch <= ekf, "batch {batch:?} vs ekf {ekf:?}");
    // EKF-SLAM is consistent here: its run-averaged NEES stays mostly in band.
    let ekf_nees = result
        .nees
        .iter()
        .find(|n| n.estimator == EstimatorKind::Ekf)
        .and_then(|n| n.fraction_in_band)
        .expect("ekf NEES");
    assert!(ekf_nees > 0.6, "EKF NEES in band {ekf_nees}");
    let lc = result.loop_closure.expect("the loop closes");
    assert!(
        matches!(lc.evidence, LoopClosureEvidence::Reobservation { first_seen, .. } if lc.step > first_seen + 40)
    );
    let frames = &result
        .record(EstimatorKind::FastSlam2, 0)
        .expect("run 0")
        .particle_frames;
    assert!(
        frames.iter().any(|f| f.step == lc.step) && frames.iter().any(|f| f.step == lc.step - 1)
    );
    assert!(frames.iter().all(|f| f.particles.len() == 20));
}

/// iSAM2 is consistent on the loop: over 20 Monte Carlo runs the run
/// average of its pose NEES lies in the 95% band of the average of 20
/// chi-square(3) variables (chi2(60) / 20: [2.02, 4.16]) at at least 80% of
/// the steps, and its time average lies in that band too.
/// The batch optimum of each run, solved here from dead reckoning and not
/// through the runner's warm start, costs no more than iSAM2's estimate in
/// the same graph.
#[test]
fn isam2_is_consistent_and_no_cheaper_than_the_batch_optimum() {
    let source = StreamSource::Simulated(small_loop());
    let config = CompareConfig {
        runs: 20,
        ..config(vec![EstimatorKind::Isam2])
    };
    let result = run_comparison(&source, &config, &Progress::Quiet).expect("runs");
    let nees = result
        .nees
        .iter()
        .find(|n| n.estimator == EstimatorKind::Isam2)
        .expect("iSAM2 has a covariance");
    let inside = nees.fraction_in_band.expect("NEES over time");
    assert!(inside >= 0.8, "iSAM2 NEES in band at {inside} of the steps");
    let scored: Vec<f64> = nees.average.iter().flatten().copied().collect();
    assert!(scored.len() + 1 >= result.steps);
    let time_average = scored.iter().sum::<f64>() / scored.len() as f64;
    assert!(
        nees.band.contains(time_average),
        "time-averaged NEES {time_average} outside {:?}",
        nees.band
    );
    for run in 0..config.runs {
        let record = result.record(EstimatorKind::Isam2, run).expect("record");
        let isam2_cost = record.metrics.graph_cost.expect("known association");
        let stream = source
            .stream_for_run(config.seed, run, config.noise_scale)
            .expect("stream");
        let graph = stream_to_pose_graph(&stream).expect("graph");
        let mut problem = Problem::from_graph(&graph).expect("problem");
        let report = optimize(&mut problem, &SolverOptions::default()).expect("solves");
        assert!(
            report.final_cost <= isam2_cost + 1e-9,
            "run {run}: batch {} > iSAM2 {isam2_cost}",
            report.final_cost
        );
        // iSAM2 is close to the optimum, not merely above it.
        assert!(
            isam2_cost < 1.1 * report.final_cost,
            "run {run}: iSAM2 {isam2_cost} vs batch {}",
            report.final_cost
        );
    }
}

/// With known association every sighting of MRCLAM dataset 7 robot 1
/// carries its landmark id, so EKF-SLAM must use every one of them (an
/// outlier gate once rejected 58% of them and the filter diverged to a
/// 1.6 m ATE); measured: accuracy 1, ATE 0.25 m, 15 of 15 landmarks.
#[test]
fn ekf_uses_every_identified_sighting_on_mrclam() {
    let source = StreamSource::from_name("mrclam7-r1")
        .expect("embedded")
        .expect("reads");
    let config = CompareConfig {
        runs: 1,
        ..config(vec![EstimatorKind::Ekf])
    };
    let result = run_comparison(&source, &config, &Progress::Quiet).expect("runs");
    let metrics = &result.record(EstimatorKind::Ekf, 0).expect("run").metrics;
    assert_eq!(metrics.association_accuracy, Some(1.0));
    let map = metrics.map.as_ref().expect("true landmarks");
    assert_eq!((map.missed, map.spurious), (0, 0));
    let ate = metrics.ate.as_ref().expect("Vicon poses").rmse;
    assert!(ate < 0.5, "EKF ATE {ate} m");
}

#[test]
fn report_is_written_whole_and_reads_back() {
    let result = run_all();
    let dir = scratch_dir("report");
    diptych_eval::write_report(&result, &dir).expect("report written");
    // Written twice: the second replaces the first whole.
    diptych_eval::write_report(&result, &dir).expect("report rewritten");

    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).expect("json"))
            .expect("metrics.json parses");
    assert_eq!(json["runs"].as_array().map(Vec::len), Some(10));
    assert_eq!(json["summaries"].as_array().map(Vec::len), Some(5));

    let csv = std::fs::read_to_string(dir.join("metrics.csv")).expect("csv");
    let rows: Vec<Vec<&str>> = csv.lines().map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.iter().filter(|r| r[1] == "mean").count(), 5);
    assert_eq!(rows.iter().filter(|r| r[1] == "median").count(), 5);
    assert_eq!(rows.len(), 1 + 10 + 5 * 2);
    assert!(rows.iter().all(|r| r.len() == rows[0].len()));

    // The TUM files read back and give the same ATE as the metrics.
    let truth = read_trajectory_file(&dir.join("truth.tum")).expect("truth.tum");
    assert_eq!(truth.len(), result.steps + 1);
    for kind in EstimatorKind::ALL {
        let estimated = read_trajectory_file(&dir.join(format!("{kind}.tum"))).expect("tum");
        assert_eq!(estimated.len(), result.steps + 1);
        let xy = |p: &diptych_datasets::tum::TimedPose| {
            Vector2::new(p.pose.translation.x, p.pose.translation.y)
        };
        let e: Vec<_> = estimated.iter().map(xy).collect();
        let t: Vec<_> = truth.iter().map(xy).collect();
        let ate = ate_positions(&e, &t, AlignmentMode::Rigid)
            .expect("ate")
            .rmse;
        let reported = result
            .record(kind, 0)
            .and_then(|r| r.metrics.ate)
            .expect("ate")
            .rmse;
        assert!((ate - reported).abs() < 1e-9, "{kind}: {ate} vs {reported}");
    }

    for figure in [
        "trajectories",
        "error_over_time",
        "nees",
        "step_time",
        "loop_closure",
    ] {
        let png = std::fs::read(dir.join(format!("{figure}.png"))).expect("png");
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{figure}.png");
        let svg = std::fs::read_to_string(dir.join(format!("{figure}.svg"))).expect("svg");
        assert!(svg.contains("<svg"), "{figure}.svg");
    }
    let html = std::fs::read_to_string(dir.join("report.html")).expect("html");
    assert!(html.len() < 5_000_000);
    assert!(html.contains("id=\"slider-data\"") && html.contains("data-selftest"));
    assert!(!html.contains("src=\"http") && !html.contains("href=\"http"));
    let leftovers: Vec<_> = std::fs::read_dir(std::env::temp_dir())
        .expect("temp dir")
        .filter_map(Result::ok)
        .filter(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            name.contains(&format!("diptych-eval-report-{}", std::process::id()))
                && name.starts_with('.')
        })
        .collect();
    assert!(leftovers.is_empty(), "staging directories left behind");
    std::fs::remove_dir_all(&dir).expect("clean up");
}

#[test]
fn same_seed_gives_the_same_metrics() {
    let source = StreamSource::Simulated(small_loop());
    let config = config(vec![
        EstimatorKind::Isam2,
        EstimatorKind::FastSlam2,
        EstimatorKind::Ekf,
    ]);
    let strip = |r: &ComparisonResult| -> Vec<_> {
        r.runs
            .iter()
            .map(|x| {
                let mut m = x.metrics.clone();
                m.time = None;
                m.peak_memory_bytes = None;
                (x.estimator, x.run, m, x.trajectory.clone())
            })
            .collect()
    };
    let a = run_comparison(&source, &config, &Progress::Quiet).expect("first");
    let b = run_comparison(&source, &config, &Progress::Quiet).expect("second");
    assert_eq!(strip(&a), strip(&b));
    let other = CompareConfig { seed: 6, ..config };
    let c = run_comparison(&source, &other, &Progress::Quiet).expect("other seed");
    assert_ne!(strip(&a), strip(&c));
    // Run r uses seed + r: run 1 of seed 5 is run 0 of seed 6.
    let ate = |r: &ComparisonResult, run| {
        r.record(EstimatorKind::Ekf, run)
            .and_then(|x| x.metrics.ate)
    };
    assert_eq!(ate(&a, 1), ate(&c, 0));
}

#[test]
fn progress_callback_sees_every_step() {
    let source = StreamSource::Simulated(small_loop());
    let calls = Arc::new(AtomicUsize::new(0));
    let counter = calls.clone();
    let progress = Progress::Callback(Arc::new(move |_: &ProgressEvent| {
        counter.fetch_add(1, Ordering::Relaxed);
    }));
    let config = CompareConfig {
        runs: 1,
        ..config(vec![EstimatorKind::Ekf, EstimatorKind::Batch])
    };
    let result = compare(&source, &config, None, &progress).expect("runs");
    assert_eq!(calls.load(Ordering::Relaxed), result.steps + 1);
    assert!(result.summary_table().contains("ekf"));
}

#[test]
fn bad_configurations_are_typed_errors() {
    let source = StreamSource::Simulated(small_loop());
    let bad = |c: CompareConfig| {
        matches!(
            run_comparison(&source, &c, &Progress::Quiet),
            Err(EvalError::Config(_))
        )
    };
    let base = config(vec![EstimatorKind::Ekf]);
    assert!(bad(CompareConfig {
        runs: 0,
        ..base.clone()
    }));
    assert!(bad(CompareConfig {
        estimators: vec![],
        ..base.clone()
    }));
    assert!(bad(CompareConfig {
        estimators: vec![EstimatorKind::Ekf, EstimatorKind::Ekf],
        ..base.clone()
    }));
    assert!(bad(CompareConfig {
        noise_scale: f64::NAN,
        ..base.clone()
    }));
    assert!("isam3".parse::<EstimatorKind>().is_err());
    assert_eq!(
        "FastSLAM2".parse::<EstimatorKind>().ok(),
        Some(EstimatorKind::FastSlam2)
    );
    assert_eq!("ml".parse::<Rule>().ok(), Some(Rule::MaximumLikelihood));

    // A recorded stream without ids cannot run with known association, and
    // its noise cannot be scaled down.
    let mut stream = simulate(&small_loop()).expect("simulates");
    for o in stream
        .steps
        .iter_mut()
        .flat_map(|s| s.observations.iter_mut())
    {
        o.landmark = None;
    }
    let recorded = StreamSource::Recorded(stream);
    assert!(matches!(
        run_comparison(&recorded, &base, &Progress::Quiet),
        Err(EvalError::Config(_))
    ));
    let scaled_down = CompareConfig {
        noise_scale: 0.5,
        association: Association::maximum_likelihood(),
        ..base
    };
    assert!(matches!(
        run_comparison(&recorded, &scaled_down, &Progress::Quiet),
        Err(EvalError::Config(_))
    ));
    assert!(matches!(
        StreamSource::from_name("sim:nowhere"),
        Some(Err(EvalError::Config(_)))
    ));
    assert!(StreamSource::from_name("no-such-dataset").is_none());
}

#[test]
fn recorded_controls_are_perturbed_reproducibly_when_noise_is_scaled_up() {
    let stream = simulate(&small_loop()).expect("simulates");
    let source = StreamSource::Recorded(stream.clone());
    assert_eq!(source.stream_for_run(3, 0, 1.0).expect("same"), stream);
    let a = source.stream_for_run(3, 0, 2.0).expect("perturbed");
    let b = source.stream_for_run(3, 0, 2.0).expect("perturbed");
    let c = source.stream_for_run(3, 1, 2.0).expect("perturbed");
    assert_eq!(a, b);
    assert_ne!(a.steps, stream.steps);
    assert_ne!(a.steps, c.steps);
    assert_eq!(a.truth, stream.truth);
    assert_eq!(a.steps.len(), stream.steps.len());
}

#[test]
fn maximum_likelihood_association_is_scored_against_the_truth() {
    let source = StreamSource::Simulated(small_loop());
    let config = CompareConfig {
        association: Association::maximum_likelihood(),
        runs: 1,
        ..config(vec![
            EstimatorKind::Isam2,
            EstimatorKind::Ekf,
            EstimatorKind::FastSlam2,
        ])
    };
    let result = run_comparison(&source, &config, &Progress::Quiet).expect("runs");
    for kind in [
        EstimatorKind::Isam2,
        EstimatorKind::Ekf,
        EstimatorKind::FastSlam2,
    ] {
        let accuracy = result
            .mean_metric(kind, "association_accuracy")
            .expect("truth");
        assert!(accuracy > 0.8, "{kind}: association accuracy {accuracy}");
        assert!(result.mean_metric(kind, "graph_cost").is_none());
    }
}

#[test]
fn under_maximum_likelihood_the_batch_smoother_solves_isam2_s_associations() {
    let source = StreamSource::Simulated(small_loop());
    let config = CompareConfig {
        association: Association::maximum_likelihood(),
        runs: 1,
        ..config(vec![EstimatorKind::Isam2, EstimatorKind::Batch])
    };
    let result = run_comparison(&source, &config, &Progress::Quiet).expect("runs");
    let ids = |kind: EstimatorKind| -> Vec<u64> {
        let record = result.records_of(kind).next().expect("one run");
        let mut ids: Vec<u64> = record.landmarks.iter().map(|(id, _)| *id).collect();
        ids.sort_unstable();
        ids
    };
    let isam2 = ids(EstimatorKind::Isam2);
    assert!(isam2.len() >= 20, "iSAM2 mapped {} landmarks", isam2.len());
    assert_eq!(ids(EstimatorKind::Batch), isam2);
    let ate = |kind| result.mean_metric(kind, "ate_rmse_m").expect("truth poses");
    let (batch, online) = (ate(EstimatorKind::Batch), ate(EstimatorKind::Isam2));
    assert!(batch < 0.5, "batch ATE {batch} m");
    assert!(
        batch <= online * 1.2 + 0.05,
        "batch {batch} m, iSAM2 {online} m"
    );
    assert!(
        result
            .notes
            .iter()
            .any(|n| n.contains("iSAM2's association")),
        "{:?}",
        result.notes
    );
}

#[test]
fn loop_closure_falls_back_to_the_return_to_start() {
    let mut stream = simulate(&small_loop()).expect("simulates");
    let by_ids = diptych_eval::find_loop_closure(&stream, 40, 1.0).expect("re-observation");
    for step in &mut stream.steps {
        step.observations.clear();
    }
    if let Some(truth) = &mut stream.truth {
        truth.associations.clear();
    }
    let by_path = diptych_eval::find_loop_closure(&stream, 40, 1.0).expect("returns to start");
    assert_eq!(by_path.evidence, LoopClosureEvidence::ReturnToStart);
    // The path is back within 1 m of its start only near its end.
    assert!(
        by_path.step + 3 >= stream.steps.len(),
        "{} of {}",
        by_path.step,
        stream.steps.len()
    );
    assert!(by_ids.step < by_path.step);
    assert!(diptych_eval::find_loop_closure(&stream, 40, 1e3).is_none());
}

/// A time limit below one step's time stops every estimator after its
/// first step (the batch smoother after its solve); each is reported as
/// timed out, without final-estimate metrics, in the records, the JSON and
/// the notes. A generous limit changes nothing.
#[test]
fn estimators_over_the_time_limit_are_stopped_and_reported() {
    let source = StreamSource::Simulated(small_loop());
    let kinds = vec![
        EstimatorKind::Batch,
        EstimatorKind::Isam2,
        EstimatorKind::FastSlam2,
    ];
    let limited = CompareConfig {
        time_limit: Some(1e-9),
        ..config(kinds.clone())
    };
    let result = run_comparison(&source, &limited, &Progress::Quiet).expect("runs");
    assert_eq!(result.runs.len(), 3 * 2);
    for record in &result.runs {
        let expected_steps = if record.estimator.is_online() { 1 } else { 0 };
        assert!(
            matches!(record.status, RunStatus::TimedOut { completed_steps, seconds }
                if completed_steps == expected_steps && seconds > 0.0),
            "{}: {:?}",
            record.estimator,
            record.status
        );
        assert!(record.metrics.ate.is_none() && record.metrics.graph_cost.is_none());
        if record.estimator.is_online() {
            assert_eq!(record.online.len(), 2);
            assert_eq!(record.step_seconds.len(), 1);
        } else {
            assert!(record.trajectory.is_empty());
        }
    }
    let summaries = result.summaries();
    assert!(summaries.iter().all(|s| s.timed_out == 2 && s.runs == 2));
    assert_eq!(
        result
            .notes
            .iter()
            .filter(|n| n.contains("timed out (limit"))
            .count(),
        3
    );
    let json: serde_json::Value =
        serde_json::from_str(&result.to_json().expect("json")).expect("parses");
    let runs = json["runs"].as_array().expect("runs");
    assert!(runs.iter().all(|r| r["status"] == "timed_out"));
    assert!(runs.iter().any(|r| r["completed_steps"] == 1));
    assert!(result.summary_table().contains("2/2"));

    let generous = CompareConfig {
        time_limit: Some(1e3),
        ..config(kinds)
    };
    let result = run_comparison(&source, &generous, &Progress::Quiet).expect("runs");
    assert!(result.runs.iter().all(|r| r.status == RunStatus::Completed));
    assert!(result.runs.iter().all(|r| r.metrics.ate.is_some()));
    let bad = CompareConfig {
        time_limit: Some(-1.0),
        ..config(vec![EstimatorKind::Ekf])
    };
    assert!(matches!(
        run_comparison(&source, &bad, &Progress::Quiet),
        Err(EvalError::Config(_))
    ));
}

/// One particle has a zero covariance and three have fewer effective
/// samples than a 3-dof covariance needs: every step is degenerate and has
/// no NEES (rather than an astronomically large one).
#[test]
fn degenerate_particle_covariances_have_no_nees() {
    let source = StreamSource::Simulated(small_loop());
    for particles in [1, 3] {
        let result = run_comparison(
            &source,
            &CompareConfig {
                particles,
                ..config(vec![EstimatorKind::FastSlam2])
            },
            &Progress::Quiet,
        )
        .expect("runs");
        for record in &result.runs {
            assert!(record.nees.iter().all(Option::is_none), "{particles}");
            assert_eq!(record.nees_degenerate.len(), result.steps);
            assert_eq!(record.metrics.nees_degenerate_steps, Some(result.steps));
            assert_eq!(record.metrics.nees_mean, None);
        }
        let over_time = &result.nees[0];
        assert!(over_time.degenerate[1..].iter().all(|&d| d == 2));
        assert!(over_time.scored.iter().all(|&s| s == 0));
        assert_eq!(over_time.fraction_in_band, None);
        assert!(result.notes.iter().any(|n| n.contains("degenerate")));
    }
}

/// iSAM2's pose covariance is over the right tangent `[x, y, theta]` at
/// its estimate: over 20 runs the NEES of the right error `Log(mean^-1
/// truth)` averages about 3 (the dof), while reading the same matrix as a
/// left-tangent covariance (error `Log(truth mean^-1)`) or in the order
/// `[theta, x, y]` gives a far larger average.
#[test]
fn isam2_covariance_is_in_the_right_tangent() {
    use diptych_geometry::{LieGroup, Se2};
    use nalgebra::{Matrix3, Vector3};
    let source = StreamSource::Simulated(small_loop());
    let config = CompareConfig {
        runs: 20,
        ..config(vec![EstimatorKind::Isam2])
    };
    let result = run_comparison(&source, &config, &Progress::Quiet).expect("runs");
    let swap = Matrix3::new(0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0);
    let (mut right, mut left, mut permuted, mut n) = (0.0, 0.0, 0.0, 0.0);
    for record in result.records_of(EstimatorKind::Isam2) {
        let stream = source
            .stream_for_run(config.seed, record.run, config.noise_scale)
            .expect("stream");
        let truth = stream.truth.expect("truth").poses;
        for (k, state) in record.online.iter().enumerate().skip(1) {
            let (Some(t), Some(p)) = (truth[k], state.covariance) else {
                continue;
            };
            let info = p.try_inverse().expect("invertible");
            let quadratic = |e: Vector3<f64>| e.dot(&(info * e));
            right += quadratic(state.mean.local(&t));
            left += quadratic(Se2::log(&t.compose(&state.mean.inverse())));
            permuted += quadratic(swap * state.mean.local(&t));
            n += 1.0;
        }
    }
    let (right, left, permuted) = (right / n, left / n, permuted / n);
    assert!((2.5..3.6).contains(&right), "right tangent: {right}");
    // Measured: 2.69, 211 and 106.
    assert!(left > 10.0 * right, "left tangent: {left}");
    assert!(permuted > 10.0 * right, "[theta, x, y]: {permuted}");
}

#[test]
fn parts_of_a_comparison_merge_into_the_whole_comparison() {
    let source = StreamSource::Simulated(small_loop());
    let config = CompareConfig {
        runs: 3,
        ..config(EstimatorKind::ALL.to_vec())
    };
    let whole = run_comparison(&source, &config, &Progress::Quiet).expect("comparison runs");
    let part = |runs: &[usize]| run_part(&source, &config, runs, &Progress::Quiet).expect("runs");
    let (first, second) = (part(&[2, 0]), part(&[1]));
    assert!(first.runs.iter().all(|r| r.run != 1));
    let merged = merge_parts(vec![second.clone(), first.clone()]).expect("parts merge");
    assert_eq!(merged.without_resources(), whole.without_resources());
    assert_eq!(
        merged.without_resources().to_json().expect("JSON"),
        whole.without_resources().to_json().expect("JSON")
    );

    let refused = |parts: Vec<ComparisonPart>| match merge_parts(parts) {
        Err(EvalError::Config(message)) => message,
        other => panic!("merged: {other:?}"),
    };
    assert!(refused(vec![first.clone()]).contains("on run 1 missing"));
    assert!(refused(vec![first.clone(), second.clone(), second.clone()]).contains("twice"));
    let other_seed = CompareConfig {
        seed: 6,
        ..config.clone()
    };
    let foreign = run_part(&source, &other_seed, &[1], &Progress::Quiet).expect("runs");
    assert!(refused(vec![first, foreign]).contains("different comparisons"));
    assert!(run_part(&source, &config, &[3], &Progress::Quiet).is_err());
    assert!(run_part(&source, &config, &[1, 1], &Progress::Quiet).is_err());
}

//! The qualitative claims of `papers/loop-closure/`, on its own 20 runs
//! (the means over runs, as its table gives them): at the step that
//! closes the loop iSAM2 corrects the poses before it and its ellipse
//! collapses; FastSLAM 2.0 keeps only the particles that explain the
//! re-observation; EKF-SLAM corrects its current pose but leaves its
//! recorded path as it was.

use diptych::core::Association;
use diptych::eval::estimators::{EstimatorSettings, online_estimator};
use diptych::eval::{
    AroundClosure, CompareConfig, EstimatorKind, StreamSource, beliefs_around_closure,
    find_loop_closure, identified_only,
};

/// Beliefs of `kind` around the closure of run `run` of `sim:loop` (seed
/// 1, known association), as the reproduction takes them.
fn around(kind: EstimatorKind, run: usize) -> AroundClosure {
    let source = StreamSource::from_name("sim:loop")
        .expect("known world")
        .expect("valid world");
    let stream = identified_only(source.stream_for_run(1, run, 1.0).expect("simulates"));
    let closure = find_loop_closure(&stream, CompareConfig::default().loop_min_gap, 3.0)
        .expect("the loop world closes its loop")
        .step;
    let settings = EstimatorSettings {
        particles: 100,
        association: Association::known(),
        seed: 1 + run as u64,
    };
    let mut estimator = online_estimator(kind, &settings, &stream)
        .expect("builds")
        .expect("online");
    beliefs_around_closure(estimator.as_mut(), &stream, closure).expect("runs")
}

/// The reproduction's 20 runs.
const RUNS: usize = 20;

/// Every run's beliefs of `kind`, and the mean over runs of `f` of them.
fn mean(runs: &[AroundClosure], f: impl Fn(&AroundClosure) -> f64) -> f64 {
    runs.iter().map(f).sum::<f64>() / runs.len() as f64
}

fn every_run(kind: EstimatorKind) -> Vec<AroundClosure> {
    (0..RUNS).map(|run| around(kind, run)).collect()
}

#[test]
fn isam2_corrects_its_whole_path_at_the_closure() {
    let runs = every_run(EstimatorKind::Isam2);
    let path = [
        mean(&runs, |b| b.before.path_rmse),
        mean(&runs, |b| b.at.path_rmse),
    ];
    let area = |b: &diptych::eval::ClosureBelief| b.ellipse95_area.expect("covariance");
    let ellipse = [
        mean(&runs, |b| area(&b.before)),
        mean(&runs, |b| area(&b.at)),
    ];
    let pose = [
        mean(&runs, |b| b.before.pose_error),
        mean(&runs, |b| b.at.pose_error),
    ];
    // Published: path 1.59 -> 0.95 m, ellipse 31.3 -> 1.8 m^2, pose 1.79 ->
    // 0.46 m.
    assert!(path[1] < 0.7 * path[0], "path {path:?} m");
    assert!(ellipse[1] < 0.1 * ellipse[0], "ellipse {ellipse:?} m^2");
    assert!(pose[1] < 0.4 * pose[0], "pose {pose:?} m");
}

#[test]
fn fastslam2_keeps_only_the_particles_that_explain_the_closure() {
    let runs = every_run(EstimatorKind::FastSlam2);
    let count = |b: &diptych::eval::ClosureBelief| b.distinct_particles.expect("particles") as f64;
    let distinct = [
        mean(&runs, |b| count(&b.before)),
        mean(&runs, |b| count(&b.at)),
    ];
    let spread = |b: &diptych::eval::ClosureBelief| b.particle_spread.expect("particles");
    let spread = [
        mean(&runs, |b| spread(&b.before)),
        mean(&runs, |b| spread(&b.at)),
    ];
    // Published: 91 distinct particles before, 12 at; spread 0.77 -> 0.06 m.
    assert!(
        distinct[0] > 75.0 && distinct[1] < 25.0,
        "distinct particles {distinct:?}"
    );
    assert!(spread[1] < 0.2 * spread[0], "spread {spread:?} m");
}

#[test]
fn ekf_slam_corrects_its_pose_but_not_its_recorded_path() {
    let runs = every_run(EstimatorKind::Ekf);
    for (run, b) in runs.iter().enumerate() {
        assert!(
            (b.at.path_rmse - b.before.path_rmse).abs() < 1e-9,
            "run {run}: path {} -> {} m",
            b.before.path_rmse,
            b.at.path_rmse
        );
    }
    let pose = [
        mean(&runs, |b| b.before.pose_error),
        mean(&runs, |b| b.at.pose_error),
    ];
    // Published: pose 1.90 -> 0.54 m; path 1.857 m before and after.
    assert!(pose[1] < 0.4 * pose[0], "pose {pose:?} m");
}

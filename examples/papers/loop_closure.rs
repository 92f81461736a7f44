//! Reproduction 6: the loop closure itself. On the simulated loop world,
//! just before and just after the step at which the robot re-observes its
//! first landmarks: iSAM2 corrects its whole path and its marginal ellipse
//! shrinks; FastSLAM 2.0's particles collapse onto the few hypotheses that
//! explain the re-observation; EKF-SLAM corrects only its current pose.
//! Writes `loop-closure/{results.json,loop_closure.svg,loop_closure.png}`.

use crate::{AnyResult, Options, SEED, create_dir, describe};
use diptych::core::{Association, Stream};
use diptych::eval::estimators::{EstimatorSettings, online_estimator};
use diptych::eval::{
    AroundClosure, ClosureBelief, CompareConfig, EstimatorKind, Progress, StreamSource,
    beliefs_around_closure, compare, find_loop_closure, identified_only,
};
use serde_json::json;
use std::fmt::Write as _;
use std::fs;

/// The estimators compared around the closure.
const KINDS: [EstimatorKind; 3] = [
    EstimatorKind::Isam2,
    EstimatorKind::FastSlam2,
    EstimatorKind::Ekf,
];

/// Particles of FastSLAM 2.0.
const PARTICLES: usize = 100;

/// Distance from the true start within which the loop counts as closed
/// when the stream has no landmark ids (as the comparison runner uses).
const RETURN_RADIUS_M: f64 = 3.0;

/// When the beliefs are taken: just before the closure step, at it, and
/// at the last step of the stream (the loop world ends a few steps after
/// its closure, with the robot back at its start).
const WHEN: [&str; 3] = ["before", "at", "end"];

/// Beliefs of `kind` on `stream` around the closure at step `closure`.
fn around_closure(
    kind: EstimatorKind,
    stream: &Stream,
    closure: usize,
    run: usize,
) -> AnyResult<AroundClosure> {
    let settings = EstimatorSettings {
        particles: PARTICLES,
        association: Association::known(),
        seed: SEED.wrapping_add(run as u64),
    };
    let mut estimator =
        online_estimator(kind, &settings, stream)?.ok_or("not an online estimator")?;
    Ok(beliefs_around_closure(estimator.as_mut(), stream, closure)?)
}

/// Mean over runs of `f` (`NaN` where no run has a value).
fn mean_of(beliefs: &[&ClosureBelief], f: impl Fn(&ClosureBelief) -> Option<f64>) -> f64 {
    let xs: Vec<f64> = beliefs.iter().filter_map(|b| f(b)).collect();
    describe(&xs).map_or(f64::NAN, |d| d.0)
}

pub(crate) fn run(options: &Options) -> AnyResult<()> {
    let runs = if options.fast { 2 } else { 20 };
    let source = StreamSource::from_name("sim:loop").ok_or("no world sim:loop")??;
    let config = CompareConfig::default();
    let dir = create_dir(options, "loop-closure")?;

    let mut rows = Vec::new();
    let mut table = String::from(
        "estimator  when    path_rmse_m  pose_err_m  ellipse95_m2  distinct  spread_m  final_path_rmse_m\n",
    );
    let mut per_kind: Vec<(EstimatorKind, Vec<AroundClosure>, Vec<usize>)> = Vec::new();
    for kind in KINDS {
        let mut results = Vec::new();
        let mut closures = Vec::new();
        for run in 0..runs {
            let stream = identified_only(source.stream_for_run(SEED, run, 1.0)?);
            let closure = find_loop_closure(&stream, config.loop_min_gap, RETURN_RADIUS_M)
                .ok_or("the loop world has no loop closure")?
                .step;
            results.push(around_closure(kind, &stream, closure, run)?);
            closures.push(closure);
        }
        per_kind.push((kind, results, closures));
    }
    for (kind, results, _) in &per_kind {
        let finals: Vec<f64> = results.iter().map(|r| r.final_path_rmse).collect();
        let final_mean = describe(&finals).map_or(f64::NAN, |d| d.0);
        for (pick, when) in WHEN.iter().enumerate() {
            let beliefs: Vec<&ClosureBelief> = results
                .iter()
                .map(|r| [&r.before, &r.at, &r.end][pick])
                .collect();
            let path = mean_of(&beliefs, |b| Some(b.path_rmse));
            let pose = mean_of(&beliefs, |b| Some(b.pose_error));
            let area = mean_of(&beliefs, |b| b.ellipse95_area);
            let distinct = mean_of(&beliefs, |b| b.distinct_particles.map(|d| d as f64));
            let spread = mean_of(&beliefs, |b| b.particle_spread);
            writeln!(
                table,
                "{:<9}  {when:<6}  {path:>11.3}  {pose:>10.3}  {area:>12.3}  {distinct:>8.1}  {spread:>8.3}  {final_mean:>17.3}",
                kind.name()
            )?;
            rows.push(json!({
                "estimator": kind.name(),
                "when": when,
                "runs": beliefs.len(),
                "path_rmse_before_closure_poses_m": path,
                "pose_error_m": pose,
                "ellipse95_area_m2": area,
                "distinct_particles": distinct,
                "particle_spread_m": spread,
                "final_path_rmse_m": final_mean,
            }));
        }
    }

    let figure_dir =
        std::env::temp_dir().join(format!("diptych-loop-closure-{}", std::process::id()));
    let figure_config = CompareConfig {
        runs: 1,
        seed: SEED,
        ..CompareConfig::default()
    };
    let result = compare(&source, &figure_config, Some(&figure_dir), &Progress::Quiet)?;
    for name in ["loop_closure.svg", "loop_closure.png"] {
        fs::copy(figure_dir.join(name), dir.join(name))?;
    }
    fs::remove_dir_all(&figure_dir)?;

    let closures = &per_kind[0].2;
    let first_closure = closures.iter().min().copied().unwrap_or(0);
    let last_closure = closures.iter().max().copied().unwrap_or(0);
    let doc = json!({
        "source": "sim:loop",
        "association": "known",
        "particles": PARTICLES,
        "seed": SEED,
        "runs": runs,
        "fast": options.fast,
        "closure_steps": closures,
        "figure_closure_step": result.loop_closure.map(|c| c.step),
        "path_scored_over": "the poses before each run's closure step, unaligned",
        "rows": rows,
    });
    fs::write(
        dir.join("results.json"),
        serde_json::to_string_pretty(&doc)?,
    )?;
    println!(
        "== loop-closure (sim:loop, closure at steps {first_closure}-{last_closure}, {runs} runs, seed {SEED}) ==\n{table}"
    );
    Ok(())
}

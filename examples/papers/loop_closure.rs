//! Reproduction 6: the loop closure itself. On the simulated loop world,
//! just before and just after the step at which the robot re-observes its
//! first landmarks: iSAM2 corrects its whole path and its marginal ellipse
//! shrinks; FastSLAM 2.0's particles collapse onto the few hypotheses that
//! explain the re-observation; EKF-SLAM corrects only its current pose.
//! Writes `loop-closure/{results.json,loop_closure.svg,loop_closure.png}`.

use crate::{AnyResult, Options, SEED, create_dir, describe};
use diptych::core::Association;
use diptych::core::{OnlineEstimator, Stream};
use diptych::eval::estimators::{EstimatorSettings, online_estimator};
use diptych::eval::{
    CompareConfig, EstimatorKind, Progress, StreamSource, chi2_quantile, compare, find_loop_closure,
};
use diptych::geometry::Se2;
use serde_json::json;
use std::collections::BTreeSet;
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

/// What one estimator believes after one step.
struct Belief {
    /// Unaligned position RMSE over poses `0..poses` of its path, m.
    path_rmse: f64,
    /// Position error of its current pose, m.
    pose_error: f64,
    /// Area of the 95% ellipse of its current position, m^2 (`None`
    /// without a covariance).
    ellipse_area: Option<f64>,
    /// Distinct particle poses (`None` for a Gaussian estimator): after a
    /// resampling, the particles that survived it.
    distinct_particles: Option<usize>,
    /// Weighted RMS distance of the particles from their weighted mean, m.
    particle_spread: Option<f64>,
}

/// RMS distance between the first `poses` estimated and true positions.
fn path_rmse(path: &[Se2], truth: &[Option<Se2>], poses: usize) -> f64 {
    let squares: Vec<f64> = path
        .iter()
        .zip(truth)
        .take(poses)
        .filter_map(|(p, t)| t.map(|t| (p.translation - t.translation).norm_squared()))
        .collect();
    (squares.iter().sum::<f64>() / squares.len().max(1) as f64).sqrt()
}

/// The belief of `estimator` after step `step`, scoring the path over
/// poses `0..poses`.
fn belief(
    estimator: &dyn OnlineEstimator,
    truth: &[Option<Se2>],
    step: usize,
    poses: usize,
) -> AnyResult<Belief> {
    let estimate = estimator.estimate();
    let pose = *estimate
        .trajectory
        .get(step)
        .ok_or("the path is shorter than the steps")?;
    let true_pose = truth
        .get(step)
        .copied()
        .flatten()
        .ok_or("the simulated world has no true pose at the closure")?;
    let chi2 = chi2_quantile(0.95, 2.0)?;
    let ellipse_area = estimate.pose_covariance.map(|c| {
        let det = c[(0, 0)] * c[(1, 1)] - c[(0, 1)] * c[(1, 0)];
        std::f64::consts::PI * chi2 * det.max(0.0).sqrt()
    });
    let (distinct_particles, particle_spread) = match &estimate.particles {
        Some(particles) => {
            let distinct: BTreeSet<[u64; 3]> = particles
                .iter()
                .map(|p| {
                    let t = p.pose.translation;
                    [t.x.to_bits(), t.y.to_bits(), p.pose.theta().to_bits()]
                })
                .collect();
            let mean = particles.iter().fold(nalgebra::Vector2::zeros(), |m, p| {
                m + p.pose.translation * p.weight
            });
            let spread = particles
                .iter()
                .map(|p| p.weight * (p.pose.translation - mean).norm_squared())
                .sum::<f64>()
                .sqrt();
            (Some(distinct.len()), Some(spread))
        }
        None => (None, None),
    };
    Ok(Belief {
        path_rmse: path_rmse(&estimate.trajectory, truth, poses),
        pose_error: (pose.translation - true_pose.translation).norm(),
        ellipse_area,
        distinct_particles,
        particle_spread,
    })
}

/// When the beliefs are taken: just before the closure step, at it, and
/// at the last step of the stream (the loop world ends a few steps after
/// its closure, with the robot back at its start).
const WHEN: [&str; 3] = ["before", "at", "end"];

/// Beliefs of `kind` on `stream` at each of [`WHEN`], every path scored over the poses before the closure, and its path
/// RMSE over all poses at the end.
fn around_closure(
    kind: EstimatorKind,
    stream: &Stream,
    closure: usize,
    run: usize,
) -> AnyResult<RunBeliefs> {
    let settings = EstimatorSettings {
        particles: PARTICLES,
        association: Association::known(),
        seed: SEED.wrapping_add(run as u64),
    };
    let mut estimator =
        online_estimator(kind, &settings, stream)?.ok_or("not an online estimator")?;
    let truth = &stream
        .truth
        .as_ref()
        .ok_or("the simulated world has no ground truth")?
        .poses;
    if closure < 2 || closure > stream.steps.len() {
        return Err("the closure is at the first step or after the last".into());
    }
    let wanted = [closure - 1, closure, stream.steps.len()];
    let mut beliefs = Vec::with_capacity(wanted.len());
    for (i, step) in stream.steps.iter().enumerate() {
        estimator.step(step)?;
        let k = i + 1;
        for _ in wanted.iter().filter(|&&w| w == k) {
            beliefs.push(belief(estimator.as_ref(), truth, k, closure)?);
        }
    }
    let end = path_rmse(&estimator.estimate().trajectory, truth, truth.len());
    Ok((beliefs, end))
}

/// `stream` without the observations that have no landmark id (clutter),
/// as known association requires; the true associations are kept in step.
fn identified_only(mut stream: Stream) -> Stream {
    let associations = stream.truth.as_mut().map(|t| &mut t.associations);
    if let Some(associations) = associations {
        for (step, truth) in stream.steps.iter().zip(associations.iter_mut()) {
            let mut observations = step.observations.iter();
            truth.retain(|_| observations.next().is_some_and(|o| o.landmark.is_some()));
        }
    }
    for step in &mut stream.steps {
        step.observations.retain(|o| o.landmark.is_some());
    }
    stream
}

/// One run's beliefs at each of [`WHEN`] and its final path RMSE (m).
type RunBeliefs = (Vec<Belief>, f64);

/// Mean over runs of `f` (`NaN` where no run has a value).
fn mean_of(beliefs: &[&Belief], f: impl Fn(&Belief) -> Option<f64>) -> f64 {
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
    let mut per_kind: Vec<(EstimatorKind, Vec<RunBeliefs>, Vec<usize>)> = Vec::new();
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
        let finals: Vec<f64> = results.iter().map(|r| r.1).collect();
        let final_mean = describe(&finals).map_or(f64::NAN, |d| d.0);
        for (pick, when) in WHEN.iter().enumerate() {
            let beliefs: Vec<&Belief> = results.iter().map(|r| &r.0[pick]).collect();
            let path = mean_of(&beliefs, |b| Some(b.path_rmse));
            let pose = mean_of(&beliefs, |b| Some(b.pose_error));
            let area = mean_of(&beliefs, |b| b.ellipse_area);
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

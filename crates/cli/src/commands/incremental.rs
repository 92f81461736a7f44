//! `diptych incremental`: iSAM2 over a pose graph fed pose by pose in id
//! order, or over a step stream through the online estimator interface.

use super::fastslam::all_known;
use crate::CliError;
use crate::args::{FactorizationChoice, IncrementalArgs};
use crate::load::{load, source_options};
use crate::output::{planar_trajectory, print_json, progress_bar};
use diptych_core::{Association, OnlineEstimator, PoseGraph, Rule, Stream};
use diptych_datasets::format::write_atomically;
use diptych_datasets::source::Dataset;
use diptych_datasets::tum::{trajectory_from_graph, write_trajectory_file};
use diptych_eval::{relabel_stream, time_stats};
use diptych_smoother::init::{InitStrategy, initialise};
use diptych_smoother::isam2::{
    Factorization, Isam2Estimator, Isam2EstimatorConfig, Isam2Params, RelinearizeThreshold,
    ReplayOptions, ReplayStep, replay_graph_with,
};
use diptych_smoother::{Problem, SolverOptions, optimize};
use serde::Serialize;
use std::fmt::Write as _;
use std::time::{Duration, Instant};

#[derive(Serialize)]
struct Report {
    dataset: String,
    factorization: &'static str,
    steps: usize,
    final_cost: f64,
    batch_cost: Option<f64>,
    relinearized_cost: Option<f64>,
    total_s: f64,
    mean_step_ms: f64,
    p99_step_ms: f64,
    max_step_ms: f64,
    relinearized_total: usize,
    cliques_reeliminated_total: Option<usize>,
    variables_reeliminated_total: Option<usize>,
    landmarks: Option<usize>,
    /// With `--known-replay`: the same stream replayed with the
    /// associations chosen as known.
    known_replay: Option<KnownReplay>,
}

/// iSAM2 on a nearest-neighbour-associated stream replayed with the
/// associations it chose given as known: the same factors in the same order
/// (so the same final cost), without the association's work.
#[derive(Serialize)]
struct KnownReplay {
    total_s: f64,
    mean_step_ms: f64,
    p99_step_ms: f64,
    max_step_ms: f64,
    final_cost: f64,
    /// The associating run's `total_s` over the replay's.
    time_ratio: f64,
}

fn params(args: &IncrementalArgs) -> Result<Isam2Params, CliError> {
    if !(args.relinearize_threshold.is_finite() && args.relinearize_threshold >= 0.0) {
        return Err(CliError::msg(
            "--relinearize-threshold must be a finite number >= 0",
        ));
    }
    if !(args.model_error_threshold.is_finite() && args.model_error_threshold >= 0.0) {
        return Err(CliError::msg(
            "--model-error-threshold must be a finite number >= 0",
        ));
    }
    if args.relinearize_skip == 0 {
        return Err(CliError::msg("--relinearize-skip must be at least 1"));
    }
    let factorization = match args.factorization {
        FactorizationChoice::Cholesky => Factorization::Cholesky,
        FactorizationChoice::Qr => Factorization::Qr,
    };
    Ok(Isam2Params {
        relinearize_threshold: RelinearizeThreshold::Uniform(args.relinearize_threshold),
        relinearize_skip: args.relinearize_skip,
        model_error_threshold: args.model_error_threshold,
        factorization,
        ..Isam2Params::default()
    })
}

fn batch_optimum(graph: &PoseGraph) -> Result<f64, CliError> {
    let (values, _) =
        initialise(graph, InitStrategy::Auto).map_err(|e| CliError::msg(e.to_string()))?;
    let mut problem = Problem::from_graph(graph).map_err(|e| CliError::msg(e.to_string()))?;
    problem
        .set_values(&values)
        .map_err(|e| CliError::msg(e.to_string()))?;
    let report = optimize(&mut problem, &SolverOptions::default())
        .map_err(|e| CliError::msg(e.to_string()))?;
    Ok(report.final_cost)
}

/// Mean, 99th percentile and largest step time, ms, by diptych-eval's
/// [`time_stats`] (the nearest-rank p99 of `diptych compare`); zeros
/// without steps.
fn step_ms(times: &[Duration]) -> (f64, f64, f64) {
    time_stats(times).map_or((0.0, 0.0, 0.0), |t| {
        (1e3 * t.mean, 1e3 * t.p99, 1e3 * t.max)
    })
}

fn write_trace(args: &IncrementalArgs, csv: &str) -> Result<(), CliError> {
    if let Some(path) = &args.trace {
        write_atomically(path, csv.as_bytes())?;
    }
    Ok(())
}

fn replay(args: &IncrementalArgs, name: &str, graph: &PoseGraph) -> Result<Report, CliError> {
    let params = params(args)?;
    let options = ReplayOptions {
        step_costs: args.trace.is_some(),
        final_relinearizations: args.final_relinearizations,
    };
    let bar = progress_bar(graph.values.len() as u64, "isam2", args.quiet);
    bar.enable_steady_tick(Duration::from_millis(250));
    let mut csv = String::from(
        "step,pose,time_ms,cost,factors_added,cliques_reeliminated,cliques,relinearized\n",
    );
    let report = replay_graph_with(graph, &params, &options, &mut |s: &ReplayStep| {
        bar.set_position(s.step as u64);
        let cost = s.cost.map(|c| c.to_string()).unwrap_or_default();
        let _ = writeln!(
            csv,
            "{},{:?},{},{cost},{},{},{},{}",
            s.step,
            s.pose,
            1e3 * s.time_s,
            s.factors_added,
            s.cliques_reeliminated,
            s.cliques,
            s.variables_relinearized
        );
    })
    .map_err(|e| CliError::msg(format!("{name}: {e}")))?;
    bar.finish_and_clear();
    write_trace(args, &csv)?;
    if let Some(path) = &args.tum {
        let mut solved = graph.clone();
        solved.values = report.values.to_map();
        write_trajectory_file(path, &trajectory_from_graph(&solved)?)?;
    }
    Ok(Report {
        dataset: name.to_string(),
        factorization: params.factorization.name(),
        steps: report.steps,
        final_cost: report.final_cost,
        batch_cost: Some(batch_optimum(graph)?),
        relinearized_cost: report.relinearized_cost,
        total_s: report.total_s,
        mean_step_ms: report.mean_step_ms,
        p99_step_ms: report.p99_step_ms,
        max_step_ms: report.max_step_ms,
        relinearized_total: report.relinearized_total,
        cliques_reeliminated_total: Some(report.cliques_reeliminated_total),
        variables_reeliminated_total: Some(report.variables_reeliminated_total),
        landmarks: None,
        known_replay: None,
    })
}

/// One pass of the online estimator over a stream: each step's time and
/// the variables relinearised, summed.
struct Pass {
    times: Vec<Duration>,
    total_s: f64,
    relinearized_total: usize,
}

fn run_pass(
    estimator: &mut Isam2Estimator,
    name: &str,
    stream: &Stream,
    quiet: bool,
    csv: &mut String,
) -> Result<Pass, CliError> {
    estimator
        .reset(stream)
        .map_err(|e| CliError::Message(format!("{name}: {e}")))?;
    let bar = progress_bar(stream.steps.len() as u64, "isam2", quiet);
    bar.enable_steady_tick(Duration::from_millis(250));
    let mut times = Vec::with_capacity(stream.steps.len());
    let mut relinearized_total = 0;
    let start = Instant::now();
    for (k, step) in stream.steps.iter().enumerate() {
        let t = Instant::now();
        estimator
            .step(step)
            .map_err(|e| CliError::msg(format!("{name}: {e}")))?;
        let dt = t.elapsed();
        times.push(dt);
        let relinearized = estimator
            .last_update()
            .map_or(0, |u| u.variables_relinearized);
        relinearized_total += relinearized;
        let _ = writeln!(csv, "{},{},{relinearized}", k + 1, 1e3 * dt.as_secs_f64());
        bar.set_position(k as u64 + 1);
    }
    let total_s = start.elapsed().as_secs_f64();
    bar.finish_and_clear();
    Ok(Pass {
        times,
        total_s,
        relinearized_total,
    })
}

/// iSAM2 on `stream` relabelled with the associations `first` chose, under
/// known association: the same factors in the same order, without the
/// association's work (see [`KnownReplay`]).
fn known_replay(
    args: &IncrementalArgs,
    name: &str,
    stream: &Stream,
    first: &Isam2Estimator,
    first_total_s: f64,
) -> Result<KnownReplay, CliError> {
    let relabelled = relabel_stream(stream, first.associations()).ok_or_else(|| {
        CliError::msg(format!("{name}: the associations do not cover the stream"))
    })?;
    let mut replay = Isam2Estimator::new(Isam2EstimatorConfig {
        association: Association::known(),
        ..*first.config()
    });
    let pass = run_pass(
        &mut replay,
        name,
        &relabelled,
        args.quiet,
        &mut String::new(),
    )?;
    let final_cost = replay
        .isam()
        .cost()
        .map_err(|e| CliError::msg(e.to_string()))?;
    let (mean_step_ms, p99_step_ms, max_step_ms) = step_ms(&pass.times);
    Ok(KnownReplay {
        total_s: pass.total_s,
        mean_step_ms,
        p99_step_ms,
        max_step_ms,
        final_cost,
        time_ratio: first_total_s / pass.total_s,
    })
}

fn online(args: &IncrementalArgs, name: &str, stream: &Stream) -> Result<Report, CliError> {
    let association = args
        .association
        .setting(all_known(stream))
        .map_err(|e| CliError::msg(e.to_string()))?;
    if args.known_replay && association.rule == Rule::Known {
        return Err(CliError::msg(
            "--known-replay needs a stream associated by nearest neighbour (observations without landmark ids)",
        ));
    }
    let params = params(args)?;
    let config = Isam2EstimatorConfig {
        params,
        association,
        landmark_covariances: false,
        ..Isam2EstimatorConfig::default()
    };
    let mut estimator = Isam2Estimator::new(config);
    let mut csv = String::from("step,time_ms,relinearized\n");
    let pass = run_pass(&mut estimator, name, stream, args.quiet, &mut csv)?;
    write_trace(args, &csv)?;
    let estimate = estimator.estimate();
    if let Some(path) = &args.tum {
        let step_times =
            std::iter::once(stream.initial_time).chain(stream.steps.iter().map(|s| s.time));
        write_trajectory_file(path, &planar_trajectory(step_times, &estimate.trajectory))?;
    }
    let final_cost = estimator
        .isam()
        .cost()
        .map_err(|e| CliError::msg(e.to_string()))?;
    let (mean_step_ms, p99_step_ms, max_step_ms) = step_ms(&pass.times);
    let known_replay = args
        .known_replay
        .then(|| known_replay(args, name, stream, &estimator, pass.total_s))
        .transpose()?;
    Ok(Report {
        dataset: name.to_string(),
        factorization: params.factorization.name(),
        steps: stream.steps.len(),
        final_cost,
        batch_cost: None,
        relinearized_cost: None,
        total_s: pass.total_s,
        mean_step_ms,
        p99_step_ms,
        max_step_ms,
        relinearized_total: pass.relinearized_total,
        cliques_reeliminated_total: None,
        variables_reeliminated_total: None,
        landmarks: Some(estimate.landmarks.len()),
        known_replay,
    })
}

pub fn run(args: &IncrementalArgs) -> Result<(), CliError> {
    let loaded = load(&args.dataset, &source_options(&args.dataset))?;
    let report = match &loaded.dataset {
        Dataset::Graph { .. } if args.known_replay => {
            return Err(CliError::msg(
                "--known-replay needs a step stream; a pose graph has its associations already",
            ));
        }
        Dataset::Graph { graph, .. } => replay(args, &loaded.name, graph)?,
        Dataset::Stream(stream) => online(args, &loaded.name, stream)?,
    };
    if args.json {
        return print_json(&report);
    }
    outln!(
        "iSAM2 ({}) on {}: {} steps, final cost {:.9}{}, {:.3} s (mean step {:.3} ms, p99 {:.3} ms, max {:.3} ms), {} relinearised",
        report.factorization,
        report.dataset,
        report.steps,
        report.final_cost,
        report
            .batch_cost
            .map(|c| format!(" (batch optimum {c:.9})"))
            .unwrap_or_default(),
        report.total_s,
        report.mean_step_ms,
        report.p99_step_ms,
        report.max_step_ms,
        report.relinearized_total
    );
    if let Some(cost) = report.relinearized_cost {
        outln!("  after final relinearisation: {cost:.9}");
    }
    if let Some(k) = &report.known_replay {
        outln!(
            "  known-association replay: final cost {:.9}, {:.3} s (mean step {:.3} ms, p99 {:.3} ms, max {:.3} ms); association run / replay {:.2}",
            k.final_cost,
            k.total_s,
            k.mean_step_ms,
            k.p99_step_ms,
            k.max_step_ms,
            k.time_ratio
        );
    }
    Ok(())
}

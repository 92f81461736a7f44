//! `diptych fastslam`: FastSLAM 1.0 / 2.0 on a step stream.

use crate::CliError;
use crate::args::{FastslamArgs, ResampleChoice};
use crate::load::{load, source_options};
use crate::output::{planar_trajectory, print_json, progress_bar};
use diptych_core::Stream;
use diptych_core::{Association, Exclusion, OnlineEstimator, Rule};
use diptych_datasets::tum::write_trajectory_file;
use diptych_eval::{EstimateScore, ScoreSettings, pose_times, score_online, time_stats};
use diptych_fastslam::{
    FastSlam, FastSlamConfig, FastSlamVersion, LogOddsConfig, ResamplingScheme, WeightCollapse,
};
use serde::Serialize;
use std::time::{Duration, Instant};

/// What a run did, how fast, and how well; the error figures are
/// `diptych-eval`'s ([`score_online`]), the same as `diptych compare`'s.
#[derive(Serialize)]
struct Report<'a> {
    dataset: &'a str,
    version: u8,
    association: Rule,
    exclusion: Exclusion,
    negative_evidence: bool,
    seed: u64,
    /// Steps processed.
    steps: usize,
    /// Number of particles.
    particles: usize,
    /// Landmarks in the best particle's map at the end.
    landmarks: usize,
    /// Wall-clock time of the steps, summed, s.
    time_s: f64,
    /// Steps per second.
    steps_per_s: f64,
    /// Steps at which the particles were resampled.
    resamples: usize,
    /// Smallest effective sample size seen.
    neff_min: f64,
    /// Mean effective sample size.
    neff_mean: f64,
    /// RMSE of the best particle's path after a rigid alignment (compare's
    /// `ate_rmse_m`), m, where the stream has true poses or position fixes.
    ate_m: Option<f64>,
    /// Association accuracy of the best particle's associations (compare's
    /// `association_accuracy`), where the true associations are known.
    association_accuracy: Option<f64>,
    /// Every final-estimate metric (ATE, RPE, map error, association
    /// accuracy) with its details.
    scores: EstimateScore,
    /// The steps after which every particle's weight was zero (the filter
    /// carried on from uniform weights), in order.
    weight_collapses: &'a [WeightCollapse],
}

/// Whether every observation of `stream` carries a landmark id.
pub(crate) fn all_known(stream: &Stream) -> bool {
    stream
        .steps
        .iter()
        .flat_map(|s| &s.observations)
        .all(|o| o.landmark.is_some())
}

fn config(args: &FastslamArgs, association: Association) -> FastSlamConfig {
    let defaults = FastSlamConfig::default();
    let log_odds = LogOddsConfig {
        evidence_range: args.evidence_range.or(defaults.log_odds.evidence_range),
        ..defaults.log_odds
    };
    FastSlamConfig {
        log_odds,
        version: if args.version == 1 {
            FastSlamVersion::V1
        } else {
            FastSlamVersion::V2
        },
        particles: args.particles,
        association,
        negative_evidence: args.negative_evidence,
        resampling: match args.resample {
            ResampleChoice::Systematic => ResamplingScheme::Systematic,
            ResampleChoice::Stratified => ResamplingScheme::Stratified,
            ResampleChoice::Residual => ResamplingScheme::Residual,
            ResampleChoice::Multinomial => ResamplingScheme::Multinomial,
        },
        neff_threshold: args.neff,
        seed: args.seed,
        ..defaults
    }
}

pub fn run(args: &FastslamArgs) -> Result<(), CliError> {
    let loaded = load(&args.dataset, &source_options(&args.dataset))?;
    let name = loaded.name.clone();
    let stream = loaded.into_stream()?;
    let association = args
        .association
        .setting(all_known(&stream))
        .map_err(|e| CliError::msg(e.to_string()))?;
    let config = config(args, association);
    config
        .validate()
        .map_err(|e| CliError::msg(e.to_string()))?;
    let mut filter = FastSlam::from_stream(config, &stream)
        .map_err(|e| CliError::msg(format!("{name}: {e}")))?;
    let bar = progress_bar(stream.steps.len() as u64, "fastslam", args.quiet);
    bar.enable_steady_tick(Duration::from_millis(250));
    let mut step_times = Vec::with_capacity(stream.steps.len());
    for (k, step) in stream.steps.iter().enumerate() {
        let start = Instant::now();
        filter
            .step(step)
            .map_err(|e| CliError::msg(format!("{name}: {e}")))?;
        step_times.push(start.elapsed());
        bar.set_position(k as u64 + 1);
    }
    bar.finish_and_clear();
    let scores = score_online(&stream, &filter, &ScoreSettings::default())
        .map_err(|e| CliError::msg(format!("{name}: {e}")))?;
    if let Some(path) = &args.tum {
        let estimate = filter.estimate();
        write_trajectory_file(
            path,
            &planar_trajectory(pose_times(&stream), &estimate.trajectory),
        )?;
    }
    let time_s = time_stats(&step_times).map_or(0.0, |t| t.total);
    let neff = filter.neff_history();
    let report = Report {
        dataset: &name,
        version: args.version,
        association: association.rule,
        exclusion: association.exclusion,
        negative_evidence: args.negative_evidence,
        seed: args.seed,
        steps: stream.steps.len(),
        particles: filter.particles().len(),
        landmarks: filter.best().map().len(),
        time_s,
        steps_per_s: if time_s > 0.0 {
            stream.steps.len() as f64 / time_s
        } else {
            f64::INFINITY
        },
        resamples: filter.resamples(),
        neff_min: neff.iter().copied().fold(f64::INFINITY, f64::min),
        neff_mean: neff.iter().sum::<f64>() / neff.len().max(1) as f64,
        ate_m: scores.ate.map(|a| a.rmse),
        association_accuracy: scores.association_accuracy,
        scores,
        weight_collapses: filter.weight_collapses(),
    };
    for collapse in report.weight_collapses {
        eprintln!("warning: {name}: {collapse}");
    }
    if args.json {
        return print_json(&report);
    }
    outln!(
        "FastSLAM {} on {name}: {} steps, {} particles, {} landmarks, {:.3} s ({:.0} steps/s)",
        args.version,
        report.steps,
        report.particles,
        report.landmarks,
        report.time_s,
        report.steps_per_s
    );
    outln!(
        "  resamples {}, N_eff min {:.1} mean {:.1}",
        report.resamples,
        report.neff_min,
        report.neff_mean
    );
    if let Some(ate) = report.ate_m {
        outln!("  ATE {ate:.3} m");
    }
    if let Some(map) = &report.scores.map {
        let rmse = map
            .rmse
            .map_or_else(|| "-".to_string(), |r| format!("{r:.3} m"));
        outln!(
            "  map error {rmse} ({} matched, {} missed, {} spurious)",
            map.matched,
            map.missed,
            map.spurious
        );
    }
    if let Some(acc) = report.association_accuracy {
        outln!("  association accuracy {:.1}%", 100.0 * acc);
    }
    Ok(())
}

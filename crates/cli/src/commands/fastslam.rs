//! `diptych fastslam`: FastSLAM 1.0 / 2.0 on a step stream.

use crate::CliError;
use crate::args::{FastslamArgs, ResampleChoice};
use crate::load::{load, source_options};
use crate::output::{planar_trajectory, print_json, progress_bar};
use diptych_core::Stream;
use diptych_core::{Association, Exclusion, OnlineEstimator, Rule};
use diptych_datasets::tum::write_trajectory_file;
use diptych_fastslam::summary::{RunSummary, run as run_filter};
use diptych_fastslam::{
    FastSlam, FastSlamConfig, FastSlamVersion, LogOddsConfig, ResamplingScheme,
};
use serde::Serialize;
use std::time::Duration;

#[derive(Serialize)]
struct Report<'a> {
    dataset: &'a str,
    version: u8,
    association: Rule,
    exclusion: Exclusion,
    negative_evidence: bool,
    seed: u64,
    #[serde(flatten)]
    summary: RunSummary,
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
    let summary = run_filter(&mut filter, &stream, |done, _| {
        bar.set_position(done as u64)
    })
    .map_err(|e| CliError::msg(format!("{name}: {e}")))?;
    bar.finish_and_clear();
    if let Some(path) = &args.tum {
        let estimate = filter.estimate();
        let times = std::iter::once(stream.initial_time).chain(stream.steps.iter().map(|s| s.time));
        write_trajectory_file(path, &planar_trajectory(times, &estimate.trajectory))?;
    }
    let report = Report {
        dataset: &name,
        version: args.version,
        association: association.rule,
        exclusion: association.exclusion,
        negative_evidence: args.negative_evidence,
        seed: args.seed,
        summary,
    };
    for collapse in &report.summary.weight_collapses {
        eprintln!("warning: {name}: {collapse}");
    }
    if args.json {
        return print_json(&report);
    }
    let s = &report.summary;
    outln!(
        "FastSLAM {} on {name}: {} steps, {} particles, {} landmarks, {:.3} s ({:.0} steps/s)",
        args.version,
        s.steps,
        s.particles,
        s.landmarks,
        s.time_s,
        s.steps_per_s
    );
    outln!(
        "  resamples {}, N_eff min {:.1} mean {:.1}",
        s.resamples,
        s.neff_min,
        s.neff_mean
    );
    if let Some(ate) = s.ate_m {
        outln!("  ATE {ate:.3} m");
    }
    if let Some(acc) = s.association_accuracy {
        outln!("  association accuracy {:.1}%", 100.0 * acc);
    }
    Ok(())
}

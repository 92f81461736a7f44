//! `diptych compare`: every chosen estimator on the same step stream.

use crate::CliError;
use crate::args::{AssociationArgs, CompareArgs, DatasetArgs, DemoArgs};
use crate::load::{load, source_options};
use diptych_core::Exclusion;
use diptych_eval::{CompareConfig, EstimatorKind, Progress, StreamSource, compare};
use indicatif::MultiProgress;

/// The source: a simulated world by name (re-simulated per run), anything
/// else through the dataset loader as a fixed stream.
fn source(args: &CompareArgs) -> Result<StreamSource, CliError> {
    if args.dataset.input.starts_with("sim:") {
        return match StreamSource::from_name(&args.dataset.input) {
            Some(source) => source.map_err(|e| CliError::msg(e.to_string())),
            None => Err(CliError::msg(format!(
                "unknown world {}",
                args.dataset.input
            ))),
        };
    }
    let loaded = load(&args.dataset, &source_options(&args.dataset))?;
    Ok(StreamSource::Recorded(loaded.into_stream()?))
}

fn has_known_ids(source: &StreamSource) -> bool {
    match source {
        StreamSource::Simulated(_) => true,
        StreamSource::Recorded(stream) => stream
            .steps
            .iter()
            .flat_map(|s| &s.observations)
            .any(|o| o.landmark.is_some()),
    }
}

fn config(args: &CompareArgs, source: &StreamSource) -> Result<CompareConfig, CliError> {
    let mut config = CompareConfig {
        particles: args.particles,
        runs: args.runs,
        seed: args.seed,
        noise_scale: args.noise_scale,
        time_limit: args.time_limit,
        sequential: args.sequential,
        ..CompareConfig::default()
    };
    if let Some(names) = &args.estimators {
        config.estimators = names
            .iter()
            .map(|n| n.trim().parse::<EstimatorKind>())
            .collect::<Result<_, _>>()
            .map_err(|e| CliError::msg(e.to_string()))?;
    }
    config.association = args
        .association
        .setting(has_known_ids(source))
        .map_err(|e| CliError::msg(e.to_string()))?;
    Ok(config)
}

pub fn run(args: &CompareArgs) -> Result<(), CliError> {
    let source = source(args)?;
    let config = config(args, &source)?;
    let progress = if args.quiet {
        Progress::Quiet
    } else {
        Progress::Bars(MultiProgress::new())
    };
    let result = compare(&source, &config, args.report.as_deref(), &progress)
        .map_err(|e| CliError::msg(e.to_string()))?;
    if args.json {
        outln!(
            "{}",
            result.to_json().map_err(|e| CliError::msg(e.to_string()))?
        );
    } else {
        outln!("{}", result.summary_table().trim_end());
        if let Some(dir) = &args.report {
            outln!("report: {}", dir.join("report.html").display());
        }
    }
    Ok(())
}

/// The world the demo runs on.
pub const DEMO_WORLD: &str = "sim:loop";

pub fn demo(args: &DemoArgs) -> Result<(), CliError> {
    let compare_args = CompareArgs {
        dataset: DatasetArgs {
            input: DEMO_WORLD.to_string(),
            format: None,
            robot: 1,
            lenient: false,
            g2o_faithful: false,
            repair_information: false,
        },
        estimators: None,
        particles: 100,
        runs: args.runs,
        seed: args.seed,
        noise_scale: 1.0,
        association: AssociationArgs {
            association: None,
            exclusion: Exclusion::Off,
            match_gate: None,
            new_landmark_gate: None,
        },
        time_limit: None,
        sequential: false,
        report: Some(args.report.clone()),
        json: false,
        quiet: args.quiet,
    };
    outln!(
        "diptych demo: every estimator on the simulated loop world ({DEMO_WORLD}), {} runs, seed {}",
        args.runs,
        args.seed
    );
    run(&compare_args)
}

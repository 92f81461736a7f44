//! Writes the comparison report of a short simulated loop.
//!
//! `cargo run -p diptych-eval --example loop_report -- <report-dir> [runs] [particles] [source] [known|ml] [estimators]`
//!
//! The default world is a 16 x 8 m rounded rectangle driven once (about 90
//! steps) among 25 landmarks; `source` may name any built-in source instead
//! (`sim:loop`, `mrclam7-r1`, ...); association is known unless `ml` is
//! given (Victoria Park has no landmark ids); `estimators` is a comma-separated
//! list (default: every estimator).

use diptych_core::{Association, Rule};
use diptych_datasets::simulator::{LandmarkField, Route, SimConfig, SimWorld};
use diptych_eval::{CompareConfig, EstimatorKind, Progress, ProgressEvent, StreamSource, compare};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Instant;

fn main() -> ExitCode {
    let mut args = std::env::args().skip(1);
    let Some(dir) = args.next().map(PathBuf::from) else {
        eprintln!(
            "usage: loop_report <report-dir> [runs] [particles] [source] [known|ml] [estimators]"
        );
        return ExitCode::FAILURE;
    };
    let number =
        |arg: Option<String>, default: usize| arg.and_then(|a| a.parse().ok()).unwrap_or(default);
    let runs = number(args.next(), 2);
    let particles = number(args.next(), 30);
    let source = match args.next().map(|name| StreamSource::from_name(&name)) {
        None => small_loop(),
        Some(Some(Ok(source))) => source,
        Some(Some(Err(e))) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
        Some(None) => {
            eprintln!(
                "error: unknown source; known: {}",
                StreamSource::builtin_names().join(", ")
            );
            return ExitCode::FAILURE;
        }
    };
    let association = match args.next().map(|a| a.parse::<Rule>()) {
        None => Association::known(),
        Some(Ok(rule)) => Association {
            rule,
            ..Association::default()
        },
        Some(Err(e)) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    let estimators = match args.next().map(|list| {
        list.split(',')
            .map(str::parse::<EstimatorKind>)
            .collect::<Result<Vec<_>, _>>()
    }) {
        None => EstimatorKind::ALL.to_vec(),
        Some(Ok(list)) => list,
        Some(Err(e)) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    let config = CompareConfig {
        estimators,
        runs,
        association,
        particles,
        loop_min_gap: 40,
        slider_frames: 60,
        ..CompareConfig::default()
    };
    match compare(&source, &config, Some(&dir), &progress_lines()) {
        Ok(result) => {
            print!("{}", result.summary_table());
            println!("report written to {}", dir.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// A line on stderr at every tenth of each estimator's run, with the time
/// since the comparison started: which estimator is slow shows while it runs.
fn progress_lines() -> Progress {
    let start = Instant::now();
    Progress::Callback(Arc::new(move |e: &ProgressEvent| {
        let tenth = e.steps.div_ceil(10).max(1);
        if e.step.is_multiple_of(tenth) || e.step == e.steps {
            eprintln!(
                "{:>10} run {} step {}/{} at {:.1} s",
                e.estimator.name(),
                e.run,
                e.step,
                e.steps,
                start.elapsed().as_secs_f64()
            );
        }
    }))
}

/// The 16 x 8 m loop.
fn small_loop() -> StreamSource {
    StreamSource::Simulated(SimConfig {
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
    })
}

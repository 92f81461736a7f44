//! `diptych certify`: SE-Sync's certifiably correct pose-graph optimisation.

use crate::CliError;
#[cfg(feature = "sdp")]
use crate::args::CertifyMethod;
use crate::args::{CertifyArgs, CertifyInit};
use crate::load::{load, source_options};
use crate::output::print_json;
use diptych_certify::{Problem, Report, StaircaseOptions, Status, random_rotations, solve};
use diptych_core::{PoseGraph, Value, VarId};
use diptych_datasets::format::{Format, write_graph};
use diptych_smoother::init::{InitStrategy, initialise};
use serde::Serialize;
use std::collections::BTreeMap;
use std::time::Instant;

#[derive(Serialize)]
struct Output {
    dataset: String,
    method: &'static str,
    init: &'static str,
    dimension: usize,
    poses: usize,
    measurements: usize,
    status: Status,
    cost: f64,
    relaxation_value: f64,
    lower_bound: f64,
    relative_suboptimality_bound: f64,
    lambda_min_lower_bound: f64,
    lambda_min_estimate: Option<f64>,
    rank: usize,
    iterations: usize,
    load_s: f64,
    init_s: f64,
    optimisation_s: f64,
    verification_s: f64,
}

fn init_name(init: CertifyInit) -> &'static str {
    match init {
        CertifyInit::File => "file",
        CertifyInit::Odometry => "odometry",
        CertifyInit::Chordal => "chordal",
        CertifyInit::Random => "random",
    }
}

/// The problem, the report and the rounded poses as graph values (moved
/// rigidly so the first pose keeps its value in the graph).
pub(crate) type Certified = (Problem, Report, BTreeMap<VarId, Value>);

/// The certified solution of `graph` by the staircase from the chosen
/// initialisation.
pub(crate) fn certified(
    graph: &PoseGraph,
    init: CertifyInit,
    seed: u64,
    quiet: bool,
) -> Result<Certified, CliError> {
    let problem = Problem::from_graph(graph).map_err(|e| CliError::msg(e.to_string()))?;
    let rotations = match init {
        CertifyInit::Random => random_rotations(problem.dim(), problem.poses(), seed),
        other => {
            let strategy = match other {
                CertifyInit::File => InitStrategy::File,
                CertifyInit::Odometry => InitStrategy::Odometry,
                _ => InitStrategy::Chordal,
            };
            let (values, _) =
                initialise(graph, strategy).map_err(|e| CliError::msg(e.to_string()))?;
            problem
                .rotations_of(&values.to_map())
                .map_err(|e| CliError::msg(e.to_string()))?
        }
    };
    let options = StaircaseOptions {
        seed,
        ..StaircaseOptions::default()
    };
    let report = solve(&problem, &rotations, &options, &mut |line| {
        if !quiet {
            eprintln!("{line}");
        }
    })
    .map_err(|e| CliError::msg(e.to_string()))?;
    let anchor = graph.values.get(&VarId::Pose(problem.ids()[0]));
    let values = problem.to_values(&report.poses, anchor);
    Ok((problem, report, values))
}

/// The solution of `graph` by the exact SDP (no initialisation).
#[cfg(feature = "sdp")]
fn exact_sdp(graph: &PoseGraph, quiet: bool) -> Result<Certified, CliError> {
    use diptych_certify::sdp::{SdpOptions, check_size, solve_sdp};
    let problem = Problem::from_graph(graph).map_err(|e| CliError::msg(e.to_string()))?;
    check_size(&problem).map_err(|e| CliError::msg(e.to_string()))?;
    if !quiet {
        eprintln!(
            "exact SDP of order {} on clarabel",
            problem.dim() * problem.poses()
        );
    }
    let report =
        solve_sdp(&problem, &SdpOptions::default()).map_err(|e| CliError::msg(e.to_string()))?;
    let anchor = graph.values.get(&VarId::Pose(problem.ids()[0]));
    let values = problem.to_values(&report.poses, anchor);
    Ok((problem, report, values))
}

/// The chosen method's solution, its name and the initialisation used.
fn solve_with_method(
    graph: &PoseGraph,
    args: &CertifyArgs,
) -> Result<(Certified, &'static str, &'static str), CliError> {
    #[cfg(feature = "sdp")]
    if matches!(args.method, CertifyMethod::Sdp) {
        return Ok((exact_sdp(graph, args.quiet)?, "sdp", "none"));
    }
    let solved = certified(graph, args.init, args.seed, args.quiet)?;
    Ok((solved, "staircase", init_name(args.init)))
}

pub fn run(args: &CertifyArgs) -> Result<(), CliError> {
    let start = Instant::now();
    let loaded = load(&args.dataset, &source_options(&args.dataset))?;
    let mut graph = loaded.to_graph()?;
    let load_s = start.elapsed().as_secs_f64();
    let init_start = Instant::now();
    let ((problem, report, values), method, init) = solve_with_method(&graph, args)?;
    let init_s = init_start.elapsed().as_secs_f64() - report.optimisation_s - report.verification_s;
    if let Some(path) = &args.output {
        graph.values = values;
        let format = Format::from_extension(path).unwrap_or(Format::G2o);
        write_graph(path, &graph, format)?;
    }
    let out = Output {
        dataset: loaded.name.clone(),
        method,
        init,
        dimension: problem.dim(),
        poses: problem.poses(),
        measurements: problem.measurements().len(),
        status: report.status,
        cost: report.cost,
        relaxation_value: report.relaxation_value,
        lower_bound: report.lower_bound,
        relative_suboptimality_bound: report.relative_suboptimality_bound,
        lambda_min_lower_bound: -report.proven_shift,
        lambda_min_estimate: report.lambda_min_estimate,
        rank: report.rank,
        iterations: report.iterations,
        load_s,
        init_s,
        optimisation_s: report.optimisation_s,
        verification_s: report.verification_s,
    };
    if args.json {
        return print_json(&out);
    }
    let status = match out.status {
        Status::Certified => "certified",
        Status::NotCertified => "not certified",
    };
    let how = match out.method {
        "sdp" => "by the exact SDP".to_string(),
        _ => format!("from {} init", out.init),
    };
    outln!(
        "{}: {} SE{} poses, {} measurements, {how}: {status}",
        out.dataset,
        out.poses,
        out.dimension,
        out.measurements,
    );
    outln!("  SE-Sync cost          {:.9e}", out.cost);
    outln!("  relaxation value      {:.9e}", out.relaxation_value);
    outln!("  lower bound           {:.9e}", out.lower_bound);
    outln!(
        "  suboptimality bound   {:.3e} (relative)",
        out.relative_suboptimality_bound
    );
    outln!(
        "  lambda_min(S)         > {:.3e}{}",
        out.lambda_min_lower_bound,
        out.lambda_min_estimate
            .map(|v| format!(" (estimate {v:.3e})"))
            .unwrap_or_default()
    );
    outln!("  rank                  {}", out.rank);
    outln!(
        "  time                  {:.3} s optimisation, {:.3} s verification",
        out.optimisation_s,
        out.verification_s
    );
    Ok(())
}

//! `diptych optimize`: batch Gauss-Newton, LM or Dogleg on a pose graph.

use crate::CliError;
use crate::args::{CertifyInit, InitChoice, LinearSolverChoice, OptimizeArgs, SolverChoice};
use crate::commands::certify::certified;
use crate::load::{load, source_options};
use crate::output::print_json;
use diptych_datasets::format::{Format, write_graph};
use diptych_datasets::tum::{trajectory_from_graph, write_trajectory_file};
use diptych_eval::{Certification, CertifyMethod};
use diptych_smoother::init::{InitStrategy, initialise};
use diptych_smoother::marginals::marginal_covariances;
use diptych_smoother::{
    DoglegParams, Key, LevenbergMarquardtParams, LinearSolverKind, Method, Problem, RobustKernel,
    SolveReport, SolverOptions, optimize_with_observer,
};
use serde::Serialize;
use std::time::Instant;

#[derive(Serialize)]
struct Marginal {
    variable: String,
    covariance: Vec<Vec<f64>>,
}

#[derive(Serialize)]
struct Report {
    dataset: String,
    solver: &'static str,
    init: String,
    kernel: Option<String>,
    variables: usize,
    factors: usize,
    initial_cost: f64,
    final_cost: f64,
    chi2: f64,
    iterations: usize,
    converged: bool,
    termination: String,
    load_s: f64,
    init_s: f64,
    solve_s: f64,
    linearize_s: f64,
    linear_solve_s: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    marginals: Option<Vec<Marginal>>,
}

fn method(choice: SolverChoice) -> Method {
    match choice {
        SolverChoice::Gn => Method::GaussNewton,
        SolverChoice::Lm => Method::LevenbergMarquardt(LevenbergMarquardtParams::default()),
        SolverChoice::Dogleg => Method::Dogleg(DoglegParams::default()),
    }
}

fn linear_solver(choice: LinearSolverChoice) -> LinearSolverKind {
    match choice {
        LinearSolverChoice::Cholesky => LinearSolverKind::Cholesky,
        LinearSolverChoice::Ldlt => LinearSolverKind::Ldlt,
        LinearSolverChoice::Qr => LinearSolverKind::Qr,
        LinearSolverChoice::Dense => LinearSolverKind::Dense,
    }
}

fn strategy(choice: InitChoice) -> InitStrategy {
    match choice {
        InitChoice::Auto => InitStrategy::Auto,
        InitChoice::File => InitStrategy::File,
        InitChoice::Odometry => InitStrategy::Odometry,
        InitChoice::Chordal => InitStrategy::Chordal,
        InitChoice::Incremental => InitStrategy::Incremental,
        InitChoice::Certified => InitStrategy::Chordal,
    }
}

pub fn run(args: &OptimizeArgs) -> Result<(), CliError> {
    let start = Instant::now();
    let loaded = load(&args.dataset, &source_options(&args.dataset))?;
    let mut graph = loaded.to_graph()?;
    let load_s = start.elapsed().as_secs_f64();
    let kernel = args
        .kernel
        .as_deref()
        .map(str::parse::<RobustKernel>)
        .transpose()
        .map_err(|e| CliError::msg(e.to_string()))?;
    let init_start = Instant::now();
    let (values, chosen) = if matches!(args.init, InitChoice::Certified) {
        let Certification { report, values, .. } = certified(
            &graph,
            CertifyMethod::Staircase,
            CertifyInit::Chordal,
            0,
            args.quiet,
        )?;
        if !args.quiet {
            eprintln!(
                "certified start: SE-Sync cost {:.9e}, relative suboptimality bound {:.2e}",
                report.cost, report.relative_suboptimality_bound
            );
        }
        let mut start = graph.clone();
        start.values = values;
        let (values, _) =
            initialise(&start, InitStrategy::File).map_err(|e| CliError::msg(e.to_string()))?;
        (values, "certified".to_string())
    } else {
        let (values, chosen) =
            initialise(&graph, strategy(args.init)).map_err(|e| CliError::msg(e.to_string()))?;
        (values, format!("{chosen:?}").to_lowercase())
    };
    let mut problem = Problem::from_graph_with_kernel(&graph, kernel)
        .map_err(|e| CliError::msg(e.to_string()))?;
    problem
        .set_values(&values)
        .map_err(|e| CliError::msg(e.to_string()))?;
    let init_s = init_start.elapsed().as_secs_f64();
    let mut options = SolverOptions {
        method: method(args.solver),
        linear_solver: linear_solver(args.linear_solver),
        ..SolverOptions::default()
    };
    options.stopping.max_iterations = args.max_iters;
    let quiet = args.quiet;
    let report: SolveReport = optimize_with_observer(&mut problem, &options, &mut |record| {
        if !quiet {
            eprintln!(
                "iteration {:>3}  cost {:.9e}  step {:.3e}{}{}  {:.3} s",
                record.iteration,
                record.cost,
                record.step_norm,
                record
                    .lambda
                    .map(|l| format!("  lambda {l:.1e}"))
                    .unwrap_or_default(),
                record
                    .radius
                    .map(|r| format!("  radius {r:.2e}"))
                    .unwrap_or_default(),
                record.time_s
            );
        }
    })
    .map_err(|e| CliError::msg(format!("{}: {e}", loaded.name)))?;

    let marginals = if args.marginals {
        let keys: Vec<Key> = problem.values().keys().collect();
        let covariances =
            marginal_covariances(&problem, &keys).map_err(|e| CliError::msg(e.to_string()))?;
        Some(
            covariances
                .into_iter()
                .map(|(key, cov)| Marginal {
                    variable: key.to_string(),
                    covariance: cov
                        .row_iter()
                        .map(|r| r.iter().copied().collect())
                        .collect(),
                })
                .collect(),
        )
    } else {
        None
    };

    graph.values = problem.values().to_map();
    if let Some(path) = &args.output {
        let format = Format::from_extension(path).unwrap_or(Format::G2o);
        write_graph(path, &graph, format)?;
    }
    if let Some(path) = &args.tum {
        write_trajectory_file(path, &trajectory_from_graph(&graph)?)?;
    }

    let out = Report {
        dataset: loaded.name.clone(),
        solver: options.method.name(),
        init: chosen,
        kernel: args.kernel.clone(),
        variables: report.variables,
        factors: report.factors,
        initial_cost: report.initial_cost,
        final_cost: report.final_cost,
        chi2: report.chi2(),
        iterations: report.iterations,
        converged: report.converged,
        termination: format!("{:?}", report.termination).to_lowercase(),
        load_s,
        init_s,
        solve_s: report.timings.total_s,
        linearize_s: report.timings.linearize_s,
        linear_solve_s: report.timings.linear_solve_s,
        marginals,
    };
    if args.json {
        return print_json(&out);
    }
    outln!(
        "{}: {} variables, {} factors; {} from {} init: cost {:.9} -> {:.9} (chi2 {:.6}) in {} iterations, {} ({:.3} s)",
        out.dataset,
        out.variables,
        out.factors,
        out.solver,
        out.init,
        out.initial_cost,
        out.final_cost,
        out.chi2,
        out.iterations,
        if out.converged {
            "converged"
        } else {
            "not converged"
        },
        out.solve_s
    );
    if let Some(marginals) = &out.marginals {
        outln!(
            "  marginal covariances of {} variables (see --json)",
            marginals.len()
        );
    }
    Ok(())
}

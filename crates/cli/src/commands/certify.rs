//! `diptych certify`: SE-Sync's certifiably correct pose-graph optimisation
//! (`diptych_eval::certification`).

use crate::CliError;
#[cfg(feature = "sdp")]
use crate::args::CertifyMethod as MethodChoice;
use crate::args::{CertifyArgs, CertifyInit as InitChoice};
use crate::load::{load, source_options};
use crate::output::print_json;
use diptych_certify::Status;
use diptych_core::PoseGraph;
use diptych_datasets::format::{Format, write_graph};
use diptych_eval::{Certification, CertifyFigures, CertifyInit, CertifyMethod, certify_graph};
use serde::Serialize;
use std::time::Instant;

#[derive(Serialize)]
struct Output {
    dataset: String,
    #[serde(flatten)]
    figures: CertifyFigures,
    load_s: f64,
}

fn init_of(choice: InitChoice) -> CertifyInit {
    match choice {
        InitChoice::File => CertifyInit::File,
        InitChoice::Odometry => CertifyInit::Odometry,
        InitChoice::Chordal => CertifyInit::Chordal,
        InitChoice::Random => CertifyInit::Random,
    }
}

/// The certified solution of `graph` by `method` from `init`, progress on
/// stderr unless `quiet`.
pub(crate) fn certified(
    graph: &PoseGraph,
    method: CertifyMethod,
    init: InitChoice,
    seed: u64,
    quiet: bool,
) -> Result<Certification, CliError> {
    certify_graph(graph, method, init_of(init), seed, &mut |line| {
        if !quiet {
            eprintln!("{line}");
        }
    })
    .map_err(|e| CliError::msg(e.to_string()))
}

#[cfg(feature = "sdp")]
fn method_of(args: &CertifyArgs) -> CertifyMethod {
    match args.method {
        MethodChoice::Staircase => CertifyMethod::Staircase,
        MethodChoice::Sdp => CertifyMethod::Sdp,
    }
}

#[cfg(not(feature = "sdp"))]
fn method_of(_: &CertifyArgs) -> CertifyMethod {
    CertifyMethod::Staircase
}

pub fn run(args: &CertifyArgs) -> Result<(), CliError> {
    let start = Instant::now();
    let loaded = load(&args.dataset, &source_options(&args.dataset))?;
    let mut graph = loaded.to_graph()?;
    let load_s = start.elapsed().as_secs_f64();
    let solved = certified(&graph, method_of(args), args.init, args.seed, args.quiet)?;
    if let Some(path) = &args.output {
        graph.values = solved.values;
        let format = Format::from_extension(path).unwrap_or(Format::G2o);
        write_graph(path, &graph, format)?;
    }
    let out = Output {
        dataset: loaded.name.clone(),
        figures: solved.figures,
        load_s,
    };
    if args.json {
        return print_json(&out);
    }
    let f = &out.figures;
    let status = match f.status {
        Status::Certified => "certified",
        Status::NotCertified => "not certified",
    };
    let how = match f.method {
        "sdp" => "by the exact SDP".to_string(),
        _ => format!("from {} init", f.init),
    };
    outln!(
        "{}: {} SE{} poses, {} measurements, {how}: {status}",
        out.dataset,
        f.poses,
        f.dimension,
        f.measurements,
    );
    outln!("  SE-Sync cost          {:.9e}", f.cost);
    outln!("  relaxation value      {:.9e}", f.relaxation_value);
    outln!("  lower bound           {:.9e}", f.lower_bound);
    outln!(
        "  suboptimality bound   {:.3e} (relative)",
        f.relative_suboptimality_bound
    );
    outln!(
        "  lambda_min(S)         > {:.3e}{}",
        f.lambda_min_lower_bound,
        f.lambda_min_estimate
            .map(|v| format!(" (estimate {v:.3e})"))
            .unwrap_or_default()
    );
    outln!("  rank                  {}", f.rank);
    outln!(
        "  time                  {:.3} s optimisation, {:.3} s verification",
        f.optimisation_s,
        f.verification_s
    );
    Ok(())
}

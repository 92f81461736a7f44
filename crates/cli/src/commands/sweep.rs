//! `diptych sweep`: the comparisons of a plan, all of them or one shard, and
//! the merge of the shards (`diptych_eval::sweep`).

use crate::CliError;
use crate::args::{SweepArgs, SweepCommand};
use diptych_eval::Progress;
use diptych_eval::sweep::{
    Cell, Plan, Shard, ShardFile, cell_dir, merge, read_shards, run_shard, write_merged,
};
use indicatif::MultiProgress;
use std::path::Path;

fn failed(e: impl std::fmt::Display) -> CliError {
    CliError::msg(e.to_string())
}

pub fn run(args: &SweepArgs) -> Result<(), CliError> {
    match (&args.merge, &args.plan, &args.out) {
        (Some(SweepCommand::Merge { dir }), _, _) => merge_dir(dir),
        (None, Some(plan), Some(out)) => run_plan(plan, out, args.shard, args.quiet),
        _ => Err(CliError::msg(
            "usage: diptych sweep PLAN --out DIR [--shard I/N], or diptych sweep merge DIR",
        )),
    }
}

fn run_plan(
    plan_path: &Path,
    out: &Path,
    shard: Option<Shard>,
    quiet: bool,
) -> Result<(), CliError> {
    let plan = Plan::read(plan_path).map_err(failed)?;
    let base = plan_path.parent().unwrap_or(Path::new(""));
    let progress = if quiet {
        Progress::Quiet
    } else {
        Progress::Bars(MultiProgress::new())
    };
    let cells = plan.cells().len();
    let announce = |c: usize, cell: &Cell, runs: &[usize]| {
        if !quiet {
            eprintln!(
                "{} ({} of {cells}): {}, {} association, noise scale {}, {} particles: {} run(s)",
                cell_dir(c),
                c + 1,
                cell.source,
                cell.association,
                cell.noise_scale,
                cell.particles,
                runs.len()
            );
        }
    };
    let file = run_shard(
        &plan,
        base,
        shard.unwrap_or(Shard::ALL),
        &progress,
        announce,
    )
    .map_err(failed)?;
    let (path, text) = file.write(out).map_err(failed)?;
    let units: usize = file
        .cells
        .iter()
        .map(|c| c.part.runs.len() / c.part.config.estimators.len())
        .sum();
    outln!(
        "shard {}: {units} of {} (cell, run) units: {}",
        file.shard,
        cells * plan.runs,
        path.display()
    );
    if shard.is_none() {
        let again = ShardFile::parse(&path, &text).map_err(failed)?;
        let merged = merge(vec![(path, again)]).map_err(failed)?;
        let dir = write_merged(out, &merged).map_err(failed)?;
        outln!("merged {cells} cell(s): {}", dir.display());
        outln!("report: {}", dir.join("report.html").display());
    }
    Ok(())
}

fn merge_dir(dir: &Path) -> Result<(), CliError> {
    let shards = read_shards(dir).map_err(failed)?;
    let count = shards.len();
    let merged = merge(shards).map_err(failed)?;
    let target = write_merged(dir, &merged).map_err(failed)?;
    outln!(
        "merged {count} shard(s), {} cell(s): {}",
        merged.results.len(),
        target.display()
    );
    outln!("report: {}", target.join("report.html").display());
    Ok(())
}

//! Reproduction 5: iSAM2's per-step time against a batch re-solve of the
//! graph so far, on M3500 (a 2D pose graph) and Victoria Park (2D poses and
//! landmarks). Writes, under `isam2-step-time/`, for each dataset
//! `<stem>_isam2_steps.csv`, `<stem>_batch_resolves.csv` and
//! `<stem>_step_time.svg` (stems `m3500`, `victoria_park`), and one
//! `summary.json` for both.

use crate::{AnyResult, COLOURS, Options, create_dir, describe, millis, register_font, stats_json};
use diptych::core::graph_ops::{factor_variables, initialise_by_chaining};
use diptych::core::{PoseGraph, Value, VarId};
use diptych::smoother::isam2::{Isam2Params, ReplayOptions, ReplayStep, replay_graph_with};
use diptych::smoother::{Problem, SolverOptions, optimize};
use plotters::prelude::*;
use serde_json::json;
use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::fs;
use std::path::Path;
use std::time::Instant;

/// One dataset of the reproduction.
struct Case {
    /// Embedded dataset name.
    name: &'static str,
    /// Prefix of the output files.
    stem: &'static str,
    /// Name in the figure's caption.
    title: &'static str,
    /// A batch re-solve after every this many poses (and after the last).
    every: usize,
    /// Replay only the first this many poses (all if `None`).
    poses: Option<usize>,
}

/// The datasets: full runs re-solve every 100th pose; `--fast` re-solves
/// every 500th pose of M3500 and every 300th of the first 600 poses of
/// Victoria Park, to stay a smoke test.
fn cases(fast: bool) -> [Case; 2] {
    [
        Case {
            name: "m3500",
            stem: "m3500",
            title: "M3500",
            every: if fast { 500 } else { 100 },
            poses: None,
        },
        Case {
            name: "victoria-park",
            stem: "victoria_park",
            title: "Victoria Park",
            every: if fast { 300 } else { 100 },
            poses: fast.then_some(600),
        },
    ]
}

/// A batch re-solve of the graph of the first `poses` poses.
struct BatchSolve {
    poses: usize,
    variables: usize,
    factors: usize,
    /// Problem construction and Levenberg-Marquardt, s.
    time_s: f64,
    iterations: usize,
    initial_cost: f64,
    final_cost: f64,
    converged: bool,
}

/// The poses of `graph` in id order (the order the replay feeds them).
fn poses_of(graph: &PoseGraph) -> Vec<VarId> {
    graph
        .values
        .keys()
        .copied()
        .filter(|k| matches!(k, VarId::Pose(_)))
        .collect()
}

/// The subgraph on the first `count` of `poses`: the factors whose poses
/// are all among them, and the landmarks those factors observe (a landmark
/// enters once a kept pose observes it). Values come from `known` where it
/// has them (the previous re-solve, or the file) and are chained from the
/// measurements elsewhere.
fn subgraph(
    graph: &PoseGraph,
    poses: &[VarId],
    count: usize,
    known: &BTreeMap<VarId, Value>,
) -> PoseGraph {
    let kept: BTreeSet<VarId> = poses[..count].iter().copied().collect();
    let inside = |v: &VarId| !matches!(v, VarId::Pose(_)) || kept.contains(v);
    let factors: Vec<_> = graph
        .factors
        .iter()
        .filter(|f| {
            let (a, b) = factor_variables(&f.kind);
            inside(&a) && b.is_none_or(|b| inside(&b))
        })
        .cloned()
        .collect();
    let used: BTreeSet<VarId> = factors
        .iter()
        .flat_map(|f| {
            let (a, b) = factor_variables(&f.kind);
            std::iter::once(a).chain(b)
        })
        .chain(kept.iter().copied())
        .collect();
    let mut sub = PoseGraph {
        values: known
            .iter()
            .filter(|(k, _)| used.contains(k))
            .map(|(k, v)| (*k, *v))
            .collect(),
        factors,
        ground_truth: None,
        fixed: graph.fixed.intersection(&used).copied().collect(),
    };
    for fixed in &sub.fixed {
        if let Some(v) = graph.values.get(fixed) {
            sub.values.insert(*fixed, *v);
        }
    }
    initialise_by_chaining(&mut sub);
    sub
}

/// Re-solves the growing graph at each of `sizes` (pose counts), each warm
/// started from the previous solution.
fn batch_resolves(graph: &PoseGraph, sizes: &[usize]) -> AnyResult<Vec<BatchSolve>> {
    let poses = poses_of(graph);
    let mut previous = BTreeMap::new();
    let mut solves = Vec::with_capacity(sizes.len());
    for &count in sizes {
        let sub = subgraph(graph, &poses, count, &previous);
        let t = Instant::now();
        let mut problem = Problem::from_graph(&sub)?;
        let report = optimize(&mut problem, &SolverOptions::default())?;
        let time_s = t.elapsed().as_secs_f64();
        previous = problem.values().to_map();
        solves.push(BatchSolve {
            poses: count,
            variables: sub.values.len(),
            factors: sub.factors.len(),
            time_s,
            iterations: report.iterations,
            initial_cost: report.initial_cost,
            final_cost: report.final_cost,
            converged: report.converged,
        });
    }
    Ok(solves)
}

fn write_step_csv(path: &Path, steps: &[ReplayStep]) -> AnyResult<()> {
    let mut csv = String::from(
        "step,factors_added,time_ms,variables_relinearized,cliques_reeliminated,cliques\n",
    );
    for s in steps {
        writeln!(
            csv,
            "{},{},{:.6},{},{},{}",
            s.step,
            s.factors_added,
            s.time_s * 1e3,
            s.variables_relinearized,
            s.cliques_reeliminated,
            s.cliques
        )?;
    }
    fs::write(path, csv)?;
    Ok(())
}

fn write_batch_csv(path: &Path, solves: &[BatchSolve], steps: &[ReplayStep]) -> AnyResult<()> {
    let mut csv = String::from(
        "poses,variables,factors,batch_ms,iterations,initial_cost,final_cost,converged,isam2_step_ms,isam2_cumulative_ms\n",
    );
    for b in solves {
        let (step_ms, cumulative_ms) = isam2_at(steps, b.poses);
        writeln!(
            csv,
            "{},{},{},{:.3},{},{:.6},{:.6},{},{:.6},{:.3}",
            b.poses,
            b.variables,
            b.factors,
            b.time_s * 1e3,
            b.iterations,
            b.initial_cost,
            b.final_cost,
            b.converged,
            step_ms,
            cumulative_ms
        )?;
    }
    fs::write(path, csv)?;
    Ok(())
}

/// iSAM2's time of step `poses` and its total over steps `1..=poses`, ms.
fn isam2_at(steps: &[ReplayStep], poses: usize) -> (f64, f64) {
    let upto = &steps[..poses.min(steps.len())];
    let step = upto.last().map_or(f64::NAN, |s| s.time_s * 1e3);
    let total = upto.iter().map(|s| s.time_s).sum::<f64>() * 1e3;
    (step, total)
}

/// The cumulative time a batch re-solve after every step would take, s,
/// interpolating the measured re-solve times linearly in the pose count
/// (and from zero before the first re-solve). An estimate, not a measurement.
fn batch_every_step_estimate(solves: &[BatchSolve], steps: usize) -> f64 {
    let mut knots = vec![(0.0, 0.0)];
    knots.extend(solves.iter().map(|b| (b.poses as f64, b.time_s)));
    (1..=steps)
        .map(|k| {
            let k = k as f64;
            knots.windows(2).find(|w| k <= w[1].0).map_or(0.0, |w| {
                let (x0, y0) = w[0];
                let (x1, y1) = w[1];
                y0 + (y1 - y0) * (k - x0) / (x1 - x0)
            })
        })
        .sum()
}

/// Reproduction 5 of the plan: iSAM2 per-step time against a batch
/// re-solve, on M3500 and Victoria Park.
pub(crate) fn run(options: &Options) -> AnyResult<()> {
    let dir = create_dir(options, "isam2-step-time")?;
    let mut datasets = serde_json::Map::new();
    for case in cases(options.fast) {
        datasets.insert(case.name.to_string(), run_case(&case, &dir)?);
    }
    let summary = json!({
        "isam2_params": "default, GTSAM's (relinearise threshold 0.1, check every 10 steps, wildfire 0.001, no model error test)",
        "batch": "Levenberg-Marquardt (default SolverOptions), warm started from the previous re-solve",
        "fast": options.fast,
        "datasets": datasets,
    });
    fs::write(
        dir.join("summary.json"),
        serde_json::to_string_pretty(&summary)?,
    )?;
    Ok(())
}

/// Replays one dataset, re-solves it in batch at its sizes, writes its
/// files and prints its table; returns its summary.
fn run_case(case: &Case, dir: &Path) -> AnyResult<serde_json::Value> {
    let (full, _warnings) = diptych::datasets::embedded::read(case.name)?;
    let graph = match case.poses {
        Some(count) => {
            let poses = poses_of(&full);
            subgraph(&full, &poses, count.min(poses.len()), &full.values)
        }
        None => full,
    };
    let mut steps = Vec::new();
    let replay = replay_graph_with(
        &graph,
        &Isam2Params::default(),
        &ReplayOptions::default(),
        &mut |s| steps.push(s.clone()),
    )?;
    let total = steps.len();
    let mut sizes: Vec<usize> = (case.every..=total).step_by(case.every).collect();
    if sizes.last() != Some(&total) {
        sizes.push(total);
    }
    let solves = batch_resolves(&graph, &sizes)?;

    write_step_csv(&dir.join(format!("{}_isam2_steps.csv", case.stem)), &steps)?;
    write_batch_csv(
        &dir.join(format!("{}_batch_resolves.csv", case.stem)),
        &solves,
        &steps,
    )?;
    plot_step_times(
        &dir.join(format!("{}_step_time.svg", case.stem)),
        case.title,
        &steps,
        &solves,
    )?;

    let all = millis(steps.iter().map(|s| s.time_s));
    let relin = millis(
        steps
            .iter()
            .filter(|s| s.variables_relinearized > 0)
            .map(|s| s.time_s),
    );
    let plain = millis(
        steps
            .iter()
            .filter(|s| s.variables_relinearized == 0)
            .map(|s| s.time_s),
    );
    let at_sizes: Vec<f64> = solves.iter().map(|b| isam2_at(&steps, b.poses).0).collect();
    let batch = millis(solves.iter().map(|b| b.time_s));
    let last = solves.last().ok_or("no batch solve")?;
    let landmarks = graph
        .values
        .keys()
        .filter(|k| !matches!(k, VarId::Pose(_)))
        .count();
    let every_step = batch_every_step_estimate(&solves, total);
    print_table(
        case,
        &solves,
        &steps,
        &all,
        &relin,
        &plain,
        replay.final_cost,
    );
    println!(
        "isam2 total {:.3} s; a batch re-solve after every step would take about {every_step:.1} s (interpolated)",
        replay.total_s
    );
    Ok(json!({
        "poses": total,
        "landmarks": landmarks,
        "factors": graph.factors.len(),
        "resolve_every": case.every,
        "isam2_step_ms": stats_json(&all),
        "isam2_relinearising_step_ms": stats_json(&relin),
        "isam2_other_step_ms": stats_json(&plain),
        "isam2_total_s": replay.total_s,
        "isam2_final_cost": replay.final_cost,
        "isam2_step_ms_at_resolve_sizes": stats_json(&at_sizes),
        "batch_resolve_ms": stats_json(&batch),
        "batch_total_s": batch.iter().sum::<f64>() / 1e3,
        "batch_every_step_estimate_s": every_step,
        "batch_final_cost_full_graph": last.final_cost,
        "batch_full_graph_ms": last.time_s * 1e3,
        "batch_full_graph_iterations": last.iterations,
    }))
}

fn print_table(
    case: &Case,
    solves: &[BatchSolve],
    steps: &[ReplayStep],
    all: &[f64],
    relin: &[f64],
    plain: &[f64],
    isam2_cost: f64,
) {
    println!("== isam2-step-time ({}) ==", case.name);
    println!("    poses  batch_ms  iters  isam2_step_ms  isam2_cum_ms");
    for b in solves {
        let (step, cumulative) = isam2_at(steps, b.poses);
        println!(
            "{:>9}  {:>8.1}  {:>5}  {:>13.3}  {:>12.1}",
            b.poses,
            b.time_s * 1e3,
            b.iterations,
            step,
            cumulative
        );
    }
    let show = |name: &str, xs: &[f64]| {
        if let Some((mean, _, _, max)) = describe(xs) {
            println!("{name}: n {} mean {mean:.3} ms max {max:.3} ms", xs.len());
        }
    };
    show("isam2 all steps", all);
    show("isam2 relinearising steps", relin);
    show("isam2 other steps", plain);
    show("batch re-solves", &millis(solves.iter().map(|b| b.time_s)));
    if let Some(last) = solves.last() {
        println!(
            "final cost: isam2 {isam2_cost:.3}, batch {:.3}",
            last.final_cost
        );
    }
}

/// Every iSAM2 step time (relinearising steps highlighted) and the batch
/// re-solve times, against the step, on a logarithmic time axis.
fn plot_step_times(
    path: &Path,
    title: &str,
    steps: &[ReplayStep],
    solves: &[BatchSolve],
) -> AnyResult<()> {
    register_font()?;
    let times = steps
        .iter()
        .map(|s| s.time_s)
        .chain(solves.iter().map(|b| b.time_s));
    let y_min = times.clone().fold(f64::INFINITY, f64::min).max(1e-7) * 1e3 / 2.0;
    let y_max = times.fold(0.0, f64::max) * 1e3 * 2.0;
    let root = SVGBackend::new(path, (900, 500)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("Per-step time over {title}"), ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..steps.len() as f64, (y_min..y_max).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("step (poses so far)")
        .y_desc("time (ms)")
        .draw()?;
    let series = [
        ("iSAM2 step", COLOURS[2], false),
        ("iSAM2 step that relinearised", COLOURS[3], true),
    ];
    for (name, colour, relinearising) in series {
        let dots = steps
            .iter()
            .filter(|s| (s.variables_relinearized > 0) == relinearising)
            .map(|s| Circle::new((s.step as f64, s.time_s * 1e3), 1, colour.filled()));
        chart
            .draw_series(dots)?
            .label(name)
            .legend(move |(x, y)| Circle::new((x + 10, y), 3, colour.filled()));
    }
    let batch: Vec<(f64, f64)> = solves
        .iter()
        .map(|b| (b.poses as f64, b.time_s * 1e3))
        .collect();
    chart
        .draw_series(LineSeries::new(batch.iter().copied(), COLOURS[4]))?
        .label("batch re-solve (LM, warm start)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], COLOURS[4]));
    chart.draw_series(
        batch
            .iter()
            .map(|&p| Circle::new(p, 3, COLOURS[4].filled())),
    )?;
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE)
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

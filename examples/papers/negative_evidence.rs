//! Reproduction 2: negative information (Montemerlo, Thrun et al. 2003):
//! FastSLAM 2.0 (100 particles, maximum-likelihood association) with and
//! without negative evidence, i.e. a log-odds existence estimate per
//! landmark that falls when the landmark is in view (within the evidence
//! range) and not detected, removing it below zero. On the raw Victoria
//! Park data: landmarks in the best particle's map and ATE against GPS; on
//! the simulated park with clutter (false detections): landmarks assigned
//! to a true one (matched) and the rest (spurious). Writes
//! `negative-evidence/{results.json,results.csv,victoria_park.svg,
//! simulated_clutter.svg}`.

use crate::odometry_noise::{
    PARK_BLOCK, median, parallel_map, park_world, prefix, tick_label, victoria_park,
};
use crate::{AnyResult, COLOURS, Options, SEED, create_dir, register_font, stats_json};
use diptych::core::Association;
use diptych::core::{OnlineEstimator, Stream};
use diptych::datasets::simulator::simulate;
use diptych::eval::{ScoreSettings, score_online};
use diptych::fastslam::{FastSlam, FastSlamConfig, FastSlamVersion};
use plotters::prelude::*;
use serde_json::json;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs;
use std::path::Path;
use std::time::Instant;

/// Particles of the filter (the paper's 100).
const PARTICLES: usize = 100;

/// Gate of the landmark assignment, m (the comparison's default).
const MAP_GATE: f64 = 3.0;

/// What one mode of the reproduction runs.
struct Plan {
    /// Filter seeds on Victoria Park (seed `SEED + r`).
    victoria_seeds: usize,
    /// Steps of Victoria Park used (`None`: all 7249 scans).
    victoria_steps: Option<usize>,
    /// Mean false detections per step in simulation.
    clutter_rates: &'static [f64],
    /// Monte Carlo runs per clutter rate.
    sim_runs: usize,
    /// Block side of the simulated park, m.
    sim_block: f64,
}

const FULL: Plan = Plan {
    victoria_seeds: 5,
    victoria_steps: None,
    clutter_rates: &[0.0, 0.5, 2.0],
    sim_runs: 10,
    sim_block: PARK_BLOCK,
};

const FAST: Plan = Plan {
    victoria_seeds: 1,
    victoria_steps: Some(300),
    clutter_rates: &[1.0],
    sim_runs: 2,
    sim_block: 30.0,
};

/// FastSLAM 2.0 with maximum likelihood, with or without negative evidence
/// (default log-odds settings: evidence within the sensor's declared
/// reliable range, else its maximum range).
fn filter_config(negative_evidence: bool, seed: u64) -> FastSlamConfig {
    FastSlamConfig {
        version: FastSlamVersion::V2,
        particles: PARTICLES,
        association: Association::maximum_likelihood(),
        negative_evidence,
        seed,
        ..FastSlamConfig::default()
    }
}

/// One filter run.
struct Row {
    dataset: &'static str,
    clutter: Option<f64>,
    seed: u64,
    negative_evidence: bool,
    landmarks: usize,
    ate: Option<f64>,
    matched: Option<usize>,
    spurious: Option<usize>,
    missed: Option<usize>,
    map_rmse: Option<f64>,
    time_s: f64,
}

impl Row {
    fn json(&self) -> serde_json::Value {
        json!({
            "dataset": self.dataset,
            "clutter_rate": self.clutter,
            "seed": self.seed,
            "negative_evidence": self.negative_evidence,
            "landmarks": self.landmarks,
            "ate_rmse_m": self.ate,
            "map_matched": self.matched,
            "map_spurious": self.spurious,
            "map_missed": self.missed,
            "map_rmse_m": self.map_rmse,
            "time_s": self.time_s,
        })
    }

    fn csv(&self) -> String {
        let opt = |v: Option<String>| v.unwrap_or_default();
        format!(
            "{},{},{},{},{},{},{},{},{},{},{:.3}",
            self.dataset,
            opt(self.clutter.map(|c| c.to_string())),
            self.seed,
            self.negative_evidence,
            self.landmarks,
            opt(self.ate.map(|a| format!("{a:.4}"))),
            opt(self.matched.map(|m| m.to_string())),
            opt(self.spurious.map(|m| m.to_string())),
            opt(self.missed.map(|m| m.to_string())),
            opt(self.map_rmse.map(|a| format!("{a:.4}"))),
            self.time_s,
        )
    }
}

const CSV_HEADER: &str = "dataset,clutter_rate,seed,negative_evidence,landmarks,ate_rmse_m,map_matched,map_spurious,map_missed,map_rmse_m,time_s";

/// `filter` run over every step of `stream`; the wall-clock time, s.
fn run_filter(filter: &mut FastSlam, stream: &Stream) -> Result<f64, String> {
    filter.reset(stream).map_err(|e| e.to_string())?;
    let start = Instant::now();
    for step in &stream.steps {
        filter.step(step).map_err(|e| e.to_string())?;
    }
    Ok(start.elapsed().as_secs_f64())
}

/// The comparison's scoring of the best particle ([`score_online`]) with
/// its map gate ([`MAP_GATE`]).
fn scores(stream: &Stream, filter: &FastSlam) -> Result<diptych::eval::EstimateScore, String> {
    let settings = ScoreSettings {
        map_gate: MAP_GATE,
        ..ScoreSettings::default()
    };
    score_online(stream, filter, &settings).map_err(|e| e.to_string())
}

/// FastSLAM on Victoria Park: landmarks of the best particle and its ATE
/// against GPS as `diptych fastslam` and `diptych compare` compute it (each
/// fix paired with the path interpolated at its time, rigid alignment).
fn victoria_run(stream: &Stream, negative_evidence: bool, seed: u64) -> Result<Row, String> {
    let mut filter = FastSlam::from_stream(filter_config(negative_evidence, seed), stream)
        .map_err(|e| e.to_string())?;
    let time_s = run_filter(&mut filter, stream)?;
    let scores = scores(stream, &filter)?;
    Ok(Row {
        dataset: "victoria-park-raw",
        clutter: None,
        seed,
        negative_evidence,
        landmarks: filter.best().map().len(),
        ate: scores.ate.map(|a| a.rmse),
        matched: None,
        spurious: None,
        missed: None,
        map_rmse: None,
        time_s,
    })
}

/// FastSLAM on one simulated park with clutter, scored like the
/// comparison runner: ATE after a rigid alignment to the true poses, then
/// the map error of the aligned landmarks against the true landmarks
/// observed at least once (gated Hungarian assignment, [`MAP_GATE`]).
fn simulated_run(
    block: f64,
    clutter: f64,
    negative_evidence: bool,
    seed: u64,
) -> Result<Row, String> {
    let stream = simulate(&diptych::datasets::simulator::SimConfig {
        seed,
        ..park_world(block, 1.0, clutter)
    })
    .map_err(|e| e.to_string())?;
    let mut filter = FastSlam::from_stream(filter_config(negative_evidence, seed), &stream)
        .map_err(|e| e.to_string())?;
    let time_s = run_filter(&mut filter, &stream)?;
    let scores = scores(&stream, &filter)?;
    let ate = scores.ate.ok_or("a simulated stream has true poses")?;
    let map = scores.map.ok_or("a simulated stream has true landmarks")?;
    Ok(Row {
        dataset: "sim:park",
        clutter: Some(clutter),
        seed,
        negative_evidence,
        landmarks: filter.best().map().len(),
        ate: Some(ate.rmse),
        matched: Some(map.matched),
        spurious: Some(map.spurious),
        missed: Some(map.missed),
        map_rmse: map.rmse,
        time_s,
    })
}

/// Landmark counts of every run per `(negative evidence, "matched" or
/// "spurious")`, per clutter rate in rate order.
type ClutterCurves = BTreeMap<(bool, &'static str), Vec<(f64, Vec<f64>)>>;

/// A value of a row, for summaries.
type Field = fn(&Row) -> Option<f64>;

const FIELDS: [(&str, Field); 5] = [
    ("landmarks", |r| Some(r.landmarks as f64)),
    ("map_matched", |r| r.matched.map(|m| m as f64)),
    ("map_spurious", |r| r.spurious.map(|m| m as f64)),
    ("ate_rmse_m", |r| r.ate),
    ("map_rmse_m", |r| r.map_rmse),
];

fn values(rows: &[&Row], field: Field) -> Vec<f64> {
    rows.iter().filter_map(|r| field(r)).collect()
}

/// Summary of the rows of one group: every field's statistics.
fn group_json(rows: &[&Row]) -> serde_json::Value {
    let mut doc = serde_json::Map::new();
    for (name, field) in FIELDS {
        let v = values(rows, field);
        if !v.is_empty() {
            doc.insert(name.to_string(), stats_json(&v));
        }
    }
    serde_json::Value::Object(doc)
}

fn mean(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len().max(1) as f64
}

fn std(xs: &[f64]) -> f64 {
    crate::describe(xs).map_or(f64::NAN, |d| d.1)
}

/// Reproduction 2 of the plan: landmark counts with and without negative evidence.
pub(crate) fn run(options: &Options) -> AnyResult<()> {
    let plan = if options.fast { &FAST } else { &FULL };
    let started = Instant::now();
    let stream = prefix(victoria_park()?, plan.victoria_steps);
    let victoria_jobs: Vec<(u64, bool)> = (0..plan.victoria_seeds as u64)
        .flat_map(|r| [(SEED + r, false), (SEED + r, true)])
        .collect();
    let mut rows = Vec::new();
    for row in parallel_map(&victoria_jobs, |&(seed, ne)| {
        victoria_run(&stream, ne, seed)
    }) {
        rows.push(row?);
    }
    let sim_jobs: Vec<(f64, u64, bool)> = plan
        .clutter_rates
        .iter()
        .flat_map(|&c| {
            (0..plan.sim_runs as u64).flat_map(move |r| [(c, SEED + r, false), (c, SEED + r, true)])
        })
        .collect();
    for row in parallel_map(&sim_jobs, |&(clutter, seed, ne)| {
        simulated_run(plan.sim_block, clutter, ne, seed)
    }) {
        rows.push(row?);
    }
    let mut table = String::new();
    let mut summary = Vec::new();
    let victoria: Vec<&Row> = rows.iter().filter(|r| r.clutter.is_none()).collect();
    writeln!(
        table,
        "-- victoria-park-raw ({} steps, {} seeds) --\nnegative_evidence  landmarks_mean  landmarks_std  ate_mean_m  ate_std_m",
        stream.steps.len(),
        plan.victoria_seeds
    )?;
    for ne in [false, true] {
        let group: Vec<&Row> = victoria
            .iter()
            .copied()
            .filter(|r| r.negative_evidence == ne)
            .collect();
        let landmarks = values(&group, FIELDS[0].1);
        let ate = values(&group, FIELDS[3].1);
        writeln!(
            table,
            "{ne:>17}  {:>14.1}  {:>13.1}  {:>10.3}  {:>9.3}",
            mean(&landmarks),
            std(&landmarks),
            mean(&ate),
            std(&ate)
        )?;
        summary.push(json!({
            "dataset": "victoria-park-raw",
            "negative_evidence": ne,
            "stats": group_json(&group),
        }));
    }
    writeln!(
        table,
        "-- sim:park ({} runs per clutter rate) --\nclutter  negative_evidence  landmarks  matched  spurious  ate_mean_m",
        plan.sim_runs
    )?;
    let mut sim_curves = ClutterCurves::new();
    for &clutter in plan.clutter_rates {
        for ne in [false, true] {
            let group: Vec<&Row> = rows
                .iter()
                .filter(|r| r.clutter == Some(clutter) && r.negative_evidence == ne)
                .collect();
            let matched = values(&group, FIELDS[1].1);
            let spurious = values(&group, FIELDS[2].1);
            writeln!(
                table,
                "{clutter:>7}  {ne:>17}  {:>9.1}  {:>7.1}  {:>8.1}  {:>10.3}",
                mean(&values(&group, FIELDS[0].1)),
                mean(&matched),
                mean(&spurious),
                mean(&values(&group, FIELDS[3].1)),
            )?;
            sim_curves
                .entry((ne, "matched"))
                .or_default()
                .push((clutter, matched));
            sim_curves
                .entry((ne, "spurious"))
                .or_default()
                .push((clutter, spurious));
            summary.push(json!({
                "dataset": "sim:park",
                "clutter_rate": clutter,
                "negative_evidence": ne,
                "stats": group_json(&group),
            }));
        }
    }
    let dir = create_dir(options, "negative-evidence")?;
    let world = park_world(plan.sim_block, 1.0, 0.0);
    let doc = json!({
        "seed": SEED,
        "fast": options.fast,
        "filter": "fastslam2",
        "particles": PARTICLES,
        "association": "ml",
        "map_gate_m": MAP_GATE,
        "victoria_park": {
            "steps": stream.steps.len(),
            "seeds": plan.victoria_seeds,
            "ate": "each GPS fix paired with the pose nearest in time, rigid alignment",
        },
        "simulated": {
            "source": "sim:park",
            "block_m": plan.sim_block,
            "landmarks": match world.world.landmarks {
                diptych::datasets::simulator::LandmarkField::Uniform { count } => count,
                _ => 0,
            },
            "clutter_rates": plan.clutter_rates,
            "runs": plan.sim_runs,
        },
        "wall_time_s": started.elapsed().as_secs_f64(),
        "summary": summary,
        "rows": rows.iter().map(Row::json).collect::<Vec<_>>(),
    });
    fs::write(
        dir.join("results.json"),
        serde_json::to_string_pretty(&doc)?,
    )?;
    let csv: Vec<String> = std::iter::once(CSV_HEADER.to_string())
        .chain(rows.iter().map(Row::csv))
        .collect();
    fs::write(dir.join("results.csv"), csv.join("\n") + "\n")?;
    plot_victoria(&dir.join("victoria_park.svg"), &victoria)?;
    plot_clutter(&dir.join("simulated_clutter.svg"), &sim_curves)?;
    println!(
        "== negative-evidence (fastslam2, {PARTICLES} particles, ml association, seed {SEED}) ==\n{table}"
    );
    Ok(())
}

/// Landmarks against ATE of every Victoria Park run, one colour per setting.
fn plot_victoria(path: &Path, rows: &[&Row]) -> AnyResult<()> {
    register_font()?;
    let points: Vec<(bool, f64, f64)> = rows
        .iter()
        .filter_map(|r| r.ate.map(|a| (r.negative_evidence, r.landmarks as f64, a)))
        .collect();
    let x_max = points.iter().map(|p| p.1).fold(1.0, f64::max) * 1.15;
    let y_max = points.iter().map(|p| p.2).fold(0.1, f64::max) * 1.15;
    let root = SVGBackend::new(path, (800, 500)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Victoria Park: map size and ATE against GPS, per seed",
            ("sans-serif", 20),
        )
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..x_max, 0.0..y_max)?;
    chart
        .configure_mesh()
        .x_desc("landmarks in the best particle's map")
        .y_desc("ATE RMSE against GPS (m)")
        .x_label_formatter(&|v| tick_label(*v))
        .y_label_formatter(&|v| tick_label(*v))
        .draw()?;
    for (ne, colour, label) in [
        (false, COLOURS[0], "without negative evidence"),
        (true, COLOURS[4], "with negative evidence"),
    ] {
        chart
            .draw_series(
                points
                    .iter()
                    .filter(|p| p.0 == ne)
                    .map(|p| Circle::new((p.1, p.2), 5, colour.filled())),
            )?
            .label(label)
            .legend(move |(x, y)| Circle::new((x + 10, y), 5, colour.filled()));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerLeft)
        .background_style(WHITE)
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

/// Matched and spurious landmark counts (median over runs, whiskers from
/// the smallest to the largest) against the clutter rate, with and without
/// negative evidence (drawn slightly apart), on a logarithmic count axis
/// (counts below its bottom drawn at the bottom).
fn plot_clutter(path: &Path, curves: &ClutterCurves) -> AnyResult<()> {
    register_font()?;
    let all = curves
        .values()
        .flatten()
        .flat_map(|(_, v)| v.iter().copied());
    let y_min = all.clone().fold(f64::INFINITY, f64::min).max(1.0) / 1.5;
    let y_max = all.fold(10.0, f64::max) * 1.5;
    let x_max = curves
        .values()
        .flatten()
        .map(|(c, _)| *c)
        .fold(0.5, f64::max);
    let root = SVGBackend::new(path, (800, 500)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Simulated park with clutter: landmarks in the map",
            ("sans-serif", 20),
        )
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(-0.1 * x_max..x_max * 1.1, (y_min..y_max).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("false detections per step (mean)")
        .y_desc("landmarks: median, whiskers min to max")
        .y_label_formatter(&|v| tick_label(*v))
        .draw()?;
    for (&(ne, kind), curve) in curves {
        let colour = if ne { COLOURS[4] } else { COLOURS[0] };
        let dx = if ne { 0.015 } else { -0.015 } * x_max;
        let style = if kind == "matched" {
            colour.stroke_width(2)
        } else {
            colour.stroke_width(1)
        };
        let label = format!(
            "{kind}, {} negative evidence",
            if ne { "with" } else { "without" }
        );
        chart
            .draw_series(LineSeries::new(
                curve.iter().map(|(c, v)| (c + dx, median(v).max(y_min))),
                style,
            ))?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
        chart.draw_series(curve.iter().map(|(c, v)| {
            let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            PathElement::new(
                vec![(c + dx, lo.max(y_min)), (c + dx, hi.max(y_min))],
                style,
            )
        }))?;
        let centres = curve.iter().map(|(c, v)| (c + dx, median(v).max(y_min)));
        if kind == "matched" {
            chart.draw_series(centres.map(|p| Circle::new(p, 4, colour.filled())))?;
        } else {
            chart.draw_series(centres.map(|p| TriangleMarker::new(p, 5, colour.filled())))?;
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE)
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

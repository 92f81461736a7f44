//! Reproduction 1: position error against added odometry noise (Montemerlo,
//! Thrun et al. 2003, figure 6): FastSLAM 1.0 and 2.0 (100 particles,
//! maximum-likelihood association) against EKF-SLAM (maximum likelihood
//! with mutual exclusion), on the raw Victoria Park data scored against GPS
//! and on a simulated park world scored against ground truth. Writes
//! `odometry-noise/{results.json,results.csv,ate_vs_noise_victoria_park.svg,
//! ate_vs_noise_simulated.svg}`.
//!
//! Adding odometry noise by a factor `s` multiplies the standard deviations
//! of the motion noise the estimators assume by `s`, and those of the noise
//! actually in the controls too:
//! - simulation: the odometry increments are drawn with `s` times the
//!   nominal standard deviations and declare that noise. The true path is
//!   the commanded route whatever `s`, and the landmarks and detections of
//!   run `r` are the same at every `s` (the simulator's random streams are
//!   separate), so the levels differ in the odometry noise alone;
//! - Victoria Park: every 40 Hz speed and steering sample gets independent
//!   zero-mean Gaussian noise of `s^2 - 1` times its declared variance
//!   ([`perturbed`], seeded per draw), and the declared standard deviations
//!   are multiplied by `s`: if the recorded samples carry the declared
//!   noise, the total is `s` times it, as assumed.

use crate::{AnyResult, COLOURS, Options, SEED, create_dir, describe, register_font, stats_json};
use diptych::core::Association;
use diptych::core::{Sensor, SensorKind, Stream};
use diptych::datasets::simulator::{ControlKind, LandmarkField, Route, SimConfig, SimWorld};
use diptych::eval::source::perturbed;
use diptych::eval::{
    CompareConfig, ComparisonResult, EstimatorKind, Progress, StreamSource, run_comparison,
};
use diptych::models::{AckermannModel, AnyMotionModel};
use nalgebra::Matrix2;
use plotters::prelude::*;
use serde_json::json;
use std::collections::BTreeMap;
use std::f64::consts::FRAC_PI_2;
use std::fmt::Write as _;
use std::fs;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// The estimators compared, in table order.
const ESTIMATORS: [EstimatorKind; 3] = [
    EstimatorKind::FastSlam1,
    EstimatorKind::FastSlam2,
    EstimatorKind::Ekf,
];

/// Particles of both FastSLAM versions (the paper's 100).
const PARTICLES: usize = 100;

/// What one mode of the reproduction runs.
struct Plan {
    /// Noise factors `s` on Victoria Park.
    victoria_scales: &'static [f64],
    /// Independent noise draws per factor on Victoria Park (at `s = 1` the
    /// data are the recording itself, so only the filters' seeds differ
    /// between draws and the deterministic EKF runs once).
    victoria_draws: usize,
    /// Steps of Victoria Park used (`None`: all 7249 scans).
    victoria_steps: Option<usize>,
    /// Noise factors `s` in simulation.
    sim_scales: &'static [f64],
    /// Monte Carlo runs per factor in simulation.
    sim_runs: usize,
    /// Block side of the simulated park, m.
    sim_block: f64,
}

/// The full reproduction.
const FULL: Plan = Plan {
    victoria_scales: &[1.0, 2.0, 4.0, 6.0],
    victoria_draws: 2,
    victoria_steps: None,
    sim_scales: &[1.0, 2.0, 4.0, 6.0, 8.0],
    sim_runs: 10,
    sim_block: PARK_BLOCK,
};

/// The smoke test: the first 300 scans of Victoria Park, a small park.
const FAST: Plan = Plan {
    victoria_scales: &[1.0, 4.0],
    victoria_draws: 1,
    victoria_steps: Some(300),
    sim_scales: &[1.0, 4.0],
    sim_runs: 2,
    sim_block: 30.0,
};

/// Block side of the full simulated park, m (a 160 x 160 m street grid).
pub(crate) const PARK_BLOCK: f64 = 80.0;

/// Landmarks per square metre of the simulated park.
const PARK_DENSITY: f64 = 0.004;

/// Free border around the park's streets where landmarks are placed, m.
const PARK_MARGIN: f64 = 10.0;

/// A park world shaped after Victoria Park: a car at its mean speed
/// (2.6 m/s) stepping at about its scan rate (4 Hz), one lap of both tours
/// of a 2 x 2 grid of square blocks of side `block` (every street driven,
/// the inner ones in both directions, so loops close from both sides),
/// uniform point landmarks (trees) at [`PARK_DENSITY`] over the streets'
/// box grown by [`PARK_MARGIN`], and a front-facing laser detector: range
/// and bearing, 1 to 40 m, +-90 deg, standard deviations 0.25 m and 1 deg,
/// detection probability 0.8. Controls are one odometry increment per step
/// with standard deviations `odometry_scale` times the simulator's nominal
/// `[0.02 m, 0.01 m, 0.5 deg]`, applied and declared alike; `clutter_rate`
/// false detections per step (Poisson).
pub(crate) fn park_world(block: f64, odometry_scale: f64, clutter_rate: f64) -> SimConfig {
    let side = 2.0 * block + 2.0 * PARK_MARGIN;
    let nominal = SimConfig::default();
    let bearing = 1.0_f64.to_radians();
    SimConfig {
        world: SimWorld {
            name: "park".to_string(),
            route: Route::Manhattan {
                block,
                corner_radius: 8.0,
                laps: 1,
            },
            landmarks: LandmarkField::Uniform {
                count: (PARK_DENSITY * side * side).round() as usize,
            },
            margin: PARK_MARGIN,
        },
        speed: 2.6,
        dt: 0.25,
        control: ControlKind::Odometry,
        odometry_sigmas: nominal.odometry_sigmas.map(|s| s * odometry_scale),
        noise_scale: 1.0,
        sensor: Sensor {
            kind: SensorKind::RangeBearing,
            covariance: Matrix2::new(0.25 * 0.25, 0.0, 0.0, bearing * bearing),
            min_range: 1.0,
            max_range: 40.0,
            half_fov: FRAC_PI_2,
            reliable_range: None,
            detection_probability: None,
        },
        detection_probability: 0.8,
        clutter_rate,
        ..nominal
    }
}

/// The recorded Victoria Park stream.
pub(crate) fn victoria_park() -> AnyResult<Stream> {
    match StreamSource::from_name("victoria-park-raw").ok_or("no stream victoria-park-raw")?? {
        StreamSource::Recorded(stream) => Ok(stream),
        StreamSource::Simulated(_) => Err("victoria-park-raw is not a recording".into()),
    }
}

/// `stream` cut after `steps` steps, with the GPS fixes of that time span.
pub(crate) fn prefix(mut stream: Stream, steps: Option<usize>) -> Stream {
    let Some(steps) = steps.filter(|&k| k < stream.steps.len()) else {
        return stream;
    };
    stream.steps.truncate(steps);
    let end = stream.steps.last().map_or(stream.initial_time, |s| s.time);
    if let Some(truth) = &mut stream.truth {
        truth.poses.truncate(steps + 1);
        truth.associations.truncate(steps);
        truth.positions.retain(|(t, _)| *t <= end);
    }
    stream
}

/// Victoria Park with its odometry noise scaled by `scale` (see the module
/// documentation); the added noise is drawn with `seed`.
fn noisy_victoria_park(base: &Stream, scale: f64, seed: u64) -> AnyResult<Stream> {
    let mut stream = perturbed(base, scale, seed);
    match stream.motion {
        AnyMotionModel::Ackermann(model) => {
            let (sigma_speed, sigma_steering) = model.sigmas();
            stream.motion = AnyMotionModel::Ackermann(AckermannModel::new(
                *model.geometry(),
                sigma_speed * scale,
                sigma_steering * scale,
            )?);
        }
        other => return Err(format!("Victoria Park has Ackermann controls, not {other:?}").into()),
    }
    Ok(stream)
}

/// One estimator on one run at one noise factor.
struct Row {
    dataset: &'static str,
    scale: f64,
    run: usize,
    estimator: EstimatorKind,
    ate: Option<f64>,
    pairs: usize,
    landmarks: usize,
    matched: Option<usize>,
    spurious: Option<usize>,
    association: Option<f64>,
    time_s: f64,
}

impl Row {
    fn json(&self) -> serde_json::Value {
        json!({
            "dataset": self.dataset,
            "scale": self.scale,
            "run": self.run,
            "estimator": self.estimator.name(),
            "ate_rmse_m": self.ate,
            "ate_pairs": self.pairs,
            "landmarks": self.landmarks,
            "map_matched": self.matched,
            "map_spurious": self.spurious,
            "association_accuracy": self.association,
            "time_total_s": self.time_s,
        })
    }

    fn csv(&self) -> String {
        let opt = |v: Option<String>| v.unwrap_or_default();
        format!(
            "{},{},{},{},{},{},{},{},{},{},{:.3}",
            self.dataset,
            self.scale,
            self.run,
            self.estimator.name(),
            opt(self.ate.map(|a| format!("{a:.4}"))),
            self.pairs,
            self.landmarks,
            opt(self.matched.map(|m| m.to_string())),
            opt(self.spurious.map(|m| m.to_string())),
            opt(self.association.map(|a| format!("{a:.4}"))),
            self.time_s,
        )
    }
}

const CSV_HEADER: &str = "dataset,scale,run,estimator,ate_rmse_m,ate_pairs,landmarks,map_matched,map_spurious,association_accuracy,time_total_s";

/// The rows of a comparison; `run_offset` numbers its runs globally.
fn rows_of(
    result: &ComparisonResult,
    dataset: &'static str,
    scale: f64,
    run_offset: usize,
) -> Vec<Row> {
    result
        .runs
        .iter()
        .map(|r| Row {
            dataset,
            scale,
            run: run_offset + r.run,
            estimator: r.estimator,
            ate: r.metrics.ate.map(|a| a.rmse),
            pairs: r.metrics.ate.map_or(0, |a| a.pairs),
            landmarks: r.metrics.landmarks,
            matched: r.metrics.map.map(|m| m.matched),
            spurious: r.metrics.map.map(|m| m.spurious),
            association: r.metrics.association_accuracy,
            time_s: r.metrics.time.map_or(0.0, |t| t.total),
        })
        .collect()
}

fn config(estimators: Vec<EstimatorKind>, runs: usize, seed: u64) -> CompareConfig {
    CompareConfig {
        estimators,
        particles: PARTICLES,
        runs,
        seed,
        association: Association::maximum_likelihood(),
        ..CompareConfig::default()
    }
}

/// `f` of every item, on as many threads as the machine has cores, in
/// item order. The estimators' own parallel parts share one thread pool.
pub(crate) fn parallel_map<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let workers = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .clamp(1, items.len().max(1));
    let next = AtomicUsize::new(0);
    let mut done: Vec<(usize, R)> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..workers)
            .map(|_| {
                scope.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(item) = items.get(i) else { break };
                        mine.push((i, f(item)));
                    }
                    mine
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
            .collect()
    });
    done.sort_by_key(|(i, _)| *i);
    done.into_iter().map(|(_, r)| r).collect()
}

/// Every `(scale, draw)` of Victoria Park, the noisiest first (their EKF
/// runs are the longest).
fn victoria_rows(plan: &Plan) -> AnyResult<(Vec<Row>, usize)> {
    let base = prefix(victoria_park()?, plan.victoria_steps);
    let steps = base.steps.len();
    let mut jobs: Vec<(f64, usize)> = plan
        .victoria_scales
        .iter()
        .flat_map(|&s| (0..plan.victoria_draws).map(move |d| (s, d)))
        .collect();
    jobs.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    let outcomes = parallel_map(&jobs, |&(scale, draw)| -> Result<Vec<Row>, String> {
        let seed = SEED + draw as u64;
        let stream = noisy_victoria_park(&base, scale, seed).map_err(|e| e.to_string())?;
        let estimators: Vec<EstimatorKind> = ESTIMATORS
            .into_iter()
            .filter(|&k| !(k == EstimatorKind::Ekf && scale == 1.0 && draw > 0))
            .collect();
        let result = run_comparison(
            &StreamSource::Recorded(stream),
            &config(estimators, 1, seed),
            &Progress::Quiet,
        )
        .map_err(|e| e.to_string())?;
        Ok(rows_of(&result, "victoria-park-raw", scale, draw))
    });
    let mut rows = Vec::new();
    for outcome in outcomes {
        rows.extend(outcome?);
    }
    rows.sort_by(|a, b| a.scale.total_cmp(&b.scale).then(a.run.cmp(&b.run)));
    Ok((rows, steps))
}

fn simulated_rows(plan: &Plan) -> AnyResult<(Vec<Row>, usize)> {
    let mut rows = Vec::new();
    let mut steps = 0;
    for &scale in plan.sim_scales {
        let source = StreamSource::Simulated(park_world(plan.sim_block, scale, 0.0));
        let result = run_comparison(
            &source,
            &config(ESTIMATORS.to_vec(), plan.sim_runs, SEED),
            &Progress::Quiet,
        )?;
        steps = result.steps;
        rows.extend(rows_of(&result, "sim:park", scale, 0));
    }
    Ok((rows, steps))
}

/// Median of `xs` (NaN if empty).
pub(crate) fn median(xs: &[f64]) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// ATE values per estimator and scale, in scale order.
type Curves = BTreeMap<EstimatorKind, Vec<(f64, Vec<f64>)>>;

fn curves(rows: &[Row], dataset: &str) -> Curves {
    let mut out: Curves = BTreeMap::new();
    for row in rows.iter().filter(|r| r.dataset == dataset) {
        let Some(ate) = row.ate else { continue };
        let curve = out.entry(row.estimator).or_default();
        match curve.iter_mut().find(|(s, _)| *s == row.scale) {
            Some((_, values)) => values.push(ate),
            None => curve.push((row.scale, vec![ate])),
        }
    }
    for curve in out.values_mut() {
        curve.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    out
}

fn summary(curves: &Curves, table: &mut String) -> AnyResult<Vec<serde_json::Value>> {
    let mut out = Vec::new();
    writeln!(
        table,
        "scale  estimator  runs  ate_median_m  ate_mean_m  ate_std_m  ate_min_m  ate_max_m"
    )?;
    for (kind, curve) in curves {
        for (scale, values) in curve {
            let (mean, std, min, max) = describe(values).ok_or("no ATE")?;
            let med = median(values);
            writeln!(
                table,
                "{scale:>5}  {:<9}  {:>4}  {med:>12.3}  {mean:>10.3}  {std:>9.3}  {min:>9.3}  {max:>9.3}",
                kind.name(),
                values.len()
            )?;
            out.push(json!({
                "scale": scale,
                "estimator": kind.name(),
                "ate_rmse_m": stats_json(values),
                "ate_rmse_median_m": med,
            }));
        }
    }
    Ok(out)
}

/// Reproduction 1 of the plan: FastSLAM and EKF-SLAM against added odometry noise.
pub(crate) fn run(options: &Options) -> AnyResult<()> {
    let plan = if options.fast { &FAST } else { &FULL };
    let started = Instant::now();
    let (victoria, victoria_steps) = victoria_rows(plan)?;
    let victoria_s = started.elapsed().as_secs_f64();
    let (simulated, sim_steps) = simulated_rows(plan)?;
    let rows: Vec<Row> = victoria.into_iter().chain(simulated).collect();
    let dir = create_dir(options, "odometry-noise")?;
    let mut table = String::new();
    writeln!(
        table,
        "-- victoria-park-raw ({victoria_steps} steps, ATE against GPS) --"
    )?;
    let victoria_curves = curves(&rows, "victoria-park-raw");
    let victoria_summary = summary(&victoria_curves, &mut table)?;
    writeln!(
        table,
        "-- sim:park ({sim_steps} steps, {} runs, ATE against ground truth) --",
        plan.sim_runs
    )?;
    let sim_curves = curves(&rows, "sim:park");
    let sim_summary = summary(&sim_curves, &mut table)?;
    let world = park_world(plan.sim_block, 1.0, 0.0);
    let doc = json!({
        "seed": SEED,
        "fast": options.fast,
        "particles": PARTICLES,
        "association": "ml",
        "estimators": ESTIMATORS.map(|k| k.name()),
        "victoria_park": {
            "source": "victoria-park-raw",
            "steps": victoria_steps,
            "scales": plan.victoria_scales,
            "draws": plan.victoria_draws,
            "wall_time_s": victoria_s,
            "summary": victoria_summary,
        },
        "simulated": {
            "source": "sim:park",
            "steps": sim_steps,
            "block_m": plan.sim_block,
            "landmarks": match world.world.landmarks {
                LandmarkField::Uniform { count } => count,
                _ => 0,
            },
            "scales": plan.sim_scales,
            "runs": plan.sim_runs,
            "summary": sim_summary,
        },
        "wall_time_s": started.elapsed().as_secs_f64(),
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
    plot_ate_vs_noise(
        &dir.join("ate_vs_noise_victoria_park.svg"),
        "ATE against GPS vs odometry noise (Victoria Park)",
        &victoria_curves,
    )?;
    plot_ate_vs_noise(
        &dir.join("ate_vs_noise_simulated.svg"),
        "ATE against truth vs odometry noise (simulated park)",
        &sim_curves,
    )?;
    println!("== odometry-noise ({PARTICLES} particles, ml association, seed {SEED}) ==\n{table}");
    Ok(())
}

/// `v` with three significant digits and no trailing zeros.
pub(crate) fn tick_label(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let decimals = (2 - v.abs().log10().floor() as i32).max(0) as usize;
    let text = format!("{v:.decimals$}");
    if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        text
    }
}

/// The colour of an estimator's series.
fn colour(kind: EstimatorKind) -> RGBColor {
    match kind {
        EstimatorKind::FastSlam1 => COLOURS[0],
        EstimatorKind::FastSlam2 => COLOURS[1],
        _ => COLOURS[4],
    }
}

/// Every run's ATE as a dot and the median over runs as a line, against
/// the noise factor (the estimators slightly apart so that their dots do
/// not hide each other), on a logarithmic ATE axis.
fn plot_ate_vs_noise(path: &Path, title: &str, curves: &Curves) -> AnyResult<()> {
    register_font()?;
    let values = curves
        .values()
        .flatten()
        .flat_map(|(_, v)| v.iter().copied());
    let y_min = values.clone().fold(f64::INFINITY, f64::min).max(1e-3) / 1.5;
    let y_max = values.fold(0.0, f64::max).max(y_min * 10.0) * 1.5;
    let x_max = curves
        .values()
        .flatten()
        .map(|(s, _)| *s)
        .fold(1.0, f64::max);
    let root = SVGBackend::new(path, (800, 500)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0.5..x_max + 0.5, (y_min..y_max).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("odometry noise factor s (assumed and applied)")
        .y_desc("ATE RMSE (m): runs and their median")
        .y_label_formatter(&|v| tick_label(*v))
        .draw()?;
    for (i, (kind, curve)) in curves.iter().enumerate() {
        let c = colour(*kind);
        let dx = 0.06 * (i as f64 - 0.5 * (curves.len() as f64 - 1.0));
        chart
            .draw_series(LineSeries::new(
                curve.iter().map(|(s, v)| (s + dx, median(v))),
                c.stroke_width(2),
            ))?
            .label(kind.name())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        chart.draw_series(
            curve
                .iter()
                .flat_map(|(s, v)| v.iter().map(move |a| (s + dx, *a)))
                .map(|p| Circle::new(p, 3, c.mix(0.6).filled())),
        )?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE)
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

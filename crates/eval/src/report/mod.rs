//! The report of a comparison: `metrics.json`, `metrics.csv`, one TUM
//! trajectory per estimator (run 0) and of the truth, and, with the cargo
//! feature `figures`, the figures in SVG and PNG and a self-contained
//! `report.html`.
//!
//! The directory is written whole or not at all: every file goes into a
//! fresh sibling directory that is renamed onto the target at the end (an
//! existing target is moved aside first and removed after).
//!
//! TUM files (`t x y z qx qy qz qw`) hold planar poses with `z = 0` and the
//! yaw quaternion; `truth.tum` holds the true poses, `gps.tum` the position
//! fixes (identity rotations) where the source has them. Numbers are
//! written in the shortest form that reads back to the same `f64`, so the
//! ATE recomputed from `truth.tum` and `<estimator>.tum` equals
//! `ate_rmse_m` of run 0 (tested). `evo_ape tum truth.tum ekf.tum -a`
//! computes the same quantity (translation APE after an Umeyama SE3
//! alignment of poses paired by time stamp); that equality has not yet been
//! checked with `evo` itself.

#[cfg(feature = "figures")]
mod html;
mod laser;
mod page;
#[cfg(feature = "figures")]
mod slider;
mod table;

use crate::EvalError;
#[cfg(feature = "figures")]
use crate::plots::figures;
use crate::results::{ComparisonResult, METRIC_COLUMNS, MetricColumn, RESOURCE_COLUMNS};
use crate::runner::{CompareConfig, Progress, run_comparison};
use crate::source::StreamSource;
use diptych_datasets::tum::{TimedPose, write_trajectory};
use diptych_geometry::{Se2, Se3, So3};
use nalgebra::{Vector2, Vector3};
use serde::Serialize;
use std::path::{Path, PathBuf};

#[cfg(feature = "figures")]
pub use html::report_html;
pub use laser::write_laser_report;
pub(crate) use page::{escape, page, table as html_table};
pub(crate) use table::{COLUMNS as SUMMARY_COLUMNS, Column as SummaryColumn};

/// Runs the comparison and, when `report_dir` is given, writes its report
/// there. What `diptych compare` calls.
pub fn compare(
    source: &StreamSource,
    config: &CompareConfig,
    report_dir: Option<&Path>,
    progress: &Progress,
) -> Result<ComparisonResult, EvalError> {
    let result = run_comparison(source, config, progress)?;
    if let Some(dir) = report_dir {
        write_report(&result, dir)?;
    }
    Ok(result)
}

/// The light (metrics only) JSON view of a result.
#[derive(Serialize)]
struct MetricsDocument<'a> {
    source: &'a str,
    steps: usize,
    config: &'a CompareConfig,
    loop_closure: &'a Option<crate::LoopClosure>,
    runs: Vec<RunEntry<'a>>,
    summaries: Vec<crate::results::EstimatorSummary>,
    nees: Vec<NeesEntry<'a>>,
    process_peak_memory_bytes: Option<u64>,
    notes: &'a [String],
}

#[derive(Serialize)]
struct RunEntry<'a> {
    estimator: crate::EstimatorKind,
    run: usize,
    #[serde(flatten)]
    status: crate::results::RunStatus,
    metrics: &'a crate::RunMetrics,
    solve: &'a Option<crate::results::SolveSummary>,
}

#[derive(Serialize)]
struct NeesEntry<'a> {
    estimator: crate::EstimatorKind,
    band: &'a crate::NeesBand,
    fraction_in_band: Option<f64>,
    degenerate_steps: usize,
}

impl ComparisonResult {
    /// The metrics as pretty JSON: source, configuration, loop closure,
    /// every (estimator, run) with its status (`completed` or `timed_out`
    /// with `completed_steps` and `seconds`) and metrics, the summaries over
    /// runs, the NEES bands with the number of degenerate (run, pose)
    /// pairs, the whole process's peak memory and notes (no per-step
    /// series).
    pub fn to_json(&self) -> Result<String, EvalError> {
        let document = MetricsDocument {
            source: &self.source,
            steps: self.steps,
            config: &self.config,
            loop_closure: &self.loop_closure,
            runs: self
                .runs
                .iter()
                .map(|r| RunEntry {
                    estimator: r.estimator,
                    run: r.run,
                    status: r.status,
                    metrics: &r.metrics,
                    solve: &r.solve,
                })
                .collect(),
            summaries: self.summaries(),
            nees: self
                .nees
                .iter()
                .map(|n| NeesEntry {
                    estimator: n.estimator,
                    band: &n.band,
                    fraction_in_band: n.fraction_in_band,
                    degenerate_steps: n.degenerate.iter().sum(),
                })
                .collect(),
            process_peak_memory_bytes: self.process_peak_memory_bytes,
            notes: &self.notes,
        };
        Ok(serde_json::to_string_pretty(&document)?)
    }

    /// The metrics as CSV: a header `estimator,run,<METRIC_COLUMNS>`, one
    /// row per estimator and run, then per estimator a `mean` and a
    /// `median` row (in the `run` column). Missing values are empty.
    pub fn to_csv(&self) -> String {
        self.csv(METRIC_COLUMNS.iter())
    }

    /// The [`RESOURCE_COLUMNS`] of the metrics as CSV, laid out as
    /// [`ComparisonResult::to_csv`]: what
    /// [`ComparisonResult::without_resources`] leaves out.
    pub fn resources_csv(&self) -> String {
        self.csv(
            METRIC_COLUMNS
                .iter()
                .filter(|(name, _)| RESOURCE_COLUMNS.contains(name)),
        )
    }

    fn csv<'a>(&self, columns: impl Iterator<Item = &'a MetricColumn> + Clone) -> String {
        let mut out = String::from("estimator,run");
        for (name, _) in columns.clone() {
            out.push(',');
            out.push_str(name);
        }
        out.push('\n');
        let cell = |v: Option<f64>| v.map_or_else(String::new, |v| format!("{v}"));
        for r in &self.runs {
            out.push_str(&format!("{},{}", r.estimator, r.run));
            for (_, get) in columns.clone() {
                out.push(',');
                out.push_str(&cell(get(&r.metrics)));
            }
            out.push('\n');
        }
        for s in self.summaries() {
            for (label, values) in [("mean", &s.mean), ("median", &s.median)] {
                out.push_str(&format!("{},{label}", s.estimator));
                for (name, _) in columns.clone() {
                    out.push(',');
                    out.push_str(&cell(values.get(*name).copied()));
                }
                out.push('\n');
            }
        }
        out
    }

    /// The summary table for a terminal: one row per estimator, the mean
    /// over runs of each metric (the ATE also with its median), then notes.
    pub fn summary_table(&self) -> String {
        table::summary_table(self)
    }
}

/// An SE2 pose as a planar SE3 pose (`z = 0`, rotation about z).
fn lift(pose: &Se2) -> Se3 {
    Se3::from_parts(
        So3::from_rpy(0.0, 0.0, pose.theta()),
        Vector3::new(pose.x(), pose.y(), 0.0),
    )
}

fn lift_point(p: &Vector2<f64>) -> Se3 {
    Se3::from_parts(So3::from_rpy(0.0, 0.0, 0.0), Vector3::new(p.x, p.y, 0.0))
}

/// The TUM text of planar poses `(k, pose)` at `time(k)`.
pub(crate) fn planar_tum(
    time: impl Fn(usize) -> f64,
    poses: impl Iterator<Item = (usize, Se2)>,
) -> String {
    let poses: Vec<TimedPose> = poses
        .map(|(k, p)| TimedPose {
            time: time(k),
            pose: lift(&p),
        })
        .collect();
    write_trajectory(&poses)
}

/// The TUM text of the known true poses (`None` without any).
pub(crate) fn truth_tum(time: impl Fn(usize) -> f64, poses: &[Option<Se2>]) -> Option<String> {
    poses.iter().any(Option::is_some).then(|| {
        planar_tum(
            time,
            poses
                .iter()
                .enumerate()
                .filter_map(|(k, p)| p.map(|p| (k, p))),
        )
    })
}

/// `(file name, TUM text)` of every trajectory of the report.
pub fn tum_files(result: &ComparisonResult) -> Vec<(String, String)> {
    let time = |k: usize| result.pose_times.get(k).copied().unwrap_or(k as f64);
    let mut files: Vec<(String, String)> = result
        .runs
        .iter()
        .filter(|r| r.run == 0)
        .map(|r| {
            (
                format!("{}.tum", r.estimator),
                planar_tum(time, r.trajectory.iter().copied().enumerate()),
            )
        })
        .collect();
    if let Some(truth) = &result.truth {
        if let Some(text) = truth_tum(time, &truth.poses) {
            files.push(("truth.tum".into(), text));
        }
        let fixes: Vec<TimedPose> = truth
            .positions
            .iter()
            .map(|(t, p)| TimedPose {
                time: *t,
                pose: lift_point(p),
            })
            .collect();
        if !fixes.is_empty() {
            files.push(("gps.tum".into(), write_trajectory(&fixes)));
        }
    }
    files
}

/// Writes the report of `result` into `dir` (see the module documentation):
/// the metrics, the summary table and the TUM files; with the cargo feature
/// `figures` also the SVG and PNG figures and `report.html`.
pub fn write_report(result: &ComparisonResult, dir: &Path) -> Result<(), EvalError> {
    let mut files: Vec<(String, Vec<u8>)> = vec![
        ("metrics.json".into(), result.to_json()?.into_bytes()),
        ("metrics.csv".into(), result.to_csv().into_bytes()),
        ("summary.txt".into(), result.summary_table().into_bytes()),
    ];
    files.extend(
        tum_files(result)
            .into_iter()
            .map(|(n, t)| (n, t.into_bytes())),
    );
    #[cfg(feature = "figures")]
    {
        let figures = figures(result)?;
        for f in &figures {
            files.push((format!("{}.svg", f.name), f.svg.clone().into_bytes()));
            files.push((format!("{}.png", f.name), f.png.clone()));
        }
        files.push((
            "report.html".into(),
            report_html(result, &figures)?.into_bytes(),
        ));
    }
    write_directory(dir, &files)
}

fn sibling(dir: &Path, tag: &str) -> PathBuf {
    let name = dir
        .file_name()
        .map_or_else(|| "report".into(), |n| n.to_string_lossy().into_owned());
    dir.with_file_name(format!(".{name}.{tag}-{}", std::process::id()))
}

/// Writes `files` into a fresh sibling of `dir`, then renames it onto `dir`;
/// a file name may hold subdirectories (`cell/metrics.json`).
pub(crate) fn write_directory(dir: &Path, files: &[(String, Vec<u8>)]) -> Result<(), EvalError> {
    if let Some(parent) = dir.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| EvalError::io(parent, e))?;
    }
    let staging = sibling(dir, "partial");
    if staging.exists() {
        std::fs::remove_dir_all(&staging).map_err(|e| EvalError::io(&staging, e))?;
    }
    std::fs::create_dir(&staging).map_err(|e| EvalError::io(&staging, e))?;
    let written = files.iter().try_for_each(|(name, bytes)| {
        let path = staging.join(name);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(|e| EvalError::io(parent, e))?;
        }
        std::fs::write(&path, bytes).map_err(|e| EvalError::io(path, e))
    });
    if let Err(e) = written {
        let _ = std::fs::remove_dir_all(&staging);
        return Err(e);
    }
    let old = sibling(dir, "old");
    let had_old = dir.exists();
    if had_old {
        std::fs::rename(dir, &old).map_err(|e| EvalError::io(dir, e))?;
    }
    if let Err(e) = std::fs::rename(&staging, dir) {
        if had_old {
            let _ = std::fs::rename(&old, dir);
        }
        return Err(EvalError::io(dir, e));
    }
    if had_old {
        std::fs::remove_dir_all(&old).map_err(|e| EvalError::io(&old, e))?;
    }
    Ok(())
}

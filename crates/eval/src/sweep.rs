//! Monte Carlo sweeps: a plan of comparisons, run in shards anywhere and
//! merged into the files one run of the whole plan gives.
//!
//! A [`Plan`] (TOML) is the Cartesian product of its lists: sources x
//! association rules x noise scales x particle counts, in that order (the
//! last varying fastest); each combination is a [`Cell`], one
//! [`CompareConfig`] on one source, numbered from 0. A unit of work is a
//! (cell, run) pair, numbered `cell * runs + run`; run `r` of a cell has
//! the seed `seed + r` whatever runs beside it
//! ([`run_part`]). Shard `I` of `N` ([`Shard`], 0-based: `0 <= I < N`)
//! takes the units whose number is `I` modulo `N`, so the shards are
//! balanced over the cells and cover every unit once, and no result depends
//! on `N`.
//!
//! A shard writes `shard-I-of-N.json` ([`ShardFile`]): the plan, the shard,
//! and per cell its [`ComparisonPart`] with each record reduced to what the
//! merged files use ([`ShardFile`]). [`read_shards`] and [`merge`] refuse
//! shards of different plans or shard counts, missing or duplicated
//! shards; [`write_merged`] writes the directory `merged/` whole or not at
//! all:
//!
//! - `plan.toml`: the plan;
//! - `sweep.csv`: every cell's `metrics.csv` rows, each after the cell's
//!   columns `cell,source,association,noise_scale,particles`;
//! - `cell-NNN/`: the cell's `metrics.json`, `metrics.csv`, `summary.txt`
//!   and TUM files (run 0), as `diptych compare --report` writes them but of
//!   the result without the machine's fields
//!   ([`ComparisonResult::without_resources`]: times and memory left empty),
//!   and `timing.csv`, those fields ([`ComparisonResult::resources_csv`]);
//! - `report.html`: one self-contained page, the plan and per cell a table
//!   of every estimator's metrics over the cell's runs (mean, sample
//!   standard deviation, minimum and maximum, and the number of runs that
//!   have the metric), from the same results without the machine's fields
//!   (the wall-clock times and memory stay in `timing.csv`).
//!
//! Every file but the `timing.csv` files is the same byte for byte however
//! the plan was sharded. Figures and the comparison's step-by-step page are
//! not drawn (they need the per-step series that shards do not keep);
//! `diptych compare` on one cell's source and settings draws them.
//!
//! Plans have no time limit: stopping an estimator by the wall clock would
//! make the results the machine's.

use crate::EvalError;
use crate::estimators::EstimatorKind;
use crate::report::{
    SUMMARY_COLUMNS, SummaryColumn, escape, html_table, page, tum_files, write_directory,
};
use crate::results::{ComparisonPart, ComparisonResult, METRIC_COLUMNS};
use crate::runner::{CompareConfig, Progress, merge_parts, run_part};
use crate::source::{SIM_PREFIX, StreamSource};
use diptych_core::{Association, Exclusion, Gates, Rule};
use diptych_datasets::source::{SourceOptions, open};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

/// Why a sweep could not be planned, run or merged.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The plan file could not be read, parsed or validated.
    #[error("{}: {message}", path.display())]
    Plan {
        /// The plan file.
        path: PathBuf,
        /// What was wrong.
        message: String,
    },
    /// A shard specification other than `I/N` with `0 <= I < N`.
    #[error("{0}")]
    Shard(String),
    /// A shard file could not be read or written, or does not fit the
    /// others.
    #[error("{}: {message}", path.display())]
    ShardFile {
        /// The shard file.
        path: PathBuf,
        /// What was wrong.
        message: String,
    },
    /// The shard files do not make up the plan (missing, duplicated, none).
    #[error("{0}")]
    Shards(String),
    /// A cell could not be run or merged.
    #[error("cell {cell} ({name}): {error}")]
    Cell {
        /// The cell's number.
        cell: usize,
        /// Its source.
        name: String,
        /// What failed.
        error: EvalError,
    },
    /// The merged files could not be written.
    #[error(transparent)]
    Eval(#[from] EvalError),
}

impl SweepError {
    /// The error of cell `cell` (of source `source`).
    fn in_cell(cell: usize, source: &str) -> impl FnOnce(EvalError) -> Self {
        let name = source.to_string();
        move |error| Self::Cell { cell, name, error }
    }
}

/// A study: every combination of its lists is one comparison (a [`Cell`]).
/// Unknown keys are errors. Defaults are those of [`CompareConfig`].
///
/// ```toml
/// sources = ["sim:loop", "sim:figure8"]
/// estimators = ["isam2", "fastslam2", "ekf"]
/// associations = ["known", "ml"]
/// noise_scales = [1.0, 2.0]
/// particles = [50, 100]
/// runs = 20
/// seed = 1
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// Sources: `sim:<world>` (re-simulated for every run), files or
    /// directories (relative to the plan's directory), embedded names.
    pub sources: Vec<String>,
    /// The estimators of every cell (default: all).
    #[serde(default = "default_estimators")]
    pub estimators: Vec<EstimatorKind>,
    /// Association rules, one cell each: `known`, `ml`, `mc` (default:
    /// `known`).
    #[serde(default = "default_associations")]
    pub associations: Vec<Rule>,
    /// Mutual exclusion of every cell: `off`, `greedy`, `optimal`.
    #[serde(default)]
    pub exclusion: Exclusion,
    /// Match gate on `d^2` (default: [`Gates::default`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub match_gate: Option<f64>,
    /// New-landmark gate on `d^2` (default: [`Gates::default`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub new_landmark_gate: Option<f64>,
    /// Multipliers of the motion noise, one cell each (see
    /// [`CompareConfig::noise_scale`]).
    #[serde(default = "default_noise_scales")]
    pub noise_scales: Vec<f64>,
    /// FastSLAM particle counts, one cell each.
    #[serde(default = "default_particles")]
    pub particles: Vec<usize>,
    /// Monte Carlo runs of every cell.
    #[serde(default = "default_runs")]
    pub runs: usize,
    /// Base seed: run `r` of every cell uses `seed + r`.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Gate of the map error's landmark assignment, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map_gate: Option<f64>,
    /// Smallest gap of a loop closure, steps.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loop_min_gap: Option<usize>,
    /// Two-sided confidence of the NEES band.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nees_confidence: Option<f64>,
    /// Runs and estimators one after another (see
    /// [`CompareConfig::sequential`]).
    #[serde(default)]
    pub sequential: bool,
}

fn default_estimators() -> Vec<EstimatorKind> {
    CompareConfig::default().estimators
}

fn default_associations() -> Vec<Rule> {
    vec![CompareConfig::default().association.rule]
}

fn default_noise_scales() -> Vec<f64> {
    vec![CompareConfig::default().noise_scale]
}

fn default_particles() -> Vec<usize> {
    vec![CompareConfig::default().particles]
}

fn default_runs() -> usize {
    CompareConfig::default().runs
}

fn default_seed() -> u64 {
    CompareConfig::default().seed
}

/// One comparison of a plan: a source and the settings that vary.
#[derive(Clone, Debug, PartialEq)]
pub struct Cell {
    /// The source as the plan names it.
    pub source: String,
    /// The association rule.
    pub association: Rule,
    /// The noise scale.
    pub noise_scale: f64,
    /// The FastSLAM particle count.
    pub particles: usize,
}

/// `name` lists no value twice.
fn distinct<T: PartialEq + fmt::Debug>(name: &str, values: &[T]) -> Result<(), String> {
    if values.is_empty() {
        return Err(format!("`{name}` is empty"));
    }
    for (i, v) in values.iter().enumerate() {
        if values[..i].contains(v) {
            return Err(format!("`{name}` lists {v:?} twice"));
        }
    }
    Ok(())
}

impl Plan {
    /// Reads and checks the plan file `path`; errors name the file.
    pub fn read(path: &Path) -> Result<Self, SweepError> {
        let error = |message: String| SweepError::Plan {
            path: path.to_path_buf(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(|e| error(e.to_string()))?;
        let plan: Self = toml::from_str(&text).map_err(|e| error(e.to_string().trim().into()))?;
        plan.validate().map_err(error)?;
        Ok(plan)
    }

    /// Checks the lists (non-empty, no value twice) and every cell's
    /// configuration ([`CompareConfig::validate`], the gates).
    pub fn validate(&self) -> Result<(), String> {
        distinct("sources", &self.sources)?;
        distinct("associations", &self.associations)?;
        distinct("noise_scales", &self.noise_scales)?;
        distinct("particles", &self.particles)?;
        for cell in self.cells() {
            let config = self.config(&cell);
            config.validate().map_err(|e| e.to_string())?;
            config.association.validate().map_err(|e| e.to_string())?;
        }
        Ok(())
    }

    /// The cells, in order (see the module documentation).
    pub fn cells(&self) -> Vec<Cell> {
        let mut cells = Vec::new();
        for source in &self.sources {
            for &association in &self.associations {
                for &noise_scale in &self.noise_scales {
                    for &particles in &self.particles {
                        cells.push(Cell {
                            source: source.clone(),
                            association,
                            noise_scale,
                            particles,
                        });
                    }
                }
            }
        }
        cells
    }

    /// The configuration of `cell`.
    pub fn config(&self, cell: &Cell) -> CompareConfig {
        let defaults = CompareConfig::default();
        let gates = Gates::default();
        CompareConfig {
            estimators: self.estimators.clone(),
            particles: cell.particles,
            runs: self.runs,
            seed: self.seed,
            noise_scale: cell.noise_scale,
            association: Association {
                rule: cell.association,
                exclusion: self.exclusion,
                gates: Gates {
                    matched: self.match_gate.unwrap_or(gates.matched),
                    new_landmark: self.new_landmark_gate.unwrap_or(gates.new_landmark),
                },
            },
            map_gate: self.map_gate.unwrap_or(defaults.map_gate),
            loop_min_gap: self.loop_min_gap.unwrap_or(defaults.loop_min_gap),
            nees_confidence: self.nees_confidence.unwrap_or(defaults.nees_confidence),
            time_limit: None,
            sequential: self.sequential,
            ..defaults
        }
    }
}

/// Shard `index` of `count`, 0-based, written `I/N` (Slurm's
/// `$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT` for `--array=0-(N-1)`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// This shard, `0 <= index < count`.
    pub index: usize,
    /// The number of shards.
    pub count: usize,
}

impl Shard {
    /// The one shard of an unsharded sweep.
    pub const ALL: Self = Self { index: 0, count: 1 };

    /// Shard `index` of `count`; errors unless `0 <= index < count`.
    pub fn new(index: usize, count: usize) -> Result<Self, SweepError> {
        if count == 0 {
            return Err(SweepError::Shard(
                "the shard count N of I/N must be at least 1".into(),
            ));
        }
        if index >= count {
            return Err(SweepError::Shard(format!(
                "shard {index}/{count} is out of range: shards are numbered from 0 to {} (0-based)",
                count - 1
            )));
        }
        Ok(Self { index, count })
    }

    /// Whether unit `unit` is this shard's.
    pub fn takes(self, unit: usize) -> bool {
        unit % self.count == self.index
    }

    /// The name of its file: `shard-I-of-N.json`.
    pub fn file_name(self) -> String {
        format!("shard-{}-of-{}.json", self.index, self.count)
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl FromStr for Shard {
    type Err = SweepError;

    /// `I/N`, e.g. `0/10`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let malformed = || {
            SweepError::Shard(format!(
                "shard `{s}` is not I/N with whole numbers 0 <= I < N (0-based, e.g. 0/10)"
            ))
        };
        let (index, count) = s.split_once('/').ok_or_else(malformed)?;
        let number = |t: &str| t.trim().parse::<usize>().map_err(|_| malformed());
        Self::new(number(index)?, number(count)?)
    }
}

/// What format a [`ShardFile`] is in.
pub const SHARD_FORMAT: &str = "diptych-sweep-shard-1";

/// The records of one cell in a shard.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CellPart {
    /// The cell's number.
    pub cell: usize,
    /// Its runs in this shard.
    pub part: ComparisonPart,
}

/// What a shard writes: the plan, which shard it is, and the part of every
/// cell it has runs of. Each record keeps its metrics, status, solve and
/// NEES series, and run 0 its final trajectory and landmarks (for the TUM
/// files); the per-step series (online states, position errors, step
/// times, particles) are dropped.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShardFile {
    /// [`SHARD_FORMAT`].
    pub format: String,
    /// The plan.
    pub plan: Plan,
    /// This shard.
    pub shard: Shard,
    /// The cells it has runs of, in order.
    pub cells: Vec<CellPart>,
}

/// The source a plan names: a file or directory relative to `base` when
/// one exists, else a built-in name ([`StreamSource::from_name`]).
fn load_source(name: &str, base: &Path) -> Result<StreamSource, EvalError> {
    let path = base.join(name);
    if !name.starts_with(SIM_PREFIX) && path.exists() {
        let spec = path
            .to_str()
            .ok_or_else(|| EvalError::Config(format!("{}: not UTF-8", path.display())))?;
        let stream = open(spec, &SourceOptions::default())?.into_stream()?;
        return Ok(StreamSource::Recorded(stream));
    }
    StreamSource::from_name(name).unwrap_or_else(|| {
        Err(EvalError::Config(format!(
            "no file `{}` and no built-in source `{name}` (files are relative to the plan's directory)",
            path.display()
        )))
    })
}

/// Drops what the merged files do not use (see [`ShardFile`]).
fn reduce(part: &mut ComparisonPart) {
    for record in &mut part.runs {
        record.online.clear();
        record.position_errors.clear();
        record.step_seconds.clear();
        record.particle_frames.clear();
        if record.run != 0 {
            record.trajectory.clear();
            record.landmarks.clear();
        }
    }
}

/// Runs shard `shard` of `plan`: for each cell in order, the runs of its
/// units that are the shard's ([`run_part`]), announced to `announce`
/// (cell number, cell, runs) before they start. Sources that are files are
/// found relative to `base` (the plan's directory); every source of the
/// shard is loaded before any cell runs.
pub fn run_shard(
    plan: &Plan,
    base: &Path,
    shard: Shard,
    progress: &Progress,
    announce: impl Fn(usize, &Cell, &[usize]),
) -> Result<ShardFile, SweepError> {
    let work: Vec<(usize, Cell, Vec<usize>)> = plan
        .cells()
        .into_iter()
        .enumerate()
        .map(|(c, cell)| {
            let runs: Vec<usize> = (0..plan.runs)
                .filter(|r| shard.takes(c * plan.runs + r))
                .collect();
            (c, cell, runs)
        })
        .filter(|(_, _, runs)| !runs.is_empty())
        .collect();
    let mut sources: BTreeMap<&str, StreamSource> = BTreeMap::new();
    for (c, cell, _) in &work {
        if !sources.contains_key(cell.source.as_str()) {
            let source =
                load_source(&cell.source, base).map_err(SweepError::in_cell(*c, &cell.source))?;
            sources.insert(&cell.source, source);
        }
    }
    let mut cells = Vec::new();
    for (c, cell, runs) in &work {
        announce(*c, cell, runs);
        let source = &sources[cell.source.as_str()];
        let mut part = run_part(source, &plan.config(cell), runs, progress)
            .map_err(SweepError::in_cell(*c, &cell.source))?;
        reduce(&mut part);
        cells.push(CellPart { cell: *c, part });
    }
    Ok(ShardFile {
        format: SHARD_FORMAT.into(),
        plan: plan.clone(),
        shard,
        cells,
    })
}

impl ShardFile {
    /// Writes the shard into `dir` as [`Shard::file_name`] (through a
    /// temporary file in `dir` renamed onto it): its path and its text.
    pub fn write(&self, dir: &Path) -> Result<(PathBuf, String), SweepError> {
        let path = dir.join(self.shard.file_name());
        let error = |e: &dyn fmt::Display| SweepError::ShardFile {
            path: path.clone(),
            message: e.to_string(),
        };
        let text = serde_json::to_string(self).map_err(|e| error(&e))?;
        std::fs::create_dir_all(dir).map_err(|e| error(&e))?;
        let partial = dir.join(format!(
            ".{}.partial-{}",
            self.shard.file_name(),
            std::process::id()
        ));
        std::fs::write(&partial, &text).map_err(|e| error(&e))?;
        std::fs::rename(&partial, &path).map_err(|e| {
            let _ = std::fs::remove_file(&partial);
            error(&e)
        })?;
        Ok((path, text))
    }

    /// Parses the text of the shard file `path`.
    pub fn parse(path: &Path, text: &str) -> Result<Self, SweepError> {
        let error = |message: String| SweepError::ShardFile {
            path: path.to_path_buf(),
            message,
        };
        let file: Self = serde_json::from_str(text)
            .map_err(|e| error(format!("not a sweep shard file: {e}")))?;
        if file.format != SHARD_FORMAT {
            return Err(error(format!(
                "format `{}`, not `{SHARD_FORMAT}`",
                file.format
            )));
        }
        Ok(file)
    }
}

/// Every `shard-*.json` file of `dir`, by name, parsed.
pub fn read_shards(dir: &Path) -> Result<Vec<(PathBuf, ShardFile)>, SweepError> {
    let unreadable = |e: std::io::Error| SweepError::ShardFile {
        path: dir.to_path_buf(),
        message: e.to_string(),
    };
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(unreadable)?
        .map(|entry| entry.map(|e| e.path()))
        .collect::<Result<Vec<_>, _>>()
        .map_err(unreadable)?
        .into_iter()
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("shard-") && n.ends_with(".json"))
        })
        .collect();
    paths.sort();
    if paths.is_empty() {
        return Err(SweepError::Shards(format!(
            "{}: no shard files (shard-I-of-N.json)",
            dir.display()
        )));
    }
    paths
        .into_iter()
        .map(|path| {
            let text = std::fs::read_to_string(&path).map_err(|e| SweepError::ShardFile {
                path: path.clone(),
                message: e.to_string(),
            })?;
            let file = ShardFile::parse(&path, &text)?;
            Ok((path, file))
        })
        .collect()
}

/// A whole sweep: the plan and the result of every cell, in order.
#[derive(Clone, Debug, PartialEq)]
pub struct Merged {
    /// The plan.
    pub plan: Plan,
    /// One result per cell ([`Plan::cells`]).
    pub results: Vec<ComparisonResult>,
}

/// Joins shards into the whole sweep. Errors: no shard, shards of
/// different plans or counts, a shard missing or given twice, a cell's
/// runs not covered once ([`merge_parts`]).
pub fn merge(shards: Vec<(PathBuf, ShardFile)>) -> Result<Merged, SweepError> {
    let Some((first_path, first)) = shards.first() else {
        return Err(SweepError::Shards("no shard to merge".into()));
    };
    let (plan, count) = (first.plan.clone(), first.shard.count);
    let cells = plan.cells();
    let mut seen: BTreeMap<usize, &Path> = BTreeMap::new();
    for (path, file) in &shards {
        let error = |message: String| SweepError::ShardFile {
            path: path.clone(),
            message,
        };
        if file.plan != plan {
            return Err(error(format!(
                "a shard of a different plan than {}",
                first_path.display()
            )));
        }
        if file.shard.count != count {
            return Err(error(format!(
                "shard {} of a split into {} shards, but {} is of a split into {count}",
                file.shard,
                file.shard.count,
                first_path.display()
            )));
        }
        if let Some(other) = seen.insert(file.shard.index, path) {
            return Err(SweepError::Shards(format!(
                "{} and {} are both shard {}",
                other.display(),
                path.display(),
                file.shard
            )));
        }
        if let Some(part) = file.cells.iter().find(|p| p.cell >= cells.len()) {
            return Err(error(format!(
                "cell {} is not in the plan's {} cells",
                part.cell,
                cells.len()
            )));
        }
    }
    let missing: Vec<String> = (0..count)
        .filter(|i| !seen.contains_key(i))
        .map(|i| format!("{i}/{count}"))
        .collect();
    if !missing.is_empty() {
        return Err(SweepError::Shards(format!(
            "missing shard(s) {} of {count}",
            missing.join(", ")
        )));
    }
    let mut parts: Vec<Vec<ComparisonPart>> = vec![Vec::new(); cells.len()];
    for (_, file) in shards {
        for CellPart { cell, part } in file.cells {
            parts[cell].push(part);
        }
    }
    let results = parts
        .into_iter()
        .zip(&cells)
        .enumerate()
        .map(|(c, (parts, cell))| merge_parts(parts).map_err(SweepError::in_cell(c, &cell.source)))
        .collect::<Result<_, _>>()?;
    Ok(Merged { plan, results })
}

/// The name of cell `c`'s directory in `merged/`.
pub fn cell_dir(c: usize) -> String {
    format!("cell-{c:03}")
}

/// Writes the merged sweep into `dir/merged` whole or not at all (see the
/// module documentation); returns that directory.
pub fn write_merged(dir: &Path, merged: &Merged) -> Result<PathBuf, SweepError> {
    let target = dir.join("merged");
    let plan = toml::to_string(&merged.plan).map_err(|e| SweepError::Plan {
        path: target.join("plan.toml"),
        message: e.to_string(),
    })?;
    let cells = merged.plan.cells();
    let fixed: Vec<ComparisonResult> = merged
        .results
        .iter()
        .map(ComparisonResult::without_resources)
        .collect();
    let report = report_html(&merged.plan, &plan, &cells, &fixed);
    let mut files: Vec<(String, Vec<u8>)> = vec![("plan.toml".into(), plan.into_bytes())];
    let mut table = String::new();
    for (c, ((cell, result), fixed)) in cells.iter().zip(&merged.results).zip(&fixed).enumerate() {
        let name = cell_dir(c);
        let csv = fixed.to_csv();
        let mut lines = csv.lines();
        let header = lines.next().unwrap_or_default();
        if table.is_empty() {
            table = format!("cell,source,association,noise_scale,particles,{header}\n");
        }
        for line in lines {
            table.push_str(&format!(
                "{c},{},{},{},{},{line}\n",
                csv_field(&cell.source),
                cell.association,
                cell.noise_scale,
                cell.particles
            ));
        }
        files.push((
            format!("{name}/metrics.json"),
            fixed.to_json()?.into_bytes(),
        ));
        files.push((format!("{name}/metrics.csv"), csv.into_bytes()));
        files.push((
            format!("{name}/summary.txt"),
            fixed.summary_table().into_bytes(),
        ));
        files.push((
            format!("{name}/timing.csv"),
            result.resources_csv().into_bytes(),
        ));
        for (file, text) in tum_files(fixed) {
            files.push((format!("{name}/{file}"), text.into_bytes()));
        }
    }
    files.push(("sweep.csv".into(), table.into_bytes()));
    files.push(("report.html".into(), report.into_bytes()));
    write_directory(&target, &files)?;
    Ok(target)
}

/// One metric of one estimator over a cell's runs, written by the column's
/// format: `mean ± sd [min, max]` (the sample standard deviation; the mean
/// alone for one run), then `(k of n runs)` when only `k` of the
/// estimator's `n` runs have it; `None` when no run has it.
fn spread(values: &[f64], runs: usize, format: fn(f64) -> String) -> Option<String> {
    let n = values.len();
    let mean = values.iter().sum::<f64>() / n as f64;
    let mut text = match n {
        0 => return None,
        1 => format(mean),
        _ => {
            let variance = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
            let (min, max) = values
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                    (lo.min(*v), hi.max(*v))
                });
            format!(
                "{} ± {} [{}, {}]",
                format(mean),
                format(variance.sqrt()),
                format(min),
                format(max)
            )
        }
    };
    if n < runs {
        text.push_str(&format!(" ({n} of {runs} runs)"));
    }
    Some(text)
}

/// The table of one cell: a row per estimator (its run count, then each
/// summary column's [`spread`]); columns no estimator has are left out.
fn cell_table(result: &ComparisonResult) -> String {
    let estimators = result.estimators();
    let values = |estimator, (_, key, _): &SummaryColumn| -> Vec<f64> {
        let get = METRIC_COLUMNS
            .iter()
            .find(|(name, _)| name == key)
            .map(|(_, get)| *get);
        get.map_or_else(Vec::new, |get| {
            result
                .records_of(estimator)
                .filter_map(|r| get(&r.metrics))
                .collect()
        })
    };
    let columns: Vec<&SummaryColumn> = SUMMARY_COLUMNS
        .iter()
        .filter(|column| estimators.iter().any(|&e| !values(e, column).is_empty()))
        .collect();
    let header: Vec<String> = ["estimator", "runs"]
        .into_iter()
        .map(String::from)
        .chain(columns.iter().map(|(h, _, _)| h.to_string()))
        .collect();
    let rows: Vec<Vec<String>> = estimators
        .iter()
        .map(|&e| {
            let runs = result.records_of(e).count();
            let mut row = vec![e.to_string(), runs.to_string()];
            row.extend(columns.iter().map(|column| {
                spread(&values(e, column), runs, column.2).unwrap_or_else(|| "-".into())
            }));
            row
        })
        .collect();
    html_table(&header, &rows)
}

/// `report.html` (see the module documentation) of the cells' results
/// without the machine's fields, `plan_text` being `plan.toml`.
fn report_html(
    plan: &Plan,
    plan_text: &str,
    cells: &[Cell],
    results: &[ComparisonResult],
) -> String {
    let mut body = format!(
        "<p>{} cell(s) of {} run(s) each, seeds {} to {}. Each entry is mean ± sample \
         standard deviation [minimum, maximum] over the runs. Wall-clock times and memory are \
         in each cell's <code>timing.csv</code>; every run's values in <code>sweep.csv</code>.</p>\n\
         <h2>Plan</h2>\n<pre>{}</pre>\n",
        cells.len(),
        plan.runs,
        plan.seed,
        plan.seed + plan.runs.saturating_sub(1) as u64,
        escape(plan_text)
    );
    for (c, (cell, result)) in cells.iter().zip(results).enumerate() {
        let dir = cell_dir(c);
        body.push_str(&format!(
            "<h2 id=\"{dir}\">{dir}: {}, {} association, noise scale {}, {} particles</h2>\n\
             <p>{} steps. Files: <a href=\"{dir}/summary.txt\">summary.txt</a>, \
             <a href=\"{dir}/metrics.csv\">metrics.csv</a>, \
             <a href=\"{dir}/metrics.json\">metrics.json</a>.</p>\n",
            escape(&cell.source),
            cell.association,
            cell.noise_scale,
            cell.particles,
            result.steps
        ));
        body.push_str(&cell_table(result));
        for note in &result.notes {
            body.push_str(&format!("<p>note: {}</p>\n", escape(note)));
        }
    }
    page("diptych sweep", "", &body)
}

/// A CSV field, quoted when it holds a comma, a quote or a line break.
fn csv_field(text: &str) -> String {
    if text.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_spread_is_mean_deviation_and_range_with_the_runs_that_have_it() {
        let format: fn(f64) -> String = |v| format!("{v:.2}");
        assert_eq!(
            spread(&[1.0, 2.0, 3.0], 3, format).as_deref(),
            Some("2.00 ± 1.00 [1.00, 3.00]")
        );
        assert_eq!(
            spread(&[0.5], 4, format).as_deref(),
            Some("0.50 (1 of 4 runs)")
        );
        assert_eq!(spread(&[], 4, format), None);
    }

    #[test]
    fn shards_are_zero_based_and_checked() {
        assert_eq!(
            "3/10".parse::<Shard>().ok(),
            Some(Shard {
                index: 3,
                count: 10
            })
        );
        for bad in ["10/10", "1/0", "0", "a/2", "-1/2"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad} accepted");
        }
        let message = "2/2".parse::<Shard>().err().map(|e| e.to_string());
        assert!(message.is_some_and(|m| m.contains("0-based")));
    }

    #[test]
    fn the_shards_cover_every_unit_once() {
        for count in 1..7 {
            for unit in 0..40 {
                let takers = (0..count)
                    .filter(|&i| Shard { index: i, count }.takes(unit))
                    .count();
                assert_eq!(takers, 1);
            }
        }
    }

    #[test]
    fn a_plan_is_the_product_of_its_lists() {
        let plan: Plan = toml::from_str(
            "sources = [\"sim:loop\", \"sim:figure8\"]\nnoise_scales = [1.0, 2.0]\nparticles = [10, 20, 30]\nruns = 2\n",
        )
        .expect("a valid plan");
        plan.validate().expect("valid");
        let cells = plan.cells();
        assert_eq!(cells.len(), 12);
        assert_eq!(cells[1].particles, 20);
        assert_eq!(cells[3].noise_scale, 2.0);
        assert_eq!(cells[6].source, "sim:figure8");
        assert_eq!(
            plan.config(&cells[0]).estimators,
            EstimatorKind::ALL.to_vec()
        );
    }

    #[test]
    fn the_example_plan_is_valid() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/sweep-plan.toml");
        let plan = Plan::read(&path).expect("the example plan reads");
        assert_eq!(plan.cells().len(), 8);
    }

    #[test]
    fn unknown_keys_and_repeated_values_are_refused() {
        let unknown = toml::from_str::<Plan>("sources = [\"sim:loop\"]\nnoise = [1.0]\n");
        assert!(unknown.is_err_and(|e| e.to_string().contains("noise")));
        let plan: Plan =
            toml::from_str("sources = [\"sim:loop\"]\nparticles = [5, 5]\n").expect("parses");
        assert!(plan.validate().is_err_and(|e| e.contains("particles")));
    }
}

//! One entry point for every place a dataset can come from: a file, a
//! directory in the MRCLAM or raw Victoria Park layout, an embedded name, or
//! a simulated world `sim:<world>`.
//!
//! Formats are detected from the content; `format` overrides detection.

use crate::error::DatasetError;
#[cfg(feature = "embedded")]
use crate::format::read_graph_str;
use crate::format::{Format, ReadOptions, Warning, read_graph};
use crate::simulator::{SimConfig, SimWorld, simulate};
#[cfg(feature = "embedded")]
use crate::{embedded, stream_embedded};
use crate::{mrclam, stream_io, victoria};
use diptych_core::graph::PoseGraph;
use diptych_core::stream::Stream;
use std::path::{Path, PathBuf};

/// How to read a dataset.
#[derive(Clone, Debug, PartialEq)]
pub struct SourceOptions {
    /// Format name overriding detection: a graph format
    /// ([`Format::from_name`]), `stream` (diptych stream JSON),
    /// `victoria-raw` or `mrclam` (directories).
    pub format: Option<String>,
    /// Robot number for MRCLAM directories.
    pub robot: u32,
    /// Options of the graph readers.
    pub read: ReadOptions,
    /// Seed of a simulated world.
    pub seed: u64,
    /// Multiplier of the motion noise applied in a simulated world.
    pub noise_scale: f64,
    /// Keep only the first `steps` steps of a stream.
    pub steps: Option<usize>,
}

impl Default for SourceOptions {
    fn default() -> Self {
        Self {
            format: None,
            robot: 1,
            read: ReadOptions::default(),
            seed: 1,
            noise_scale: 1.0,
            steps: None,
        }
    }
}

/// A loaded dataset.
#[derive(Clone, Debug, PartialEq)]
pub enum Dataset {
    /// A pose graph, with the format it was read in and the reader's warnings.
    Graph {
        /// The graph.
        graph: PoseGraph,
        /// The format it was read in.
        format: Format,
        /// What the reader accepted but reported.
        warnings: Vec<Warning>,
    },
    /// A step stream (boxed: a stream header is much larger than a graph's).
    Stream(Box<Stream>),
}

/// A dataset with the name it was asked for by.
#[derive(Clone, Debug, PartialEq)]
pub struct Loaded {
    /// The file, directory, embedded or simulated name asked for.
    pub name: String,
    /// The format it was read in: a graph format's name, `victoria-raw`,
    /// `mrclam`, `stream` (diptych stream JSON) or `simulated`.
    pub format: String,
    /// What was read.
    pub dataset: Dataset,
}

impl Loaded {
    /// The dataset as a pose graph: a graph as it is, a stream through
    /// [`diptych_core::stream_graph::stream_to_pose_graph`] (known associations only).
    pub fn to_graph(&self) -> Result<PoseGraph, DatasetError> {
        match &self.dataset {
            Dataset::Graph { graph, .. } => Ok(graph.clone()),
            Dataset::Stream(stream) => {
                Ok(diptych_core::stream_graph::stream_to_pose_graph(stream)?)
            }
        }
    }

    /// The dataset as a step stream, or an error naming it for a pose graph.
    pub fn into_stream(self) -> Result<Stream, DatasetError> {
        match self.dataset {
            Dataset::Stream(stream) => Ok(*stream),
            Dataset::Graph { .. } => Err(DatasetError::Unrecognised(format!(
                "{}: a pose graph, not a step stream (controls and observations); \
                 use a stream dataset such as victoria-park-raw, mrclam7-r1 or sim:loop",
                self.name
            ))),
        }
    }
}

const SIM_PREFIX: &str = "sim:";

/// Loads the dataset `spec`: a simulated world `sim:<world>`, an existing
/// file or directory, or an embedded name (in that order).
pub fn open(spec: &str, options: &SourceOptions) -> Result<Loaded, DatasetError> {
    let (format, dataset) = if let Some(world) = spec.strip_prefix(SIM_PREFIX) {
        (
            "simulated",
            Dataset::Stream(Box::new(simulated(world, options)?)),
        )
    } else if Path::new(spec).is_dir() {
        let (format, stream) = directory(Path::new(spec), options)?;
        (format, Dataset::Stream(Box::new(stream)))
    } else if Path::new(spec).is_file() {
        file(Path::new(spec), options)?
    } else {
        embedded_dataset(spec, options)?
    };
    let (format, dataset) = match dataset {
        Dataset::Stream(stream) => (
            format.to_string(),
            Dataset::Stream(Box::new(truncated(*stream, options.steps))),
        ),
        Dataset::Graph {
            format: graph_format,
            graph,
            warnings,
        } => (
            graph_format.name().to_string(),
            Dataset::Graph {
                graph,
                format: graph_format,
                warnings,
            },
        ),
    };
    Ok(Loaded {
        name: spec.to_string(),
        format,
        dataset,
    })
}

fn simulated(world: &str, options: &SourceOptions) -> Result<Stream, DatasetError> {
    if let Some(laser_world) = crate::laser_simulator::LaserWorld::from_name(world) {
        return crate::laser_simulator::simulate_named(
            &laser_world,
            options.seed,
            options.noise_scale,
        )
        .map_err(|e| DatasetError::Unrecognised(format!("simulator: {}", e.0)));
    }
    let world = SimWorld::from_name(world).ok_or_else(|| {
        let names: Vec<&str> = crate::simulator::SIM_WORLDS
            .iter()
            .chain(crate::laser_simulator::LASER_WORLDS.iter())
            .map(|(n, _)| *n)
            .collect();
        DatasetError::Unrecognised(format!(
            "unknown simulated world '{world}'; known: {}",
            names.join(", ")
        ))
    })?;
    let config = SimConfig {
        seed: options.seed,
        world,
        noise_scale: options.noise_scale,
        ..SimConfig::default()
    };
    simulate(&config).map_err(|e| DatasetError::Unrecognised(format!("simulator: {}", e.0)))
}

const VICTORIA_RAW: &str = "victoria-raw";
const MRCLAM: &str = "mrclam";

fn directory(dir: &Path, options: &SourceOptions) -> Result<(&'static str, Stream), DatasetError> {
    let kind = options.format.as_deref().map(str::to_ascii_lowercase);
    let is_victoria = dir.join("controls.csv").is_file() && dir.join("observations.csv").is_file();
    let odometry = dir.join(format!("Robot{}_Odometry.dat", options.robot));
    let is_mrclam = odometry.is_file() || dir.join("Barcodes.dat").is_file();
    match kind.as_deref() {
        Some(VICTORIA_RAW) => Ok((VICTORIA_RAW, victoria::read_victoria_park_dir(dir)?)),
        Some(MRCLAM) => Ok((MRCLAM, mrclam::read_mrclam_dir(dir, options.robot)?.stream)),
        Some(other) => Err(DatasetError::Unrecognised(format!(
            "{}: a directory is read as 'victoria-raw' or 'mrclam', not '{other}'",
            dir.display()
        ))),
        None if is_victoria => Ok((VICTORIA_RAW, victoria::read_victoria_park_dir(dir)?)),
        None if is_mrclam => Ok((MRCLAM, mrclam::read_mrclam_dir(dir, options.robot)?.stream)),
        None => Err(DatasetError::Unrecognised(format!(
            "{}: not a dataset directory (expected the raw Victoria Park files controls.csv, \
             observations.csv, scans.csv, gps.csv, or the MRCLAM files Robot{}_Odometry.dat, ...)",
            dir.display(),
            options.robot
        ))),
    }
}

fn file(path: &Path, options: &SourceOptions) -> Result<(&'static str, Dataset), DatasetError> {
    let is_stream = match options.format.as_deref() {
        Some(name) => name.eq_ignore_ascii_case("stream"),
        None => looks_like_stream_json(path)?,
    };
    if is_stream {
        return Ok((
            "stream",
            Dataset::Stream(Box::new(stream_io::read_stream(path)?)),
        ));
    }
    let format = options
        .format
        .as_deref()
        .map(Format::from_name)
        .transpose()?;
    let (graph, warnings) = read_graph(path, format, &options.read)?;
    let format = match format {
        Some(f) => f,
        None => detected_format(path)?,
    };
    Ok((
        "graph",
        Dataset::Graph {
            graph,
            format,
            warnings,
        },
    ))
}

fn looks_like_stream_json(path: &Path) -> Result<bool, DatasetError> {
    let bytes = read_bytes(path)?;
    Ok(bytes
        .iter()
        .find(|b| !b.is_ascii_whitespace())
        .is_some_and(|&b| b == b'{'))
}

fn detected_format(path: &Path) -> Result<Format, DatasetError> {
    let bytes = read_bytes(path)?;
    std::str::from_utf8(&bytes)
        .ok()
        .and_then(Format::detect)
        .or_else(|| Format::from_extension(path))
        .ok_or_else(|| DatasetError::Unrecognised(format!("{}: unknown format", path.display())))
}

fn read_bytes(path: &Path) -> Result<Vec<u8>, DatasetError> {
    std::fs::read(path).map_err(|source| DatasetError::Io {
        file: PathBuf::from(path),
        source,
    })
}

#[cfg(not(feature = "embedded"))]
fn embedded_dataset(
    name: &str,
    _options: &SourceOptions,
) -> Result<(&'static str, Dataset), DatasetError> {
    Err(DatasetError::Unrecognised(format!(
        "'{name}' is neither a file, a directory nor sim:<world>; this build of \
         diptych-datasets has no embedded datasets (cargo feature `embedded`)"
    )))
}

#[cfg(feature = "embedded")]
fn embedded_dataset(
    name: &str,
    options: &SourceOptions,
) -> Result<(&'static str, Dataset), DatasetError> {
    if let Some(stream) = stream_embedded::embedded_stream(name) {
        let format = if name.starts_with("mrclam") {
            MRCLAM
        } else {
            VICTORIA_RAW
        };
        return Ok((format, Dataset::Stream(Box::new(stream?))));
    }
    match embedded::graph(name) {
        Some(found) => {
            let (graph, warnings) =
                read_graph_str(found.text, found.file, Some(found.format), &options.read)?;
            Ok((
                "graph",
                Dataset::Graph {
                    graph,
                    format: found.format,
                    warnings,
                },
            ))
        }
        None => Err(DatasetError::Unrecognised(format!(
            "'{name}' is neither a file, a directory, an embedded dataset nor sim:<world>; \
             `diptych datasets` lists the embedded ones"
        ))),
    }
}

/// Keeps the first `steps` steps of a stream (and the matching ground truth).
pub fn truncated(mut stream: Stream, steps: Option<usize>) -> Stream {
    let Some(n) = steps else { return stream };
    if n >= stream.steps.len() {
        return stream;
    }
    stream.steps.truncate(n);
    if let Some(truth) = stream.truth.as_mut() {
        if !truth.poses.is_empty() {
            truth.poses.truncate(n + 1);
        }
        if !truth.associations.is_empty() {
            truth.associations.truncate(n);
        }
        let end = stream.steps.last().map_or(stream.initial_time, |s| s.time);
        truth.positions.retain(|(t, _)| *t <= end);
    }
    stream
}

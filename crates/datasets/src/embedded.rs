//! Datasets compiled into the library, so examples and tests need no
//! download. Sources and attribution: `data/README.md` of this crate.
//!
//! [`list`] names every embedded dataset. Pose graphs ([`EmbeddedKind::Graph`])
//! come with their text and format from [`graph`] and are read by
//! [`read`]; raw streams ([`EmbeddedKind::Stream`]) are listed in
//! [`STREAMS`] and read by the stream readers of this crate; laser logs
//! with their relations ([`EmbeddedKind::LaserLog`]) come from
//! [`laser_log`] and [`read_laser_log`], a registry of their own.

use crate::error::DatasetError;
use crate::format::{Format, ReadOptions, Warning, read_graph_str};
use crate::stream_embedded::EMBEDDED_STREAMS;
use diptych_core::graph::PoseGraph;
use serde::Serialize;
use std::sync::LazyLock;

/// What an embedded dataset is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub enum EmbeddedKind {
    /// A pose graph (see [`graph`]).
    Graph,
    /// A raw sensor stream (controls and observations).
    Stream,
    /// A laser log with its relations (see [`laser_log`]); its names are a
    /// registry of their own (`intel` the laser log is not `intel` the pose
    /// graph).
    LaserLog,
}

/// Name and description of an embedded dataset.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct EmbeddedInfo {
    /// Name to ask for it by (lowercase, `-` separated).
    pub name: &'static str,
    /// One line: what it is and its size.
    pub description: &'static str,
    /// Pose graph or stream.
    pub kind: EmbeddedKind,
}

/// An embedded pose-graph file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EmbeddedGraph {
    /// Its name.
    pub name: &'static str,
    /// The original file name (used in error messages).
    pub file: &'static str,
    /// The whole file.
    pub text: &'static str,
    /// Its format.
    pub format: Format,
}

struct GraphEntry {
    info: EmbeddedInfo,
    file: &'static str,
    text: &'static str,
    format: Format,
}

macro_rules! graph_entry {
    ($name:literal, $file:literal, $format:expr, $description:literal) => {
        GraphEntry {
            info: EmbeddedInfo {
                name: $name,
                description: $description,
                kind: EmbeddedKind::Graph,
            },
            file: $file,
            text: include_str!(concat!("../data/", $file)),
            format: $format,
        }
    };
}

const GRAPHS: &[GraphEntry] = &[
    graph_entry!(
        "m3500",
        "input_M3500_g2o.g2o",
        Format::G2o,
        "Manhattan world M3500 (Olson), 2D, 3500 poses, 5453 edges"
    ),
    graph_entry!(
        "intel",
        "input_INTEL_g2o.g2o",
        Format::G2o,
        "Intel Research Lab, 2D, 1228 poses, 1483 edges"
    ),
    graph_entry!(
        "sphere2500",
        "sphere2500.sesync.g2o",
        Format::G2o,
        "Sphere (Kaess), 3D, 2500 poses, 4949 edges"
    ),
    graph_entry!(
        "garage",
        "parking-garage.g2o",
        Format::G2o,
        "Parking garage, 3D, 1661 poses, 6275 edges"
    ),
    graph_entry!(
        "victoria-park",
        "victoriaPark.isam.txt",
        Format::Isam,
        "Victoria Park (Nebot), 2D landmark SLAM, 6969 poses, 151 landmarks, 3640 landmark measurements"
    ),
    graph_entry!(
        "pose2example",
        "pose2example.txt",
        Format::G2o,
        "GTSAM pose2example, 2D, 11 poses, 12 edges"
    ),
    graph_entry!(
        "pose3example",
        "pose3example.txt",
        Format::G2o,
        "GTSAM pose3example, 3D, 5 poses, 6 edges"
    ),
    graph_entry!(
        "smallgrid3d",
        "smallGrid3D.g2o",
        Format::G2o,
        "Small 3D grid, 125 poses, 297 edges"
    ),
    graph_entry!(
        "tinygrid3d",
        "tinyGrid3D.g2o",
        Format::G2o,
        "Tiny 3D grid, 9 poses, 11 edges"
    ),
    graph_entry!(
        "w100",
        "w100.graph",
        Format::Toro,
        "W100 Manhattan world (TORO), 2D, 100 poses, 300 edges, 40 EQUIV"
    ),
    graph_entry!(
        "example",
        "example.graph",
        Format::Toro,
        "GTSAM example.graph, 2D bearing-range SLAM, 95 poses, 24 landmarks, 422 observations"
    ),
];

/// Embedded raw streams: names and descriptions only; their data and
/// readers live with the stream readers. To add one, append an entry with
/// `kind: EmbeddedKind::Stream`.
pub const STREAMS: &[EmbeddedInfo] = &[
    EmbeddedInfo {
        name: EMBEDDED_STREAMS[0].0,
        description: EMBEDDED_STREAMS[0].1,
        kind: EmbeddedKind::Stream,
    },
    EmbeddedInfo {
        name: EMBEDDED_STREAMS[1].0,
        description: EMBEDDED_STREAMS[1].1,
        kind: EmbeddedKind::Stream,
    },
];

/// An embedded laser log: a CARMEN log (gzip-compressed) and the
/// Kümmerle et al. relations file that scores a trajectory on it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EmbeddedLaserLog {
    /// Its name in the laser-log registry.
    pub name: &'static str,
    /// The log's file name (used in error messages).
    pub file: &'static str,
    /// The log's bytes, as [`crate::carmen::read_carmen`] reads them.
    pub bytes: &'static [u8],
    /// The relations file's name (used in error messages).
    pub relations_file: &'static str,
    /// The relations file's text.
    pub relations: &'static str,
}

const LASER_LOGS: &[(EmbeddedInfo, EmbeddedLaserLog)] = &[(
    EmbeddedInfo {
        name: "intel",
        description: "Intel Research Lab laser log (Hähnel), CARMEN rebuilt from a ROS bag: \
                      13631 scans of 180 beams, 26915 ODOM, 2691 s, with Kümmerle et al.'s 2984 relations",
        kind: EmbeddedKind::LaserLog,
    },
    EmbeddedLaserLog {
        name: "intel",
        file: "intel.from-bag.clf.gz",
        bytes: include_bytes!("../data/laser/intel.from-bag.clf.gz"),
        relations_file: "intel.relations",
        relations: include_str!("../data/laser/intel.relations"),
    },
)];

/// The embedded laser log called `name`, if there is one.
pub fn laser_log(name: &str) -> Option<EmbeddedLaserLog> {
    LASER_LOGS
        .iter()
        .find(|(info, _)| info.name == name)
        .map(|(_, log)| *log)
}

/// Reads the embedded laser log called `name` (default reader options)
/// and its relations.
pub fn read_laser_log(
    name: &str,
) -> Result<(crate::carmen::CarmenLog, Vec<crate::relations::Relation>), DatasetError> {
    let log = laser_log(name).ok_or_else(|| {
        let names: Vec<&str> = LASER_LOGS.iter().map(|(info, _)| info.name).collect();
        DatasetError::Unrecognised(format!(
            "no embedded laser log `{name}`; known: {}",
            names.join(", ")
        ))
    })?;
    let carmen = crate::carmen::read_carmen(
        log.bytes,
        std::path::Path::new(log.file),
        &crate::carmen::CarmenReadOptions::default(),
    )?;
    let relations =
        crate::relations::read_relations(log.relations, std::path::Path::new(log.relations_file))?;
    Ok((carmen, relations))
}

static LIST: LazyLock<Vec<EmbeddedInfo>> = LazyLock::new(|| {
    GRAPHS
        .iter()
        .map(|g| g.info)
        .chain(STREAMS.iter().copied())
        .chain(LASER_LOGS.iter().map(|(info, _)| *info))
        .collect()
});

/// Every embedded dataset: graphs, streams, then laser logs.
pub fn list() -> &'static [EmbeddedInfo] {
    &LIST
}

/// The embedded pose graph called `name`, if there is one.
pub fn graph(name: &str) -> Option<EmbeddedGraph> {
    GRAPHS
        .iter()
        .find(|g| g.info.name == name)
        .map(|g| EmbeddedGraph {
            name: g.info.name,
            file: g.file,
            text: g.text,
            format: g.format,
        })
}

/// Reads the embedded pose graph called `name` with default options.
pub fn read(name: &str) -> Result<(PoseGraph, Vec<Warning>), DatasetError> {
    let g = graph(name).ok_or_else(|| {
        let names: Vec<&str> = GRAPHS.iter().map(|g| g.info.name).collect();
        DatasetError::Unrecognised(format!(
            "no embedded pose graph `{name}`; known: {}",
            names.join(", ")
        ))
    })?;
    read_graph_str(g.text, g.file, Some(g.format), &ReadOptions::default())
}

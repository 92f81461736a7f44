//! Datasets for diptych: readers and writers of the shared data types of
//! `diptych-core` (pose graphs and step streams) with typed errors, the
//! seeded simulator and the embedded datasets.
//!
//! The embedded datasets (16 MB of text: the standard pose graphs, Victoria
//! Park and MRCLAM dataset 7; and the 3.5 MB Intel laser log with its
//! relations) compile only with the cargo feature `embedded`, which the
//! `diptych` facade, the CLI and the comparison runner turn on. Without it
//! the [`embedded`] and [`stream_embedded`] modules do not exist and
//! [`source::open`] knows files, directories and simulated worlds only.
//!
//! Conventions: poses are `world_from_body`; an edge `i -> j` measures
//! `T_i^-1 T_j`; information matrices are stored in the tangent order of the
//! variable (`[x, y, theta]` for SE2, `[omega, v]` for SE3, GTSAM's order).

mod builder;
pub mod carmen;
#[cfg(feature = "embedded")]
pub mod embedded;
pub mod error;
pub mod format;
pub mod g2o;
pub mod isam;
pub mod laser_simulator;
pub mod laser_source;
mod lines;
pub mod mrclam;
pub mod relations;
pub mod rosbag;
pub mod simulator;
pub mod source;
#[cfg(feature = "embedded")]
pub mod stream_embedded;
pub mod stream_io;
mod stream_parse;
pub mod stream_summary;
pub mod toro;
pub mod tum;
pub mod victoria;

pub use error::{DatasetError, ParseError};
pub use format::{
    Format, INFORMATION_REPAIR_FLOOR, ReadOptions, Se3InfoConvention, Warning, read_graph,
    read_graph_bytes, read_graph_str, write_graph,
};

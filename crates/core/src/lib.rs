//! diptych-core: the shared vocabulary every estimator and every reader
//! meets data through.
//!
//! - Keys and values: [`VarId`] (a pose or a landmark), [`Value`] (SE2, SE3,
//!   Point2, Point3).
//! - Pose graphs: [`PoseGraph`] of [`Factor`]s ([`FactorKind`]: measurements
//!   as data, with their information matrices), and the operations on them
//!   ([`graph_ops`]: chaining initialisation, connected components, summary).
//! - Streams: a [`Stream`] of [`Step`]s (controls, then the [`Observation`]s
//!   made from the resulting pose), its motion model and landmark [`Sensor`], and
//!   [`GroundTruth`]; [`stream_graph`] turns a stream into its factors.
//! - Laser scans ([`laser`]): a [`LaserScan`] with its [`LaserGeometry`],
//!   carried by a [`Step`].
//! - Online estimation: the [`OnlineEstimator`] trait and its [`Estimate`].
//! - Data association ([`association`]): the setting every estimator takes,
//!   the gates, the choice rules and the optimal assignment.
//!
//! Conventions: poses are `world_from_body`; an edge `i -> j` measures
//! `T_i^-1 T_j`; information matrices are stored in the tangent order of the
//! variable (`[x, y, theta]` for SE2, `[omega, v]` for SE3, GTSAM's order).
//! Units: metres, radians, seconds.

pub mod association;
pub mod error;
pub mod estimator;
pub mod graph;
pub mod graph_ops;
pub mod laser;
pub mod stream;
pub mod stream_graph;

pub use association::{Association, AssociationError, Exclusion, Gates, Rule};
pub use error::InvalidData;
pub use estimator::{Estimate, EstimatorError, OnlineEstimator, ParticleState, SetupError};
pub use graph::{Factor, FactorKind, PoseGraph, Value, VarId};
pub use graph_ops::{GraphSummary, initialise_by_chaining, summarise};
pub use laser::{LaserGeometry, LaserScan};
pub use stream::{GroundTruth, Observation, Sensor, SensorKind, Step, Stream};

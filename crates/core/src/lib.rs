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
//!
//! A two-pose graph, built by hand and initialised by chaining its edge:
//!
//! ```
//! use diptych_core::{Factor, FactorKind, PoseGraph, Value, VarId, initialise_by_chaining};
//! use diptych_geometry::{LieGroup, Se2};
//! use nalgebra::Matrix3;
//!
//! let mut graph = PoseGraph::default();
//! graph.values.insert(VarId::Pose(0), Value::Pose2(Se2::identity()));
//! graph.fixed.insert(VarId::Pose(0));
//! graph.factors.push(Factor {
//!     kind: FactorKind::Between2 {
//!         from: VarId::Pose(0),
//!         to: VarId::Pose(1),
//!         z: Se2::new(1.0, 0.0, 0.5),
//!         information: Matrix3::identity(),
//!     },
//!     line: None,
//! });
//! initialise_by_chaining(&mut graph);
//! let Some(Value::Pose2(p1)) = graph.values.get(&VarId::Pose(1)) else { panic!() };
//! assert!((p1.x() - 1.0).abs() < 1e-12 && (p1.theta() - 0.5).abs() < 1e-12);
//! ```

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

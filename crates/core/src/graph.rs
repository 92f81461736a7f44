//! Pose graphs: variables with initial values and measurement factors.

use diptych_geometry::{Se2, Se3};
use nalgebra::{Matrix2, Matrix3, Matrix6, Vector2, Vector3};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};

/// A variable's identity. Poses and landmarks have separate id spaces;
/// readers of formats with one shared id space (g2o, TORO) keep the file's
/// ids and reject a pose and a landmark with the same id.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum VarId {
    /// A robot pose.
    Pose(u64),
    /// A point landmark.
    Landmark(u64),
}

/// A variable's value.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Value {
    /// Planar pose.
    Pose2(Se2),
    /// Spatial pose.
    Pose3(Se3),
    /// Planar point (metres).
    Point2(Vector2<f64>),
    /// Spatial point (metres).
    Point3(Vector3<f64>),
}

/// What a factor measures. Information matrices are in the tangent order of
/// the measurement (`[x, y, theta]`, `[omega, v]`, `[range, bearing]`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum FactorKind {
    /// `z ~ T_from^-1 T_to` in SE2.
    Between2 {
        /// Observing pose.
        from: VarId,
        /// Observed pose.
        to: VarId,
        /// Measured relative pose.
        z: Se2,
        /// Information over `[x, y, theta]`.
        information: Matrix3<f64>,
    },
    /// `z ~ T_from^-1 T_to` in SE3.
    Between3 {
        /// Observing pose.
        from: VarId,
        /// Observed pose.
        to: VarId,
        /// Measured relative pose.
        z: Se3,
        /// Information over `[omega, v]`.
        information: Matrix6<f64>,
    },
    /// Prior on an SE2 pose.
    Prior2 {
        /// The pose.
        var: VarId,
        /// Prior mean.
        z: Se2,
        /// Information over `[x, y, theta]`.
        information: Matrix3<f64>,
    },
    /// Prior on an SE3 pose.
    Prior3 {
        /// The pose.
        var: VarId,
        /// Prior mean.
        z: Se3,
        /// Information over `[omega, v]`.
        information: Matrix6<f64>,
    },
    /// Landmark position in the frame of a planar pose: `z ~ R^T (l - t)`.
    Position2 {
        /// Observing pose.
        pose: VarId,
        /// Observed landmark.
        landmark: VarId,
        /// Measured position.
        z: Vector2<f64>,
        /// Information over `[x, y]`.
        information: Matrix2<f64>,
    },
    /// Landmark position in the frame of a spatial pose: `z ~ R^T (l - t)`.
    Position3 {
        /// Observing pose.
        pose: VarId,
        /// Observed landmark.
        landmark: VarId,
        /// Measured position.
        z: Vector3<f64>,
        /// Information over `[x, y, z]`.
        information: Matrix3<f64>,
    },
    /// Range and bearing of a landmark from a planar pose.
    RangeBearing2 {
        /// Observing pose.
        pose: VarId,
        /// Observed landmark.
        landmark: VarId,
        /// Range, metres.
        range: f64,
        /// Bearing from the body x axis, radians.
        bearing: f64,
        /// Information over `[range, bearing]`.
        information: Matrix2<f64>,
    },
}

/// One measurement of a pose graph.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Factor {
    /// What is measured.
    pub kind: FactorKind,
    /// 1-based line of the source file it was read from, if any.
    pub line: Option<usize>,
}

/// A pose graph: initial values, factors and optional ground truth.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseGraph {
    /// Initial value of every variable.
    pub values: BTreeMap<VarId, Value>,
    /// Every measurement, in file order.
    pub factors: Vec<Factor>,
    /// True values where the dataset has them.
    pub ground_truth: Option<BTreeMap<VarId, Value>>,
    /// Variables held constant at their initial value (g2o `FIX` lines).
    /// A fixed variable is not optimised; it adds no cost term.
    #[serde(default)]
    pub fixed: BTreeSet<VarId>,
}

//! diptych: a factor-graph smoother and a FastSLAM particle filter on the same
//! models and datasets.
//!
//! This facade re-exports the member crates; see `ARCHITECTURE.md` for how
//! they fit together.

pub use diptych_certify as certify;
pub use diptych_core as core;
pub use diptych_datasets as datasets;
pub use diptych_ekf as ekf;
pub use diptych_eval as eval;
pub use diptych_fastslam as fastslam;
pub use diptych_geometry as geometry;
pub use diptych_laser as laser;
pub use diptych_laser_graph as laser_graph;
pub use diptych_models as models;
pub use diptych_smoother as smoother;

/// The names most programs need, in one import: `use diptych::prelude::*;`.
///
/// The shared vocabulary (graphs, streams, the online estimator trait, its
/// estimate, the association setting), the smoother's prelude (keys, values,
/// factors, `optimize`, iSAM2), the filters, and the evaluator's scoring.
pub mod prelude {
    pub use diptych_core::{
        Association, Estimate, EstimatorError, Exclusion, Factor, FactorKind, Gates,
        OnlineEstimator, PoseGraph, Rule, SetupError, Step, Stream, Value, VarId,
    };
    pub use diptych_ekf::{EkfConfig, EkfSlam};
    pub use diptych_eval::{ScoreSettings, score_estimate, score_online};
    pub use diptych_fastslam::{FastSlam, FastSlamConfig, FastSlamVersion};
    pub use diptych_geometry::{LieGroup, Se2, Se3};
    pub use diptych_smoother::isam2::{Isam2Estimator, Isam2EstimatorConfig};
    pub use diptych_smoother::prelude::*;
}

//! Metrics that compare SLAM estimators on the same data.
//!
//! Every metric states its formula in its doc comment. Conventions:
//! - Poses are `world_from_body` ([`diptych_geometry::Se2`], [`diptych_geometry::Se3`]);
//!   the estimated and true trajectories are paired by index (see
//!   [`ate::pair_with_truth`] and [`ate::pair_fixes_by_interpolation`] to build pairs).
//! - Alignments map the *estimated* frame onto the *true* frame:
//!   `p_true ~ s R p_est + t`.
//! - Covariances of SE2 poses are over the right tangent `[x, y, theta]`
//!   (`truth = estimate * Exp(xi)`, `xi ~ N(0, P)`); of SE3 poses over
//!   `[omega, v]`.
//! - Units: metres, radians, seconds, bytes.
//!
//! Metrics: absolute trajectory error after Horn/Umeyama alignment
//! ([`ate`]), relative pose error ([`rpe`]), landmark map error after a gated
//! Hungarian assignment ([`map`], [`diptych_core::association::hungarian()`]), NEES with chi-square bounds
//! ([`mod@nees`], [`chi2`]), data-association accuracy ([`association`]), and time
//! and memory ([`resources`]). [`scoring`] applies them to one final
//! estimate of a stream; the runner and every command that prints one of
//! these metrics go through it.
//!
//! The side-by-side comparison: [`compare`] runs every chosen estimator
//! ([`EstimatorKind`]) on the same steps of a [`StreamSource`] over Monte
//! Carlo runs ([`runner`]; in parallel, or one after another to measure
//! each estimator's peak memory; optionally with a per-estimator time
//! limit), scores each run ([`results`]) and writes a
//! report directory ([`report`]: `metrics.json`, `metrics.csv`, TUM
//! trajectories, SVG and PNG figures, a self-contained `report.html`).
//!
//! On a laser log, [`compare_laser`] runs raw odometry, scan-matching
//! odometry alone, grid FastSLAM and the laser pose graph on the same
//! stream and scores each by the relations metric and the ATE;
//! [`write_laser_report`] writes its report directory.
//! [`mod@closure_precision`] checks a laser pose graph's accepted loop
//! closures against the relations where they overlap.
//!
//! [`sweep`]: a TOML plan of comparisons, run whole or in shards of
//! (comparison, run) units anywhere and merged into the same files and
//! report.
//!
//! [`certification`]: one certified solve of a pose graph (SE-Sync from a
//! start of the smoother's, or the exact SDP with the feature `sdp`), which
//! the command line and the Python package share.
//!
//! Cargo features (both off by default, on in the `diptych` command and the
//! `diptych` facade): `progress`, terminal progress bars of the comparison
//! ([`Progress`]`::Bars`, indicatif); `figures`, the figures and the HTML
//! page of the report (`plots`, `bitmap`; plotters, png, ab_glyph). Without
//! them the metrics, the runner, the report's JSON, CSV and TUM files and
//! the sweep's tables page are all there. `sdp` (off) adds the exact SDP to
//! [`certification`] (clarabel, a system OpenBLAS).
//!
//! Scoring an estimator's final estimate against the simulator's truth:
//!
//! ```
//! use diptych_core::OnlineEstimator;
//! use diptych_datasets::simulator::{SimConfig, simulate};
//! use diptych_ekf::{EkfConfig, EkfSlam};
//! use diptych_eval::{ScoreSettings, score_estimate};
//!
//! let stream = simulate(&SimConfig::default()).unwrap();
//! let mut ekf = EkfSlam::new(EkfConfig::known()).unwrap();
//! ekf.reset(&stream).unwrap();
//! for step in &stream.steps {
//!     ekf.step(step).unwrap();
//! }
//! let estimate = ekf.estimate();
//! let score = score_estimate(
//!     &stream,
//!     &estimate.trajectory,
//!     &estimate.landmarks,
//!     None,
//!     &ScoreSettings::default(),
//! )
//! .unwrap();
//! let ate = score.ate.unwrap();
//! assert!(ate.rmse < 1.0, "ATE {} m", ate.rmse);
//! ```

#![warn(missing_docs)]

pub mod align;
pub mod association;
pub mod ate;
#[cfg(feature = "figures")]
pub mod bitmap;
pub mod certification;
pub mod closure_precision;
mod error;
pub mod estimators;
pub mod grid_slam;
pub mod laser_compare;
#[cfg(feature = "figures")]
pub mod laser_plots;
pub mod laser_slam;
pub mod laser_views;
pub mod loop_closure;
pub mod map;
pub mod nees;
#[cfg(feature = "figures")]
pub mod plots;
pub mod relations;
pub mod report;
pub mod resources;
pub mod results;
pub mod rpe;
pub mod runner;
pub mod scoring;
pub mod source;
pub mod sweep;

pub use align::{AlignmentMode, Similarity, umeyama};
pub use association::{AssociationAccuracy, association_accuracy};
pub use ate::{
    Ate, FixPairs, ate_positions, ate_se2, ate_se3, interpolate_se2, pair_fixes_by_interpolation,
    pair_with_truth,
};
pub use certification::{
    Certification, CertificationError, CertifyFigures, CertifyInit, CertifyMethod, certify_graph,
};
pub use closure_precision::{
    ClosureCheck, ClosurePrecision, ClosurePrecisionSettings, ClosureStatus, closure_precision,
    graph_closure_precision,
};
pub use diptych_core::association::{Assignment, hungarian};
pub use diptych_models::chi2::{self, chi2_cdf, chi2_quantile, normal_quantile};
pub use error::EvalError;
pub use estimators::{EstimatorKind, Snapshot, TrackedEstimator};
pub use grid_slam::{GridSlamRun, run_grid_fastslam, start_grid_fastslam};
pub use laser_compare::{
    LaserCompareConfig, LaserComparison, LaserEntry, LaserEstimator, compare_laser,
};
pub use laser_slam::{LaserSlamRun, run_laser_pose_graph};
pub use loop_closure::{
    AroundClosure, ClosureBelief, LoopClosure, beliefs_around_closure, closure_belief,
    find_loop_closure, identified_only,
};
pub use map::{LandmarkMatch, MapScore, map_error};
pub use nees::{
    NeesBand, average_nees_band, nees, pose_nees_se2, pose_nees_se3,
    sample_covariance_is_degenerate,
};
pub use relations::{MeanStd, RelationsScore, relations_score};
pub use report::{compare, write_laser_report, write_report};
pub use resources::{
    PeakMeter, TimeStats, parse_vm_hwm, peak_memory_bytes, reset_peak_memory,
    resident_memory_bytes, time_stats,
};
pub use results::{
    BatchStart, ComparisonPart, ComparisonResult, NeesOverTime, RunMetrics, RunRecord, RunStatus,
};
pub use rpe::{Rpe, RpeDelta, rpe_se2, rpe_se3};
pub use runner::{
    CompareConfig, Progress, ProgressEvent, merge_parts, relabel_stream, run_comparison, run_part,
};
pub use scoring::{EstimateScore, ScoreSettings, pose_times, score_estimate, score_online};
pub use source::StreamSource;

/// Why a metric cannot be computed from its inputs.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricError {
    /// Two sequences that must be paired have different lengths.
    #[error("length mismatch: {left} estimated items against {right} true items")]
    LengthMismatch {
        /// Length of the estimated sequence.
        left: usize,
        /// Length of the true sequence.
        right: usize,
    },
    /// Too few items for the metric.
    #[error("need at least {needed} items, got {found}")]
    TooFew {
        /// Smallest usable count.
        needed: usize,
        /// Count given.
        found: usize,
    },
    /// An input value is NaN or infinite.
    #[error("non-finite input: {0}")]
    NonFinite(&'static str),
    /// A covariance is not symmetric positive definite.
    #[error("covariance is not positive definite")]
    NotPositiveDefinite,
    /// The input is degenerate for the metric (e.g. all points coincide).
    #[error("degenerate input: {0}")]
    Degenerate(&'static str),
    /// A parameter is outside its domain.
    #[error("invalid argument: {0}")]
    InvalidArgument(&'static str),
    /// A probability or degrees of freedom outside a distribution's domain.
    #[error(transparent)]
    Quantile(#[from] diptych_models::QuantileError),
}

impl From<diptych_core::association::NonFiniteCost> for MetricError {
    fn from(_: diptych_core::association::NonFiniteCost) -> Self {
        Self::NonFinite("assignment cost")
    }
}

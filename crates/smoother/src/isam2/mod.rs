//! iSAM2: incremental smoothing and mapping on a Bayes tree (Kaess et al.
//! 2012; Dellaert and Kaess, *Factor Graphs for Robot Perception*, ch. 6-7).
//!
//! [`Isam2`] keeps a linearisation point `theta` for every variable, the
//! linearisation of every factor at it (in information form `H = J^T W J`,
//! `eta = -J^T W r`, or in whitened Jacobian form `W^(1/2) J`, `-W^(1/2) r`
//! with [`Factorization::Qr`]), and a Bayes tree of cliques whose dense conditionals
//! `R x_F + S x_S = d` are the square-root information of the linearised
//! graph eliminated in a fill-reducing order. The current estimate is
//! `theta (+) delta` (right retraction, see [`crate::values`]).
//!
//! Each [`Isam2::update`]:
//! 1. adds the new variables and factors and removes the retracted factors;
//! 2. every `relinearize_skip` updates, marks the variables whose `delta`
//!    reached the [`RelinearizeThreshold`] (fluid relinearisation), and,
//!    if asked for (off by default; not in GTSAM), the variables of every
//!    factor whose cost at the estimate departs from its linearised model
//!    by more than [`Isam2Params::model_error_threshold`] (stiff factors,
//!    such as the nearly singular information matrices of the Intel
//!    dataset), moves their `theta` to `theta (+) delta` and relinearises
//!    every factor on them;
//! 3. removes the top of the tree: every clique on a path from a clique
//!    holding an affected variable (new, relinearised, or touched by a
//!    new, removed or relinearised factor) to its root;
//! 4. re-eliminates the removed variables from their factors and from the
//!    cached marginals (on their separators) of the orphaned subtrees, in a
//!    minimum-degree order constrained to put the variables of the new
//!    factors last, and re-attaches the orphans;
//! 5. back-substitutes from the roots with GTSAM's wildfire rule: a
//!    re-eliminated clique is always solved and its variables marked
//!    changed, so the cliques below it are solved too; any other clique is
//!    solved only if a separator variable is marked changed, and its own
//!    variables are marked changed (and take their new `delta`) only if
//!    one moved by at least the wildfire threshold, otherwise they keep
//!    their previous `delta` and the descent stops there. A variable's
//!    `delta` thus never drifts from its conditional by small changes that
//!    are never passed on. [`Isam2::update_deferred`] leaves this step for
//!    later, as GTSAM's `ISAM2::update` does: it then runs at the next
//!    relinearisation check or [`Isam2::update_delta`], through every
//!    clique built since the last back-substitution.
//!
//! Robustness: a direction that nothing constrains (a pose first
//! constrained by a later factor, a gauge freedom) gives a zero pivot in
//! its clique's Cholesky factorisation (a zero diagonal of `R` with
//! [`Factorization::Qr`]). A unit information (standard
//! deviation 1 in the variable's tangent units, about the linearisation
//! point, so the variable stays where it was initialised) is added to that
//! pivot and the variable is named in [`UpdateResult::regularized`]. The
//! same happens to a pivot that cancellation left below 1e-10 of its
//! diagonal (very lopsided information matrices): adding information,
//! never removing it, keeps the rest of the factorisation positive
//! definite. QR applies the same test to the squared diagonal of `R`
//! (which is the Cholesky pivot) against the squared norm of the column's
//! stacked Jacobian rows (the original diagonal), and adds the same
//! information as an extra unit row, so both factorisations regularise
//! the same directions by the same amount. The
//! regularisation lasts only until the clique is re-eliminated, which
//! happens as soon as a factor reaches the variable.
//!
//! Marginal covariances ([`Isam2::marginal_covariance`],
//! [`Isam2::joint_marginal_covariance`]) are recovered from the Bayes tree
//! by propagating covariances down the root paths of the cliques concerned
//! (Kaess and Dellaert 2009), without refactorising.

mod dense;
mod engine;
mod estimator;
mod gating;
mod linear_factor;
mod marginals;
mod ordering;
mod replay;
mod tree;

pub use engine::Isam2;
pub use estimator::{Isam2Estimator, Isam2EstimatorConfig};
pub use gating::{GatingCache, PoseMarginals};
pub use replay::{ReplayOptions, ReplayReport, ReplayStep, replay_graph, replay_graph_with};

use crate::error::SmootherError;
use crate::values::Key;
use diptych_core::Value;
use serde::{Deserialize, Serialize};

/// When a variable is relinearised: its `delta` (tangent of the current
/// estimate at the linearisation point) reached the threshold in some
/// component, `|delta_i| >= threshold_i`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum RelinearizeThreshold {
    /// One threshold for every component of every variable.
    Uniform(f64),
    /// A threshold per variable type and tangent component (`[x, y, theta]`
    /// for SE2, `[omega, v]` for SE3, metres for points).
    PerType {
        /// SE2 poses.
        pose2: [f64; 3],
        /// SE3 poses.
        pose3: [f64; 6],
        /// Planar points.
        point2: [f64; 2],
        /// Spatial points.
        point3: [f64; 3],
        /// Every component of every variable of a user type (default 0:
        /// relinearised at every check where it moved).
        #[serde(default)]
        user: f64,
    },
}

impl RelinearizeThreshold {
    /// Whether `delta` of a variable calls for relinearisation; `builtin`
    /// is its value if it has a built-in type, `None` for a user type.
    pub fn exceeded(&self, builtin: Option<&Value>, delta: &[f64]) -> bool {
        let per_type: &[f64] = match (self, builtin) {
            (Self::Uniform(t), _) | (Self::PerType { user: t, .. }, None) => {
                return delta.iter().any(|d| d.abs() >= *t);
            }
            (Self::PerType { pose2, .. }, Some(Value::Pose2(_))) => pose2,
            (Self::PerType { pose3, .. }, Some(Value::Pose3(_))) => pose3,
            (Self::PerType { point2, .. }, Some(Value::Point2(_))) => point2,
            (Self::PerType { point3, .. }, Some(Value::Point3(_))) => point3,
        };
        delta.iter().zip(per_type).any(|(d, t)| d.abs() >= *t)
    }
}

/// How each clique is factorised (GTSAM's `ISAM2Params::Factorization`).
/// Both give the same conditional `R x_F + S x_S = d` (with a positive
/// diagonal of `R`) up to rounding, hence the same estimate; they differ in
/// cost and in accuracy on ill-conditioned cliques.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Factorization {
    /// Dense partial Cholesky of the clique's information matrix `A^T A`
    /// (GTSAM's default). Factors are kept linearised in information form
    /// (`dim x dim` each) and each child passes the Schur complement on
    /// its separator. Costs about `n^2 (f - f^3 / (3 n^2))` flops for a
    /// clique of `n` scalar variables of which `f` frontal, whatever the
    /// number of measurement rows; the fastest choice. Forming `A^T A`
    /// squares the condition number, so relative accuracy is lost in
    /// cliques whose information spans more than about 8 orders of
    /// magnitude.
    #[default]
    Cholesky,
    /// Householder QR of the clique's stacked whitened Jacobian rows: the
    /// factors' own rows (`A = sqrt(w) J`, `b = -sqrt(w) r`, kept in
    /// Jacobian form) and the square-root marginals `[R_m | d_m]` its
    /// children pass (GTSAM's `EliminateQR`). The first `f` rows of the
    /// triangular factor are the conditional, the next ones the
    /// square-root marginal on the separator. Costs about
    /// `2 n^2 (m - n / 3)` flops for `m` stacked rows (`m >= n`), several
    /// times the Cholesky cost, and more memory per factor when it has
    /// more rows than columns. Pick it when the information is
    /// ill-conditioned (very lopsided noise models, nearly parallel
    /// constraints) and accuracy matters more than time: it works on `A`,
    /// whose condition number is the square root of that of `A^T A`.
    Qr,
}

impl Factorization {
    /// The lower-case name (`cholesky`, `qr`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Cholesky => "cholesky",
            Self::Qr => "qr",
        }
    }
}

/// Parameters of [`Isam2`]; the defaults are GTSAM's `ISAM2Params` (with
/// `ISAM2GaussNewtonParams`): relinearisation threshold 0.1, check every 10
/// updates, wildfire threshold 0.001, Cholesky. `model_error_threshold` is
/// a test of our own that GTSAM does not have; it is off by default.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Isam2Params {
    /// Relinearisation threshold on `delta` (default 0.1 for every component).
    pub relinearize_threshold: RelinearizeThreshold,
    /// Check for relinearisation every this many updates (default 10; 0 never).
    pub relinearize_skip: usize,
    /// Opt-in, not in GTSAM (default 0: off). When positive, at a
    /// relinearisation check a factor whose cost at the current estimate
    /// differs from its quadratic model (its linearisation) by more than
    /// this, in cost units (half a squared whitened residual), has its
    /// variables relinearised whatever their `delta` (0.1 is a useful
    /// value). This catches stiff factors, for which a `delta` below the
    /// threshold is already far outside the range where the linearisation
    /// holds (the nearly singular information matrices of the Intel
    /// dataset). Only factors on a variable whose `delta` changed since the
    /// previous check are evaluated.
    #[serde(default)]
    pub model_error_threshold: f64,
    /// Wildfire threshold of the back-substitution (GTSAM's
    /// `optimizeWildfireNode` rule; default 0.001, 0 solves fully): a
    /// clique is re-solved when it was re-eliminated or a separator
    /// variable is marked changed; its frontal variables are then marked
    /// changed if it was re-eliminated or if one of them moved by at least
    /// this (infinity norm), and otherwise keep their previous `delta`.
    pub wildfire_threshold: f64,
    /// Clique factorisation (default Cholesky).
    pub factorization: Factorization,
}

impl Default for Isam2Params {
    fn default() -> Self {
        Self {
            relinearize_threshold: RelinearizeThreshold::Uniform(0.1),
            relinearize_skip: 10,
            model_error_threshold: 0.0,
            wildfire_threshold: 0.001,
            factorization: Factorization::Cholesky,
        }
    }
}

impl Isam2Params {
    /// Parameters that make every update a full Gauss-Newton iteration:
    /// threshold 0, skip 1, wildfire 0.
    pub fn exact() -> Self {
        Self {
            relinearize_threshold: RelinearizeThreshold::Uniform(0.0),
            relinearize_skip: 1,
            model_error_threshold: 0.0,
            wildfire_threshold: 0.0,
            factorization: Factorization::Cholesky,
        }
    }
}

/// What one [`Isam2::update`] did.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct UpdateResult {
    /// Indices given to the new factors, in the order they were passed
    /// (use them with `remove_factor_indices`).
    pub new_factor_indices: Vec<usize>,
    /// Whether this update checked for relinearisation.
    pub relinearization_checked: bool,
    /// Variables whose linearisation point moved.
    pub variables_relinearized: usize,
    /// Factors linearised anew (new ones and those on relinearised variables).
    pub factors_linearized: usize,
    /// Variables re-eliminated (frontal variables of the rebuilt top).
    pub variables_reeliminated: usize,
    /// Cliques built by re-elimination.
    pub cliques_reeliminated: usize,
    /// Orphaned subtrees re-attached.
    pub orphans: usize,
    /// Variables whose `delta` was recomputed by back-substitution.
    pub variables_recomputed: usize,
    /// Cliques in the tree after the update.
    pub cliques: usize,
    /// Variables with a direction nothing constrains, held by a unit
    /// information about their linearisation point (see the module docs).
    pub regularized: Vec<Key>,
}

/// Why an iSAM2 operation failed. A failed update leaves the estimator as
/// it was.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Isam2Error {
    /// A factor or value problem shared with the batch smoother.
    #[error(transparent)]
    Smoother(#[from] SmootherError),
    /// A factor index to remove does not name a current factor.
    #[error("factor #{0} is not a current factor (never added, or already removed)")]
    UnknownFactor(usize),
}

//! One certified solve of a pose graph: SE-Sync's staircase
//! (`diptych-certify`) from a start of the smoother's initialisations, or
//! the exact SDP (cargo feature `sdp`). What `diptych certify`,
//! `diptych optimize --init certified` and the Python package's `certify`
//! share, so that they start, solve and report alike.
//!
//! Costs are SE-Sync's (`sum kappa |R_j - R_i R_ij|_F^2 + tau |t_j - t_i -
//! R_i t_ij|^2`, no 1/2, with the isotropic weights `kappa`, `tau` of each
//! measurement), not the smoother's `0.5 sum r^T Omega r`.

use diptych_certify::{
    CertifyError, Problem, Report, StaircaseOptions, Status, random_rotations, solve,
};
use diptych_core::{PoseGraph, Value, VarId};
use diptych_smoother::SmootherError;
use diptych_smoother::init::{InitStrategy, initialise};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt;
use std::str::FromStr;
use std::time::Instant;

/// Where the staircase starts: the rotations of one of the smoother's
/// initialisations, or uniformly random ones.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CertifyInit {
    /// The graph's own values.
    File,
    /// Odometry chained from the first pose.
    Odometry,
    /// The chordal (rotation-first) initialisation.
    Chordal,
    /// Haar-random rotations from the seed.
    Random,
}

impl CertifyInit {
    /// Its name: `file`, `odometry`, `chordal` or `random`.
    pub fn name(self) -> &'static str {
        match self {
            Self::File => "file",
            Self::Odometry => "odometry",
            Self::Chordal => "chordal",
            Self::Random => "random",
        }
    }
}

impl FromStr for CertifyInit {
    type Err = String;

    /// One of the [`CertifyInit::name`]s.
    fn from_str(s: &str) -> Result<Self, String> {
        [Self::File, Self::Odometry, Self::Chordal, Self::Random]
            .into_iter()
            .find(|i| i.name() == s)
            .ok_or_else(|| format!("init {s:?}: expected file, odometry, chordal or random"))
    }
}

/// The solver.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CertifyMethod {
    /// The Riemannian staircase with a Cholesky/Lanczos certificate.
    Staircase,
    /// The exact semidefinite relaxation on clarabel, for graphs of order
    /// `d n` at most [`diptych_certify::MAX_SDP_ORDER`]; no initialisation.
    #[cfg(feature = "sdp")]
    Sdp,
}

impl CertifyMethod {
    /// Its name: `staircase` or `sdp`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Staircase => "staircase",
            #[cfg(feature = "sdp")]
            Self::Sdp => "sdp",
        }
    }
}

impl FromStr for CertifyMethod {
    type Err = String;

    /// `staircase`, or `sdp` when built with the feature `sdp`.
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "staircase" => Ok(Self::Staircase),
            #[cfg(feature = "sdp")]
            "sdp" => Ok(Self::Sdp),
            #[cfg(not(feature = "sdp"))]
            "sdp" => Err(
                "method \"sdp\": the exact SDP is not in this build (the cargo feature `sdp`, \
                 which links a system OpenBLAS); use \"staircase\""
                    .into(),
            ),
            other => Err(format!("method {other:?}: expected staircase or sdp")),
        }
    }
}

/// Why a graph could not be certified.
#[derive(Debug, thiserror::Error)]
pub enum CertificationError {
    /// The graph is not one SE-Sync takes, or a solver failed.
    #[error(transparent)]
    Certify(#[from] CertifyError),
    /// The initialisation failed.
    #[error(transparent)]
    Init(#[from] SmootherError),
}

/// What a certified solve reports: the fields of `diptych certify --json`
/// but the dataset's name and its loading time.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CertifyFigures {
    /// [`CertifyMethod::name`].
    pub method: &'static str,
    /// [`CertifyInit::name`], or `none` for the exact SDP.
    pub init: &'static str,
    /// `d`: 2 (SE2) or 3 (SE3).
    pub dimension: usize,
    /// Poses `n`.
    pub poses: usize,
    /// Pose-pose measurements.
    pub measurements: usize,
    /// Certified or not.
    pub status: Status,
    /// SE-Sync cost of the rounded poses ([`Report::cost`]).
    pub cost: f64,
    /// Value of the relaxation's solution ([`Report::relaxation_value`]).
    pub relaxation_value: f64,
    /// Proven lower bound on the optimum ([`Report::lower_bound`]).
    pub lower_bound: f64,
    /// `(cost - lower_bound) / lower_bound`.
    pub relative_suboptimality_bound: f64,
    /// A proven lower bound on `lambda_min(S)`: `-`[`Report::proven_shift`].
    pub lambda_min_lower_bound: f64,
    /// [`Report::lambda_min_estimate`].
    pub lambda_min_estimate: Option<f64>,
    /// Rank of the last relaxation.
    pub rank: usize,
    /// Trust-region iterations over all ranks.
    pub iterations: usize,
    /// Seconds building the problem and the start (everything but the
    /// optimisation and the verification).
    pub init_s: f64,
    /// Seconds in the Riemannian optimisation ([`Report::optimisation_s`]).
    pub optimisation_s: f64,
    /// Seconds in verification ([`Report::verification_s`]).
    pub verification_s: f64,
}

/// A certified solve.
pub struct Certification {
    /// SE-Sync's problem of the graph.
    pub problem: Problem,
    /// What the solver found and proved.
    pub report: Report,
    /// The rounded poses as graph values, moved rigidly so that the first
    /// pose (lowest id) keeps its value in the graph.
    pub values: BTreeMap<VarId, Value>,
    /// The report's figures.
    pub figures: CertifyFigures,
}

/// Certifies `graph` (SE2 or SE3 between factors only, connected) by
/// `method`; the staircase starts from `init`'s rotations and uses `seed`
/// for random rotations and the eigen-solver's start vector. `progress`
/// receives one line per rank (or one for the SDP).
///
/// Errors: a graph SE-Sync does not take (other factors, mixed dimensions,
/// fewer than two poses, disconnected, bad information), a failed
/// initialisation, an SDP too large or failed.
pub fn certify_graph(
    graph: &PoseGraph,
    method: CertifyMethod,
    init: CertifyInit,
    seed: u64,
    progress: &mut dyn FnMut(&str),
) -> Result<Certification, CertificationError> {
    let start = Instant::now();
    let problem = Problem::from_graph(graph)?;
    let (report, init_name) = match method {
        CertifyMethod::Staircase => {
            let rotations = match init {
                CertifyInit::Random => random_rotations(problem.dim(), problem.poses(), seed),
                other => {
                    let strategy = match other {
                        CertifyInit::File => InitStrategy::File,
                        CertifyInit::Odometry => InitStrategy::Odometry,
                        _ => InitStrategy::Chordal,
                    };
                    let (values, _) = initialise(graph, strategy)?;
                    problem.rotations_of(&values.to_map())?
                }
            };
            let options = StaircaseOptions {
                seed,
                ..StaircaseOptions::default()
            };
            (
                solve(&problem, &rotations, &options, progress)?,
                init.name(),
            )
        }
        #[cfg(feature = "sdp")]
        CertifyMethod::Sdp => {
            use diptych_certify::sdp::{SdpOptions, check_size, solve_sdp};
            check_size(&problem)?;
            progress(&format!(
                "exact SDP of order {} on clarabel",
                problem.dim() * problem.poses()
            ));
            (solve_sdp(&problem, &SdpOptions::default())?, "none")
        }
    };
    let anchor = graph.values.get(&VarId::Pose(problem.ids()[0]));
    let values = problem.to_values(&report.poses, anchor);
    let init_s = start.elapsed().as_secs_f64() - report.optimisation_s - report.verification_s;
    let figures = CertifyFigures {
        method: method.name(),
        init: init_name,
        dimension: problem.dim(),
        poses: problem.poses(),
        measurements: problem.measurements().len(),
        status: report.status,
        cost: report.cost,
        relaxation_value: report.relaxation_value,
        lower_bound: report.lower_bound,
        relative_suboptimality_bound: report.relative_suboptimality_bound,
        lambda_min_lower_bound: -report.proven_shift,
        lambda_min_estimate: report.lambda_min_estimate,
        rank: report.rank,
        iterations: report.iterations,
        init_s,
        optimisation_s: report.optimisation_s,
        verification_s: report.verification_s,
    };
    Ok(Certification {
        problem,
        report,
        values,
        figures,
    })
}

impl fmt::Display for CertifyInit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl fmt::Display for CertifyMethod {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_read_back_and_unknown_ones_are_refused() {
        for init in ["file", "odometry", "chordal", "random"] {
            assert_eq!(init.parse::<CertifyInit>().map(CertifyInit::name), Ok(init));
        }
        assert!(
            "best"
                .parse::<CertifyInit>()
                .is_err_and(|e| e.contains("chordal"))
        );
        assert_eq!("staircase".parse(), Ok(CertifyMethod::Staircase));
        assert!(
            "newton"
                .parse::<CertifyMethod>()
                .is_err_and(|e| e.contains("staircase"))
        );
    }
}

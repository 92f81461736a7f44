//! The exact semidefinite relaxation on clarabel (feature `sdp`): the
//! oracle the staircase is tested against, and a solver for small graphs.
//!
//! SE-Sync's relaxation (its Problem 7) is
//! `min tr(Q Z)` over symmetric `Z` of order `d n` with `Z >= 0` and every
//! `d x d` diagonal block `Z_ii = I_d`, with `Q` the rotation-only form of
//! [`crate::problem`] (rows in the stacked-transpose layout: block `i` holds
//! `R_i^T`, so a rank-`d` solution is `Z = X X^T` with `X` the stacked
//! rotations). It is handed to clarabel in its dual form
//! `max tr(Lambda)` over symmetric block-diagonal `Lambda` with
//! `Q - Lambda >= 0`: the variables are the `n d (d + 1) / 2` entries of
//! `Lambda`, the cone is one PSD cone of order `d n` holding `Q - Lambda`,
//! and clarabel's dual variable of that cone is `Z`. `Q` is formed densely,
//! so the order is limited to [`MAX_SDP_ORDER`].
//!
//! What is reported (as a [`Report`], in SE-Sync's cost convention):
//! - `relaxation_value`: the SDP's optimum `tr(Q Z)`;
//! - `lower_bound`: `tr(Lambda) - eta' d n`, where `S + eta' I` with
//!   `S = Q - Lambda` is proven positive definite by the same sparse
//!   Cholesky test as the staircase's certificate ([`crate::verify`]); it
//!   holds for any `Lambda`, so it is a bound on the optimum whatever the
//!   interior-point method's accuracy;
//! - `rank`: the number of eigenvalues of `Z` above
//!   [`SdpOptions::rank_tolerance`] times the largest (`d` when the
//!   relaxation is tight);
//! - `poses`: the top `d` eigenvectors of `Z`, scaled by the square roots
//!   of their eigenvalues, rounded to `SO(d)^n` by [`crate::round`], with
//!   the optimal translations; `cost` is their term-by-term cost.

use crate::error::CertifyError;
use crate::problem::Problem;
use crate::staircase::{Report, Status, round};
use crate::verify::proven_shift;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT::PSDTriangleConeT,
};
use faer::Mat;
use nalgebra::{DMatrix, SymmetricEigen};
use std::time::Instant;

// clarabel's dense kernels call BLAS and LAPACK through `blas-sys` and
// `lapack-sys`, which only declare the symbols: they come from the system
// OpenBLAS (Debian: libopenblas-dev).
#[link(name = "openblas")]
unsafe extern "C" {}

/// Largest order `d n` of the exact SDP (30 SE2 or 20 SE3 poses). The
/// PSD cone of order `N` is a dense block of `N (N + 1) / 2` rows in
/// clarabel's KKT system, factored at every interior-point iteration.
pub const MAX_SDP_ORDER: usize = 60;

/// Options of the exact SDP.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SdpOptions {
    /// `certified` needs a relative suboptimality bound at most this (as
    /// [`crate::StaircaseOptions::suboptimality_tolerance`]).
    pub suboptimality_tolerance: f64,
    /// Eigenvalues of `Z` above this fraction of the largest count towards
    /// its rank.
    pub rank_tolerance: f64,
    /// clarabel's relative duality-gap tolerance.
    pub gap_tolerance: f64,
    /// clarabel's iteration limit.
    pub max_iterations: u32,
}

impl Default for SdpOptions {
    fn default() -> Self {
        Self {
            suboptimality_tolerance: 1e-4,
            rank_tolerance: 1e-4,
            gap_tolerance: 1e-9,
            max_iterations: 200,
        }
    }
}

/// Index of the upper-triangular entry `(row, col)`, `row <= col`, in
/// clarabel's column-major packing of a PSD cone.
fn packed(row: usize, col: usize) -> usize {
    col * (col + 1) / 2 + row
}

/// Checks that the exact SDP of `problem` is within [`MAX_SDP_ORDER`].
pub fn check_size(problem: &Problem) -> Result<(), CertifyError> {
    let (d, n) = (problem.dim(), problem.poses());
    if d * n > MAX_SDP_ORDER {
        return Err(CertifyError::TooLargeForSdp {
            d,
            poses: n,
            order: d * n,
            limit: MAX_SDP_ORDER,
        });
    }
    Ok(())
}

/// Solves the exact SDP relaxation of `problem`; see the module
/// documentation. Errors: an order above [`MAX_SDP_ORDER`], or clarabel
/// stopping without a (possibly reduced-accuracy) solution.
pub fn solve_sdp(problem: &Problem, options: &SdpOptions) -> Result<Report, CertifyError> {
    check_size(problem)?;
    let d = problem.dim();
    let dn = d * problem.poses();
    let start = Instant::now();
    let q = problem.q_product(Mat::<f64>::identity(dn, dn).as_ref());
    // Variables: the upper triangle of every block Lambda_i, as its
    // entries (row, col), row <= col, of the d n x d n matrix Lambda.
    let block_entries: Vec<(usize, usize)> = (0..dn)
        .flat_map(|col| ((col / d) * d..=col).map(move |row| (row, col)))
        .collect();
    let sqrt2 = std::f64::consts::SQRT_2;
    let (mut rows, mut cols, mut vals) = (Vec::new(), Vec::new(), Vec::new());
    let mut objective = vec![0.0; block_entries.len()];
    for (var, (r, c)) in block_entries.iter().enumerate() {
        rows.push(packed(*r, *c));
        cols.push(var);
        vals.push(if r == c { 1.0 } else { sqrt2 });
        if r == c {
            objective[var] = -1.0;
        }
    }
    let cone_dim = dn * (dn + 1) / 2;
    let a = CscMatrix::new_from_triplets(cone_dim, block_entries.len(), rows, cols, vals);
    let mut b = vec![0.0; cone_dim];
    for c in 0..dn {
        for r in 0..=c {
            let sym = 0.5 * (q[(r, c)] + q[(c, r)]);
            b[packed(r, c)] = if r == c { sym } else { sqrt2 * sym };
        }
    }
    let p = CscMatrix::zeros((block_entries.len(), block_entries.len()));
    let settings = DefaultSettings {
        verbose: false,
        tol_gap_rel: options.gap_tolerance,
        tol_gap_abs: options.gap_tolerance,
        max_iter: options.max_iterations,
        max_threads: 1,
        ..DefaultSettings::default()
    };
    let cones = [PSDTriangleConeT(dn)];
    let mut solver = DefaultSolver::new(&p, &objective, &a, &b, &cones, settings)
        .map_err(|e| CertifyError::SdpSolver(e.to_string()))?;
    solver.solve();
    let solution = &solver.solution;
    if !matches!(
        solution.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    ) {
        return Err(CertifyError::SdpSolver(format!(
            "clarabel status {:?} after {} iterations",
            solution.status, solution.iterations
        )));
    }
    let z = DMatrix::from_fn(dn, dn, |r, c| {
        let (lo, hi) = (r.min(c), r.max(c));
        let v = solution.z[packed(lo, hi)];
        if lo == hi { v } else { v / sqrt2 }
    });
    let mut lambda = vec![0.0; problem.poses() * d * d];
    for (var, (r, c)) in block_entries.iter().enumerate() {
        let (i, a, b) = (r / d, r % d, c % d);
        lambda[(i * d + a) * d + b] = solution.x[var];
        lambda[(i * d + b) * d + a] = solution.x[var];
    }
    let relaxation_value: f64 = (0..dn)
        .flat_map(|c| (0..dn).map(move |r| (r, c)))
        .map(|(r, c)| q[(r, c)] * z[(r, c)])
        .sum();
    let dual_value: f64 = (0..dn).map(|r| lambda[r * d + r % d]).sum();
    // Rank and rounding: the top d eigenvectors of Z.
    let eig = SymmetricEigen::new(z);
    let mut order: Vec<usize> = (0..dn).collect();
    order.sort_by(|x, y| eig.eigenvalues[*y].total_cmp(&eig.eigenvalues[*x]));
    let top = eig.eigenvalues[order[0]].max(0.0);
    let rank = order
        .iter()
        .filter(|k| eig.eigenvalues[**k] > options.rank_tolerance * top)
        .count();
    let x = Mat::from_fn(dn, d, |r, k| {
        eig.eigenvectors[(r, order[k])] * eig.eigenvalues[order[k]].max(0.0).sqrt()
    });
    let poses = problem.with_optimal_translations(round(x.as_ref(), d));
    let cost = problem.cost(&poses);
    let optimisation_s = start.elapsed().as_secs_f64();
    // Verification: lambda_min(S) densely, then a proof that S + eta' I > 0.
    let verify_start = Instant::now();
    let s = DMatrix::from_fn(dn, dn, |r, c| {
        let mut v = 0.5 * (q[(r, c)] + q[(c, r)]);
        if r / d == c / d {
            v -= lambda[r * d + c % d];
        }
        v
    });
    let lambda_min = SymmetricEigen::new(s)
        .eigenvalues
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    let floor = 1e-13 * problem.a_row_sum_bound();
    let shift = proven_shift(problem, &lambda, (-2.0 * lambda_min).max(floor));
    let verification_s = verify_start.elapsed().as_secs_f64();
    let lower_bound = dual_value - shift * dn as f64;
    let relative_suboptimality_bound =
        (cost - lower_bound) / lower_bound.abs().max(f64::MIN_POSITIVE);
    let status = if relative_suboptimality_bound <= options.suboptimality_tolerance {
        Status::Certified
    } else {
        Status::NotCertified
    };
    Ok(Report {
        status,
        cost,
        relaxation_value,
        lower_bound,
        relative_suboptimality_bound,
        proven_shift: shift,
        lambda_min_estimate: Some(lambda_min),
        rank,
        iterations: solution.iterations as usize,
        optimisation_s,
        verification_s,
        poses,
    })
}

//! SE-Sync's Riemannian staircase: Burer-Monteiro at rank `r = d, d+1, ...`
//! until the certificate holds, then rounding to `SO(d)^n` and the optimal
//! translations.

use crate::error::CertifyError;
use crate::problem::{Poses, Problem};
use crate::rtr::{Preconditioner, RtrOptions, minimise};
use crate::stiefel::{lambda_blocks, retract};
use crate::verify::{min_eigenpair, proven_shift, shifted_certificate_factors};
use diptych_geometry::So3;
use faer::{Mat, MatRef};
use nalgebra::{DMatrix, Matrix3, Quaternion, SymmetricEigen, UnitQuaternion};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;
use std::time::Instant;

/// The relative gradient tolerance every rank is first solved to (see
/// [`StaircaseOptions::rtr`]): tight enough that the rounded cost agrees to
/// 9 digits whatever the start, which the trust region's fast local
/// convergence makes cheap (garage, sphere2500, intel, m3500 need no more
/// outer iterations than at `1e-5`).
const FIRST_RELATIVE_GRADIENT_TOLERANCE: f64 = 1e-6;

/// Options of the staircase and of its certificate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StaircaseOptions {
    /// Highest rank tried (at least `d`).
    pub max_rank: usize,
    /// Relative certificate tolerance `epsilon`: the shift is
    /// `eta = max(epsilon f(Y) / (d n), 1e-13 |A|)` with `|A|` the largest
    /// absolute row sum of the data block `A` (a bound on `|Q|`), so a
    /// certificate loses at most the fraction `epsilon` of the objective
    /// unless the problem's scale makes that unreachable in floating point.
    pub certificate_tolerance: f64,
    /// `certified` needs a relative suboptimality bound at most this.
    pub suboptimality_tolerance: f64,
    /// Options of each rank's trust-region run. Each rank is first solved
    /// to the relative gradient tolerance `1e-6 |f|`; when the certificate
    /// then fails but the minimum eigenvalue is above `-1e3 eta` (no clear
    /// saddle), the tolerance is divided by 100 and the rank solved again
    /// (at most down to `rtr.gradient_tolerance`).
    pub rtr: RtrOptions,
    /// Seed of the eigen-solver's start vector.
    pub seed: u64,
}

impl Default for StaircaseOptions {
    fn default() -> Self {
        Self {
            max_rank: 10,
            certificate_tolerance: 1e-6,
            suboptimality_tolerance: 1e-4,
            rtr: RtrOptions::default(),
            seed: 0,
        }
    }
}

/// Whether the solution is proven globally optimal.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// `S + eta I` is positive definite and the rounded solution's cost is
    /// within the suboptimality tolerance of the proven lower bound.
    Certified,
    /// The bound is reported but does not prove optimality.
    NotCertified,
}

/// What the staircase (or the SDP) found and proved.
#[derive(Clone, Debug)]
pub struct Report {
    /// Certified or not.
    pub status: Status,
    /// SE-Sync cost `F` of the rounded poses (evaluated term by term).
    pub cost: f64,
    /// Value `f(Y) = tr(Q Y^T Y)` of the relaxation's solution.
    pub relaxation_value: f64,
    /// Proven lower bound on the optimum: `f(Y) - eta' d n`.
    pub lower_bound: f64,
    /// `(cost - lower_bound) / lower_bound` (an upper bound on the relative
    /// suboptimality of `poses`).
    pub relative_suboptimality_bound: f64,
    /// The shift `eta'` with `S + eta' I` proven positive definite, so
    /// `lambda_min(S) > -eta'`.
    pub proven_shift: f64,
    /// An estimate of `lambda_min(S)` for the final `S`. Staircase: the
    /// Rayleigh quotient of Lanczos' minimum eigenvector when the
    /// eigen-solver ran in the final pass (it runs only when the Cholesky
    /// test fails, so `None` when the last rank was certified directly).
    /// SDP: the dense minimum eigenvalue of `S = Q - Lambda`.
    pub lambda_min_estimate: Option<f64>,
    /// Rank `r` of the last relaxation.
    pub rank: usize,
    /// Trust-region iterations over all ranks.
    pub iterations: usize,
    /// Seconds in the Riemannian optimisation (including escapes).
    pub optimisation_s: f64,
    /// Seconds in verification (Cholesky tests and eigen-solver).
    pub verification_s: f64,
    /// The rounded poses with their optimal translations.
    pub poses: Poses,
}

/// Random rotations, uniformly distributed (Haar), one per pose.
pub fn random_rotations(d: usize, n: usize, seed: u64) -> Vec<Mat<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            if d == 2 {
                let theta: f64 = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
                let (s, c) = theta.sin_cos();
                Mat::from_fn(2, 2, |r, k| [[c, -s], [s, c]][r][k])
            } else {
                let q: [f64; 4] = std::array::from_fn(|_| StandardNormal.sample(&mut rng));
                let u = UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]));
                let m = u.to_rotation_matrix().into_inner();
                Mat::from_fn(3, 3, |r, k| m[(r, k)])
            }
        })
        .collect()
}

/// Rounds a rank-`r` relaxation `X` (`dn x r`) to rotations: the top `d`
/// right singular directions of `X` (eigenvectors of `X^T X`), the sign
/// that gives most blocks a positive determinant, then each block projected
/// onto `SO(d)`.
pub fn round(x: MatRef<'_, f64>, d: usize) -> Vec<Mat<f64>> {
    let r = x.ncols();
    let n = x.nrows() / d;
    let gram = DMatrix::from_fn(r, r, |a, b| {
        (0..x.nrows()).map(|k| x[(k, a)] * x[(k, b)]).sum::<f64>()
    });
    let eig = SymmetricEigen::new(gram);
    let mut order: Vec<usize> = (0..r).collect();
    order.sort_by(|a, b| eig.eigenvalues[*b].total_cmp(&eig.eigenvalues[*a]));
    let mut u = Mat::from_fn(r, d, |a, b| eig.eigenvectors[(a, order[b])]);
    let blocks = |u: &Mat<f64>| -> Vec<Mat<f64>> {
        (0..n)
            .map(|i| {
                // R_i = (X_i U)^T.
                Mat::from_fn(d, d, |a, b| {
                    (0..r).map(|c| x[(d * i + b, c)] * u[(c, a)]).sum()
                })
            })
            .collect()
    };
    let positive = blocks(&u).iter().filter(|m| m.determinant() > 0.0).count();
    if 2 * positive < n {
        for a in 0..r {
            u[(a, d - 1)] = -u[(a, d - 1)];
        }
    }
    blocks(&u).iter().map(|m| nearest_rotation(m, d)).collect()
}

/// The rotation nearest to a `d x d` matrix in the Frobenius norm.
pub fn nearest_rotation(m: &Mat<f64>, d: usize) -> Mat<f64> {
    if d == 2 {
        // argmax tr(R^T M) over SO(2): the angle of (m00 + m11, m10 - m01).
        let theta = (m[(1, 0)] - m[(0, 1)]).atan2(m[(0, 0)] + m[(1, 1)]);
        let (s, c) = theta.sin_cos();
        Mat::from_fn(2, 2, |r, k| [[c, -s], [s, c]][r][k])
    } else {
        let n = Matrix3::from_fn(|a, b| m[(a, b)]);
        let r = So3::from_matrix(&n).map_or_else(Matrix3::identity, |r| r.matrix());
        Mat::from_fn(3, 3, |a, b| r[(a, b)])
    }
}

/// Runs the staircase from initial rotations (one per pose, index order).
/// `progress` receives one line per rank.
pub fn solve(
    problem: &Problem,
    initial: &[Mat<f64>],
    options: &StaircaseOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<Report, CertifyError> {
    let d = problem.dim();
    let n = problem.poses();
    let dn = (d * n) as f64;
    let start = Instant::now();
    let mut preconditioner = Preconditioner::new(problem)?;
    let mut optimisation_s = start.elapsed().as_secs_f64();
    let mut verification_s = 0.0;
    let scale_floor = 1e-13 * problem.a_row_sum_bound();
    let mut x = problem.stack(initial);
    let mut rank = d;
    let mut iterations = 0;
    let mut lambda_min_estimate;
    let mut rtr = RtrOptions {
        relative_gradient_tolerance: FIRST_RELATIVE_GRADIENT_TOLERANCE,
        ..options.rtr
    };
    let (value, shift, certified_relaxation) = loop {
        // The estimate describes the pass that ends the staircase only.
        lambda_min_estimate = None;
        let t = Instant::now();
        let result = minimise(problem, &mut preconditioner, x, &rtr);
        iterations += result.iterations;
        x = result.x;
        let value = result.value;
        let qx = problem.q_product(x.as_ref());
        let lambda = lambda_blocks(x.as_ref(), qx.as_ref(), d);
        optimisation_s += t.elapsed().as_secs_f64();
        let t = Instant::now();
        let eta = (options.certificate_tolerance * value.abs() / dn).max(scale_floor);
        if shifted_certificate_factors(problem, &lambda, eta) {
            verification_s += t.elapsed().as_secs_f64();
            progress(&format!(
                "rank {rank}: f = {value:.9e}, |grad| = {:.2e}, {} iterations, {} Q products: S + {eta:.2e} I > 0",
                result.gradient_norm, result.iterations, result.q_products
            ));
            break (value, eta, true);
        }
        let pair = min_eigenpair(problem, &lambda, eta, 300, 8, options.seed);
        lambda_min_estimate = Some(pair.value);
        progress(&format!(
            "rank {rank}: f = {value:.9e}, |grad| = {:.2e}, {} iterations, {} Q products: lambda_min ~ {:.3e} (residual {:.1e})",
            result.gradient_norm, result.iterations, result.q_products, pair.value, pair.residual
        ));
        let refinable = rtr.relative_gradient_tolerance * value.abs() > rtr.gradient_tolerance;
        if pair.value > -1e3 * eta && refinable {
            rtr.relative_gradient_tolerance /= 100.0;
            verification_s += t.elapsed().as_secs_f64();
            continue;
        }
        if rank >= options.max_rank.max(d) || pair.value >= 0.0 {
            let shift = proven_shift(problem, &lambda, eta.max(-pair.value));
            verification_s += t.elapsed().as_secs_f64();
            break (value, shift, false);
        }
        verification_s += t.elapsed().as_secs_f64();
        let t = Instant::now();
        x = escape(problem, x.as_ref(), pair.vector.as_ref(), value);
        rank += 1;
        rtr.relative_gradient_tolerance = FIRST_RELATIVE_GRADIENT_TOLERANCE;
        optimisation_s += t.elapsed().as_secs_f64();
    };
    let t = Instant::now();
    let rotations = round(x.as_ref(), d);
    let poses = problem.with_optimal_translations(rotations);
    let cost = problem.cost(&poses);
    optimisation_s += t.elapsed().as_secs_f64();
    let lower_bound = value - shift * dn;
    let relative_suboptimality_bound =
        (cost - lower_bound) / lower_bound.abs().max(f64::MIN_POSITIVE);
    let status = if certified_relaxation
        && relative_suboptimality_bound <= options.suboptimality_tolerance
    {
        Status::Certified
    } else {
        Status::NotCertified
    };
    Ok(Report {
        status,
        cost,
        relaxation_value: value,
        lower_bound,
        relative_suboptimality_bound,
        proven_shift: shift,
        lambda_min_estimate,
        rank,
        iterations,
        optimisation_s,
        verification_s,
        poses,
    })
}

/// Lifts `X` to rank `r + 1` and steps along the negative-curvature
/// direction `[0, v]` (tangent there, with zero gradient), halving the step
/// until the objective decreases.
fn escape(problem: &Problem, x: MatRef<'_, f64>, v: MatRef<'_, f64>, value: f64) -> Mat<f64> {
    let d = problem.dim();
    let r = x.ncols();
    let mut lifted = Mat::<f64>::zeros(x.nrows(), r + 1);
    lifted.as_mut().subcols_mut(0, r).copy_from(x);
    let mut direction = Mat::<f64>::zeros(x.nrows(), r + 1);
    direction.as_mut().col_mut(r).copy_from(v.col(0));
    let mut alpha = (problem.poses() as f64).sqrt();
    let mut candidate = lifted.clone();
    for _ in 0..60 {
        candidate = retract(
            lifted.as_ref(),
            (&direction * faer::Scale(alpha)).as_ref(),
            d,
        );
        if problem.objective(candidate.as_ref()) < value {
            break;
        }
        alpha /= 2.0;
    }
    candidate
}

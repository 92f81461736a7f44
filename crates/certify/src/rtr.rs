//! Riemannian trust-region method (truncated preconditioned CG inner solver)
//! for `min f(X) = tr(X^T Q X)` over `St(d, r)^n`.
//!
//! Gradient `grad f = 2 (Q X - Lambda X)` with `Lambda = SymBlockDiag(Q X X^T)`
//! (the projection of `2 Q X`), Hessian `Hess f[V] = P_X(2 (Q V - Lambda V))`.
//! The inner solver is preconditioned by one of two inverses of `Q + mu I`
//! (see [`Preconditioner`]); the trust region is measured in the
//! preconditioner's norm.

use crate::error::CertifyError;
use crate::problem::{Problem, inner};
use crate::stiefel::{apply_blocks, horizontal, lambda_blocks, project, retract};
use crate::tangent::{TangentFactor, TangentSystem};
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::Llt;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Mat, MatRef, Scale, Side};
use std::cell::OnceCell;

/// Options of the trust-region method.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RtrOptions {
    /// Stop when `|grad f| <= max(gradient_tolerance, relative_gradient_tolerance |f|)`.
    pub gradient_tolerance: f64,
    /// See `gradient_tolerance`.
    pub relative_gradient_tolerance: f64,
    /// Stop when an accepted step decreases `f` by less than this fraction.
    pub relative_decrease_tolerance: f64,
    /// Outer iterations at most.
    pub max_iterations: usize,
    /// Inner (CG) iterations per outer iteration at most.
    pub max_inner_iterations: usize,
}

impl Default for RtrOptions {
    fn default() -> Self {
        Self {
            gradient_tolerance: 1e-8,
            relative_gradient_tolerance: 0.0,
            relative_decrease_tolerance: 1e-12,
            max_iterations: 500,
            max_inner_iterations: 1000,
        }
    }
}

/// Outcome of one trust-region run.
#[derive(Clone, Debug)]
pub struct RtrResult {
    /// Final point.
    pub x: Mat<f64>,
    /// `f` at `x`.
    pub value: f64,
    /// `|grad f|` at `x`.
    pub gradient_norm: f64,
    /// Outer iterations.
    pub iterations: usize,
    /// Products with `Q` (Hessian-vector and gradient evaluations).
    pub q_products: usize,
}

/// The trust region's two preconditioners.
///
/// - Ambient: `V -> P_X((Q + mu I)^-1 V)`, one sparse Cholesky of
///   `[[L_r, B_r], [B_r^T, A + mu I]]` (its Schur complement is `Q + mu I`)
///   for the whole staircase, computed the first time it is used. Its first step from `X` is along `P_X(Q^-1 Lambda X)`,
///   an inverse-iteration step towards the bottom eigenspace of `Q`: it
///   moves far from poor starts and keeps clear of the spurious minima that
///   Newton-like steps from such starts fall into, but it is not the
///   inverse of the Hessian on the tangent space, so its inner solves are
///   long on ill-conditioned graphs.
/// - Tangent: the exact inverse of the tangent restriction of `Q + mu I`
///   ([`crate::tangent`]), factored again at every outer iteration: a
///   Gauss-Newton-like model that converges in a few outer iterations of
///   one or two inner steps once the iterate is in the optimum's basin. Its
///   steps are made horizontal ([`crate::stiefel::horizontal`]): the
///   symmetry directions `X Omega` are (near) null for it.
///
/// [`minimise`] starts with the tangent preconditioner, falls back to the
/// ambient one after a poor tangent step (`rho < 0.5`: the model is not
/// trusted yet, typically far from the optimum), and returns to the tangent one after an ambient step that was accepted
/// inside the trust region with `rho > 0.75` (the local regime). In both,
/// `mu = 1e-10 |A|` with `|A|` the largest absolute row sum of `A`.
pub struct Preconditioner {
    ambient: OnceCell<Option<Llt<usize, f64>>>,
    m: usize,
    system: Option<TangentSystem>,
    mu: f64,
}

impl Preconditioner {
    /// The preconditioner of `problem`; the ambient factor is computed when
    /// first needed, the tangent systems per rank.
    pub fn new(problem: &Problem) -> Result<Self, CertifyError> {
        let mu = (problem.a_row_sum_bound() * 1e-10).max(f64::MIN_POSITIVE);
        Ok(Self {
            ambient: OnceCell::new(),
            m: problem.poses() - 1,
            system: None,
            mu,
        })
    }

    fn ambient(&self, problem: &Problem) -> Option<&Llt<usize, f64>> {
        self.ambient
            .get_or_init(|| {
                let m = self.m;
                let dn = problem.dim() * problem.poses();
                let mut t: Vec<Triplet<usize, usize, f64>> = problem.k_lower().to_vec();
                t.extend((0..dn).map(|k| Triplet::new(m + k, m + k, self.mu)));
                SparseColMat::<usize, f64>::try_new_from_triplets(m + dn, m + dn, &t)
                    .ok()?
                    .sp_cholesky(Side::Lower)
                    .ok()
            })
            .as_ref()
    }

    /// `(Q + mu I)^-1 V`, or `V` itself if `Q + mu I` cannot be factored.
    pub fn solve(&self, problem: &Problem, v: MatRef<'_, f64>) -> Mat<f64> {
        let Some(llt) = self.ambient(problem) else {
            return v.to_owned();
        };
        let m = self.m;
        let mut rhs = Mat::<f64>::zeros(m + v.nrows(), v.ncols());
        rhs.as_mut().subrows_mut(m, v.nrows()).copy_from(v);
        llt.solve_in_place(rhs.as_mut());
        rhs.as_ref().subrows(m, v.nrows()).to_owned()
    }

    /// Builds the tangent system of rank `r` unless it is the current one.
    fn prepare(&mut self, problem: &Problem, r: usize) {
        if self.system.as_ref().is_none_or(|s| s.rank() != r) {
            self.system = TangentSystem::new(problem, r).ok();
        }
    }

    /// The tangent factor at `x` (after [`Self::prepare`] for its rank), or
    /// `None` when it cannot be built.
    fn tangent(&self, problem: &Problem, x: MatRef<'_, f64>) -> Option<TangentFactor<'_>> {
        self.system
            .as_ref()
            .filter(|s| s.rank() == x.ncols())?
            .factor(problem, x, self.mu)
    }
}

struct Point {
    x: Mat<f64>,
    value: f64,
    lambda: Vec<f64>,
    gradient: Mat<f64>,
}

fn evaluate(problem: &Problem, x: Mat<f64>) -> Point {
    let d = problem.dim();
    let qx = problem.q_product(x.as_ref());
    let value = inner(x.as_ref(), qx.as_ref());
    let lambda = lambda_blocks(x.as_ref(), qx.as_ref(), d);
    let mut gradient = qx;
    gradient -= apply_blocks(&lambda, x.as_ref(), d);
    gradient = &gradient * Scale(2.0);
    Point {
        x,
        value,
        lambda,
        gradient,
    }
}

fn hessian(problem: &Problem, p: &Point, v: MatRef<'_, f64>) -> Mat<f64> {
    let d = problem.dim();
    let mut h = problem.q_product(v);
    h -= apply_blocks(&p.lambda, v, d);
    h = &h * Scale(2.0);
    project(p.x.as_ref(), h.as_ref(), d)
}

/// Minimises `f` from `x0` (a point of `St(d, r)^n`).
pub fn minimise(
    problem: &Problem,
    preconditioner: &mut Preconditioner,
    x0: Mat<f64>,
    options: &RtrOptions,
) -> RtrResult {
    let d = problem.dim();
    let mut q_products = 1;
    let mut use_tangent = true;
    preconditioner.prepare(problem, x0.ncols());
    let preconditioner = &*preconditioner;
    let mut p = evaluate(problem, x0);
    let mut radius = p.value.abs().sqrt().max(1.0);
    let max_radius = radius * 1e6;
    let mut iterations = 0;
    let mut gradient_norm = inner(p.gradient.as_ref(), p.gradient.as_ref()).sqrt();
    let tolerance = |value: f64| {
        options
            .gradient_tolerance
            .max(options.relative_gradient_tolerance * value.abs())
    };
    while iterations < options.max_iterations && gradient_norm > tolerance(p.value) {
        iterations += 1;
        let factor = if use_tangent {
            preconditioner.tangent(problem, p.x.as_ref())
        } else {
            None
        };
        let precondition = |x: MatRef<'_, f64>, v: MatRef<'_, f64>| match &factor {
            Some(f) => horizontal(x, f.apply(v).as_ref()),
            None => project(x, preconditioner.solve(problem, v).as_ref(), d),
        };
        // Truncated preconditioned CG (Steihaug-Toint) on the model.
        let r0 = p.gradient.as_ref();
        let mut eta = Mat::<f64>::zeros(r0.nrows(), r0.ncols());
        let mut h_eta = eta.clone();
        let mut r = r0.to_owned();
        let mut z = precondition(p.x.as_ref(), r.as_ref());
        let mut z_r = inner(z.as_ref(), r.as_ref());
        let mut d_pd = z_r;
        let mut delta = &z * Scale(-1.0);
        let mut e_pe = 0.0;
        let mut e_pd = 0.0;
        let mut on_boundary = false;
        // Forcing term |r| <= |g| min(|g|, 0.1) (superlinear), but never a
        // reduction below 1e-3: with Q's condition number near 1 / mu the
        // residual of an ill-conditioned graph (garage) cannot be driven
        // much further in floating point, and CG then runs to its limit.
        let target = gradient_norm * gradient_norm.clamp(1e-3, 0.1);
        for _ in 0..options.max_inner_iterations {
            let h_delta = hessian(problem, &p, delta.as_ref());
            q_products += 1;
            let d_hd = inner(delta.as_ref(), h_delta.as_ref());
            let alpha = z_r / d_hd;
            let e_pe_new = e_pe + 2.0 * alpha * e_pd + alpha * alpha * d_pd;
            if d_hd <= 0.0 || e_pe_new >= radius * radius {
                let tau = (-e_pd + (e_pd * e_pd + d_pd * (radius * radius - e_pe)).sqrt()) / d_pd;
                eta += &delta * Scale(tau);
                h_eta += &h_delta * Scale(tau);
                on_boundary = true;
                break;
            }
            e_pe = e_pe_new;
            eta += &delta * Scale(alpha);
            h_eta += &h_delta * Scale(alpha);
            r += &h_delta * Scale(alpha);
            let r_norm = inner(r.as_ref(), r.as_ref()).sqrt();
            if r_norm <= target {
                break;
            }
            z = precondition(p.x.as_ref(), r.as_ref());
            let z_r_old = z_r;
            z_r = inner(z.as_ref(), r.as_ref());
            let beta = z_r / z_r_old;
            delta = &delta * Scale(beta);
            delta -= &z;
            e_pd = beta * (e_pd + alpha * d_pd);
            d_pd = z_r + beta * beta * d_pd;
        }
        let model_decrease =
            -(inner(p.gradient.as_ref(), eta.as_ref()) + 0.5 * inner(eta.as_ref(), h_eta.as_ref()));
        let candidate = evaluate(problem, retract(p.x.as_ref(), eta.as_ref(), d));
        q_products += 1;
        let actual = p.value - candidate.value;
        let rho = if model_decrease > 0.0 {
            actual / model_decrease
        } else {
            -1.0
        };
        if factor.is_some() && rho < 0.5 {
            use_tangent = false;
        } else if factor.is_none() && rho > 0.75 && !on_boundary {
            use_tangent = true;
        }
        if rho < 0.25 {
            radius /= 4.0;
        } else if rho > 0.75 && on_boundary {
            radius = (2.0 * radius).min(max_radius);
        }
        if rho > 0.1 && actual > 0.0 {
            let small = actual <= options.relative_decrease_tolerance * p.value.abs();
            p = candidate;
            gradient_norm = inner(p.gradient.as_ref(), p.gradient.as_ref()).sqrt();
            if small {
                break;
            }
        } else if radius < 1e-14 * max_radius {
            break;
        }
    }
    RtrResult {
        value: p.value,
        x: p.x,
        gradient_norm,
        iterations,
        q_products,
    }
}

/// The Riemannian gradient `P_X(2 Q X) = 2 (Q X - Lambda X)` at `x`.
pub fn riemannian_gradient(problem: &Problem, x: MatRef<'_, f64>) -> Mat<f64> {
    evaluate(problem, x.to_owned()).gradient
}

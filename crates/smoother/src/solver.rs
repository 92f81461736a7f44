//! Batch nonlinear least-squares solvers: Gauss-Newton,
//! Levenberg-Marquardt and Powell's Dogleg, with GTSAM's default
//! parameters and stopping rules.
//!
//! Every solver linearises the problem at the current values (whitened
//! residuals `r`, Jacobians `J`, IRLS weights `W` of the robust kernels),
//! forms `g = J^T W r` and solves `(H + D) dx = -g`, `H = J^T W J`, for a
//! step `dx` in the tangent spaces, applied by the right retraction. The
//! [`LinearSolverKind`] decides how: Cholesky / LDLT factor `H + D`; QR
//! factors `W^(1/2) J` stacked on the rows `D^(1/2)` (LM's damping `D`;
//! no extra rows for Gauss-Newton and Dogleg, where `D = 0`). Convergence (GTSAM's
//! `checkConvergence`): stop when the cost falls below `error_tol`, or when
//! its decrease over an iteration is below `absolute_error_tol` or below
//! `relative_error_tol` times the cost.

use crate::error::SmootherError;
use crate::linear::{FactorizationError, LinearSolverKind};
use crate::problem::Problem;
use crate::system::{Gauge, System};
use crate::values::{Key, Values};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Stopping rules shared by every solver (GTSAM's `NonlinearOptimizerParams`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StoppingCriteria {
    /// Maximum number of iterations (default 100).
    pub max_iterations: usize,
    /// Stop when `(old - new) / old <= relative_error_tol` (default 1e-5).
    pub relative_error_tol: f64,
    /// Stop when `old - new <= absolute_error_tol` (default 1e-5).
    pub absolute_error_tol: f64,
    /// Stop when the cost is at most this (default 0).
    pub error_tol: f64,
}

impl Default for StoppingCriteria {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            relative_error_tol: 1e-5,
            absolute_error_tol: 1e-5,
            error_tol: 0.0,
        }
    }
}

impl StoppingCriteria {
    /// GTSAM's convergence test between two successive costs.
    pub fn converged(&self, old: f64, new: f64) -> bool {
        if new <= self.error_tol {
            return true;
        }
        let absolute = old - new;
        absolute <= self.absolute_error_tol || absolute / old <= self.relative_error_tol
    }
}

/// Levenberg-Marquardt parameters; defaults are GTSAM's.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LevenbergMarquardtParams {
    /// Initial damping (1e-5).
    pub lambda_initial: f64,
    /// Factor by which lambda grows after a rejected step and shrinks after an accepted one (10).
    pub lambda_factor: f64,
    /// Give up when lambda exceeds this (1e5).
    pub lambda_upper_bound: f64,
    /// Lambda never goes below this (0).
    pub lambda_lower_bound: f64,
    /// A step is accepted when actual / predicted decrease exceeds this (1e-3).
    pub min_model_fidelity: f64,
    /// Damp with `lambda * diag(H)` (clamped below by `min_diagonal`)
    /// instead of `lambda * I` (false, as GTSAM).
    pub diagonal_damping: bool,
    /// Lower clamp of the diagonal used by diagonal damping (1e-6).
    pub min_diagonal: f64,
}

impl Default for LevenbergMarquardtParams {
    fn default() -> Self {
        Self {
            lambda_initial: 1e-5,
            lambda_factor: 10.0,
            lambda_upper_bound: 1e5,
            lambda_lower_bound: 0.0,
            min_model_fidelity: 1e-3,
            diagonal_damping: false,
            min_diagonal: 1e-6,
        }
    }
}

/// Powell's Dogleg parameters; defaults are GTSAM's (`DoglegParams`, with
/// the trust-region rule of `DoglegOptimizerImpl::Iterate` in its
/// `ONE_STEP_PER_ITERATION` mode, which `DoglegOptimizer` uses).
///
/// Each iteration takes the dogleg point of the current radius `Delta`
/// (Euclidean norm of the stacked tangent step) and its gain ratio `rho`
/// (actual over predicted cost decrease; 0.5 when either decrease is below
/// 1e-15 in absolute value):
/// - `rho >= 0.75`: the step is taken, `Delta = max(Delta, 3 |dx|)`;
/// - `0.25 <= rho < 0.75`: the step is taken, `Delta` kept;
/// - `0 <= rho < 0.25`: the step is taken, `Delta` halved if it is above
///   `radius_min`;
/// - `rho < 0` (the cost rose, or is not finite): `Delta` is halved and the
///   step recomputed while `Delta` is above `radius_min`; at or below it
///   the iteration ends without a step ([`Termination::NoDecrease`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DoglegParams {
    /// Initial trust-region radius in the tangent space (GTSAM's
    /// `deltaInitial`, 1).
    pub radius_initial: f64,
    /// The radius is no longer halved at or below this (GTSAM's fixed
    /// 1e-5).
    pub radius_min: f64,
}

impl Default for DoglegParams {
    fn default() -> Self {
        Self {
            radius_initial: 1.0,
            radius_min: 1e-5,
        }
    }
}

/// Which solver to run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Method {
    /// Undamped Gauss-Newton; every step is taken.
    GaussNewton,
    /// Levenberg-Marquardt.
    LevenbergMarquardt(LevenbergMarquardtParams),
    /// Powell's Dogleg trust region.
    Dogleg(DoglegParams),
}

impl Method {
    /// Short name: `gn`, `lm` or `dogleg`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::GaussNewton => "gn",
            Self::LevenbergMarquardt(_) => "lm",
            Self::Dogleg(_) => "dogleg",
        }
    }
}

impl Default for Method {
    fn default() -> Self {
        Self::LevenbergMarquardt(LevenbergMarquardtParams::default())
    }
}

/// Everything a solve is configured by.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SolverOptions {
    /// The solver.
    pub method: Method,
    /// Stopping rules.
    pub stopping: StoppingCriteria,
    /// The linear solver of each step.
    pub linear_solver: LinearSolverKind,
    /// Gauge handling.
    pub gauge: Gauge,
}

/// One iteration as reported to the observer and kept in the report.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct IterationRecord {
    /// 1-based iteration number.
    pub iteration: usize,
    /// Cost after the iteration.
    pub cost: f64,
    /// Norm of the step taken (tangent space).
    pub step_norm: f64,
    /// LM damping used for the accepted step.
    pub lambda: Option<f64>,
    /// Dogleg trust-region radius after the iteration.
    pub radius: Option<f64>,
    /// Linear solves (factorisations) made in this iteration.
    pub linear_solves: usize,
    /// Seconds since the solve started.
    pub time_s: f64,
}

/// Why a solve stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Termination {
    /// A convergence test of [`StoppingCriteria`] was met.
    Converged,
    /// `max_iterations` reached.
    MaxIterations,
    /// LM's lambda exceeded its bound, Dogleg's radius fell below its minimum,
    /// or a Gauss-Newton step increased the cost (the last values are kept).
    NoDecrease,
}

/// Wall-clock breakdown of a solve, in seconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Timings {
    /// Gauge resolution, ordering, pattern and symbolic factorisation (for
    /// QR: the column ordering; its symbolic factorisations are made at
    /// their first use and counted in `linear_solve_s`).
    pub setup_s: f64,
    /// Linearisation and assembly.
    pub linearize_s: f64,
    /// Numeric factorisation and triangular solves.
    pub linear_solve_s: f64,
    /// Cost evaluations of trial steps.
    pub cost_s: f64,
    /// The whole solve.
    pub total_s: f64,
}

/// The outcome of a solve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolveReport {
    /// `gn`, `lm` or `dogleg`.
    pub solver: String,
    /// Number of variables (fixed ones included).
    pub variables: usize,
    /// Number of factors.
    pub factors: usize,
    /// Cost at the initial values.
    pub initial_cost: f64,
    /// Cost at the final values.
    pub final_cost: f64,
    /// Iterations made.
    pub iterations: usize,
    /// Whether a convergence test was met.
    pub converged: bool,
    /// Why the solve stopped.
    pub termination: Termination,
    /// Variables held fixed to remove gauge freedoms.
    pub anchored: Vec<Key>,
    /// One record per iteration.
    pub records: Vec<IterationRecord>,
    /// Time spent.
    pub timings: Timings,
}

impl SolveReport {
    /// g2o's chi2 of the final values: `2 * final_cost`.
    pub fn chi2(&self) -> f64 {
        2.0 * self.final_cost
    }
}

/// A per-iteration callback.
pub type Observer<'a> = &'a mut dyn FnMut(&IterationRecord);

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// Solves `problem` in place with `options`: on success the problem holds
/// the solution (and the gauge anchors the solve used, for
/// [`crate::marginal_covariances`]).
///
/// ```
/// use diptych_smoother::prelude::*;
/// use diptych_geometry::{LieGroup, Se2};
/// use diptych_models::Gaussian;
///
/// // Three poses a metre apart, guessed badly, with a prior and odometry.
/// let mut values = Values::new();
/// for i in 0..3 {
///     values.insert(X(i), Se2::new(1.3 * i as f64, 0.2, 0.1))?;
/// }
/// let mut problem = Problem::new(values);
/// let noise = Gaussian::from_sigmas([0.1, 0.1, 0.05]).unwrap();
/// problem.add_factor(Box::new(UnaryFactor::new(X(0), PosePrior::new(Se2::identity()), noise)))?;
/// for i in 0..2 {
///     let step = Between::new(Se2::new(1.0, 0.0, 0.0));
///     problem.add_factor(Box::new(BinaryFactor::new(X(i), X(i + 1), step, noise)))?;
/// }
/// let report = optimize(&mut problem, &SolverOptions::default())?;
/// assert!(report.converged && report.final_cost < 1e-12);
/// let last = problem.values().get::<Se2, 3>(X(2)).unwrap();
/// assert!((last.x() - 2.0).abs() < 1e-6 && last.y().abs() < 1e-6);
/// # Ok::<(), SmootherError>(())
/// ```
pub fn optimize(
    problem: &mut Problem,
    options: &SolverOptions,
) -> Result<SolveReport, SmootherError> {
    optimize_with_observer(problem, options, &mut |_| {})
}

/// As [`optimize`], calling `observer` after every iteration.
pub fn optimize_with_observer(
    problem: &mut Problem,
    options: &SolverOptions,
    observer: Observer<'_>,
) -> Result<SolveReport, SmootherError> {
    let start = Instant::now();
    let mut system = System::new(problem, options.gauge, options.linear_solver)?;
    let mut run = Run {
        problem,
        system: &mut system,
        options,
        observer,
        start,
        timings: Timings {
            setup_s: start.elapsed().as_secs_f64(),
            ..Timings::default()
        },
        records: Vec::new(),
    };
    let values = run.problem.values.clone();
    let initial_cost = run.cost(&values)?;
    let (values, final_cost, termination) = match options.method {
        Method::GaussNewton => run.gauss_newton(values, initial_cost)?,
        Method::LevenbergMarquardt(p) => run.levenberg_marquardt(values, initial_cost, &p)?,
        Method::Dogleg(p) => run.dogleg(values, initial_cost, &p)?,
    };
    run.problem.values = values;
    let mut timings = run.timings;
    timings.total_s = start.elapsed().as_secs_f64();
    let records = run.records;
    problem.anchored = Some(system.anchors.clone());
    Ok(SolveReport {
        solver: options.method.name().to_string(),
        variables: problem.num_variables(),
        factors: problem.factors.len(),
        initial_cost,
        final_cost,
        iterations: records.len(),
        converged: termination == Termination::Converged,
        termination,
        anchored: system.anchors.clone(),
        records,
        timings,
    })
}

struct Run<'p, 'o> {
    problem: &'p mut Problem,
    system: &'p mut System,
    options: &'p SolverOptions,
    observer: Observer<'o>,
    start: Instant,
    timings: Timings,
    records: Vec<IterationRecord>,
}

type Outcome = (Values, f64, Termination);

impl Run<'_, '_> {
    fn cost(&mut self, values: &Values) -> Result<f64, SmootherError> {
        let t = Instant::now();
        let c = self.problem.cost_at(values);
        self.timings.cost_s += t.elapsed().as_secs_f64();
        c
    }

    fn linearize(&mut self, values: &Values) -> Result<f64, SmootherError> {
        let t = Instant::now();
        let c = self.system.linearize(self.problem, values);
        self.timings.linearize_s += t.elapsed().as_secs_f64();
        c
    }

    fn solve(
        &mut self,
        lambda: f64,
        diagonal: bool,
        min_diagonal: f64,
        dx: &mut [f64],
    ) -> Result<(), FactorizationError> {
        let t = Instant::now();
        let r = if diagonal {
            self.system
                .solve_diagonally_damped(lambda, min_diagonal, dx)
        } else {
            self.system.solve_damped(lambda, dx)
        };
        self.timings.linear_solve_s += t.elapsed().as_secs_f64();
        r
    }

    fn record(&mut self, mut record: IterationRecord) {
        record.iteration = self.records.len() + 1;
        record.time_s = self.start.elapsed().as_secs_f64();
        (self.observer)(&record);
        self.records.push(record);
    }

    fn rank_error(&self, e: FactorizationError) -> SmootherError {
        match e {
            FactorizationError::NotPositiveDefinite { column }
            | FactorizationError::RankDeficient { column } => {
                let mut vars = self.system.deficient_variables(self.problem);
                if vars.is_empty() {
                    vars = self.system.variables_at(self.problem, column);
                }
                SmootherError::RankDeficient { vars }
            }
            FactorizationError::Other(m) => SmootherError::Linear(m),
        }
    }

    fn gauss_newton(
        &mut self,
        mut values: Values,
        mut cost: f64,
    ) -> Result<Outcome, SmootherError> {
        let stop = self.options.stopping;
        let mut dx = vec![0.0; self.system.dim()];
        if cost <= stop.error_tol {
            return Ok((values, cost, Termination::Converged));
        }
        for _ in 0..stop.max_iterations {
            self.linearize(&values)?;
            self.solve(0.0, false, 0.0, &mut dx)
                .map_err(|e| self.rank_error(e))?;
            let next = self.system.retract(&values, &dx);
            let next_cost = self.cost(&next)?;
            self.record(IterationRecord {
                iteration: 0,
                cost: next_cost,
                step_norm: norm(&dx),
                lambda: None,
                radius: None,
                linear_solves: 1,
                time_s: 0.0,
            });
            if next_cost > cost {
                // Gauss-Newton diverges here; keep the better values.
                return Ok((values, cost, Termination::NoDecrease));
            }
            let done = stop.converged(cost, next_cost);
            values = next;
            cost = next_cost;
            if done {
                return Ok((values, cost, Termination::Converged));
            }
        }
        Ok((values, cost, Termination::MaxIterations))
    }

    fn levenberg_marquardt(
        &mut self,
        mut values: Values,
        mut cost: f64,
        p: &LevenbergMarquardtParams,
    ) -> Result<Outcome, SmootherError> {
        let stop = self.options.stopping;
        let mut dx = vec![0.0; self.system.dim()];
        let mut lambda = p.lambda_initial;
        if cost <= stop.error_tol {
            return Ok((values, cost, Termination::Converged));
        }
        for _ in 0..stop.max_iterations {
            self.linearize(&values)?;
            let mut solves = 0;
            let accepted = loop {
                solves += 1;
                let trial = match self.solve(lambda, p.diagonal_damping, p.min_diagonal, &mut dx) {
                    Ok(()) => {
                        let next = self.system.retract(&values, &dx);
                        let next_cost = self.cost(&next);
                        let predicted = self.system.model_decrease(&dx);
                        match next_cost {
                            Ok(c)
                                if predicted > 0.0
                                    && (cost - c) / predicted > p.min_model_fidelity =>
                            {
                                Some((next, c))
                            }
                            Ok(_) | Err(SmootherError::NonFiniteFactor { .. }) => None,
                            Err(e) => return Err(e),
                        }
                    }
                    Err(
                        FactorizationError::NotPositiveDefinite { .. }
                        | FactorizationError::RankDeficient { .. },
                    ) => None,
                    Err(e) => return Err(self.rank_error(e)),
                };
                match trial {
                    Some(t) => break Some(t),
                    None => {
                        lambda *= p.lambda_factor;
                        if lambda > p.lambda_upper_bound {
                            break None;
                        }
                    }
                }
            };
            let Some((next, next_cost)) = accepted else {
                return Ok((values, cost, Termination::NoDecrease));
            };
            self.record(IterationRecord {
                iteration: 0,
                cost: next_cost,
                step_norm: norm(&dx),
                lambda: Some(lambda),
                radius: None,
                linear_solves: solves,
                time_s: 0.0,
            });
            lambda = (lambda / p.lambda_factor).max(p.lambda_lower_bound);
            let done = stop.converged(cost, next_cost);
            values = next;
            cost = next_cost;
            if done {
                return Ok((values, cost, Termination::Converged));
            }
        }
        Ok((values, cost, Termination::MaxIterations))
    }

    fn dogleg(
        &mut self,
        mut values: Values,
        mut cost: f64,
        p: &DoglegParams,
    ) -> Result<Outcome, SmootherError> {
        let stop = self.options.stopping;
        let n = self.system.dim();
        let mut gn = vec![0.0; n];
        let mut dx = vec![0.0; n];
        let mut radius = p.radius_initial;
        if cost <= stop.error_tol {
            return Ok((values, cost, Termination::Converged));
        }
        for _ in 0..stop.max_iterations {
            self.linearize(&values)?;
            let g = self.system.gradient.clone();
            let g_norm = norm(&g);
            let g_h_g = self.system.quadratic_form(&g);
            let alpha = if g_h_g > 0.0 {
                g_norm * g_norm / g_h_g
            } else {
                0.0
            };
            let sd: Vec<f64> = g.iter().map(|v| -alpha * v).collect();
            let gn_ok = self.solve(0.0, false, 0.0, &mut gn).is_ok();
            let mut solves = 1;
            let accepted = loop {
                dogleg_step(&sd, gn_ok.then_some(&gn[..]), &g, radius, &mut dx);
                let next = self.system.retract(&values, &dx);
                let predicted = self.system.model_decrease(&dx);
                let next_cost = match self.cost(&next) {
                    Ok(c) => c,
                    Err(SmootherError::NonFiniteFactor { .. }) => f64::INFINITY,
                    Err(e) => return Err(e),
                };
                let actual = cost - next_cost;
                let rho = if !next_cost.is_finite() {
                    -1.0
                } else if actual.abs() < 1e-15 || predicted.abs() < 1e-15 {
                    0.5
                } else {
                    actual / predicted
                };
                match adapt_radius(radius, rho, norm(&dx), p.radius_min) {
                    TrustRegion::Accept(r) => {
                        radius = r;
                        break Some((next, next_cost));
                    }
                    TrustRegion::Retry(r) => {
                        radius = r;
                        solves += 1;
                    }
                    TrustRegion::Stop => break None,
                }
            };
            let Some((next, next_cost)) = accepted else {
                return Ok((values, cost, Termination::NoDecrease));
            };
            self.record(IterationRecord {
                iteration: 0,
                cost: next_cost,
                step_norm: norm(&dx),
                lambda: None,
                radius: Some(radius),
                linear_solves: solves,
                time_s: 0.0,
            });
            let done = stop.converged(cost, next_cost);
            values = next;
            cost = next_cost;
            if done {
                return Ok((values, cost, Termination::Converged));
            }
        }
        Ok((values, cost, Termination::MaxIterations))
    }
}

/// What the trust-region rule does with a dogleg step.
#[derive(Clone, Copy, Debug, PartialEq)]
enum TrustRegion {
    /// Take the step; the next radius.
    Accept(f64),
    /// Recompute the step with this smaller radius.
    Retry(f64),
    /// No step: the radius cannot shrink further.
    Stop,
}

/// GTSAM's radius update for a step of norm `step` and gain ratio `rho`
/// inside `radius` (see [`DoglegParams`]).
fn adapt_radius(radius: f64, rho: f64, step: f64, radius_min: f64) -> TrustRegion {
    if rho < 0.0 {
        return if radius > radius_min {
            TrustRegion::Retry(0.5 * radius)
        } else {
            TrustRegion::Stop
        };
    }
    TrustRegion::Accept(if rho >= 0.75 {
        radius.max(3.0 * step)
    } else if rho < 0.25 && radius > radius_min {
        0.5 * radius
    } else {
        radius
    })
}

/// Powell's dogleg step inside `radius` from the steepest-descent (Cauchy)
/// step `sd` and the Gauss-Newton step `gn` (if the system could be solved).
fn dogleg_step(sd: &[f64], gn: Option<&[f64]>, g: &[f64], radius: f64, out: &mut [f64]) {
    let sd_norm = norm(sd);
    if let Some(gn) = gn.filter(|gn| norm(gn) <= radius) {
        out.copy_from_slice(gn);
        return;
    }
    let Some(gn) = gn.filter(|_| sd_norm < radius) else {
        // Steepest descent, truncated to the trust region.
        let g_norm = norm(g).max(f64::MIN_POSITIVE);
        let scale = sd_norm.min(radius) / g_norm;
        for (o, v) in out.iter_mut().zip(g) {
            *o = -scale * v;
        }
        return;
    };
    // tau in [0, 1] with |sd + tau (gn - sd)| = radius.
    let (mut a, mut b, mut c) = (0.0, 0.0, -radius * radius);
    for (s, n) in sd.iter().zip(gn) {
        let d = n - s;
        a += d * d;
        b += 2.0 * s * d;
        c += s * s;
    }
    let tau = ((-b + (b * b - 4.0 * a * c).max(0.0).sqrt()) / (2.0 * a)).clamp(0.0, 1.0);
    for ((o, s), n) in out.iter_mut().zip(sd).zip(gn) {
        *o = s + tau * (n - s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_trust_region_follows_gtsams_one_step_rule() {
        let min = DoglegParams::default().radius_min;
        // A good model grows the radius to three times the step.
        assert_eq!(adapt_radius(1.0, 0.9, 0.5, min), TrustRegion::Accept(1.5));
        assert_eq!(adapt_radius(1.0, 0.9, 0.2, min), TrustRegion::Accept(1.0));
        // A fair one keeps it.
        assert_eq!(adapt_radius(1.0, 0.5, 0.2, min), TrustRegion::Accept(1.0));
        // A poor one takes the step and halves the radius, not the step.
        assert_eq!(adapt_radius(1.0, 0.1, 0.2, min), TrustRegion::Accept(0.5));
        assert_eq!(
            adapt_radius(1e-5, 0.1, 1e-6, min),
            TrustRegion::Accept(1e-5)
        );
        // A rise in cost halves the radius and retries, down to 1e-5.
        assert_eq!(adapt_radius(1.0, -2.0, 0.2, min), TrustRegion::Retry(0.5));
        assert_eq!(
            adapt_radius(2e-5, -2.0, 1e-5, min),
            TrustRegion::Retry(1e-5)
        );
        assert_eq!(adapt_radius(1e-5, -2.0, 1e-5, min), TrustRegion::Stop);
    }
}

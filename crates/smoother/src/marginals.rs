//! Marginal covariances from the sparse Cholesky factorisation of the
//! Gauss-Newton information matrix `H = J^T W J` at the current values
//! (always Cholesky, whichever linear solver the solve used: the marginals
//! of a problem whose `H` Cholesky cannot factor are not reported).
//!
//! The marginal covariance of a variable is its diagonal block of `H^-1`,
//! in its tangent space (`[x, y, theta]`, `[omega, v]`, or world-frame
//! point coordinates). Each requested block is found by solving `H X = E`
//! for the unit columns of that variable only, with the factorisation
//! computed once; no dense inverse is formed. Variables held fixed
//! (including gauge anchors) have no marginal.
//!
//! Every variable type is handled alike (see [`crate::values`]); a user
//! variable's covariance is over the `delta` of its
//! [`crate::Variable::oplus`].
//!
//! The variables held fixed are those of the problem plus the gauge
//! anchors of the last solve ([`crate::SolveReport::anchored`]), which the
//! problem remembers until its structure changes; for a problem never
//! solved, or changed since, they are the anchors of the default
//! [`crate::Gauge`]. So the marginals of a solved problem are taken with
//! the gauge the solve used, without passing it back in.

use crate::error::SmootherError;
use crate::linear::{FactorizationError, LinearSolverKind};
use crate::problem::Problem;
use crate::system::System;
use crate::values::Key;
use nalgebra::DMatrix;
use std::collections::BTreeMap;

/// Marginal covariances of `keys` at the problem's current values (see
/// the [module documentation](self) for the gauge).
///
/// ```
/// use diptych_smoother::factors::{Between, PosePrior};
/// use diptych_smoother::{BinaryFactor, Problem, SolverOptions, UnaryFactor, Values, X};
/// use diptych_smoother::{marginal_covariances, optimize};
/// use diptych_geometry::{LieGroup, Se2};
/// use diptych_models::Gaussian;
/// ///
/// let mut values = Values::new();
/// values.insert(X(0), Se2::identity())?;
/// values.insert(X(1), Se2::new(0.9, 0.1, 0.0))?;
/// let mut problem = Problem::new(values);
/// let sigma = Gaussian::from_sigmas([0.1, 0.1, 0.05]).unwrap();
/// problem.add_factor(Box::new(UnaryFactor::new(X(0), PosePrior::new(Se2::identity()), sigma.clone())))?;
/// problem.add_factor(Box::new(BinaryFactor::new(X(0), X(1), Between::new(Se2::new(1.0, 0.0, 0.0)), sigma)))?;
/// optimize(&mut problem, &SolverOptions::default())?;
/// let marginals = marginal_covariances(&problem, &[X(1)])?;
/// // Two links of standard deviation 0.1 in x: variance 0.02.
/// assert!((marginals[&X(1)][(0, 0)] - 0.02).abs() < 1e-9);
/// # Ok::<(), diptych_smoother::SmootherError>(())
/// ```
pub fn marginal_covariances(
    problem: &Problem,
    keys: &[Key],
) -> Result<BTreeMap<Key, DMatrix<f64>>, SmootherError> {
    let mut system = System::for_marginals(problem, LinearSolverKind::Cholesky)?;
    system.linearize(problem, &problem.values)?;
    let n = system.dim();
    let mut scratch = vec![0.0; n];
    system
        .solve_damped(0.0, &mut scratch)
        .map_err(|e| match e {
            FactorizationError::NotPositiveDefinite { column }
            | FactorizationError::RankDeficient { column } => SmootherError::RankDeficient {
                vars: system.variables_at(problem, column),
            },
            FactorizationError::Other(m) => SmootherError::Linear(m),
        })?;
    let mut out = BTreeMap::new();
    for &key in keys {
        let unknown = || SmootherError::UnknownVariable(key);
        let slot = problem.values.slot(key).ok_or_else(unknown)?;
        let (start, dim) = system.columns_of(slot).ok_or_else(unknown)?;
        let mut rhs = vec![0.0; n * dim];
        for k in 0..dim {
            rhs[k * n + start + k] = 1.0;
        }
        system.solve_columns(&mut rhs, dim)?;
        let block = DMatrix::from_fn(dim, dim, |i, j| {
            0.5 * (rhs[j * n + start + i] + rhs[i * n + start + j])
        });
        out.insert(key, block);
    }
    Ok(out)
}

/// The dense information matrix `H` over the free variables at the current
/// values (the same variables held fixed as [`marginal_covariances`]), with
/// the first column of each key in `keys` (for checks on small problems;
/// the order of the columns is the solver's elimination order).
pub fn dense_information(
    problem: &Problem,
    keys: &[Key],
) -> Result<(DMatrix<f64>, Vec<usize>), SmootherError> {
    let mut system = System::for_marginals(problem, LinearSolverKind::Cholesky)?;
    system.linearize(problem, &problem.values)?;
    let hessian = system
        .hessian_matrix()
        .ok_or_else(|| SmootherError::Linear("no normal equations assembled".into()))?;
    let dense = crate::linear::upper_to_dense(hessian);
    let mut starts = Vec::with_capacity(keys.len());
    for &key in keys {
        let unknown = || SmootherError::UnknownVariable(key);
        let slot = problem.values.slot(key).ok_or_else(unknown)?;
        let (start, _) = system.columns_of(slot).ok_or_else(unknown)?;
        starts.push(start);
    }
    Ok((dense, starts))
}

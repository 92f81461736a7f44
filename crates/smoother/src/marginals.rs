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
//! User variables (see [`crate::values`]) are handled alike, through
//! [`marginal_covariances_of`]; their covariance is over the `delta` of
//! their [`crate::Variable::oplus`].

use crate::error::SmootherError;
use crate::linear::{FactorizationError, LinearSolverKind};
use crate::problem::Problem;
use crate::system::{Gauge, System};
use crate::values::Key;
use diptych_core::VarId;
use nalgebra::DMatrix;
use std::collections::BTreeMap;

/// Marginal covariances of `keys` at the problem's current values.
///
/// `gauge` must be the handling used by the solve, so that the same
/// anchors are held fixed.
pub fn marginal_covariances(
    problem: &Problem,
    keys: &[VarId],
    gauge: Gauge,
) -> Result<BTreeMap<VarId, DMatrix<f64>>, SmootherError> {
    marginals(problem, keys, gauge)
}

/// As [`marginal_covariances`], for keys that may name user variables.
pub fn marginal_covariances_of(
    problem: &Problem,
    keys: &[Key],
    gauge: Gauge,
) -> Result<BTreeMap<Key, DMatrix<f64>>, SmootherError> {
    marginals(problem, keys, gauge)
}

fn marginals<K: Copy + Ord + Into<Key>>(
    problem: &Problem,
    keys: &[K],
    gauge: Gauge,
) -> Result<BTreeMap<K, DMatrix<f64>>, SmootherError> {
    let mut system = System::new(problem, gauge, LinearSolverKind::Cholesky)?;
    system.linearize(problem, &problem.values)?;
    let n = system.dim();
    let mut scratch = vec![0.0; n];
    system
        .solve_damped(0.0, &mut scratch)
        .map_err(|e| match e {
            FactorizationError::NotPositiveDefinite { column }
            | FactorizationError::RankDeficient { column } => {
                SmootherError::rank_deficient(system.variables_at(problem, column))
            }
            FactorizationError::Other(m) => SmootherError::Linear(m),
        })?;
    let mut out = BTreeMap::new();
    for &key in keys {
        let unknown = || SmootherError::unknown(key.into());
        let slot = problem.values.slot_of(key).ok_or_else(unknown)?;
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
/// values, with the first column of each key in `keys` (for checks on small
/// problems; the order of the columns is the solver's elimination order).
pub fn dense_information(
    problem: &Problem,
    keys: &[VarId],
    gauge: Gauge,
) -> Result<(DMatrix<f64>, Vec<usize>), SmootherError> {
    dense(problem, keys, gauge)
}

/// As [`dense_information`], for keys that may name user variables.
pub fn dense_information_of(
    problem: &Problem,
    keys: &[Key],
    gauge: Gauge,
) -> Result<(DMatrix<f64>, Vec<usize>), SmootherError> {
    dense(problem, keys, gauge)
}

fn dense<K: Copy + Into<Key>>(
    problem: &Problem,
    keys: &[K],
    gauge: Gauge,
) -> Result<(DMatrix<f64>, Vec<usize>), SmootherError> {
    let mut system = System::new(problem, gauge, LinearSolverKind::Cholesky)?;
    system.linearize(problem, &problem.values)?;
    let hessian = system
        .hessian_matrix()
        .ok_or_else(|| SmootherError::Linear("no normal equations assembled".into()))?;
    let dense = crate::linear::upper_to_dense(hessian);
    let mut starts = Vec::with_capacity(keys.len());
    for &key in keys {
        let unknown = || SmootherError::unknown(key.into());
        let slot = problem.values.slot_of(key).ok_or_else(unknown)?;
        let (start, _) = system.columns_of(slot).ok_or_else(unknown)?;
        starts.push(start);
    }
    Ok((dense, starts))
}

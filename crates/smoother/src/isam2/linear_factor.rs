//! Linearised factors, in information form (for Cholesky cliques) or in
//! whitened Jacobian form (for QR cliques).

use super::Factorization;
use super::dense::dot;
use crate::error::{FactorRef, SmootherError};
use crate::factor::{GraphFactor, ResidualError};
use crate::values::Values;
use nalgebra::{DMatrix, DVector};

/// The linearisation of a factor over the tangent spaces of `vars`,
/// stacked in `vars` order: for a whitened residual `r + J dx` with IRLS
/// weight `w`, the quadratic `0.5 dx^T H dx - eta^T dx` (up to a constant)
/// with `H = w J^T J`, `eta = -w J^T r`, which is `0.5 |A dx - b|^2` with
/// `A = sqrt(w) J`, `b = -sqrt(w) r` (up to a constant).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct LinearFactor {
    /// Variable indices (slots of the estimator's values).
    pub vars: Vec<usize>,
    /// First column of each variable's block.
    pub offsets: Vec<usize>,
    /// Total tangent dimension of `vars`.
    pub dim: usize,
    /// The numbers, in the form the clique factorisation reads.
    pub form: LinearForm,
    /// The factor's cost at the linearisation point.
    pub cost: f64,
}

/// The numbers of a [`LinearFactor`].
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum LinearForm {
    /// Information matrix `H` (symmetric, full, `dim x dim`) and vector `eta`.
    Information {
        info: DMatrix<f64>,
        eta: DVector<f64>,
    },
    /// Whitened Jacobian rows `A` (`residual rows x dim`) and right-hand
    /// side `b`.
    Jacobian { a: DMatrix<f64>, b: DVector<f64> },
}

impl LinearFactor {
    /// Replaces the numbers by those [`linearize_into`] wrote at the start
    /// of `numbers` for the same factor, free keys and form, and the cost.
    pub fn assign(&mut self, numbers: &[f64], cost: f64) {
        let (matrix, vector) = match &mut self.form {
            LinearForm::Information { info, eta } => (info, eta),
            LinearForm::Jacobian { a, b } => (a, b),
        };
        let len = matrix.len();
        matrix.as_mut_slice().copy_from_slice(&numbers[..len]);
        let rows = vector.len();
        vector
            .as_mut_slice()
            .copy_from_slice(&numbers[len..len + rows]);
        self.cost = cost;
    }

    /// The block columns of `vars[k]`.
    pub fn block(&self, k: usize) -> (usize, usize) {
        let end = self.offsets.get(k + 1).copied().unwrap_or(self.dim);
        (self.offsets[k], end - self.offsets[k])
    }

    /// The quadratic model of the factor's cost at the tangent step
    /// `delta` of its variables (`offsets[v]` is the first entry of
    /// variable `v` in `delta`): `cost - eta^T dx + 0.5 dx^T H dx`, which
    /// is `cost - 0.5 |b|^2 + 0.5 |A dx - b|^2`. `dx` is scratch space.
    pub fn model_cost(&self, delta: &[f64], offsets: &[usize], dx: &mut Vec<f64>) -> f64 {
        dx.clear();
        for &v in &self.vars {
            dx.extend_from_slice(&delta[offsets[v]..offsets[v + 1]]);
        }
        let n = dx.len();
        match &self.form {
            LinearForm::Information { info, eta } => {
                let info = info.as_slice();
                // dx^T H dx from the lower triangle (half the reads).
                let quadratic: f64 = (0..n)
                    .map(|j| {
                        let below = dot(&info[j * n + j + 1..(j + 1) * n], &dx[j + 1..]);
                        dx[j] * (info[j * n + j] * dx[j] + 2.0 * below)
                    })
                    .sum();
                self.cost - dot(eta.as_slice(), dx) + 0.5 * quadratic
            }
            LinearForm::Jacobian { a, b } => {
                let rows = a.nrows();
                let data = a.as_slice();
                dx.extend(b.iter().map(|v| -v));
                let (dx, residual) = dx.split_at_mut(n);
                for (c, &x) in dx.iter().enumerate() {
                    for (r, &a_rc) in residual.iter_mut().zip(&data[c * rows..(c + 1) * rows]) {
                        *r += a_rc * x;
                    }
                }
                self.cost + 0.5 * (dot(residual, residual) - dot(b.as_slice(), b.as_slice()))
            }
        }
    }
}

/// Linearises `factor` at `point`, where its keys are at `slots`, keeping
/// the blocks of the keys whose `free` flag is set, in the form that
/// `factorization` reads; `vars` are the estimator's indices of the keys.
/// `None` when no key is free. `scratch` is working space.
#[allow(clippy::too_many_arguments)]
pub(crate) fn linearize(
    factor: &dyn GraphFactor,
    point: &Values,
    slots: &[usize],
    vars: &[usize],
    free: &[bool],
    factorization: Factorization,
    origin: FactorRef,
    scratch: &mut Vec<f64>,
) -> Result<Option<LinearFactor>, SmootherError> {
    let mut numbers = Vec::new();
    let Some(cost) = linearize_into(
        factor,
        point,
        slots,
        free,
        factorization,
        origin,
        scratch,
        &mut numbers,
    )?
    else {
        return Ok(None);
    };
    let mut kept_vars = Vec::with_capacity(vars.len());
    let mut offsets = Vec::with_capacity(vars.len());
    let mut kept = 0;
    for ((&v, &dim), _) in vars
        .iter()
        .zip(factor.key_dims())
        .zip(free)
        .filter(|(_, free)| **free)
    {
        offsets.push(kept);
        kept_vars.push(v);
        kept += dim;
    }
    let rows = match factorization {
        Factorization::Cholesky => kept,
        Factorization::Qr => factor.residual_dim(),
    };
    let vector = DVector::from_column_slice(&numbers[rows * kept..]);
    numbers.truncate(rows * kept);
    let matrix = DMatrix::from_vec(rows, kept, numbers);
    let form = match factorization {
        Factorization::Cholesky => LinearForm::Information {
            info: matrix,
            eta: vector,
        },
        Factorization::Qr => LinearForm::Jacobian {
            a: matrix,
            b: vector,
        },
    };
    Ok(Some(LinearFactor {
        vars: kept_vars,
        offsets,
        dim: kept,
        form,
        cost,
    }))
}

/// The numbers of [`linearize`]: appends to `out` the information matrix
/// over the free keys (column-major) and then the information vector
/// (Cholesky), or the whitened Jacobian columns of the free keys and then
/// the right-hand side (QR), and returns the factor's cost at `point`
/// (`None`, appending nothing, when no key is free).
#[allow(clippy::too_many_arguments)]
pub(crate) fn linearize_into(
    factor: &dyn GraphFactor,
    point: &Values,
    slots: &[usize],
    free: &[bool],
    factorization: Factorization,
    origin: FactorRef,
    scratch: &mut Vec<f64>,
    out: &mut Vec<f64>,
) -> Result<Option<f64>, SmootherError> {
    if !free.iter().any(|&f| f) {
        return Ok(None);
    }
    let rows = factor.residual_dim();
    let dims = factor.key_dims();
    let cols: usize = dims.iter().sum();
    scratch.clear();
    scratch.resize(rows * (cols + 1), 0.0);
    let (residual, jacobian) = scratch.split_at_mut(rows);
    factor
        .linearize(point, slots, residual, jacobian)
        .map_err(|ResidualError::WrongType(k)| SmootherError::TypeMismatch {
            factor: origin,
            var: factor.keys()[k],
        })?;
    let e2: f64 = residual.iter().map(|v| v * v).sum();
    if !e2.is_finite() {
        return Err(SmootherError::NonFiniteFactor {
            factor: origin,
            what: "residual",
        });
    }
    if jacobian.iter().any(|v| !v.is_finite()) {
        return Err(SmootherError::NonFiniteFactor {
            factor: origin,
            what: "Jacobian",
        });
    }
    let weight = factor.kernel().map_or(1.0, |k| k.weight(e2));
    let mut kept = 0;
    let mut col = 0;
    for (&dim, &is_free) in dims.iter().zip(free) {
        if is_free {
            jacobian.copy_within(col * rows..(col + dim) * rows, kept * rows);
            kept += dim;
        }
        col += dim;
    }
    let start = out.len();
    match factorization {
        Factorization::Cholesky => {
            let column = |c: usize| &jacobian[c * rows..(c + 1) * rows];
            out.resize(start + kept * (kept + 1), 0.0);
            let (info, eta) = out[start..].split_at_mut(kept * kept);
            for b in 0..kept {
                for a in b..kept {
                    let h = weight * dot(column(a), column(b));
                    info[b * kept + a] = h;
                    info[a * kept + b] = h;
                }
            }
            for (a, e) in eta.iter_mut().enumerate() {
                *e = -weight * dot(column(a), residual);
            }
        }
        Factorization::Qr => {
            let root = weight.sqrt();
            out.extend(jacobian[..kept * rows].iter().map(|v| root * v));
            out.extend(residual.iter().map(|v| -root * v));
        }
    }
    Ok(Some(factor.cost_from_whitened(residual)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::from_kind;
    use diptych_core::{FactorKind, Value, VarId};
    use diptych_geometry::Se2;
    use nalgebra::Matrix3;

    fn between() -> (Box<dyn GraphFactor>, Values) {
        let kind = FactorKind::Between2 {
            from: VarId::Pose(0),
            to: VarId::Pose(1),
            z: Se2::new(1.0, 0.2, 0.3),
            information: Matrix3::new(40.0, 2.0, 1.0, 2.0, 30.0, 0.5, 1.0, 0.5, 90.0),
        };
        let values: Values = [
            (VarId::Pose(0), Value::Pose2(Se2::new(0.1, -0.2, 0.05))),
            (VarId::Pose(1), Value::Pose2(Se2::new(1.3, 0.1, 0.4))),
        ]
        .into_iter()
        .collect();
        (from_kind(&kind, None).expect("valid"), values)
    }

    /// `linearize` of the two-key `factor` at `values`, its keys in slots
    /// 0 and 1 and numbered 4 and 7, with their `free` flags.
    fn linearized(
        factor: &dyn GraphFactor,
        values: &Values,
        free: [bool; 2],
        factorization: Factorization,
    ) -> Option<LinearFactor> {
        linearize(
            factor,
            values,
            &[0, 1],
            &[4, 7],
            &free,
            factorization,
            origin(),
            &mut Vec::new(),
        )
        .expect("linearised")
    }

    fn origin() -> FactorRef {
        FactorRef {
            index: 0,
            line: None,
        }
    }

    /// `(H, eta)` of a factor in information form, or `(A^T A, A^T b)`
    /// of one in Jacobian form.
    fn information(linear: &LinearFactor) -> (DMatrix<f64>, DVector<f64>) {
        match &linear.form {
            LinearForm::Information { info, eta } => (info.clone(), eta.clone()),
            LinearForm::Jacobian { a, b } => (a.tr_mul(a), a.tr_mul(b)),
        }
    }

    /// The whitened residual (3) and Jacobian (3 x 6, column-major) of the
    /// two-key `factor` at `values`, its keys in slots 0 and 1.
    fn whitened(factor: &dyn GraphFactor, values: &Values) -> (Vec<f64>, Vec<f64>) {
        let mut residual = vec![0.0; 3];
        let mut jacobian = vec![0.0; 18];
        factor
            .linearize(values, &[0, 1], &mut residual, &mut jacobian)
            .expect("typed");
        (residual, jacobian)
    }

    #[test]
    fn the_model_cost_is_the_squared_linearised_residual() {
        let (factor, values) = between();
        let (residual, jacobian) = whitened(factor.as_ref(), &values);
        let j = DMatrix::from_column_slice(3, 6, &jacobian);
        let r = DVector::from_column_slice(&residual);
        let mut delta = vec![0.0; 8 * 3];
        let steps = [0.01, -0.02, 0.03, -0.015, 0.005, 0.02];
        delta[12..15].copy_from_slice(&steps[..3]);
        delta[21..24].copy_from_slice(&steps[3..]);
        let offsets: Vec<usize> = (0..=8).map(|v| 3 * v).collect();
        let dx = DVector::from_column_slice(&steps);
        let expected = 0.5 * (&r + &j * &dx).norm_squared();
        for factorization in [Factorization::Cholesky, Factorization::Qr] {
            let linear =
                linearized(factor.as_ref(), &values, [true, true], factorization).expect("free");
            let model = linear.model_cost(&delta, &offsets, &mut Vec::new());
            assert!((model - expected).abs() < 1e-12 * expected.max(1.0));
            let (info, eta) = information(&linear);
            assert!((info - j.tr_mul(&j)).norm() < 1e-10);
            assert!((eta + j.tr_mul(&r)).norm() < 1e-10);
        }
    }

    #[test]
    fn the_jacobian_form_keeps_the_whitened_rows() {
        let (factor, values) = between();
        let (residual, jacobian) = whitened(factor.as_ref(), &values);
        let linear =
            linearized(factor.as_ref(), &values, [false, true], Factorization::Qr).expect("free");
        let LinearForm::Jacobian { a, b } = &linear.form else {
            panic!("QR linearises in Jacobian form");
        };
        assert_eq!((a.nrows(), a.ncols(), linear.dim), (3, 3, 3));
        assert_eq!(a.as_slice(), &jacobian[9..]);
        let negated: Vec<f64> = residual.iter().map(|v| -v).collect();
        assert_eq!(b.as_slice(), negated.as_slice());
    }

    #[test]
    fn a_fixed_key_keeps_only_the_free_block() {
        let (factor, values) = between();
        for factorization in [Factorization::Cholesky, Factorization::Qr] {
            let full =
                linearized(factor.as_ref(), &values, [true, true], factorization).expect("free");
            let partial =
                linearized(factor.as_ref(), &values, [false, true], factorization).expect("free");
            assert_eq!(partial.vars, vec![7]);
            assert_eq!(partial.offsets, vec![0]);
            let (partial_info, partial_eta) = information(&partial);
            let (full_info, full_eta) = information(&full);
            assert!((partial_info - full_info.view((3, 3), (3, 3))).norm() < 1e-12);
            assert!((partial_eta - full_eta.rows(3, 3)).norm() < 1e-12);
            let none = linearized(factor.as_ref(), &values, [false, false], factorization);
            assert!(none.is_none());
        }
    }

    #[test]
    fn assigning_new_numbers_equals_linearising_afresh() {
        let (factor, values) = between();
        let mut moved = values.clone();
        moved
            .insert(VarId::Pose(1), Se2::new(1.1, 0.3, 0.2))
            .expect("finite");
        for (factorization, len) in [(Factorization::Cholesky, 6 * 7), (Factorization::Qr, 3 * 7)] {
            let mut linear =
                linearized(factor.as_ref(), &values, [true, true], factorization).expect("free");
            let afresh =
                linearized(factor.as_ref(), &moved, [true, true], factorization).expect("free");
            assert_ne!(linear, afresh);
            let mut numbers = vec![7.0];
            let cost = linearize_into(
                factor.as_ref(),
                &moved,
                &[0, 1],
                &[true, true],
                factorization,
                origin(),
                &mut Vec::new(),
                &mut numbers,
            )
            .expect("linearised")
            .expect("free");
            assert_eq!(numbers.len(), 1 + len, "appended after what was there");
            linear.assign(&numbers[1..], cost);
            assert_eq!(linear, afresh);
        }
    }
}

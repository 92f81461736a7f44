//! Custom factors written in Python: a residual function of the variables'
//! values, with Jacobians given by a second function or computed by
//! central differences through each variable's retraction. Each becomes the
//! smoother's `NaryFactor` (its whitening and robust kernel), so the batch
//! solvers and iSAM2 use it beside the built-in factors.

use crate::arrays::{matrix, vector};
use crate::factor::{kernel_text, parse_kernel};
use crate::noise::{MAX_DIM, Noise, with_dim};
use crate::values::{extract_key, key_text, value_to_py};
use diptych_core::{Value, VarId};
use diptych_geometry::numerical::jacobian_vector;
use diptych_geometry::{Se2, Se3};
use diptych_smoother::factor::{Jacobians, ResidualError, Vars};
use diptych_smoother::{GraphFactor, NaryFactor, NaryResidual, Variable};
use nalgebra::{SMatrix, SVector, Vector2, Vector3};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyList;
use std::sync::{Arc, Mutex};

/// Central-difference step of numerical Jacobians (in tangent units).
const NUMERICAL_STEP: f64 = 1e-6;

/// Where a Python factor leaves the first exception its functions raised
/// during a solve, so that the solve re-raises it instead of the
/// smoother's generic evaluation error.
#[derive(Clone, Default)]
pub struct RaisedSlot(Arc<Mutex<Option<PyErr>>>);

impl RaisedSlot {
    fn keep(&self, err: PyErr) {
        if let Ok(mut slot) = self.0.lock() {
            slot.get_or_insert(err);
        }
    }
    /// The exception raised, if any (taken out of the slot).
    pub fn take(&self) -> Option<PyErr> {
        self.0.lock().ok().and_then(|mut slot| slot.take())
    }
}

/// The tangent dimension of a value.
pub fn value_dim(value: &Value) -> usize {
    match value {
        Value::Pose2(_) | Value::Point3(_) => 3,
        Value::Pose3(_) => 6,
        Value::Point2(_) => 2,
    }
}

/// A factor whose residual is computed by Python.
///
/// `CustomFactor(keys, residual, noise, jacobian=None, kernel=None)`:
/// `residual(values)` receives the factor's variables in the order of
/// `keys` (`Pose2`, `Pose3`, or numpy points) and returns the unwhitened
/// residual, `noise.dim` numbers (1 to 12). `jacobian(values)`, if given,
/// returns one matrix per variable, `noise.dim` rows by the variable's
/// tangent dimension, the derivative with respect to the right
/// perturbation (`x * Exp(d)` for poses, `x + d` for points) at `d = 0`;
/// without it the Jacobians are central differences (step 1e-6) through
/// the same retraction. The cost is `0.5 r^T Omega r`, or the kernel's loss.
#[pyclass(module = "diptych", frozen)]
pub struct CustomFactor {
    keys: Vec<VarId>,
    residual: Py<PyAny>,
    jacobian: Option<Py<PyAny>>,
    noise: Noise,
    kernel: Option<diptych_smoother::RobustKernel>,
}

impl CustomFactor {
    pub fn var_ids(&self) -> &[VarId] {
        &self.keys
    }

    /// The smoother's factor, with the tangent dimension of each variable
    /// (`dims`, in key order) and the slot its exceptions go to.
    pub fn graph_factor(
        &self,
        py: Python<'_>,
        dims: &[usize],
        raised: &RaisedSlot,
    ) -> PyResult<Box<dyn GraphFactor>> {
        let dim = self.noise.dim();
        with_dim!(dim, R => self.build::<R>(py, dims, raised), _ => Err(PyValueError::new_err(
            format!("CustomFactor: residual dimension {dim}; at most {MAX_DIM}")
        )))
    }

    fn build<const R: usize>(
        &self,
        py: Python<'_>,
        dims: &[usize],
        raised: &RaisedSlot,
    ) -> PyResult<Box<dyn GraphFactor>> {
        let residual = PyResidual::<R> {
            residual: self.residual.clone_ref(py),
            jacobian: self.jacobian.as_ref().map(|j| j.clone_ref(py)),
            raised: raised.clone(),
        };
        let mut factor = NaryFactor::new(residual, self.noise.gaussian::<R>("CustomFactor")?);
        // `NaryFactor::with` records the variable's tangent dimension; the
        // residual reads each variable by its stored type (see `read`).
        for (&key, &d) in self.keys.iter().zip(dims) {
            factor = match d {
                2 => factor.with::<Vector2<f64>, 2>(key),
                3 => factor.with::<Vector3<f64>, 3>(key),
                6 => factor.with::<Se3, 6>(key),
                other => {
                    return Err(PyValueError::new_err(format!(
                        "CustomFactor: {} has tangent dimension {other}, not a built-in type",
                        key_text(key)
                    )));
                }
            };
        }
        if let Some(kernel) = self.kernel {
            factor = factor.with_kernel(kernel);
        }
        Ok(Box::new(factor))
    }
}

#[pymethods]
impl CustomFactor {
    #[new]
    #[pyo3(signature = (keys, residual, noise, jacobian=None, kernel=None))]
    fn new(
        py: Python<'_>,
        keys: &Bound<'_, PyAny>,
        residual: Py<PyAny>,
        noise: &Noise,
        jacobian: Option<Py<PyAny>>,
        kernel: Option<&str>,
    ) -> PyResult<Self> {
        let keys: Vec<VarId> = keys
            .try_iter()?
            .map(|k| extract_key(&k?))
            .collect::<PyResult<_>>()?;
        if keys.is_empty() {
            return Err(PyValueError::new_err("CustomFactor: no keys"));
        }
        if !residual.bind(py).is_callable() {
            return Err(PyValueError::new_err(
                "CustomFactor: residual is not callable",
            ));
        }
        if let Some(j) = &jacobian
            && !j.bind(py).is_callable()
        {
            return Err(PyValueError::new_err(
                "CustomFactor: jacobian is not callable",
            ));
        }
        Ok(Self {
            keys,
            residual,
            jacobian,
            noise: noise.clone(),
            kernel: parse_kernel(kernel)?,
        })
    }
    /// The variables, in the order the functions receive them.
    #[getter]
    fn keys(&self) -> Vec<String> {
        self.keys.iter().map(|k| key_text(*k)).collect()
    }
    /// The residual dimension.
    #[getter]
    fn dim(&self) -> usize {
        self.noise.dim()
    }
    /// The robust kernel as text, or None.
    #[getter]
    fn kernel(&self) -> Option<String> {
        self.kernel.as_ref().map(kernel_text)
    }
    fn __repr__(&self) -> String {
        format!(
            "CustomFactor({}; dim {})",
            self.keys().join(", "),
            self.noise.dim()
        )
    }
}

/// The residual of a `CustomFactor`, evaluated by Python.
struct PyResidual<const R: usize> {
    residual: Py<PyAny>,
    jacobian: Option<Py<PyAny>>,
    raised: RaisedSlot,
}

impl<const R: usize> std::fmt::Debug for PyResidual<R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "PyResidual<{R}>")
    }
}

/// The variable at `position` as a built-in value, whatever its type.
fn read(vars: &Vars<'_>, position: usize) -> Result<Value, ResidualError> {
    if let Ok(p) = vars.get::<Se2, 3>(position) {
        return Ok(Value::Pose2(*p));
    }
    if let Ok(p) = vars.get::<Se3, 6>(position) {
        return Ok(Value::Pose3(*p));
    }
    if let Ok(p) = vars.get::<Vector2<f64>, 2>(position) {
        return Ok(Value::Point2(*p));
    }
    vars.get::<Vector3<f64>, 3>(position)
        .map(|p| Value::Point3(*p))
}

/// `value (+) delta` through the variable type's retraction.
fn moved<const D: usize>(value: &Value, delta: &SVector<f64, D>) -> Value {
    let d = delta.as_slice();
    match value {
        Value::Pose2(p) => Value::Pose2(p.oplus(&SVector::<f64, 3>::from_column_slice(d))),
        Value::Pose3(p) => Value::Pose3(p.oplus(&SVector::<f64, 6>::from_column_slice(d))),
        Value::Point2(p) => Value::Point2(p.oplus(&SVector::<f64, 2>::from_column_slice(d))),
        Value::Point3(p) => Value::Point3(p.oplus(&SVector::<f64, 3>::from_column_slice(d))),
    }
}

impl<const R: usize> PyResidual<R> {
    fn arguments<'py>(py: Python<'py>, values: &[Value]) -> PyResult<Bound<'py, PyList>> {
        let items = values
            .iter()
            .map(|v| value_to_py(py, v))
            .collect::<PyResult<Vec<_>>>()?;
        PyList::new(py, items)
    }

    fn residual_at(&self, py: Python<'_>, values: &[Value]) -> PyResult<SVector<f64, R>> {
        let out = self
            .residual
            .bind(py)
            .call1((Self::arguments(py, values)?,))?;
        let r = vector(&out, Some(R), "CustomFactor residual")?;
        Ok(SVector::<f64, R>::from_column_slice(&r))
    }

    /// Sets the block of `position` (tangent dimension `D`) to `block`.
    fn set_block<const D: usize>(
        jacobians: &mut Jacobians<'_, R>,
        position: usize,
        block: SMatrix<f64, R, D>,
    ) -> PyResult<()> {
        jacobians
            .set(position, &block)
            .map_err(|_| PyValueError::new_err("CustomFactor: Jacobian block of the wrong size"))
    }

    fn numerical_block(
        &self,
        py: Python<'_>,
        values: &[Value],
        position: usize,
        jacobians: &mut Jacobians<'_, R>,
    ) -> PyResult<()> {
        fn column_of<const R: usize, const D: usize>(
            this: &PyResidual<R>,
            py: Python<'_>,
            values: &[Value],
            position: usize,
        ) -> PyResult<SMatrix<f64, R, D>> {
            let failure: std::cell::RefCell<Option<PyErr>> = std::cell::RefCell::new(None);
            let jac = jacobian_vector::<D, R>(
                |delta| {
                    let mut at = values.to_vec();
                    at[position] = moved(&values[position], delta);
                    this.residual_at(py, &at).unwrap_or_else(|e| {
                        failure.borrow_mut().get_or_insert(e);
                        SVector::zeros()
                    })
                },
                &SVector::zeros(),
                NUMERICAL_STEP,
            );
            failure.into_inner().map_or(Ok(jac), Err)
        }
        match value_dim(&values[position]) {
            2 => Self::set_block(
                jacobians,
                position,
                column_of::<R, 2>(self, py, values, position)?,
            ),
            3 => Self::set_block(
                jacobians,
                position,
                column_of::<R, 3>(self, py, values, position)?,
            ),
            _ => Self::set_block(
                jacobians,
                position,
                column_of::<R, 6>(self, py, values, position)?,
            ),
        }
    }

    fn given_blocks(
        &self,
        py: Python<'_>,
        jacobian: &Py<PyAny>,
        values: &[Value],
        jacobians: &mut Jacobians<'_, R>,
    ) -> PyResult<()> {
        let out = jacobian.bind(py).call1((Self::arguments(py, values)?,))?;
        let blocks: Vec<Bound<'_, PyAny>> = out.try_iter()?.collect::<PyResult<_>>()?;
        if blocks.len() != values.len() {
            return Err(PyValueError::new_err(format!(
                "CustomFactor jacobian: {} blocks for {} variables",
                blocks.len(),
                values.len()
            )));
        }
        for (position, (block, value)) in blocks.iter().zip(values).enumerate() {
            let d = value_dim(value);
            let m = matrix(block, Some(R), Some(d), "CustomFactor jacobian block")?;
            match d {
                2 => Self::set_block::<2>(
                    jacobians,
                    position,
                    SMatrix::from_iterator(m.iter().copied()),
                )?,
                3 => Self::set_block::<3>(
                    jacobians,
                    position,
                    SMatrix::from_iterator(m.iter().copied()),
                )?,
                _ => Self::set_block::<6>(
                    jacobians,
                    position,
                    SMatrix::from_iterator(m.iter().copied()),
                )?,
            }
        }
        Ok(())
    }

    fn evaluate_py(
        &self,
        py: Python<'_>,
        values: &[Value],
        jacobians: Option<&mut Jacobians<'_, R>>,
    ) -> PyResult<SVector<f64, R>> {
        let r = self.residual_at(py, values)?;
        if let Some(jacobians) = jacobians {
            match &self.jacobian {
                Some(j) => self.given_blocks(py, j, values, jacobians)?,
                None => {
                    for position in 0..values.len() {
                        self.numerical_block(py, values, position, jacobians)?;
                    }
                }
            }
        }
        Ok(r)
    }
}

impl<const R: usize> NaryResidual<R> for PyResidual<R> {
    fn evaluate(
        &self,
        vars: &Vars<'_>,
        jacobians: Option<&mut Jacobians<'_, R>>,
    ) -> Result<SVector<f64, R>, ResidualError> {
        let values = (0..vars.len())
            .map(|i| read(vars, i))
            .collect::<Result<Vec<_>, _>>()?;
        Python::attach(|py| self.evaluate_py(py, &values, jacobians)).map_err(|err| {
            self.raised.keep(err);
            // The smoother reports the failure as a type mismatch at the
            // first variable; the solve re-raises the Python exception kept
            // in the slot instead.
            ResidualError::WrongType(0)
        })
    }
}

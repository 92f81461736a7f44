//! `Isam2`: the incremental smoother, fed factors and values a batch at a
//! time as GTSAM's `ISAM2::update`, with the GIL released.

use crate::arrays::to_matrix;
use crate::custom::{CustomFactor, RaisedSlot, value_dim};
use crate::errors;
use crate::factor::Factor;
use crate::values::{PyValues, extract_key, key_text, value_from_py, value_to_py};
use diptych_core::{Value, VarId};
use diptych_geometry::{Se2, Se3};
use diptych_smoother::isam2::{Factorization, Isam2 as Engine, Isam2Params, RelinearizeThreshold};
use diptych_smoother::{GraphFactor, Key};
use nalgebra::{Vector2, Vector3};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// iSAM2 (Kaess et al. 2012): a Bayes tree with fluid relinearisation.
/// Defaults are GTSAM's: relinearisation threshold 0.1 checked every 10
/// updates, wildfire threshold 0.001, Cholesky cliques.
/// `model_error_threshold` (default 0: off; not in GTSAM) relinearises, at a
/// check, the variables of a factor whose cost differs from its linear
/// model by more than this (cost units). `exact=True`
/// makes every update a full Gauss-Newton step (threshold 0, skip 1,
/// wildfire 0).
#[pyclass(module = "diptych")]
pub struct Isam2 {
    engine: Engine,
    raised: RaisedSlot,
}

impl Isam2 {
    /// The tangent dimension of `var`: its new value, else its current one.
    fn dim_of(&self, new_values: &PyValues, var: VarId) -> PyResult<usize> {
        if let Some(v) = new_values.map.get(&var) {
            return Ok(value_dim(v));
        }
        self.engine
            .linearization_point()
            .value(Key::from(var))
            .map(|v| value_dim(&v))
            .ok_or_else(|| {
                errors::SolverError::new_err(format!(
                    "a custom factor is on {}, which has no value",
                    key_text(var)
                ))
            })
    }

    fn factor(
        &self,
        py: Python<'_>,
        obj: &Bound<'_, PyAny>,
        new_values: &PyValues,
    ) -> PyResult<Box<dyn GraphFactor>> {
        if let Ok(f) = obj.cast::<Factor>() {
            return f.get().graph_factor();
        }
        if let Ok(c) = obj.cast::<CustomFactor>() {
            let c = c.get();
            let dims = c
                .var_ids()
                .iter()
                .map(|&v| self.dim_of(new_values, v))
                .collect::<PyResult<Vec<_>>>()?;
            return c.graph_factor(py, &dims, &self.raised);
        }
        Err(PyTypeError::new_err(
            "iSAM2 factors are Factor or CustomFactor objects",
        ))
    }
}

#[pymethods]
impl Isam2 {
    #[new]
    #[pyo3(signature = (*, relinearize_threshold=0.1, relinearize_skip=10, wildfire_threshold=0.001, model_error_threshold=0.0, factorization="cholesky", exact=false))]
    fn new(
        relinearize_threshold: f64,
        relinearize_skip: usize,
        wildfire_threshold: f64,
        model_error_threshold: f64,
        factorization: &str,
        exact: bool,
    ) -> PyResult<Self> {
        let factorization = match factorization {
            "cholesky" => Factorization::Cholesky,
            "qr" => Factorization::Qr,
            other => {
                return Err(PyValueError::new_err(format!(
                    "factorization {other:?}: expected cholesky or qr"
                )));
            }
        };
        let params = if exact {
            Isam2Params {
                factorization,
                ..Isam2Params::exact()
            }
        } else {
            Isam2Params {
                relinearize_threshold: RelinearizeThreshold::Uniform(relinearize_threshold),
                relinearize_skip,
                wildfire_threshold,
                model_error_threshold,
                factorization,
            }
        };
        Ok(Self {
            engine: Engine::new(params),
            raised: RaisedSlot::default(),
        })
    }
    /// Adds `new_factors` (`Factor`/`CustomFactor` objects) and the values
    /// of the new variables, removes the factors of `remove_factor_indices`
    /// (indices returned by earlier updates), and updates the estimate.
    /// Returns a dict: `new_factor_indices`, `variables_relinearized`,
    /// `variables_reeliminated`, `cliques`, ... On error nothing changes.
    #[pyo3(signature = (new_factors=None, new_values=None, remove_factor_indices=None))]
    fn update<'py>(
        &mut self,
        py: Python<'py>,
        new_factors: Option<&Bound<'py, PyAny>>,
        new_values: Option<&PyValues>,
        remove_factor_indices: Option<Vec<usize>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let empty = PyValues::default();
        let new_values = new_values.unwrap_or(&empty);
        let mut factors = Vec::new();
        if let Some(list) = new_factors {
            for f in list.try_iter()? {
                factors.push(self.factor(py, &f?, new_values)?);
            }
        }
        let values = new_values.to_smoother();
        let remove = remove_factor_indices.unwrap_or_default();
        let engine = &mut self.engine;
        let raised = &self.raised;
        let result = py
            .detach(|| engine.update(factors, &values, &remove))
            .map_err(|e| raised.take().unwrap_or_else(|| errors::solver(e)))?;
        let d = PyDict::new(py);
        d.set_item("new_factor_indices", result.new_factor_indices)?;
        d.set_item("relinearization_checked", result.relinearization_checked)?;
        d.set_item("variables_relinearized", result.variables_relinearized)?;
        d.set_item("factors_linearized", result.factors_linearized)?;
        d.set_item("variables_reeliminated", result.variables_reeliminated)?;
        d.set_item("cliques_reeliminated", result.cliques_reeliminated)?;
        d.set_item("variables_recomputed", result.variables_recomputed)?;
        d.set_item("cliques", result.cliques)?;
        d.set_item(
            "regularized",
            result
                .regularized
                .iter()
                .map(Key::to_string)
                .collect::<Vec<_>>(),
        )?;
        Ok(d)
    }
    /// Adds a variable held constant at `value` (a gauge anchor or a known
    /// quantity): not estimated, no term of its own; factors on it come in
    /// later updates.
    fn add_fixed(&mut self, key: &Bound<'_, PyAny>, value: &Bound<'_, PyAny>) -> PyResult<()> {
        let key = Key::from(extract_key(key)?);
        let result = match value_from_py(value)? {
            Value::Pose2(p) => self.engine.add_fixed(key, p),
            Value::Pose3(p) => self.engine.add_fixed(key, p),
            Value::Point2(p) => self.engine.add_fixed(key, p),
            Value::Point3(p) => self.engine.add_fixed(key, p),
        };
        result.map_err(errors::solver)
    }
    /// Relinearises every variable and re-eliminates the whole tree (a full
    /// Gauss-Newton step from the current estimate).
    fn relinearize_all(&mut self, py: Python<'_>) -> PyResult<()> {
        let engine = &mut self.engine;
        let raised = &self.raised;
        py.detach(|| engine.relinearize_all())
            .map(|_| ())
            .map_err(|e| raised.take().unwrap_or_else(|| errors::solver(e)))
    }
    /// The current estimate (linearisation point moved by the solved step).
    fn estimate(&self, py: Python<'_>) -> PyValues {
        PyValues::from_map(py.detach(|| self.engine.calculate_estimate().to_map()))
    }
    /// The estimate of one variable (`Pose2`, `Pose3` or a point), or None
    /// for an unknown key; cheaper than `estimate()[key]`.
    fn estimate_of<'py>(
        &self,
        py: Python<'py>,
        key: &Bound<'py, PyAny>,
    ) -> PyResult<Option<Bound<'py, PyAny>>> {
        let key = Key::from(extract_key(key)?);
        let e = &self.engine;
        let value = e
            .estimate_of::<Se2, 3>(key)
            .map(Value::Pose2)
            .or_else(|| e.estimate_of::<Se3, 6>(key).map(Value::Pose3))
            .or_else(|| e.estimate_of::<Vector2<f64>, 2>(key).map(Value::Point2))
            .or_else(|| e.estimate_of::<Vector3<f64>, 3>(key).map(Value::Point3));
        value.map(|v| value_to_py(py, &v)).transpose()
    }
    /// The cost `0.5 sum r^T Omega r` of every current factor at the estimate.
    fn cost(&self, py: Python<'_>) -> PyResult<f64> {
        py.detach(|| self.engine.cost())
            .map_err(|e| self.raised.take().unwrap_or_else(|| errors::solver(e)))
    }
    /// The marginal covariance of `key` at the estimate, over its right
    /// tangent (`[x, y, theta]`, `[omega, v]`, or the point's axes).
    fn marginal<'py>(
        &self,
        py: Python<'py>,
        key: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
        let key = Key::from(extract_key(key)?);
        let cov = py
            .detach(|| self.engine.marginal_covariance_at_estimate(key))
            .map_err(errors::solver)?;
        Ok(to_matrix(py, &cov))
    }
    /// Number of variables.
    fn num_variables(&self) -> usize {
        self.engine.num_variables()
    }
    /// Number of current factors.
    fn num_factors(&self) -> usize {
        self.engine.num_factors()
    }
    fn __repr__(&self) -> String {
        format!(
            "Isam2({} variables, {} factors)",
            self.engine.num_variables(),
            self.engine.num_factors()
        )
    }
}

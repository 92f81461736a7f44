//! Keys (`"x3"`, `"l2"`) and `Values`: the variables of a graph by key.

use crate::arrays::{rows_to_matrix, to_vector, vector};
use crate::geometry::{Pose2, Pose3, pose3_row};
use diptych_core::{Value, VarId};
use diptych_smoother::{Key, Values};
use nalgebra::{Vector2, Vector3};
use numpy::PyArray1;
use pyo3::exceptions::{PyKeyError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use std::collections::BTreeMap;

/// Parses a key: a letter and an index, `"x3"` (pose 3) or `"l2"` (landmark 2).
pub fn parse_key(text: &str) -> PyResult<VarId> {
    let bad = || {
        PyValueError::new_err(format!(
            "key {text:?}: expected 'x' (a pose) or 'l' (a landmark) and an index, as \"x3\""
        ))
    };
    let mut chars = text.chars();
    let tag = chars.next().ok_or_else(bad)?;
    let index: u64 = chars.as_str().parse().map_err(|_| bad())?;
    Key::new(tag, index).var_id().ok_or_else(bad)
}

/// A key's text.
pub fn key_text(var: VarId) -> String {
    Key::from(var).to_string()
}

/// A key from Python: a string `"x3"`.
pub fn extract_key(obj: &Bound<'_, PyAny>) -> PyResult<VarId> {
    let text: String = obj
        .extract()
        .map_err(|_| PyTypeError::new_err("a key is a string such as \"x3\" or \"l0\""))?;
    parse_key(&text)
}

/// The key of pose `index` (`kind="x"`) or landmark `index` (`kind="l"`).
#[pyfunction]
#[pyo3(signature = (kind, index))]
pub fn key(kind: &str, index: u64) -> PyResult<String> {
    let text = format!("{kind}{index}");
    parse_key(&text).map(key_text)
}

/// A value as a Python object: `Pose2`, `Pose3`, or a numpy point.
pub fn value_to_py<'py>(py: Python<'py>, value: &Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match value {
        Value::Pose2(p) => Bound::new(py, Pose2(*p))?.into_any(),
        Value::Pose3(p) => Bound::new(py, Pose3(*p))?.into_any(),
        Value::Point2(p) => to_vector(py, p.as_slice()).into_any(),
        Value::Point3(p) => to_vector(py, p.as_slice()).into_any(),
    })
}

/// A value from Python: a `Pose2`, a `Pose3`, or a point of 2 or 3 numbers.
pub fn value_from_py(obj: &Bound<'_, PyAny>) -> PyResult<Value> {
    if let Ok(p) = obj.cast::<Pose2>() {
        return Ok(Value::Pose2(p.get().0));
    }
    if let Ok(p) = obj.cast::<Pose3>() {
        return Ok(Value::Pose3(p.get().0));
    }
    let v = vector(
        obj,
        None,
        "a value (Pose2, Pose3, or a point of 2 or 3 numbers)",
    )?;
    match v.len() {
        2 => Ok(Value::Point2(Vector2::new(v[0], v[1]))),
        3 => Ok(Value::Point3(Vector3::new(v[0], v[1], v[2]))),
        n => Err(PyValueError::new_err(format!(
            "a point has 2 or 3 coordinates, not {n}"
        ))),
    }
}

/// The kind name of a value: `pose2`, `pose3`, `point2`, `point3`.
fn kind_name(value: &Value) -> &'static str {
    match value {
        Value::Pose2(_) => "pose2",
        Value::Pose3(_) => "pose3",
        Value::Point2(_) => "point2",
        Value::Point3(_) => "point3",
    }
}

/// The numbers of a value: `[x, y, theta]`, `[x, y, z, qx, qy, qz, qw]`,
/// or the point's coordinates.
fn value_row(value: &Value) -> Vec<f64> {
    match value {
        Value::Pose2(p) => vec![p.x(), p.y(), p.theta()],
        Value::Pose3(p) => pose3_row(p),
        Value::Point2(p) => p.as_slice().to_vec(),
        Value::Point3(p) => p.as_slice().to_vec(),
    }
}

/// Key indices and one row of numbers per variable.
type IdsAndRows<'py> = (Bound<'py, PyArray1<u64>>, Bound<'py, numpy::PyArray2<f64>>);

/// The variables of a graph or of an estimate, by key (`"x3"`, `"l2"`),
/// in key order (poses first, then landmarks, by index). A value is a
/// `Pose2`, a `Pose3`, or a numpy point (2 or 3 numbers).
#[pyclass(name = "Values", module = "diptych")]
#[derive(Clone, Default)]
pub struct PyValues {
    pub map: BTreeMap<VarId, Value>,
}

impl PyValues {
    pub fn from_map(map: BTreeMap<VarId, Value>) -> Self {
        Self { map }
    }
    /// The smoother's values of the same variables.
    pub fn to_smoother(&self) -> Values {
        self.map.iter().map(|(k, v)| (*k, *v)).collect()
    }
}

#[pymethods]
impl PyValues {
    /// Empty values, or the values of a dict `{key: value}`.
    #[new]
    #[pyo3(signature = (values=None))]
    fn new(values: Option<&Bound<'_, pyo3::types::PyDict>>) -> PyResult<Self> {
        let mut out = Self::default();
        if let Some(d) = values {
            for (k, v) in d.iter() {
                out.map.insert(extract_key(&k)?, value_from_py(&v)?);
            }
        }
        Ok(out)
    }
    fn __len__(&self) -> usize {
        self.map.len()
    }
    fn __contains__(&self, key: &Bound<'_, PyAny>) -> PyResult<bool> {
        Ok(self.map.contains_key(&extract_key(key)?))
    }
    fn __getitem__<'py>(
        &self,
        py: Python<'py>,
        key: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let var = extract_key(key)?;
        let value = self
            .map
            .get(&var)
            .ok_or_else(|| PyKeyError::new_err(key_text(var)))?;
        value_to_py(py, value)
    }
    fn __setitem__(&mut self, key: &Bound<'_, PyAny>, value: &Bound<'_, PyAny>) -> PyResult<()> {
        self.map.insert(extract_key(key)?, value_from_py(value)?);
        Ok(())
    }
    fn __delitem__(&mut self, key: &Bound<'_, PyAny>) -> PyResult<()> {
        let var = extract_key(key)?;
        self.map
            .remove(&var)
            .map(|_| ())
            .ok_or_else(|| PyKeyError::new_err(key_text(var)))
    }
    fn __iter__(slf: PyRef<'_, Self>) -> PyResult<Bound<'_, PyAny>> {
        let keys = slf.keys();
        let list = pyo3::types::PyList::new(slf.py(), keys)?;
        list.call_method0("__iter__")
    }
    /// The keys, in order.
    fn keys(&self) -> Vec<String> {
        self.map.keys().map(|k| key_text(*k)).collect()
    }
    /// Sets (or replaces) the value of `key`.
    fn insert(&mut self, key: &Bound<'_, PyAny>, value: &Bound<'_, PyAny>) -> PyResult<()> {
        self.__setitem__(key, value)
    }
    /// A dict `{key: value}`.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        let d = pyo3::types::PyDict::new(py);
        for (k, v) in &self.map {
            d.set_item(key_text(*k), value_to_py(py, v)?)?;
        }
        Ok(d)
    }
    /// The variables of one kind as arrays: `(indices, data)` with the
    /// key indices (uint64) and one row per variable: `pose2`:
    /// `[x, y, theta]`; `pose3`: `[x, y, z, qx, qy, qz, qw]`; `point2`:
    /// `[x, y]`; `point3`: `[x, y, z]`.
    fn array<'py>(&self, py: Python<'py>, kind: &str) -> PyResult<IdsAndRows<'py>> {
        let width = match kind {
            "pose2" => 3,
            "pose3" => 7,
            "point2" => 2,
            "point3" => 3,
            other => {
                return Err(PyValueError::new_err(format!(
                    "kind {other:?}: expected pose2, pose3, point2 or point3"
                )));
            }
        };
        let (ids, rows): (Vec<u64>, Vec<Vec<f64>>) = self
            .map
            .iter()
            .filter(|(_, v)| kind_name(v) == kind)
            .map(|(k, v)| {
                let index = match k {
                    VarId::Pose(i) | VarId::Landmark(i) => *i,
                };
                (index, value_row(v))
            })
            .unzip();
        Ok((
            PyArray1::from_vec(py, ids),
            rows_to_matrix(py, &rows, width),
        ))
    }
    fn __repr__(&self) -> String {
        format!("Values({} variables)", self.map.len())
    }
}

//! `Graph`: a pose graph (`diptych_core::PoseGraph`: initial values,
//! built-in factors, ground truth, fixed variables) plus the factors a
//! pose-graph file cannot hold (custom Python factors, built-in factors
//! with their own robust kernel); and the dataset readers and writers.

use crate::arrays::rows_to_matrix;
use crate::custom::{CustomFactor, RaisedSlot, value_dim};
use crate::errors;
use crate::factor::{Factor, describe, kind_to_dict};
use crate::values::{PyValues, extract_key, key_text, value_from_py};
use diptych_core::{Factor as CoreFactor, PoseGraph, Value, VarId};
use diptych_datasets::format::{Format, ReadOptions, Se3InfoConvention};
use diptych_datasets::source::{Dataset, SourceOptions, open};
use diptych_smoother::{Problem, RobustKernel};
use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray1};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

/// A factor of a graph beyond its pose-graph measurements.
pub enum Extra {
    /// A built-in factor with its own robust kernel.
    Kernel(Box<Factor>),
    /// A Python factor.
    Custom(Py<CustomFactor>),
}

/// A factor graph: variables with initial values, built-in factors (the
/// measurements a pose-graph file holds), optional ground truth, fixed
/// variables, and custom Python factors.
///
/// Factor indices (as in error messages and `factors()`): the plain
/// built-in factors first, in the order read or added, then the factors
/// with their own kernel and the custom ones, in the order added.
#[pyclass(module = "diptych")]
pub struct Graph {
    pub graph: PoseGraph,
    pub extra: Vec<Extra>,
    /// The name it was loaded by, or `graph`.
    pub name: String,
}

impl Graph {
    pub fn from_pose_graph(graph: PoseGraph, name: String) -> Self {
        Self {
            graph,
            extra: Vec::new(),
            name,
        }
    }

    /// The tangent dimension of each of `keys` in `values`.
    pub fn dims(
        values: &std::collections::BTreeMap<VarId, Value>,
        keys: &[VarId],
    ) -> PyResult<Vec<usize>> {
        keys.iter()
            .map(|k| {
                values.get(k).map(value_dim).ok_or_else(|| {
                    errors::SolverError::new_err(format!(
                        "a custom factor is on {}, which has no value",
                        key_text(*k)
                    ))
                })
            })
            .collect()
    }

    /// The smoother's problem: the pose graph's factors (under `kernel`,
    /// unless a factor has its own), then the extra ones, at the graph's
    /// initial values. Python exceptions of custom factors go to `raised`.
    pub fn problem(
        &self,
        py: Python<'_>,
        kernel: Option<RobustKernel>,
        raised: &RaisedSlot,
    ) -> PyResult<Problem> {
        let mut problem =
            Problem::from_graph_with_kernel(&self.graph, kernel).map_err(errors::solver)?;
        for extra in &self.extra {
            let factor = match extra {
                Extra::Kernel(f) => f.graph_factor()?,
                Extra::Custom(c) => {
                    let c = c.get();
                    c.graph_factor(py, &Self::dims(&self.graph.values, c.var_ids())?, raised)?
                }
            };
            problem
                .add_factor(factor)
                .map_err(|e| raised.take().unwrap_or_else(|| errors::solver(e)))?;
        }
        Ok(problem)
    }
}

fn options(lenient: bool, repair_information: bool, g2o_faithful: bool) -> ReadOptions {
    ReadOptions {
        se3_information: if g2o_faithful {
            Se3InfoConvention::G2oFaithful
        } else {
            Se3InfoConvention::Gtsam
        },
        lenient,
        repair_information,
    }
}

fn format_of(name: Option<&str>) -> PyResult<Option<Format>> {
    name.map(Format::from_name)
        .transpose()
        .map_err(errors::dataset)
}

/// Emits each reader warning as a Python `UserWarning`.
fn warn(py: Python<'_>, warnings: &[diptych_datasets::Warning]) -> PyResult<()> {
    let module = py.import("warnings")?;
    for w in warnings {
        module.call_method1("warn", (w.to_string(),))?;
    }
    Ok(())
}

#[pymethods]
impl Graph {
    /// An empty graph.
    #[new]
    fn new() -> Self {
        Self::from_pose_graph(PoseGraph::default(), "graph".to_string())
    }
    /// The name it was loaded by.
    #[getter]
    fn name(&self) -> String {
        self.name.clone()
    }
    /// The initial values (a copy).
    #[getter]
    fn values(&self) -> PyValues {
        PyValues::from_map(self.graph.values.clone())
    }
    #[setter]
    fn set_values(&mut self, values: &PyValues) {
        self.graph.values = values.map.clone();
    }
    /// The ground truth where the dataset has it, else None.
    #[getter]
    fn ground_truth(&self) -> Option<PyValues> {
        self.graph.ground_truth.clone().map(PyValues::from_map)
    }
    /// The keys held fixed at their initial value (g2o `FIX`).
    #[getter]
    fn fixed(&self) -> Vec<String> {
        self.graph.fixed.iter().map(|k| key_text(*k)).collect()
    }
    /// Holds `key` fixed at its initial value.
    fn fix(&mut self, key: &Bound<'_, PyAny>) -> PyResult<()> {
        self.graph.fixed.insert(extract_key(key)?);
        Ok(())
    }
    /// Sets the initial value of `key` (`Pose2`, `Pose3`, or a point).
    fn insert(&mut self, key: &Bound<'_, PyAny>, value: &Bound<'_, PyAny>) -> PyResult<()> {
        self.graph
            .values
            .insert(extract_key(key)?, value_from_py(value)?);
        Ok(())
    }
    /// Adds a `Factor` or a `CustomFactor`; returns its index.
    fn add(&mut self, factor: &Bound<'_, PyAny>) -> PyResult<usize> {
        if let Ok(f) = factor.cast::<Factor>() {
            let f = f.get();
            if f.kernel.is_some() {
                self.extra.push(Extra::Kernel(Box::new(f.clone())));
                return Ok(self.graph.factors.len() + self.extra.len() - 1);
            }
            self.graph.factors.push(CoreFactor {
                kind: f.kind,
                line: None,
            });
            return Ok(self.graph.factors.len() - 1);
        }
        if let Ok(c) = factor.cast::<CustomFactor>() {
            self.extra.push(Extra::Custom(c.clone().unbind()));
            return Ok(self.graph.factors.len() + self.extra.len() - 1);
        }
        Err(PyTypeError::new_err(
            "Graph.add takes a Factor or a CustomFactor",
        ))
    }
    /// Number of variables.
    fn num_variables(&self) -> usize {
        self.graph.values.len()
    }
    /// Number of factors (built-in and custom).
    fn num_factors(&self) -> usize {
        self.graph.factors.len() + self.extra.len()
    }
    /// Every factor as a plain dict: `kind`, `keys`, and for built-in
    /// factors `measurement`, `information` and the source `line` (or None);
    /// custom factors have kind `custom`.
    fn factors<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let mut out = Vec::new();
        for f in &self.graph.factors {
            let d = kind_to_dict(py, &f.kind)?;
            d.set_item("line", f.line)?;
            d.set_item("kernel", None::<String>)?;
            out.push(d);
        }
        for extra in &self.extra {
            let d = match extra {
                Extra::Kernel(f) => {
                    let d = kind_to_dict(py, &f.kind)?;
                    d.set_item("line", None::<usize>)?;
                    d.set_item("kernel", f.kernel.as_ref().map(crate::factor::kernel_text))?;
                    d
                }
                Extra::Custom(c) => {
                    let d = PyDict::new(py);
                    d.set_item("kind", "custom")?;
                    d.set_item(
                        "keys",
                        c.get()
                            .var_ids()
                            .iter()
                            .map(|k| key_text(*k))
                            .collect::<Vec<_>>(),
                    )?;
                    d
                }
            };
            out.push(d);
        }
        Ok(out)
    }
    /// The built-in factors of one kind (`between2`, `between3`, `prior2`,
    /// `prior3`, `position2`, `position3`, `range_bearing2`) as arrays, in
    /// graph order: `keys` (n x k, the key indices, uint64), `measurement`
    /// (n x m: `[x, y, theta]`, `[x, y, z, qx, qy, qz, qw]`, the point, or
    /// `[range, bearing]`), `information` (n x d x d), `index` (the
    /// factors' indices in the graph).
    fn factor_arrays<'py>(&self, py: Python<'py>, kind: &str) -> PyResult<Bound<'py, PyDict>> {
        let (width, keys_per, dim) = match kind {
            "between2" => (3, 2, 3),
            "between3" => (7, 2, 6),
            "prior2" => (3, 1, 3),
            "prior3" => (7, 1, 6),
            "position2" => (2, 2, 2),
            "position3" => (3, 2, 3),
            "range_bearing2" => (2, 2, 2),
            other => {
                return Err(PyValueError::new_err(format!(
                    "unknown factor kind {other:?}"
                )));
            }
        };
        let mut keys = Vec::new();
        let mut rows = Vec::new();
        let mut infos = Vec::new();
        let mut index = Vec::new();
        for (i, f) in self.graph.factors.iter().enumerate() {
            let (name, vars, z, information) = describe(&f.kind);
            if name != kind {
                continue;
            }
            keys.push(
                vars.iter()
                    .map(|v| match v {
                        VarId::Pose(i) | VarId::Landmark(i) => *i,
                    })
                    .collect::<Vec<_>>(),
            );
            rows.push(match z {
                Value::Pose2(p) => vec![p.x(), p.y(), p.theta()],
                Value::Pose3(p) => crate::geometry::pose3_row(&p),
                Value::Point2(p) => p.as_slice().to_vec(),
                Value::Point3(p) => p.as_slice().to_vec(),
            });
            infos.push(information);
            index.push(i as u64);
        }
        let n = rows.len();
        let d = PyDict::new(py);
        d.set_item(
            "keys",
            Array2::from_shape_fn((n, keys_per), |(i, j)| keys[i][j]).into_pyarray(py),
        )?;
        d.set_item("measurement", rows_to_matrix(py, &rows, width))?;
        d.set_item(
            "information",
            Array3::from_shape_fn((n, dim, dim), |(i, r, c)| infos[i][(r, c)]).into_pyarray(py),
        )?;
        d.set_item("index", PyArray1::from_vec(py, index))?;
        Ok(d)
    }
    /// The cost `0.5 sum r^T Omega r` at `values` (default: the initial values).
    #[pyo3(signature = (values=None))]
    fn cost(&self, py: Python<'_>, values: Option<&PyValues>) -> PyResult<f64> {
        let raised = RaisedSlot::default();
        let problem = self.problem(py, None, &raised)?;
        let result = match values {
            Some(v) => problem.cost_at(&v.to_smoother()),
            None => problem.cost(),
        };
        result.map_err(|e| raised.take().unwrap_or_else(|| errors::solver(e)))
    }
    fn __repr__(&self) -> String {
        format!(
            "Graph({:?}: {} variables, {} factors)",
            self.name,
            self.num_variables(),
            self.num_factors()
        )
    }
}

/// Loads a pose graph by name: an embedded dataset (`"m3500"`), a file
/// (format detected from the content unless `format` names it), or a
/// stream dataset (a directory, an embedded stream, `"sim:loop"`), whose
/// factors the batch smoother would use (known associations). Reader
/// warnings become Python warnings.
#[pyfunction]
#[pyo3(signature = (name, *, format=None, lenient=false, repair_information=false, g2o_faithful=false, seed=1, robot=1))]
#[allow(clippy::too_many_arguments)]
pub fn load(
    py: Python<'_>,
    name: &str,
    format: Option<String>,
    lenient: bool,
    repair_information: bool,
    g2o_faithful: bool,
    seed: u64,
    robot: u32,
) -> PyResult<Graph> {
    let source = SourceOptions {
        format,
        robot,
        read: options(lenient, repair_information, g2o_faithful),
        seed,
        ..SourceOptions::default()
    };
    let loaded = py.detach(|| open(name, &source)).map_err(errors::dataset)?;
    if let Dataset::Graph { warnings, .. } = &loaded.dataset {
        warn(py, warnings)?;
    }
    let graph = py.detach(|| loaded.to_graph()).map_err(errors::dataset)?;
    Ok(Graph::from_pose_graph(graph, loaded.name))
}

/// Reads a pose-graph file (g2o, TORO, iSAM, iSAM with covariances, TUM);
/// `format` (`g2o`, `toro`, `isam`, `isam-cov`, `tum`) overrides detection.
#[pyfunction]
#[pyo3(signature = (path, format=None, *, lenient=false, repair_information=false, g2o_faithful=false))]
pub fn read_graph(
    py: Python<'_>,
    path: PathBuf,
    format: Option<&str>,
    lenient: bool,
    repair_information: bool,
    g2o_faithful: bool,
) -> PyResult<Graph> {
    let format = format_of(format)?;
    let read = options(lenient, repair_information, g2o_faithful);
    let (graph, warnings) = py
        .detach(|| diptych_datasets::read_graph(&path, format, &read))
        .map_err(errors::dataset)?;
    warn(py, &warnings)?;
    Ok(Graph::from_pose_graph(graph, path.display().to_string()))
}

/// Reads a pose graph from text; `name` is the file name errors give.
#[pyfunction]
#[pyo3(signature = (text, format=None, *, name="<string>", lenient=false, repair_information=false, g2o_faithful=false))]
pub fn read_graph_str(
    py: Python<'_>,
    text: &str,
    format: Option<&str>,
    name: &str,
    lenient: bool,
    repair_information: bool,
    g2o_faithful: bool,
) -> PyResult<Graph> {
    let format = format_of(format)?;
    let read = options(lenient, repair_information, g2o_faithful);
    let (graph, warnings) =
        diptych_datasets::read_graph_str(text, name, format, &read).map_err(errors::dataset)?;
    warn(py, &warnings)?;
    Ok(Graph::from_pose_graph(graph, name.to_string()))
}

/// Writes a graph's values and built-in factors to `path` (g2o, TORO or
/// TUM; from the extension unless `format` names it; g2o by default),
/// whole or not at all. A graph with custom factors or per-factor kernels
/// cannot be written: the formats have no place for them.
#[pyfunction]
#[pyo3(signature = (graph, path, format=None))]
pub fn write_graph(
    py: Python<'_>,
    graph: &Graph,
    path: PathBuf,
    format: Option<&str>,
) -> PyResult<()> {
    if !graph.extra.is_empty() {
        return Err(errors::DatasetError::new_err(format!(
            "{}: {} factor(s) (custom, or with their own kernel) have no place in a pose-graph file",
            path.display(),
            graph.extra.len()
        )));
    }
    let format = format_of(format)?
        .or_else(|| Format::from_extension(&path))
        .unwrap_or(Format::G2o);
    py.detach(|| diptych_datasets::write_graph(&path, &graph.graph, format))
        .map_err(errors::dataset)
}

/// The embedded datasets: a list of dicts `name`, `kind` (`graph`,
/// `stream` or `laser log`), `description`.
#[pyfunction]
pub fn embedded_names(py: Python<'_>) -> PyResult<Vec<Bound<'_, PyDict>>> {
    diptych_datasets::embedded::list()
        .iter()
        .map(|info| {
            let d = PyDict::new(py);
            d.set_item("name", info.name)?;
            d.set_item(
                "kind",
                match info.kind {
                    diptych_datasets::embedded::EmbeddedKind::Graph => "graph",
                    diptych_datasets::embedded::EmbeddedKind::Stream => "stream",
                    diptych_datasets::embedded::EmbeddedKind::LaserLog => "laser log",
                },
            )?;
            d.set_item("description", info.description)?;
            Ok(d)
        })
        .collect()
}

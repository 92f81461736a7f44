//! Streams (controls and observations step by step, with ground truth),
//! the simulator, and the side-by-side comparison runner. Streams cross
//! into Python as plain dicts through their JSON form (the one
//! `diptych simulate -o` writes), so Python sees exactly the stream file's
//! fields.

use crate::errors;
use diptych_core::Stream;
use diptych_datasets::simulator::{SimConfig, SimWorld, simulate as run_simulator};
use diptych_datasets::source::{SourceOptions, open};
use diptych_datasets::stream_io::{stream_from_json, stream_to_json};
use diptych_eval::runner::{CompareConfig, Progress};
use diptych_eval::source::StreamSource;
use diptych_eval::{EstimatorKind, compare as run_compare};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::{Path, PathBuf};

/// `json.loads(text)`.
pub fn json_loads<'py>(py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (text,))
}

/// `json.dumps(obj)`.
fn json_dumps(obj: &Bound<'_, PyAny>) -> PyResult<String> {
    obj.py()
        .import("json")?
        .call_method1("dumps", (obj,))?
        .extract()
}

/// A step stream: pose 0 (`initial_pose`), then steps each applying its
/// controls and making observations from the resulting pose. Steps and
/// ground truth are plain dicts in the stream file's JSON layout.
#[pyclass(name = "Stream", module = "diptych", frozen)]
pub struct PyStream {
    pub stream: Stream,
    /// The name it was loaded by (`sim:loop`, an embedded name, a path).
    pub source: String,
}

#[pymethods]
impl PyStream {
    /// The dataset's short name.
    #[getter]
    fn name(&self) -> String {
        self.stream.name.clone()
    }
    /// What it was loaded by.
    #[getter]
    fn source(&self) -> String {
        self.source.clone()
    }
    fn __len__(&self) -> usize {
        self.stream.steps.len()
    }
    /// Step `index` (0-based: the step that produces pose `index + 1`) as a
    /// dict: `time`, `controls`, `observations`, `looked`.
    fn step<'py>(&self, py: Python<'py>, index: usize) -> PyResult<Bound<'py, PyAny>> {
        let step = self.stream.steps.get(index).ok_or_else(|| {
            pyo3::exceptions::PyIndexError::new_err(format!(
                "step {index} of a stream of {} steps",
                self.stream.steps.len()
            ))
        })?;
        let text = serde_json::to_string(step).map_err(errors::estimator)?;
        json_loads(py, &text)
    }
    /// Pose 0 as a `Pose2`.
    #[getter]
    fn initial_pose(&self) -> crate::geometry::Pose2 {
        crate::geometry::Pose2(self.stream.initial_pose)
    }
    /// The ground truth as a dict (`poses`, `landmarks`, `positions`,
    /// `associations`), or None.
    fn truth<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        match &self.stream.truth {
            Some(t) => {
                let text = serde_json::to_string(t).map_err(errors::estimator)?;
                Ok(Some(json_loads(py, &text)?))
            }
            None => Ok(None),
        }
    }
    /// The whole stream in diptych's stream JSON.
    fn to_json(&self) -> PyResult<String> {
        stream_to_json(&self.stream).map_err(errors::dataset)
    }
    /// The whole stream as a dict (the JSON parsed).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json_loads(py, &self.to_json()?)
    }
    /// A stream from diptych's stream JSON (checked as a file would be).
    #[staticmethod]
    #[pyo3(signature = (text, name="<string>"))]
    fn from_json(text: &str, name: &str) -> PyResult<Self> {
        let stream = stream_from_json(text, Path::new(name)).map_err(errors::dataset)?;
        Ok(Self {
            stream,
            source: name.to_string(),
        })
    }
    /// Writes the stream's JSON to `path`, whole or not at all.
    fn write(&self, path: PathBuf) -> PyResult<()> {
        diptych_datasets::stream_io::write_stream(&path, &self.stream).map_err(errors::dataset)
    }
    /// The batch smoother's graph of the stream (known associations).
    fn to_graph(&self) -> PyResult<crate::graph::Graph> {
        let graph = diptych_core::stream_graph::stream_to_pose_graph(&self.stream)
            .map_err(|e| errors::dataset(e.into()))?;
        Ok(crate::graph::Graph::from_pose_graph(
            graph,
            self.source.clone(),
        ))
    }
    fn __repr__(&self) -> String {
        format!(
            "Stream({:?}: {} steps)",
            self.stream.name,
            self.stream.steps.len()
        )
    }
}

/// Loads a stream: an embedded stream (`"victoria-park-raw"`,
/// `"mrclam7-r1"`), a simulated world (`"sim:loop"`, with `seed` and
/// `noise_scale`), a stream JSON file, or a directory in the raw Victoria
/// Park or MRCLAM layout (`robot` for MRCLAM); `steps` keeps the first
/// steps only.
#[pyfunction]
#[pyo3(signature = (name, *, seed=1, noise_scale=1.0, steps=None, robot=1, format=None))]
pub fn load_stream(
    py: Python<'_>,
    name: &str,
    seed: u64,
    noise_scale: f64,
    steps: Option<usize>,
    robot: u32,
    format: Option<String>,
) -> PyResult<PyStream> {
    let options = SourceOptions {
        format,
        robot,
        seed,
        noise_scale,
        steps,
        ..SourceOptions::default()
    };
    let loaded = py
        .detach(|| open(name, &options))
        .map_err(errors::dataset)?;
    let source = loaded.name.clone();
    let stream = loaded.into_stream().map_err(errors::dataset)?;
    Ok(PyStream { stream, source })
}

/// Simulates a world (`loop`, `figure8`, `manhattan`) with the simulator's
/// defaults (a 1 m/s robot at 2 Hz, a 12 m, +-70 degree range-bearing
/// sensor) and `seed`; `noise_scale` multiplies the motion noise applied,
/// `measurement_noise_scale` the measurement noise; `clutter_rate` is the
/// mean number of false detections per look (default 0.2: the simulator's),
/// `detection_probability` that of detecting a landmark in view. Clutter
/// has no landmark id, so a stream with clutter needs an association other
/// than `known` in a `Filter` (the comparison runner drops it under
/// `known`).
#[pyfunction]
#[pyo3(signature = (world="loop", *, seed=1, noise_scale=1.0, measurement_noise_scale=None, clutter_rate=None, detection_probability=None))]
pub fn simulate(
    py: Python<'_>,
    world: &str,
    seed: u64,
    noise_scale: f64,
    measurement_noise_scale: Option<f64>,
    clutter_rate: Option<f64>,
    detection_probability: Option<f64>,
) -> PyResult<PyStream> {
    let world_config = SimWorld::from_name(world)
        .ok_or_else(|| PyValueError::new_err(format!("no simulated world {world:?}")))?;
    let defaults = SimConfig::default();
    let config = SimConfig {
        seed,
        noise_scale,
        world: world_config,
        measurement_noise_scale: measurement_noise_scale
            .unwrap_or(defaults.measurement_noise_scale),
        clutter_rate: clutter_rate.unwrap_or(defaults.clutter_rate),
        detection_probability: detection_probability.unwrap_or(defaults.detection_probability),
        ..defaults
    };
    let stream = py
        .detach(|| run_simulator(&config))
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(PyStream {
        stream,
        source: format!("sim:{world}"),
    })
}

/// The side-by-side comparison (`diptych compare`): `estimators` (names:
/// `batch`, `isam2`, `fastslam1`, `fastslam2`, `ekf`; default all) on the
/// same steps of `source` (a `Stream`, or a name: `sim:<world>` is
/// re-simulated for each run, seeds `seed + run`), over `runs` Monte Carlo
/// runs. `config` overrides any other field of the runner's configuration
/// (as in its JSON: `association`, `rpe_delta`, `map_gate`, ...).
/// `report_dir` also writes the report (metrics JSON and CSV, TUM files).
/// Returns a dict: `metrics` (the report's `metrics.json`), `csv` and
/// `table` (the printed summary).
#[pyfunction]
#[pyo3(signature = (source, estimators=None, *, runs=1, seed=1, particles=100, noise_scale=1.0, config=None, report_dir=None))]
#[allow(clippy::too_many_arguments)]
pub fn compare<'py>(
    py: Python<'py>,
    source: &Bound<'py, PyAny>,
    estimators: Option<Vec<String>>,
    runs: usize,
    seed: u64,
    particles: usize,
    noise_scale: f64,
    config: Option<&Bound<'py, PyDict>>,
    report_dir: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    let source = if let Ok(s) = source.cast::<PyStream>() {
        StreamSource::Recorded(s.get().stream.clone())
    } else {
        let name: String = source
            .extract()
            .map_err(|_| PyValueError::new_err("source is a Stream or a dataset name"))?;
        match StreamSource::from_name(&name) {
            Some(s) => s.map_err(errors::estimator)?,
            None => {
                StreamSource::Recorded(load_stream(py, &name, seed, 1.0, None, 1, None)?.stream)
            }
        }
    };
    let estimators = match estimators {
        Some(names) => names
            .iter()
            .map(|n| {
                n.parse::<EstimatorKind>()
                    .map_err(|e| PyValueError::new_err(e.to_string()))
            })
            .collect::<PyResult<Vec<_>>>()?,
        None => EstimatorKind::ALL.to_vec(),
    };
    let mut full = CompareConfig {
        estimators,
        runs,
        seed,
        particles,
        noise_scale,
        ..CompareConfig::default()
    };
    if let Some(overrides) = config {
        let mut value = serde_json::to_value(&full).map_err(errors::estimator)?;
        let patch: serde_json::Value =
            serde_json::from_str(&json_dumps(overrides.as_any())?).map_err(errors::estimator)?;
        if let (Some(base), Some(patch)) = (value.as_object_mut(), patch.as_object()) {
            for (k, v) in patch {
                if !base.contains_key(k) {
                    return Err(PyValueError::new_err(format!(
                        "config: no field {k:?} (fields: {})",
                        base.keys().cloned().collect::<Vec<_>>().join(", ")
                    )));
                }
                base.insert(k.clone(), v.clone());
            }
        }
        full = serde_json::from_value(value)
            .map_err(|e| PyValueError::new_err(format!("config: {e}")))?;
    }
    let result = py
        .detach(|| run_compare(&source, &full, report_dir.as_deref(), &Progress::Quiet))
        .map_err(errors::estimator)?;
    let d = PyDict::new(py);
    d.set_item(
        "metrics",
        json_loads(py, &result.to_json().map_err(errors::estimator)?)?,
    )?;
    d.set_item("csv", result.to_csv())?;
    d.set_item("table", result.summary_table())?;
    Ok(d)
}

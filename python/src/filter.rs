//! `Filter`: an online estimator (FastSLAM 1.0 or 2.0, EKF-SLAM, iSAM2's
//! online estimator) run over a stream step by step or all at once, with
//! the GIL released; its estimate as arrays.

use crate::arrays::{rows_to_matrix, to_matrix};
use crate::errors;
use crate::stream::PyStream;
use diptych_core::{Association, Rule, Stream};
use diptych_eval::estimators::{EstimatorSettings, online_estimator};
use diptych_eval::{EstimatorKind, TrackedEstimator};
use numpy::PyArray1;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::Mutex;

/// An online estimator over a `Stream`: `Filter(kind, stream, particles=100,
/// seed=1, association="known")`, `kind` one of `fastslam1`, `fastslam2`,
/// `ekf`, `isam2`; `association` `known`, `ml` (maximum likelihood) or `mc`
/// (Monte Carlo, particle filters only), with the default gates.
/// `step()` feeds the next step, `run()` the rest; `estimate()` gives the
/// current belief.
#[pyclass(module = "diptych")]
pub struct Filter {
    estimator: Mutex<Box<dyn TrackedEstimator>>,
    stream: Stream,
    next: usize,
}

impl Filter {
    fn advance(&mut self, py: Python<'_>, count: usize) -> PyResult<usize> {
        let end = (self.next + count).min(self.stream.steps.len());
        let steps = &self.stream.steps[self.next..end];
        let estimator = self
            .estimator
            .get_mut()
            .map_err(|_| PyRuntimeError::new_err("the estimator failed in an earlier call"))?;
        py.detach(|| steps.iter().try_for_each(|s| estimator.step(s)))
            .map_err(errors::estimator)?;
        self.next = end;
        Ok(end)
    }
}

#[pymethods]
impl Filter {
    #[new]
    #[pyo3(signature = (kind, stream, *, particles=100, seed=1, association="known"))]
    fn new(
        kind: &str,
        stream: &PyStream,
        particles: usize,
        seed: u64,
        association: &str,
    ) -> PyResult<Self> {
        let kind: EstimatorKind = kind
            .parse()
            .map_err(|e: diptych_eval::EvalError| PyValueError::new_err(e.to_string()))?;
        let rule: Rule = association
            .parse()
            .map_err(|e: diptych_core::AssociationError| PyValueError::new_err(e.to_string()))?;
        let settings = EstimatorSettings {
            particles,
            association: Association {
                rule,
                ..Association::default()
            },
            seed,
        };
        let estimator = online_estimator(kind, &settings, &stream.stream)
            .map_err(errors::estimator)?
            .ok_or_else(|| {
                PyValueError::new_err("batch is not an online estimator; use optimize()")
            })?;
        Ok(Self {
            estimator: Mutex::new(estimator),
            stream: stream.stream.clone(),
            next: 0,
        })
    }
    /// Feeds the next `count` steps (default 1); returns the number of
    /// steps fed so far.
    #[pyo3(signature = (count=1))]
    fn step(&mut self, py: Python<'_>, count: usize) -> PyResult<usize> {
        self.advance(py, count)
    }
    /// Feeds every remaining step; returns the number of steps fed.
    fn run(&mut self, py: Python<'_>) -> PyResult<usize> {
        self.advance(py, usize::MAX - self.next)
    }
    /// Steps fed so far.
    #[getter]
    fn steps_done(&self) -> usize {
        self.next
    }
    /// The current belief as a dict: `trajectory` (n x 3 `[x, y, theta]`,
    /// pose 0 first), `landmark_ids` (uint64) and `landmarks` (m x 2),
    /// `pose_covariance` (3x3 over `[x, y, theta]` or None),
    /// `landmark_covariances` (m x 2 x 2 or None), `particle_weights` and
    /// `particle_poses` (k x 3) or None.
    fn estimate<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let mut guard = self
            .estimator
            .lock()
            .map_err(|_| PyRuntimeError::new_err("the estimator failed in an earlier call"))?;
        // A `&mut` borrow is `Send` for a `Send` estimator (a shared one
        // would need `Sync`).
        let estimator: &mut Box<dyn TrackedEstimator> = &mut guard;
        let e = py.detach(move || estimator.estimate());
        let d = PyDict::new(py);
        let rows: Vec<Vec<f64>> = e
            .trajectory
            .iter()
            .map(|p| vec![p.x(), p.y(), p.theta()])
            .collect();
        d.set_item("trajectory", rows_to_matrix(py, &rows, 3))?;
        d.set_item(
            "landmark_ids",
            PyArray1::from_vec(py, e.landmarks.iter().map(|(id, _)| *id).collect()),
        )?;
        let points: Vec<Vec<f64>> = e.landmarks.iter().map(|(_, p)| vec![p.x, p.y]).collect();
        d.set_item("landmarks", rows_to_matrix(py, &points, 2))?;
        d.set_item(
            "pose_covariance",
            e.pose_covariance.map(|p| to_matrix(py, &p)),
        )?;
        let landmark_covariances = e.landmark_covariances.map(|covs| {
            numpy::ndarray::Array3::from_shape_fn((covs.len(), 2, 2), |(k, i, j)| covs[k][(i, j)])
        });
        d.set_item(
            "landmark_covariances",
            landmark_covariances.map(|a| numpy::IntoPyArray::into_pyarray(a, py)),
        )?;
        match e.particles {
            Some(particles) => {
                d.set_item(
                    "particle_weights",
                    PyArray1::from_vec(py, particles.iter().map(|p| p.weight).collect()),
                )?;
                let poses: Vec<Vec<f64>> = particles
                    .iter()
                    .map(|p| vec![p.pose.x(), p.pose.y(), p.pose.theta()])
                    .collect();
                d.set_item("particle_poses", rows_to_matrix(py, &poses, 3))?;
            }
            None => {
                d.set_item("particle_weights", None::<usize>)?;
                d.set_item("particle_poses", None::<usize>)?;
            }
        }
        Ok(d)
    }
}

//! The evaluator's metrics on numpy arrays, results as plain dicts:
//! absolute trajectory error after alignment, relative pose error, map
//! error after a gated optimal assignment, NEES.

use crate::arrays::{matrix, to_matrix, to_vector, vector};
use crate::errors;
use crate::geometry::{Pose2, Pose3};
use diptych_eval::rpe::{Rpe, RpeDelta, rpe_se2, rpe_se3};
use diptych_eval::{AlignmentMode, Ate, MapScore, ate_positions, map_error as eval_map_error};
use diptych_geometry::{Se2, Se3, So3};
use nalgebra::{DMatrix, SMatrix, SVector};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::collections::BTreeMap;

fn mode(align: &str) -> PyResult<AlignmentMode> {
    Ok(match align {
        "none" => AlignmentMode::None,
        "rigid" => AlignmentMode::Rigid,
        "similarity" => AlignmentMode::RigidWithScale,
        other => {
            return Err(PyValueError::new_err(format!(
                "align {other:?}: expected rigid, similarity or none"
            )));
        }
    })
}

fn points<const D: usize>(m: &DMatrix<f64>) -> Vec<SVector<f64, D>> {
    (0..m.nrows())
        .map(|i| SVector::<f64, D>::from_fn(|j, _| m[(i, j)]))
        .collect()
}

fn ate_dict<'py, const D: usize>(py: Python<'py>, ate: &Ate<D>) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("rmse", ate.rmse)?;
    d.set_item("mean", ate.mean)?;
    d.set_item("median", ate.median)?;
    d.set_item("max", ate.max)?;
    d.set_item("errors", to_vector(py, &ate.errors))?;
    d.set_item("rotation", to_matrix(py, &ate.alignment.rotation))?;
    d.set_item(
        "translation",
        to_vector(py, ate.alignment.translation.as_slice()),
    )?;
    d.set_item("scale", ate.alignment.scale)?;
    Ok(d)
}

/// Absolute trajectory error of paired positions (`n x 2` or `n x 3`
/// arrays, row `k` of each the same instant) after aligning the estimate
/// onto the truth (`align`: `rigid`, `similarity` or `none`). Returns
/// `rmse`, `mean`, `median`, `max` (metres), the per-pose `errors` and the
/// alignment `rotation`, `translation`, `scale` (`p_true ~ s R p_est + t`).
#[pyfunction]
#[pyo3(signature = (estimated, truth, align="rigid"))]
pub fn ate<'py>(
    py: Python<'py>,
    estimated: &Bound<'py, PyAny>,
    truth: &Bound<'py, PyAny>,
    align: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let e = matrix(estimated, None, None, "ate: estimated")?;
    let t = matrix(truth, None, Some(e.ncols()), "ate: truth")?;
    let mode = mode(align)?;
    match e.ncols() {
        2 => ate_dict(
            py,
            &ate_positions(&points::<2>(&e), &points::<2>(&t), mode).map_err(errors::estimator)?,
        ),
        3 => ate_dict(
            py,
            &ate_positions(&points::<3>(&e), &points::<3>(&t), mode).map_err(errors::estimator)?,
        ),
        n => Err(PyValueError::new_err(format!(
            "ate: positions have 2 or 3 columns, not {n}"
        ))),
    }
}

fn pose2s(m: &DMatrix<f64>) -> Vec<Se2> {
    (0..m.nrows())
        .map(|i| Se2::new(m[(i, 0)], m[(i, 1)], m[(i, 2)]))
        .collect()
}

fn pose3s(m: &DMatrix<f64>) -> PyResult<Vec<Se3>> {
    (0..m.nrows())
        .map(|i| {
            let rotation = So3::from_xyzw(m[(i, 3)], m[(i, 4)], m[(i, 5)], m[(i, 6)])
                .ok_or_else(|| PyValueError::new_err(format!("row {i}: a zero quaternion")))?;
            Ok(Se3::from_parts(
                rotation,
                nalgebra::Vector3::new(m[(i, 0)], m[(i, 1)], m[(i, 2)]),
            ))
        })
        .collect()
}

/// Relative pose error of paired trajectories: `n x 3` arrays of
/// `[x, y, theta]` or `n x 7` of `[x, y, z, qx, qy, qz, qw]`, over pose
/// pairs `delta` frames apart, or, with `distance`, pairs at least that
/// many metres apart along the true path. Returns `translation_rmse` (m),
/// `rotation_rmse` (rad) and the per-pair errors.
#[pyfunction]
#[pyo3(signature = (estimated, truth, delta=10, distance=None))]
pub fn rpe<'py>(
    py: Python<'py>,
    estimated: &Bound<'py, PyAny>,
    truth: &Bound<'py, PyAny>,
    delta: usize,
    distance: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let e = matrix(estimated, None, None, "rpe: estimated")?;
    let t = matrix(truth, None, Some(e.ncols()), "rpe: truth")?;
    let delta = match distance {
        Some(d) => RpeDelta::Distance(d),
        None => RpeDelta::Frames(delta),
    };
    let result: Rpe = match e.ncols() {
        3 => rpe_se2(&pose2s(&e), &pose2s(&t), delta),
        7 => rpe_se3(&pose3s(&e)?, &pose3s(&t)?, delta),
        n => {
            return Err(PyValueError::new_err(format!(
                "rpe: poses have 3 ([x, y, theta]) or 7 columns, not {n}"
            )));
        }
    }
    .map_err(errors::estimator)?;
    let d = PyDict::new(py);
    d.set_item("translation_rmse", result.translation_rmse)?;
    d.set_item("rotation_rmse", result.rotation_rmse)?;
    d.set_item(
        "translation_errors",
        to_vector(py, &result.translation_errors),
    )?;
    d.set_item("rotation_errors", to_vector(py, &result.rotation_errors))?;
    Ok(d)
}

fn landmark_map<const D: usize>(
    d: &Bound<'_, PyDict>,
    what: &str,
) -> PyResult<Vec<(u64, SVector<f64, D>)>> {
    d.iter()
        .map(|(k, v)| {
            let id: u64 = k.extract()?;
            let p = vector(&v, Some(D), what)?;
            Ok((id, SVector::<f64, D>::from_column_slice(&p)))
        })
        .collect()
}

fn score_dict<'py>(py: Python<'py>, score: &MapScore) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("rmse", score.rmse)?;
    d.set_item("missed", score.missed)?;
    d.set_item("spurious", score.spurious)?;
    d.set_item("gate", score.gate)?;
    let matches = score
        .matches
        .iter()
        .map(|m| {
            let x = PyDict::new(py);
            x.set_item("estimated_id", m.estimated_id)?;
            x.set_item("true_id", m.true_id)?;
            x.set_item("error", m.error)?;
            Ok(x)
        })
        .collect::<PyResult<Vec<_>>>()?;
    d.set_item("matches", matches)?;
    Ok(d)
}

/// Map error: estimated landmarks `{id: position}` assigned one-to-one to
/// the true ones `{id: position}` (2D or 3D) by the Hungarian method, pairs
/// farther than `gate` metres unmatched. Returns `rmse` (None without a
/// match), `missed`, `spurious` and the `matches`.
#[pyfunction]
#[pyo3(signature = (estimated, truth, gate=3.0))]
pub fn map_error<'py>(
    py: Python<'py>,
    estimated: &Bound<'py, PyDict>,
    truth: &Bound<'py, PyDict>,
    gate: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let dim = match truth.values().iter().next() {
        Some(v) => vector(&v, None, "map_error: truth")?.len(),
        None => 2,
    };
    match dim {
        2 => {
            let e = landmark_map::<2>(estimated, "map_error: estimated")?;
            let t: BTreeMap<_, _> = landmark_map::<2>(truth, "map_error: truth")?
                .into_iter()
                .collect();
            score_dict(
                py,
                &eval_map_error(&e, &t, gate, None).map_err(errors::estimator)?,
            )
        }
        3 => {
            let e = landmark_map::<3>(estimated, "map_error: estimated")?;
            let t: BTreeMap<_, _> = landmark_map::<3>(truth, "map_error: truth")?
                .into_iter()
                .collect();
            score_dict(
                py,
                &eval_map_error(&e, &t, gate, None).map_err(errors::estimator)?,
            )
        }
        n => Err(PyValueError::new_err(format!(
            "map_error: landmarks have 2 or 3 coordinates, not {n}"
        ))),
    }
}

/// NEES of a pose estimate against the truth: `e = Log(estimate^-1 truth)`
/// (right tangent at the estimate), `e^T P^-1 e` with `P` the estimate's
/// covariance over the same tangent (3x3 for `Pose2`, 6x6 for `Pose3`).
/// A consistent estimator averages the tangent dimension.
#[pyfunction]
pub fn nees(
    estimate: &Bound<'_, PyAny>,
    covariance: &Bound<'_, PyAny>,
    truth: &Bound<'_, PyAny>,
) -> PyResult<f64> {
    if let (Ok(e), Ok(t)) = (estimate.cast::<Pose2>(), truth.cast::<Pose2>()) {
        let p = matrix(covariance, Some(3), Some(3), "nees: covariance")?;
        let p = SMatrix::<f64, 3, 3>::from_iterator(p.iter().copied());
        return diptych_eval::pose_nees_se2(&e.get().0, &p, &t.get().0).map_err(errors::estimator);
    }
    if let (Ok(e), Ok(t)) = (estimate.cast::<Pose3>(), truth.cast::<Pose3>()) {
        let p = matrix(covariance, Some(6), Some(6), "nees: covariance")?;
        let p = SMatrix::<f64, 6, 6>::from_iterator(p.iter().copied());
        return diptych_eval::pose_nees_se3(&e.get().0, &p, &t.get().0).map_err(errors::estimator);
    }
    Err(PyValueError::new_err(
        "nees: estimate and truth are both Pose2 or both Pose3",
    ))
}

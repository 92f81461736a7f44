//! `gridslam`: grid-based FastSLAM over a laser log (a CARMEN file, a ROS1
//! bag, the embedded `intel` or `sim:<laser world>`), with the GIL
//! released; the best particle's trajectory and map as arrays.

use crate::arrays::rows_to_matrix;
use crate::errors;
use crate::stream::json_loads;
use diptych_datasets::laser_source::{LaserSourceOptions, open_laser};
use diptych_datasets::relations::read_relations_file;
use diptych_eval::{GridSlamRun, run_grid_fastslam};
use diptych_fastslam::{GridFastSlamConfig, Proposal};
use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

fn proposal_of(name: &str) -> PyResult<Proposal> {
    match name {
        "improved" => Ok(Proposal::Improved),
        "scan-odometry" => Ok(Proposal::ScanOdometry),
        "motion" => Ok(Proposal::Motion),
        _ => Err(PyValueError::new_err(format!(
            "unknown proposal {name:?} (improved, scan-odometry, motion)"
        ))),
    }
}

/// Runs grid FastSLAM over the laser log `source` and returns a dict:
/// `trajectory` (n x 3 `[x, y, theta]`, the best particle's pose at every
/// step, pose 0 first), `times` (n, s), `processed_scans`, `resamplings`,
/// `fallbacks`, `time_s` (the steps' wall-clock time), `relations` (the
/// Kümmerle metric as `diptych relations --json` gives it, against
/// `relations` or the embedded log's own, else None) and `map`: the best
/// particle's grid as `log_odds` (rows along y, columns along x), `origin`
/// (`[x, y]` of the corner of its first cell, m) and `resolution` (m).
/// Settings as `diptych gridslam`'s.
#[pyfunction]
#[pyo3(signature = (source, *, proposal="improved", particles=30, seed=1, resolution=0.05,
    linear_update=1.0, angular_update=0.5, relations=None))]
#[allow(clippy::too_many_arguments)]
pub fn gridslam<'py>(
    py: Python<'py>,
    source: &str,
    proposal: &str,
    particles: usize,
    seed: u64,
    resolution: f64,
    linear_update: f64,
    angular_update: f64,
    relations: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    let config = GridFastSlamConfig {
        particles,
        proposal: proposal_of(proposal)?,
        resolution,
        linear_update,
        angular_update,
        seed,
        ..GridFastSlamConfig::default()
    };
    let log = py
        .detach(|| open_laser(source, &LaserSourceOptions::default()))
        .map_err(errors::dataset)?;
    let relations = match relations {
        Some(path) => Some(read_relations_file(&path).map_err(errors::dataset)?),
        None => log.relations.clone(),
    };
    let stream = &log.stream;
    let run = py
        .detach(|| run_grid_fastslam(stream, config, relations.as_deref(), |_, _| {}))
        .map_err(errors::estimator)?;
    let GridSlamRun {
        filter,
        estimate,
        times,
        time_s,
        relations: score,
    } = run;
    let counts = filter.counts();
    let d = PyDict::new(py);
    let rows: Vec<Vec<f64>> = estimate
        .trajectory
        .iter()
        .map(|p| vec![p.x(), p.y(), p.theta()])
        .collect();
    d.set_item("trajectory", rows_to_matrix(py, &rows, 3))?;
    d.set_item("times", PyArray1::from_vec(py, times))?;
    d.set_item("processed_scans", counts.processed_scans)?;
    d.set_item("resamplings", counts.resamplings)?;
    d.set_item("fallbacks", counts.fallbacks)?;
    d.set_item("time_s", time_s)?;
    let score = match score {
        Some(s) => Some(json_loads(
            py,
            &serde_json::to_string(&s).map_err(errors::estimator)?,
        )?),
        None => None,
    };
    d.set_item("relations", score)?;
    let map = PyDict::new(py);
    if let Some(best) = filter.best()
        && let Some(bounds) = best.map.known_box()
    {
        let window = best.map.snapshot(bounds);
        let rows: Vec<Vec<f32>> = window
            .data
            .chunks_exact(bounds.width)
            .map(|r| r.to_vec())
            .collect();
        map.set_item("log_odds", PyArray2::from_vec2(py, &rows)?)?;
        map.set_item(
            "origin",
            vec![
                bounds.i0 as f64 * window.resolution,
                bounds.j0 as f64 * window.resolution,
            ],
        )?;
        map.set_item("resolution", window.resolution)?;
    }
    d.set_item("map", map)?;
    Ok(d)
}

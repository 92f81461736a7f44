//! The `diptych` Python package's extension module, `diptych._diptych`.
//!
//! Conventions are the Rust crates': poses are `world_from_body`; SE2
//! tangent `[x, y, theta]`, SE3 tangent `[omega, v]`; perturbations on the
//! right (`x (+) d = x * Exp(d)`); cost `0.5 * sum r^T Omega r` (GTSAM's;
//! g2o's chi2 is twice this); metres, radians, seconds. Keys are strings, a
//! letter and an index (`"x3"` a pose, `"l2"` a landmark).
//!
//! Every long computation (solves, certification, iSAM2 updates, filters,
//! grid FastSLAM, the comparison runner) releases the GIL; a Python custom factor takes it back for each
//! evaluation.

mod arrays;
mod certify;
mod custom;
mod errors;
mod factor;
mod filter;
mod geometry;
mod graph;
mod grid;
mod isam;
mod metrics;
mod noise;
mod solve;
mod stream;
mod values;

use pyo3::prelude::*;

#[pymodule]
fn _diptych(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    m.add_class::<geometry::Pose2>()?;
    m.add_class::<geometry::Pose3>()?;
    m.add_class::<values::PyValues>()?;
    m.add_class::<noise::Noise>()?;
    m.add_class::<factor::Factor>()?;
    m.add_class::<custom::CustomFactor>()?;
    m.add_class::<graph::Graph>()?;
    m.add_class::<solve::OptimizeResult>()?;
    m.add_class::<isam::Isam2>()?;
    m.add_class::<stream::PyStream>()?;
    m.add_class::<filter::Filter>()?;
    m.add_class::<grid::PyGridFastSlam>()?;
    m.add_function(wrap_pyfunction!(values::key, m)?)?;
    m.add_function(wrap_pyfunction!(graph::load, m)?)?;
    m.add_function(wrap_pyfunction!(graph::read_graph, m)?)?;
    m.add_function(wrap_pyfunction!(graph::read_graph_str, m)?)?;
    m.add_function(wrap_pyfunction!(graph::write_graph, m)?)?;
    m.add_function(wrap_pyfunction!(graph::embedded_names, m)?)?;
    m.add_function(wrap_pyfunction!(solve::optimize, m)?)?;
    m.add_function(wrap_pyfunction!(certify::certify, m)?)?;
    m.add_function(wrap_pyfunction!(stream::load_stream, m)?)?;
    m.add_function(wrap_pyfunction!(stream::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(stream::compare, m)?)?;
    m.add_function(wrap_pyfunction!(grid::gridslam, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::ate, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::rpe, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::map_error, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::nees, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}

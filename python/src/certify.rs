//! `certify`: SE-Sync's certifiably correct pose-graph optimisation
//! (`diptych_eval::certification`, as `diptych certify`), with the GIL
//! released.

use crate::errors;
use crate::graph::Graph;
use crate::stream::json_loads;
use crate::values::PyValues;
use diptych_certify::Status;
use diptych_eval::{CertifyInit, CertifyMethod, certify_graph};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Certifies the pose graph `graph` (SE2 or SE3 between factors only,
/// connected) after SE-Sync (Rosen et al. 2019) and returns a dict with the
/// names of `diptych certify --json`: `dataset`, `method`, `init`,
/// `dimension`, `poses`, `measurements`, `status` (`"certified"` or
/// `"not_certified"`), `cost`, `relaxation_value`, `lower_bound`,
/// `relative_suboptimality_bound`, `lambda_min_lower_bound` (proven:
/// `lambda_min(S) > it`), `lambda_min_estimate` (or None), `rank`,
/// `iterations`, `init_s`, `optimisation_s`, `verification_s`; and
/// `certified` (bool) and `values`, the rounded poses as `Values`, moved
/// rigidly so that the first pose keeps its value in the graph.
///
/// Costs are SE-Sync's (no 1/2, isotropic weights), not `optimize`'s.
/// `method` is `"staircase"` (the Riemannian staircase; the only one in
/// the default wheel: the exact SDP, `"sdp"`, needs the cargo feature
/// `sdp` and a system OpenBLAS). The staircase starts from the rotations of
/// `init`: `"file"` (the graph's values, or `values` when given),
/// `"odometry"`, `"chordal"` or `"random"` (from `seed`, which also seeds
/// the eigen-solver); `init` defaults to `"file"` when `values` are given,
/// else `"chordal"`. Raises `ValueError` for an unknown method or init and
/// `SolverError` with the command line's message for a graph SE-Sync does
/// not take (landmarks, custom factors, disconnected, fewer than two poses).
#[pyfunction]
#[pyo3(signature = (graph, values=None, *, method="staircase", init=None, seed=0))]
pub fn certify<'py>(
    py: Python<'py>,
    graph: &Graph,
    values: Option<&PyValues>,
    method: &str,
    init: Option<&str>,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let method: CertifyMethod = method.parse().map_err(PyValueError::new_err)?;
    let init: CertifyInit = init
        .unwrap_or(if values.is_some() { "file" } else { "chordal" })
        .parse()
        .map_err(PyValueError::new_err)?;
    if !graph.extra.is_empty() {
        return Err(errors::SolverError::new_err(format!(
            "{}: {} factor(s) beyond the pose graph's measurements (custom, or with their own \
             kernel); SE-Sync certifies pose graphs only",
            graph.name,
            graph.extra.len()
        )));
    }
    let with_values;
    let pose_graph = match values {
        Some(v) => {
            let mut g = graph.graph.clone();
            g.values = v.map.clone();
            with_values = g;
            &with_values
        }
        None => &graph.graph,
    };
    let solved = py
        .detach(|| certify_graph(pose_graph, method, init, seed, &mut |_| {}))
        .map_err(errors::solver)?;
    let figures = serde_json::to_string(&solved.figures).map_err(errors::solver)?;
    let d = PyDict::new(py);
    d.set_item("dataset", &graph.name)?;
    for (k, v) in json_loads(py, &figures)?.cast_into::<PyDict>()?.iter() {
        d.set_item(k, v)?;
    }
    d.set_item("certified", solved.figures.status == Status::Certified)?;
    d.set_item("values", PyValues::from_map(solved.values))?;
    Ok(d)
}

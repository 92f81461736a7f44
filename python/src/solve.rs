//! `optimize`: the batch smoother (Gauss-Newton, Levenberg-Marquardt,
//! Dogleg) on a `Graph`, with the GIL released; its result with marginal
//! covariances.

use crate::arrays::to_matrix;
use crate::custom::RaisedSlot;
use crate::errors;
use crate::factor::parse_kernel;
use crate::graph::Graph;
use crate::values::{PyValues, extract_key, key_text};
use diptych_smoother::init::{InitStrategy, initialise};
use diptych_smoother::marginals::marginal_covariances;
use diptych_smoother::{
    DoglegParams, Key, LevenbergMarquardtParams, LinearSolverKind, Method, Problem, SolveReport,
    SolverOptions, Termination,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// The outcome of `optimize`: the optimised values, the costs, the
/// iterations and the time spent (`timings`, seconds, as the command
/// line's JSON `solve_s`, `linearize_s`, `linear_solve_s`).
#[pyclass(module = "diptych", frozen)]
pub struct OptimizeResult {
    report: SolveReport,
    init: String,
    problem: Problem,
    raised: RaisedSlot,
}

fn termination_name(t: Termination) -> &'static str {
    match t {
        Termination::Converged => "converged",
        Termination::MaxIterations => "maxiterations",
        Termination::NoDecrease => "nodecrease",
    }
}

#[pymethods]
impl OptimizeResult {
    /// The optimised values.
    #[getter]
    fn values(&self) -> PyValues {
        PyValues::from_map(self.problem.values().to_map())
    }
    /// The final cost `0.5 sum r^T Omega r`.
    #[getter]
    fn cost(&self) -> f64 {
        self.report.final_cost
    }
    /// The cost at the initial values.
    #[getter]
    fn initial_cost(&self) -> f64 {
        self.report.initial_cost
    }
    /// g2o's chi2 of the final values (twice the cost).
    #[getter]
    fn chi2(&self) -> f64 {
        self.report.chi2()
    }
    /// Iterations made.
    #[getter]
    fn iterations(&self) -> usize {
        self.report.iterations
    }
    /// Whether a convergence test was met.
    #[getter]
    fn converged(&self) -> bool {
        self.report.converged
    }
    /// `converged`, `maxiterations` or `nodecrease`.
    #[getter]
    fn termination(&self) -> &'static str {
        termination_name(self.report.termination)
    }
    /// `gn`, `lm` or `dogleg`.
    #[getter]
    fn method(&self) -> String {
        self.report.solver.clone()
    }
    /// The start used: `file`, `odometry`, `chordal` or `incremental`.
    #[getter]
    fn init(&self) -> String {
        self.init.clone()
    }
    /// Variables held fixed to remove gauge freedoms.
    #[getter]
    fn anchored(&self) -> Vec<String> {
        self.report.anchored.iter().map(Key::to_string).collect()
    }
    /// Seconds: `setup_s`, `linearize_s`, `linear_solve_s`, `cost_s`, and
    /// `solve_s` (the whole solve, the command line's `solve_s`).
    #[getter]
    fn timings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let t = &self.report.timings;
        let d = PyDict::new(py);
        d.set_item("setup_s", t.setup_s)?;
        d.set_item("linearize_s", t.linearize_s)?;
        d.set_item("linear_solve_s", t.linear_solve_s)?;
        d.set_item("cost_s", t.cost_s)?;
        d.set_item("solve_s", t.total_s)?;
        Ok(d)
    }
    /// One dict per iteration: `iteration`, `cost`, `step_norm`, `lambda`
    /// (LM) or `radius` (Dogleg) or None, `linear_solves`, `time_s`.
    fn records<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.report
            .records
            .iter()
            .map(|r| {
                let d = PyDict::new(py);
                d.set_item("iteration", r.iteration)?;
                d.set_item("cost", r.cost)?;
                d.set_item("step_norm", r.step_norm)?;
                d.set_item("lambda", r.lambda)?;
                d.set_item("radius", r.radius)?;
                d.set_item("linear_solves", r.linear_solves)?;
                d.set_item("time_s", r.time_s)?;
                Ok(d)
            })
            .collect()
    }
    /// Marginal covariances at the optimum, `{key: matrix}` over each
    /// variable's tangent (`[x, y, theta]`, `[omega, v]`, points' axes), of
    /// `keys` (default every variable that is neither fixed nor anchored for
    /// the gauge; those have none, and asking for one raises `SolverError`).
    #[pyo3(signature = (keys=None))]
    fn marginals<'py>(
        &self,
        py: Python<'py>,
        keys: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let keys: Vec<Key> = match keys {
            Some(k) => k
                .try_iter()?
                .map(|k| extract_key(&k?).map(Key::from))
                .collect::<PyResult<_>>()?,
            None => self
                .problem
                .values()
                .keys()
                .filter(|k| !self.report.anchored.contains(k) && !self.problem.is_fixed(*k))
                .collect(),
        };
        let covariances = py
            .detach(|| marginal_covariances(&self.problem, &keys))
            .map_err(|e| self.raised.take().unwrap_or_else(|| errors::solver(e)))?;
        let d = PyDict::new(py);
        for (key, cov) in covariances {
            let text = key.var_id().map_or_else(|| key.to_string(), key_text);
            d.set_item(text, to_matrix(py, &cov))?;
        }
        Ok(d)
    }
    /// The scalar results as a plain dict (as the command line's JSON).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("solver", &self.report.solver)?;
        d.set_item("init", &self.init)?;
        d.set_item("variables", self.report.variables)?;
        d.set_item("factors", self.report.factors)?;
        d.set_item("initial_cost", self.report.initial_cost)?;
        d.set_item("final_cost", self.report.final_cost)?;
        d.set_item("chi2", self.report.chi2())?;
        d.set_item("iterations", self.report.iterations)?;
        d.set_item("converged", self.report.converged)?;
        d.set_item("termination", self.termination())?;
        d.set_item("solve_s", self.report.timings.total_s)?;
        d.set_item("linearize_s", self.report.timings.linearize_s)?;
        d.set_item("linear_solve_s", self.report.timings.linear_solve_s)?;
        Ok(d)
    }
    fn __repr__(&self) -> String {
        format!(
            "OptimizeResult({}: cost {} -> {} in {} iterations, {})",
            self.report.solver,
            self.report.initial_cost,
            self.report.final_cost,
            self.report.iterations,
            self.termination()
        )
    }
}

fn strategy(name: &str) -> PyResult<InitStrategy> {
    Ok(match name {
        "file" => InitStrategy::File,
        "odometry" => InitStrategy::Odometry,
        "chordal" => InitStrategy::Chordal,
        "incremental" => InitStrategy::Incremental,
        "auto" => InitStrategy::Auto,
        other => {
            return Err(PyValueError::new_err(format!(
                "init {other:?}: expected file, odometry, chordal, incremental or auto"
            )));
        }
    })
}

fn linear_solver_kind(name: &str) -> PyResult<LinearSolverKind> {
    Ok(match name {
        "cholesky" => LinearSolverKind::Cholesky,
        "ldlt" => LinearSolverKind::Ldlt,
        "qr" => LinearSolverKind::Qr,
        "dense" => LinearSolverKind::Dense,
        other => {
            return Err(PyValueError::new_err(format!(
                "linear_solver {other:?}: expected cholesky, ldlt, qr or dense"
            )));
        }
    })
}

/// Optimises `graph` from its initial values (or the start `init` names)
/// with `method` (`"lm"`, `"gn"` or `"dogleg"`; defaults are GTSAM's), the
/// GIL released. `kernel` (`"huber:1.345"`, ...) applies to every built-in
/// factor without its own. LM: `lambda_initial`, `lambda_factor`,
/// `lambda_upper_bound`, `lambda_lower_bound`, `min_model_fidelity`,
/// `diagonal_damping`; Dogleg: `radius_initial`, `radius_min`. Stopping:
/// `max_iterations`, `relative_error_tol`, `absolute_error_tol`,
/// `error_tol`. Raises `SolverError` with the command line's message, or
/// the exception a custom factor raised.
#[pyfunction]
#[pyo3(signature = (
    graph, method="lm", *, init="file", kernel=None, linear_solver="cholesky",
    max_iterations=100, relative_error_tol=1e-5, absolute_error_tol=1e-5, error_tol=0.0,
    lambda_initial=None, lambda_factor=None, lambda_upper_bound=None, lambda_lower_bound=None,
    min_model_fidelity=None, diagonal_damping=None, radius_initial=None, radius_min=None
))]
#[allow(clippy::too_many_arguments)]
pub fn optimize(
    py: Python<'_>,
    graph: &Graph,
    method: &str,
    init: &str,
    kernel: Option<&str>,
    linear_solver: &str,
    max_iterations: usize,
    relative_error_tol: f64,
    absolute_error_tol: f64,
    error_tol: f64,
    lambda_initial: Option<f64>,
    lambda_factor: Option<f64>,
    lambda_upper_bound: Option<f64>,
    lambda_lower_bound: Option<f64>,
    min_model_fidelity: Option<f64>,
    diagonal_damping: Option<bool>,
    radius_initial: Option<f64>,
    radius_min: Option<f64>,
) -> PyResult<OptimizeResult> {
    let lm_given = [
        lambda_initial,
        lambda_factor,
        lambda_upper_bound,
        lambda_lower_bound,
        min_model_fidelity,
    ]
    .iter()
    .any(Option::is_some)
        || diagonal_damping.is_some();
    let dogleg_given = radius_initial.is_some() || radius_min.is_some();
    let method = match method {
        "gn" | "gauss-newton" if !lm_given && !dogleg_given => Method::GaussNewton,
        "lm" | "levenberg-marquardt" if !dogleg_given => {
            let d = LevenbergMarquardtParams::default();
            Method::LevenbergMarquardt(LevenbergMarquardtParams {
                lambda_initial: lambda_initial.unwrap_or(d.lambda_initial),
                lambda_factor: lambda_factor.unwrap_or(d.lambda_factor),
                lambda_upper_bound: lambda_upper_bound.unwrap_or(d.lambda_upper_bound),
                lambda_lower_bound: lambda_lower_bound.unwrap_or(d.lambda_lower_bound),
                min_model_fidelity: min_model_fidelity.unwrap_or(d.min_model_fidelity),
                diagonal_damping: diagonal_damping.unwrap_or(d.diagonal_damping),
                min_diagonal: d.min_diagonal,
            })
        }
        "dogleg" if !lm_given => {
            let d = DoglegParams::default();
            Method::Dogleg(DoglegParams {
                radius_initial: radius_initial.unwrap_or(d.radius_initial),
                radius_min: radius_min.unwrap_or(d.radius_min),
            })
        }
        "gn" | "gauss-newton" | "lm" | "levenberg-marquardt" | "dogleg" => {
            return Err(PyValueError::new_err(format!(
                "method {method:?} does not take the parameters of another method"
            )));
        }
        other => {
            return Err(PyValueError::new_err(format!(
                "method {other:?}: expected lm, gn or dogleg"
            )));
        }
    };
    let mut options = SolverOptions {
        method,
        linear_solver: linear_solver_kind(linear_solver)?,
        ..SolverOptions::default()
    };
    options.stopping.max_iterations = max_iterations;
    options.stopping.relative_error_tol = relative_error_tol;
    options.stopping.absolute_error_tol = absolute_error_tol;
    options.stopping.error_tol = error_tol;
    let kernel = parse_kernel(kernel)?;
    let strategy = strategy(init)?;
    let raised = RaisedSlot::default();
    let mut problem = graph.problem(py, kernel, &raised)?;
    let name = &graph.name;
    let fail = |e: &dyn std::fmt::Display| {
        raised
            .take()
            .unwrap_or_else(|| errors::SolverError::new_err(format!("{name}: {e}")))
    };
    let init = if matches!(strategy, InitStrategy::File) {
        "file".to_string()
    } else {
        let (values, chosen) = py
            .detach(|| initialise(&graph.graph, strategy))
            .map_err(|e| fail(&e))?;
        problem.set_values(&values).map_err(|e| fail(&e))?;
        format!("{chosen:?}").to_lowercase()
    };
    let report = py
        .detach(|| diptych_smoother::optimize(&mut problem, &options))
        .map_err(|e| fail(&e))?;
    Ok(OptimizeResult {
        report,
        init,
        problem,
        raised: raised.clone(),
    })
}

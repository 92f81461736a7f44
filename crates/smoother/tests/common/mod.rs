//! Helpers shared by the integration tests.

#![allow(dead_code)]

use diptych_core::PoseGraph;
use diptych_smoother::{Method, Problem, SolveReport, SolverOptions, optimize};

/// The embedded pose graph `name`.
pub fn graph(name: &str) -> PoseGraph {
    diptych_datasets::embedded::read(name)
        .expect("embedded dataset")
        .0
}

/// Solves `graph` with `method` and default options.
pub fn solve(graph: &PoseGraph, method: Method) -> (Problem, SolveReport) {
    let mut problem = Problem::from_graph(graph).expect("problem");
    let options = SolverOptions {
        method,
        ..SolverOptions::default()
    };
    let report = optimize(&mut problem, &options).expect("solve");
    (problem, report)
}

/// Asserts `value` equals `expected` to a relative tolerance.
pub fn assert_relative(value: f64, expected: f64, tol: f64, what: &str) {
    let rel = (value - expected).abs() / expected.abs();
    assert!(
        rel <= tol,
        "{what}: {value:.12} vs {expected:.12} (relative {rel:.2e})"
    );
}

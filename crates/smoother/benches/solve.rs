//! Whole solves (LM from the file's values) and single Gauss-Newton steps
//! (linearise + factor + solve) on the embedded pose graphs, with the
//! default sparse Cholesky (`lm_solve`, `linearize_factor_solve`) and with
//! sparse QR of the whitened Jacobian (`lm_solve_qr`,
//! `linearize_factor_solve_qr`).

use criterion::{Criterion, criterion_group, criterion_main};
use diptych_smoother::{Gauge, LinearSolverKind, LinearSystem, Problem, SolverOptions, optimize};
use std::hint::black_box;

const DATASETS: [&str; 4] = ["m3500", "intel", "sphere2500", "garage"];

fn load(name: &str) -> diptych_core::PoseGraph {
    match diptych_datasets::embedded::read(name) {
        Ok((graph, _)) => graph,
        Err(e) => panic!("embedded dataset {name}: {e}"),
    }
}

fn whole_solve_with(c: &mut Criterion, group: &str, kind: LinearSolverKind) {
    let mut group = c.benchmark_group(group);
    group.sample_size(10);
    let options = SolverOptions {
        linear_solver: kind,
        ..SolverOptions::default()
    };
    for name in DATASETS {
        let graph = load(name);
        group.bench_function(name, |b| {
            b.iter(|| {
                let mut problem = Problem::from_graph(&graph).expect("problem");
                black_box(optimize(&mut problem, &options).map(|r| r.final_cost))
            })
        });
    }
    group.finish();
}

fn one_step_with(c: &mut Criterion, group: &str, kind: LinearSolverKind) {
    let mut group = c.benchmark_group(group);
    group.sample_size(20);
    for name in DATASETS {
        let graph = load(name);
        let problem = Problem::from_graph(&graph).expect("problem");
        let mut system = LinearSystem::new(&problem, Gauge::default(), kind).expect("system");
        group.bench_function(name, |b| {
            b.iter(|| {
                let cost = system.linearize(&problem).expect("linearize");
                black_box((cost, system.solve_step(1e-5).map(|s| s[0]).ok()))
            })
        });
    }
    group.finish();
}

fn whole_solve(c: &mut Criterion) {
    whole_solve_with(c, "lm_solve", LinearSolverKind::Cholesky);
    whole_solve_with(c, "lm_solve_qr", LinearSolverKind::Qr);
}

fn one_step(c: &mut Criterion) {
    one_step_with(c, "linearize_factor_solve", LinearSolverKind::Cholesky);
    one_step_with(c, "linearize_factor_solve_qr", LinearSolverKind::Qr);
}

criterion_group!(benches, whole_solve, one_step);
criterion_main!(benches);

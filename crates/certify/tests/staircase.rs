//! The Riemannian staircase: certified optima from any start, escapes from
//! local minima, honest bounds when the relaxation is not tight.

mod common;

use common::{random_graph, twisted_ring};
use diptych_certify::rtr::{Preconditioner, RtrOptions, minimise};
use diptych_certify::{Problem, StaircaseOptions, Status, random_rotations, round, solve};

fn quiet(_: &str) {}

#[test]
fn certifies_the_same_optimum_from_every_start() {
    for (d, seed) in [(2, 11), (2, 12), (3, 13), (3, 14)] {
        let graph = random_graph(d, 30, 25, 0.1, 0.05, seed);
        let problem = Problem::from_graph(&graph).unwrap();
        let truth = problem.rotations_of(&graph.values).unwrap();
        let truth_cost = problem.cost(&problem.with_optimal_translations(truth.clone()));
        let options = StaircaseOptions::default();
        let mut starts = vec![truth];
        starts.extend((0..3).map(|s| random_rotations(d, problem.poses(), seed * 10 + s)));
        let reports: Vec<_> = starts
            .iter()
            .map(|start| solve(&problem, start, &options, &mut quiet).unwrap())
            .collect();
        let best = reports.iter().map(|r| r.cost).fold(f64::INFINITY, f64::min);
        for r in &reports {
            assert_eq!(r.status, Status::Certified, "d = {d}, seed = {seed}");
            assert!(r.lower_bound <= r.cost);
            assert!(r.lower_bound <= best && best <= truth_cost);
            assert!((r.cost - best) <= 1e-6 * best, "{} vs {best}", r.cost);
            assert!(r.relative_suboptimality_bound <= options.suboptimality_tolerance);
            // The reported cost is the term-by-term objective of the poses.
            assert!((problem.cost(&r.poses) - r.cost).abs() <= 1e-12 * r.cost);
        }
    }
}

#[test]
fn same_seed_gives_the_same_result() {
    let graph = random_graph(3, 20, 15, 0.1, 0.05, 21);
    let problem = Problem::from_graph(&graph).unwrap();
    let start = random_rotations(3, problem.poses(), 5);
    assert_eq!(start, random_rotations(3, problem.poses(), 5));
    let a = solve(&problem, &start, &StaircaseOptions::default(), &mut quiet).unwrap();
    let b = solve(&problem, &start, &StaircaseOptions::default(), &mut quiet).unwrap();
    assert_eq!(a.cost.to_bits(), b.cost.to_bits());
    assert_eq!(a.poses, b.poses);
}

#[test]
fn escapes_a_twisted_local_minimum() {
    let graph = twisted_ring(12, 1.0, 3);
    let problem = Problem::from_graph(&graph).unwrap();
    let start = problem.rotations_of(&graph.values).unwrap();
    // The local method at rank d stays in the twisted state.
    let mut preconditioner = Preconditioner::new(&problem).unwrap();
    let local = minimise(
        &problem,
        &mut preconditioner,
        problem.stack(&start),
        &RtrOptions::default(),
    );
    let local_cost = problem.cost(&problem.with_optimal_translations(round(local.x.as_ref(), 2)));
    let report = solve(&problem, &start, &StaircaseOptions::default(), &mut quiet).unwrap();
    assert_eq!(report.status, Status::Certified);
    assert!(report.rank > 2, "the staircase had to climb");
    assert!(
        local_cost > 10.0 * report.cost,
        "{local_cost} vs {}",
        report.cost
    );
    // The untwisted start (ground truth headings) reaches the same optimum.
    let untwisted = twisted_ring(12, 0.0, 3);
    let truth = problem.rotations_of(&untwisted.values).unwrap();
    let from_truth = solve(&problem, &truth, &StaircaseOptions::default(), &mut quiet).unwrap();
    assert!((from_truth.cost - report.cost).abs() <= 1e-6 * report.cost);
}

#[test]
fn large_noise_is_not_falsely_certified() {
    for seed in 0..4 {
        let graph = random_graph(2, 20, 20, 1.0, 1.5, 100 + seed);
        let problem = Problem::from_graph(&graph).unwrap();
        let reports: Vec<_> = (0..4)
            .map(|s| {
                let start = random_rotations(2, problem.poses(), s);
                solve(&problem, &start, &StaircaseOptions::default(), &mut quiet).unwrap()
            })
            .collect();
        let best = reports.iter().map(|r| r.cost).fold(f64::INFINITY, f64::min);
        let bound = reports[0].lower_bound;
        for r in &reports {
            // The relaxation is not tight here: the staircase climbs above
            // rank 2 and the rounded poses are far above the bound.
            assert_eq!(r.status, Status::NotCertified, "seed {seed}");
            assert!(r.rank > 2);
            assert!(r.relative_suboptimality_bound > 0.1);
            // The bound is valid (below every solution found) and is the
            // relaxation's optimum whatever the start.
            assert!(r.lower_bound <= best);
            assert!((r.lower_bound - bound).abs() <= 1e-6 * bound);
        }
    }
}

#[test]
fn lambda_min_estimate_is_none_when_cholesky_proves_the_last_rank() {
    // The twisted ring's start is a saddle at rank 2: Lanczos finds its
    // negative curvature, the staircase climbs and the last rank is proven
    // by the Cholesky test alone, so no estimate describes it.
    let graph = twisted_ring(12, 1.0, 3);
    let problem = Problem::from_graph(&graph).unwrap();
    let start = problem.rotations_of(&graph.values).unwrap();
    let report = solve(&problem, &start, &StaircaseOptions::default(), &mut quiet).unwrap();
    assert_eq!(report.status, Status::Certified);
    assert!(report.rank > 2);
    assert_eq!(report.lambda_min_estimate, None);
}

#[test]
fn lambda_min_estimate_bounds_the_final_certificate() {
    // When an estimate is reported it is a Rayleigh quotient of the final
    // certificate, so it is at least its minimum eigenvalue, which is
    // proven above -proven_shift.
    for seed in 0..4 {
        let graph = random_graph(2, 20, 20, 1.0, 1.5, 100 + seed);
        let problem = Problem::from_graph(&graph).unwrap();
        let start = random_rotations(2, problem.poses(), seed);
        let r = solve(&problem, &start, &StaircaseOptions::default(), &mut quiet).unwrap();
        if let Some(v) = r.lambda_min_estimate {
            assert!(
                v >= -r.proven_shift,
                "seed {seed}: {v} < -{}",
                r.proven_shift
            );
        }
    }
}

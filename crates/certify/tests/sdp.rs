//! The exact SDP relaxation on clarabel (feature `sdp`) as the oracle of
//! the staircase: equal certified optima where the relaxation is tight,
//! valid and bracketing bounds where it is not, and the SDP's value below
//! the cost of every rotation estimate.
#![cfg(feature = "sdp")]

mod common;

use common::random_graph;
use diptych_certify::stiefel::orthonormalise_rows;
use diptych_certify::{
    CertifyError, MAX_SDP_ORDER, Problem, SdpOptions, StaircaseOptions, Status, random_rotations,
    round, solve, solve_sdp,
};
use faer::Mat;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

fn quiet(_: &str) {}

/// Relative agreement asked of the staircase's certified cost and the SDP's
/// optimum (clarabel's duality-gap tolerance is 1e-9; the Cholesky shifts
/// of both certificates are about 1e-8 of the objective).
const AGREE: f64 = 1e-6;

/// Moderate noise: 0.1 m and 0.05 rad, as many loop closures as poses.
fn moderate_graphs() -> Vec<(usize, u64, diptych_core::PoseGraph)> {
    [(2, 24, 1), (2, 24, 2), (3, 14, 3), (3, 14, 4)]
        .into_iter()
        .map(|(d, n, seed)| (d, seed, random_graph(d, n, n, 0.1, 0.05, seed)))
        .collect()
}

/// `R_0^T R_i` for every pose, row-major: the rotations up to the gauge.
fn relative_rotations(rotations: &[Mat<f64>]) -> Vec<f64> {
    let r0 = &rotations[0];
    rotations
        .iter()
        .flat_map(|r| {
            let m = r0.transpose() * r;
            let d = m.nrows();
            (0..d * d)
                .map(move |k| m[(k / d, k % d)])
                .collect::<Vec<_>>()
        })
        .collect()
}

#[test]
fn staircase_certified_value_equals_the_sdp_optimum() {
    for (d, seed, graph) in moderate_graphs() {
        let problem = Problem::from_graph(&graph).unwrap();
        let sdp = solve_sdp(&problem, &SdpOptions::default()).unwrap();
        let start = random_rotations(d, problem.poses(), seed);
        let stair = solve(&problem, &start, &StaircaseOptions::default(), &mut quiet).unwrap();
        let case = format!("SE{d}, seed {seed}");
        assert_eq!(stair.status, Status::Certified, "{case}");
        // The relaxation is tight: Z has rank d and its rounding is optimal.
        assert_eq!(sdp.status, Status::Certified, "{case}");
        assert_eq!(sdp.rank, d, "{case}");
        let optimum = sdp.relaxation_value;
        assert!(
            (stair.cost - optimum).abs() <= AGREE * optimum,
            "{case}: staircase {} vs SDP {optimum}",
            stair.cost
        );
        assert!((sdp.cost - optimum).abs() <= AGREE * optimum, "{case}");
        // Each method's proven bound is below the other's solution.
        assert!(sdp.lower_bound <= stair.cost, "{case}");
        assert!(stair.lower_bound <= sdp.cost, "{case}");
        // Both found the same rotations (up to the global rotation).
        let (a, b) = (
            relative_rotations(&sdp.poses.rotations),
            relative_rotations(&stair.poses.rotations),
        );
        let gap = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(gap <= 1e-4, "{case}: rotations differ by {gap}");
    }
}

#[test]
fn sdp_value_is_below_the_cost_of_every_rounded_solution() {
    for (d, seed, graph) in moderate_graphs().into_iter().take(3) {
        let problem = Problem::from_graph(&graph).unwrap();
        let sdp = solve_sdp(&problem, &SdpOptions::default()).unwrap();
        let n = problem.poses();
        let mut candidates = vec![problem.rotations_of(&graph.values).unwrap()];
        candidates.extend((0..5).map(|s| random_rotations(d, n, 100 * seed + s)));
        // Roundings of random points of the relaxation at ranks d..d+3.
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for r in d..d + 4 {
            let mut y = Mat::from_fn(d * n, r, |_, _| StandardNormal.sample(&mut rng));
            orthonormalise_rows(&mut y, d);
            candidates.push(round(y.as_ref(), d));
        }
        for rotations in candidates {
            let cost = problem.cost(&problem.with_optimal_translations(rotations));
            assert!(sdp.lower_bound <= cost, "SE{d}, seed {seed}");
            assert!(
                sdp.relaxation_value <= cost * (1.0 + 1e-9),
                "SE{d}, seed {seed}: {} > {cost}",
                sdp.relaxation_value
            );
        }
    }
}

#[test]
fn a_tree_has_optimum_zero() {
    // Without loop closures the measurements compose exactly: the optimum
    // is 0 whatever the noise, and the relaxation is tight.
    for d in [2, 3] {
        let graph = random_graph(d, 12, 0, 0.3, 0.2, 7);
        let problem = Problem::from_graph(&graph).unwrap();
        let sdp = solve_sdp(&problem, &SdpOptions::default()).unwrap();
        let scale = problem
            .measurements()
            .iter()
            .map(|m| m.kappa + m.tau)
            .sum::<f64>();
        assert!(sdp.relaxation_value.abs() <= 1e-7 * scale, "SE{d}");
        assert!(sdp.lower_bound <= 0.0, "SE{d}: {}", sdp.lower_bound);
        assert!(sdp.cost <= 1e-7 * scale, "SE{d}: {}", sdp.cost);
        assert_eq!(sdp.rank, d);
    }
}

#[test]
fn high_noise_is_not_certified_and_the_staircase_brackets_the_sdp() {
    for seed in 0..4 {
        // The graphs of the staircase's `large_noise_is_not_falsely_certified`.
        let graph = random_graph(2, 20, 20, 1.0, 1.5, 100 + seed);
        let problem = Problem::from_graph(&graph).unwrap();
        let sdp = solve_sdp(&problem, &SdpOptions::default()).unwrap();
        let start = random_rotations(2, problem.poses(), seed);
        let stair = solve(&problem, &start, &StaircaseOptions::default(), &mut quiet).unwrap();
        let value = sdp.relaxation_value;
        // The relaxation is not tight: the SDP's solution has rank above 2,
        // its rounding is far above the optimum of the relaxation.
        assert!(sdp.rank > 2, "seed {seed}: rank {}", sdp.rank);
        assert_eq!(sdp.status, Status::NotCertified, "seed {seed}");
        assert!(sdp.relative_suboptimality_bound > 0.1, "seed {seed}");
        assert_eq!(stair.status, Status::NotCertified, "seed {seed}");
        // The staircase's bound is valid and brackets the SDP's optimum
        // with its rounded cost.
        assert!(
            stair.lower_bound <= value * (1.0 + 1e-9),
            "seed {seed}: {} > {value}",
            stair.lower_bound
        );
        assert!(value <= stair.cost, "seed {seed}");
        assert!(sdp.lower_bound <= stair.relaxation_value, "seed {seed}");
        // The staircase's relaxation reached the SDP's optimum.
        assert!(
            (stair.relaxation_value - value).abs() <= AGREE * value,
            "seed {seed}: {} vs {value}",
            stair.relaxation_value
        );
    }
}

#[test]
fn graphs_above_the_size_limit_are_refused() {
    let n = MAX_SDP_ORDER / 2 + 1;
    let graph = random_graph(2, n, 3, 0.1, 0.05, 9);
    let problem = Problem::from_graph(&graph).unwrap();
    match solve_sdp(&problem, &SdpOptions::default()) {
        Err(CertifyError::TooLargeForSdp { order, limit, .. }) => {
            assert_eq!(order, 2 * n);
            assert_eq!(limit, MAX_SDP_ORDER);
        }
        other => panic!("expected TooLargeForSdp, got {:?}", other.map(|r| r.cost)),
    }
}

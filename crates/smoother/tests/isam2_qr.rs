//! iSAM2 with QR cliques: the M3500 replay against the Cholesky replay and
//! the batch optimum, the same marginals as Cholesky cliques, and a stiff
//! chain where working on the Jacobian instead of `J^T J` pays off.

mod isam2_common;

use diptych_core::{FactorKind, VarId};
use diptych_geometry::Se2;
use diptych_smoother::factors::from_kind;
use diptych_smoother::isam2::{
    Factorization, Isam2, Isam2Params, ReplayOptions, replay_graph_with,
};
use diptych_smoother::{GraphFactor, Values, X};
use isam2_common::{feed, max_difference, random_world};
use nalgebra::Matrix3;

/// Batch optimum of M3500 (GTSAM's and the batch smoother's cost convention).
const M3500_OPTIMUM: f64 = 68.957439133;

fn with(factorization: Factorization, params: Isam2Params) -> Isam2Params {
    Isam2Params {
        factorization,
        ..params
    }
}

#[test]
fn m3500_replay_with_qr_cliques_ends_at_the_cholesky_cost() {
    let graph = diptych_datasets::embedded::read("m3500")
        .expect("embedded")
        .0;
    let options = ReplayOptions {
        step_costs: false,
        final_relinearizations: 0,
    };
    let replay = |factorization| {
        let params = with(factorization, Isam2Params::default());
        replay_graph_with(&graph, &params, &options, &mut |_| {}).expect("replay")
    };
    let (cholesky, qr) = (replay(Factorization::Cholesky), replay(Factorization::Qr));
    println!(
        "m3500: cholesky {:.9} in {:.3} s, qr {:.9} in {:.3} s",
        cholesky.final_cost, cholesky.total_s, qr.final_cost, qr.total_s
    );
    assert!(
        (qr.final_cost - cholesky.final_cost).abs() <= 1e-6 * cholesky.final_cost,
        "{} vs {}",
        qr.final_cost,
        cholesky.final_cost
    );
    assert!(
        (qr.final_cost - M3500_OPTIMUM) / M3500_OPTIMUM < 1e-3,
        "{}",
        qr.final_cost
    );
    assert_eq!(qr.relinearized_total, cholesky.relinearized_total);
}

#[test]
fn qr_and_cholesky_trees_give_the_same_estimates_and_marginals() {
    for params in [Isam2Params::exact(), Isam2Params::default()] {
        let world = random_world(12, 30, 0.3, 8);
        let mut trees = [Factorization::Cholesky, Factorization::Qr]
            .map(|factorization| Isam2::new(with(factorization, params)));
        for step in &world.steps {
            for isam in &mut trees {
                feed(isam, &step.factors);
            }
        }
        let [cholesky, qr] = &trees;
        let difference = max_difference(&cholesky.calculate_estimate(), &qr.calculate_estimate());
        assert!(difference < 1e-9, "{difference:e}");
        let keys: Vec<_> = cholesky.linearization_point().keys().collect();
        let mut joints = 0;
        for (i, &a) in keys.iter().enumerate() {
            let expected = cholesky.marginal_covariance(a).expect("marginal");
            let marginal = qr.marginal_covariance(a).expect("marginal");
            assert!(
                (&marginal - &expected).norm() <= 1e-9 * expected.norm(),
                "{a:?}"
            );
            for &b in keys.iter().skip(i + 1).step_by(5) {
                let expected = cholesky.joint_marginal_covariance(a, b).expect("joint");
                let joint = qr.joint_marginal_covariance(a, b).expect("joint");
                assert!(
                    (&joint - &expected).norm() <= 1e-9 * expected.norm(),
                    "{a:?}, {b:?}"
                );
                joints += 1;
            }
        }
        assert!(joints > 50);
    }
}

/// The largest error in position of the one-step estimate of a chain of
/// poses on the x axis, with odometry of information `stiffness` per
/// component and a unit-information prior on every pose, all consistent
/// with the true poses, started with every position off by about a metre.
/// The residuals are linear in the positions at the true headings, so one
/// Gauss-Newton step lands on the true poses up to the rounding of the
/// linear solve.
fn stiff_chain_error(factorization: Factorization, stiffness: f64, poses: u64) -> f64 {
    let truth = |k: u64| Se2::new(k as f64, 0.0, 0.0);
    let mut factors = Vec::new();
    let mut values = Values::new();
    for k in 0..poses {
        let off = Se2::new(
            truth(k).x() + 1.0 - 0.3 * (k % 3) as f64,
            0.7 - 0.2 * (k % 4) as f64,
            0.0,
        );
        values.insert(X(k), off).expect("finite");
        factors.push(FactorKind::Prior2 {
            var: VarId::Pose(k),
            z: truth(k),
            information: Matrix3::identity(),
        });
        if k > 0 {
            factors.push(FactorKind::Between2 {
                from: VarId::Pose(k - 1),
                to: VarId::Pose(k),
                z: Se2::new(1.0, 0.0, 0.0),
                information: Matrix3::identity() * stiffness,
            });
        }
    }
    let boxed: Vec<Box<dyn GraphFactor>> = factors
        .iter()
        .map(|kind| from_kind(kind, None).expect("valid"))
        .collect();
    let mut isam = Isam2::new(with(factorization, Isam2Params::exact()));
    let result = isam.update(boxed, &values, &[]).expect("update");
    assert!(result.regularized.is_empty(), "{:?}", result.regularized);
    let estimate = isam.calculate_estimate();
    (0..poses)
        .map(|k| match estimate.get::<Se2, 3>(X(k)) {
            Some(p) => (p.x() - truth(k).x()).abs().max(p.y().abs()),
            other => panic!("X({k}) is {other:?}"),
        })
        .fold(0.0, f64::max)
}

#[test]
fn qr_cliques_are_at_least_as_accurate_on_a_stiff_chain() {
    // Odometry 1e8 times stiffer than the priors: the condition number of
    // J^T J is about 4e8 (1 + 1e8 times the path Laplacian's largest
    // eigenvalue, nearly 4), that of J about 2e4; no pivot is near the
    // regularisation tolerance.
    let (cholesky, qr) = (
        stiff_chain_error(Factorization::Cholesky, 1e8, 30),
        stiff_chain_error(Factorization::Qr, 1e8, 30),
    );
    println!("stiff chain: cholesky error {cholesky:e}, qr error {qr:e}");
    assert!(qr <= cholesky, "qr {qr:e}, cholesky {cholesky:e}");
    assert!(qr < 1e-10, "{qr:e}");
    // On a well-conditioned chain both are exact to rounding.
    for factorization in [Factorization::Cholesky, Factorization::Qr] {
        let error = stiff_chain_error(factorization, 1.0, 30);
        assert!(error < 1e-12, "{factorization:?}: {error:e}");
    }
}

//! The wildfire back-substitution's error bound (GTSAM's
//! `optimizeWildfireNode` rule): the variables of a re-eliminated clique are
//! always marked changed, so the cliques below it are re-solved, and a
//! re-solved clique whose `delta` moved by less than the threshold keeps its
//! previous values. Small changes then cannot pile up in a parent without
//! reaching its children.

use diptych_core::{FactorKind, VarId};
use diptych_geometry::{LieGroup, Se2};
use diptych_smoother::factors::from_kind;
use diptych_smoother::isam2::{Factorization, Isam2, Isam2Params, RelinearizeThreshold};
use diptych_smoother::{GraphFactor, Key, Values, X};
use nalgebra::Matrix3;

const WILDFIRE: f64 = 0.01;
const POSES: u64 = 10;
const PRIORS: usize = 20;

fn boxed(kind: FactorKind) -> Vec<Box<dyn GraphFactor>> {
    vec![from_kind(&kind, None).expect("valid factor")]
}

/// Tangent difference `Log(a^-1 b)` of pose `key` (infinity norm).
fn difference(a: &Values, b: &Values, key: Key) -> f64 {
    match (a.get::<Se2, 3>(key), b.get::<Se2, 3>(key)) {
        (Some(p), Some(q)) => p.between(q).log().amax(),
        _ => unreachable!("poses only"),
    }
}

/// A chain `x0 (fixed) - x1 - ... - x10` of unit steps along x (sigma
/// 0.1), never relinearised, then 20 weak priors on its last pose one
/// metre further on, each of which moves the last pose by less than the
/// wildfire threshold (the first by 0.8 of it) and the chain with it.
/// Returns, after every prior, the difference of every pose `x1..x10`
/// between the wildfire estimate and a full back-substitution of the same
/// tree.
fn errors_after_small_updates(factorization: Factorization) -> Vec<Vec<f64>> {
    let params = Isam2Params {
        relinearize_threshold: RelinearizeThreshold::Uniform(0.1),
        relinearize_skip: 0,
        model_error_threshold: 0.0,
        wildfire_threshold: WILDFIRE,
        factorization,
    };
    let mut isam = Isam2::new(params);
    isam.add_fixed(X(0), Se2::identity()).expect("anchor");
    let step = Se2::new(1.0, 0.0, 0.0);
    for i in 1..=POSES {
        let mut fresh = Values::new();
        fresh
            .insert(X(i), Se2::new(i as f64, 0.0, 0.0))
            .expect("finite");
        let between = FactorKind::Between2 {
            from: VarId::Pose(i - 1),
            to: VarId::Pose(i),
            z: step,
            information: Matrix3::from_diagonal_element(100.0),
        };
        isam.update(boxed(between), &fresh, &[]).expect("update");
    }
    let prior = FactorKind::Prior2 {
        var: VarId::Pose(POSES),
        z: Se2::new(POSES as f64 + 1.0, 0.0, 0.0),
        information: Matrix3::from_diagonal_element(0.08),
    };
    (0..PRIORS)
        .map(|_| {
            isam.update(boxed(prior), &Values::new(), &[])
                .expect("update");
            let (exact, wildfire) = (isam.calculate_best_estimate(), isam.calculate_estimate());
            (1..=POSES)
                .map(|i| difference(&exact, &wildfire, X(i)))
                .collect()
        })
        .collect()
}

#[test]
fn small_changes_reach_the_children_within_the_wildfire_threshold() {
    for factorization in [Factorization::Cholesky, Factorization::Qr] {
        let errors = errors_after_small_updates(factorization);
        // The root clique holds the last two poses, always re-eliminated
        // and solved; `x8` is in its child. A clique below the root keeps
        // its values until they would move by the threshold, so its error
        // stays under it; the errors of deeper cliques add up along the
        // chain but stay within a small multiple of it. Without the rule
        // they grew with every prior (11x the threshold after 20).
        let child = errors
            .iter()
            .map(|e| e[POSES as usize - 3])
            .fold(0.0, f64::max);
        let worst = errors.iter().flatten().copied().fold(0.0, f64::max);
        assert!(
            child < WILDFIRE && worst < 2.0 * WILDFIRE,
            "{factorization:?}: the root's child is {:.2}x the threshold off the full solve, \
             the worst pose {:.2}x (after each prior: {errors:?})",
            child / WILDFIRE,
            worst / WILDFIRE
        );
    }
}

//! Every built-in factor's analytic Jacobians against central differences
//! (`diptych_geometry::numerical`), on seeded random points.

use diptych_geometry::numerical::{jacobian_group_to_vector, jacobian_vector};
use diptych_geometry::{LieGroup, Se2, Se3};
use diptych_smoother::BinaryResidual;
use diptych_smoother::UnaryResidual;
use diptych_smoother::factors::{
    Bearing2, Between, PointPrior, PosePrior, PositionPrior2, PositionPrior3, Range2, Range3,
    RangeBearing2Residual, RelativePosition2, RelativePosition3,
};
use nalgebra::{SMatrix, SVector, Vector2, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const H: f64 = 1e-6;
const TOL: f64 = 1e-6;

fn vec<const N: usize>(rng: &mut ChaCha8Rng, scale: f64) -> SVector<f64, N> {
    SVector::from_fn(|_, _| rng.random_range(-scale..scale))
}

fn se2(rng: &mut ChaCha8Rng) -> Se2 {
    Se2::exp(&vec::<3>(rng, 2.0))
}

fn se3(rng: &mut ChaCha8Rng) -> Se3 {
    Se3::exp(&vec::<6>(rng, 1.5))
}

fn close<const R: usize, const C: usize>(
    a: &SMatrix<f64, R, C>,
    b: &SMatrix<f64, R, C>,
    what: &str,
) {
    let err = (a - b).abs().max();
    assert!(
        err < TOL * (1.0 + b.abs().max()),
        "{what}: analytic\n{a}numerical\n{b}"
    );
}

/// Checks both Jacobians of a binary residual on group `A` and group or point `B`.
fn check_binary_group_group<G, T, const D: usize>(residual: &T, a: &G, b: &G, what: &str)
where
    G: LieGroup<D> + diptych_smoother::Variable<D>,
    T: BinaryResidual<D, D, D, A = G, B = G>,
{
    let (_, ja, jb) = residual.evaluate(a, b);
    close(
        &ja,
        &jacobian_group_to_vector(|x: &G| residual.residual(x, b), a, H),
        &format!("{what} d/da"),
    );
    close(
        &jb,
        &jacobian_group_to_vector(|x: &G| residual.residual(a, x), b, H),
        &format!("{what} d/db"),
    );
}

fn check_pose_point<G, T, const D: usize, const L: usize, const R: usize>(
    residual: &T,
    pose: &G,
    l: &SVector<f64, L>,
    what: &str,
) where
    G: LieGroup<D> + diptych_smoother::Variable<D>,
    SVector<f64, L>: diptych_smoother::Variable<L>,
    T: BinaryResidual<D, L, R, A = G, B = SVector<f64, L>>,
{
    let (_, jp, jl) = residual.evaluate(pose, l);
    close(
        &jp,
        &jacobian_group_to_vector(|x: &G| residual.residual(x, l), pose, H),
        &format!("{what} d/dpose"),
    );
    close(
        &jl,
        &jacobian_vector(|x| residual.residual(pose, x), l, H),
        &format!("{what} d/dl"),
    );
}

#[test]
fn between_and_prior_jacobians_match_central_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..20 {
        let (a, b, z) = (se2(&mut rng), se2(&mut rng), se2(&mut rng));
        check_binary_group_group(&Between::new(z), &a, &b, "between SE2");
        let prior = PosePrior::new(z);
        close(
            &prior.evaluate(&a).1,
            &jacobian_group_to_vector(|x: &Se2| prior.residual(x), &a, H),
            "prior SE2",
        );
        let (a, b, z) = (se3(&mut rng), se3(&mut rng), se3(&mut rng));
        check_binary_group_group(&Between::new(z), &a, &b, "between SE3");
        let prior = PosePrior::new(z);
        close(
            &prior.evaluate(&a).1,
            &jacobian_group_to_vector(|x: &Se3| prior.residual(x), &a, H),
            "prior SE3",
        );
    }
}

#[test]
fn position_and_point_prior_jacobians_match_central_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for _ in 0..20 {
        let p2 = se2(&mut rng);
        let f = PositionPrior2 {
            z: vec(&mut rng, 3.0),
        };
        close(
            &f.evaluate(&p2).1,
            &jacobian_group_to_vector(|x: &Se2| f.residual(x), &p2, H),
            "position prior 2",
        );
        let p3 = se3(&mut rng);
        let f = PositionPrior3 {
            z: vec(&mut rng, 3.0),
        };
        close(
            &f.evaluate(&p3).1,
            &jacobian_group_to_vector(|x: &Se3| f.residual(x), &p3, H),
            "position prior 3",
        );
        let x2: Vector2<f64> = vec(&mut rng, 3.0);
        let f = PointPrior::<2> {
            z: vec(&mut rng, 3.0),
        };
        close(
            &f.evaluate(&x2).1,
            &jacobian_vector(|x| f.residual(x), &x2, H),
            "point prior 2",
        );
        let x3: Vector3<f64> = vec(&mut rng, 3.0);
        let f = PointPrior::<3> {
            z: vec(&mut rng, 3.0),
        };
        close(
            &f.evaluate(&x3).1,
            &jacobian_vector(|x| f.residual(x), &x3, H),
            "point prior 3",
        );
    }
}

#[test]
fn landmark_jacobians_match_central_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    for _ in 0..20 {
        let pose = se2(&mut rng);
        let l: Vector2<f64> = pose.translation + vec::<2>(&mut rng, 5.0) + Vector2::new(0.5, 0.5);
        check_pose_point(
            &RelativePosition2 {
                z: vec(&mut rng, 2.0),
            },
            &pose,
            &l,
            "relative position 2",
        );
        check_pose_point(
            &RangeBearing2Residual {
                range: 2.0,
                bearing: 0.3,
            },
            &pose,
            &l,
            "range-bearing 2",
        );
        check_pose_point(&Range2 { range: 2.0 }, &pose, &l, "range 2");
        check_pose_point(&Bearing2 { bearing: -1.0 }, &pose, &l, "bearing 2");
        let pose = se3(&mut rng);
        let l: Vector3<f64> =
            pose.translation + vec::<3>(&mut rng, 5.0) + Vector3::new(0.5, 0.5, 0.5);
        check_pose_point(
            &RelativePosition3 {
                z: vec(&mut rng, 2.0),
            },
            &pose,
            &l,
            "relative position 3",
        );
        check_pose_point(&Range3 { range: 2.0 }, &pose, &l, "range 3");
    }
}

//! User-defined variable types in the batch smoother: a compass heading
//! offset in SO2 and an acoustic receiver's clock bias, stored in the same
//! `Values` as the poses, estimated by every solver, with their Jacobians,
//! marginals and errors checked.

use diptych_geometry::{LieGroup, Se2, So2};
use diptych_models::{Gaussian, wrap_angle};
use diptych_smoother::factors::{Between, PosePrior};
use diptych_smoother::isam2::{Isam2, Isam2Params};
use diptych_smoother::marginals::dense_information;
use diptych_smoother::{
    BinaryFactor, BinaryResidual, DoglegParams, Gauge, GraphFactor, Key, LevenbergMarquardtParams,
    LinearSolverKind, Method, Problem, SmootherError, SolverOptions, StoppingCriteria, Termination,
    UnaryFactor, UnaryResidual, Values, Variable, X, marginal_covariances, optimize,
};
use nalgebra::{Matrix1, Matrix1x3, SMatrix, SVector, Vector1, Vector2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A compass's constant heading offset: it reads `heading + offset`.
/// Tangent: one angle (radians), `B (+) d = B * Exp(d)` in SO2.
#[derive(Clone, Copy, Debug, PartialEq)]
struct HeadingOffset(So2);

impl Variable<1> for HeadingOffset {
    fn oplus(&self, delta: &Vector1<f64>) -> Self {
        Self(self.0.retract(delta))
    }
    fn all_finite(&self) -> bool {
        self.0.cos().is_finite() && self.0.sin().is_finite()
    }
}

/// A receiver's clock bias (seconds): `b (+) d = b + d`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct ClockBias(f64);

impl Variable<1> for ClockBias {
    fn oplus(&self, delta: &Vector1<f64>) -> Self {
        Self(self.0 + delta[0])
    }
    fn all_finite(&self) -> bool {
        self.0.is_finite()
    }
}

/// A compass reading `z` of a pose through an offset `B`:
/// `r = Log(Exp(z)^-1 * R(theta) * B)` (radians, wrapped). Under right
/// perturbations the pose's heading and the offset each move `r` by their
/// angle increment: `dr/dx = [0, 0, 1]`, `dr/dB = 1`.
#[derive(Clone, Copy, Debug)]
struct BiasedCompass {
    z: f64,
}

impl BinaryResidual<3, 1, 1> for BiasedCompass {
    type A = Se2;
    type B = HeadingOffset;
    fn evaluate(
        &self,
        pose: &Se2,
        offset: &HeadingOffset,
    ) -> (Vector1<f64>, Matrix1x3<f64>, Matrix1<f64>) {
        let predicted = pose.rotation.compose(&offset.0);
        let r = So2::from_angle(self.z).between(&predicted).log();
        (r, Matrix1x3::new(0.0, 0.0, 1.0), Matrix1::identity())
    }
}

/// Speed of sound (m/s).
const SOUND: f64 = 343.0;

/// An acoustic pseudo-range from a beacon at `beacon` (world frame): the
/// travel time measured by a clock with bias `b`, times the speed of sound,
/// `r = |t - beacon| + c b - z` (metres) with `t` the pose's position.
/// `t (+) [dx, dy, dtheta]` moves `t` by `R [dx, dy]`, so
/// `dr/dx = [u^T R, 0]` with `u` the unit vector from the beacon;
/// `dr/db = c`.
#[derive(Clone, Copy, Debug)]
struct PseudoRange {
    beacon: Vector2<f64>,
    z: f64,
}

impl BinaryResidual<3, 1, 1> for PseudoRange {
    type A = Se2;
    type B = ClockBias;
    fn evaluate(&self, pose: &Se2, b: &ClockBias) -> (Vector1<f64>, Matrix1x3<f64>, Matrix1<f64>) {
        let d = pose.translation - self.beacon;
        let range = d.norm();
        let u = d / range;
        let g = u.transpose() * pose.rotation.matrix();
        (
            Vector1::new(range + SOUND * b.0 - self.z),
            Matrix1x3::new(g[0], g[1], 0.0),
            Matrix1::new(SOUND),
        )
    }
    /// The beacons are at known world positions: the ranges fix the gauge.
    fn fixes_gauge(&self) -> bool {
        true
    }
}

/// A prior on a clock bias: `r = b - z` (seconds).
#[derive(Clone, Copy, Debug)]
struct ClockPrior(f64);

impl UnaryResidual<1, 1> for ClockPrior {
    type Var = ClockBias;
    fn evaluate(&self, b: &ClockBias) -> (Vector1<f64>, Matrix1<f64>) {
        (Vector1::new(b.0 - self.0), Matrix1::identity())
    }
}

/// A reading of a clock that ignores the bias (`dr/db = 0`): it leaves
/// the bias undetermined.
#[derive(Clone, Copy, Debug)]
struct BiasIgnored;

impl BinaryResidual<3, 1, 1> for BiasIgnored {
    type A = Se2;
    type B = ClockBias;
    fn evaluate(&self, pose: &Se2, _: &ClockBias) -> (Vector1<f64>, Matrix1x3<f64>, Matrix1<f64>) {
        (
            Vector1::new(pose.x()),
            Matrix1x3::new(pose.rotation.cos(), -pose.rotation.sin(), 0.0),
            Matrix1::zeros(),
        )
    }
}

/// Central differences of `f` along the right retraction of `x`.
fn numerical<V: Variable<D>, const D: usize, const R: usize>(
    f: impl Fn(&V) -> SVector<f64, R>,
    x: &V,
) -> SMatrix<f64, R, D> {
    const H: f64 = 1e-6;
    let mut j = SMatrix::<f64, R, D>::zeros();
    for k in 0..D {
        let mut d = SVector::<f64, D>::zeros();
        d[k] = H;
        let column = (f(&x.oplus(&d)) - f(&x.oplus(&-d))) / (2.0 * H);
        j.set_column(k, &column);
    }
    j
}

fn close<const R: usize, const C: usize>(a: &SMatrix<f64, R, C>, b: &SMatrix<f64, R, C>) {
    let err = (a - b).abs().max();
    assert!(
        err < 1e-6 * (1.0 + b.abs().max()),
        "analytic\n{a}numerical\n{b}"
    );
}

const OFFSET: Key = Key::new('c', 0);
const CLOCK: Key = Key::new('b', 0);

/// The ground truth of a planar drive: `n` poses on a gentle arc.
fn truth(n: u64) -> Vec<Se2> {
    let step = Se2::new(0.8, 0.0, 0.12);
    let mut poses = vec![Se2::new(0.5, -1.0, 0.3)];
    for _ in 1..n {
        let last = *poses.last().expect("a pose");
        poses.push(last.compose(&step));
    }
    poses
}

/// A drive with odometry, a prior on the first pose and a compass with a
/// constant `offset` on every pose; measurement noise drawn with `seed`
/// when `noisy`. The initial poses are drifted off the truth and the
/// initial offset is zero.
fn compass_problem(poses: &[Se2], offset: f64, noisy: bool, seed: u64) -> Problem {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let odometry = Gaussian::from_sigmas([0.02, 0.02, 0.01]).expect("noise");
    let compass = Gaussian::from_sigmas([0.02]).expect("noise");
    let mut values = Values::new();
    for (i, p) in poses.iter().enumerate() {
        let k = i as f64;
        values
            .insert(
                X(i as u64),
                p.compose(&Se2::new(0.05 * k, -0.03 * k, 0.02 * k)),
            )
            .expect("finite");
    }
    values
        .insert(OFFSET, HeadingOffset(So2::from_angle(0.0)))
        .expect("finite");
    let mut problem = Problem::new(values);
    problem
        .add_factor(Box::new(UnaryFactor::new(
            X(0),
            PosePrior::new(poses[0]),
            Gaussian::from_sigmas([1e-3; 3]).expect("noise"),
        )))
        .expect("prior");
    for (i, w) in poses.windows(2).enumerate() {
        let mut z = w[0].between(&w[1]);
        if noisy {
            z = z.retract(&odometry.sample(&mut rng));
        }
        problem
            .add_factor(Box::new(BinaryFactor::new(
                X(i as u64),
                X(i as u64 + 1),
                Between::new(z),
                odometry,
            )))
            .expect("odometry");
    }
    for (i, p) in poses.iter().enumerate() {
        let mut z = p.theta() + offset;
        if noisy {
            z += compass.sample(&mut rng)[0];
        }
        problem
            .add_factor(Box::new(BinaryFactor::new(
                X(i as u64),
                OFFSET,
                BiasedCompass { z: wrap_angle(z) },
                compass,
            )))
            .expect("compass");
    }
    problem
}

fn offset_of(problem: &Problem) -> f64 {
    problem
        .values()
        .get::<HeadingOffset, 1>(OFFSET)
        .expect("offset")
        .0
        .angle()
}

fn methods() -> [Method; 3] {
    [
        Method::GaussNewton,
        Method::LevenbergMarquardt(LevenbergMarquardtParams::default()),
        Method::Dogleg(DoglegParams::default()),
    ]
}

fn tight() -> StoppingCriteria {
    StoppingCriteria {
        relative_error_tol: 1e-12,
        absolute_error_tol: 1e-14,
        ..StoppingCriteria::default()
    }
}

#[test]
fn noise_free_heading_offset_is_recovered_by_every_solver() {
    let poses = truth(12);
    let offset = 0.4;
    let kinds = [
        LinearSolverKind::Cholesky,
        LinearSolverKind::Ldlt,
        LinearSolverKind::Dense,
        LinearSolverKind::Qr,
    ];
    for method in methods() {
        for linear_solver in kinds {
            let mut problem = compass_problem(&poses, offset, false, 0);
            let options = SolverOptions {
                method,
                stopping: tight(),
                linear_solver,
                ..SolverOptions::default()
            };
            let report = optimize(&mut problem, &options).expect("solve");
            assert!(
                report.final_cost < 1e-12,
                "{method:?} {linear_solver:?}: {report:?}"
            );
            assert!(
                (offset_of(&problem) - offset).abs() < 1e-6,
                "{method:?} {linear_solver:?}: offset {}",
                offset_of(&problem)
            );
            for (i, p) in poses.iter().enumerate() {
                let estimate = *problem.values().get::<Se2, 3>(X(i as u64)).expect("pose");
                assert!(p.local(&estimate).norm() < 1e-6, "{method:?} pose {i}");
            }
        }
    }
}

#[test]
fn noisy_heading_offset_is_within_its_marginal_bounds_for_gn_and_lm() {
    let poses = truth(40);
    let offset = -0.7;
    let mut estimates = Vec::new();
    for method in [
        Method::GaussNewton,
        Method::LevenbergMarquardt(LevenbergMarquardtParams::default()),
    ] {
        let mut problem = compass_problem(&poses, offset, true, 11);
        let options = SolverOptions {
            method,
            stopping: tight(),
            ..SolverOptions::default()
        };
        let report = optimize(&mut problem, &options).expect("solve");
        assert!(report.converged, "{method:?}");
        let key = OFFSET;
        let sigma = marginal_covariances(&problem, &[key]).expect("marginal")[&key][(0, 0)].sqrt();
        // No worse than the one reading on the pose the prior fixes, no
        // better than 40 readings on exactly known headings.
        assert!(sigma < 0.02 && sigma > 0.02 / 40f64.sqrt(), "sigma {sigma}");
        let error = wrap_angle(offset_of(&problem) - offset);
        assert!(
            error.abs() < 4.0 * sigma,
            "{method:?}: error {error}, sigma {sigma}"
        );
        estimates.push(offset_of(&problem));
    }
    assert!((estimates[0] - estimates[1]).abs() < 1e-6);
}

/// Acoustic beacons at the corners of a field.
fn beacons() -> [Vector2<f64>; 4] {
    [
        Vector2::new(-5.0, -5.0),
        Vector2::new(15.0, -5.0),
        Vector2::new(15.0, 15.0),
        Vector2::new(-5.0, 15.0),
    ]
}

/// A drive with odometry and pseudo-ranges to the beacons through a clock
/// with `bias`, noise-free; no prior: the ranges fix the gauge. The
/// initial poses are shifted off the truth and the initial bias is zero.
fn clock_problem(poses: &[Se2], bias: f64) -> Problem {
    let mut values = Values::new();
    for (i, p) in poses.iter().enumerate() {
        values
            .insert(X(i as u64), p.compose(&Se2::new(0.3, -0.2, 0.05)))
            .expect("finite");
    }
    values.insert(CLOCK, ClockBias(0.0)).expect("finite");
    let mut problem = Problem::new(values);
    let odometry = Gaussian::from_sigmas([0.02, 0.02, 0.01]).expect("noise");
    let ranging = Gaussian::from_sigmas([0.05]).expect("noise");
    for (i, w) in poses.windows(2).enumerate() {
        problem
            .add_factor(Box::new(BinaryFactor::new(
                X(i as u64),
                X(i as u64 + 1),
                Between::new(w[0].between(&w[1])),
                odometry,
            )))
            .expect("odometry");
    }
    for (i, p) in poses.iter().enumerate() {
        for beacon in beacons() {
            let z = (p.translation - beacon).norm() + SOUND * bias;
            problem
                .add_factor(Box::new(BinaryFactor::new(
                    X(i as u64),
                    CLOCK,
                    PseudoRange { beacon, z },
                    ranging,
                )))
                .expect("range");
        }
    }
    problem
}

#[test]
fn clock_bias_is_recovered_jointly_with_the_poses() {
    let poses = truth(8);
    let bias = 0.012;
    for method in [
        Method::GaussNewton,
        Method::LevenbergMarquardt(LevenbergMarquardtParams::default()),
    ] {
        let mut problem = clock_problem(&poses, bias);
        let options = SolverOptions {
            method,
            stopping: tight(),
            gauge: Gauge::Error,
            ..SolverOptions::default()
        };
        let report = optimize(&mut problem, &options).expect("solve");
        assert!(report.anchored.is_empty());
        let estimate = problem.values().get::<ClockBias, 1>(CLOCK).expect("bias");
        assert!((estimate.0 - bias).abs() < 1e-9, "{method:?}: {estimate:?}");
        for (i, p) in poses.iter().enumerate() {
            let estimate = *problem.values().get::<Se2, 3>(X(i as u64)).expect("pose");
            assert!(p.local(&estimate).norm() < 1e-6, "{method:?} pose {i}");
        }
    }
}

#[test]
fn user_factor_jacobians_match_central_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let spread = Gaussian::from_sigmas([3.0, 3.0, 2.0]).expect("noise");
    for _ in 0..20 {
        let pose = Se2::exp(&spread.sample(&mut rng));
        let angle = spread.sample(&mut rng)[2];
        let offset = HeadingOffset(So2::from_angle(angle));
        let compass = BiasedCompass {
            z: wrap_angle(angle + 0.3),
        };
        let (_, jp, jb) = compass.evaluate(&pose, &offset);
        close(
            &jp,
            &numerical(|x: &Se2| compass.residual(x, &offset), &pose),
        );
        close(&jb, &numerical(|b| compass.residual(&pose, b), &offset));

        let clock = ClockBias(spread.sample(&mut rng)[0] * 1e-2);
        let range = PseudoRange {
            beacon: Vector2::new(7.0, -4.0),
            z: 10.0,
        };
        let (_, jp, jb) = range.evaluate(&pose, &clock);
        close(&jp, &numerical(|x: &Se2| range.residual(x, &clock), &pose));
        close(&jb, &numerical(|b| range.residual(&pose, b), &clock));

        let prior = ClockPrior(0.01);
        close(
            &prior.evaluate(&clock).1,
            &numerical(|b| prior.residual(b), &clock),
        );
    }
}

#[test]
fn marginal_of_a_user_variable_matches_the_dense_inverse() {
    let mut problem = compass_problem(&truth(10), 0.2, true, 3);
    optimize(&mut problem, &SolverOptions::default()).expect("solve");
    let keys = [OFFSET, X(4)];
    let marginals = marginal_covariances(&problem, &keys).expect("marginals");
    let (dense, starts) = dense_information(&problem, &keys).expect("dense");
    let inverse = dense.try_inverse().expect("invertible");
    for (key, (start, dim)) in keys.iter().zip(starts.iter().zip([1, 3])) {
        let block = inverse.view((*start, *start), (dim, dim));
        let marginal = &marginals[key];
        assert_eq!(marginal.shape(), (dim, dim));
        assert!(
            (marginal - block).abs().max() < 1e-9 * block.abs().max(),
            "{key}: {marginal} vs {block}"
        );
    }
}

#[test]
fn marginal_of_a_linear_user_problem_is_the_hand_computed_one() {
    // Two priors of sigma 0.1 and 0.2 on one bias: 1 / (1/0.01 + 1/0.04).
    let mut values = Values::new();
    values.insert(CLOCK, ClockBias(0.5)).expect("finite");
    let mut problem = Problem::new(values);
    for (z, sigma) in [(0.1, 0.1), (0.3, 0.2)] {
        problem
            .add_factor(Box::new(UnaryFactor::new(
                CLOCK,
                ClockPrior(z),
                Gaussian::from_sigmas([sigma]).expect("noise"),
            )))
            .expect("prior");
    }
    let report = optimize(&mut problem, &SolverOptions::default()).expect("solve");
    assert!(report.anchored.is_empty());
    let estimate = problem.values().get::<ClockBias, 1>(CLOCK).expect("bias");
    // Weighted mean (0.1 * 100 + 0.3 * 25) / 125.
    assert!((estimate.0 - 0.14).abs() < 1e-9, "{estimate:?}");
    let key = CLOCK;
    let marginals = marginal_covariances(&problem, &[key]).expect("marginal");
    assert!((marginals[&key][(0, 0)] - 1.0 / 125.0).abs() < 1e-12);
}

/// One pose with a prior, the compass offset with one reading, and the
/// clock bias, whose factors the caller adds.
fn small_problem() -> Problem {
    let mut values = Values::new();
    values
        .insert(X(0), Se2::new(1.0, 2.0, 0.3))
        .expect("finite");
    values
        .insert(OFFSET, HeadingOffset(So2::from_angle(0.0)))
        .expect("finite");
    values.insert(CLOCK, ClockBias(0.0)).expect("finite");
    let mut problem = Problem::new(values);
    problem
        .add_factor(Box::new(UnaryFactor::new(
            X(0),
            PosePrior::new(Se2::new(1.0, 2.0, 0.3)),
            Gaussian::from_sigmas([0.1; 3]).expect("noise"),
        )))
        .expect("prior");
    problem
        .add_factor(Box::new(BinaryFactor::new(
            X(0),
            OFFSET,
            BiasedCompass { z: 0.5 },
            Gaussian::from_sigmas([0.02]).expect("noise"),
        )))
        .expect("compass");
    problem
}

#[test]
fn a_user_variable_without_factors_is_named_as_unconstrained() {
    let mut problem = small_problem();
    let err = optimize(&mut problem, &SolverOptions::default()).expect_err("b0 is free");
    assert_eq!(err, SmootherError::Unconstrained { vars: vec![CLOCK] });
    assert_eq!(err.to_string(), "no factor constrains b0");
    assert_eq!(err.keys(), vec![CLOCK]);
    problem.fix(CLOCK).expect("known key");
    optimize(&mut problem, &SolverOptions::default()).expect("b0 held fixed");
    assert_eq!(
        problem.values().get::<ClockBias, 1>(CLOCK),
        Some(&ClockBias(0.0))
    );
    assert!((offset_of(&problem) - 0.2).abs() < 1e-6);
}

#[test]
fn an_undetermined_user_variable_is_named_as_rank_deficient() {
    for linear_solver in [
        LinearSolverKind::Cholesky,
        LinearSolverKind::Dense,
        LinearSolverKind::Qr,
    ] {
        let mut problem = small_problem();
        problem
            .add_factor(Box::new(BinaryFactor::new(
                X(0),
                CLOCK,
                BiasIgnored,
                Gaussian::from_sigmas([0.1]).expect("noise"),
            )))
            .expect("factor");
        let options = SolverOptions {
            method: Method::GaussNewton,
            linear_solver,
            ..SolverOptions::default()
        };
        let err = optimize(&mut problem, &options).expect_err("b0 is undetermined");
        assert_eq!(
            err,
            SmootherError::RankDeficient { vars: vec![CLOCK] },
            "{linear_solver:?}"
        );
        assert_eq!(err.to_string(), "the linear system is rank deficient at b0");
    }
}

#[test]
fn a_part_of_user_variables_only_is_not_anchored() {
    // Two clocks compared with each other and nothing else: their common
    // offset is free, and no gauge anchor hides it.
    let mut values = Values::new();
    values.insert(CLOCK, ClockBias(0.0)).expect("finite");
    values
        .insert(Key::new('b', 1), ClockBias(0.1))
        .expect("finite");
    let mut problem = Problem::new(values);
    problem
        .add_factor(Box::new(BinaryFactor::new(
            CLOCK,
            Key::new('b', 1),
            RelativeClock,
            Gaussian::from_sigmas([0.01]).expect("noise"),
        )))
        .expect("factor");
    for gauge in [Gauge::AnchorFirstPose, Gauge::Error] {
        let options = SolverOptions {
            method: Method::GaussNewton,
            gauge,
            ..SolverOptions::default()
        };
        let err = optimize(&mut problem, &options).expect_err("free offset");
        let SmootherError::RankDeficient { vars } = &err else {
            panic!("{err:?}");
        };
        assert_eq!(vars.len(), 1);
        assert!(matches!(vars[0], Key { tag: 'b', .. }));
    }
    problem.fix(CLOCK).expect("known");
    optimize(&mut problem, &SolverOptions::default()).expect("b0 held fixed");
    let b1 = problem.values().get::<ClockBias, 1>(Key::new('b', 1));
    assert!((b1.expect("b1").0).abs() < 1e-9);
}

#[test]
fn non_finite_user_values_are_rejected() {
    let mut values = Values::new();
    let err = values.insert(CLOCK, ClockBias(f64::NAN)).expect_err("NaN");
    assert_eq!(err, SmootherError::NonFiniteValue { var: CLOCK });
    assert_eq!(err.to_string(), "the value of b0 is NaN or infinite");
    assert!(values.is_empty());
    values.insert(CLOCK, ClockBias(1.0)).expect("finite");
    assert!(values.insert(CLOCK, ClockBias(f64::INFINITY)).is_err());
    assert_eq!(values.get::<ClockBias, 1>(CLOCK), Some(&ClockBias(1.0)));
}

#[test]
fn factors_on_wrong_missing_or_repeated_user_keys_are_rejected() {
    let mut problem = small_problem();
    let noise = Gaussian::from_sigmas([0.02]).expect("noise");
    // The clock bias has the offset's dimension but another type.
    let err = problem
        .add_factor(Box::new(BinaryFactor::new(
            X(0),
            CLOCK,
            BiasedCompass { z: 0.0 },
            noise,
        )))
        .expect_err("type");
    assert!(
        matches!(err, SmootherError::TypeMismatch { var, .. } if var == CLOCK),
        "{err:?}"
    );
    assert_eq!(err.to_string(), "factor #2 expects a different type for b0");
    // A pose where the clock is expected: another dimension.
    let err = problem
        .add_factor(Box::new(UnaryFactor::new(X(0), ClockPrior(0.0), noise)))
        .expect_err("dimension");
    assert!(
        matches!(err, SmootherError::TypeMismatch { var, .. } if var == X(0)),
        "{err:?}"
    );
    let err = problem
        .add_factor(Box::new(UnaryFactor::new(
            Key::new('b', 9),
            ClockPrior(0.0),
            noise,
        )))
        .expect_err("missing");
    assert_eq!(
        err.to_string(),
        "factor #2 refers to b9, which has no value"
    );
    let err = problem
        .add_factor(Box::new(BinaryFactor::new(
            CLOCK,
            CLOCK,
            RelativeClock,
            noise,
        )))
        .expect_err("repeated");
    assert!(
        matches!(err, SmootherError::RepeatedVariable { .. }),
        "{err:?}"
    );
    assert_eq!(problem.factors().len(), 2);
    assert_eq!(problem.factors()[1].keys(), vec![X(0), OFFSET]);
    assert_eq!(
        problem.fix(Key::new('q', 1)),
        Err(SmootherError::UnknownVariable(Key::new('q', 1)))
    );
}

/// The difference of two clock biases (seconds).
#[derive(Clone, Copy, Debug)]
struct RelativeClock;

impl BinaryResidual<1, 1, 1> for RelativeClock {
    type A = ClockBias;
    type B = ClockBias;
    fn evaluate(&self, a: &ClockBias, b: &ClockBias) -> (Vector1<f64>, Matrix1<f64>, Matrix1<f64>) {
        (
            Vector1::new(b.0 - a.0),
            Matrix1::new(-1.0),
            Matrix1::identity(),
        )
    }
}

#[test]
fn values_keep_every_variable_in_insertion_order() {
    let mut values = Values::new();
    values.insert(CLOCK, ClockBias(0.25)).expect("finite");
    values.insert(X(0), Se2::identity()).expect("finite");
    values
        .insert(OFFSET, HeadingOffset(So2::from_angle(0.1)))
        .expect("finite");
    values.insert(X(1), Vector2::new(1.0, 2.0)).expect("finite");
    assert_eq!(values.len(), 4);
    assert_eq!(
        values.keys().collect::<Vec<_>>(),
        vec![CLOCK, X(0), OFFSET, X(1)]
    );
    assert_eq!(values.slot(CLOCK), Some(0));
    assert_eq!(values.key_at(3), Some(X(1)));
    assert_eq!(values.key_at(4), None);
    assert_eq!(values.dim_at(0), Some(1));
    // The data view holds the pose-graph variables of built-in types only.
    assert_eq!(values.to_map().len(), 2);
    assert_eq!(values.value(CLOCK), None);
    // Typed reads check the type, built-in or user.
    assert_eq!(values.get::<ClockBias, 1>(CLOCK), Some(&ClockBias(0.25)));
    assert_eq!(values.get::<HeadingOffset, 1>(CLOCK), None);
    assert_eq!(values.get::<Se2, 3>(X(0)), Some(&Se2::identity()));
    assert_eq!(values.get::<Se2, 3>(X(1)), None);
    // One key space: `x0` is pose 0 whatever the spelling; letters are
    // case-sensitive.
    assert_eq!(Key::new('x', 0), X(0));
    assert!(!values.contains(Key::new('X', 0)));
    // Equality and copies see the user values.
    let mut other = values.clone();
    assert_eq!(other, values);
    other.insert(CLOCK, ClockBias(0.5)).expect("finite");
    assert_ne!(other, values);
    assert_eq!(values.get::<ClockBias, 1>(CLOCK), Some(&ClockBias(0.25)));
}

#[test]
fn set_values_replaces_user_variables_of_the_same_type_only() {
    let mut problem = small_problem();
    let mut update = Values::new();
    update.insert(CLOCK, ClockBias(2.0)).expect("finite");
    problem.set_values(&update).expect("same type");
    assert_eq!(
        problem.values().get::<ClockBias, 1>(CLOCK),
        Some(&ClockBias(2.0))
    );
    let mut wrong = Values::new();
    wrong
        .insert(CLOCK, HeadingOffset(So2::from_angle(0.0)))
        .expect("finite");
    assert!(matches!(
        problem.set_values(&wrong),
        Err(SmootherError::Initialisation(_))
    ));
    let mut unknown = Values::new();
    unknown
        .insert(Key::new('z', 3), ClockBias(0.0))
        .expect("finite");
    assert_eq!(
        problem.set_values(&unknown),
        Err(SmootherError::UnknownVariable(Key::new('z', 3)))
    );
    assert_eq!(
        problem.values().get::<ClockBias, 1>(CLOCK),
        Some(&ClockBias(2.0))
    );
}

/// The compass drive of [`compass_problem`] (noisy), as the steps an
/// online estimator sees them: each pose (and, at the first, the offset)
/// with its initial value, and the factors that reach it.
fn compass_steps(
    poses: &[Se2],
    offset: f64,
    seed: u64,
) -> Vec<(Values, Vec<Box<dyn GraphFactor>>)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let odometry = Gaussian::from_sigmas([0.02, 0.02, 0.01]).expect("noise");
    let compass = Gaussian::from_sigmas([0.02]).expect("noise");
    let mut steps = Vec::with_capacity(poses.len());
    for (i, p) in poses.iter().enumerate() {
        let (k, key) = (i as f64, X(i as u64));
        let mut values = Values::new();
        values
            .insert(key, p.compose(&Se2::new(0.05 * k, -0.03 * k, 0.02 * k)))
            .expect("finite");
        let mut factors: Vec<Box<dyn GraphFactor>> = Vec::new();
        if i == 0 {
            values
                .insert(OFFSET, HeadingOffset(So2::from_angle(0.0)))
                .expect("finite");
            factors.push(Box::new(UnaryFactor::new(
                key,
                PosePrior::new(*p),
                Gaussian::from_sigmas([1e-3; 3]).expect("noise"),
            )));
        } else {
            let z = poses[i - 1].between(p).retract(&odometry.sample(&mut rng));
            factors.push(Box::new(BinaryFactor::new(
                X(i as u64 - 1),
                key,
                Between::new(z),
                odometry,
            )));
        }
        let z = wrap_angle(p.theta() + offset + compass.sample(&mut rng)[0]);
        factors.push(Box::new(BinaryFactor::new(
            key,
            OFFSET,
            BiasedCompass { z },
            compass,
        )));
        steps.push((values, factors));
    }
    steps
}

#[test]
fn isam2_estimates_a_user_variable_online_as_batch_gauss_newton_does() {
    let poses = truth(12);
    for seed in [5, 6, 7] {
        // Online: one update per step, every update a full relinearisation.
        let mut isam = Isam2::new(Isam2Params::exact());
        for (values, factors) in compass_steps(&poses, 0.2, seed) {
            isam.update(factors, &values, &[]).expect("update");
        }
        for _ in 0..10 {
            isam.relinearize_all().expect("relinearise");
        }
        // Batch: the same variables and factors, added to a problem that
        // starts empty.
        let mut batch = Problem::new(Values::new());
        for (values, factors) in compass_steps(&poses, 0.2, seed) {
            batch.add_variables(&values).expect("new variables");
            for factor in factors {
                batch.add_factor(factor).expect("factor");
            }
        }
        let options = SolverOptions {
            method: Method::GaussNewton,
            stopping: tight(),
            ..SolverOptions::default()
        };
        let report = optimize(&mut batch, &options).expect("batch");
        // At the optimum to rounding: converged, or no step decreases the cost.
        assert!(
            matches!(
                report.termination,
                Termination::Converged | Termination::NoDecrease
            ),
            "seed {seed}: {:?}",
            report.termination
        );
        let estimate = isam.calculate_estimate();
        let online = estimate.get::<HeadingOffset, 1>(OFFSET).expect("offset");
        let offline = batch
            .values()
            .get::<HeadingOffset, 1>(OFFSET)
            .expect("offset");
        assert!(
            online.0.between(&offline.0).log()[0].abs() < 1e-9,
            "seed {seed}: {online:?} against {offline:?}"
        );
        assert!(
            (offline.0.angle() - 0.2).abs() < 0.05,
            "seed {seed}: {offline:?}"
        );
        for i in 0..poses.len() as u64 {
            let a = estimate.get::<Se2, 3>(X(i)).expect("pose");
            let b = batch.values().get::<Se2, 3>(X(i)).expect("pose");
            assert!(a.between(b).log().amax() < 1e-9, "seed {seed} x{i}");
        }
        // The offset's marginal from the Bayes tree equals the batch one.
        let tree = isam.marginal_covariance(OFFSET).expect("marginal");
        let sparse = marginal_covariances(&batch, &[OFFSET]).expect("marginal");
        let expected = &sparse[&OFFSET];
        assert!(
            (&tree - expected).amax() <= 1e-6 * expected.amax(),
            "seed {seed}: {tree} against {expected}"
        );
    }
}

//! Factors on any number of variables through `NaryResidual`: a
//! pseudo-range from a pose to a beacon whose position is estimated,
//! through a receiver clock with a bias (three variables of three types),
//! with its Jacobians checked against numerical differentiation and the
//! estimate against ground truth.

use diptych_geometry::{LieGroup, Se2};
use diptych_models::Gaussian;
use diptych_smoother::factor::{Jacobians, ResidualError, Vars};
use diptych_smoother::factors::{Between, PointPrior};
use diptych_smoother::{
    BinaryFactor, GraphFactor, Key, L, NaryFactor, NaryResidual, Problem, SmootherError,
    SolverOptions, UnaryFactor, Values, Variable, X, optimize,
};
use nalgebra::{DMatrix, Matrix1, Matrix1x2, Matrix1x3, SVector, Vector1, Vector2};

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

/// Speed of sound (m/s).
const SOUND: f64 = 343.0;
const CLOCK: Key = Key::new('b', 0);

/// `r = |t - l| + c b - z` (metres) for a pose with position `t`, a clock
/// bias `b` and a beacon at `l`. With `u = (t - l) / |t - l|`:
/// `dr/dpose = [u^T R, 0]` (`t` moves by `R [dx, dy]`), `dr/db = c`,
/// `dr/dl = -u^T`.
#[derive(Clone, Copy, Debug)]
struct PseudoRange {
    z: f64,
}

impl NaryResidual<1> for PseudoRange {
    fn evaluate(
        &self,
        vars: &Vars<'_>,
        jacobians: Option<&mut Jacobians<'_, 1>>,
    ) -> Result<Vector1<f64>, ResidualError> {
        let pose = vars.get::<Se2, 3>(0)?;
        let bias = vars.get::<ClockBias, 1>(1)?;
        let beacon = vars.get::<Vector2<f64>, 2>(2)?;
        let d = pose.translation - beacon;
        let u = d / d.norm();
        if let Some(j) = jacobians {
            let g = u.transpose() * pose.rotation.matrix();
            j.set(0, &Matrix1x3::new(g[0], g[1], 0.0))?;
            j.set(1, &Matrix1::new(SOUND))?;
            j.set(2, &Matrix1x2::new(-u.x, -u.y))?;
        }
        Ok(Vector1::new(d.norm() + SOUND * bias.0 - self.z))
    }
}

fn pseudo_range(pose: u64, beacon: u64, z: f64) -> Box<dyn GraphFactor> {
    Box::new(
        NaryFactor::new(
            PseudoRange { z },
            Gaussian::from_sigmas([0.05]).expect("noise"),
        )
        .with::<Se2, 3>(X(pose))
        .with::<ClockBias, 1>(CLOCK)
        .with::<Vector2<f64>, 2>(L(beacon)),
    )
}

/// The whitened residual and Jacobian of `factor` at `values`.
fn linearized(factor: &dyn GraphFactor, values: &Values) -> (Vec<f64>, DMatrix<f64>) {
    let slots: Vec<usize> = factor
        .keys()
        .iter()
        .map(|&k| values.slot(k).expect("present"))
        .collect();
    let cols: usize = factor.key_dims().iter().sum();
    let mut r = vec![0.0; factor.residual_dim()];
    let mut j = vec![0.0; factor.residual_dim() * cols];
    factor
        .linearize(values, &slots, &mut r, &mut j)
        .expect("linearize");
    (
        r,
        DMatrix::from_column_slice(factor.residual_dim(), cols, &j),
    )
}

/// The whitened residual of `factor` at `values`.
fn residual(factor: &dyn GraphFactor, values: &Values) -> f64 {
    linearized(factor, values).0[0]
}

/// `values` with the variable `key` of type `V` moved by `delta`.
fn moved<V: Variable<D>, const D: usize>(
    values: &Values,
    key: Key,
    delta: SVector<f64, D>,
) -> Values {
    let mut out = values.clone();
    let x = *values.get::<V, D>(key).expect("typed");
    out.insert(key, x.oplus(&delta)).expect("finite");
    out
}

#[test]
fn the_analytic_jacobians_match_central_differences() {
    let factor = pseudo_range(0, 3, 12.0);
    for (pose, bias, beacon) in [
        (Se2::new(1.0, -2.0, 0.4), 0.01, Vector2::new(9.0, 4.0)),
        (Se2::new(-3.0, 0.5, -2.1), -0.003, Vector2::new(-8.0, -6.0)),
    ] {
        let mut values = Values::new();
        values.insert(X(0), pose).expect("finite");
        values.insert(CLOCK, ClockBias(bias)).expect("finite");
        values.insert(L(3), beacon).expect("finite");
        let (_, analytic) = linearized(factor.as_ref(), &values);
        const H: f64 = 1e-6;
        let mut numerical = DMatrix::zeros(1, 6);
        for k in 0..3 {
            let mut d = SVector::<f64, 3>::zeros();
            d[k] = H;
            let plus = residual(factor.as_ref(), &moved::<Se2, 3>(&values, X(0), d));
            let minus = residual(factor.as_ref(), &moved::<Se2, 3>(&values, X(0), -d));
            numerical[(0, k)] = (plus - minus) / (2.0 * H);
        }
        let d = Vector1::new(H);
        let plus = residual(factor.as_ref(), &moved::<ClockBias, 1>(&values, CLOCK, d));
        let minus = residual(factor.as_ref(), &moved::<ClockBias, 1>(&values, CLOCK, -d));
        numerical[(0, 3)] = (plus - minus) / (2.0 * H);
        for k in 0..2 {
            let mut d = SVector::<f64, 2>::zeros();
            d[k] = H;
            let plus = residual(factor.as_ref(), &moved::<Vector2<f64>, 2>(&values, L(3), d));
            let minus = residual(
                factor.as_ref(),
                &moved::<Vector2<f64>, 2>(&values, L(3), -d),
            );
            numerical[(0, 4 + k)] = (plus - minus) / (2.0 * H);
        }
        let err = (&analytic - &numerical).amax();
        assert!(
            err < 1e-5 * (1.0 + numerical.amax()),
            "analytic {analytic} numerical {numerical}"
        );
    }
}

/// A drive of `n` poses, odometry between them, and noise-free
/// pseudo-ranges from every pose to four beacons through a clock with
/// `bias`; the beacons are variables held near their true positions by
/// priors (sigma 1 mm) and start 0.3 m off, the poses 0.2 m off, the bias
/// at zero.
fn ranging_problem(n: u64, bias: f64) -> (Problem, Vec<Se2>, Vec<Vector2<f64>>) {
    let beacons = vec![
        Vector2::new(-5.0, -5.0),
        Vector2::new(15.0, -5.0),
        Vector2::new(15.0, 15.0),
        Vector2::new(-5.0, 15.0),
    ];
    let step = Se2::new(0.8, 0.0, 0.15);
    let mut truth = vec![Se2::new(0.5, -1.0, 0.3)];
    for _ in 1..n {
        let last = truth[truth.len() - 1];
        truth.push(last.compose(&step));
    }
    let mut values = Values::new();
    for (i, p) in truth.iter().enumerate() {
        values
            .insert(X(i as u64), p.compose(&Se2::new(0.2, -0.1, 0.03)))
            .expect("finite");
    }
    values.insert(CLOCK, ClockBias(0.0)).expect("finite");
    let mut problem = Problem::new(values);
    // Beacons are added after the problem was created.
    let mut late = Values::new();
    for (j, b) in beacons.iter().enumerate() {
        late.insert(L(j as u64), b + Vector2::new(0.3, -0.3))
            .expect("finite");
    }
    problem.add_variables(&late).expect("new variables");
    for (j, b) in beacons.iter().enumerate() {
        problem
            .add_factor(Box::new(UnaryFactor::new(
                L(j as u64),
                PointPrior { z: *b },
                Gaussian::from_sigmas([1e-3; 2]).expect("noise"),
            )))
            .expect("beacon prior");
    }
    let odometry = Gaussian::from_sigmas([0.02, 0.02, 0.01]).expect("noise");
    for (i, w) in truth.windows(2).enumerate() {
        problem
            .add_factor(Box::new(BinaryFactor::new(
                X(i as u64),
                X(i as u64 + 1),
                Between::new(w[0].between(&w[1])),
                odometry,
            )))
            .expect("odometry");
    }
    for (i, p) in truth.iter().enumerate() {
        for (j, b) in beacons.iter().enumerate() {
            let z = (p.translation - b).norm() + SOUND * bias;
            problem
                .add_factor(pseudo_range(i as u64, j as u64, z))
                .expect("range");
        }
    }
    (problem, truth, beacons)
}

#[test]
fn ternary_ranges_recover_the_true_poses_bias_and_beacons() {
    for (n, bias) in [(6, 0.002), (10, -0.0015), (15, 0.004)] {
        let (mut problem, truth, beacons) = ranging_problem(n, bias);
        let report = optimize(&mut problem, &SolverOptions::default()).expect("solve");
        assert!(report.final_cost < 1e-12, "{}", report.final_cost);
        let values = problem.values();
        let estimated = values.get::<ClockBias, 1>(CLOCK).expect("bias").0;
        assert!(
            (estimated - bias).abs() < 1e-9,
            "{estimated} against {bias}"
        );
        for (i, p) in truth.iter().enumerate() {
            let e = values.get::<Se2, 3>(X(i as u64)).expect("pose");
            assert!(p.between(e).log().amax() < 1e-6, "x{i}");
        }
        for (j, b) in beacons.iter().enumerate() {
            let e = values.get::<Vector2<f64>, 2>(L(j as u64)).expect("beacon");
            assert!((e - b).amax() < 1e-6, "l{j}");
        }
    }
}

/// A residual that writes the block of its second variable with the
/// wrong width.
#[derive(Clone, Copy, Debug)]
struct WrongBlock;

impl NaryResidual<1> for WrongBlock {
    fn evaluate(
        &self,
        vars: &Vars<'_>,
        jacobians: Option<&mut Jacobians<'_, 1>>,
    ) -> Result<Vector1<f64>, ResidualError> {
        let bias = vars.get::<ClockBias, 1>(1)?;
        if let Some(j) = jacobians {
            j.set(1, &Matrix1x2::new(1.0, 0.0))?;
        }
        Ok(Vector1::new(bias.0))
    }
}

#[test]
fn a_variable_of_another_type_or_a_block_of_another_width_is_named() {
    let (mut problem, _, _) = ranging_problem(3, 0.0);
    // The beacon where the clock is expected.
    let err = problem
        .add_factor(Box::new(
            NaryFactor::new(
                PseudoRange { z: 1.0 },
                Gaussian::from_sigmas([0.05]).expect("noise"),
            )
            .with::<Se2, 3>(X(0))
            .with::<ClockBias, 1>(L(0))
            .with::<Vector2<f64>, 2>(L(1)),
        ))
        .expect_err("dimension");
    assert_eq!(
        err,
        SmootherError::TypeMismatch {
            factor: problem.factor_ref(problem.factors().len()),
            var: L(0)
        }
    );
    // The declared types match, the residual writes a 1x2 block for the
    // clock: the solve names the clock.
    problem
        .add_factor(Box::new(
            NaryFactor::new(WrongBlock, Gaussian::from_sigmas([1.0]).expect("noise"))
                .with::<Se2, 3>(X(0))
                .with::<ClockBias, 1>(CLOCK),
        ))
        .expect("added: only the residual is evaluated");
    let err = optimize(&mut problem, &SolverOptions::default()).expect_err("block");
    assert!(
        matches!(err, SmootherError::TypeMismatch { var, .. } if var == CLOCK),
        "{err:?}"
    );
}

//! The SE-Sync problem, its reduction, certificate and gradient against
//! dense computations built term by term from the objective.

mod common;

use common::random_graph;
use diptych_certify::problem::Poses;
use diptych_certify::rtr::riemannian_gradient;
use diptych_certify::stiefel::{horizontal, lambda_blocks, orthonormalise_rows, project, retract};
use diptych_certify::tangent::TangentSystem;
use diptych_certify::verify::{certificate_product, min_eigenpair, shifted_certificate_factors};
use diptych_certify::{CertifyError, Problem, random_rotations};
use diptych_core::{Factor, FactorKind, PoseGraph, Value, VarId};
use diptych_geometry::{Se2, Se3};
use faer::Mat;
use nalgebra::{DMatrix, Matrix3, Matrix6, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// The data matrix `M` over `[p; x]` (`n + dn`) of SE-Sync's objective, by
/// polarisation of the term-by-term cost restricted to one row of every
/// rotation and one coordinate of every translation.
fn dense_data_matrix(problem: &Problem) -> DMatrix<f64> {
    let (d, n) = (problem.dim(), problem.poses());
    let size = n + d * n;
    let q = |z: &[f64]| {
        let poses = Poses {
            d,
            rotations: (0..n)
                .map(|i| Mat::from_fn(d, d, |r, c| if r == 0 { z[n + d * i + c] } else { 0.0 }))
                .collect(),
            translations: (0..n)
                .map(|i| (0..d).map(|c| if c == 0 { z[i] } else { 0.0 }).collect())
                .collect(),
        };
        problem.cost(&poses)
    };
    let unit = |a: usize, b: Option<usize>| {
        let mut z = vec![0.0; size];
        z[a] += 1.0;
        if let Some(b) = b {
            z[b] += 1.0;
        }
        z
    };
    let diag: Vec<f64> = (0..size).map(|a| q(&unit(a, None))).collect();
    DMatrix::from_fn(size, size, |a, b| {
        if a == b {
            diag[a]
        } else {
            0.5 * (q(&unit(a, Some(b))) - diag[a] - diag[b])
        }
    })
}

/// `Q = M_xx - M_xp M_pp^-1 M_px` with translation 0 fixed, densely.
fn dense_q(problem: &Problem) -> DMatrix<f64> {
    let (d, n) = (problem.dim(), problem.poses());
    let m = dense_data_matrix(problem);
    let mpp = m.view((1, 1), (n - 1, n - 1)).into_owned();
    let mpx = m.view((1, n), (n - 1, d * n)).into_owned();
    let mxx = m.view((n, n), (d * n, d * n)).into_owned();
    let inv = mpp.try_inverse().unwrap();
    &mxx - mpx.transpose() * inv * &mpx
}

fn to_dense(m: &Mat<f64>) -> DMatrix<f64> {
    DMatrix::from_fn(m.nrows(), m.ncols(), |r, c| m[(r, c)])
}

fn random_point(problem: &Problem, r: usize, seed: u64) -> Mat<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut x = Mat::from_fn(problem.dim() * problem.poses(), r, |_, _| {
        StandardNormal.sample(&mut rng)
    });
    orthonormalise_rows(&mut x, problem.dim());
    x
}

fn random_tangent(problem: &Problem, x: &Mat<f64>, seed: u64) -> Mat<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let v = Mat::from_fn(x.nrows(), x.ncols(), |_, _| StandardNormal.sample(&mut rng));
    project(x.as_ref(), v.as_ref(), problem.dim())
}

fn max_abs(a: &DMatrix<f64>) -> f64 {
    a.iter().fold(0.0, |m, v| m.max(v.abs()))
}

#[test]
fn weights_follow_se_sync_formulas() {
    let mut info3 = Matrix6::zeros();
    let rot = [400.0, 400.0, 99.0];
    let tra = [1.0, 2.0, 4.0];
    for k in 0..3 {
        info3[(k, k)] = rot[k];
        info3[(k + 3, k + 3)] = tra[k];
    }
    let mut graph = PoseGraph::default();
    graph.factors.push(Factor {
        kind: FactorKind::Between3 {
            from: VarId::Pose(0),
            to: VarId::Pose(1),
            z: Se3::new(1.0, 0.0, 0.0, 0.1, 0.0, 0.0),
            information: info3,
        },
        line: Some(3),
    });
    let p = Problem::from_graph(&graph).unwrap();
    let e = &p.measurements()[0];
    let kappa = 3.0 / (2.0 * (1.0 / 400.0 + 1.0 / 400.0 + 1.0 / 99.0));
    let tau = 3.0 / (1.0 + 0.5 + 0.25);
    assert!((e.kappa - kappa).abs() < 1e-12 * kappa);
    assert!((e.tau - tau).abs() < 1e-12 * tau);

    let info2 = Matrix3::from_diagonal(&Vector3::new(10.0, 20.0, 50.0));
    let mut graph = PoseGraph::default();
    graph.factors.push(Factor {
        kind: FactorKind::Between2 {
            from: VarId::Pose(4),
            to: VarId::Pose(7),
            z: Se2::new(1.0, 2.0, 0.3),
            information: info2,
        },
        line: None,
    });
    let p = Problem::from_graph(&graph).unwrap();
    let e = &p.measurements()[0];
    assert!((e.tau - 2.0 / (0.1 + 0.05)).abs() < 1e-12);
    assert!((e.kappa - 50.0).abs() < 1e-12);
    assert_eq!(p.ids(), &[4, 7]);
}

#[test]
fn rejects_landmarks_disconnected_and_bad_information() {
    let mut graph = random_graph(2, 4, 0, 0.1, 0.05, 1);
    graph.factors.push(Factor {
        kind: FactorKind::Position2 {
            pose: VarId::Pose(0),
            landmark: VarId::Landmark(0),
            z: nalgebra::Vector2::new(1.0, 0.0),
            information: nalgebra::Matrix2::identity(),
        },
        line: Some(9),
    });
    let err = Problem::from_graph(&graph).err().unwrap();
    assert!(
        matches!(err, CertifyError::UnsupportedFactor { ref location, .. } if location == "line 9")
    );

    let mut graph = random_graph(2, 4, 0, 0.1, 0.05, 1);
    graph
        .values
        .insert(VarId::Pose(10), Value::Pose2(Se2::new(0.0, 0.0, 0.0)));
    assert!(matches!(
        Problem::from_graph(&graph),
        Err(CertifyError::Disconnected { components: 2 })
    ));

    let mut graph = random_graph(3, 4, 0, 0.1, 0.05, 1);
    if let FactorKind::Between3 { information, .. } = &mut graph.factors[1].kind {
        information[(4, 4)] = -1.0;
    }
    let err = Problem::from_graph(&graph).err().unwrap();
    assert!(
        matches!(err, CertifyError::BadMeasurement { ref location, .. } if location == "factor 1")
    );
}

#[test]
fn reduced_form_matches_dense_elimination() {
    for (d, seed) in [(2, 1), (3, 2)] {
        let graph = random_graph(d, 6, 4, 0.2, 0.1, seed);
        let problem = Problem::from_graph(&graph).unwrap();
        let dn = d * problem.poses();
        let q = dense_q(&problem);
        let identity = Mat::<f64>::identity(dn, dn);
        let ours = to_dense(&problem.q_product(identity.as_ref()));
        assert!(max_abs(&(&ours - &q)) < 1e-8 * max_abs(&q), "d = {d}");
    }
}

#[test]
fn objective_is_the_cost_with_optimal_translations() {
    for (d, seed) in [(2, 3), (3, 4)] {
        let graph = random_graph(d, 7, 5, 0.2, 0.1, seed);
        let problem = Problem::from_graph(&graph).unwrap();
        let rotations = random_rotations(d, problem.poses(), seed);
        let poses = problem.with_optimal_translations(rotations.clone());
        let direct = problem.cost(&poses);
        let reduced = problem.objective(problem.stack(&rotations).as_ref());
        assert!(
            (direct - reduced).abs() < 1e-9 * direct,
            "{direct} vs {reduced}"
        );
        // The translations are optimal: any change raises the cost.
        for k in 1..problem.poses() {
            for sign in [-1.0, 1.0] {
                let mut moved = poses.clone();
                moved.translations[k][0] += sign * 1e-3;
                assert!(problem.cost(&moved) > direct);
            }
        }
    }
}

#[test]
fn certificate_and_gradient_match_dense() {
    for (d, seed) in [(2, 5), (3, 6)] {
        let graph = random_graph(d, 6, 4, 0.2, 0.1, seed);
        let problem = Problem::from_graph(&graph).unwrap();
        let q = dense_q(&problem);
        let x = random_point(&problem, d + 1, seed);
        let xd = to_dense(&x);
        let qx = &q * &xd;
        // Lambda_i = sym((Q X)_i X_i^T); S = Q - blockdiag(Lambda).
        let mut s = q.clone();
        let mut lambda_x = DMatrix::zeros(xd.nrows(), xd.ncols());
        for i in 0..problem.poses() {
            let qxi = qx.rows(d * i, d).into_owned();
            let xi = xd.rows(d * i, d).into_owned();
            let li = 0.5 * (&qxi * xi.transpose() + &xi * qxi.transpose());
            for a in 0..d {
                for b in 0..d {
                    s[(d * i + a, d * i + b)] -= li[(a, b)];
                }
            }
            lambda_x.rows_mut(d * i, d).copy_from(&(&li * &xi));
        }
        let lambda = lambda_blocks(x.as_ref(), problem.q_product(x.as_ref()).as_ref(), d);
        let mut rng = ChaCha8Rng::seed_from_u64(seed + 100);
        let v = Mat::from_fn(x.nrows(), 1, |_, _| StandardNormal.sample(&mut rng));
        let sv = to_dense(&certificate_product(&problem, &lambda, v.as_ref()));
        let sv_dense = &s * to_dense(&v);
        assert!(max_abs(&(&sv - &sv_dense)) < 1e-8 * max_abs(&sv_dense));

        let grad = to_dense(&riemannian_gradient(&problem, x.as_ref()));
        let grad_dense = 2.0 * (&qx - &lambda_x);
        assert!(max_abs(&(&grad - &grad_dense)) < 1e-8 * max_abs(&grad_dense));

        // Directional derivative along a tangent vector, numerically.
        let t = random_tangent(&problem, &x, seed + 200);
        let h = 1e-6;
        let plus = retract(x.as_ref(), (&t * faer::Scale(h)).as_ref(), d);
        let minus = retract(x.as_ref(), (&t * faer::Scale(-h)).as_ref(), d);
        let numeric =
            (problem.objective(plus.as_ref()) - problem.objective(minus.as_ref())) / (2.0 * h);
        let analytic: f64 = grad
            .iter()
            .zip(to_dense(&t).iter())
            .map(|(a, b)| a * b)
            .sum();
        assert!(
            (numeric - analytic).abs() < 1e-5 * analytic.abs().max(1.0),
            "{numeric} vs {analytic}"
        );
    }
}

#[test]
fn cholesky_test_and_lanczos_agree_with_dense_eigenvalues() {
    for (d, seed) in [(2, 7), (3, 8)] {
        let graph = random_graph(d, 8, 6, 0.2, 0.1, seed);
        let problem = Problem::from_graph(&graph).unwrap();
        let q = dense_q(&problem);
        let x = random_point(&problem, d, seed);
        let lambda = lambda_blocks(x.as_ref(), problem.q_product(x.as_ref()).as_ref(), d);
        let dn = d * problem.poses();
        let mut s = q.clone();
        for i in 0..problem.poses() {
            for a in 0..d {
                for b in 0..d {
                    s[(d * i + a, d * i + b)] -= lambda[(i * d + a) * d + b];
                }
            }
        }
        let eig = s.clone().symmetric_eigen();
        let lambda_min = eig.eigenvalues.min();
        assert!(lambda_min < 0.0, "a random point is not optimal");
        let margin = 1e-6 * max_abs(&s);
        assert!(shifted_certificate_factors(
            &problem,
            &lambda,
            -lambda_min + margin
        ));
        assert!(!shifted_certificate_factors(
            &problem,
            &lambda,
            -lambda_min - margin
        ));

        let pair = min_eigenpair(&problem, &lambda, 1e-9, dn, 4, seed);
        assert!(
            (pair.value - lambda_min).abs() < 1e-7 * max_abs(&s),
            "{} vs {lambda_min}",
            pair.value
        );
        let v = DMatrix::from_fn(dn, 1, |r, _| pair.vector[(r, 0)]);
        let residual = &s * &v - lambda_min * &v;
        assert!(residual.norm() < 1e-5 * max_abs(&s));
    }
}

fn random_skew(r: usize, seed: u64) -> Mat<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let a: Mat<f64> = Mat::from_fn(r, r, |_, _| StandardNormal.sample(&mut rng));
    Mat::from_fn(r, r, |p, q| a[(p, q)] - a[(q, p)])
}

fn mat_max_abs(a: &Mat<f64>) -> f64 {
    max_abs(&to_dense(a))
}

#[test]
fn tangent_preconditioner_inverts_q_on_the_tangent_space() {
    for (d, r, seed) in [(2, 2, 31), (2, 3, 32), (3, 3, 33), (3, 4, 34), (3, 5, 35)] {
        let graph = random_graph(d, 7, 5, 0.2, 0.1, seed);
        let problem = Problem::from_graph(&graph).unwrap();
        let mu = 1e-3;
        let q =
            dense_q(&problem) + DMatrix::identity(d * problem.poses(), d * problem.poses()) * mu;
        let x = random_point(&problem, r, seed);
        let v = random_tangent(&problem, &x, seed + 1);
        let system = TangentSystem::new(&problem, r).unwrap();
        let factor = system.factor(&problem, x.as_ref(), mu).unwrap();
        let z = factor.apply(v.as_ref());
        // Tangent at x.
        let off = &project(x.as_ref(), z.as_ref(), d) - &z;
        assert!(
            mat_max_abs(&off) < 1e-10 * mat_max_abs(&z),
            "d = {d}, r = {r}"
        );
        // P_X((Q + mu I) Z) = V, with Q from the term-by-term cost.
        let qz = &q * to_dense(&z);
        let qz = Mat::from_fn(qz.nrows(), qz.ncols(), |a, b| qz[(a, b)]);
        let back = project(x.as_ref(), qz.as_ref(), d);
        let err = &back - &v;
        assert!(
            mat_max_abs(&err) < 1e-7 * mat_max_abs(&v),
            "d = {d}, r = {r}"
        );
    }
}

#[test]
fn horizontal_part_is_orthogonal_to_the_symmetry_directions() {
    for (d, r, seed) in [(2, 2, 41), (2, 4, 42), (3, 3, 43), (3, 5, 44)] {
        let graph = random_graph(d, 6, 4, 0.2, 0.1, seed);
        let problem = Problem::from_graph(&graph).unwrap();
        let x = random_point(&problem, r, seed);
        // f is constant along X exp(t Omega): those directions are vertical.
        let omega = random_skew(r, seed + 1);
        let vertical = &x * &omega;
        let h = 1e-5;
        let plus = retract(x.as_ref(), (&vertical * faer::Scale(h)).as_ref(), d);
        let minus = retract(x.as_ref(), (&vertical * faer::Scale(-h)).as_ref(), d);
        let slope =
            (problem.objective(plus.as_ref()) - problem.objective(minus.as_ref())) / (2.0 * h);
        assert!(
            slope.abs() < 1e-6 * problem.objective(x.as_ref()),
            "{slope}"
        );
        assert!(mat_max_abs(&horizontal(x.as_ref(), vertical.as_ref())) < 1e-10);
        let v = random_tangent(&problem, &x, seed + 2);
        let hv = horizontal(x.as_ref(), v.as_ref());
        for s in 0..3 {
            let w = &x * &random_skew(r, seed + 10 + s);
            let dot: f64 = to_dense(&hv)
                .iter()
                .zip(to_dense(&w).iter())
                .map(|(a, b)| a * b)
                .sum();
            assert!(dot.abs() < 1e-10 * mat_max_abs(&v) * mat_max_abs(&w) * x.nrows() as f64);
        }
        // A projection: idempotent, and what it removes is vertical.
        assert!(mat_max_abs(&(&horizontal(x.as_ref(), hv.as_ref()) - &hv)) < 1e-10);
        let removed = &v - &hv;
        assert!(mat_max_abs(&horizontal(x.as_ref(), removed.as_ref())) < 1e-10);
    }
}

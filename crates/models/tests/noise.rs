//! Gaussian noise models: views, validation, whitening, sampling, density.

use diptych_models::{Gaussian, NoiseError};
use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector2, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_spd(rng: &mut ChaCha8Rng) -> Matrix3<f64> {
    let a = Matrix3::from_fn(|_, _| rng.random_range(-1.0..1.0));
    a * a.transpose() + Matrix3::identity() * 0.1
}

fn assert_close<const R: usize, const C: usize>(
    a: &SMatrix<f64, R, C>,
    b: &SMatrix<f64, R, C>,
    tol: f64,
) {
    assert!((a - b).amax() < tol, "\n{a}\n!=\n{b}\n(tol {tol})");
}

fn assert_views_consistent(g: &Gaussian<3>) {
    let r = g.sqrt_information();
    assert_close(
        &(g.covariance() * g.information()),
        &Matrix3::identity(),
        1e-9,
    );
    assert_close(&(r.transpose() * r), g.information(), 1e-9);
    assert_eq!(
        r.lower_triangle() - Matrix3::from_diagonal(&r.diagonal()),
        Matrix3::zeros()
    );
}

#[test]
fn every_constructor_gives_consistent_views() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for _ in 0..20 {
        let cov = random_spd(&mut rng);
        let from_cov = Gaussian::from_covariance(cov).expect("spd");
        assert_views_consistent(&from_cov);
        assert_close(from_cov.covariance(), &cov, 1e-12);

        let info = cov.try_inverse().expect("invertible");
        let from_info = Gaussian::from_information(info).expect("spd");
        assert_views_consistent(&from_info);
        assert_close(from_info.covariance(), &cov, 1e-8);

        let rotation = nalgebra::Rotation3::from_euler_angles(0.3, -0.2, 1.1).into_inner();
        let non_triangular_root = rotation * from_cov.sqrt_information();
        let from_root = Gaussian::from_sqrt_information(non_triangular_root).expect("invertible");
        assert_views_consistent(&from_root);
        assert_close(from_root.information(), from_cov.information(), 1e-8);
    }
}

#[test]
fn sigmas_and_isotropic_are_diagonal() {
    let g = Gaussian::from_sigmas([0.5, 2.0, 0.1]).expect("positive sigmas");
    assert_close(
        g.covariance(),
        &Matrix3::from_diagonal(&Vector3::new(0.25, 4.0, 0.01)),
        1e-15,
    );
    assert_close(
        g.sqrt_information(),
        &Matrix3::from_diagonal(&Vector3::new(2.0, 0.5, 10.0)),
        1e-12,
    );
    let iso = Gaussian::<2>::isotropic(3.0).expect("positive sigma");
    assert_close(iso.information(), &(Matrix2::identity() / 9.0), 1e-15);
}

#[test]
fn invalid_matrices_are_rejected_with_the_reason() {
    let mut nan = Matrix2::identity();
    nan[(0, 1)] = f64::NAN;
    nan[(1, 0)] = f64::NAN;
    assert_eq!(Gaussian::from_covariance(nan), Err(NoiseError::NonFinite));
    assert_eq!(Gaussian::from_information(nan), Err(NoiseError::NonFinite));
    assert_eq!(
        Gaussian::from_sqrt_information(nan),
        Err(NoiseError::NonFinite)
    );
    let infinite = Matrix2::new(f64::INFINITY, 0.0, 0.0, 1.0);
    assert_eq!(
        Gaussian::from_covariance(infinite),
        Err(NoiseError::NonFinite)
    );

    let asymmetric = Matrix2::new(2.0, 0.5, 0.4, 2.0);
    assert_eq!(
        Gaussian::from_covariance(asymmetric),
        Err(NoiseError::NotSymmetric)
    );
    assert_eq!(
        Gaussian::from_information(asymmetric),
        Err(NoiseError::NotSymmetric)
    );

    let indefinite = Matrix2::new(1.0, 2.0, 2.0, 1.0);
    assert_eq!(
        Gaussian::from_covariance(indefinite),
        Err(NoiseError::NotPositiveDefinite)
    );
    assert_eq!(
        Gaussian::from_information(indefinite),
        Err(NoiseError::NotPositiveDefinite)
    );
    let singular = Matrix2::new(1.0, 1.0, 1.0, 1.0);
    assert_eq!(
        Gaussian::from_covariance(singular),
        Err(NoiseError::NotPositiveDefinite)
    );
    assert_eq!(
        Gaussian::from_covariance(Matrix2::zeros()),
        Err(NoiseError::NotPositiveDefinite)
    );
    assert_eq!(
        Gaussian::from_sqrt_information(Matrix2::new(1.0, 2.0, 0.0, 0.0)),
        Err(NoiseError::NotPositiveDefinite)
    );

    assert_eq!(
        Gaussian::from_sigmas([1.0, 0.0]),
        Err(NoiseError::NotPositiveDefinite)
    );
    assert_eq!(
        Gaussian::from_sigmas([1.0, -1.0]),
        Err(NoiseError::NotPositiveDefinite)
    );
    assert_eq!(
        Gaussian::from_sigmas([f64::NAN, 1.0]),
        Err(NoiseError::NonFinite)
    );
    assert_eq!(
        Gaussian::<3>::isotropic(f64::INFINITY),
        Err(NoiseError::NonFinite)
    );
}

#[test]
fn asymmetry_within_the_relative_tolerance_is_accepted() {
    let nearly = Matrix2::new(1e6, 1.0, 1.0 + 1e-4, 1e6);
    let g = Gaussian::from_covariance(nearly).expect("asymmetry 1e-10 relative");
    assert_eq!(g.covariance(), &g.covariance().transpose());
    let beyond = Matrix2::new(1e6, 1.0, 1.0 + 1e-2, 1e6);
    assert_eq!(
        Gaussian::from_covariance(beyond),
        Err(NoiseError::NotSymmetric)
    );
}

fn sample_covariance<const D: usize>(
    samples: &[SVector<f64, D>],
) -> (SVector<f64, D>, SMatrix<f64, D, D>) {
    let n = samples.len() as f64;
    let mean = samples.iter().sum::<SVector<f64, D>>() / n;
    let cov = samples
        .iter()
        .map(|s| (s - mean) * (s - mean).transpose())
        .sum::<SMatrix<f64, D, D>>()
        / (n - 1.0);
    (mean, cov)
}

/// 20000 draws: the standard error of a unit-variance covariance entry is
/// about sqrt(2 / 20000) = 0.01, so a 0.05 tolerance is five standard errors.
#[test]
fn samples_have_the_covariance_and_whiten_to_unit_covariance() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let cov = random_spd(&mut rng);
    let g = Gaussian::from_covariance(cov).expect("spd");
    let samples: Vec<Vector3<f64>> = (0..20_000).map(|_| g.sample(&mut rng)).collect();
    let whitened: Vec<Vector3<f64>> = samples.iter().map(|s| g.whiten(s)).collect();
    let (mean, white_cov) = sample_covariance(&whitened);
    assert!(mean.amax() < 0.05, "whitened mean {mean}");
    assert_close(&white_cov, &Matrix3::identity(), 0.05);
    let (_, raw_cov) = sample_covariance(&samples);
    let scale = cov.amax();
    assert_close(&(raw_cov / scale), &(cov / scale), 0.05);
}

/// A covariance that is singular because two directions are perfectly
/// correlated: its square root reproduces it, and every draw keeps the
/// correlation (`x == y`) rather than sampling the diagonal.
#[test]
fn semidefinite_sampling_keeps_correlations() {
    use diptych_models::noise::{sample_semidefinite, sqrt_semidefinite};
    let correlated = Matrix3::new(1.0, 1.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.25);
    let root = sqrt_semidefinite(&correlated);
    assert_close(&(root * root.transpose()), &correlated, 1e-12);
    let spd = random_spd(&mut ChaCha8Rng::seed_from_u64(3));
    let cholesky = sqrt_semidefinite(&spd);
    assert_close(&(cholesky * cholesky.transpose()), &spd, 1e-12);
    assert_eq!(
        cholesky[(0, 1)],
        0.0,
        "lower triangular for a definite covariance"
    );
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let samples: Vec<Vector3<f64>> = (0..20_000)
        .map(|_| sample_semidefinite(&correlated, &mut rng))
        .collect();
    for s in &samples {
        assert!((s.x - s.y).abs() < 1e-6, "{s}");
    }
    let (_, cov) = sample_covariance(&samples);
    assert_close(&cov, &correlated, 0.05);
    let nan = Matrix3::from_element(f64::NAN);
    assert_eq!(sample_semidefinite(&nan, &mut rng), Vector3::zeros());
}

#[test]
fn mahalanobis_and_whitened_jacobian_agree_with_the_information() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let g = Gaussian::from_covariance(random_spd(&mut rng)).expect("spd");
    let r = Vector3::new(0.3, -1.2, 0.7);
    let direct = (r.transpose() * g.information() * r)[0];
    assert!((g.mahalanobis_squared(&r) - direct).abs() < 1e-9 * direct.max(1.0));
    let j = SMatrix::<f64, 3, 2>::new(1.0, 2.0, -0.5, 0.0, 3.0, 1.5);
    let wj = g.whiten_jacobian(&j);
    assert_close(
        &(wj.transpose() * wj),
        &(j.transpose() * g.information() * j),
        1e-9,
    );
}

#[test]
fn log_density_matches_the_closed_form() {
    let sigma = 0.7;
    let g1 = Gaussian::<1>::isotropic(sigma).expect("positive sigma");
    let x = 1.3;
    let expected = -0.5 * (x / sigma).powi(2) - (sigma * std::f64::consts::TAU.sqrt()).ln();
    assert!((g1.log_density(&SVector::<f64, 1>::new(x)) - expected).abs() < 1e-12);

    let cov = Matrix2::new(2.0, 0.6, 0.6, 0.5);
    let g2 = Gaussian::from_covariance(cov).expect("spd");
    let r = Vector2::new(0.4, -0.9);
    let quadratic = (r.transpose() * cov.try_inverse().expect("invertible") * r)[0];
    let expected = -0.5 * quadratic - (std::f64::consts::TAU * cov.determinant().sqrt()).ln();
    assert!((g2.log_density(&r) - expected).abs() < 1e-12);
}

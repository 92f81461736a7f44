//! Gaussian noise models with covariance, information and square-root
//! information views.

use nalgebra::{Cholesky, Matrix3, SMatrix, SVector, Vector3};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// Why a matrix cannot be a Gaussian's covariance or information.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NoiseError {
    /// An entry is NaN or infinite.
    #[error("matrix has a NaN or infinite entry")]
    NonFinite,
    /// The matrix is not symmetric (relative tolerance 1e-9).
    #[error("matrix is not symmetric")]
    NotSymmetric,
    /// The matrix is not positive definite.
    #[error("matrix is not positive definite")]
    NotPositiveDefinite,
}

/// A zero-mean Gaussian on `R^D`.
///
/// `sqrt_information` is the upper-triangular `R` with `R^T R = information`,
/// so that whitening a residual `r` gives `R r`, whose squared norm is the
/// Mahalanobis distance `r^T information r`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Gaussian<const D: usize> {
    covariance: SMatrix<f64, D, D>,
    information: SMatrix<f64, D, D>,
    sqrt_information: SMatrix<f64, D, D>,
}

impl<const D: usize> Gaussian<D> {
    /// From a covariance matrix `Sigma`.
    ///
    /// `Sigma` must be finite, symmetric (relative tolerance 1e-9 of its
    /// largest entry) and positive definite (checked by Cholesky).
    pub fn from_covariance(covariance: SMatrix<f64, D, D>) -> Result<Self, NoiseError> {
        let covariance = validated_symmetric(&covariance)?;
        let information = spd_inverse(&covariance)?;
        let sqrt_information = upper_cholesky_factor(&information)?;
        Ok(Self {
            covariance,
            information,
            sqrt_information,
        })
    }

    /// From an information (inverse covariance) matrix `Omega`, validated as
    /// in [`Gaussian::from_covariance`].
    pub fn from_information(information: SMatrix<f64, D, D>) -> Result<Self, NoiseError> {
        let information = validated_symmetric(&information)?;
        let sqrt_information = upper_cholesky_factor(&information)?;
        let covariance = spd_inverse(&information)?;
        Ok(Self {
            covariance,
            information,
            sqrt_information,
        })
    }

    /// From a square-root information matrix `R` with `R^T R = Omega`.
    ///
    /// `R` need not be triangular; it must be finite and invertible. The
    /// stored factor is the upper-triangular Cholesky factor of `R^T R`, so
    /// [`Gaussian::sqrt_information`] may differ from `R` by a rotation.
    pub fn from_sqrt_information(sqrt_information: SMatrix<f64, D, D>) -> Result<Self, NoiseError> {
        if !all_finite(&sqrt_information) {
            return Err(NoiseError::NonFinite);
        }
        let information = sqrt_information.transpose() * sqrt_information;
        Self::from_information(information)
    }

    /// Independent components with standard deviations `sigmas` (each finite
    /// and strictly positive).
    pub fn from_sigmas(sigmas: [f64; D]) -> Result<Self, NoiseError> {
        if sigmas.iter().any(|s| !s.is_finite()) {
            return Err(NoiseError::NonFinite);
        }
        if sigmas.iter().any(|&s| s <= 0.0) {
            return Err(NoiseError::NotPositiveDefinite);
        }
        let variances = SVector::<f64, D>::from_iterator(sigmas.iter().map(|s| s * s));
        Self::from_covariance(SMatrix::from_diagonal(&variances))
    }

    /// Independent components sharing one standard deviation `sigma`.
    pub fn isotropic(sigma: f64) -> Result<Self, NoiseError> {
        Self::from_sigmas([sigma; D])
    }

    /// The covariance `Sigma`.
    pub fn covariance(&self) -> &SMatrix<f64, D, D> {
        &self.covariance
    }

    /// The information `Omega = Sigma^-1`.
    pub fn information(&self) -> &SMatrix<f64, D, D> {
        &self.information
    }

    /// The upper-triangular square-root information `R`, `R^T R = Omega`.
    pub fn sqrt_information(&self) -> &SMatrix<f64, D, D> {
        &self.sqrt_information
    }

    /// Whitened residual `R r`: unit covariance if `r` has covariance `Sigma`.
    pub fn whiten(&self, r: &SVector<f64, D>) -> SVector<f64, D> {
        self.sqrt_information * r
    }

    /// Whitened Jacobian `R J` of a residual with Jacobian `J` (`D x C`).
    pub fn whiten_jacobian<const C: usize>(
        &self,
        jacobian: &SMatrix<f64, D, C>,
    ) -> SMatrix<f64, D, C> {
        self.sqrt_information * jacobian
    }

    /// Squared Mahalanobis distance `r^T Omega r = |R r|^2`.
    pub fn mahalanobis_squared(&self, r: &SVector<f64, D>) -> f64 {
        self.whiten(r).norm_squared()
    }

    /// Draws a zero-mean sample with covariance `Sigma`.
    ///
    /// Uses `x = R^-1 n` with `n` standard normal: `R^-1` is a triangular
    /// square root of the covariance (`R^-1 R^-T = Sigma`), so no
    /// factorisation is needed per draw.
    pub fn sample<G: Rng + ?Sized>(&self, rng: &mut G) -> SVector<f64, D> {
        let standard = standard_normal_vector::<D, G>(rng);
        self.sqrt_information
            .solve_upper_triangular(&standard)
            .unwrap_or_else(SVector::zeros)
    }

    /// Natural logarithm of the density at `r`:
    /// `-0.5 (D ln(2 pi) + ln det Sigma + r^T Omega r)`.
    pub fn log_density(&self, r: &SVector<f64, D>) -> f64 {
        let log_det_information: f64 = 2.0 * self.sqrt_information.diagonal().map(f64::ln).sum();
        let dimension = D as f64;
        -0.5 * (dimension * std::f64::consts::TAU.ln() - log_det_information
            + self.mahalanobis_squared(r))
    }
}

/// One standard normal draw.
pub fn standard_normal<G: Rng + ?Sized>(rng: &mut G) -> f64 {
    StandardNormal.sample(rng)
}

/// A vector of `D` independent standard normal draws, in index order.
pub fn standard_normal_vector<const D: usize, G: Rng + ?Sized>(rng: &mut G) -> SVector<f64, D> {
    SVector::from_fn(|_, _| standard_normal(rng))
}

/// A square root `L` with `L L^T = covariance` of a 3x3 covariance that may
/// be only positive semi-definite (for instance zero in some directions, or
/// perfectly correlated): the lower Cholesky factor of its symmetric part
/// when that is positive definite, otherwise `V sqrt(max(Lambda, 0))` from
/// its symmetric eigendecomposition (negative eigenvalues clamped to zero),
/// which keeps every correlation. A covariance with a NaN or infinite entry
/// gives zero.
pub fn sqrt_semidefinite(covariance: &Matrix3<f64>) -> Matrix3<f64> {
    if !all_finite(covariance) {
        return Matrix3::zeros();
    }
    let symmetric = (covariance + covariance.transpose()) * 0.5;
    if let Some(cholesky) = symmetric.cholesky() {
        return cholesky.l();
    }
    let eigen = symmetric.symmetric_eigen();
    let scales = eigen.eigenvalues.map(|l| l.max(0.0).sqrt());
    eigen.eigenvectors * Matrix3::from_diagonal(&scales)
}

/// Draws a zero-mean sample with a 3x3 covariance that may be only positive
/// semi-definite, as carried by an odometry control or a proposal
/// distribution: `L n` with `L` of [`sqrt_semidefinite`] and `n` standard
/// normal (three draws).
pub fn sample_semidefinite<G: Rng + ?Sized>(
    covariance: &Matrix3<f64>,
    rng: &mut G,
) -> Vector3<f64> {
    sqrt_semidefinite(covariance) * standard_normal_vector::<3, G>(rng)
}

fn all_finite<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> bool {
    m.iter().all(|x| x.is_finite())
}

/// Checks finiteness and symmetry; returns the exactly symmetrised matrix.
fn validated_symmetric<const D: usize>(
    m: &SMatrix<f64, D, D>,
) -> Result<SMatrix<f64, D, D>, NoiseError> {
    if !all_finite(m) {
        return Err(NoiseError::NonFinite);
    }
    let scale = m.amax();
    let asymmetry = (m - m.transpose()).amax();
    if asymmetry > 1e-9 * scale {
        return Err(NoiseError::NotSymmetric);
    }
    Ok((m + m.transpose()) * 0.5)
}

/// Inverse of a symmetric positive-definite matrix, symmetrised.
fn spd_inverse<const D: usize>(m: &SMatrix<f64, D, D>) -> Result<SMatrix<f64, D, D>, NoiseError> {
    let inverse = Cholesky::new(*m)
        .ok_or(NoiseError::NotPositiveDefinite)?
        .inverse();
    if !all_finite(&inverse) {
        return Err(NoiseError::NotPositiveDefinite);
    }
    Ok((inverse + inverse.transpose()) * 0.5)
}

/// Upper-triangular `R` with `R^T R = m`.
fn upper_cholesky_factor<const D: usize>(
    m: &SMatrix<f64, D, D>,
) -> Result<SMatrix<f64, D, D>, NoiseError> {
    let lower = Cholesky::new(*m)
        .ok_or(NoiseError::NotPositiveDefinite)?
        .unpack();
    let upper = lower.transpose();
    if !all_finite(&upper) || upper.diagonal().iter().any(|&d| d <= 0.0) {
        return Err(NoiseError::NotPositiveDefinite);
    }
    Ok(upper)
}

//! Normalised estimation error squared (NEES) and its chi-square band
//! (Bar-Shalom, Li and Kirubarajan 2001, section 5.4).

use crate::MetricError;
use diptych_geometry::{LieGroup, Se2, Se3};
use diptych_models::chi2_quantile;
use nalgebra::{DMatrix, Matrix3, Matrix6, SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// Smallest ratio of the extreme eigenvalues of a covariance's correlation
/// matrix `D^-1/2 P D^-1/2` (`D = diag P`) for which [`nees`] solves with
/// `P`: below it the solve is dominated by round-off (relative error about
/// `1e-16 / ratio`), so the NEES would be a number without meaning.
pub const MIN_CORRELATION_CONDITION: f64 = 1e-10;

/// `e^T P^-1 e` for an error `e` and covariance `P` (by Cholesky).
///
/// Errors: a non-finite entry; `P` not symmetric (relative 1e-9) or not
/// positive definite ([`MetricError::NotPositiveDefinite`]); `P` positive
/// definite but numerically singular: the smallest eigenvalue of its
/// correlation matrix below [`MIN_CORRELATION_CONDITION`] times the largest
/// ([`MetricError::Degenerate`]; the correlation matrix makes the test
/// independent of the units of the components).
pub fn nees<const D: usize>(
    error: &SVector<f64, D>,
    covariance: &SMatrix<f64, D, D>,
) -> Result<f64, MetricError> {
    if !error.iter().chain(covariance.iter()).all(|v| v.is_finite()) {
        return Err(MetricError::NonFinite("error or covariance"));
    }
    let asymmetry = (covariance - covariance.transpose()).amax();
    if asymmetry > 1e-9 * covariance.amax() {
        return Err(MetricError::NotPositiveDefinite);
    }
    let cholesky = covariance
        .cholesky()
        .ok_or(MetricError::NotPositiveDefinite)?;
    let scale = covariance.diagonal().map(|v| 1.0 / v.sqrt());
    let correlation = DMatrix::from_fn(D, D, |i, j| covariance[(i, j)] * scale[i] * scale[j]);
    let eigenvalues = correlation.symmetric_eigenvalues();
    if eigenvalues.min() < MIN_CORRELATION_CONDITION * eigenvalues.max() {
        return Err(MetricError::Degenerate(
            "covariance is numerically singular",
        ));
    }
    Ok(error.dot(&cholesky.solve(error)))
}

/// Whether a covariance estimated from a weighted sample is too poorly
/// determined to score: `effective_samples` (Kish's `1 / sum w_i^2` of the
/// normalised weights) below `dof + 1`, the fewest equally weighted points
/// whose sample covariance has full rank in `dof` dimensions. A particle
/// filter whose weight sits on fewer particles than that has, in effect, no
/// covariance in some direction, and its NEES there measures the weights of
/// negligible particles rather than the filter's belief.
pub fn sample_covariance_is_degenerate(effective_samples: f64, dof: usize) -> bool {
    effective_samples.is_nan() || effective_samples < (dof + 1) as f64
}

/// NEES of an SE2 pose: `e = Log(estimate^-1 truth)` (right tangent
/// `[x, y, theta]` at the estimate, the convention of
/// `Estimate::pose_covariance`), `nees = e^T P^-1 e`. Dof 3.
pub fn pose_nees_se2(
    estimate: &Se2,
    covariance: &Matrix3<f64>,
    truth: &Se2,
) -> Result<f64, MetricError> {
    nees(&estimate.local(truth), covariance)
}

/// NEES of an SE3 pose: `e = Log(estimate^-1 truth)` over `[omega, v]`. Dof 6.
pub fn pose_nees_se3(
    estimate: &Se3,
    covariance: &Matrix6<f64>,
    truth: &Se3,
) -> Result<f64, MetricError> {
    nees(&estimate.local(truth), covariance)
}

/// Two-sided acceptance band for the NEES averaged over Monte Carlo runs.
///
/// With `N` independent runs of a consistent estimator, `N * mean NEES ~
/// chi^2(N * dof)`, so the band of confidence `c` is
/// `[chi2_q((1 - c)/2, N dof) / N, chi2_q((1 + c)/2, N dof) / N]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct NeesBand {
    /// Lower bound of the average NEES.
    pub lower: f64,
    /// Upper bound of the average NEES.
    pub upper: f64,
    /// Degrees of freedom of one NEES sample (3 for an SE2 pose).
    pub dof: usize,
    /// Number of Monte Carlo runs averaged.
    pub runs: usize,
    /// Two-sided confidence (0.95 for the usual 95% band).
    pub confidence: f64,
}

impl NeesBand {
    /// Whether an average NEES lies inside the band (bounds included).
    pub fn contains(&self, average_nees: f64) -> bool {
        average_nees >= self.lower && average_nees <= self.upper
    }
}

/// The [`NeesBand`] for `runs` runs of a `dof`-dimensional error.
///
/// Errors: zero `dof` or `runs`; `confidence` outside (0, 1).
pub fn average_nees_band(
    dof: usize,
    runs: usize,
    confidence: f64,
) -> Result<NeesBand, MetricError> {
    if dof == 0 || runs == 0 {
        return Err(MetricError::InvalidArgument(
            "dof and runs must be at least 1",
        ));
    }
    if !(confidence > 0.0 && confidence < 1.0) {
        return Err(MetricError::InvalidArgument(
            "confidence must lie in (0, 1)",
        ));
    }
    let total_dof = (dof * runs) as f64;
    let n = runs as f64;
    Ok(NeesBand {
        lower: chi2_quantile(0.5 * (1.0 - confidence), total_dof)? / n,
        upper: chi2_quantile(0.5 * (1.0 + confidence), total_dof)? / n,
        dof,
        runs,
        confidence,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Vector2};

    #[test]
    fn nees_of_a_known_case() {
        let p = Matrix2::new(4.0, 0.0, 0.0, 0.25);
        let value = nees(&Vector2::new(2.0, 1.0), &p).expect("spd");
        assert!((value - 5.0).abs() < 1e-12);
    }

    #[test]
    fn rejects_bad_covariances() {
        let e = Vector2::new(1.0, 0.0);
        assert_eq!(
            nees(&e, &Matrix2::new(1.0, 2.0, 2.0, 1.0)),
            Err(MetricError::NotPositiveDefinite)
        );
        assert_eq!(
            nees(&e, &Matrix2::new(1.0, 0.5, 0.0, 1.0)),
            Err(MetricError::NotPositiveDefinite)
        );
        assert!(matches!(
            nees(&e, &(Matrix2::identity() * f64::NAN)),
            Err(MetricError::NonFinite(_))
        ));
    }

    #[test]
    fn numerically_singular_covariances_are_degenerate_whatever_the_units() {
        // Rank one plus 1e-13 of the other direction: Cholesky succeeds but
        // the NEES would be about 1e13.
        let u = Vector2::new(1.0, 1.0).normalize();
        let v = Vector2::new(1.0, -1.0).normalize();
        let singular = u * u.transpose() + v * v.transpose() * 1e-13;
        assert!(singular.cholesky().is_some());
        assert!(matches!(
            nees(&v, &singular),
            Err(MetricError::Degenerate(_))
        ));
        // Well conditioned, but in very different units: accepted.
        let scaled = Matrix2::new(1e-12, 0.0, 0.0, 1e6);
        let value = nees(&Vector2::new(1e-6, 1e3), &scaled).expect("well conditioned");
        assert!((value - 2.0).abs() < 1e-9);
        // Strongly correlated (0.999) but far from singular: accepted.
        let correlated = Matrix2::new(1.0, 0.999, 0.999, 1.0);
        assert!(nees(&Vector2::new(1.0, 0.0), &correlated).is_ok());
    }

    #[test]
    fn too_few_effective_samples_are_degenerate() {
        assert!(sample_covariance_is_degenerate(3.99, 3));
        assert!(!sample_covariance_is_degenerate(4.0, 3));
        assert!(sample_covariance_is_degenerate(f64::NAN, 3));
        assert!(
            !sample_covariance_is_degenerate(1000.0, 6) && sample_covariance_is_degenerate(6.5, 6)
        );
    }

    #[test]
    fn bands_for_dof_three_match_tables() {
        let cases = [
            (1, 0.2158, 9.348),
            (2, 0.6186, 7.2247),
            (10, 1.6791, 4.6979),
            (20, 2.0241, 4.1649),
            (50, 2.3597, 3.7160),
        ];
        for (runs, lower, upper) in cases {
            let band = average_nees_band(3, runs, 0.95).expect("valid");
            assert!(
                (band.lower - lower).abs() < 1e-3 * lower,
                "N {runs}: {}",
                band.lower
            );
            assert!(
                (band.upper - upper).abs() < 1e-3 * upper,
                "N {runs}: {}",
                band.upper
            );
            assert!(band.contains(3.0));
        }
        assert!(average_nees_band(0, 3, 0.95).is_err());
        assert!(average_nees_band(3, 3, 1.0).is_err());
    }
}

//! The covariance of a match from the Gauss-Newton information of the
//! refinement (the Laplace approximation of the likelihood field at its
//! mode), in the right tangent `[x, y, theta]` of the matched pose.
//!
//! `cov = (H + P)^-1 + diag(floor^2)`: `P = diag(1/a^2, 1/a^2, 1/b^2)` is a
//! Gaussian prior whose standard deviations are the search window's
//! half-widths `a` (m) and `b` (rad), so a direction the scan does not
//! constrain (a corridor's axis) gets the window's extent rather than an
//! infinite variance; `floor` (standard deviations, m, m, rad) is added so
//! no variance is below it. The result is symmetric positive definite.
//! The information treats the points as independent: it is consistent
//! when `sigma_hit` covers the range noise (in this crate's tests, 5 cm
//! cells and `sigma_hit` equal to the simulated range noise, the NEES over
//! 100 seeded trials lies in the 99% chi-square band); errors shared by
//! many points (a map drawn from wrong poses) are not in it.

use nalgebra::Matrix3;

/// The covariance from information `h` (right tangent), the window
/// half-widths and the floor standard deviations.
pub fn covariance_from_information(
    h: &Matrix3<f64>,
    search_xy: f64,
    search_theta: f64,
    floor: &[f64; 3],
) -> Matrix3<f64> {
    let prior = Matrix3::from_diagonal(&nalgebra::Vector3::new(
        1.0 / (search_xy * search_xy),
        1.0 / (search_xy * search_xy),
        1.0 / (search_theta * search_theta),
    ));
    let information = 0.5 * (h + h.transpose()) + prior;
    let inverse = information
        .cholesky()
        .map(|c| c.inverse())
        .unwrap_or_else(|| prior.try_inverse().unwrap_or_else(Matrix3::identity));
    let floor = Matrix3::from_diagonal(&nalgebra::Vector3::new(
        floor[0] * floor[0],
        floor[1] * floor[1],
        floor[2] * floor[2],
    ));
    let cov = inverse + floor;
    0.5 * (cov + cov.transpose())
}

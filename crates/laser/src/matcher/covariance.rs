//! The covariance of a match from the Gauss-Newton information of the
//! refinement (the Laplace approximation of the likelihood field at its
//! mode), in the right tangent `[x, y, theta]` of the matched pose.
//!
//! `cov = (H + P)^-1 + diag(floor^2)`: `P = diag(1/a^2, 1/a^2, 1/b^2)` is a
//! Gaussian prior whose standard deviations are the search window's
//! half-widths `a` (m) and `b` (rad), so a direction the scan does not
//! constrain (a corridor's axis) gets the window's extent rather than an
//! infinite variance; `floor` (m, m, rad) bounds the variance below by the
//! resolution the map can resolve. The result is symmetric positive
//! definite.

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

//! Gauss-Newton refinement of a pose on the bilinear interpolation of the
//! distance map, maximising the likelihood field log-likelihood
//! `sum_i ln(z_hit N(d_i; 0, sigma^2) + z_rand / range_max)`,
//! `d_i = D(pose * p_i)`, by iteratively reweighted least squares: each
//! point's residual `d_i / sigma` is weighted by the posterior probability
//! of its hit term. Steps are right perturbations `pose * Exp(xi)`,
//! `xi = [x, y, theta]`; a step that lowers the log-likelihood is halved.

use crate::distance::DistanceMap;
use crate::likelihood::LikelihoodField;
use diptych_geometry::{LieGroup, Se2};
use nalgebra::{Matrix3, RowVector3, Vector2, Vector3};

/// The residual `D(pose * p) / sigma` of body-frame point `p` and its
/// Jacobian w.r.t. the right tangent `[x, y, theta]` of `pose`.
pub fn point_residual(
    map: &DistanceMap,
    sigma: f64,
    pose: &Se2,
    p: &Vector2<f64>,
) -> (f64, RowVector3<f64>) {
    let (q, dq_dpose, _) = pose.act_with_jacobians(p);
    let (d, gradient) = map.interpolate(&q);
    (d / sigma, gradient.transpose() * dq_dpose / sigma)
}

/// The result of [`refine`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Refined {
    /// The refined pose.
    pub pose: Se2,
    /// The Gauss-Newton information `sum_i w_i J_i^T J_i` at `pose`, in its
    /// right tangent.
    pub information: Matrix3<f64>,
    /// The log-likelihood at `pose` on the interpolated distances.
    pub log_likelihood: f64,
    /// Iterations run.
    pub iterations: usize,
}

fn log_likelihood(
    map: &DistanceMap,
    field: &LikelihoodField,
    range_max: f64,
    points: &[Vector2<f64>],
    pose: &Se2,
) -> f64 {
    points
        .iter()
        .map(|p| field.point_log_likelihood(map.interpolate(&pose.act(p)).0, range_max))
        .sum()
}

/// The weighted normal equations at `pose`: information and gradient.
fn normal_equations(
    map: &DistanceMap,
    field: &LikelihoodField,
    range_max: f64,
    points: &[Vector2<f64>],
    pose: &Se2,
) -> (Matrix3<f64>, Vector3<f64>) {
    let s = field.sigma_hit;
    let norm = 1.0 / (s * (2.0 * std::f64::consts::PI).sqrt());
    let uniform = field.z_rand / range_max;
    let mut h = Matrix3::zeros();
    let mut g = Vector3::zeros();
    for p in points {
        let (r, j) = point_residual(map, s, pose, p);
        let hit = field.z_hit * norm * (-0.5 * r * r).exp();
        let w = if hit > 0.0 {
            hit / (hit + uniform)
        } else {
            0.0
        };
        h += w * j.transpose() * j;
        g += w * j.transpose() * r;
    }
    (h, g)
}

/// Refines `initial` by at most `iterations` Gauss-Newton steps.
pub fn refine(
    map: &DistanceMap,
    field: &LikelihoodField,
    range_max: f64,
    points: &[Vector2<f64>],
    initial: &Se2,
    iterations: usize,
) -> Refined {
    let mut pose = *initial;
    let mut value = log_likelihood(map, field, range_max, points, &pose);
    let mut run = 0;
    for _ in 0..iterations {
        run += 1;
        let (h, g) = normal_equations(map, field, range_max, points, &pose);
        let damped = h + Matrix3::identity() * (1e-9 * h.trace().max(1e-12));
        let Some(chol) = damped.cholesky() else {
            break;
        };
        let mut step = -chol.solve(&g);
        let mut accepted = false;
        for _ in 0..6 {
            let trial = pose.retract(&step);
            let v = log_likelihood(map, field, range_max, points, &trial);
            if v >= value {
                pose = trial;
                value = v;
                accepted = true;
                break;
            }
            step *= 0.5;
        }
        if !accepted || step.norm() < 1e-6 {
            break;
        }
    }
    let (information, _) = normal_equations(map, field, range_max, points, &pose);
    Refined {
        pose,
        information,
        log_likelihood: value,
        iterations: run,
    }
}

//! The relations metric of Kümmerle et al. (2009), "On measuring the
//! accuracy of SLAM algorithms": a trajectory scored against reference
//! relative poses between pairs of scan times
//! ([`diptych_datasets::relations`]).
//!
//! Convention (Cartographer's `compute_relations_metrics`): with `p1`, `p2`
//! the estimated poses at a relation's two times and `expected` its
//! relative pose, the error is
//!
//! ```text
//! E = (p1^-1 p2) expected^-1,   trans = ||translation(E)||,   rot = |theta(E)|
//! ```
//!
//! (`theta` wrapped to `(-pi, pi]`). The paper's `delta ⊖ delta*` is
//! `expected^-1 (p1^-1 p2)`: the same rotation, the translation residual
//! expressed in the other frame (its norm differs at second order).
//!
//! The pose at a time is the trajectory interpolated there
//! ([`interpolate_se2`]: along the SE2 geodesic between the bracketing
//! poses, a pose at exactly that time as it is); a time before the first
//! pose or after the last takes that end pose (clamped, as Cartographer
//! does), and those look-ups are counted.
//!
//! Reported: the count and, as mean and sample standard deviation (n - 1),
//! `trans` (m), `trans^2` (m^2), `rot` (deg) and `rot^2` (deg^2).

use crate::{MetricError, interpolate_se2};
use diptych_datasets::relations::Relation;
use diptych_geometry::{LieGroup, Se2};
use serde::{Deserialize, Serialize};

/// Mean and sample standard deviation (n - 1) of a set of values.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeanStd {
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation, `sqrt(sum (v - mean)^2 / (n - 1))`.
    pub std: f64,
}

impl MeanStd {
    /// Of at least two values.
    fn of(values: &[f64]) -> Self {
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let square_sum: f64 = values.iter().map(|v| (v - mean) * (v - mean)).sum();
        Self {
            mean,
            std: (square_sum / (n - 1.0)).sqrt(),
        }
    }
}

/// The relations metric of a trajectory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RelationsScore {
    /// Number of relations scored.
    pub count: usize,
    /// `||translation(E)||`, m.
    pub abs_translation_m: MeanStd,
    /// `||translation(E)||^2`, m^2.
    pub squared_translation_m2: MeanStd,
    /// `|theta(E)|`, deg.
    pub abs_rotation_deg: MeanStd,
    /// `theta(E)^2`, deg^2.
    pub squared_rotation_deg2: MeanStd,
    /// Relation times outside the trajectory's span, taken at its end pose.
    pub clamped_lookups: usize,
}

/// The errors `(trans m, |rot| rad)` of one relation (see the module
/// documentation).
pub fn relation_error(p1: &Se2, p2: &Se2, expected: &Se2) -> (f64, f64) {
    let e = p1.between(p2).compose(&expected.inverse());
    (e.translation.norm(), e.theta().abs())
}

/// Scores the trajectory `trajectory[k]` at `times[k]` against
/// `relations`.
///
/// Errors: `times` and `trajectory` of different lengths or empty, a
/// non-finite time or pose, pose times that decrease, fewer than two
/// relations, a non-finite relation.
pub fn relations_score(
    times: &[f64],
    trajectory: &[Se2],
    relations: &[Relation],
) -> Result<RelationsScore, MetricError> {
    if times.len() != trajectory.len() {
        return Err(MetricError::LengthMismatch {
            left: trajectory.len(),
            right: times.len(),
        });
    }
    if trajectory.is_empty() {
        return Err(MetricError::TooFew {
            needed: 1,
            found: 0,
        });
    }
    if relations.len() < 2 {
        return Err(MetricError::TooFew {
            needed: 2,
            found: relations.len(),
        });
    }
    check_inputs(times, trajectory, relations)?;
    let (first, last) = (times[0], times[times.len() - 1]);
    let mut clamped_lookups = 0;
    let mut pose_at = |t: f64| {
        if t < first || t > last {
            clamped_lookups += 1;
        }
        let t = t.clamp(first, last);
        // In the span after clamping, so the interpolation has a pose.
        interpolate_se2(times, trajectory, t).unwrap_or(trajectory[0])
    };
    let mut translation = Vec::with_capacity(relations.len());
    let mut rotation_deg = Vec::with_capacity(relations.len());
    for r in relations {
        let (p1, p2) = (pose_at(r.t1), pose_at(r.t2));
        let (trans, rot) = relation_error(&p1, &p2, &r.delta);
        translation.push(trans);
        rotation_deg.push(rot.to_degrees());
    }
    let squared = |v: &[f64]| v.iter().map(|x| x * x).collect::<Vec<_>>();
    Ok(RelationsScore {
        count: relations.len(),
        abs_translation_m: MeanStd::of(&translation),
        squared_translation_m2: MeanStd::of(&squared(&translation)),
        abs_rotation_deg: MeanStd::of(&rotation_deg),
        squared_rotation_deg2: MeanStd::of(&squared(&rotation_deg)),
        clamped_lookups,
    })
}

/// The checks every scoring against relations makes of its inputs: finite
/// pose times that do not decrease, finite poses and finite relations.
pub(crate) fn check_inputs(
    times: &[f64],
    trajectory: &[Se2],
    relations: &[Relation],
) -> Result<(), MetricError> {
    if times.iter().any(|t| !t.is_finite()) {
        return Err(MetricError::NonFinite("pose time"));
    }
    if trajectory
        .iter()
        .any(|p| !p.to_vector().iter().all(|v| v.is_finite()))
    {
        return Err(MetricError::NonFinite("pose"));
    }
    if relations.iter().any(|r| {
        !(r.t1.is_finite() && r.t2.is_finite() && r.delta.to_vector().iter().all(|v| v.is_finite()))
    }) {
        return Err(MetricError::NonFinite("relation"));
    }
    if times.windows(2).any(|w| w[1] < w[0]) {
        return Err(MetricError::InvalidArgument("pose times must not decrease"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn relation(t1: f64, t2: f64, delta: Se2) -> Relation {
        Relation {
            line: 1,
            t1,
            t2,
            delta,
        }
    }

    #[test]
    fn the_error_is_cartographers_right_residual() {
        // p1 at the origin facing +y, p2 one metre ahead of it: p1^-1 p2 =
        // (1, 0, 0). Expected (1, 0.5, 0.1): E = (1,0,0) * expected^-1 =
        // (1,0,0) * (R(-0.1) (-1, -0.5), -0.1).
        let p1 = Se2::new(0.0, 0.0, FRAC_PI_2);
        let p2 = Se2::new(0.0, 1.0, FRAC_PI_2);
        let (c, s) = (0.1f64.cos(), 0.1f64.sin());
        let ex = 1.0 + (-c * 1.0 - s * 0.5);
        let ey = s * 1.0 - c * 0.5;
        let (trans, rot) = relation_error(&p1, &p2, &Se2::new(1.0, 0.5, 0.1));
        assert!((trans - ex.hypot(ey)).abs() < 1e-12, "{trans}");
        assert!((rot - 0.1).abs() < 1e-12);
        // The paper's form, expected^-1 (p1^-1 p2) = (R(-0.1) (0, -0.5),
        // -0.1), has another norm here: the convention is Cartographer's.
        let paper = (0.5f64).hypot(0.0);
        assert!((trans - paper).abs() > 1e-3);
        // Rotation wraps: 179 deg against -179 deg is 2 deg.
        let (_, rot) = relation_error(
            &Se2::new(0.0, 0.0, 0.0),
            &Se2::new(0.0, 0.0, 179f64.to_radians()),
            &Se2::new(0.0, 0.0, -179f64.to_radians()),
        );
        assert!((rot.to_degrees() - 2.0).abs() < 1e-9);
    }

    #[test]
    fn hand_computed_statistics_with_interpolation_and_clamping() {
        // A straight drive along x at 1 m/s, poses at t = 0, 1, 2.
        let times = [0.0, 1.0, 2.0];
        let trajectory = [
            Se2::new(0.0, 0.0, 0.0),
            Se2::new(1.0, 0.0, 0.0),
            Se2::new(2.0, 0.0, 0.0),
        ];
        let relations = [
            // Exact: (0 -> 1) is 1 m ahead; the file says 1.1 m: 0.1 m error.
            relation(0.0, 1.0, Se2::new(1.1, 0.0, 0.0)),
            // Interpolated at 0.5 and 1.5: 1 m apart; file 0.7 m: 0.3 m.
            relation(0.5, 1.5, Se2::new(0.7, 0.0, 0.0)),
            // 3.0 is clamped to t = 2: 2 m from t = 0; file 2 m and a 2 deg
            // turn: E = (2,0,0)(2,0,2deg)^-1 has translation 2 (1 - R(-2deg)e_x).
            relation(0.0, 3.0, Se2::new(2.0, 0.0, 2f64.to_radians())),
        ];
        let score = relations_score(&times, &trajectory, &relations).expect("scores");
        assert_eq!((score.count, score.clamped_lookups), (3, 1));
        let a = 2f64.to_radians();
        let third = 2.0 * ((1.0 - a.cos()).powi(2) + a.sin().powi(2)).sqrt();
        let trans = [0.1, 0.3, third];
        let mean = trans.iter().sum::<f64>() / 3.0;
        let var = trans.iter().map(|t| (t - mean).powi(2)).sum::<f64>() / 2.0;
        assert!((score.abs_translation_m.mean - mean).abs() < 1e-12);
        assert!((score.abs_translation_m.std - var.sqrt()).abs() < 1e-12);
        let sq = trans.map(|t| t * t);
        let sq_mean = sq.iter().sum::<f64>() / 3.0;
        assert!((score.squared_translation_m2.mean - sq_mean).abs() < 1e-12);
        // Rotation: 0, 0, 2 deg: mean 2/3, std sqrt(((2/3)^2 2 + (4/3)^2) / 2).
        assert!((score.abs_rotation_deg.mean - 2.0 / 3.0).abs() < 1e-9);
        let std = ((2.0 * (2.0f64 / 3.0).powi(2) + (4.0f64 / 3.0).powi(2)) / 2.0).sqrt();
        assert!((score.abs_rotation_deg.std - std).abs() < 1e-9);
        assert!((score.squared_rotation_deg2.mean - 4.0 / 3.0).abs() < 1e-9);
        let std = ((2.0 * (4.0f64 / 3.0).powi(2) + (8.0f64 / 3.0).powi(2)) / 2.0).sqrt();
        assert!((score.squared_rotation_deg2.std - std).abs() < 1e-9);
    }

    #[test]
    fn interpolation_follows_a_turning_trajectory_and_a_perfect_one_scores_zero() {
        // A quarter circle of radius 1: the geodesic between its end poses
        // is the arc, so relations taken from the arc itself score 0.
        let times = [0.0, 1.0];
        let trajectory = [Se2::new(0.0, 0.0, 0.0), Se2::new(1.0, 1.0, FRAC_PI_2)];
        let on_arc = |t: f64| {
            let a = t * FRAC_PI_2;
            Se2::new(a.sin(), 1.0 - a.cos(), a)
        };
        let relations: Vec<Relation> = [(0.0, 0.25), (0.25, 0.75), (0.1, 1.0)]
            .iter()
            .map(|&(a, b)| relation(a, b, on_arc(a).between(&on_arc(b))))
            .collect();
        let score = relations_score(&times, &trajectory, &relations).expect("scores");
        assert!(score.abs_translation_m.mean < 1e-12);
        assert!(score.abs_rotation_deg.mean < 1e-9);
        assert_eq!(score.clamped_lookups, 0);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let r = [
            relation(0.0, 1.0, Se2::new(1.0, 0.0, 0.0)),
            relation(0.0, 1.0, Se2::new(1.0, 0.0, 0.0)),
        ];
        let p = [Se2::new(0.0, 0.0, 0.0), Se2::new(1.0, 0.0, 0.0)];
        assert!(matches!(
            relations_score(&[0.0], &p, &r),
            Err(MetricError::LengthMismatch { .. })
        ));
        assert!(matches!(
            relations_score(&[1.0, 0.0], &p, &r),
            Err(MetricError::InvalidArgument(_))
        ));
        assert!(matches!(
            relations_score(&[0.0, 1.0], &p, &r[..1]),
            Err(MetricError::TooFew { needed: 2, .. })
        ));
        assert!(matches!(
            relations_score(&[0.0, f64::NAN], &p, &r),
            Err(MetricError::NonFinite(_))
        ));
        assert!(matches!(
            relations_score(&[], &[], &r),
            Err(MetricError::TooFew { needed: 1, .. })
        ));
    }
}

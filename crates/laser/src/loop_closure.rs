//! Loop closure: a node's scan matched against a finished submap within a
//! window around the pose the back end predicts for it, by the exact
//! branch-and-bound correlative search over the max-pooled tables
//! ([`crate::matcher::correlative::search`], equal to the exhaustive
//! search) pruned from the start at the minimum score, then Gauss-Newton
//! refinement (Hess et al. 2016, section V).
//!
//! The window is set by the uncertainty of the prediction
//! ([`LoopClosureConfig::window`]): a `sigmas`-sigma box of the node's
//! marginal covariance (the back end's, e.g. iSAM2's per node), clamped
//! between a minimum and a maximum size; without a covariance (a back end
//! that solves only at the end) a fixed window, the fallback.
//!
//! Frames: as [`crate::local_slam`]; the match is of the node's scan in
//! the submap's local frame, returned as the pose of the node in the body
//! frame of the submap's anchor node. Tangent `[x, y, theta]`; m, rad.

use crate::error::LaserError;
use crate::local_slam::{RelativeConstraint, Submap, floored};
use crate::matcher::{MatchConfig, match_scan_to_map_reaching};
use diptych_core::LaserScan;
use diptych_geometry::{LieGroup, Se2};
use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

/// Settings of the loop-closure search.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LoopClosureConfig {
    /// The matcher; its `search_xy` and `search_theta` are replaced by the
    /// window of each search.
    pub matcher: MatchConfig,
    /// Half-widths of the window in standard deviations of the prediction.
    pub sigmas: f64,
    /// Smallest translation half-width, m.
    pub min_window_xy: f64,
    /// Largest translation half-width, m.
    pub max_window_xy: f64,
    /// Smallest rotation half-width, rad.
    pub min_window_theta: f64,
    /// Largest rotation half-width, rad.
    pub max_window_theta: f64,
    /// The window without a covariance: translation half-width, m.
    pub fixed_window_xy: f64,
    /// ... rotation half-width, rad.
    pub fixed_window_theta: f64,
    /// A closure is accepted when the correlative score (cell resolution)
    /// per matched point reaches this.
    pub min_mean_log_likelihood: f64,
    /// Standard deviations `[m, m, rad]` added in quadrature to the
    /// matcher's covariance (see [`RelativeConstraint`]).
    pub constraint_floor: [f64; 3],
}

impl Default for LoopClosureConfig {
    /// 5 coarse levels (32-cell blocks) on the returns within 10 m,
    /// Olson's angular step, a 3-sigma window clamped to 0.3-4 m and
    /// 0.1-0.5 rad, a fixed window of 2 m and 0.4 rad, accepted from a
    /// mean of 1.0 per point (a perfect hit scores about 2.0, a miss at
    /// the distance cap -5.7), and a floor of 5 cm, 5 cm, 0.02 rad.
    fn default() -> Self {
        Self {
            matcher: MatchConfig {
                coarse_levels: 5,
                max_point_range: Some(10.0),
                ..MatchConfig::default()
            },
            sigmas: 3.0,
            min_window_xy: 0.3,
            max_window_xy: 4.0,
            min_window_theta: 0.1,
            max_window_theta: 0.5,
            fixed_window_xy: 2.0,
            fixed_window_theta: 0.4,
            min_mean_log_likelihood: 1.0,
            constraint_floor: [0.05, 0.05, 0.02],
        }
    }
}

impl LoopClosureConfig {
    /// Errors: a non-positive or non-finite size, minimum above maximum, a
    /// negative floor, an invalid matcher.
    pub fn validate(&self) -> Result<(), LaserError> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        let sizes = [
            self.sigmas,
            self.min_window_xy,
            self.max_window_xy,
            self.min_window_theta,
            self.max_window_theta,
            self.fixed_window_xy,
            self.fixed_window_theta,
        ];
        if !sizes.iter().all(|v| positive(*v))
            || self.min_window_xy > self.max_window_xy
            || self.min_window_theta > self.max_window_theta
        {
            return Err(LaserError::InvalidConfig(
                "loop-closure windows must be positive with min <= max",
            ));
        }
        if !self.min_mean_log_likelihood.is_finite()
            || !self
                .constraint_floor
                .iter()
                .all(|v| v.is_finite() && *v >= 0.0)
        {
            return Err(LaserError::InvalidConfig(
                "min_mean_log_likelihood must be finite and constraint_floor non-negative",
            ));
        }
        self.matcher.validate()
    }

    /// The window half-widths `(m, rad)` for a prediction with
    /// `covariance` (right tangent `[x, y, theta]`): `sigmas` times the
    /// largest standard deviation of the position block (the longer axis
    /// of its ellipse) and of the heading, clamped to `[min, max]`; the
    /// fixed window without a covariance or with a non-finite one.
    pub fn window(&self, covariance: Option<&Matrix3<f64>>) -> (f64, f64) {
        let fixed = (self.fixed_window_xy, self.fixed_window_theta);
        let Some(c) = covariance else {
            return fixed;
        };
        if !c.iter().all(|v| v.is_finite()) {
            return fixed;
        }
        let (a, b, d) = (c[(0, 0)], c[(0, 1)], c[(1, 1)]);
        let largest = 0.5 * (a + d) + (0.25 * (a - d) * (a - d) + b * b).sqrt();
        let xy = self.sigmas * largest.max(0.0).sqrt();
        let theta = self.sigmas * c[(2, 2)].max(0.0).sqrt();
        (
            xy.clamp(self.min_window_xy, self.max_window_xy),
            theta.clamp(self.min_window_theta, self.max_window_theta),
        )
    }
}

/// The outcome of one search of a submap.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClosureMatch {
    /// The pose of the node in the body frame of the submap's anchor, and
    /// its floored covariance: the constraint a back end adds.
    pub constraint: RelativeConstraint,
    /// The refined pose of the node in the submap's local frame.
    pub local_pose: Se2,
    /// Correlative score per matched point; `-inf` when no pose in the
    /// window reaches the minimum (the search stops there: see
    /// [`crate::matcher::correlative::search_reaching`]).
    pub mean_log_likelihood: f64,
    /// Whether the score reached the minimum.
    pub accepted: bool,
}

/// Searches `submap` for `scan` around `initial` (the node's predicted
/// pose in the submap's local frame) within `window` (half-widths, m and
/// rad; see [`LoopClosureConfig::window`]). A search that finds no return
/// within range of the submap gives `Ok(None)`.
///
/// Errors: invalid settings, an invalid scan, a non-finite pose, a window
/// too large to prepare.
pub fn search_submap(
    submap: &Submap,
    scan: &LaserScan,
    initial: &Se2,
    window: (f64, f64),
    config: &LoopClosureConfig,
) -> Result<Option<ClosureMatch>, LaserError> {
    config.validate()?;
    let matcher = MatchConfig {
        search_xy: window.0,
        search_theta: window.1,
        ..config.matcher
    };
    let m = match match_scan_to_map_reaching(
        &submap.grid,
        scan,
        initial,
        &matcher,
        config.min_mean_log_likelihood,
    ) {
        Ok(m) => m,
        Err(LaserError::InvalidScan(_)) if scan.problem().is_none() => return Ok(None),
        Err(e) => return Err(e),
    };
    let mean = m.correlative_score / m.points as f64;
    Ok(Some(ClosureMatch {
        constraint: RelativeConstraint {
            measured: submap.anchor_pose.between(&m.pose),
            covariance: floored(&m.covariance, &config.constraint_floor),
        },
        local_pose: m.pose,
        mean_log_likelihood: mean,
        accepted: mean >= config.min_mean_log_likelihood,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::likelihood::strided_points_in_body;
    use crate::local_slam::tests::room_scan;
    use crate::local_slam::{LocalSlam, LocalSlamConfig};
    use crate::matcher::LookupMap;
    use crate::matcher::correlative::{SearchWindow, search, search_exhaustive, search_reaching};

    /// A finished submap of the room from a short exact path, and the
    /// true pose of a later scan in its local frame (the identity start).
    fn finished_submap() -> Submap {
        let config = LocalSlamConfig {
            scans_per_submap: 4,
            ..LocalSlamConfig::default()
        };
        let mut slam = LocalSlam::new(config, Se2::identity()).unwrap();
        let mut truth = Se2::identity();
        for _ in 0..8 {
            let step = Se2::new(0.3, 0.0, 0.2);
            truth = truth.compose(&step);
            slam.add(&step, Some(&room_scan(&truth))).unwrap();
        }
        slam.submaps().iter().find(|s| s.finished).unwrap().clone()
    }

    #[test]
    fn a_prediction_off_by_a_metre_is_corrected_and_a_wrong_place_rejected() {
        let submap = finished_submap();
        let config = LoopClosureConfig::default();
        let truth = Se2::new(-1.5, -2.0, 2.5);
        let scan = room_scan(&truth);
        let initial = truth.compose(&Se2::new(0.8, -0.6, 0.25));
        let window = config.window(Some(&Matrix3::from_diagonal(&nalgebra::Vector3::new(
            0.16, 0.09, 0.01,
        ))));
        assert!((window.0 - 1.2).abs() < 1e-12 && (window.1 - 0.3).abs() < 1e-12);
        let found = search_submap(&submap, &scan, &initial, window, &config)
            .unwrap()
            .unwrap();
        assert!(found.accepted, "{}", found.mean_log_likelihood);
        let err = found.local_pose.between(&truth);
        assert!(
            err.translation.norm() < 0.05 && err.theta().abs() < 0.01,
            "{err:?}"
        );
        let expected = submap.anchor_pose.between(&truth);
        let err = found.constraint.measured.between(&expected);
        assert!(err.translation.norm() < 0.05, "{err:?}");
        assert!(found.constraint.covariance.cholesky().is_some());
        // The same scan searched too far from where it was taken, in a
        // small window that cannot reach the truth, scores low.
        let far = truth.compose(&Se2::new(1.5, 1.0, 0.0));
        let wrong = search_submap(&submap, &scan, &far, (0.3, 0.1), &config)
            .unwrap()
            .unwrap();
        assert!(!wrong.accepted, "{}", wrong.mean_log_likelihood);
    }

    #[test]
    fn the_window_follows_the_covariance_within_its_clamps() {
        let config = LoopClosureConfig::default();
        assert_eq!(config.window(None), (2.0, 0.4));
        let tiny = Matrix3::identity() * 1e-8;
        assert_eq!(config.window(Some(&tiny)), (0.3, 0.1));
        let huge = Matrix3::identity() * 100.0;
        assert_eq!(config.window(Some(&huge)), (4.0, 0.5));
        // A correlated position block: the longer axis of its ellipse.
        let c = Matrix3::new(0.05, 0.04, 0.0, 0.04, 0.05, 0.0, 0.0, 0.0, 0.001);
        let (xy, _) = config.window(Some(&c));
        assert!((xy - 3.0 * 0.09f64.sqrt()).abs() < 1e-12);
        let nan = Matrix3::identity() * f64::NAN;
        assert_eq!(config.window(Some(&nan)), (2.0, 0.4));
    }

    #[test]
    fn branch_and_bound_on_a_submap_pyramid_equals_the_exhaustive_search() {
        let submap = finished_submap();
        let config = LoopClosureConfig::default();
        let bounds = submap.grid.known_box().unwrap().grown(10);
        let map = LookupMap::build(&submap.grid, bounds, &config.matcher.field, 20.0, 5);
        for (k, offset) in [
            Se2::new(0.2, -0.1, 0.05),
            Se2::new(-0.3, 0.25, -0.1),
            Se2::new(0.0, 0.4, 0.12),
        ]
        .iter()
        .enumerate()
        {
            let truth = Se2::new(-1.0 + 0.5 * k as f64, 1.5, -0.5 * k as f64);
            let points = strided_points_in_body(&room_scan(&truth), 4, f64::INFINITY);
            let initial = truth.compose(offset);
            let window = SearchWindow {
                cells: 9,
                angles: 6,
                angular_step: 0.025,
            };
            let exhaustive = search_exhaustive(&map, &points, &initial, &window);
            let fast = search(&map, &points, &initial, &window);
            assert_eq!(fast.score, exhaustive.score, "case {k}");
            assert_eq!(fast.pose, exhaustive.pose, "case {k}");
            assert!(fast.evaluated < exhaustive.evaluated, "case {k}");
            // Pruned at the best score: the same candidate; above it:
            // none, after no more work.
            let reached = search_reaching(&map, &points, &initial, &window, exhaustive.score);
            assert_eq!(reached.score, exhaustive.score, "case {k}");
            assert_eq!(reached.pose, exhaustive.pose, "case {k}");
            let above = exhaustive.score + 1e-3;
            let missed = search_reaching(&map, &points, &initial, &window, above);
            assert_eq!(missed.score, f64::NEG_INFINITY, "case {k}");
            assert_eq!(missed.pose, initial, "case {k}");
            assert!(missed.evaluated <= fast.evaluated, "case {k}");
        }
    }
}

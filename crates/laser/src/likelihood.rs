//! Measurement models of a scan against a grid: the likelihood field
//! (Probabilistic Robotics, table 6.3) on a [`DistanceMap`], and the beam
//! end-point model on the grid's log-odds.
//!
//! Both return the log-likelihood (natural log) of the scan's returns at a
//! pose (`world_from_body`), the end point of beam `k` being
//! `pose * mount * (r cos a_k, r sin a_k)`. No-return beams (see
//! `LaserGeometry::is_return`) are skipped, as in table 6.3. With
//! `beam_stride = s` only beams `0, s, 2s, ...` are used.

use crate::distance::DistanceMap;
use crate::error::LaserError;
use crate::grid::{OccupancyGrid, probability};
use crate::window::CellBox;
use diptych_core::LaserScan;
use diptych_geometry::{LieGroup, Se2};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// The likelihood field model: per return, `z_hit * N(d; 0, sigma_hit^2) +
/// z_rand / range_max`, `d` the distance from the end point to the nearest
/// occupied cell (capped at `max_distance`), `range_max` the scan's
/// (table 6.3's `z_max`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LikelihoodField {
    /// Weight of the Gaussian hit term.
    pub z_hit: f64,
    /// Weight of the uniform random-measurement term.
    pub z_rand: f64,
    /// Standard deviation of the hit term, m.
    pub sigma_hit: f64,
    /// Cap of the distance map, m.
    pub max_distance: f64,
    /// Cells with log-odds above this are obstacles of the distance map.
    pub occupied_above: f32,
    /// Use every `beam_stride`-th beam (at least 1).
    pub beam_stride: usize,
}

impl Default for LikelihoodField {
    /// `z_hit 0.9`, `z_rand 0.1`, `sigma_hit 0.05 m`, distances capped at
    /// 0.5 m, obstacles where `p > 0.5`, every beam.
    fn default() -> Self {
        Self {
            z_hit: 0.9,
            z_rand: 0.1,
            sigma_hit: 0.05,
            max_distance: 0.5,
            occupied_above: 0.0,
            beam_stride: 1,
        }
    }
}

/// The beams a stride selects that are returns: `(angle, range)`.
pub(crate) fn strided_returns(
    scan: &LaserScan,
    stride: usize,
) -> impl Iterator<Item = (f64, f64)> + '_ {
    scan.ranges
        .iter()
        .enumerate()
        .step_by(stride.max(1))
        .filter(|(_, r)| scan.geometry.is_return(**r))
        .map(|(k, r)| (scan.geometry.angle(k), *r))
}

/// End points, in the body frame, of the returns a stride selects that are
/// shorter than `max_range` (m; infinite for all).
pub fn strided_points_in_body(
    scan: &LaserScan,
    stride: usize,
    max_range: f64,
) -> Vec<Vector2<f64>> {
    let mount = &scan.geometry.mount;
    strided_returns(scan, stride)
        .filter(|(_, r)| *r < max_range)
        .map(|(a, r)| mount.act(&Vector2::new(r * a.cos(), r * a.sin())))
        .collect()
}

fn check_scan_and_pose(scan: &LaserScan, pose: &Se2) -> Result<(), LaserError> {
    if let Some(p) = scan.problem() {
        return Err(LaserError::InvalidScan(p));
    }
    if !(pose.translation.iter().all(|v| v.is_finite()) && pose.theta().is_finite()) {
        return Err(LaserError::NonFinitePose);
    }
    Ok(())
}

impl LikelihoodField {
    /// Errors: weights negative, `z_hit + z_rand` zero, or `sigma_hit`,
    /// `max_distance` not positive and finite, a zero stride.
    pub fn validate(&self) -> Result<(), LaserError> {
        let ok = |b: bool, m| {
            if b {
                Ok(())
            } else {
                Err(LaserError::InvalidConfig(m))
            }
        };
        ok(
            self.z_hit >= 0.0 && self.z_rand >= 0.0 && self.z_hit + self.z_rand > 0.0,
            "likelihood field weights must be non-negative and not both zero",
        )?;
        ok(
            self.sigma_hit > 0.0 && self.sigma_hit.is_finite(),
            "sigma_hit must be positive",
        )?;
        ok(
            self.max_distance > 0.0 && self.max_distance.is_finite(),
            "max_distance must be positive",
        )?;
        ok(self.beam_stride >= 1, "beam_stride must be at least 1")
    }

    /// `ln(z_hit * N(distance; 0, sigma_hit^2) + z_rand / range_max)`.
    pub fn point_log_likelihood(&self, distance: f64, range_max: f64) -> f64 {
        let s = self.sigma_hit;
        let gauss =
            (-0.5 * (distance / s).powi(2)).exp() / (s * (2.0 * std::f64::consts::PI).sqrt());
        (self.z_hit * gauss + self.z_rand / range_max).ln()
    }

    /// The distance map of `grid` over `bounds` with this model's obstacle
    /// threshold and cap.
    pub fn distance_map(&self, grid: &OccupancyGrid, bounds: CellBox) -> DistanceMap {
        DistanceMap::from_grid(grid, bounds, self.occupied_above, self.max_distance)
    }

    /// Log-likelihood of `scan` at `pose` against `map`.
    ///
    /// Errors: an invalid model or scan, a non-finite pose.
    pub fn log_likelihood(
        &self,
        map: &DistanceMap,
        scan: &LaserScan,
        pose: &Se2,
    ) -> Result<f64, LaserError> {
        self.validate()?;
        check_scan_and_pose(scan, pose)?;
        let range_max = scan.geometry.range_max;
        Ok(
            strided_points_in_body(scan, self.beam_stride, f64::INFINITY)
                .iter()
                .map(|p| self.point_log_likelihood(map.at(&pose.act(p)), range_max))
                .sum(),
        )
    }

    /// Log-likelihood of `scan` at `pose` against `grid`, on a distance map
    /// of the window holding the scan's end points grown by `max_distance`
    /// (prepared per call: to score many poses against one grid, build the
    /// [`DistanceMap`] once and use [`LikelihoodField::log_likelihood`]).
    ///
    /// Errors: as [`LikelihoodField::log_likelihood`].
    pub fn log_likelihood_on_grid(
        &self,
        grid: &OccupancyGrid,
        scan: &LaserScan,
        pose: &Se2,
    ) -> Result<f64, LaserError> {
        self.validate()?;
        check_scan_and_pose(scan, pose)?;
        let points = strided_points_in_body(scan, self.beam_stride, f64::INFINITY);
        let Some(first) = points.first() else {
            return Ok(0.0);
        };
        let c0 = grid.cell_of(&pose.act(first));
        let (mut lo, mut hi) = (c0, c0);
        for p in &points {
            let c = grid.cell_of(&pose.act(p));
            lo = (lo.0.min(c.0), lo.1.min(c.1));
            hi = (hi.0.max(c.0), hi.1.max(c.1));
        }
        let margin = (self.max_distance / grid.resolution()).ceil() as usize + 1;
        let map = self.distance_map(grid, CellBox::spanning(lo, hi).grown(margin));
        self.log_likelihood(&map, scan, pose)
    }
}

/// The beam end-point model: per return, `ln(z_hit * p + z_rand)`, `p` the
/// occupancy probability of the end point's cell.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EndPointModel {
    /// Weight of the cell's occupancy probability.
    pub z_hit: f64,
    /// Floor term (keeps a return in free space from zeroing the product).
    pub z_rand: f64,
    /// Use every `beam_stride`-th beam (at least 1).
    pub beam_stride: usize,
}

impl Default for EndPointModel {
    /// `z_hit 0.9`, `z_rand 0.05`, every beam.
    fn default() -> Self {
        Self {
            z_hit: 0.9,
            z_rand: 0.05,
            beam_stride: 1,
        }
    }
}

impl EndPointModel {
    /// Errors: a weight negative or NaN, `z_rand` zero, a zero stride.
    pub fn validate(&self) -> Result<(), LaserError> {
        if !(self.z_hit >= 0.0
            && self.z_rand > 0.0
            && self.z_hit.is_finite()
            && self.z_rand.is_finite())
        {
            return Err(LaserError::InvalidConfig(
                "end-point model needs z_hit >= 0 and z_rand > 0",
            ));
        }
        if self.beam_stride == 0 {
            return Err(LaserError::InvalidConfig("beam_stride must be at least 1"));
        }
        Ok(())
    }

    /// Log-likelihood of `scan` at `pose` against `grid`.
    ///
    /// Errors: an invalid model or scan, a non-finite pose.
    pub fn log_likelihood(
        &self,
        grid: &OccupancyGrid,
        scan: &LaserScan,
        pose: &Se2,
    ) -> Result<f64, LaserError> {
        self.validate()?;
        check_scan_and_pose(scan, pose)?;
        let sensor = pose.compose(&scan.geometry.mount);
        Ok(strided_returns(scan, self.beam_stride)
            .map(|(a, r)| {
                let end = sensor.act(&Vector2::new(r * a.cos(), r * a.sin()));
                let p = probability(grid.log_odds(grid.cell_of(&end)));
                (self.z_hit * p + self.z_rand).ln()
            })
            .sum())
    }
}

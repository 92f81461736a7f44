//! Planar laser scans: the measurement every laser estimator (grid FastSLAM,
//! the laser pose graph, occupancy mapping) meets data through.
//!
//! Conventions: beam `i` (0-based) points at `angle_min + i * angle_increment`
//! radians, counter-clockwise from the sensor's x axis, in the sensor frame;
//! the sensor frame is [`LaserGeometry::mount`] in the body frame
//! (`body_from_sensor`). A range outside `[range_min, range_max)` (or NaN) is
//! no return: the beam hit nothing that the sensor could measure. Units:
//! metres, radians, seconds.

use diptych_geometry::Se2;
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// The beam geometry and range limits of a planar laser.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LaserGeometry {
    /// Angle of beam 0 in the sensor frame, rad.
    pub angle_min: f64,
    /// Angle between consecutive beams, rad (positive: counter-clockwise).
    pub angle_increment: f64,
    /// Smallest valid range, m.
    pub range_min: f64,
    /// Ranges at or beyond this are no return, m.
    pub range_max: f64,
    /// Pose of the sensor in the body frame (`body_from_sensor`).
    pub mount: Se2,
}

impl LaserGeometry {
    /// Angle of beam `i` in the sensor frame, rad.
    pub fn angle(&self, i: usize) -> f64 {
        self.angle_min + i as f64 * self.angle_increment
    }

    /// Whether `range` is a return (finite and in `[range_min, range_max)`).
    pub fn is_return(&self, range: f64) -> bool {
        range.is_finite() && range >= self.range_min && range < self.range_max
    }

    /// Why the geometry is unusable, or `None`: every field finite,
    /// `0 <= range_min < range_max`, a non-zero increment.
    pub fn problem(&self) -> Option<&'static str> {
        let m = &self.mount;
        let finite = [
            self.angle_min,
            self.angle_increment,
            self.range_min,
            self.range_max,
            m.translation.x,
            m.translation.y,
            m.rotation.0.re,
            m.rotation.0.im,
        ]
        .iter()
        .all(|v| v.is_finite());
        if !finite {
            Some("a laser geometry value is NaN or infinite")
        } else if self.range_min < 0.0 || self.range_max <= self.range_min {
            Some("laser range limits must satisfy 0 <= range_min < range_max")
        } else if self.angle_increment == 0.0 {
            Some("laser angle increment is zero")
        } else {
            None
        }
    }
}

/// One planar laser scan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LaserScan {
    /// Time the scan was taken, s.
    pub time: f64,
    /// Beam geometry and range limits.
    pub geometry: LaserGeometry,
    /// One range per beam, m, beam 0 first; see [`LaserGeometry::is_return`].
    pub ranges: Vec<f64>,
}

impl LaserScan {
    /// `(beam angle in the sensor frame, range)` of every return.
    pub fn returns(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.ranges
            .iter()
            .enumerate()
            .filter(|(_, r)| self.geometry.is_return(**r))
            .map(|(i, r)| (self.geometry.angle(i), *r))
    }

    /// End points of the returns in the body frame.
    pub fn points_in_body(&self) -> Vec<Vector2<f64>> {
        let mount = &self.geometry.mount;
        self.returns()
            .map(|(a, r)| mount.act(&Vector2::new(r * a.cos(), r * a.sin())))
            .collect()
    }

    /// Why the scan is unusable, or `None`: a usable geometry, a finite
    /// time, at least one beam, no negative range (NaN or infinite ranges
    /// are allowed: they are no return).
    pub fn problem(&self) -> Option<&'static str> {
        if let Some(p) = self.geometry.problem() {
            Some(p)
        } else if !self.time.is_finite() {
            Some("scan time is NaN or infinite")
        } else if self.ranges.is_empty() {
            Some("scan has no beams")
        } else if self.ranges.iter().any(|r| *r < 0.0) {
            Some("scan has a negative range")
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn geometry() -> LaserGeometry {
        LaserGeometry {
            angle_min: -std::f64::consts::FRAC_PI_2,
            angle_increment: std::f64::consts::FRAC_PI_2,
            range_min: 0.1,
            range_max: 10.0,
            mount: Se2::new(0.5, 0.0, 0.0),
        }
    }

    #[test]
    fn returns_skip_out_of_range_beams_and_points_use_the_mount() {
        let scan = LaserScan {
            time: 1.0,
            geometry: geometry(),
            ranges: vec![2.0, 10.0, 0.05, f64::NAN],
        };
        assert_eq!(scan.problem(), None);
        let points = scan.points_in_body();
        assert_eq!(points.len(), 1);
        assert!((points[0] - Vector2::new(0.5, -2.0)).norm() < 1e-12);
        let bad = LaserScan {
            ranges: vec![-1.0],
            ..scan.clone()
        };
        assert!(bad.problem().is_some());
        let mut g = geometry();
        g.range_max = 0.0;
        assert!(g.problem().is_some());
    }
}

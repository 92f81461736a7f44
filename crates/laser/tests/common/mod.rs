//! Synthetic scans for the tests: rays cast against the line segments of a
//! room (test code only).
#![allow(dead_code)]

use diptych_core::{LaserGeometry, LaserScan};
use diptych_geometry::{LieGroup, Se2};
use diptych_models::noise::standard_normal;
use nalgebra::Vector2;
use rand::Rng;

/// A segment between two corners `(x, y)`, m.
pub type Segment = ((f64, f64), (f64, f64));

/// A world of wall segments, m.
pub struct Room {
    pub walls: Vec<(Vector2<f64>, Vector2<f64>)>,
}

fn v(x: f64, y: f64) -> Vector2<f64> {
    Vector2::new(x, y)
}

impl Room {
    /// A closed polygon through `corners` plus free-standing segments.
    pub fn new(corners: &[(f64, f64)], extra: &[Segment]) -> Self {
        let mut walls: Vec<_> = (0..corners.len())
            .map(|k| {
                let a = corners[k];
                let b = corners[(k + 1) % corners.len()];
                (v(a.0, a.1), v(b.0, b.1))
            })
            .collect();
        walls.extend(extra.iter().map(|(a, b)| (v(a.0, a.1), v(b.0, b.1))));
        Self { walls }
    }

    /// A 10 m x 8 m room, not aligned with the axes on one side, with a
    /// pillar and a slanted partition: enough structure to pin x, y, theta.
    pub fn office() -> Self {
        Self::new(
            &[
                (-5.0, -4.0),
                (5.0, -4.0),
                (5.0, 3.0),
                (4.0, 4.0),
                (-5.0, 4.0),
            ],
            &[
                ((1.0, 1.0), (2.0, 1.0)),
                ((2.0, 1.0), (2.0, 2.0)),
                ((2.0, 2.0), (1.0, 2.0)),
                ((1.0, 2.0), (1.0, 1.0)),
                ((-3.0, -2.5), (-1.5, -1.0)),
            ],
        )
    }

    /// A straight corridor `length` m long and 4 m wide along x from 0.
    pub fn corridor(length: f64) -> Self {
        Self::new(
            &[(0.0, -2.0), (length, -2.0), (length, 2.0), (0.0, 2.0)],
            &[],
        )
    }

    /// Distance along the ray `origin + t * dir` (unit `dir`) to the first
    /// wall, if any.
    pub fn cast(&self, origin: &Vector2<f64>, dir: &Vector2<f64>) -> Option<f64> {
        let cross = |a: &Vector2<f64>, b: &Vector2<f64>| a.x * b.y - a.y * b.x;
        self.walls
            .iter()
            .filter_map(|(a, b)| {
                let e = b - a;
                let denom = cross(dir, &e);
                if denom.abs() < 1e-12 {
                    return None;
                }
                let w = a - origin;
                let t = cross(&w, &e) / denom;
                let s = cross(&w, dir) / denom;
                (t > 1e-9 && (0.0..=1.0).contains(&s)).then_some(t)
            })
            .min_by(|x, y| x.total_cmp(y))
    }

    /// Distance from `p` to the nearest wall.
    pub fn distance(&self, p: &Vector2<f64>) -> f64 {
        self.walls
            .iter()
            .map(|(a, b)| {
                let e = b - a;
                let s = ((p - a).dot(&e) / e.norm_squared()).clamp(0.0, 1.0);
                (p - (a + s * e)).norm()
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// A scan at `pose` (`world_from_body`) with Gaussian range noise of
    /// standard deviation `sigma`; beams hitting nothing in range are
    /// returned as `range_max` (no return).
    pub fn scan<R: Rng>(
        &self,
        pose: &Se2,
        geometry: &LaserGeometry,
        sigma: f64,
        rng: &mut R,
    ) -> LaserScan {
        let sensor = pose.compose(&geometry.mount);
        let n = beams(geometry);
        let ranges = (0..n)
            .map(|k| {
                let a = sensor.theta() + geometry.angle(k);
                let dir = v(a.cos(), a.sin());
                match self.cast(&sensor.translation, &dir) {
                    Some(t) if t < geometry.range_max => {
                        let noisy = t + sigma * standard_normal(rng);
                        if geometry.is_return(noisy) {
                            noisy
                        } else {
                            geometry.range_max
                        }
                    }
                    _ => geometry.range_max,
                }
            })
            .collect();
        LaserScan {
            time: 0.0,
            geometry: *geometry,
            ranges,
        }
    }
}

/// Number of beams of [`laser`]-style geometries: a full turn.
pub fn beams(geometry: &LaserGeometry) -> usize {
    (2.0 * std::f64::consts::PI / geometry.angle_increment.abs()).round() as usize
}

/// A 360-beam scanner (1 degree apart) seeing 0.1-12 m, mounted 0.1 m ahead
/// of the body origin.
pub fn laser() -> LaserGeometry {
    LaserGeometry {
        angle_min: -std::f64::consts::PI,
        angle_increment: std::f64::consts::PI / 180.0,
        range_min: 0.1,
        range_max: 12.0,
        mount: Se2::new(0.1, 0.0, 0.0),
    }
}

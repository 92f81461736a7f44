//! The part of the world a sensor can see from one pose: the sector of the
//! sensor's field of view between its minimum range and an evidence range,
//! with its axis-aligned bounding box for spatial queries.
//!
//! The sensor sits at the body pose (`world_from_body`), bearing measured
//! from the body x axis, counter-clockwise positive; ranges in metres,
//! angles in radians.

use diptych_core::Sensor;
use diptych_geometry::Se2;
use nalgebra::Vector2;
use std::f64::consts::PI;

/// The sensor's sector in its own frame: range interval and field of
/// view, with the cosine and sine of the half field of view computed once,
/// so that placing it at a pose ([`Sector::seen_from`]) needs no
/// trigonometry.
#[derive(Clone, Copy, Debug)]
pub struct Sector {
    min_range: f64,
    max_range: f64,
    cos_half_fov: f64,
    sin_half_fov: f64,
}

impl Sector {
    /// The sector of `sensor` cut at `max_range` (at most the sensor's own
    /// maximum range).
    pub fn new(sensor: &Sensor, max_range: f64) -> Self {
        let half_fov = sensor.half_fov.min(PI);
        Self {
            min_range: sensor.min_range,
            max_range: max_range.min(sensor.max_range),
            cos_half_fov: half_fov.cos(),
            sin_half_fov: half_fov.sin(),
        }
    }

    /// The sector seen from `pose`.
    pub fn seen_from(&self, pose: &Se2) -> SensorView {
        SensorView {
            pose: *pose,
            sector: *self,
        }
    }
}

/// The sector seen from one pose.
#[derive(Clone, Copy, Debug)]
pub struct SensorView {
    pose: Se2,
    sector: Sector,
}

impl SensorView {
    /// The view of `sensor` from `pose`, cut at `max_range` (at most the
    /// sensor's own maximum range).
    pub fn new(sensor: &Sensor, pose: &Se2, max_range: f64) -> Self {
        Sector::new(sensor, max_range).seen_from(pose)
    }

    /// Whether a world point lies inside the range interval and the field
    /// of view (`|bearing| <= half_fov`, tested as `x_body >= r cos(half_fov)`,
    /// which is equivalent for `half_fov` in `[0, pi]`).
    pub fn contains(&self, point: &Vector2<f64>) -> bool {
        let s = &self.sector;
        let body = self.pose.inverse_act(point);
        let range_sq = body.norm_squared();
        let in_range =
            range_sq >= s.min_range * s.min_range && range_sq <= s.max_range * s.max_range;
        in_range && body.x >= range_sq.sqrt() * s.cos_half_fov
    }

    /// Corners `(low, high)` of an axis-aligned box holding the whole
    /// sector: its apex, the two edge ends and the end of every world axis
    /// direction inside the field of view (an axis `a` is inside when its
    /// body-frame x component, `a . heading`, is at least `cos(half_fov)`).
    /// The edge directions are the heading rotated by `+-half_fov`, from the
    /// pose's rotation and the sector's cosine and sine.
    pub fn bounds(&self) -> (Vector2<f64>, Vector2<f64>) {
        let s = &self.sector;
        let origin = self.pose.translation;
        let (c, sn) = (self.pose.rotation.cos(), self.pose.rotation.sin());
        let r = s.max_range.max(0.0);
        let (ch, sh) = (s.cos_half_fov, s.sin_half_fov);
        let left = Vector2::new(c * ch - sn * sh, sn * ch + c * sh);
        let right = Vector2::new(c * ch + sn * sh, sn * ch - c * sh);
        let axes = [
            (Vector2::new(1.0, 0.0), c),
            (Vector2::new(0.0, 1.0), sn),
            (Vector2::new(-1.0, 0.0), -c),
            (Vector2::new(0.0, -1.0), -sn),
        ];
        let inside = axes
            .into_iter()
            .filter(|&(_, along_heading)| along_heading >= ch)
            .map(|(axis, _)| axis);
        [left, right]
            .into_iter()
            .chain(inside)
            .map(|direction| origin + direction * r)
            .fold((origin, origin), |(low, high), p| {
                (low.inf(&p), high.sup(&p))
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use diptych_core::SensorKind;
    use nalgebra::Matrix2;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::f64::consts::FRAC_PI_2;

    fn sensor(half_fov: f64) -> Sensor {
        Sensor {
            kind: SensorKind::RangeBearing,
            covariance: Matrix2::identity(),
            min_range: 0.5,
            max_range: 20.0,
            half_fov,
            reliable_range: None,
            detection_probability: None,
        }
    }

    #[test]
    fn containment_matches_the_sensor_and_the_box_holds_the_sector() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for half_fov in [0.3, FRAC_PI_2, 2.5, PI] {
            let sensor = sensor(half_fov);
            let mut seen = 0;
            for _ in 0..400 {
                let pose = Se2::new(
                    rng.random_range(-10.0..10.0),
                    rng.random_range(-10.0..10.0),
                    rng.random_range(-PI..PI),
                );
                let view = SensorView::new(&sensor, &pose, 12.0);
                let (low, high) = view.bounds();
                let point = pose.translation
                    + Vector2::new(rng.random_range(-14.0..14.0), rng.random_range(-14.0..14.0));
                let body = pose.inverse_act(&point);
                let expected = sensor.sees(&body) && body.norm() <= 12.0;
                assert_eq!(view.contains(&point), expected, "{half_fov} {point:?}");
                if expected {
                    seen += 1;
                    let margin = 1e-9;
                    assert!(point.x >= low.x - margin && point.x <= high.x + margin);
                    assert!(point.y >= low.y - margin && point.y <= high.y + margin);
                }
            }
            assert!(seen > 10, "{half_fov}: only {seen} points in view");
        }
    }

    #[test]
    fn a_forward_half_plane_box_is_half_the_disc_box() {
        let view = SensorView::new(&sensor(FRAC_PI_2), &Se2::new(1.0, 2.0, 0.0), 10.0);
        let (low, high) = view.bounds();
        assert!((low - Vector2::new(1.0, -8.0)).norm() < 1e-9, "{low:?}");
        assert!((high - Vector2::new(11.0, 12.0)).norm() < 1e-9, "{high:?}");
    }
}

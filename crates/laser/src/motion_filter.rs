//! The travelled-path trigger of laser SLAM: a scan is used once the robot
//! has travelled far enough or turned enough since the last scan used
//! (GMapping's `linearUpdate` and `angularUpdate`; Cartographer's motion
//! filter plays the same part). Grid FastSLAM processes a scan when it
//! fires, local SLAM makes a node.

use diptych_geometry::Se2;

/// Sums the path since the last scan used and says when it reaches the
/// thresholds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotionFilter {
    /// Distance along the path, m: the sum of the increments' translation
    /// norms.
    pub linear_update: f64,
    /// Turn, rad: the sum of the increments' absolute heading changes.
    pub angular_update: f64,
    travelled: f64,
    turned: f64,
}

impl MotionFilter {
    /// A filter with nothing travelled yet.
    pub fn new(linear_update: f64, angular_update: f64) -> Self {
        Self {
            linear_update,
            angular_update,
            travelled: 0.0,
            turned: 0.0,
        }
    }

    /// Adds one motion increment (`previous_from_next`, as a control
    /// moves the body).
    pub fn push(&mut self, increment: &Se2) {
        self.travelled += increment.translation.norm();
        self.turned += increment.theta().abs();
    }

    /// Whether the path travelled or the turn reaches its threshold.
    pub fn reached(&self) -> bool {
        self.travelled >= self.linear_update || self.turned >= self.angular_update
    }

    /// Starts a new path (the scan was used).
    pub fn restart(&mut self) {
        self.travelled = 0.0;
        self.turned = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fires_on_the_summed_path_or_turn() {
        let mut f = MotionFilter::new(1.0, 0.5);
        f.push(&Se2::new(0.6, 0.0, 0.1));
        assert!(!f.reached());
        // Back and forth counts as path, not as displacement.
        f.push(&Se2::new(-0.5, 0.0, -0.1));
        assert!(f.reached());
        f.restart();
        assert!(!f.reached());
        f.push(&Se2::new(0.0, 0.0, 0.3));
        f.push(&Se2::new(0.0, 0.0, -0.3));
        assert!(f.reached());
    }
}

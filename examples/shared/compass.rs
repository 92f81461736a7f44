//! The compass of the custom-variable examples: its readings carry an
//! unknown constant heading offset, a variable of the user's own type.
//! Included by `custom_variable.rs` and `isam2_online.rs`.

use diptych::geometry::{LieGroup, Se2, So2};
use diptych::smoother::{BinaryResidual, Variable};
use nalgebra::{Matrix1, Matrix1x3, Vector1};

/// The compass's heading offset: it reads `heading + offset`. Tangent:
/// one angle in radians, `B (+) d = B * Exp(d)` in SO2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadingOffset(pub So2);

impl Variable<1> for HeadingOffset {
    fn oplus(&self, delta: &Vector1<f64>) -> Self {
        Self(self.0.retract(delta))
    }
    fn all_finite(&self) -> bool {
        self.0.cos().is_finite() && self.0.sin().is_finite()
    }
}

/// A compass reading `z` (radians) of a pose through the offset `B`:
/// `r = Log(Exp(z)^-1 * R(theta) * B)`. The right perturbations of the
/// heading and of the offset each move `r` by their increment, so the
/// Jacobians are `[0, 0, 1]` and `1`.
#[derive(Debug, Clone, Copy)]
pub struct BiasedCompass {
    /// The reading, radians.
    pub z: f64,
}

impl BinaryResidual<3, 1, 1> for BiasedCompass {
    type A = Se2;
    type B = HeadingOffset;
    fn evaluate(
        &self,
        pose: &Se2,
        offset: &HeadingOffset,
    ) -> (Vector1<f64>, Matrix1x3<f64>, Matrix1<f64>) {
        let predicted = pose.rotation.compose(&offset.0);
        let r = So2::from_angle(self.z).between(&predicted).log();
        (r, Matrix1x3::new(0.0, 0.0, 1.0), Matrix1::identity())
    }
}

/// A fixed, zero-mean-looking error sequence standing in for sensor noise.
pub fn error(k: usize, scale: f64) -> f64 {
    scale * (1.7 * k as f64 + 0.3).sin()
}

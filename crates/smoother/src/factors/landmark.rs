//! Factors between a pose and a point landmark, written on the shared
//! measurement models of `diptych-models` ([`models::RangeBearing2`],
//! [`models::Position2`], [`models::Point3`]) so that the smoother, FastSLAM
//! and EKF-SLAM linearise exactly the same functions.
//!
//! The landmark is a world-frame point `l`; `q = R^T (l - t)` is the
//! landmark in the body frame of the pose. Every residual is
//! `r = predicted - z` (the negated innovation of the model's
//! `residual(z, predicted)`, so angles are wrapped to (-pi, pi] exactly as
//! the filters wrap them), and its Jacobians are the model's prediction
//! Jacobians. Pose Jacobians are over the pose's tangent (`[x, y, theta]`,
//! `[omega, v]`), right perturbation. The models' noise plays no part here:
//! the factor carries its own noise model.

use crate::factor::BinaryResidual;
use diptych_geometry::{Se2, Se3};
use diptych_models::measurement as models;
use diptych_models::{Gaussian, MeasurementModel};
use nalgebra::{
    Matrix1x2, Matrix1x3, Matrix1x6, Matrix2, Matrix2x3, Matrix3, Matrix3x6, Vector1, Vector2,
    Vector3,
};
use std::sync::LazyLock;

/// Unit noise for the shared models, whose noise the factors do not use.
fn unit_noise<const D: usize>() -> Gaussian<D> {
    Gaussian::isotropic(1.0).expect("unit noise is a valid Gaussian")
}

static RANGE_BEARING: LazyLock<models::RangeBearing2> =
    LazyLock::new(|| models::RangeBearing2::new(unit_noise()));
static POSITION2: LazyLock<models::Position2> =
    LazyLock::new(|| models::Position2::new(unit_noise()));
static POINT3: LazyLock<models::Point3> = LazyLock::new(|| models::Point3::new(unit_noise()));

/// `predicted - z` by the model's innovation, with the prediction Jacobians.
#[allow(clippy::type_complexity)]
fn model_residual<M, const P: usize, const Z: usize, const L: usize>(
    model: &M,
    pose: &M::Pose,
    landmark: &nalgebra::SVector<f64, L>,
    z: &nalgebra::SVector<f64, Z>,
) -> (
    nalgebra::SVector<f64, Z>,
    nalgebra::SMatrix<f64, Z, P>,
    nalgebra::SMatrix<f64, Z, L>,
)
where
    M: MeasurementModel<P, Z, L>,
{
    let (predicted, d_pose, d_landmark) = model.predict_with_jacobians(pose, landmark);
    (-model.residual(z, &predicted), d_pose, d_landmark)
}

/// Landmark position in the body frame of a planar pose ([`models::Position2`]):
/// `r = q - z`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RelativePosition2 {
    /// Measured body-frame position (metres).
    pub z: Vector2<f64>,
}

impl BinaryResidual<3, 2, 2> for RelativePosition2 {
    type A = Se2;
    type B = Vector2<f64>;
    fn evaluate(
        &self,
        pose: &Se2,
        l: &Vector2<f64>,
    ) -> (Vector2<f64>, Matrix2x3<f64>, Matrix2<f64>) {
        model_residual(&*POSITION2, pose, l, &self.z)
    }
}

/// Landmark position in the body frame of a spatial pose ([`models::Point3`]):
/// `r = q - z`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RelativePosition3 {
    /// Measured body-frame position (metres).
    pub z: Vector3<f64>,
}

impl BinaryResidual<6, 3, 3> for RelativePosition3 {
    type A = Se3;
    type B = Vector3<f64>;
    fn evaluate(
        &self,
        pose: &Se3,
        l: &Vector3<f64>,
    ) -> (Vector3<f64>, Matrix3x6<f64>, Matrix3<f64>) {
        model_residual(&*POINT3, pose, l, &self.z)
    }
}

/// Range and bearing of a landmark from a planar pose
/// ([`models::RangeBearing2`]): `r = [|q| - range, wrap(atan2(q_y, q_x) -
/// bearing)]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RangeBearing2Residual {
    /// Measured range (metres).
    pub range: f64,
    /// Measured bearing from the body x axis (radians, counter-clockwise).
    pub bearing: f64,
}

impl BinaryResidual<3, 2, 2> for RangeBearing2Residual {
    type A = Se2;
    type B = Vector2<f64>;
    fn evaluate(
        &self,
        pose: &Se2,
        l: &Vector2<f64>,
    ) -> (Vector2<f64>, Matrix2x3<f64>, Matrix2<f64>) {
        let z = Vector2::new(self.range, self.bearing);
        model_residual(&*RANGE_BEARING, pose, l, &z)
    }
}

/// Range of a landmark from a planar pose, the range row of
/// [`models::RangeBearing2`]: `r = |q| - range`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Range2 {
    /// Measured range (metres).
    pub range: f64,
}

impl BinaryResidual<3, 2, 1> for Range2 {
    type A = Se2;
    type B = Vector2<f64>;
    fn evaluate(
        &self,
        pose: &Se2,
        l: &Vector2<f64>,
    ) -> (Vector1<f64>, Matrix1x3<f64>, Matrix1x2<f64>) {
        // The bearing of the full observation is matched exactly, so only
        // the range row carries a residual.
        let predicted_bearing = RANGE_BEARING.predict(pose, l).y;
        range_bearing_row(pose, l, &Vector2::new(self.range, predicted_bearing), 0)
    }
}

/// Row `row` (0: range, 1: bearing) of the range-bearing residual against
/// `z`, with its Jacobians.
fn range_bearing_row(
    pose: &Se2,
    l: &Vector2<f64>,
    z: &Vector2<f64>,
    row: usize,
) -> (Vector1<f64>, Matrix1x3<f64>, Matrix1x2<f64>) {
    let (r, d_pose, d_l) = model_residual(&*RANGE_BEARING, pose, l, z);
    (
        Vector1::new(r[row]),
        d_pose.row(row).into_owned(),
        d_l.row(row).into_owned(),
    )
}

/// Bearing of a landmark from a planar pose, the bearing row of
/// [`models::RangeBearing2`]: `r = wrap(atan2(q_y, q_x) - bearing)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bearing2 {
    /// Measured bearing from the body x axis (radians, counter-clockwise).
    pub bearing: f64,
}

impl BinaryResidual<3, 2, 1> for Bearing2 {
    type A = Se2;
    type B = Vector2<f64>;
    fn evaluate(
        &self,
        pose: &Se2,
        l: &Vector2<f64>,
    ) -> (Vector1<f64>, Matrix1x3<f64>, Matrix1x2<f64>) {
        let predicted_range = RANGE_BEARING.predict(pose, l).x;
        range_bearing_row(pose, l, &Vector2::new(predicted_range, self.bearing), 1)
    }
}

/// Range of a landmark from a spatial pose, the norm of the body-frame
/// position of [`models::Point3`]: `r = |q| - range`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Range3 {
    /// Measured range (metres).
    pub range: f64,
}

impl BinaryResidual<6, 3, 1> for Range3 {
    type A = Se3;
    type B = Vector3<f64>;
    fn evaluate(
        &self,
        pose: &Se3,
        l: &Vector3<f64>,
    ) -> (Vector1<f64>, Matrix1x6<f64>, Matrix1x3<f64>) {
        let (q, dq_pose, dq_l) = POINT3.predict_with_jacobians(pose, l);
        let range = q.norm();
        if range <= f64::MIN_POSITIVE {
            // At the sensor the direction is undefined: no information.
            return (
                Vector1::new(range - self.range),
                Matrix1x6::zeros(),
                Matrix1x3::zeros(),
            );
        }
        let d_range = q.transpose() / range;
        (
            Vector1::new(range - self.range),
            d_range * dq_pose,
            d_range * dq_l,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn residual_is_prediction_minus_measurement_with_wrapped_bearing() {
        let pose = Se2::new(1.0, 2.0, 0.5);
        let l = Vector2::new(-3.0, 2.5);
        let predicted = RANGE_BEARING.predict(&pose, &l);
        // A measured bearing on the other side of the +-pi cut.
        let factor = RangeBearing2Residual {
            range: predicted.x - 0.25,
            bearing: predicted.y - std::f64::consts::TAU + 0.1,
        };
        let (r, _, _) = factor.evaluate(&pose, &l);
        assert!((r.x - 0.25).abs() < 1e-12, "{r}");
        assert!((r.y + 0.1).abs() < 1e-12, "{r}");
    }

    #[test]
    fn range_and_bearing_rows_match_the_joint_factor() {
        let pose = Se2::new(-0.5, 0.2, -2.0);
        let l = Vector2::new(3.0, -1.0);
        let joint = RangeBearing2Residual {
            range: 2.0,
            bearing: 0.7,
        }
        .evaluate(&pose, &l);
        let range = Range2 { range: 2.0 }.evaluate(&pose, &l);
        let bearing = Bearing2 { bearing: 0.7 }.evaluate(&pose, &l);
        assert!((range.0.x - joint.0.x).abs() < 1e-12);
        assert!((bearing.0.x - joint.0.y).abs() < 1e-12);
        assert_eq!(range.1, joint.1.fixed_rows::<1>(0).into_owned());
        assert_eq!(bearing.2, joint.2.fixed_rows::<1>(1).into_owned());
    }
}

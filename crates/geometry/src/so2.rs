use crate::LieGroup;
use nalgebra::{Matrix1, Matrix2, Matrix2x1, SMatrix, SVector, UnitComplex, Vector1, Vector2};
use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, TAU};

/// Wraps an angle (radians) to (-pi, pi]. An angle already in that range
/// is returned unchanged (bit for bit); others lose only the rounding of one
/// `% TAU` and one addition of `TAU`.
pub fn wrap_angle(theta: f64) -> f64 {
    let r = theta % TAU;
    if r <= -PI {
        r + TAU
    } else if r > PI {
        r - TAU
    } else {
        r
    }
}

/// Planar rotation, stored as a unit complex number. Tangent `[theta]`
/// (radians, counter-clockwise).
#[derive(Copy, Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct So2(pub UnitComplex<f64>);

impl So2 {
    /// Rotation by `theta` radians (counter-clockwise).
    pub fn from_angle(theta: f64) -> Self {
        Self(UnitComplex::new(theta))
    }
    /// Rotation with the given `cos` and `sin` (normalised; `None` if both are
    /// zero or either is not finite).
    pub fn from_cos_sin(cos: f64, sin: f64) -> Option<Self> {
        let norm = cos.hypot(sin);
        (norm.is_finite() && norm > 0.0)
            .then(|| Self(UnitComplex::from_cos_sin_unchecked(cos / norm, sin / norm)))
    }
    /// Rotation angle in (-pi, pi].
    pub fn angle(&self) -> f64 {
        let theta = self.sin().atan2(self.cos());
        if theta == -PI { PI } else { theta }
    }
    /// `cos(angle)`, read from storage.
    pub fn cos(&self) -> f64 {
        self.0.re
    }
    /// `sin(angle)`, read from storage.
    pub fn sin(&self) -> f64 {
        self.0.im
    }
    /// 2x2 rotation matrix.
    pub fn matrix(&self) -> Matrix2<f64> {
        let (c, s) = (self.cos(), self.sin());
        Matrix2::new(c, -s, s, c)
    }
    /// Rotates a point.
    pub fn rotate(&self, p: &Vector2<f64>) -> Vector2<f64> {
        let (c, s) = (self.cos(), self.sin());
        Vector2::new(c * p.x - s * p.y, s * p.x + c * p.y)
    }
    /// [`So2::rotate`] with its Jacobians w.r.t. the rotation (right
    /// perturbation, `R [1]x p`) and the point (`R`).
    pub fn rotate_with_jacobians(
        &self,
        p: &Vector2<f64>,
    ) -> (Vector2<f64>, Matrix2x1<f64>, Matrix2<f64>) {
        let rp = self.rotate(p);
        (rp, Matrix2x1::new(-rp.y, rp.x), self.matrix())
    }
    /// Rotates a point by the inverse rotation: `R^T p`.
    pub fn inverse_rotate(&self, p: &Vector2<f64>) -> Vector2<f64> {
        let (c, s) = (self.cos(), self.sin());
        Vector2::new(c * p.x + s * p.y, -s * p.x + c * p.y)
    }
    /// True if the two angles differ by at most `tol` radians (modulo 2 pi).
    pub fn approx_eq(&self, other: &Self, tol: f64) -> bool {
        self.local(other).norm() <= tol
    }
}

impl std::fmt::Display for So2 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "So2({} rad)", self.angle())
    }
}

impl LieGroup<1> for So2 {
    fn identity() -> Self {
        Self(UnitComplex::identity())
    }
    fn compose(&self, other: &Self) -> Self {
        Self(self.0 * other.0)
    }
    fn inverse(&self) -> Self {
        Self(self.0.inverse())
    }
    fn exp(xi: &SVector<f64, 1>) -> Self {
        Self::from_angle(xi[0])
    }
    fn log(&self) -> SVector<f64, 1> {
        Vector1::new(self.angle())
    }
    fn adjoint(&self) -> SMatrix<f64, 1, 1> {
        Matrix1::identity()
    }
    fn right_jacobian(_xi: &SVector<f64, 1>) -> SMatrix<f64, 1, 1> {
        Matrix1::identity()
    }
    fn right_jacobian_inverse(_xi: &SVector<f64, 1>) -> SMatrix<f64, 1, 1> {
        Matrix1::identity()
    }
    fn compose_with_jacobians(
        &self,
        other: &Self,
    ) -> (Self, SMatrix<f64, 1, 1>, SMatrix<f64, 1, 1>) {
        (
            self.compose(other),
            Matrix1::identity(),
            Matrix1::identity(),
        )
    }
    fn inverse_with_jacobian(&self) -> (Self, SMatrix<f64, 1, 1>) {
        (self.inverse(), -Matrix1::identity())
    }
    fn between_with_jacobians(
        &self,
        other: &Self,
    ) -> (Self, SMatrix<f64, 1, 1>, SMatrix<f64, 1, 1>) {
        (
            self.between(other),
            -Matrix1::identity(),
            Matrix1::identity(),
        )
    }
}

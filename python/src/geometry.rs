//! `Pose2` and `Pose3`: SE2 and SE3 poses (`world_from_body`) with the
//! group operations of `diptych-geometry`.

use crate::arrays::{square, to_matrix, to_vector, vector};
use diptych_geometry::{LieGroup, Se2, Se3, So3};
use nalgebra::{Matrix3, Vector2, Vector3, Vector6};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// A planar pose `world_from_body`: heading `theta` (radians), position
/// `(x, y)` (metres). Tangent order `[x, y, theta]`; `exp`/`log` and
/// `retract`/`local` are right-perturbation: `p.retract(d) = p * Pose2.exp(d)`.
#[pyclass(module = "diptych", frozen, eq)]
#[derive(Clone, Copy, PartialEq)]
pub struct Pose2(pub Se2);

#[pymethods]
impl Pose2 {
    #[new]
    #[pyo3(signature = (x=0.0, y=0.0, theta=0.0))]
    fn new(x: f64, y: f64, theta: f64) -> Self {
        Self(Se2::new(x, y, theta))
    }
    /// The pose of a 3x3 homogeneous matrix (its rotation block is projected
    /// onto SO2 through its angle).
    #[staticmethod]
    fn from_matrix(m: &Bound<'_, PyAny>) -> PyResult<Self> {
        let m: Matrix3<f64> = square::<3>(m, "Pose2.from_matrix")?;
        Ok(Self(Se2::new(
            m[(0, 2)],
            m[(1, 2)],
            m[(1, 0)].atan2(m[(0, 0)]),
        )))
    }
    /// The group exponential of a tangent vector `[x, y, theta]`.
    #[staticmethod]
    fn exp(xi: &Bound<'_, PyAny>) -> PyResult<Self> {
        let v = vector(xi, Some(3), "Pose2.exp")?;
        Ok(Self(Se2::exp(&Vector3::new(v[0], v[1], v[2]))))
    }
    /// The identity pose.
    #[staticmethod]
    fn identity() -> Self {
        Self(Se2::identity())
    }
    /// x (metres).
    #[getter]
    fn x(&self) -> f64 {
        self.0.x()
    }
    /// y (metres).
    #[getter]
    fn y(&self) -> f64 {
        self.0.y()
    }
    /// Heading (radians, in (-pi, pi]).
    #[getter]
    fn theta(&self) -> f64 {
        self.0.theta()
    }
    /// `self * other`.
    fn compose(&self, other: &Pose2) -> Self {
        Self(self.0.compose(&other.0))
    }
    fn __mul__(&self, other: &Pose2) -> Self {
        self.compose(other)
    }
    /// The inverse pose.
    fn inverse(&self) -> Self {
        Self(self.0.inverse())
    }
    /// `self^-1 * other`: `other` seen from `self`.
    fn between(&self, other: &Pose2) -> Self {
        Self(self.0.between(&other.0))
    }
    /// The group logarithm `[x, y, theta]`.
    fn log<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        to_vector(py, self.0.log().as_slice())
    }
    /// `self * exp(xi)`.
    fn retract(&self, xi: &Bound<'_, PyAny>) -> PyResult<Self> {
        Ok(self.compose(&Self::exp(xi)?))
    }
    /// `log(self^-1 * other)`.
    fn local<'py>(&self, py: Python<'py>, other: &Pose2) -> Bound<'py, numpy::PyArray1<f64>> {
        to_vector(py, self.0.local(&other.0).as_slice())
    }
    /// The 3x3 homogeneous matrix.
    fn matrix<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray2<f64>> {
        to_matrix(py, &self.0.matrix())
    }
    /// The point `p` (body frame) in the world frame: `R p + t`.
    fn transform_from<'py>(
        &self,
        py: Python<'py>,
        p: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
        let v = vector(p, Some(2), "Pose2.transform_from")?;
        Ok(to_vector(
            py,
            self.0.act(&Vector2::new(v[0], v[1])).as_slice(),
        ))
    }
    /// The point `p` (world frame) in the body frame: `R^T (p - t)`.
    fn transform_to<'py>(
        &self,
        py: Python<'py>,
        p: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
        let v = vector(p, Some(2), "Pose2.transform_to")?;
        Ok(to_vector(
            py,
            self.0.inverse_act(&Vector2::new(v[0], v[1])).as_slice(),
        ))
    }
    /// The adjoint matrix (3x3, tangent order `[x, y, theta]`).
    fn adjoint<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray2<f64>> {
        to_matrix(py, &self.0.adjoint())
    }
    /// `[x, y, theta]`.
    #[pyo3(name = "to_array")]
    fn array<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        to_vector(py, &[self.0.x(), self.0.y(), self.0.theta()])
    }
    fn __repr__(&self) -> String {
        format!(
            "Pose2(x={}, y={}, theta={})",
            self.0.x(),
            self.0.y(),
            self.0.theta()
        )
    }
    fn __getnewargs__(&self) -> (f64, f64, f64) {
        (self.0.x(), self.0.y(), self.0.theta())
    }
}

/// A spatial pose `world_from_body`: a rotation (unit quaternion
/// `[qx, qy, qz, qw]`) and a translation `[x, y, z]` (metres). Tangent
/// order `[omega, v]` (rotation first, as GTSAM); right perturbation,
/// `p.retract(d) = p * Pose3.exp(d)`.
#[pyclass(module = "diptych", frozen, eq)]
#[derive(Clone, Copy, PartialEq)]
pub struct Pose3(pub Se3);

#[pymethods]
impl Pose3 {
    /// From a translation and a quaternion `[qx, qy, qz, qw]` (normalised;
    /// default identity).
    #[new]
    #[pyo3(signature = (translation=None, quaternion=None))]
    fn new(
        translation: Option<&Bound<'_, PyAny>>,
        quaternion: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let t = match translation {
            Some(t) => vector(t, Some(3), "Pose3 translation")?,
            None => vec![0.0; 3],
        };
        let q = match quaternion {
            Some(q) => vector(q, Some(4), "Pose3 quaternion")?,
            None => vec![0.0, 0.0, 0.0, 1.0],
        };
        let rotation = So3::from_xyzw(q[0], q[1], q[2], q[3]).ok_or_else(|| {
            PyValueError::new_err(format!("Pose3: quaternion {q:?} is zero or not finite"))
        })?;
        Ok(Self(Se3::from_parts(
            rotation,
            Vector3::new(t[0], t[1], t[2]),
        )))
    }
    /// `(x, y, z)` with rotation `Rz(yaw) Ry(pitch) Rx(roll)` (GTSAM's `Rot3::Ypr`).
    #[staticmethod]
    fn from_rpy(x: f64, y: f64, z: f64, roll: f64, pitch: f64, yaw: f64) -> Self {
        Self(Se3::new(x, y, z, roll, pitch, yaw))
    }
    /// The pose of a 4x4 homogeneous matrix (its rotation block projected
    /// onto the nearest rotation).
    #[staticmethod]
    fn from_matrix(m: &Bound<'_, PyAny>) -> PyResult<Self> {
        let m = square::<4>(m, "Pose3.from_matrix")?;
        let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
        let rotation = So3::from_matrix(&r)
            .ok_or_else(|| PyValueError::new_err("Pose3.from_matrix: not a finite matrix"))?;
        Ok(Self(Se3::from_parts(
            rotation,
            m.fixed_view::<3, 1>(0, 3).into_owned(),
        )))
    }
    /// The group exponential of a tangent vector `[omega, v]`.
    #[staticmethod]
    fn exp(xi: &Bound<'_, PyAny>) -> PyResult<Self> {
        let v = vector(xi, Some(6), "Pose3.exp")?;
        Ok(Self(Se3::exp(&Vector6::from_column_slice(&v))))
    }
    /// The identity pose.
    #[staticmethod]
    fn identity() -> Self {
        Self(Se3::identity())
    }
    /// `[x, y, z]` (metres).
    #[getter]
    fn translation<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        to_vector(py, self.0.translation.as_slice())
    }
    /// `[qx, qy, qz, qw]` with `qw >= 0`.
    #[getter]
    fn quaternion<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        to_vector(py, &self.0.rotation.to_xyzw())
    }
    /// The 3x3 rotation matrix.
    fn rotation_matrix<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray2<f64>> {
        to_matrix(py, &self.0.rotation.matrix())
    }
    /// `self * other`.
    fn compose(&self, other: &Pose3) -> Self {
        Self(self.0.compose(&other.0))
    }
    fn __mul__(&self, other: &Pose3) -> Self {
        self.compose(other)
    }
    /// The inverse pose.
    fn inverse(&self) -> Self {
        Self(self.0.inverse())
    }
    /// `self^-1 * other`.
    fn between(&self, other: &Pose3) -> Self {
        Self(self.0.between(&other.0))
    }
    /// The group logarithm `[omega, v]`.
    fn log<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        to_vector(py, self.0.log().as_slice())
    }
    /// `self * exp(xi)`.
    fn retract(&self, xi: &Bound<'_, PyAny>) -> PyResult<Self> {
        Ok(self.compose(&Self::exp(xi)?))
    }
    /// `log(self^-1 * other)`.
    fn local<'py>(&self, py: Python<'py>, other: &Pose3) -> Bound<'py, numpy::PyArray1<f64>> {
        to_vector(py, self.0.local(&other.0).as_slice())
    }
    /// The 4x4 homogeneous matrix.
    fn matrix<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray2<f64>> {
        to_matrix(py, &self.0.matrix())
    }
    /// The point `p` (body frame) in the world frame: `R p + t`.
    fn transform_from<'py>(
        &self,
        py: Python<'py>,
        p: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
        let v = vector(p, Some(3), "Pose3.transform_from")?;
        Ok(to_vector(
            py,
            self.0.act(&Vector3::new(v[0], v[1], v[2])).as_slice(),
        ))
    }
    /// The point `p` (world frame) in the body frame: `R^T (p - t)`.
    fn transform_to<'py>(
        &self,
        py: Python<'py>,
        p: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
        let v = vector(p, Some(3), "Pose3.transform_to")?;
        Ok(to_vector(
            py,
            self.0
                .inverse_act(&Vector3::new(v[0], v[1], v[2]))
                .as_slice(),
        ))
    }
    /// The adjoint matrix (6x6, tangent order `[omega, v]`).
    fn adjoint<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray2<f64>> {
        to_matrix(py, &self.0.adjoint())
    }
    /// `[x, y, z, qx, qy, qz, qw]` (the TUM and g2o order).
    #[pyo3(name = "to_array")]
    fn array<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        to_vector(py, &pose3_row(&self.0))
    }
    fn __repr__(&self) -> String {
        let t = self.0.translation;
        let q = self.0.rotation.to_xyzw();
        format!(
            "Pose3(translation=[{}, {}, {}], quaternion=[{}, {}, {}, {}])",
            t.x, t.y, t.z, q[0], q[1], q[2], q[3]
        )
    }
}

/// `[x, y, z, qx, qy, qz, qw]`.
pub fn pose3_row(p: &Se3) -> Vec<f64> {
    let t = p.translation;
    let q = p.rotation.to_xyzw();
    vec![t.x, t.y, t.z, q[0], q[1], q[2], q[3]]
}

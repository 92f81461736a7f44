//! `Factor`: the built-in factors (the measurements of a pose graph, as
//! `diptych_core::FactorKind`) with their noise and an optional robust
//! kernel.

use crate::arrays::{to_matrix, vector};
use crate::errors;
use crate::geometry::{Pose2, Pose3};
use crate::noise::Noise;
use crate::values::{extract_key, key_text, value_to_py};
use diptych_core::{FactorKind, Value, VarId};
use diptych_smoother::{GraphFactor, RobustKernel};
use nalgebra::{DMatrix, Vector2, Vector3};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// Parses a robust kernel as the command line's `--kernel` does:
/// `name[:constant]`, e.g. `"huber:1.345"` (huber, cauchy, geman-mcclure,
/// tukey, welsch, dcs).
pub fn parse_kernel(kernel: Option<&str>) -> PyResult<Option<RobustKernel>> {
    kernel
        .map(|k| k.parse::<RobustKernel>())
        .transpose()
        .map_err(|e| PyValueError::new_err(e.to_string()))
}

/// A kernel's text, as `parse_kernel` reads it.
pub fn kernel_text(kernel: &RobustKernel) -> String {
    let name = match kernel {
        RobustKernel::Huber(_) => "huber",
        RobustKernel::Cauchy(_) => "cauchy",
        RobustKernel::GemanMcClure(_) => "geman-mcclure",
        RobustKernel::Tukey(_) => "tukey",
        RobustKernel::Welsch(_) => "welsch",
        RobustKernel::Dcs(_) => "dcs",
    };
    format!("{name}:{}", kernel.constant())
}

/// A built-in factor: a measurement (`between`, `prior`, `position`,
/// `range_bearing`) with its noise model and an optional robust kernel.
/// The noise is over the measurement's tangent order: `[x, y, theta]` (SE2),
/// `[omega, v]` (SE3), `[x, y(, z)]` (position), `[range, bearing]`.
#[pyclass(module = "diptych", frozen)]
#[derive(Clone, Debug)]
pub struct Factor {
    pub kind: FactorKind,
    pub kernel: Option<RobustKernel>,
}

impl Factor {
    /// The smoother's factor.
    pub fn graph_factor(&self) -> PyResult<Box<dyn GraphFactor>> {
        diptych_smoother::factors::from_kind(&self.kind, self.kernel).map_err(errors::solver)
    }
}

fn pose_key(obj: &Bound<'_, PyAny>) -> PyResult<VarId> {
    let var = extract_key(obj)?;
    match var {
        VarId::Pose(_) => Ok(var),
        VarId::Landmark(_) => Err(PyValueError::new_err(format!(
            "{}: a pose key ('x') is needed here",
            key_text(var)
        ))),
    }
}

fn landmark_key(obj: &Bound<'_, PyAny>) -> PyResult<VarId> {
    let var = extract_key(obj)?;
    match var {
        VarId::Landmark(_) => Ok(var),
        VarId::Pose(_) => Err(PyValueError::new_err(format!(
            "{}: a landmark key ('l') is needed here",
            key_text(var)
        ))),
    }
}

/// `(information as a dense matrix, measured value, keys)` of a kind.
pub fn describe(kind: &FactorKind) -> (&'static str, Vec<VarId>, Value, DMatrix<f64>) {
    fn dense<const D: usize>(m: &nalgebra::SMatrix<f64, D, D>) -> DMatrix<f64> {
        DMatrix::from_column_slice(D, D, m.as_slice())
    }
    match *kind {
        FactorKind::Between2 {
            from,
            to,
            z,
            information,
        } => (
            "between2",
            vec![from, to],
            Value::Pose2(z),
            dense(&information),
        ),
        FactorKind::Between3 {
            from,
            to,
            z,
            information,
        } => (
            "between3",
            vec![from, to],
            Value::Pose3(z),
            dense(&information),
        ),
        FactorKind::Prior2 {
            var,
            z,
            information,
        } => ("prior2", vec![var], Value::Pose2(z), dense(&information)),
        FactorKind::Prior3 {
            var,
            z,
            information,
        } => ("prior3", vec![var], Value::Pose3(z), dense(&information)),
        FactorKind::Position2 {
            pose,
            landmark,
            z,
            information,
        } => (
            "position2",
            vec![pose, landmark],
            Value::Point2(z),
            dense(&information),
        ),
        FactorKind::Position3 {
            pose,
            landmark,
            z,
            information,
        } => (
            "position3",
            vec![pose, landmark],
            Value::Point3(z),
            dense(&information),
        ),
        FactorKind::RangeBearing2 {
            pose,
            landmark,
            range,
            bearing,
            information,
        } => (
            "range_bearing2",
            vec![pose, landmark],
            Value::Point2(Vector2::new(range, bearing)),
            dense(&information),
        ),
    }
}

/// A factor kind as a plain dict: `kind`, `keys`, `measurement`
/// (`Pose2`/`Pose3`, a point, or `[range, bearing]`), `information`.
pub fn kind_to_dict<'py>(
    py: Python<'py>,
    kind: &FactorKind,
) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
    let (name, keys, z, information) = describe(kind);
    let d = pyo3::types::PyDict::new(py);
    d.set_item("kind", name)?;
    d.set_item(
        "keys",
        keys.iter().map(|k| key_text(*k)).collect::<Vec<_>>(),
    )?;
    d.set_item("measurement", value_to_py(py, &z)?)?;
    d.set_item("information", to_matrix(py, &information))?;
    Ok(d)
}

#[pymethods]
impl Factor {
    /// `z ~ x_a^-1 x_b` between two poses (`z` a `Pose2` or a `Pose3`).
    #[staticmethod]
    #[pyo3(signature = (a, b, z, noise, kernel=None))]
    fn between(
        a: &Bound<'_, PyAny>,
        b: &Bound<'_, PyAny>,
        z: &Bound<'_, PyAny>,
        noise: &Noise,
        kernel: Option<&str>,
    ) -> PyResult<Self> {
        let (from, to) = (pose_key(a)?, pose_key(b)?);
        let kind = if let Ok(z) = z.cast::<Pose2>() {
            FactorKind::Between2 {
                from,
                to,
                z: z.get().0,
                information: *noise.gaussian::<3>("between")?.information(),
            }
        } else if let Ok(z) = z.cast::<Pose3>() {
            FactorKind::Between3 {
                from,
                to,
                z: z.get().0,
                information: *noise.gaussian::<6>("between")?.information(),
            }
        } else {
            return Err(PyValueError::new_err("between: z is a Pose2 or a Pose3"));
        };
        Ok(Self {
            kind,
            kernel: parse_kernel(kernel)?,
        })
    }
    /// A prior `z` on a pose (`z` a `Pose2` or a `Pose3`).
    #[staticmethod]
    #[pyo3(signature = (key, z, noise, kernel=None))]
    fn prior(
        key: &Bound<'_, PyAny>,
        z: &Bound<'_, PyAny>,
        noise: &Noise,
        kernel: Option<&str>,
    ) -> PyResult<Self> {
        let var = pose_key(key)?;
        let kind = if let Ok(z) = z.cast::<Pose2>() {
            FactorKind::Prior2 {
                var,
                z: z.get().0,
                information: *noise.gaussian::<3>("prior")?.information(),
            }
        } else if let Ok(z) = z.cast::<Pose3>() {
            FactorKind::Prior3 {
                var,
                z: z.get().0,
                information: *noise.gaussian::<6>("prior")?.information(),
            }
        } else {
            return Err(PyValueError::new_err("prior: z is a Pose2 or a Pose3"));
        };
        Ok(Self {
            kind,
            kernel: parse_kernel(kernel)?,
        })
    }
    /// A landmark's position in the frame of a pose, `z ~ R^T (l - t)`
    /// (`z` of 2 numbers for a planar pose, 3 for a spatial one).
    #[staticmethod]
    #[pyo3(signature = (pose, landmark, z, noise, kernel=None))]
    fn position(
        pose: &Bound<'_, PyAny>,
        landmark: &Bound<'_, PyAny>,
        z: &Bound<'_, PyAny>,
        noise: &Noise,
        kernel: Option<&str>,
    ) -> PyResult<Self> {
        let (pose, landmark) = (pose_key(pose)?, landmark_key(landmark)?);
        let z = vector(z, None, "position: z")?;
        let kind = match z.len() {
            2 => FactorKind::Position2 {
                pose,
                landmark,
                z: Vector2::new(z[0], z[1]),
                information: *noise.gaussian::<2>("position")?.information(),
            },
            3 => FactorKind::Position3 {
                pose,
                landmark,
                z: Vector3::new(z[0], z[1], z[2]),
                information: *noise.gaussian::<3>("position")?.information(),
            },
            n => {
                return Err(PyValueError::new_err(format!(
                    "position: z has 2 or 3 coordinates, not {n}"
                )));
            }
        };
        Ok(Self {
            kind,
            kernel: parse_kernel(kernel)?,
        })
    }
    /// Range (metres) and bearing (radians from the body x axis) of a
    /// landmark from a planar pose.
    #[staticmethod]
    #[pyo3(signature = (pose, landmark, range, bearing, noise, kernel=None))]
    fn range_bearing(
        pose: &Bound<'_, PyAny>,
        landmark: &Bound<'_, PyAny>,
        range: f64,
        bearing: f64,
        noise: &Noise,
        kernel: Option<&str>,
    ) -> PyResult<Self> {
        let kind = FactorKind::RangeBearing2 {
            pose: pose_key(pose)?,
            landmark: landmark_key(landmark)?,
            range,
            bearing,
            information: *noise.gaussian::<2>("range_bearing")?.information(),
        };
        Ok(Self {
            kind,
            kernel: parse_kernel(kernel)?,
        })
    }
    /// The variables, in order.
    #[getter]
    fn keys(&self) -> Vec<String> {
        describe(&self.kind)
            .1
            .iter()
            .map(|k| key_text(*k))
            .collect()
    }
    /// `between2`, `between3`, `prior2`, `prior3`, `position2`, `position3`
    /// or `range_bearing2`.
    #[getter]
    fn kind(&self) -> &'static str {
        describe(&self.kind).0
    }
    /// The robust kernel as text (`"huber:1.345"`), or None.
    #[getter]
    fn kernel(&self) -> Option<String> {
        self.kernel.as_ref().map(kernel_text)
    }
    /// The factor as a plain dict (`kind`, `keys`, `measurement`, `information`).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        let d = kind_to_dict(py, &self.kind)?;
        d.set_item("kernel", self.kernel())?;
        Ok(d)
    }
    /// The factor's cost `0.5 r^T Omega r` (or its kernel's loss) at `values`.
    fn error(&self, values: &crate::values::PyValues) -> PyResult<f64> {
        let factor = self.graph_factor()?;
        let smoother_values = values.to_smoother();
        let mut problem = diptych_smoother::Problem::new(smoother_values);
        problem.add_factor(factor).map_err(errors::solver)?;
        problem.cost().map_err(errors::solver)
    }
    fn __repr__(&self) -> String {
        format!("Factor.{}({})", self.kind(), self.keys().join(", "))
    }
}

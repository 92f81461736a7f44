//! `Noise`: a Gaussian noise model of any dimension, kept as it was given
//! (sigmas, covariance or information) and turned into the models crate's
//! `Gaussian<D>` (which checks it) where a factor of dimension `D` needs it.

use crate::arrays::{matrix, to_matrix, vector};
use diptych_models::Gaussian;
use nalgebra::{DMatrix, SMatrix};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// Calls `$body` with the const `$d` bound to the runtime dimension `$n`
/// (1 to 12), or evaluates `$fallback` for any other dimension.
macro_rules! with_dim {
    ($n:expr, $d:ident => $body:expr, _ => $fallback:expr) => {
        match $n {
            1 => {
                const $d: usize = 1;
                $body
            }
            2 => {
                const $d: usize = 2;
                $body
            }
            3 => {
                const $d: usize = 3;
                $body
            }
            4 => {
                const $d: usize = 4;
                $body
            }
            5 => {
                const $d: usize = 5;
                $body
            }
            6 => {
                const $d: usize = 6;
                $body
            }
            7 => {
                const $d: usize = 7;
                $body
            }
            8 => {
                const $d: usize = 8;
                $body
            }
            9 => {
                const $d: usize = 9;
                $body
            }
            10 => {
                const $d: usize = 10;
                $body
            }
            11 => {
                const $d: usize = 11;
                $body
            }
            12 => {
                const $d: usize = 12;
                $body
            }
            _ => $fallback,
        }
    };
}
pub(crate) use with_dim;

/// The largest residual dimension of a noise model (and so of a custom factor).
pub const MAX_DIM: usize = 12;

#[derive(Clone, Debug)]
enum Spec {
    Sigmas(Vec<f64>),
    Covariance(DMatrix<f64>),
    Information(DMatrix<f64>),
}

/// A Gaussian noise model over a residual of `dim` components (1 to 12):
/// `Noise.sigmas([...])`, `Noise.isotropic(dim, sigma)`,
/// `Noise.covariance(C)` or `Noise.information(Omega)`. The cost of a
/// residual `r` under it is `0.5 r^T Omega r`. Built-in factors take it in
/// their measurement's tangent order (`[x, y, theta]`, `[omega, v]`,
/// `[range, bearing]`).
#[pyclass(module = "diptych", frozen)]
#[derive(Clone, Debug)]
pub struct Noise {
    spec: Spec,
}

impl Noise {
    pub fn dim(&self) -> usize {
        match &self.spec {
            Spec::Sigmas(s) => s.len(),
            Spec::Covariance(m) | Spec::Information(m) => m.nrows(),
        }
    }

    /// The model as a checked `Gaussian<D>`; a `ValueError` if its
    /// dimension is not `D` or it is not a valid Gaussian.
    pub fn gaussian<const D: usize>(&self, what: &str) -> PyResult<Gaussian<D>> {
        if self.dim() != D {
            return Err(PyValueError::new_err(format!(
                "{what}: the noise model has dimension {}, the measurement {D}",
                self.dim()
            )));
        }
        let result = match &self.spec {
            Spec::Sigmas(s) => {
                let mut a = [0.0; D];
                a.copy_from_slice(s);
                Gaussian::from_sigmas(a)
            }
            Spec::Covariance(m) => {
                Gaussian::from_covariance(SMatrix::<f64, D, D>::from_iterator(m.iter().copied()))
            }
            Spec::Information(m) => {
                Gaussian::from_information(SMatrix::<f64, D, D>::from_iterator(m.iter().copied()))
            }
        };
        result.map_err(|e| PyValueError::new_err(format!("{what}: {e}")))
    }

    fn checked(spec: Spec) -> PyResult<Self> {
        let noise = Self { spec };
        let dim = noise.dim();
        with_dim!(dim, D => { noise.gaussian::<D>("Noise")?; }, _ => {
            return Err(PyValueError::new_err(format!(
                "Noise: dimension {dim}; diptych's noise models have 1 to {MAX_DIM}"
            )));
        });
        Ok(noise)
    }

    /// `(information, covariance)` as dense matrices.
    fn matrices(&self) -> PyResult<(DMatrix<f64>, DMatrix<f64>)> {
        let dim = self.dim();
        with_dim!(dim, D => {
            let g = self.gaussian::<D>("Noise")?;
            Ok((
                DMatrix::from_column_slice(D, D, g.information().as_slice()),
                DMatrix::from_column_slice(D, D, g.covariance().as_slice()),
            ))
        }, _ => Err(PyValueError::new_err("Noise: unsupported dimension")))
    }
}

#[pymethods]
impl Noise {
    /// Independent components with standard deviations `sigmas` (all > 0).
    #[staticmethod]
    fn sigmas(sigmas: &Bound<'_, PyAny>) -> PyResult<Self> {
        Self::checked(Spec::Sigmas(vector(sigmas, None, "Noise.sigmas")?))
    }
    /// `dim` independent components of standard deviation `sigma`.
    #[staticmethod]
    fn isotropic(dim: usize, sigma: f64) -> PyResult<Self> {
        Self::checked(Spec::Sigmas(vec![sigma; dim]))
    }
    /// A covariance matrix (symmetric positive definite).
    #[staticmethod]
    fn covariance(covariance: &Bound<'_, PyAny>) -> PyResult<Self> {
        Self::checked(Spec::Covariance(matrix(
            covariance,
            None,
            None,
            "Noise.covariance",
        )?))
    }
    /// An information matrix (inverse covariance, symmetric positive definite).
    #[staticmethod]
    fn information(information: &Bound<'_, PyAny>) -> PyResult<Self> {
        Self::checked(Spec::Information(matrix(
            information,
            None,
            None,
            "Noise.information",
        )?))
    }
    /// The residual dimension.
    #[getter(dim)]
    fn py_dim(&self) -> usize {
        self.dim()
    }
    /// The information matrix `Omega`.
    fn information_matrix<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
        Ok(to_matrix(py, &self.matrices()?.0))
    }
    /// The covariance matrix `Omega^-1`.
    fn covariance_matrix<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
        Ok(to_matrix(py, &self.matrices()?.1))
    }
    fn __repr__(&self) -> String {
        format!("Noise(dim={})", self.dim())
    }
}

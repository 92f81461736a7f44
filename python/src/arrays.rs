//! Conversions between numpy arrays (or anything `numpy.asarray` takes)
//! and nalgebra's matrices. Matrices are row-major in numpy, column-major
//! in nalgebra; every conversion here says which.

use nalgebra::{DMatrix, SMatrix};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// `obj` as a C-contiguous float64 numpy array.
fn as_f64<'py>(obj: &Bound<'py, PyAny>) -> PyResult<Bound<'py, numpy::PyArrayDyn<f64>>> {
    let np = obj.py().import("numpy")?;
    let array = np.call_method1("ascontiguousarray", (obj, "float64"))?;
    Ok(array.cast_into::<numpy::PyArrayDyn<f64>>()?)
}

/// `obj` as a vector of exactly `len` finite-or-not floats, `what` naming it in errors.
pub fn vector(obj: &Bound<'_, PyAny>, len: Option<usize>, what: &str) -> PyResult<Vec<f64>> {
    let array = as_f64(obj)?;
    let shape = array.shape().to_vec();
    if shape.len() != 1 || len.is_some_and(|n| shape[0] != n) {
        return Err(PyValueError::new_err(match len {
            Some(n) => format!("{what}: expected a vector of {n} numbers, got shape {shape:?}"),
            None => format!("{what}: expected a vector, got shape {shape:?}"),
        }));
    }
    Ok(array.to_vec()?)
}

/// `obj` as a `rows x cols` matrix (numpy's row-major layout read into
/// nalgebra's column-major one).
pub fn matrix(
    obj: &Bound<'_, PyAny>,
    rows: Option<usize>,
    cols: Option<usize>,
    what: &str,
) -> PyResult<DMatrix<f64>> {
    let array = as_f64(obj)?;
    let shape = array.shape().to_vec();
    let ok = shape.len() == 2
        && rows.is_none_or(|r| shape[0] == r)
        && cols.is_none_or(|c| shape[1] == c);
    if !ok {
        let want = |d: Option<usize>| d.map_or("n".to_string(), |d| d.to_string());
        return Err(PyValueError::new_err(format!(
            "{what}: expected a {}x{} matrix, got shape {shape:?}",
            want(rows),
            want(cols)
        )));
    }
    let data = array.to_vec()?;
    Ok(DMatrix::from_row_slice(shape[0], shape[1], &data))
}

/// A square `D x D` matrix from `obj`.
pub fn square<const D: usize>(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<SMatrix<f64, D, D>> {
    let m = matrix(obj, Some(D), Some(D), what)?;
    Ok(SMatrix::<f64, D, D>::from_iterator(m.iter().copied()))
}

/// A numpy vector of `values`.
pub fn to_vector<'py>(py: Python<'py>, values: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, values)
}

/// A numpy matrix (row-major) of an nalgebra matrix of any storage.
pub fn to_matrix<'py, R, C, S>(
    py: Python<'py>,
    m: &nalgebra::Matrix<f64, R, C, S>,
) -> Bound<'py, PyArray2<f64>>
where
    R: nalgebra::Dim,
    C: nalgebra::Dim,
    S: nalgebra::RawStorage<f64, R, C>,
{
    let (rows, cols) = m.shape();
    Array2::from_shape_fn((rows, cols), |(i, j)| m[(i, j)]).into_pyarray(py)
}

/// A numpy `n x width` matrix of rows.
pub fn rows_to_matrix<'py>(
    py: Python<'py>,
    rows: &[Vec<f64>],
    width: usize,
) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((rows.len(), width), |(i, j)| rows[i][j]).into_pyarray(py)
}

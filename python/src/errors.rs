//! Python exceptions: every error of the Rust crates becomes one of these,
//! with the message the `diptych` command prints for it.

use diptych_datasets::DatasetError as RustDatasetError;
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;

create_exception!(
    diptych,
    DiptychError,
    PyException,
    "Base class of every error diptych raises."
);
create_exception!(
    diptych,
    DatasetError,
    DiptychError,
    "A dataset could not be read or written. For a malformed line, the \
     attributes `file`, `line` and `column` say where (else they are None)."
);
create_exception!(
    diptych,
    SolverError,
    DiptychError,
    "A problem could not be built or solved (a factor on a missing variable, \
     bad information, a gauge freedom, a failed factorisation)."
);
create_exception!(
    diptych,
    EstimatorError,
    DiptychError,
    "An online estimator, the comparison runner or a metric refused its input."
);

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("DiptychError", py.get_type::<DiptychError>())?;
    m.add("DatasetError", py.get_type::<DatasetError>())?;
    m.add("SolverError", py.get_type::<SolverError>())?;
    m.add("EstimatorError", py.get_type::<EstimatorError>())?;
    Ok(())
}

/// A dataset error as a Python `DatasetError`, with `file`, `line` and
/// `column` set for a parse error.
pub fn dataset(err: RustDatasetError) -> PyErr {
    let message = err.to_string();
    let exc = DatasetError::new_err(message);
    Python::attach(|py| {
        let value = exc.value(py);
        let (file, line, column) = match &err {
            RustDatasetError::Parse(p) => (
                Some(p.file.display().to_string()),
                Some(p.line),
                Some(p.column),
            ),
            RustDatasetError::Io { file, .. }
            | RustDatasetError::Empty { file }
            | RustDatasetError::Invalid { file, .. } => {
                (Some(file.display().to_string()), None, None)
            }
            RustDatasetError::Unrecognised(_) => (None, None, None),
        };
        // Setting attributes on a fresh exception instance cannot fail
        // short of memory exhaustion; the message is kept either way.
        let _ = value.setattr("file", file);
        let _ = value.setattr("line", line);
        let _ = value.setattr("column", column);
    });
    exc
}

/// Any displayable solver error as a `SolverError`.
pub fn solver(err: impl std::fmt::Display) -> PyErr {
    SolverError::new_err(err.to_string())
}

/// Any displayable estimator or metric error as an `EstimatorError`.
pub fn estimator(err: impl std::fmt::Display) -> PyErr {
    EstimatorError::new_err(err.to_string())
}

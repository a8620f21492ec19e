//! The trainer's errors as Python exceptions, each with the one-line message the CLI prints
//! after `asvm: error: `:
//!
//! | `TrainError` | Python |
//! |---|---|
//! | `Io` (a file) | `OSError(errno, strerror, filename)`, so `FileNotFoundError`, `PermissionError`, … (a file that is not UTF-8 text: `ValueError`) |
//! | `Solver` (the QP stopped short) | `asvm.SolverError`, a `RuntimeError` |
//! | `Cancelled` (Ctrl-C) | `KeyboardInterrupt` |
//! | everything else: bad data, options, limits, checks | `ValueError` |

use asvm_train::error::TrainError;
use pyo3::exceptions::{PyKeyboardInterrupt, PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;

pyo3::create_exception!(
    asvm,
    SolverError,
    PyRuntimeError,
    "The QP solver stopped before the optimum (the message says the class, the solver status and what to change)."
);

/// The Python exception of a trainer error.
pub fn to_py(e: TrainError) -> PyErr {
    let msg = e.to_string();
    match e {
        TrainError::Io { path, source } => match source.raw_os_error() {
            // OSError(errno, strerror, filename): Python picks the subclass (FileNotFoundError,
            // PermissionError, …) and prints "[Errno 2] No such file or directory: 'PATH'", as
            // open() does.
            Some(errno) => {
                let text = source.to_string();
                let strerror = text.strip_suffix(&format!(" (os error {errno})")).unwrap_or(&text).to_string();
                PyOSError::new_err((errno, strerror, path.display().to_string()))
            }
            // Not from the OS: a file that is not UTF-8 text is bad data.
            None if source.kind() == std::io::ErrorKind::InvalidData => PyValueError::new_err(msg),
            None => PyOSError::new_err(msg),
        },
        TrainError::Solver { .. } => SolverError::new_err(msg),
        TrainError::Cancelled => PyKeyboardInterrupt::new_err(msg),
        _ => PyValueError::new_err(msg),
    }
}

/// `Result<T, TrainError>` into `PyResult<T>`.
pub trait IntoPy<T> {
    /// The Python form of the error.
    fn py_err(self) -> PyResult<T>;
}

impl<T> IntoPy<T> for Result<T, TrainError> {
    fn py_err(self) -> PyResult<T> {
        self.map_err(to_py)
    }
}

/// A `ValueError` with `msg`.
pub fn value_error(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}

//! The trainer's error type: every message names its cause (file, line, field or option), so the
//! CLI can print it on one line.

use std::path::PathBuf;

/// Everything that can go wrong between a CSV file and a model file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TrainError {
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The data file is malformed at a line.
    #[error("{path}:{line}: {msg}")]
    Data {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        msg: String,
    },
    /// The data file is well-formed but unusable as a whole.
    #[error("{path}: {msg}")]
    Dataset {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        msg: String,
    },
    /// A command-line option or training parameter is out of range.
    #[error("{0}")]
    Parameter(String),
    /// The QP solver did not reach an optimum.
    #[error("class '{class}': QP solver stopped with status {status} after {iterations} iterations ({detail})")]
    Solver {
        /// The class being trained.
        class: String,
        /// Clarabel's status.
        status: String,
        /// Interior-point iterations.
        iterations: u32,
        /// What that status means here.
        detail: String,
    },
    /// A device (the firmware, over CAN) refused a request, did not answer, or its bus failed.
    #[error("{device}: {msg}")]
    Device {
        /// The device and where it is (`firmware on vcan0`).
        device: String,
        /// What happened.
        msg: String,
    },
    /// Fitting the base dynamics failed.
    #[error("class '{class}': base DS: {msg}")]
    BaseDs {
        /// The class.
        class: String,
        /// What happened.
        msg: String,
    },
    /// The model does not fit the evaluator, or fails its checks.
    #[error("model: {0}")]
    Model(String),
    /// Arrays given in memory (the Python package) are malformed at a row.
    #[error("{array} row {row}: {msg}")]
    Array {
        /// Which array (`X`, `V`, `labels`, `demo`).
        array: String,
        /// 0-based row.
        row: usize,
        /// What is wrong.
        msg: String,
    },
    /// The trained model cannot be stored in the requested scalar type: its rounding there would
    /// move h or v̂ᵀ∇h by a sizeable fraction of the margins the QP imposes (large C on dense,
    /// conflicting demonstrations gives terms that cancel to far smaller sums).
    #[error(
        "class '{class}': the model cannot be stored as {scalar}: rounding could move {what} by up to {error:.3e}, \
         {fraction:.0}% of its scale {scale:.3e}; store it as f64 (--scalar f64), or lower --C"
    )]
    Unstorable {
        /// The class.
        class: String,
        /// The scalar type asked for.
        scalar: String,
        /// `h` or `v̂ᵀ∇h`.
        what: String,
        /// The estimated rounding error (κ·ε·estimate).
        error: f64,
        /// The scale it is compared with (the α margin 1, or max |v̂ᵀ∇h|).
        scale: f64,
        /// error / scale in percent.
        fraction: f64,
    },
    /// Training was cancelled by the caller ([`crate::fit::ClassFitOptions::cancel`]).
    #[error("training cancelled")]
    Cancelled,
    /// The certification search found failures it could not remove, and `--strict` was given
    /// (the model is not written).
    #[error("{0}")]
    NotCertified(String),
    /// The command ran and wrote its outputs, but the quality criterion failed (e.g. no σ of a
    /// grid search passes the flow criteria).
    #[error("{0}")]
    QualityFailed(String),
    /// A fit check failed and `--strict` was given.
    #[error("class '{class}': {msg}")]
    Check {
        /// The class.
        class: String,
        /// Which check.
        msg: String,
    },
}

impl TrainError {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        TrainError::Io { path: path.into(), source }
    }
}

/// Shorthand.
pub type Result<T, E = TrainError> = std::result::Result<T, E>;

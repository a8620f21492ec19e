//! The trainer's error type: every message names its cause (file, line, field or option), so the
//! CLI can print it on one line. Where a library reported the cause (the OS, the CSV reader, the
//! model format, clarabel, the base-DS fit, the key parser), the variant keeps that error as its
//! [`std::error::Error::source`].

use std::path::PathBuf;

use asvm_core::{CapacityError, EvalError, FormatError};
use clarabel::solver::SolverError;

use crate::base_ds::BaseDsError;
use crate::scale::CapacityHint;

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
    /// The CSV reader could not read a record (an unclosed quote, …).
    #[error("{path}:{line}: malformed CSV: {source}")]
    Csv {
        /// The file.
        path: PathBuf,
        /// 1-based line number (0 if the reader did not say).
        line: usize,
        /// What the reader said.
        source: csv::Error,
    },
    /// The data file is well-formed but unusable as a whole.
    #[error("{path}: {msg}")]
    Dataset {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        msg: String,
    },
    /// A file is not a model file the evaluator reads (framing, CRC, version, contents).
    #[error("{path}: {source}")]
    ModelFile {
        /// The file.
        path: PathBuf,
        /// What the model-format parser said.
        source: FormatError,
    },
    /// A key file is not a key of the kind asked for.
    #[error("{path}: {what}: {source}")]
    Key {
        /// The file.
        path: PathBuf,
        /// What was expected (`not an Ed25519 secret key`).
        what: String,
        /// What the key parser said.
        source: ed25519_compact::Error,
    },
    /// A point could not be evaluated (`asvm eval`).
    #[error("evaluating {point:?}: {source}")]
    Eval {
        /// The point.
        point: Vec<f64>,
        /// What the evaluator said.
        source: EvalError,
    },
    /// A command-line option or training parameter is out of range.
    #[error("{0}")]
    Parameter(String),
    /// The QP solver did not reach an optimum.
    #[error("class '{class}': QP solver stopped with status {status} after {iterations} iterations ({detail})")]
    Solver {
        /// The class being trained.
        class: String,
        /// The solver's status: clarabel's (`MaxIterations`, …) or the trainer's own
        /// (`DualUnbounded`, `WorkingSetNotConverged`).
        status: String,
        /// Interior-point iterations.
        iterations: u32,
        /// What that status means here.
        detail: String,
    },
    /// Clarabel refused the QP's data or settings before solving.
    #[error("class '{class}': QP data rejected by clarabel: {source}")]
    SolverSetup {
        /// The class being trained.
        class: String,
        /// What clarabel said.
        source: SolverError,
    },
    /// The CAN interface could not be opened (`asvm flash`).
    #[error("CAN interface {bus}: {source}")]
    Can {
        /// The interface name.
        bus: String,
        /// What the OS said.
        source: std::io::Error,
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
    #[error("class '{class}': base DS: {source}")]
    BaseDs {
        /// The class.
        class: String,
        /// What the fit said.
        source: BaseDsError,
    },
    /// A Gaussian component of a class's base DS has a covariance that is not positive definite,
    /// so it has no Cholesky factor for the model file to store.
    #[error("model: class '{class}': base DS component {component}: covariance not positive definite")]
    Covariance {
        /// The class.
        class: String,
        /// The component, 0-based (in the order of `asvm inspect --json`).
        component: usize,
    },
    /// The model (or one class of it) does not fit the evaluator's fixed capacity.
    #[error("model: {}", capacity_message(.class, .source, .hint.as_deref()))]
    Capacity {
        /// The class, if one class does not fit.
        class: Option<String>,
        /// Which capacity, and by how much.
        source: CapacityError,
        /// For kernel centres found while training: the σ of the fit, the data's, and what to
        /// change (the message is then [`CapacityHint::explain`]).
        hint: Option<Box<CapacityHint>>,
    },
    /// A figure could not be drawn or encoded (nothing is written).
    #[error("plotting {}: {source}", .path.display())]
    Plot {
        /// The figure's file.
        path: PathBuf,
        /// What the drawing library or the PNG encoder said.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The model could not be encoded in the model-file format (its contents fail the format's
    /// validation).
    #[error("model: {source}")]
    Encode {
        /// What the encoder said.
        source: FormatError,
    },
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
    /// A worker thread or thread pool could not be started.
    #[error("{what}: {source}")]
    Thread {
        /// What was being started (`cannot start the worker thread`).
        what: String,
        /// What the OS or rayon said.
        source: Box<dyn std::error::Error + Send + Sync>,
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

    /// `path` is not a model file the evaluator reads.
    pub fn model_file(path: impl Into<PathBuf>, source: FormatError) -> Self {
        TrainError::ModelFile { path: path.into(), source }
    }
}

fn capacity_message(class: &Option<String>, source: &CapacityError, hint: Option<&CapacityHint>) -> String {
    match hint {
        Some(h) => h.explain(class.as_deref(), source.needed, source.capacity),
        None => {
            let prefix = class.as_ref().map_or(String::new(), |c| format!("class '{c}' "));
            format!("{prefix}exceeds the evaluator's capacity: {source}")
        }
    }
}

/// Shorthand.
pub type Result<T, E = TrainError> = std::result::Result<T, E>;

#[cfg(test)]
mod tests {
    use std::error::Error;

    use asvm_core::Capacity;

    use super::*;
    use crate::scale::SigmaSource;

    /// A wrapped library error is the variant's source, and the message stays the one line the
    /// CLI prints.
    #[test]
    fn library_errors_are_sources_of_one_line_messages() {
        let cap = |what, needed, capacity| CapacityError { what, needed, capacity };
        let cases = [
            (TrainError::model_file("m.asvm", FormatError::BadMagic), "m.asvm: not a model file (bad magic)"),
            (
                TrainError::Capacity { class: Some("a".into()), source: cap(Capacity::Centres, 3, 2), hint: None },
                "model: class 'a' exceeds the evaluator's capacity: kernel centres per class (S) exceeded: needs 3, \
                 capacity 2 (over by 1)",
            ),
            (
                TrainError::Capacity { class: None, source: cap(Capacity::Classes, 9, 8), hint: None },
                "model: exceeds the evaluator's capacity: classes (M) exceeded: needs 9, capacity 8 (over by 1)",
            ),
            (
                TrainError::Encode { source: FormatError::BufferTooSmall { needed: 7 } },
                "model: output buffer too small: needs 7 bytes",
            ),
            (
                TrainError::Eval { point: vec![1.0, f64::NAN], source: EvalError::NonFiniteInput },
                "evaluating [1.0, NaN]: input coordinate is NaN or infinite",
            ),
            (TrainError::BaseDs { class: "a".into(), source: BaseDsError::Empty }, "class 'a': base DS: no samples"),
            (
                TrainError::SolverSetup { class: "a".into(), source: SolverError::BadInputData("P is not square") },
                "class 'a': QP data rejected by clarabel: Bad input data: P is not square",
            ),
            (
                TrainError::Csv { path: "d.csv".into(), line: 3, source: std::io::Error::other("cut short").into() },
                "d.csv:3: malformed CSV: cut short",
            ),
            (
                TrainError::Can { bus: "vcan9".into(), source: std::io::Error::other("No such device") },
                "CAN interface vcan9: No such device",
            ),
            (
                TrainError::Thread { what: "thread pool".into(), source: Box::new(std::io::Error::other("no room")) },
                "thread pool: no room",
            ),
            (
                TrainError::Plot { path: "flow.png".into(), source: Box::new(std::io::Error::other("no room")) },
                "plotting flow.png: no room",
            ),
            (
                TrainError::Capacity {
                    class: Some("Loop".into()),
                    source: cap(Capacity::Centres, 1145, 1024),
                    hint: Some(Box::new(CapacityHint {
                        sigma: 0.3,
                        sigma_source: SigmaSource::Option,
                        data_sigma: None,
                    })),
                },
                "model: class 'Loop' needs 1145 kernel centres (support vectors); the evaluator holds 1024 per class \
                 (asvm_core::profile::MAX_CENTRES). The kernel is too narrow for these data: σ = 0.3. Give a larger \
                 --sigma, or fewer points (e.g. every k-th sample of each demonstration); a larger capacity means \
                 rebuilding asvm-core and the firmware with a larger MAX_CENTRES",
            ),
        ];
        for (e, want) in cases {
            assert_eq!(e.to_string(), want);
            assert!(e.source().is_some(), "{e:?} has no source");
        }
        let key = TrainError::Key {
            path: "key".into(),
            what: "not an Ed25519 secret key".into(),
            source: ed25519_compact::Error::ParseError,
        };
        assert!(key.to_string().starts_with("key: not an Ed25519 secret key: ") && !key.to_string().contains('\n'));
        assert!(key.source().is_some());
        assert!(TrainError::Parameter("x".into()).source().is_none());
        let cov = TrainError::Covariance { class: "a".into(), component: 2 };
        assert_eq!(cov.to_string(), "model: class 'a': base DS component 2: covariance not positive definite");
    }
}

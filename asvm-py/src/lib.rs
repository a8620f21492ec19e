//! `asvm._asvm`: the native core of the `asvm` Python package, on the same Rust trainer
//! (`asvm-train`) and evaluator (`asvm-core`) as the `asvm` command-line tool, so a model fitted
//! in Python is byte for byte the model `asvm fit` writes and the firmware flashes.
//!
//! The Python layer (`python/asvm/*.py`) converts and checks array shapes and dtypes and adds the
//! scikit-learn estimator and the data-set readers; this crate takes contiguous float64 data.
//!
//! - `work`: long calls run on a worker thread with the GIL released, interruptible by Ctrl-C;
//! - `errors`: the trainer's typed errors as Python exceptions with the CLI's messages;
//! - `model`: the `Model` class (evaluate, simulate, files);
//! - `fit`: `fit`, the built-in examples and the CSV reader.

mod errors;
mod fit;
mod model;
mod work;

use pyo3::prelude::*;

/// The module `asvm._asvm`.
#[pymodule]
fn _asvm(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("SolverError", m.py().get_type::<errors::SolverError>())?;
    m.add_class::<model::Model>()?;
    m.add_function(wrap_pyfunction!(fit::fit, m)?)?;
    m.add_function(wrap_pyfunction!(fit::example, m)?)?;
    m.add_function(wrap_pyfunction!(fit::example_names, m)?)?;
    m.add_function(wrap_pyfunction!(fit::read_csv, m)?)?;
    m.add_function(wrap_pyfunction!(fit::fit_defaults, m)?)?;
    m.add_function(wrap_pyfunction!(model::load, m)?)?;
    m.add_function(wrap_pyfunction!(model::from_bytes, m)?)?;
    Ok(())
}

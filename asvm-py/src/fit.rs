//! `fit` (the trainer of `asvm fit`, on arrays), the built-in example sets and the CSV reader.

use std::path::{Path, PathBuf};

use asvm_train::analysis::Region;
use asvm_train::data::Dataset;
use asvm_train::error::TrainError;
use asvm_train::examples::{generate_named, NamedOptions};
use asvm_train::fit::SolverKind;
use asvm_train::model_io::parse_scalar;
use asvm_train::train::{train, BaseDsChoice, TrainOptions, SIGMA_FROM_DATA};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{value_error, IntoPy};
use crate::model::{fitted, Model};
use crate::work;

/// What errors about arrays name as their source.
const ARRAYS: &str = "<arrays>";

/// Rows × columns and the values in row-major order, whatever the array's memory order.
fn flat(a: &PyReadonlyArray2<'_, f64>) -> (usize, usize, Vec<f64>) {
    let v = a.as_array();
    let (n, d) = v.dim();
    (n, d, v.iter().copied().collect())
}

/// Trains a model as `asvm fit` does (the same defaults, checks and model bytes); see the Python
/// docstring of `asvm.fit`.
#[pyfunction]
#[pyo3(signature = (
    x, v, labels, demo=None, *, sigma=None, c=None, epsilon=None, fade_radius=None,
    attractors=None, base_ds="lpv", solver="auto", scalar="f32", strict=false, certify=false, workspace=None,
    hessian_margin=None, progress=None
))]
#[allow(clippy::too_many_arguments)]
pub fn fit(
    py: Python<'_>,
    x: PyReadonlyArray2<'_, f64>,
    v: PyReadonlyArray2<'_, f64>,
    labels: Vec<String>,
    demo: Option<Vec<String>>,
    sigma: Option<f64>,
    c: Option<f64>,
    epsilon: Option<f64>,
    fade_radius: Option<f64>,
    attractors: Option<Vec<(String, Vec<f64>)>>,
    base_ds: &str,
    solver: &str,
    scalar: &str,
    strict: bool,
    certify: bool,
    workspace: Option<(Vec<f64>, Vec<f64>)>,
    hessian_margin: Option<f64>,
    progress: Option<Bound<'_, PyAny>>,
) -> PyResult<Model> {
    let (n, dim, xs) = flat(&x);
    let (nv, dv, vs) = flat(&v);
    if (nv, dv) != (n, dim) {
        return Err(value_error(format!("X is {n}×{dim} but V is {nv}×{dv}: one velocity per position")));
    }
    if labels.len() != n {
        return Err(value_error(format!("labels has {} entries, X {n} rows: one label per row", labels.len())));
    }
    // None: σ from the data (asvm_train::scale), as `asvm fit` without --sigma; 0 would mean
    // that too, so it is refused as the CLI refuses it.
    if sigma == Some(SIGMA_FROM_DATA) {
        return Err(value_error(format!("--sigma must be a positive number (got {SIGMA_FROM_DATA})")));
    }
    let defaults = TrainOptions::default();
    let mut o = TrainOptions {
        sigma: sigma.unwrap_or(defaults.sigma),
        c: c.unwrap_or(defaults.c),
        epsilon,
        fade_radius,
        attractors: attractors.unwrap_or_default(),
        base_ds: BaseDsChoice::parse(base_ds).py_err()?,
        strict,
        ..defaults
    };
    o.fit.solver = SolverKind::parse(solver).py_err()?;
    let scalar = parse_scalar(scalar).py_err()?;
    // As `asvm fit` sets them (which certifies unless --no-certify): the search evaluates the
    // model in the scalar type it is written in.
    o.certify.enabled = certify;
    o.certify.scalar = scalar;
    o.certify.workspace = match workspace {
        Some(_) if !certify => {
            return Err(value_error("workspace is the box the certification searches: it needs certify=True"))
        }
        Some((lo, hi)) => Some(workspace_region(lo, hi, dim)?),
        None => None,
    };
    if let Some(d) = hessian_margin {
        o.fit.hessian_margin = Some(d);
    }
    o.validate().py_err()?;
    let ds = Dataset::from_arrays(dim, &xs, &vs, &labels, demo.as_deref()).py_err()?;
    let result = work::run(py, progress.as_ref(), move |rep| {
        o.fit.cancel = Some(rep.cancel.clone());
        let report = |label: &str, msg: String| rep.report(label, msg);
        let (model, warnings) = train(&ds, Path::new(ARRAYS), &o, &report)?;
        let bytes = model.to_bytes(scalar)?;
        let report = model.fit_report(&warnings, &bytes);
        let warnings: Vec<(String, String)> = warnings.into_iter().map(|w| (w.class, w.msg)).collect();
        Ok::<_, TrainError>((bytes, report, warnings))
    })?;
    let (bytes, report, warnings) = result.py_err()?;
    fitted(py, bytes, report, warnings)
}

/// The certification's workspace box from its corners, checked as `asvm fit --workspace` checks
/// them (finite, within ±1e10, lo < hi on every axis) and against the data's dimension.
fn workspace_region(lo: Vec<f64>, hi: Vec<f64>, dim: usize) -> PyResult<Region> {
    if lo.len() != dim || hi.len() != dim {
        return Err(value_error(format!(
            "workspace: lo has {} and hi {} coordinates, but the data has dimension {dim}",
            lo.len(),
            hi.len()
        )));
    }
    for (name, corner) in [("lo", &lo), ("hi", &hi)] {
        if let Some((i, v)) = corner.iter().enumerate().find(|(_, v)| !(v.is_finite() && v.abs() <= 1e10)) {
            return Err(value_error(format!("workspace: {name}[{i}] = {v} is not a number within ±1e10")));
        }
    }
    if let Some(i) = (0..dim).find(|&i| !(lo[i] < hi[i])) {
        return Err(value_error(format!("workspace: axis {i}: lo {} is not below hi {}", lo[i], hi[i])));
    }
    Ok(Region { lo, hi })
}

/// The trainer's defaults of the options `fit` leaves at None: sigma (None: from the data, see
/// `asvm_train::scale`), C.
#[pyfunction]
pub fn fit_defaults(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = TrainOptions::default();
    let out = PyDict::new(py);
    out.set_item("sigma", (d.sigma != SIGMA_FROM_DATA).then_some(d.sigma))?;
    out.set_item("C", d.c)?;
    Ok(out)
}

type Arrays<'py> = (Bound<'py, PyAny>, Bound<'py, PyAny>, Vec<String>, Vec<String>);

fn arrays<'py>(py: Python<'py>, ds: &Dataset) -> Arrays<'py> {
    let (x, v, labels, demos) = ds.to_arrays();
    let n = labels.len();
    let a = |flat: Vec<f64>| Array2::from_shape_vec((n, ds.dim), flat).expect("n×N").into_pyarray(py).into_any();
    (a(x), a(v), labels, demos)
}

/// The names of the built-in example sets (`recorded` last, as `asvm example` lists them).
#[pyfunction]
pub fn example_names() -> Vec<&'static str> {
    asvm_train::examples::example_names()
}

/// A built-in demonstration set (what `asvm example NAME` writes), as (X, V, labels, demo).
/// `demos`, `samples` and `noise` left at None take the set's defaults (5, 100, 0; recorded: 7,
/// 1000 and a variation of 1, which `noise` scales); `points` subsamples the recorded set only.
/// The dispatch is the CLI's own ([`asvm_train::examples::generate_named`]).
#[pyfunction]
#[pyo3(signature = (name, demos=None, samples=None, noise=None, seed=1, points=None))]
pub fn example<'py>(
    py: Python<'py>,
    name: &str,
    demos: Option<usize>,
    samples: Option<usize>,
    noise: Option<f64>,
    seed: u64,
    points: Option<usize>,
) -> PyResult<Arrays<'py>> {
    let ds = generate_named(name, &NamedOptions { demos, samples, noise, seed, points }).py_err()?;
    Ok(arrays(py, &ds))
}

/// Reads a demonstrations CSV file (the format `asvm fit` reads) as (X, V, labels, demo).
#[pyfunction]
pub fn read_csv(py: Python<'_>, path: PathBuf) -> PyResult<Arrays<'_>> {
    let ds = Dataset::load(&path).py_err()?;
    Ok(arrays(py, &ds))
}

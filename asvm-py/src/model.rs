//! The `Model` class: a model file decoded by the `asvm-core` evaluator of its own scalar type
//! (an f32 file is evaluated in f32, as on the target), with its bytes, its fit report when it
//! was fitted here, and the numpy-batch evaluation and simulation of the modulated flow.

use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::Arc;

use asvm_core::eval::COORD_LIMIT;
use asvm_core::Header;
use asvm_train::analysis::{field_from_bytes, simulate as simulate_one, Field, SimOptions};
use asvm_train::error::{Result as TrainResult, TrainError};
use asvm_train::model_io::{inspect, write_atomic};
use asvm_train::sign::{model_of_image, read_public, verify_signed};
use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{IntoPyArray, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList};
use rayon::prelude::*;
use serde_json::Value;

use crate::errors::{value_error, IntoPy};
use crate::work;

/// A decoded model, shared by the Python object and the worker threads.
struct Inner {
    bytes: Vec<u8>,
    field: Box<dyn Field>,
    info: Value,
    report: Option<Value>,
    warnings: Vec<(String, String)>,
    signed: bool,
}

/// An A-SVM model: one h per class and its base dynamics, as stored in a model file.
#[pyclass(module = "asvm._asvm", name = "Model", frozen)]
pub struct Model {
    inner: Arc<Inner>,
}

/// Decodes model-file bytes (unsigned) into a model. Runs on a worker thread: the decode of the
/// standard capacity needs a deep stack.
pub fn decode(
    py: Python<'_>,
    bytes: Vec<u8>,
    source: PathBuf,
    report: Option<Value>,
    warnings: Vec<(String, String)>,
    signed: bool,
) -> PyResult<Model> {
    let inner = work::run(py, None, move |_| -> TrainResult<Inner> {
        let (header, _) = Header::check_framing(&bytes).map_err(|e| TrainError::model_file(&source, e))?;
        let field = field_from_bytes(&bytes, &source)?;
        let info = inspect(&bytes, &header, &source)?;
        Ok(Inner { bytes, field, info, report, warnings, signed })
    })?
    .py_err()?;
    Ok(Model { inner: Arc::new(inner) })
}

/// The model file inside a (possibly signed) image; with `key`, the signature must verify.
fn unwrap_image(image: &[u8], key: Option<&Path>, source: &Path) -> TrainResult<(Vec<u8>, bool)> {
    let (model, signed) = model_of_image(image);
    if let Some(key) = key {
        let pk = read_public(key)?;
        verify_signed(image, &pk).map_err(|msg| TrainError::Dataset { path: source.into(), msg })?;
    }
    Ok((model.to_vec(), signed))
}

/// Reads a model file (`asvm fit`'s output, or an `asvm sign` image).
///
/// With `key` (a public key file from `asvm keygen`), the file must be a signed image whose
/// signature verifies with it.
#[pyfunction]
#[pyo3(signature = (path, key=None))]
pub fn load(py: Python<'_>, path: PathBuf, key: Option<PathBuf>) -> PyResult<Model> {
    let image = std::fs::read(&path).map_err(|e| TrainError::io(&path, e)).py_err()?;
    let (bytes, signed) = unwrap_image(&image, key.as_deref(), &path).py_err()?;
    decode(py, bytes, path, None, vec![], signed)
}

/// A model from the bytes of a model file (or a signed image; with `key`, it must verify).
#[pyfunction]
#[pyo3(signature = (data, key=None))]
pub fn from_bytes(py: Python<'_>, data: &[u8], key: Option<PathBuf>) -> PyResult<Model> {
    let src = PathBuf::from("<bytes>");
    let (bytes, signed) = unwrap_image(data, key.as_deref(), &src).py_err()?;
    decode(py, bytes, src, None, vec![], signed)
}

fn json_to_py<'py>(py: Python<'py>, v: &Value) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(v).map_err(|e| value_error(e.to_string()))?;
    py.import("json")?.call_method1("loads", (text,))
}

/// Rows of a 2-D float64 array with `dim` columns, checked finite, clamped to ±`COORD_LIMIT`, in
/// row-major order.
fn rows(name: &str, a: &PyReadonlyArray2<'_, f64>, dim: usize) -> PyResult<(usize, Vec<f64>)> {
    let v = a.as_array();
    let (n, cols) = v.dim();
    if cols != dim {
        return Err(value_error(format!("{name} has {cols} columns; the model has dimension {dim}")));
    }
    let mut out = Vec::with_capacity(n * dim);
    for (i, row) in v.rows().into_iter().enumerate() {
        for (c, x) in row.iter().enumerate() {
            if !x.is_finite() {
                return Err(value_error(format!("{name} row {i}: column {c}: {x} is not finite")));
            }
            // The evaluator clamps to ±COORD_LIMIT; clamping here, in f64, also keeps an f32 model's
            // conversion of a finite coordinate finite.
            out.push(x.clamp(-COORD_LIMIT, COORD_LIMIT));
        }
    }
    Ok((n, out))
}

/// The error for a point the evaluator refused (it refuses only non-finite input, which `rows`
/// has already refused, and models without classes, which the parser refuses).
fn not_evaluated(row: usize) -> PyErr {
    value_error(format!("points row {row}: the evaluator refused the point"))
}

/// What `evaluate` returns: h, winner, ∇h, velocity.
type Evaluated<'py> = (Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>);

/// Most values a simulation may record (paths of all starts): 2^28 (2 GiB of float64).
const MAX_RECORDED: usize = 1 << 28;

#[pymethods]
impl Model {
    /// State dimension N.
    #[getter]
    fn dim(&self) -> usize {
        self.inner.field.dim()
    }

    /// Number of classes M.
    #[getter]
    fn n_classes(&self) -> usize {
        self.inner.field.classes()
    }

    /// Class labels, in the model's order (the winner indices refer to it).
    #[getter]
    fn labels(&self) -> Vec<String> {
        (0..self.inner.field.classes()).map(|m| self.inner.field.label(m)).collect()
    }

    /// Attractors x*_m, M×N.
    #[getter]
    fn attractors<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        let f = &self.inner.field;
        let (m, n) = (f.classes(), f.dim());
        let flat: Vec<f64> = (0..m).flat_map(|c| f.attractor(c)).collect();
        Array2::from_shape_vec((m, n), flat).expect("M×N values").into_pyarray(py).into_any()
    }

    /// Scalar type of the stored model and its evaluator: "f32" or "f64".
    #[getter]
    fn scalar(&self) -> String {
        self.inner.info["scalar"].as_str().unwrap_or("").to_string()
    }

    /// Kernel width σ (of the first class; every class of a fitted model has the same).
    #[getter]
    fn sigma(&self) -> f64 {
        self.inner.field.sigma(0)
    }

    /// Deflection floor ε.
    #[getter]
    fn epsilon(&self) -> f64 {
        self.inner.info["epsilon"].as_f64().unwrap_or(f64::NAN)
    }

    /// Radius around each attractor within which ε fades to 0.
    #[getter]
    fn fade_radius(&self) -> f64 {
        self.inner.info["fade_radius"].as_f64().unwrap_or(f64::NAN)
    }

    /// Whether the bytes came from a signed image (the signature is checked only when a key is
    /// given to `load`/`from_bytes`).
    #[getter]
    fn signed(&self) -> bool {
        self.inner.signed
    }

    /// The fit report (what `asvm fit` writes to MODEL.report.json) as a dict; None for a model
    /// that was loaded rather than fitted.
    #[getter]
    fn report<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.inner.report.as_ref().map(|r| json_to_py(py, r)).transpose()
    }

    /// The fit's warnings as (class, message) pairs (what `asvm fit` prints as warnings).
    #[getter]
    fn warnings(&self) -> Vec<(String, String)> {
        self.inner.warnings.clone()
    }

    /// Everything in the model, as `asvm inspect --json` prints it: enough to recompute h, ∇h and
    /// the modulated velocity independently.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json_to_py(py, &self.inner.info)
    }

    /// The model file's bytes (unsigned), identical to what `asvm fit` writes for the same data
    /// and options.
    fn to_bytes<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &self.inner.bytes)
    }

    /// Writes the model file atomically (a temporary file in the same folder, then a rename):
    /// `asvm inspect`, `asvm sign` and the firmware read it.
    fn save(&self, path: PathBuf) -> PyResult<()> {
        write_atomic(&path, &self.inner.bytes).py_err()
    }

    /// h of every class (n×M), the winner (n, an index into `labels`), ∇h of every class
    /// (n×M×N) and the modulated velocity (n×N) at the rows of `points` (n×N).
    fn evaluate<'py>(&self, py: Python<'py>, points: PyReadonlyArray2<'py, f64>) -> PyResult<Evaluated<'py>> {
        let f = &self.inner.field;
        let (m, dim) = (f.classes(), f.dim());
        let (n, p) = rows("points", &points, dim)?;
        let (h, w, g, v) = py
            .detach(|| {
                let (mut h, mut w, mut g, mut v) = (
                    Vec::with_capacity(n * m),
                    Vec::with_capacity(n),
                    Vec::with_capacity(n * m * dim),
                    Vec::with_capacity(n * dim),
                );
                for (i, x) in p.chunks_exact(dim).enumerate() {
                    let e = f.eval(x).ok_or(i)?;
                    h.extend_from_slice(&e.h);
                    w.push(e.winner as i64);
                    v.extend_from_slice(&e.velocity);
                    for c in 0..m {
                        g.extend(f.class_value_grad(c, x).1);
                    }
                }
                Ok((h, w, g, v))
            })
            .map_err(not_evaluated)?;
        Ok((
            Array2::from_shape_vec((n, m), h).expect("n×M").into_pyarray(py).into_any(),
            Array1::from_vec(w).into_pyarray(py).into_any(),
            Array3::from_shape_vec((n, m, dim), g).expect("n×M×N").into_pyarray(py).into_any(),
            Array2::from_shape_vec((n, dim), v).expect("n×N").into_pyarray(py).into_any(),
        ))
    }

    /// The modulated velocity (n×N) at the rows of `points` (n×N).
    fn velocity<'py>(&self, py: Python<'py>, points: PyReadonlyArray2<'py, f64>) -> PyResult<Bound<'py, PyAny>> {
        let f = &self.inner.field;
        let dim = f.dim();
        let (n, p) = rows("points", &points, dim)?;
        let v: Vec<f64> = py
            .detach(|| {
                let mut v = Vec::with_capacity(n * dim);
                for (i, x) in p.chunks_exact(dim).enumerate() {
                    v.extend(f.eval(x).ok_or(i)?.velocity);
                }
                Ok(v)
            })
            .map_err(not_evaluated)?;
        Ok(Array2::from_shape_vec((n, dim), v).expect("n×N").into_pyarray(py).into_any())
    }

    /// Integrates the modulated flow (RK4, fixed step `dt`, at most `steps` steps) from each row
    /// of `starts`, as `asvm simulate` does. Returns a dict of per-start arrays (`end`, `winner`,
    /// `start_winner`, `converged`, `steps`, `non_finite`, `end_speed`) and, with
    /// `record_every` > 0, the lists `paths` (positions every `record_every` steps, the start
    /// first and the end last) and `times`.
    #[pyo3(signature = (starts, dt=0.01, steps=2000, record_every=1))]
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        starts: PyReadonlyArray2<'py, f64>,
        dt: f64,
        steps: usize,
        record_every: usize,
    ) -> PyResult<Bound<'py, PyDict>> {
        let dim = self.inner.field.dim();
        let (n, p) = rows("starts", &starts, dim)?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(value_error(format!("dt must be a positive number (got {dt})")));
        }
        if steps == 0 || steps > 100_000_000 {
            return Err(value_error(format!("steps must be from 1 to 100000000 (got {steps})")));
        }
        if let Some(per_path) = steps.checked_div(record_every).map(|k| k + 2) {
            if n.saturating_mul(per_path).saturating_mul(dim) > MAX_RECORDED {
                return Err(value_error(format!(
                    "recording {n} paths of up to {per_path} points each needs more than {MAX_RECORDED} values; \
                     raise record_every or pass record_every=0"
                )));
            }
        }
        let o = SimOptions { dt, steps, record_every, ..SimOptions::default() };
        let inner = self.inner.clone();
        let trajs =
            work::run(py, None, move |rep| {
                p.par_chunks_exact(dim)
                    .map(|x| {
                        if rep.cancel.load(Ordering::Relaxed) {
                            None
                        } else {
                            Some(simulate_one(&*inner.field, x, &o))
                        }
                    })
                    .collect::<Option<Vec<_>>>()
            })?
            .ok_or_else(|| pyo3::exceptions::PyKeyboardInterrupt::new_err("simulation cancelled"))?;
        let d = PyDict::new(py);
        let end: Vec<f64> = trajs.iter().flat_map(|t| t.end.clone()).collect();
        d.set_item("end", Array2::from_shape_vec((n, dim), end).expect("n×N").into_pyarray(py))?;
        let col_i = |f: &dyn Fn(&asvm_train::analysis::Trajectory) -> i64| {
            Array1::from_vec(trajs.iter().map(f).collect::<Vec<i64>>())
        };
        d.set_item("winner", col_i(&|t| t.winner as i64).into_pyarray(py))?;
        d.set_item("start_winner", col_i(&|t| t.start_winner as i64).into_pyarray(py))?;
        d.set_item("steps", col_i(&|t| t.steps as i64).into_pyarray(py))?;
        let col_b = |f: &dyn Fn(&asvm_train::analysis::Trajectory) -> bool| {
            Array1::from_vec(trajs.iter().map(f).collect::<Vec<bool>>())
        };
        d.set_item("converged", col_b(&|t| t.converged).into_pyarray(py))?;
        d.set_item("non_finite", col_b(&|t| t.non_finite).into_pyarray(py))?;
        d.set_item("end_speed", Array1::from_vec(trajs.iter().map(|t| t.end_speed).collect()).into_pyarray(py))?;
        if record_every > 0 {
            let paths = PyList::empty(py);
            let times = PyList::empty(py);
            for t in &trajs {
                let k = t.path.len();
                let flat: Vec<f64> = t.path.iter().flatten().copied().collect();
                paths.append(Array2::from_shape_vec((k, dim), flat).expect("k×N").into_pyarray(py))?;
                let ts: Vec<f64> = (0..k).map(|i| (i * record_every).min(t.steps) as f64 * dt).collect();
                times.append(Array1::from_vec(ts).into_pyarray(py))?;
            }
            d.set_item("paths", paths)?;
            d.set_item("times", times)?;
        }
        Ok(d)
    }

    /// Pickling (joblib, multiprocessing): the model file bytes, the fit report and warnings.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let restore = py.import("asvm._asvm")?.getattr("Model")?.getattr("_restore")?;
        let report = self.inner.report.as_ref().map(|r| r.to_string());
        let args = (PyBytes::new(py, &self.inner.bytes), report, self.inner.warnings.clone(), self.inner.signed);
        Ok((restore, args.into_pyobject(py)?.into_any()))
    }

    /// Rebuilds a pickled model (see `__reduce__`).
    #[staticmethod]
    fn _restore(
        py: Python<'_>,
        data: Vec<u8>,
        report: Option<String>,
        warnings: Vec<(String, String)>,
        signed: bool,
    ) -> PyResult<Model> {
        let report = report.map(|r| serde_json::from_str(&r)).transpose().map_err(|e| value_error(e.to_string()))?;
        decode(py, data, PathBuf::from("<pickle>"), report, warnings, signed)
    }

    fn __repr__(&self) -> String {
        format!(
            "<asvm.Model: N = {}, {} classes {:?}, σ = {}, {}{}>",
            self.dim(),
            self.n_classes(),
            self.labels(),
            self.sigma(),
            self.scalar(),
            if self.inner.signed { ", signed" } else { "" }
        )
    }
}

/// A model fitted here (see `fit::fit`).
pub fn fitted(py: Python<'_>, bytes: Vec<u8>, report: Value, warnings: Vec<(String, String)>) -> PyResult<Model> {
    decode(py, bytes, PathBuf::from("<fitted model>"), Some(report), warnings, false)
}

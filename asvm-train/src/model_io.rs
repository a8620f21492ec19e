//! The trained model in the trainer's own (dynamic, f64) form, its conversion to the fixed-size
//! `asvm-core` model of the standard capacity, and files: written atomically (temporary file,
//! then rename), read with the core parser.

use std::path::Path;

use asvm_core::profile::{Standard, DIMS};
use asvm_core::{
    BaseDs, BaseDsKind, Capacity, CapacityError, Centre, Class, Component, FormatError, Header, Model, Scalar,
    ScalarKind,
};
use schemars::JsonSchema;
use serde::Serialize;
use serde_json::Value;

use crate::base_ds::{BaseDsFit, BaseDsKind as FitKind};
use crate::error::{Result, TrainError};
use crate::fit::{FitChecks, SolveStats};
use crate::hfun::HFunction;

/// One trained class.
#[derive(Debug, Clone)]
pub struct TrainedClass {
    /// Label.
    pub label: String,
    /// h.
    pub h: HFunction,
    /// Base DS.
    pub base: BaseDsFit,
    /// Solve statistics.
    pub stats: SolveStats,
    /// Fit checks.
    pub checks: FitChecks,
    /// Training points of the class.
    pub points: usize,
    /// Indices of the α and β candidates that are support vectors (for warm starts).
    pub support: (Vec<usize>, Vec<usize>),
}

/// A trained multi-attractor model.
#[derive(Debug, Clone)]
pub struct TrainedModel {
    /// N.
    pub dim: usize,
    /// Kernel width σ.
    pub sigma: f64,
    /// The rule's figures when σ came from the data ([`crate::scale::default_sigma`]); None when
    /// σ was given ([`crate::scale::SigmaSource`]).
    pub sigma_choice: Option<crate::scale::SigmaChoice>,
    /// C.
    pub c: f64,
    /// ε.
    pub epsilon: f64,
    /// Fade radius.
    pub fade_radius: f64,
    /// Classes.
    pub classes: Vec<TrainedClass>,
    /// The certificate of the certification search, if it ran.
    pub certificate: Option<crate::certify::Certificate>,
    /// What pre-processing did to the samples ([`crate::problem::Preprocessing`];
    /// docs/preprocessing.md); None for a model not made from a training set.
    pub preprocessing: Option<crate::problem::Preprocessing>,
}

fn capacity(class: Option<&str>) -> impl FnOnce(CapacityError) -> TrainError + '_ {
    move |source| TrainError::Capacity { class: class.map(str::to_owned), source, hint: None }
}

fn mat<T: Scalar, const N: usize>(m: &nalgebra::DMatrix<f64>) -> [[T; N]; N] {
    core::array::from_fn(|i| core::array::from_fn(|j| T::from_f64(m[(i, j)])))
}

fn arr<T: Scalar, const N: usize>(v: &[f64]) -> [T; N] {
    core::array::from_fn(|i| T::from_f64(v[i]))
}

/// The core base DS of the fit `b` of class `label`.
pub fn core_base<T: Scalar, const N: usize, const K: usize>(label: &str, b: &BaseDsFit) -> Result<BaseDs<T, N, K>> {
    let p = mat::<T, N>(&b.p);
    let comps: Vec<Component<T, N>> = b
        .components
        .iter()
        .enumerate()
        .map(|(component, c)| {
            let l = c
                .cov
                .clone()
                .cholesky()
                .ok_or_else(|| TrainError::Covariance { class: label.to_owned(), component })?;
            Ok(Component::new(T::from_f64(c.prior), arr(c.mean.as_slice()), mat(&l.l()), mat(&c.a)))
        })
        .collect::<Result<_>>()?;
    match b.kind {
        FitKind::Linear => {
            let mut base = BaseDs::lpv(p, &comps).map_err(capacity(None))?;
            base.kind = BaseDsKind::Linear;
            Ok(base)
        }
        FitKind::Lpv => BaseDs::lpv(p, &comps).map_err(capacity(None)),
    }
}

macro_rules! dispatch_dim {
    ($dim:expr, $f:ident, $t:ty, ($($arg:expr),*)) => {
        match $dim {
            1 => $f::<$t, 1>($($arg),*),
            2 => $f::<$t, 2>($($arg),*),
            3 => $f::<$t, 3>($($arg),*),
            4 => $f::<$t, 4>($($arg),*),
            5 => $f::<$t, 5>($($arg),*),
            6 => $f::<$t, 6>($($arg),*),
            n => Err(TrainError::Parameter(format!("dimension {n} is not supported (the tools are built for {:?})", DIMS))),
        }
    };
}

/// Appends the core class of `h` with base DS `base` to `model`, built where it lives (no
/// class-sized temporary): exactly the numbers a model file stores for it (every number rounded
/// once to `T`, Z mirrored so that it is exactly symmetric). The model file
/// ([`TrainedModel::to_bytes`]) and the fit checks of the stored class ([`stored_eval`]) both go
/// through here.
fn add_core_class<'m, T: Scalar, const N: usize, const M: usize, const S: usize, const K: usize>(
    model: &'m mut Model<T, N, M, S, K>,
    label: &str,
    h: &HFunction,
    base: BaseDs<T, N, K>,
) -> Result<&'m Class<T, N, S, K>> {
    let class = model
        .add_class(label, arr(&h.attractor), T::from_f64(h.precision), T::from_f64(h.bias), arr(&h.gamma), base)
        .map_err(capacity(Some(label)))?;
    // Rounded once and mirrored, so the stored Z is exactly symmetric.
    for i in 0..N {
        for j in 0..=i {
            let z = T::from_f64(h.curvature[i * N + j]);
            class.curvature[i][j] = z;
            class.curvature[j][i] = z;
        }
    }
    let centres: Vec<Centre<T, N>> =
        h.centres.iter().map(|(x, ay, b, v)| Centre::new(arr(x), T::from_f64(*ay), T::from_f64(*b), arr(v))).collect();
    class.set_centres(&centres).map_err(capacity(Some(label)))?;
    Ok(class)
}

fn core_model<T: Scalar, const N: usize>(m: &TrainedModel) -> Result<Box<Standard<T, N>>> {
    let mut out: Box<Standard<T, N>> = Standard::boxed();
    (out.epsilon, out.fade_radius) = (T::from_f64(m.epsilon), T::from_f64(m.fade_radius));
    for c in &m.classes {
        add_core_class(&mut *out, &c.label, &c.h, core_base(&c.label, &c.base)?)?;
    }
    Ok(out)
}

/// h of one class as stored, evaluated by the asvm-core evaluator in the stored scalar type
/// ([`stored_eval`]).
#[derive(Debug, Clone)]
pub struct StoredEval {
    /// h(x) and ∇h(x) at each point asked for (the point rounded to the scalar type first, as
    /// the firmware receives it).
    pub values: Vec<(f64, Vec<f64>)>,
    /// ∇h(x*) at the stored attractor.
    pub grad_at_attractor: Vec<f64>,
    /// The Hessian of h at the stored attractor (row-major), [`asvm_core::Class::hessian`].
    pub hessian_at_attractor: Vec<f64>,
}

fn stored_eval_n<T: Scalar + Send + Sync, const N: usize>(
    label: &str,
    h: &HFunction,
    points: &[&[f64]],
) -> Result<StoredEval> {
    use rayon::prelude::*;
    let eye: [[T; N]; N] = core::array::from_fn(|i| core::array::from_fn(|j| if i == j { T::ONE } else { T::ZERO }));
    let minus_eye = eye.map(|r| r.map(|v| -v));
    // The base DS does not enter h; a class needs one.
    let base = BaseDs::<T, N, 1>::linear(minus_eye, eye).map_err(capacity(None))?;
    let mut one: Box<Model<T, N, 1, { asvm_core::profile::MAX_CENTRES }, 1>> = Model::boxed();
    let class = add_core_class(&mut *one, label, h, base)?;
    let eval = |x: &[T; N]| {
        let mut g = [T::ZERO; N];
        let v = class.value_and_gradient(x, &mut g);
        (v.to_f64(), g.iter().map(|a| a.to_f64()).collect::<Vec<f64>>())
    };
    let values = points.par_iter().map(|p| eval(&arr(p))).collect();
    let (_, grad_at_attractor) = eval(&class.attractor);
    let mut hs = [[T::ZERO; N]; N];
    class.hessian(&class.attractor, &mut hs);
    Ok(StoredEval {
        values,
        grad_at_attractor,
        hessian_at_attractor: hs.iter().flat_map(|r| r.iter().map(|v| v.to_f64())).collect(),
    })
}

/// Evaluates h of one class as the model file stores it in `scalar` (the numbers of
/// [`TrainedModel::to_bytes`], by the asvm-core evaluator the firmware runs, in that type) at
/// `points` and at its attractor. An error if the class does not fit the evaluator's capacity.
pub fn stored_eval(label: &str, h: &HFunction, scalar: ScalarKind, points: &[&[f64]]) -> Result<StoredEval> {
    match scalar {
        ScalarKind::F32 => dispatch_dim!(h.dim, stored_eval_n, f32, (label, h, points)),
        ScalarKind::F64 => dispatch_dim!(h.dim, stored_eval_n, f64, (label, h, points)),
    }
}

fn encode_n<T: Scalar, const N: usize>(m: &TrainedModel) -> Result<Vec<u8>> {
    let core = core_model::<T, N>(m)?;
    let mut buf = vec![0u8; Standard::<T, N>::MAX_BYTES];
    let n = core.to_bytes(&mut buf).map_err(|source| TrainError::Encode { source })?;
    buf.truncate(n);
    Ok(buf)
}

impl TrainedModel {
    /// The model file bytes in scalar type `scalar` (f32 for the target).
    pub fn to_bytes(&self, scalar: ScalarKind) -> Result<Vec<u8>> {
        if self.classes.len() > asvm_core::profile::MAX_CLASSES {
            return Err(capacity(None)(CapacityError {
                what: Capacity::Classes,
                needed: self.classes.len(),
                capacity: asvm_core::profile::MAX_CLASSES,
            }));
        }
        match scalar {
            ScalarKind::F32 => dispatch_dim!(self.dim, encode_n, f32, (self)),
            ScalarKind::F64 => dispatch_dim!(self.dim, encode_n, f64, (self)),
        }
    }

    /// The fit report written beside a model file (`MODEL.report.json`): [`Self::report`], the
    /// training `warnings`, and `model_file` with the size and the SHA-512 of the model file
    /// `bytes`, so that a report can be matched to its model.
    pub fn fit_report_of(&self, warnings: &[crate::train::Warning], bytes: &[u8]) -> FitReport {
        FitReport {
            model: self.report(),
            model_file: ModelFileDigest { bytes: bytes.len(), sha512: crate::analysis::report::model_digest(bytes) },
            warnings: warnings.to_vec(),
        }
    }

    /// [`Self::fit_report_of`] as JSON (what `asvm fit` writes; schema
    /// `docs/schemas/fit-report.schema.json`).
    pub fn fit_report(&self, warnings: &[crate::train::Warning], bytes: &[u8]) -> Value {
        serde_json::to_value(self.fit_report_of(warnings, bytes)).expect("the fit report serialises")
    }

    /// The fit report without the model file and the warnings: pre-processing counts, the solve
    /// and checks per class, and the certificate.
    pub fn report(&self) -> ModelReport {
        ModelReport {
            dim: self.dim,
            sigma: self.sigma,
            sigma_source: if self.sigma_choice.is_some() {
                crate::scale::SigmaSource::Data
            } else {
                crate::scale::SigmaSource::Option
            },
            sigma_rule: self.sigma_choice.as_ref().map(Into::into),
            c: self.c,
            epsilon: self.epsilon,
            fade_radius: self.fade_radius,
            preprocessing: self.preprocessing.clone(),
            certificate: self.certificate.clone(),
            classes: self
                .classes
                .iter()
                .map(|c| ClassReport {
                    label: c.label.clone(),
                    points: c.points,
                    solve: c.stats.clone(),
                    checks: c.checks.clone(),
                    base_ds: BaseDsSummary { kind: c.base.kind, components: c.base.components.len() },
                })
                .collect(),
        }
    }

    /// [`Self::report`] as JSON.
    pub fn report_json(&self) -> Value {
        serde_json::to_value(self.report()).expect("the fit report serialises")
    }
}

/// The fit report of a model: pre-processing counts, the solve and the checks per class, and the
/// certificate ([`TrainedModel::report`]).
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct ModelReport {
    /// State dimension N.
    pub dim: usize,
    /// Kernel width σ.
    pub sigma: f64,
    /// Where σ came from: `option` (given: `--sigma`, `sigma=` in Python, the σ a grid search
    /// selected) or `data` (the rule of `asvm_train::scale::default_sigma`, docs/cli.md).
    pub sigma_source: crate::scale::SigmaSource,
    /// The rule's inputs when σ came from the data (null when it was given).
    pub sigma_rule: Option<crate::scale::SigmaRule>,
    /// Upper bound C of the Lyapunov multipliers β.
    #[serde(rename = "C")]
    pub c: f64,
    /// ε of the modulation (the least climbing speed).
    pub epsilon: f64,
    /// The radius over which ε fades to 0 at an attractor.
    pub fade_radius: f64,
    /// What pre-processing did to the samples (null for a model not made from a training set).
    pub preprocessing: Option<crate::problem::Preprocessing>,
    /// The certificate of the workspace search (null when the fit was not certified).
    pub certificate: Option<crate::certify::Certificate>,
    /// Per class, in the model's order.
    pub classes: Vec<ClassReport>,
}

/// One class of a [`ModelReport`].
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct ClassReport {
    /// Label.
    pub label: String,
    /// Training points of the class.
    pub points: usize,
    /// Statistics of the QP solve.
    pub solve: SolveStats,
    /// The checks after the fit.
    pub checks: FitChecks,
    /// The base dynamical system.
    pub base_ds: BaseDsSummary,
}

/// The kind and size of a class's base DS.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct BaseDsSummary {
    /// Linear, or LPV (a mixture of Gaussians).
    pub kind: FitKind,
    /// Gaussian components.
    pub components: usize,
}

/// `MODEL.report.json`: the [`ModelReport`], the model file it belongs to, and the warnings of
/// the fit (schema `docs/schemas/fit-report.schema.json`).
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct FitReport {
    /// The report.
    #[serde(flatten)]
    pub model: ModelReport,
    /// The model file the report belongs to.
    pub model_file: ModelFileDigest,
    /// The warnings of the fit (also printed).
    pub warnings: Vec<crate::train::Warning>,
}

/// Identifies a model file.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct ModelFileDigest {
    /// Its size in bytes.
    pub bytes: usize,
    /// Its SHA-512, in hex.
    pub sha512: String,
}

/// A scalar type's name in JSON.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum ScalarName {
    /// 32-bit IEEE 754.
    F32,
    /// 64-bit IEEE 754.
    F64,
}

impl From<ScalarKind> for ScalarName {
    fn from(k: ScalarKind) -> Self {
        match k {
            ScalarKind::F32 => ScalarName::F32,
            ScalarKind::F64 => ScalarName::F64,
        }
    }
}

/// Everything in a model file: the JSON of `asvm inspect --json` (schema
/// `docs/schemas/inspect.schema.json`). Every number is the stored one, widened exactly to f64.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct InspectModel {
    /// The model-file format version.
    pub format_version: u16,
    /// State dimension N.
    pub dim: usize,
    /// The stored scalar type.
    pub scalar: ScalarName,
    /// ε of the modulation.
    pub epsilon: f64,
    /// The radius over which ε fades to 0 at an attractor.
    pub fade_radius: f64,
    /// Per class, in the model's order.
    pub classes: Vec<InspectClass>,
    /// `true` for a signed image (`asvm sign`), absent for a model file: the file carries a
    /// signature, which is not verified here (`asvm verify` checks it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub signed: Option<bool>,
    /// The Ed25519 signature of a signed image (128 hex digits, not verified); absent for a model
    /// file.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub signature: Option<String>,
}

/// One class of an [`InspectModel`]: every number needed to recompute h_m and its base DS
/// (`docs/method.md` §2, `docs/model-format.md`).
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct InspectClass {
    /// Label.
    pub label: String,
    /// The attractor x*.
    pub attractor: Vec<f64>,
    /// λ = 1/(2σ²).
    pub kernel_precision: f64,
    /// The bias b.
    pub bias: f64,
    /// The α support vectors.
    pub alpha: Vec<AlphaCentre>,
    /// The β support vectors.
    pub beta: Vec<BetaCentre>,
    /// γ, the multipliers of ∇h(x*) = 0.
    pub gamma: Vec<f64>,
    /// Z, the multipliers of the Hessian constraint (N × N, rows; zeros when inactive).
    pub curvature: Vec<Vec<f64>>,
    /// The base DS.
    pub base_ds: InspectBaseDs,
}

/// An α support vector.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct AlphaCentre {
    /// Position.
    pub x: Vec<f64>,
    /// α·y.
    pub ay: f64,
}

/// A β support vector.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct BetaCentre {
    /// Position.
    pub x: Vec<f64>,
    /// The unit velocity v̂.
    pub v: Vec<f64>,
    /// β.
    pub b: f64,
}

/// The kind of a stored base DS.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum BaseDsName {
    /// f(x) = A (x − x*).
    Linear,
    /// f(x) = Σ_k w_k(x) A_k (x − x*).
    Lpv,
}

/// A stored base DS.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct InspectBaseDs {
    /// Linear or LPV.
    pub kind: BaseDsName,
    /// The shared Lyapunov matrix P (rows).
    #[serde(rename = "P")]
    pub p: Vec<Vec<f64>>,
    /// The Gaussian components (one for a linear DS, whose Gaussian is unused).
    pub components: Vec<InspectComponent>,
}

/// One Gaussian component of a base DS.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct InspectComponent {
    /// Prior weight.
    pub prior: f64,
    /// Mean.
    pub mean: Vec<f64>,
    /// Covariance (rows; from the stored Cholesky factor).
    pub cov: Vec<Vec<f64>>,
    /// The matrix A_k (rows).
    #[serde(rename = "A")]
    pub a: Vec<Vec<f64>>,
}

/// Parses `f32` or `f64` (the `--scalar` values).
pub fn parse_scalar(s: &str) -> Result<ScalarKind> {
    match s {
        "f32" => Ok(ScalarKind::F32),
        "f64" => Ok(ScalarKind::F64),
        _ => Err(TrainError::Parameter(format!("--scalar '{s}': expected f32 or f64"))),
    }
}

/// Writes `bytes` to `path` through a synced temporary file in the same folder and a rename, so a
/// failure never leaves a partial file behind: [`asvm_core::fs::write_atomic`] with the
/// trainer's error (naming `path`).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    asvm_core::fs::write_atomic(path, bytes).map_err(|e| TrainError::io(path, e))
}

/// Reads a model file's bytes and its header; of a signed image (`asvm sign`), the model's
/// ([`read_model_file`]).
pub fn read_model(path: &Path) -> Result<(Vec<u8>, Header)> {
    let f = read_model_file(path)?;
    Ok((f.bytes, f.header))
}

/// A model file as read by [`read_model_file`].
#[derive(Debug, Clone)]
pub struct ModelFile {
    /// The model file's bytes (of a signed image, those before the signature trailer).
    pub bytes: Vec<u8>,
    /// Its header (framing checked: magic, version, length, CRC).
    pub header: Header,
    /// The Ed25519 signature of a signed image, not verified (`crate::sign::verify_file` checks it).
    pub signature: Option<[u8; crate::sign::SIG_LEN]>,
}

/// Reads a model file or a signed image of one (`crate::sign::split_image`); anything after the
/// model but a whole signature trailer is an error naming the file.
pub fn read_model_file(path: &Path) -> Result<ModelFile> {
    let mut bytes = std::fs::read(path).map_err(|e| TrainError::io(path, e))?;
    let bad = |msg: String| TrainError::Dataset { path: path.into(), msg };
    let (n, signature) = crate::sign::split_image(&bytes).map(|(m, sig)| (m.len(), sig.copied())).map_err(bad)?;
    bytes.truncate(n);
    let (header, _) = Header::check_framing(&bytes).map_err(|e| TrainError::model_file(path, e))?;
    Ok(ModelFile { bytes, header, signature })
}

/// Parses a model of the standard capacity.
pub fn parse_standard<T: Scalar, const N: usize>(bytes: &[u8], path: &Path) -> Result<Box<Standard<T, N>>> {
    // Decoded in place on the heap: the model never passes through the stack.
    let mut m = Standard::<T, N>::boxed();
    m.read_into(bytes).map_err(|e: FormatError| TrainError::model_file(path, e))?;
    Ok(m)
}

fn inspect_n<T: Scalar, const N: usize>(bytes: &[u8], path: &Path) -> Result<InspectModel> {
    let m = parse_standard::<T, N>(bytes, path)?;
    let f = |v: T| v.to_f64();
    let v = |a: &[T]| a.iter().map(|x| x.to_f64()).collect::<Vec<f64>>();
    let mt = |a: &[[T; N]; N]| a.iter().map(|r| v(r)).collect::<Vec<_>>();
    let classes = m
        .classes
        .iter()
        .map(|c| {
            let components = c
                .base
                .components
                .iter()
                .map(|k| {
                    let l = &k.chol;
                    let cov: Vec<Vec<f64>> = (0..N)
                        .map(|i| (0..N).map(|j| (0..N).map(|r| f(l[i][r]) * f(l[j][r])).sum()).collect())
                        .collect();
                    InspectComponent { prior: f(k.prior), mean: v(&k.mean), cov, a: mt(&k.a) }
                })
                .collect();
            let centres = c.centres().iter();
            InspectClass {
                label: c.label.as_str().to_owned(),
                attractor: v(&c.attractor),
                kernel_precision: f(c.precision()),
                bias: f(c.bias),
                alpha: centres
                    .clone()
                    .filter(|s| s.ay != T::ZERO)
                    .map(|s| AlphaCentre { x: v(&s.x), ay: f(s.ay) })
                    .collect(),
                beta: centres
                    .filter(|s| s.beta != T::ZERO)
                    .map(|s| BetaCentre { x: v(&s.x), v: v(&s.v), b: f(s.beta) })
                    .collect(),
                gamma: v(&c.gamma),
                curvature: mt(&c.curvature),
                base_ds: InspectBaseDs {
                    kind: match c.base.kind {
                        BaseDsKind::Linear => BaseDsName::Linear,
                        BaseDsKind::Lpv => BaseDsName::Lpv,
                    },
                    p: mt(&c.base.p),
                    components,
                },
            }
        })
        .collect();
    Ok(InspectModel {
        format_version: asvm_core::format::FORMAT_VERSION,
        dim: N,
        scalar: T::KIND.into(),
        epsilon: f(m.epsilon),
        fade_radius: f(m.fade_radius),
        classes,
        signed: None,
        signature: None,
    })
}

/// Everything in a model file ([`InspectModel`]).
pub fn inspect_model(bytes: &[u8], header: &Header, path: &Path) -> Result<InspectModel> {
    match ScalarKind::from_byte(header.scalar) {
        Some(ScalarKind::F32) => dispatch_dim!(header.dim as usize, inspect_n, f32, (bytes, path)),
        Some(ScalarKind::F64) => dispatch_dim!(header.dim as usize, inspect_n, f64, (bytes, path)),
        None => Err(TrainError::Dataset { path: path.into(), msg: format!("unknown scalar type {}", header.scalar) }),
    }
}

/// Everything in a model file, as the JSON of `asvm inspect --json` ([`inspect_model`]).
pub fn inspect(bytes: &[u8], header: &Header, path: &Path) -> Result<Value> {
    inspect_model(bytes, header, path).map(|m| serde_json::to_value(m).expect("the model serialises"))
}

fn check_n<T: Scalar, const N: usize>(bytes: &[u8], path: &Path) -> Result<()> {
    parse_standard::<T, N>(bytes, path).map(drop)
}

/// Parses a model file with every check of the format (what every reader does).
pub fn check_model(bytes: &[u8], header: &Header, path: &Path) -> Result<()> {
    match ScalarKind::from_byte(header.scalar) {
        Some(ScalarKind::F32) => dispatch_dim!(header.dim as usize, check_n, f32, (bytes, path)),
        Some(ScalarKind::F64) => dispatch_dim!(header.dim as usize, check_n, f64, (bytes, path)),
        None => Err(TrainError::Dataset { path: path.into(), msg: format!("unknown scalar type {}", header.scalar) }),
    }
}

fn eval_n<T: Scalar, const N: usize>(bytes: &[u8], path: &Path, points: &[Vec<f64>]) -> Result<String> {
    let m = parse_standard::<T, N>(bytes, path)?;
    let mc = m.classes.len();
    let mut s = String::new();
    let hdr: Vec<String> = (0..mc)
        .map(|i| format!("h{i}"))
        .chain(std::iter::once("winner".into()))
        .chain((0..N).map(|i| format!("g{i}")))
        .chain((0..N).map(|i| format!("v{i}")))
        .collect();
    s += &hdr.join(",");
    s.push('\n');
    let mut out = asvm_core::Evaluation::default();
    for p in points {
        let x: [T; N] = arr(p);
        m.evaluate_into(&x, &mut out).map_err(|source| TrainError::Eval { point: p.clone(), source })?;
        let vals: Vec<String> = out.h[..mc]
            .iter()
            .map(|v| format!("{:e}", v.to_f64()))
            .chain(std::iter::once(out.winner.to_string()))
            .chain(out.grad.iter().chain(&out.velocity).map(|v| format!("{:e}", v.to_f64())))
            .collect();
        s += &vals.join(",");
        s.push('\n');
    }
    Ok(s)
}

/// `asvm eval`: CSV of every h, the winner, its gradient and the modulated velocity, computed by
/// the asvm-core evaluator in the file's own scalar type.
pub fn eval_points(bytes: &[u8], header: &Header, path: &Path, points: &[Vec<f64>]) -> Result<String> {
    match ScalarKind::from_byte(header.scalar) {
        Some(ScalarKind::F32) => dispatch_dim!(header.dim as usize, eval_n, f32, (bytes, path, points)),
        Some(ScalarKind::F64) => dispatch_dim!(header.dim as usize, eval_n, f64, (bytes, path, points)),
        None => Err(TrainError::Dataset { path: path.into(), msg: format!("unknown scalar type {}", header.scalar) }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base_ds::{fit_linear, BaseDsOptions};

    /// A base DS whose component covariance has no Cholesky factor is an error naming the class
    /// and the component.
    #[test]
    fn a_covariance_not_positive_definite_names_its_class_and_component() {
        let x: Vec<[f64; 2]> = (1..20).map(|i| [i as f64 * 0.1, (i as f64 * 0.3).sin()]).collect();
        let v: Vec<[f64; 2]> = x.iter().map(|p| [-p[0], -p[1]]).collect();
        let mut b = fit_linear(&x, &v, &[0.0, 0.0], &BaseDsOptions::default()).unwrap();
        assert!(core_base::<f64, 2, 1>("a", &b).is_ok());
        b.components[0].cov = nalgebra::DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        let e = core_base::<f64, 2, 1>("a", &b).unwrap_err();
        assert!(matches!(&e, TrainError::Covariance { class, component: 0 } if class == "a"), "{e:?}");
    }
}

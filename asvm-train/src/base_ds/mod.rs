//! Stable base dynamics per class: the linear and LPV dynamical systems the A-SVM modulates.
//!
//! # Model
//!
//! ```text
//! f(x) = Σ_k γ_k(x) A_k (x − x*),     γ_k(x) = π_k N(x | μ_k, Σ_k) / Σ_j π_j N(x | μ_j, Σ_j)
//! ```
//!
//! with a Gaussian mixture over the class's positions and one shared quadratic Lyapunov function
//! `V(x) = (x − x*)ᵀ P (x − x*)`, `P ≻ 0`, such that every `A_kᵀP + P A_k ≼ −δ I`. Then
//! `V̇ = Σ_k γ_k (x − x*)ᵀ(A_kᵀP + P A_k)(x − x*) ≤ −δ ‖x − x*‖² ≤ −(δ / λ_max(P)) V`, because the
//! `γ_k` are non-negative and sum to 1: `x*` is globally exponentially stable, whatever the GMM.
//! `K = 1` (γ ≡ 1) is the stable linear DS `f(x) = A (x − x*)` ([`fit_linear`]).
//!
//! # Fitting ([`fit_lpv`])
//!
//! 1. **GMM** on the positions (EM, seeded k-means++ initialisation with asvm-core's SplitMix64,
//!    `em_restarts` restarts, covariance regularisation `cov_reg · tr(Σ_data)/N · I`). `K` is
//!    fixed or chosen by BIC = −2 log L + p ln n, `p = (K−1) + K N + K N(N+1)/2`, over
//!    `1..=K_max` (capped at the number of distinct points; a fixed `K` above it is an error).
//!    Components that lose all their responsibility during EM are dropped, so the fit may hold
//!    fewer components than asked for.
//! 2. **P** ([`PEstimate`]): by default a convex *Lyapunov-fitting* SDP (see `sdp::fit_lyapunov`):
//!    the `P` with `tr P = N`, `P ≽ μ I` that minimises the mean hinge violation
//!    `max(0, ûᵢᵀ P êᵢ + m)` of "the demonstrated velocity descends V" (`û`, `ê` unit velocity and
//!    unit offset from x*), tie-broken towards `I`. Why: `P = I` forces every demonstration to
//!    approach x* in Euclidean distance, which curved or anisotropic demonstrations (S-shapes,
//!    elongated spirals) violate, and then no choice of `A_k` can fit them; `ûᵀPê` is linear in
//!    `P`, so the data-driven estimate is a convex problem, and when the data already descend
//!    `‖x − x*‖` with margin the tie-break returns exactly `P = I`. Fixing `P` afterwards keeps the
//!    `A_k` problem convex (the joint problem in `(P, A_k)` is bilinear); alternating would not
//!    improve the fit objective with respect to `P` (which only enters as a constraint), so it is
//!    not done. `P` is finally scaled to `λ_max(P) = 1`, which fixes the meaning of `δ`.
//! 3. **A_k**: a convex program with a quadratic objective in clarabel's `P` matrix and `K`
//!    PSD cones (see `sdp::fit_a`): the least squares `(1/n) Σᵢ ‖Σ_k γ_k(xᵢ) A_k (xᵢ − x*) − ẋᵢ‖²`
//!    plus a tiny ridge `ρ Σ_k ‖A_k‖²` (`ρ = ridge ·` mean diagonal of the normal matrix;
//!    default `1e-8`, so noise-free linear data are recovered to ~1e-7), subject to
//!    `−(A_kᵀP + P A_k) − δ I ≽ 0`. Positions are scaled by `L` = RMS ‖xᵢ − x*‖ and velocities by
//!    `S` = RMS ‖ẋᵢ‖ so that the program is O(1).
//! 4. **Verification** ([`BaseDsFit::check_stability`]): `P ≻ 0` and every `−(A_kᵀP + P A_k) ≻ 0`
//!    by Cholesky (plus eigenvalues for the report); the fit additionally requires the margin
//!    `λ_max(A_kᵀP + P A_k) ≤ −δ/2` and `f(x*) = 0` exactly.
//!
//! # Margin δ
//!
//! [`Margin::Relative`]`(r)` (default `r = 0.05`) means `δ = r · S / L`: a rate (1/s) relative to
//! the demonstrations' typical rate speed/distance. With `λ_max(P) = 1` it is a guaranteed lower
//! bound on the exponential decay rate of `V`: `V(t) ≤ V(0) e^{−δ t}`, i.e. at worst a time
//! constant of `20 L/S` for `r = 0.05`, while leaving the fit essentially unconstrained.
//!
//! # Solver statuses
//!
//! Clarabel's `Solved` is accepted. `AlmostSolved` (clarabel's reduced tolerances, 5e-5 gap /
//! 1e-4 feasibility) is accepted only because every result is verified afterwards: for the
//! Lyapunov step `P` must be positive definite, for the `A_k` step every component must meet the
//! margin `λ_max(A_kᵀP + P A_k) ≤ −δ/2` (the status is kept in [`FitInfo`]). Every other status is
//! a [`BaseDsError::Solver`] naming the problem and the status.

use clarabel::solver::SolverStatus;
use nalgebra::{Cholesky, DMatrix, DVector, SymmetricEigen};

mod gmm;
mod sdp;

// BLAS/LAPACK for clarabel's PSD cones: clarabel's `extern crate blas_src/lapack_src` chain links
// `openblas-src`, whose `system` feature (enabled in Cargo.toml) links Debian's libopenblas; no
// `extern crate openblas_src` is needed here (checked: tests and the binary link without it).

/// Largest supported state dimension.
pub const MAX_DIM: usize = 8;

/// Which model a fit is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, schemars::JsonSchema)]
pub enum BaseDsKind {
    /// `f(x) = A (x − x*)`: one component, `γ ≡ 1` (the component's Gaussian is informational).
    Linear,
    /// `f(x) = Σ_k γ_k(x) A_k (x − x*)` with GMM posteriors.
    Lpv,
}

/// One mixture component with its linear dynamics.
#[derive(Debug, Clone, PartialEq)]
pub struct Component {
    /// Mixing weight `π_k > 0` (the priors sum to 1).
    pub prior: f64,
    /// Mean `μ_k` (length N).
    pub mean: DVector<f64>,
    /// Covariance `Σ_k` (N × N, symmetric positive definite, regularised).
    pub cov: DMatrix<f64>,
    /// Dynamics matrix `A_k` (N × N) with `A_kᵀP + P A_k ≺ 0`.
    pub a: DMatrix<f64>,
}

/// Result of one clarabel solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveInfo {
    /// Final status (`Solved` or `AlmostSolved` in a returned fit).
    pub status: SolverStatus,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Clarabel's own time (setup + solve), seconds.
    pub solve_time: f64,
    /// Wall time including building the solver, seconds.
    pub wall_time: f64,
    /// Clarabel's primal objective (without constants).
    pub objective: f64,
    /// Primal residual.
    pub r_prim: f64,
    /// Dual residual.
    pub r_dual: f64,
}

/// Diagnostics of a fit (not needed to evaluate the model).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FitInfo {
    /// The absolute margin `δ` used (1/s): `A_kᵀP + P A_k ≼ −δ I` with `λ_max(P) = 1`.
    pub delta: f64,
    /// Position scale `L` = RMS ‖xᵢ − x*‖.
    pub length_scale: f64,
    /// Velocity scale `S` = RMS ‖ẋᵢ‖.
    pub speed_scale: f64,
    /// `(K, BIC, log-likelihood)` for every K tried (one entry for a fixed K, empty for linear).
    pub bic: Vec<(usize, f64, f64)>,
    /// The Lyapunov-fitting solve, if `P` was estimated from data.
    pub lyapunov_solve: Option<SolveInfo>,
    /// The stable least-squares solve of the `A_k`.
    pub a_solve: Option<SolveInfo>,
    /// Training mean squared velocity error (original units²).
    pub train_mse: f64,
}

/// A fitted base DS. Plain data: evaluate with [`velocity`](Self::velocity) or, in loops, with
/// an [`Evaluator`] from [`evaluator`](Self::evaluator).
#[derive(Debug, Clone, PartialEq)]
pub struct BaseDsFit {
    /// Linear or LPV.
    pub kind: BaseDsKind,
    /// Lyapunov matrix `P` (N × N, symmetric positive definite; `λ_max(P) = 1` after fitting).
    pub p: DMatrix<f64>,
    /// The components (exactly one for [`BaseDsKind::Linear`]).
    pub components: Vec<Component>,
    /// The attractor the fit was trained with (the model is valid for any attractor passed to
    /// [`velocity`](Self::velocity), as the dynamics only see `x − x*`).
    pub attractor: DVector<f64>,
    /// Diagnostics.
    pub info: FitInfo,
}

/// Eigenvalue summary of a successful stability check.
#[derive(Debug, Clone, PartialEq)]
pub struct StabilityReport {
    /// Smallest eigenvalue of `P` (> 0).
    pub p_min_eig: f64,
    /// Largest eigenvalue of `P`.
    pub p_max_eig: f64,
    /// `λ_max(A_kᵀP + P A_k)` per component (all < 0).
    pub component_max_eig: Vec<f64>,
    /// Guaranteed exponential decay rate of V: `min_k(−λ_max(A_kᵀP + P A_k)) / λ_max(P)` (1/s).
    pub decay_rate: f64,
}

/// How many mixture components.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KChoice {
    /// Exactly this many (≥ 1, ≤ number of distinct points).
    Fixed(usize),
    /// The K in `1..=max` with the smallest BIC (`max` capped at the number of distinct points).
    Bic {
        /// Largest K tried (≥ 1).
        max: usize,
    },
}

/// The stability margin `δ` in `A_kᵀP + P A_k ≼ −δ I` (with `λ_max(P) = 1`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Margin {
    /// `δ = r · S / L` (S = RMS speed, L = RMS distance to x* of the data); `r > 0`.
    Relative(f64),
    /// `δ` in 1/s; `> 0`.
    Absolute(f64),
}

/// How to obtain the Lyapunov matrix `P` before fitting the `A_k`.
#[derive(Debug, Clone, PartialEq)]
pub enum PEstimate {
    /// `P = I`.
    Identity,
    /// The Lyapunov-fitting SDP (module docs).
    Lyapunov {
        /// Hinge margin `m` on `ûᵀPê` (with `tr P = N`); default 0.1.
        margin: f64,
        /// Lower bound `μ` on `λ_min(P)` relative to the mean eigenvalue 1 (`0 < μ < 1`); bounds
        /// the condition number of `P` by about `N/μ`. Default 0.05.
        min_eig: f64,
    },
    /// A given symmetric positive definite matrix (it is scaled to `λ_max = 1`).
    Given(DMatrix<f64>),
}

/// Fit options. `Default` gives the documented defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct BaseDsOptions {
    /// Number of components for [`fit_lpv`]; default `Bic { max: 8 }`. Ignored by [`fit_linear`].
    pub k: KChoice,
    /// Stability margin; default `Relative(0.05)`.
    pub delta: Margin,
    /// How to get `P`; default `Lyapunov { margin: 0.1, min_eig: 0.05 }`.
    pub p_estimate: PEstimate,
    /// Seed of the EM initialisation; default 0.
    pub seed: u64,
    /// EM iteration cap; default 300.
    pub em_max_iter: usize,
    /// EM stops when the mean per-point log-likelihood gain is below this; default 1e-7.
    pub em_tol: f64,
    /// EM restarts per K (best likelihood kept); default 3.
    pub em_restarts: usize,
    /// Covariance regularisation relative to the data's mean variance `tr(Σ_data)/N`;
    /// default 1e-3.
    pub cov_reg: f64,
    /// Ridge on the `A_k` relative to the normal matrix' mean diagonal; default 1e-8.
    pub ridge: f64,
    /// Time limit per clarabel solve, seconds; default 60.
    pub solver_time_limit: f64,
}

impl Default for BaseDsOptions {
    fn default() -> Self {
        Self {
            k: KChoice::Bic { max: 8 },
            delta: Margin::Relative(0.05),
            p_estimate: PEstimate::Lyapunov { margin: 0.1, min_eig: 0.05 },
            seed: 0,
            em_max_iter: 300,
            em_tol: 1e-7,
            em_restarts: 3,
            cov_reg: 1e-3,
            ridge: 1e-8,
            solver_time_limit: 60.0,
        }
    }
}

/// Which convex program failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SdpProblem {
    /// The Lyapunov-fitting SDP for `P`.
    Lyapunov,
    /// The stable least squares for the `A_k`.
    StableLeastSquares,
}

impl std::fmt::Display for SdpProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Lyapunov => "Lyapunov-fitting SDP (P)",
            Self::StableLeastSquares => "stable least-squares SDP (A_k)",
        })
    }
}

/// Everything that can go wrong when fitting or checking a base DS.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BaseDsError {
    /// No samples.
    #[error("no samples")]
    Empty,
    /// Positions and velocities have different counts.
    #[error("{positions} positions but {velocities} velocities")]
    LengthMismatch {
        /// Number of positions.
        positions: usize,
        /// Number of velocities.
        velocities: usize,
    },
    /// A vector has the wrong length.
    #[error("{what}: expected dimension {expected}, got {got}")]
    DimensionMismatch {
        /// Which vector.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// Dimension 0 or above [`MAX_DIM`].
    #[error("unsupported dimension {0} (supported: 1..={MAX_DIM})")]
    UnsupportedDimension(usize),
    /// NaN or infinity in the input or a result.
    #[error("non-finite value in {0}")]
    NonFinite(&'static str),
    /// All positions equal x* or all velocities are zero: no scale to fit.
    #[error("degenerate data: {0}")]
    Degenerate(&'static str),
    /// An option is out of range.
    #[error("invalid option {name}: {reason}")]
    InvalidOption {
        /// Option name.
        name: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// A fixed K larger than the number of distinct points.
    #[error("K = {k} components requested but only {distinct} distinct points")]
    TooManyComponents {
        /// Requested K.
        k: usize,
        /// Distinct points available.
        distinct: usize,
    },
    /// A component's prior or covariance is unusable.
    #[error("component {component}: {reason}")]
    BadComponent {
        /// Component index.
        component: usize,
        /// What is wrong.
        reason: String,
    },
    /// Clarabel rejected the problem data.
    #[error("{problem}: clarabel setup failed: {message}")]
    SolverSetup {
        /// Which program.
        problem: SdpProblem,
        /// Clarabel's message.
        message: String,
    },
    /// Clarabel stopped with a status other than Solved/AlmostSolved.
    #[error(
        "{problem}: clarabel stopped with status {status:?} after {iterations} iterations \
         (primal residual {r_prim:.3e}, dual residual {r_dual:.3e})"
    )]
    Solver {
        /// Which program.
        problem: SdpProblem,
        /// Clarabel's status (e.g. `PrimalInfeasible`, `MaxIterations`, `NumericalError`).
        status: SolverStatus,
        /// Iterations run.
        iterations: u32,
        /// Primal residual at exit.
        r_prim: f64,
        /// Dual residual at exit.
        r_dual: f64,
    },
    /// `P` is not symmetric.
    #[error("P is not symmetric (max |P − Pᵀ| = {0:.3e})")]
    PNotSymmetric(f64),
    /// `P` is not positive definite.
    #[error("P is not positive definite (smallest eigenvalue {min_eig:.6e})")]
    PNotPositiveDefinite {
        /// Smallest eigenvalue of the symmetric part.
        min_eig: f64,
    },
    /// `A_kᵀP + P A_k` is not negative definite.
    #[error(
        "component {component} is not stable with the shared P: \
         λ_max(A_kᵀP + P A_k) = {max_eig:.6e} ≥ 0"
    )]
    ComponentUnstable {
        /// Component index.
        component: usize,
        /// Largest eigenvalue of `A_kᵀP + P A_k`.
        max_eig: f64,
    },
    /// The solver's `A_k` are stable but miss the requested margin by more than half.
    #[error(
        "component {component} misses the stability margin: λ_max(A_kᵀP + P A_k) = {max_eig:.6e} \
         > −δ/2 = {required:.6e} (solver status {status:?})"
    )]
    MarginNotMet {
        /// Component index.
        component: usize,
        /// Largest eigenvalue of `A_kᵀP + P A_k`.
        max_eig: f64,
        /// `−δ/2`.
        required: f64,
        /// The status of the solve that produced it.
        status: SolverStatus,
    },
    /// `f(x*) ≠ 0` (cannot happen for a valid model; checked anyway).
    #[error("f(x*) = {0:?} is not zero")]
    NonZeroAtAttractor(Vec<f64>),
    /// A model without components.
    #[error("the model has no components")]
    NoComponents,
}

/// Precomputed, allocation-free evaluation of a [`BaseDsFit`] (Cholesky factors of the
/// covariances, flat `A_k`). Build once with [`BaseDsFit::evaluator`], call often.
#[derive(Debug, Clone)]
pub struct Evaluator {
    dim: usize,
    linear: bool,
    dens: gmm::LogDensity,
    /// Row-major `A_k`, `k·dim²` entries.
    a: Vec<f64>,
}

impl Evaluator {
    /// State dimension N.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Number of components K.
    pub fn k(&self) -> usize {
        self.a.len() / (self.dim * self.dim)
    }

    /// Writes `γ_k(x)` into `out` (length K). Finite and summing to 1 for every finite `x`
    /// (log-sum-exp); `[1.0]` for a linear model; NaN for a non-finite `x`.
    ///
    /// # Panics
    /// If `x.len() != N` or `out.len() != K`.
    pub fn posteriors_into(&self, x: &[f64], out: &mut [f64]) {
        assert_eq!(x.len(), self.dim, "x has the wrong dimension");
        assert_eq!(out.len(), self.k(), "out has the wrong length");
        if self.linear {
            out[0] = if x.iter().all(|v| v.is_finite()) { 1.0 } else { f64::NAN };
            return;
        }
        let mut diff = [0.0; MAX_DIM];
        self.dens.posteriors(x, out, &mut diff[..self.dim]);
    }

    /// Writes `f(x) = Σ_k γ_k(x) A_k (x − x*)` into `out` (length N). Exactly 0 at `x = x*`.
    ///
    /// # Panics
    /// If `x`, `attractor` or `out` do not have length N.
    pub fn velocity_into(&self, x: &[f64], attractor: &[f64], out: &mut [f64]) {
        let d = self.dim;
        assert_eq!(attractor.len(), d, "attractor has the wrong dimension");
        assert_eq!(out.len(), d, "out has the wrong dimension");
        let k = self.k();
        let mut stack = [0.0; 32];
        let mut heap = Vec::new();
        let gam: &mut [f64] = if k <= stack.len() {
            &mut stack[..k]
        } else {
            heap.resize(k, 0.0);
            &mut heap
        };
        self.posteriors_into(x, gam);
        let mut e = [0.0; MAX_DIM];
        for i in 0..d {
            e[i] = x[i] - attractor[i];
        }
        out.iter_mut().for_each(|o| *o = 0.0);
        for (kk, &g) in gam.iter().enumerate() {
            let a = &self.a[kk * d * d..(kk + 1) * d * d];
            for r in 0..d {
                let mut s = 0.0;
                for c in 0..d {
                    s += a[r * d + c] * e[c];
                }
                out[r] += g * s;
            }
        }
    }
}

impl BaseDsFit {
    /// State dimension N.
    pub fn dim(&self) -> usize {
        self.p.nrows()
    }

    /// Builds the fast evaluator. Fails if the model is malformed (no components, inconsistent
    /// dimensions, a covariance that is not positive definite, a non-positive prior).
    pub fn evaluator(&self) -> Result<Evaluator, BaseDsError> {
        let dim = self.dim();
        if !(1..=MAX_DIM).contains(&dim) {
            return Err(BaseDsError::UnsupportedDimension(dim));
        }
        if self.components.is_empty() {
            return Err(BaseDsError::NoComponents);
        }
        let mut a = Vec::with_capacity(self.components.len() * dim * dim);
        for c in &self.components {
            if c.a.nrows() != dim || c.a.ncols() != dim {
                return Err(BaseDsError::DimensionMismatch { what: "component A", expected: dim, got: c.a.nrows() });
            }
            for r in 0..dim {
                for j in 0..dim {
                    a.push(c.a[(r, j)]);
                }
            }
        }
        let linear = self.kind == BaseDsKind::Linear;
        if linear && self.components.len() != 1 {
            return Err(BaseDsError::InvalidOption {
                name: "kind",
                reason: format!("a linear model has exactly one component, not {}", self.components.len()),
            });
        }
        let dens = gmm::LogDensity::new(dim, self.components.iter().map(|c| (c.prior, c.mean.clone(), c.cov.clone())))?;
        Ok(Evaluator { dim, linear, dens, a })
    }

    /// `f(x)` for attractor `x*`. Convenience (rebuilds the [`Evaluator`] on every call); returns
    /// NaNs if the model is malformed.
    ///
    /// # Panics
    /// If `x` or `attractor` do not have length N.
    pub fn velocity(&self, x: &[f64], attractor: &[f64]) -> Vec<f64> {
        let mut out = vec![f64::NAN; self.dim()];
        if let Ok(ev) = self.evaluator() {
            assert_eq!(x.len(), ev.dim, "x has the wrong dimension");
            ev.velocity_into(x, attractor, &mut out);
        }
        out
    }

    /// The mixing weights `γ_k(x)` (length K; sum 1; `[1.0]` for a linear model). NaNs if the
    /// model is malformed or `x` is not finite.
    ///
    /// # Panics
    /// If `x` does not have length N.
    pub fn posteriors(&self, x: &[f64]) -> Vec<f64> {
        let mut out = vec![f64::NAN; self.components.len()];
        if let Ok(ev) = self.evaluator() {
            ev.posteriors_into(x, &mut out);
        }
        out
    }

    /// Verifies `P = Pᵀ ≻ 0` and `A_kᵀP + P A_k ≺ 0` for every k, by Cholesky factorisation of
    /// `P` and of `−(A_kᵀP + P A_k)`; the eigenvalues go into the report.
    pub fn check_stability(&self) -> Result<StabilityReport, BaseDsError> {
        let dim = self.dim();
        if self.p.ncols() != dim {
            return Err(BaseDsError::DimensionMismatch { what: "P", expected: dim, got: self.p.ncols() });
        }
        if self.components.is_empty() {
            return Err(BaseDsError::NoComponents);
        }
        if self.p.iter().any(|v| !v.is_finite()) {
            return Err(BaseDsError::NonFinite("P"));
        }
        let asym = (&self.p - self.p.transpose()).amax();
        if asym > 1e-12 * self.p.amax().max(f64::MIN_POSITIVE) {
            return Err(BaseDsError::PNotSymmetric(asym));
        }
        let p = (&self.p + self.p.transpose()) * 0.5;
        let peig = SymmetricEigen::new(p.clone()).eigenvalues;
        let p_min_eig = peig.min();
        let p_max_eig = peig.max();
        if Cholesky::new(p.clone()).is_none() || p_min_eig <= 0.0 {
            return Err(BaseDsError::PNotPositiveDefinite { min_eig: p_min_eig });
        }
        let mut component_max_eig = Vec::with_capacity(self.components.len());
        for (k, c) in self.components.iter().enumerate() {
            if c.a.nrows() != dim || c.a.ncols() != dim {
                return Err(BaseDsError::DimensionMismatch { what: "component A", expected: dim, got: c.a.nrows() });
            }
            if c.a.iter().any(|v| !v.is_finite()) {
                return Err(BaseDsError::NonFinite("component A"));
            }
            let m = c.a.transpose() * &p + &p * &c.a;
            let m = (&m + m.transpose()) * 0.5;
            let max_eig = SymmetricEigen::new(m.clone()).eigenvalues.max();
            if Cholesky::new(-m).is_none() || max_eig >= 0.0 {
                return Err(BaseDsError::ComponentUnstable { component: k, max_eig });
            }
            component_max_eig.push(max_eig);
        }
        let worst = component_max_eig.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        Ok(StabilityReport { p_min_eig, p_max_eig, component_max_eig, decay_rate: -worst / p_max_eig })
    }
}

/// Mean relative velocity error `e_m = mean_i ‖ẋᵢ − f(xᵢ)‖ / ‖ẋᵢ‖ × 100 %` over the samples with
/// `ẋᵢ ≠ 0` (NaN if there are none).
///
/// # Panics
/// If the lengths do not match or the model is malformed.
pub fn velocity_error_percent<X: AsRef<[f64]>, V: AsRef<[f64]>>(
    fit: &BaseDsFit,
    x: &[X],
    xdot: &[V],
    attractor: &[f64],
) -> f64 {
    assert_eq!(x.len(), xdot.len(), "x and xdot lengths differ");
    let ev = fit.evaluator().expect("malformed model");
    let mut f = vec![0.0; ev.dim()];
    let (mut sum, mut count) = (0.0, 0usize);
    for (xi, vi) in x.iter().zip(xdot) {
        let (xi, vi) = (xi.as_ref(), vi.as_ref());
        let nv = vi.iter().map(|v| v * v).sum::<f64>().sqrt();
        if nv == 0.0 {
            continue;
        }
        ev.velocity_into(xi, attractor, &mut f);
        let err = f.iter().zip(vi).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
        sum += err / nv;
        count += 1;
    }
    100.0 * sum / count as f64
}

/// Validated, flattened training data.
struct Data {
    dim: usize,
    n: usize,
    x: Vec<f64>,
    /// `x − x*`
    e: Vec<f64>,
    v: Vec<f64>,
    length: f64,
    speed: f64,
}

fn prepare<X: AsRef<[f64]>, V: AsRef<[f64]>>(x: &[X], xdot: &[V], attractor: &[f64]) -> Result<Data, BaseDsError> {
    if x.is_empty() {
        return Err(BaseDsError::Empty);
    }
    if x.len() != xdot.len() {
        return Err(BaseDsError::LengthMismatch { positions: x.len(), velocities: xdot.len() });
    }
    let dim = attractor.len();
    if !(1..=MAX_DIM).contains(&dim) {
        return Err(BaseDsError::UnsupportedDimension(dim));
    }
    if attractor.iter().any(|v| !v.is_finite()) {
        return Err(BaseDsError::NonFinite("attractor"));
    }
    let n = x.len();
    let mut xf = Vec::with_capacity(n * dim);
    let mut vf = Vec::with_capacity(n * dim);
    for (xi, vi) in x.iter().zip(xdot) {
        let (xi, vi) = (xi.as_ref(), vi.as_ref());
        if xi.len() != dim {
            return Err(BaseDsError::DimensionMismatch { what: "position", expected: dim, got: xi.len() });
        }
        if vi.len() != dim {
            return Err(BaseDsError::DimensionMismatch { what: "velocity", expected: dim, got: vi.len() });
        }
        xf.extend_from_slice(xi);
        vf.extend_from_slice(vi);
    }
    if xf.iter().any(|v| !v.is_finite()) {
        return Err(BaseDsError::NonFinite("positions"));
    }
    if vf.iter().any(|v| !v.is_finite()) {
        return Err(BaseDsError::NonFinite("velocities"));
    }
    let e: Vec<f64> = xf.chunks_exact(dim).flat_map(|r| r.iter().zip(attractor).map(|(a, b)| a - b)).collect();
    let length = (e.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
    let speed = (vf.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
    if !(length.is_finite() && length > 0.0) {
        return Err(BaseDsError::Degenerate("all positions coincide with the attractor"));
    }
    if !(speed.is_finite() && speed > 0.0) {
        return Err(BaseDsError::Degenerate("all velocities are zero"));
    }
    Ok(Data { dim, n, x: xf, e, v: vf, length, speed })
}

fn check_options(opts: &BaseDsOptions) -> Result<(), BaseDsError> {
    let bad = |name, reason: &str| Err(BaseDsError::InvalidOption { name, reason: reason.to_owned() });
    match opts.delta {
        Margin::Relative(r) | Margin::Absolute(r) if !(r > 0.0 && r.is_finite()) => {
            return bad("delta", "must be positive and finite")
        }
        _ => {}
    }
    if let PEstimate::Lyapunov { margin, min_eig } = opts.p_estimate {
        if !(margin >= 0.0 && margin.is_finite()) {
            return bad("p_estimate.margin", "must be ≥ 0 and finite");
        }
        if !(min_eig > 0.0 && min_eig < 1.0) {
            return bad("p_estimate.min_eig", "must be in (0, 1)");
        }
    }
    if !(opts.cov_reg > 0.0 && opts.cov_reg.is_finite()) {
        return bad("cov_reg", "must be positive and finite");
    }
    if !(opts.ridge >= 0.0 && opts.ridge.is_finite()) {
        return bad("ridge", "must be ≥ 0 and finite");
    }
    if opts.em_tol.is_nan() || opts.em_tol < 0.0 {
        return bad("em_tol", "must be ≥ 0");
    }
    if opts.em_max_iter == 0 {
        return bad("em_max_iter", "must be ≥ 1");
    }
    if opts.solver_time_limit.is_nan() || opts.solver_time_limit <= 0.0 {
        return bad("solver_time_limit", "must be positive");
    }
    Ok(())
}

/// Normalised symmetric `P` (`λ_max = 1`), or an error if it is not positive definite.
fn normalise_p(p: &DMatrix<f64>) -> Result<DMatrix<f64>, BaseDsError> {
    let p = (p + p.transpose()) * 0.5;
    if p.iter().any(|v| !v.is_finite()) {
        return Err(BaseDsError::NonFinite("P"));
    }
    let eig = SymmetricEigen::new(p.clone()).eigenvalues;
    let (lo, hi) = (eig.min(), eig.max());
    if lo.is_nan() || lo <= 0.0 || Cholesky::new(p.clone()).is_none() {
        return Err(BaseDsError::PNotPositiveDefinite { min_eig: lo });
    }
    Ok(p / hi)
}

fn estimate_p(d: &Data, opts: &BaseDsOptions) -> Result<(DMatrix<f64>, Option<SolveInfo>), BaseDsError> {
    match &opts.p_estimate {
        PEstimate::Identity => Ok((DMatrix::identity(d.dim, d.dim), None)),
        PEstimate::Given(p) => {
            if p.nrows() != d.dim || p.ncols() != d.dim {
                return Err(BaseDsError::DimensionMismatch { what: "given P", expected: d.dim, got: p.nrows() });
            }
            Ok((normalise_p(p)?, None))
        }
        PEstimate::Lyapunov { margin, min_eig } => {
            let dim = d.dim;
            let mut ue = Vec::with_capacity(d.e.len());
            let mut uv = Vec::with_capacity(d.v.len());
            for i in 0..d.n {
                let e = &d.e[i * dim..(i + 1) * dim];
                let v = &d.v[i * dim..(i + 1) * dim];
                let ne = e.iter().map(|x| x * x).sum::<f64>().sqrt();
                let nv = v.iter().map(|x| x * x).sum::<f64>().sqrt();
                if ne > 1e-9 * d.length && nv > 1e-9 * d.speed {
                    ue.extend(e.iter().map(|x| x / ne));
                    uv.extend(v.iter().map(|x| x / nv));
                }
            }
            if ue.is_empty() {
                return Ok((DMatrix::identity(dim, dim), None));
            }
            let (p, info) = sdp::fit_lyapunov(dim, &ue, &uv, *margin, *min_eig, opts.solver_time_limit)?;
            Ok((normalise_p(&p)?, Some(info)))
        }
    }
}

/// Shared back end: `P`, the `A_k` SDP, verification.
fn fit_dynamics(
    d: &Data,
    attractor: &[f64],
    comps: Vec<gmm::Gaussian>,
    kind: BaseDsKind,
    mut info: FitInfo,
    opts: &BaseDsOptions,
) -> Result<BaseDsFit, BaseDsError> {
    let dim = d.dim;
    let k = comps.len();
    // posteriors at the data
    let gamma = if kind == BaseDsKind::Linear {
        vec![1.0; d.n]
    } else {
        let dens = gmm::LogDensity::new(dim, comps.iter().map(|g| (g.prior, g.mean.clone(), g.cov.clone())))?;
        let mut gamma = vec![0.0; d.n * k];
        let mut diff = vec![0.0; dim];
        for i in 0..d.n {
            dens.posteriors(&d.x[i * dim..(i + 1) * dim], &mut gamma[i * k..(i + 1) * k], &mut diff);
        }
        if gamma.iter().any(|g| !g.is_finite()) {
            return Err(BaseDsError::NonFinite("posteriors"));
        }
        gamma
    };

    let (p, lyap) = estimate_p(d, opts)?;
    info.lyapunov_solve = lyap;

    let delta = match opts.delta {
        Margin::Relative(r) => r * d.speed / d.length,
        Margin::Absolute(a) => a,
    };
    let delta_scaled = delta * d.length / d.speed;
    let es: Vec<f64> = d.e.iter().map(|v| v / d.length).collect();
    let vs: Vec<f64> = d.v.iter().map(|v| v / d.speed).collect();
    let (mats, a_info, _obj) =
        sdp::fit_a(dim, &es, &vs, &gamma, k, &p, delta_scaled, opts.ridge, opts.solver_time_limit)?;
    let to_rate = d.speed / d.length;
    let components = comps
        .into_iter()
        .zip(mats)
        .map(|(g, a)| Component { prior: g.prior, mean: g.mean, cov: g.cov, a: a * to_rate })
        .collect();
    info.delta = delta;
    info.length_scale = d.length;
    info.speed_scale = d.speed;
    info.a_solve = Some(a_info);
    let mut fit = BaseDsFit { kind, p, components, attractor: DVector::from_column_slice(attractor), info };
    // training error evaluated on the model itself (not from the solver's objective, whose
    // constant cancels to the solver's tolerance)
    let ev = fit.evaluator()?;
    let mut f = vec![0.0; dim];
    let mut sse = 0.0;
    for i in 0..d.n {
        ev.velocity_into(&d.x[i * dim..(i + 1) * dim], attractor, &mut f);
        sse += f.iter().zip(&d.v[i * dim..(i + 1) * dim]).map(|(a, b)| (a - b) * (a - b)).sum::<f64>();
    }
    fit.info.train_mse = sse / d.n as f64;

    let report = fit.check_stability()?;
    let required = -0.5 * delta;
    for (kk, &m) in report.component_max_eig.iter().enumerate() {
        if m > required {
            return Err(BaseDsError::MarginNotMet { component: kk, max_eig: m, required, status: a_info.status });
        }
    }
    let f0 = fit.velocity(attractor, attractor);
    if f0.iter().any(|v| *v != 0.0) {
        return Err(BaseDsError::NonZeroAtAttractor(f0));
    }
    Ok(fit)
}

/// Fits the stable linear DS `f(x) = A (x − x*)` (`AᵀP + PA ≼ −δI`) to samples `(xᵢ, ẋᵢ)`.
/// `opts.k` is ignored; the single component's Gaussian is the data's mean and (regularised)
/// covariance.
pub fn fit_linear<X: AsRef<[f64]>, V: AsRef<[f64]>>(
    x: &[X],
    xdot: &[V],
    attractor: &[f64],
    opts: &BaseDsOptions,
) -> Result<BaseDsFit, BaseDsError> {
    check_options(opts)?;
    let d = prepare(x, xdot, attractor)?;
    let (mean, mut cov) = gmm::data_cov(&d.x, d.dim);
    let reg = gmm::reg_scale(&d.x, d.dim, opts.cov_reg);
    for i in 0..d.dim {
        cov[(i, i)] += reg;
    }
    let comps = vec![gmm::Gaussian { prior: 1.0, mean, cov }];
    fit_dynamics(&d, attractor, comps, BaseDsKind::Linear, FitInfo::default(), opts)
}

/// Fits the stable LPV DS `f(x) = Σ_k γ_k(x) A_k (x − x*)` to samples `(xᵢ, ẋᵢ)` (module docs).
pub fn fit_lpv<X: AsRef<[f64]>, V: AsRef<[f64]>>(
    x: &[X],
    xdot: &[V],
    attractor: &[f64],
    opts: &BaseDsOptions,
) -> Result<BaseDsFit, BaseDsError> {
    check_options(opts)?;
    let d = prepare(x, xdot, attractor)?;
    let distinct = gmm::distinct_points(&d.x, d.dim);
    let em = gmm::EmSettings {
        max_iter: opts.em_max_iter,
        tol: opts.em_tol,
        cov_reg: opts.cov_reg,
        restarts: opts.em_restarts,
        seed: opts.seed,
    };
    let mut info = FitInfo::default();
    let gmm_fit = match opts.k {
        KChoice::Fixed(k) => {
            if k == 0 {
                return Err(BaseDsError::InvalidOption { name: "k", reason: "K must be ≥ 1".to_owned() });
            }
            if k > distinct {
                return Err(BaseDsError::TooManyComponents { k, distinct });
            }
            let f = gmm::fit_gmm(&d.x, d.dim, k, &em)?;
            info.bic.push((f.comps.len(), f.bic, f.log_lik));
            f
        }
        KChoice::Bic { max } => {
            if max == 0 {
                return Err(BaseDsError::InvalidOption { name: "k", reason: "K_max must be ≥ 1".to_owned() });
            }
            let mut best: Option<gmm::GmmFit> = None;
            for k in 1..=max.min(distinct) {
                let f = gmm::fit_gmm(&d.x, d.dim, k, &em)?;
                info.bic.push((k, f.bic, f.log_lik));
                if best.as_ref().is_none_or(|b| f.bic < b.bic) {
                    best = Some(f);
                }
            }
            best.ok_or(BaseDsError::Empty)?
        }
    };
    let _ = gmm_fit.iterations;
    fit_dynamics(&d, attractor, gmm_fit.comps, BaseDsKind::Lpv, info, opts)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn svec_order_matches_clarabel() {
        // (0,0) (0,1) (1,1) (0,2) (1,2) (2,2)
        let order: Vec<(usize, usize)> = (0..3).flat_map(|c| (0..=c).map(move |r| (r, c))).collect();
        for (t, &(r, c)) in order.iter().enumerate() {
            assert_eq!(sdp::svec_index(r, c), t);
        }
    }

    #[test]
    fn splitmix_is_deterministic_and_uniformish() {
        let mut a = asvm_core::rng::SplitMix::new(7);
        let mut b = asvm_core::rng::SplitMix::new(7);
        let xs: Vec<f64> = (0..10_000).map(|_| a.uniform()).collect();
        assert!(xs.iter().zip((0..10_000).map(|_| b.uniform())).all(|(p, q)| *p == q));
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        assert!((mean - 0.5).abs() < 0.02, "mean {mean}");
        assert!(xs.iter().all(|x| (0.0..1.0).contains(x)));
    }

    #[test]
    fn posteriors_far_away_are_finite() {
        let fit = BaseDsFit {
            kind: BaseDsKind::Lpv,
            p: DMatrix::identity(2, 2),
            components: vec![
                Component {
                    prior: 0.5,
                    mean: DVector::from_vec(vec![0.0, 0.0]),
                    cov: DMatrix::identity(2, 2) * 1e-4,
                    a: -DMatrix::identity(2, 2),
                },
                Component {
                    prior: 0.5,
                    mean: DVector::from_vec(vec![1.0, 0.0]),
                    cov: DMatrix::identity(2, 2) * 1e-4,
                    a: -DMatrix::identity(2, 2) * 2.0,
                },
            ],
            attractor: DVector::zeros(2),
            info: FitInfo::default(),
        };
        for x in [[1e6, 3e5], [-1e8, 0.0], [0.5, 1e3]] {
            let g = fit.posteriors(&x);
            assert!(g.iter().all(|v| v.is_finite()), "{g:?}");
            assert!((g.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
        // far to the right: the component at (1, 0) wins
        let g = fit.posteriors(&[1e6, 0.0]);
        assert!(g[1] > 0.999_999, "{g:?}");
        assert!(fit.posteriors(&[f64::NAN, 0.0])[0].is_nan());
    }

    #[test]
    fn lyapunov_step_returns_identity_for_radial_data() {
        // ẋ = −e: P = I is optimal with zero hinge loss and the tie-break picks exactly I
        let mut ue = Vec::new();
        for i in 0..50 {
            let t = i as f64 * 0.3;
            ue.extend([t.cos(), t.sin()]);
        }
        let uv: Vec<f64> = ue.iter().map(|v| -v).collect();
        let (p, info) = sdp::fit_lyapunov(2, &ue, &uv, 0.1, 0.05, 10.0).unwrap();
        assert_eq!(info.status, SolverStatus::Solved);
        assert!((p - DMatrix::identity(2, 2)).amax() < 1e-6);
    }
}

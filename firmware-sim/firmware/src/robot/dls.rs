//! Weighted damped least squares with damping only near singularities.
//!
//! `q̇ = z + W⁻¹Jᵀ(JW⁻¹Jᵀ + λ²I)⁻¹(ẋ − J z)`, where `z` is an optional joint motion to project
//! into the task's null space (`z = 0` gives the plain DLS step), `W` is a diagonal joint weight
//! (a larger weight moves that joint less) and
//! `λ² = (1 − (σ_min/ε)²)·λ_max²` when `σ_min < ε`, else 0. `σ_min` is the smallest singular
//! value of the **unweighted** `J` (this is what the reference vectors report: for their first
//! case σ_min(J) = 0.41781 while σ_min(JW^-1/2) = 0.39100).
//!
//! The solve needs σ_min only where it is below ε. It first tries a Cholesky factorisation of
//! `JJᵀ − ε²I`: when that matrix is positive definite, σ_min > ε and λ = 0 without computing
//! σ_min. Only otherwise does it run the Jacobi eigenvalue sweeps of [`sigma_min`] on `JJᵀ`, at
//! most [`MAX_SWEEPS`] of them (or fewer, as the caller asks: [`solve_within`]). Where the cap
//! stops the sweeps first, σ_min is replaced by a guaranteed lower bound, so the damping is at
//! least what the true σ_min would give (more damped, never less), and the solution says so
//! ([`DlsSolution::sigma_capped`]).
//!
//! The products and the factorisations are written out for the 6×6 symmetric case (only one
//! triangle computed): this is the controller's inner loop on the target.

use nalgebra::{Matrix6, RealField, Vector6};

use super::eigen::symmetric_eigenvalues;
use super::fsqrt::sqrt;
use super::{IkError, Jacobian, JointVector, Twist, DOF};

/// Most Jacobi sweeps one σ_min computation runs. From a 6×6 Gram matrix the iteration converges
/// in at most 6 (f32) or 7 (f64) sweeps on every pose the tests and the worst-case search tried
/// (BENCHMARKS.md); the cap bounds the work on any other.
pub const MAX_SWEEPS: u8 = 8;

/// Settings of the DLS solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DlsParams<T> {
    /// Diagonal of the joint weight `W` (each finite and > 0).
    pub weights: JointVector<T>,
    /// Singularity threshold ε on σ_min(J) (> 0).
    pub eps: T,
    /// Largest damping λ_max (> 0), reached at σ_min = 0.
    pub lambda_max: T,
}

impl<T: RealField + Copy> DlsParams<T> {
    /// Checks that the weights, ε and λ_max are finite and > 0.
    pub fn validate(&self) -> Result<(), IkError> {
        let ok = |v: T| v.is_finite() && v > T::zero();
        if self.weights.as_slice().iter().all(|w| ok(*w)) && ok(self.eps) && ok(self.lambda_max) {
            Ok(())
        } else {
            Err(IkError::BadConfig)
        }
    }
}

/// A DLS step and the damping it used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DlsSolution<T> {
    /// Joint velocities.
    pub qdot: JointVector<T>,
    /// σ_min(J) where the solve had to compute it: `Some` whenever `JJᵀ − ε²I` is not
    /// numerically positive definite (σ_min below ε or within rounding of it); `None` when
    /// σ_min > ε is certain, and then `lambda2` is 0. A lower bound of σ_min when
    /// `sigma_capped`.
    pub sigma_min: Option<T>,
    /// The damping `λ²` used.
    pub lambda2: T,
    /// Jacobi sweeps run for σ_min (0 when the threshold test settled it).
    pub sweeps: u8,
    /// The sweeps hit their cap before converging: `sigma_min` is a guaranteed lower bound, not
    /// the value, and `lambda2` is at least the damping the true σ_min would give.
    pub sigma_capped: bool,
}

/// σ_min(J), or a lower bound of it, with the work it took.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SigmaMin<T> {
    /// σ_min when `converged`, else a guaranteed lower bound of it (≥ 0).
    pub value: T,
    /// Jacobi sweeps run.
    pub sweeps: u8,
    /// Whether the sweeps converged before the cap.
    pub converged: bool,
}

/// A symmetric 6×6 matrix as rows (both triangles filled unless said otherwise).
type Sym<T> = [[T; 6]; 6];

/// What a solve factors: `G = J̃J̃ᵀ` (for σ_min) and `A = J̃W⁻¹J̃ᵀ` (for the step), J̃ the
/// Jacobian without the held columns. A re-solve that holds one more joint takes its column
/// out of both ([`Grams::without`]: 42 multiply-adds) instead of forming them again (420).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Grams<T> {
    g: Sym<T>,
    a: Sym<T>,
    /// The columns taken out (bit k = column k).
    held: u16,
}

/// The diagonal of `W⁻¹`.
fn inverse_weights<T: RealField + Copy>(params: &DlsParams<T>) -> [T; DOF] {
    core::array::from_fn(|k| T::one() / params.weights[k])
}

fn column<T: RealField + Copy>(j: &Jacobian<T>, k: usize) -> [T; 6] {
    let c = j.column(k);
    [c[0], c[1], c[2], c[3], c[4], c[5]]
}

impl<T: RealField + Copy> Grams<T> {
    /// `G` and `A` of `J` without the columns in `held`; [`IkError::NonFiniteResult`] if either
    /// overflows (`J` must be finite).
    pub(crate) fn new(j: &Jacobian<T>, params: &DlsParams<T>, held: u16) -> Result<Self, IkError> {
        let inv_w = inverse_weights(params);
        let mut g = [[T::zero(); 6]; 6];
        let mut a = [[T::zero(); 6]; 6];
        for (k, w) in inv_w.iter().enumerate() {
            if held & (1 << k) != 0 {
                continue;
            }
            let c = column(j, k);
            for r in 0..6 {
                let cw = c[r] * *w;
                for s in r..6 {
                    g[r][s] += c[r] * c[s];
                    a[r][s] += cw * c[s];
                }
            }
        }
        let mut finite = true;
        for r in 0..6 {
            for s in r..6 {
                finite &= g[r][s].is_finite() && a[r][s].is_finite();
                g[s][r] = g[r][s];
                a[s][r] = a[r][s];
            }
        }
        if finite {
            Ok(Self { g, a, held })
        } else {
            Err(IkError::NonFiniteResult)
        }
    }

    /// The same with column `k` of `J` taken out too.
    pub(crate) fn without(&self, j: &Jacobian<T>, params: &DlsParams<T>, k: usize) -> Self {
        let mut out = *self;
        if k >= DOF || self.held & (1 << k) != 0 {
            return out;
        }
        let c = column(j, k);
        let w = T::one() / params.weights[k];
        for r in 0..6 {
            let cw = c[r] * w;
            for s in r..6 {
                out.g[r][s] -= c[r] * c[s];
                out.a[r][s] -= cw * c[s];
                out.g[s][r] = out.g[r][s];
                out.a[s][r] = out.a[r][s];
            }
        }
        out.held |= 1 << k;
        out
    }
}

/// Overwrites the lower triangle of the symmetric `a` (which it reads) with its Cholesky factor
/// `L` (`LLᵀ = a`); `false` where a pivot is not positive and finite (`a` not numerically
/// positive definite, or NaN), and then `a` is partly overwritten.
fn cholesky<T: RealField + Copy>(a: &mut Sym<T>) -> bool {
    for c in 0..6 {
        let mut d = a[c][c];
        for k in 0..c {
            d -= a[c][k] * a[c][k];
        }
        if !(d > T::zero() && d.is_finite()) {
            return false;
        }
        let lcc = sqrt(d);
        a[c][c] = lcc;
        let inv = T::one() / lcc;
        for r in (c + 1)..6 {
            let mut s = a[r][c];
            for k in 0..c {
                s -= a[r][k] * a[c][k];
            }
            a[r][c] = s * inv;
        }
    }
    true
}

/// `x` with `LLᵀx = b`, `L` the lower triangle of `l` (from [`cholesky`]).
fn cholesky_solve<T: RealField + Copy>(l: &Sym<T>, b: &Vector6<T>) -> Vector6<T> {
    let mut y = *b;
    for r in 0..6 {
        let mut s = y[r];
        for k in 0..r {
            s -= l[r][k] * y[k];
        }
        y[r] = s / l[r][r];
    }
    for r in (0..6).rev() {
        let mut s = y[r];
        for k in (r + 1)..6 {
            s -= l[k][r] * y[k];
        }
        y[r] = s / l[r][r];
    }
    y
}

/// Whether `g − eps²I` has a Cholesky factor.
fn exceeds<T: RealField + Copy>(g: &Sym<T>, eps: T) -> bool {
    let mut a = *g;
    for (i, row) in a.iter_mut().enumerate() {
        row[i] -= eps * eps;
    }
    cholesky(&mut a)
}

fn sigma_min_of_gram<T: RealField + Copy>(g: &Sym<T>, max_sweeps: u8) -> SigmaMin<T> {
    let e = symmetric_eigenvalues(g, max_sweeps);
    let min = e.min_lower_bound;
    let value = if min > T::zero() { sqrt(min) } else { T::zero() };
    SigmaMin { value, sweeps: e.sweeps, converged: e.converged }
}

/// Smallest singular value of `J`, as `√λ_min(JJᵀ)` (at most [`MAX_SWEEPS`] Jacobi sweeps; a
/// lower bound where they do not converge: [`sigma_min_bounded`] tells).
///
/// Returns [`IkError::NonFiniteInput`] for a non-finite `J` and [`IkError::NonFiniteResult`] if
/// `JJᵀ` overflows.
pub fn sigma_min<T: RealField + Copy>(j: &Jacobian<T>) -> Result<T, IkError> {
    Ok(sigma_min_bounded(j, MAX_SWEEPS)?.value)
}

/// [`sigma_min`] with at most `max_sweeps` sweeps, and how it went.
pub fn sigma_min_bounded<T: RealField + Copy>(j: &Jacobian<T>, max_sweeps: u8) -> Result<SigmaMin<T>, IkError> {
    if !all_finite(j.as_slice()) {
        return Err(IkError::NonFiniteInput);
    }
    let unit = DlsParams { weights: JointVector::repeat(T::one()), eps: T::one(), lambda_max: T::one() };
    Ok(sigma_min_of_gram(&Grams::new(j, &unit, 0)?.g, max_sweeps))
}

fn all_finite<T: RealField + Copy>(v: &[T]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Whether σ_min > `eps` is certain: `G − eps²I` (G = JJᵀ, of which the lower triangle is read)
/// has a Cholesky factor.
pub fn exceeds_threshold<T: RealField + Copy>(g: &Matrix6<T>, eps: T) -> bool {
    exceeds(&core::array::from_fn(|r| core::array::from_fn(|c| g[(r.max(c), r.min(c))])), eps)
}

/// `λ² = (1 − (σ_min/ε)²)·λ_max²` for `σ_min < ε`, else 0.
pub fn damping<T: RealField + Copy>(sigma_min: T, eps: T, lambda_max: T) -> T {
    if sigma_min < eps {
        let r = sigma_min / eps;
        (T::one() - r * r) * lambda_max * lambda_max
    } else {
        T::zero()
    }
}

/// The DLS step `q̇ = W⁻¹Jᵀ(JW⁻¹Jᵀ + λ²I)⁻¹ẋ`.
pub fn solve<T: RealField + Copy>(
    j: &Jacobian<T>,
    xdot: &Twist<T>,
    params: &DlsParams<T>,
) -> Result<DlsSolution<T>, IkError> {
    solve_with_null_space(j, xdot, &JointVector::zeros(), params)
}

/// The DLS step plus `z` projected into the null space of the task:
/// `q̇ = z + W⁻¹Jᵀ(JW⁻¹Jᵀ + λ²I)⁻¹(ẋ − J z)`, so that `J q̇ = ẋ` exactly when `λ = 0`.
pub fn solve_with_null_space<T: RealField + Copy>(
    j: &Jacobian<T>,
    xdot: &Twist<T>,
    z: &JointVector<T>,
    params: &DlsParams<T>,
) -> Result<DlsSolution<T>, IkError> {
    solve_holding(j, xdot, z, params, 0)
}

/// [`solve_with_null_space`] with the joints of the bit mask `held` (bit i = joint i) kept at
/// their `z_i`: their columns are removed from the task, whose remaining joints make up for the
/// held joints' motion, `q̇ = z + W⁻¹J̃ᵀ(J̃W⁻¹J̃ᵀ + λ²I)⁻¹(ẋ − J z)` with J̃ the Jacobian
/// without those columns (and σ_min, λ taken from J̃). `J q̇ = ẋ` still holds exactly when
/// `λ = 0`, as long as the free joints span the task.
pub fn solve_holding<T: RealField + Copy>(
    j: &Jacobian<T>,
    xdot: &Twist<T>,
    z: &JointVector<T>,
    params: &DlsParams<T>,
    held: u16,
) -> Result<DlsSolution<T>, IkError> {
    solve_within(j, xdot, z, params, held, MAX_SWEEPS)
}

/// [`solve_holding`] with at most `max_sweeps` Jacobi sweeps for σ_min (0: a σ_min below ε is
/// only bounded from below, by Gershgorin and Weyl on `J̃J̃ᵀ` itself).
pub fn solve_within<T: RealField + Copy>(
    j: &Jacobian<T>,
    xdot: &Twist<T>,
    z: &JointVector<T>,
    params: &DlsParams<T>,
    held: u16,
    max_sweeps: u8,
) -> Result<DlsSolution<T>, IkError> {
    params.validate()?;
    if !(all_finite(j.as_slice()) && all_finite(xdot.as_slice())) {
        return Err(IkError::NonFiniteInput);
    }
    solve_grams(&Grams::new(j, params, held)?, j, xdot, z, params, max_sweeps)
}

/// The solve from `grams` (of `j` without the held columns), for a `j` and `xdot` known to be
/// finite and `params` known to be valid (the IK checks them once per step).
pub(crate) fn solve_grams<T: RealField + Copy>(
    grams: &Grams<T>,
    j: &Jacobian<T>,
    xdot: &Twist<T>,
    z: &JointVector<T>,
    params: &DlsParams<T>,
    max_sweeps: u8,
) -> Result<DlsSolution<T>, IkError> {
    if !all_finite(z.as_slice()) {
        return Err(IkError::NonFiniteInput);
    }
    let (sigma_min, sweeps, sigma_capped) = if exceeds(&grams.g, params.eps) {
        (None, 0, false)
    } else {
        let s = sigma_min_of_gram(&grams.g, max_sweeps);
        (Some(s.value), s.sweeps, !s.converged)
    };
    let lambda2 = sigma_min.map_or(T::zero(), |s| damping(s, params.eps, params.lambda_max));

    let mut a = grams.a;
    for (i, row) in a.iter_mut().enumerate() {
        row[i] += lambda2;
    }
    if !cholesky(&mut a) {
        return Err(IkError::SolverFailed);
    }
    let y = cholesky_solve(&a, &(xdot - j * z));
    let mut qdot = *z;
    for k in 0..DOF {
        if grams.held & (1 << k) == 0 {
            let c = column(j, k);
            let mut s = T::zero();
            for r in 0..6 {
                s += c[r] * y[r];
            }
            qdot[k] += s / params.weights[k];
        }
    }

    if !all_finite(qdot.as_slice()) {
        return Err(IkError::NonFiniteResult);
    }
    Ok(DlsSolution { qdot, sigma_min, lambda2, sweeps, sigma_capped })
}

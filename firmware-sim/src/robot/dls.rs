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
//! `JJᵀ − ε²I` (about 500 instructions on a Cortex-M4F): when that matrix is positive definite,
//! σ_min > ε and λ = 0 without computing σ_min. Only otherwise does it run the Jacobi
//! eigenvalue sweep of [`sigma_min`] (about 19,000 instructions).

use nalgebra::linalg::Cholesky;
use nalgebra::{Matrix6, RealField, SMatrix};

use super::eigen::symmetric_eigenvalues;
use super::{IkError, Jacobian, JointVector, Twist, DOF};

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
        if self.weights.iter().all(|w| ok(*w)) && ok(self.eps) && ok(self.lambda_max) {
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
    /// σ_min > ε is certain, and then `lambda2` is 0.
    pub sigma_min: Option<T>,
    /// The damping `λ²` used.
    pub lambda2: T,
}

/// `JJᵀ`, or an error for a non-finite `J` ([`IkError::NonFiniteInput`]) or an overflow
/// ([`IkError::NonFiniteResult`]).
fn gram<T: RealField + Copy>(j: &Jacobian<T>) -> Result<Matrix6<T>, IkError> {
    if !j.iter().all(|v| v.is_finite()) {
        return Err(IkError::NonFiniteInput);
    }
    let g: Matrix6<T> = j * j.transpose();
    if !g.iter().all(|v| v.is_finite()) {
        return Err(IkError::NonFiniteResult);
    }
    Ok(g)
}

fn sigma_min_of_gram<T: RealField + Copy>(g: &Matrix6<T>) -> T {
    let eigenvalues = symmetric_eigenvalues(g);
    let min = eigenvalues.iter().fold(eigenvalues[0], |m, v| if *v < m { *v } else { m });
    if min > T::zero() {
        min.sqrt()
    } else {
        T::zero()
    }
}

/// Smallest singular value of `J`, as `√λ_min(JJᵀ)`.
///
/// Returns [`IkError::NonFiniteInput`] for a non-finite `J` and [`IkError::NonFiniteResult`] if
/// `JJᵀ` overflows.
pub fn sigma_min<T: RealField + Copy>(j: &Jacobian<T>) -> Result<T, IkError> {
    Ok(sigma_min_of_gram(&gram(j)?))
}

/// Whether σ_min > `eps` is certain: `G − eps²I` (G = JJᵀ) has a Cholesky factor.
pub fn exceeds_threshold<T: RealField + Copy>(g: &Matrix6<T>, eps: T) -> bool {
    let mut a = *g;
    for i in 0..6 {
        a[(i, i)] -= eps * eps;
    }
    Cholesky::new(a).is_some()
}

/// σ_min(J) where it may be below `eps` (`None` where σ_min > `eps` is certain), from
/// `G = JJᵀ`.
fn sigma_min_below<T: RealField + Copy>(g: &Matrix6<T>, eps: T) -> Option<T> {
    if exceeds_threshold(g, eps) {
        None
    } else {
        Some(sigma_min_of_gram(g))
    }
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
    params.validate()?;
    if !(xdot.iter().all(|v| v.is_finite()) && z.iter().all(|v| v.is_finite())) {
        return Err(IkError::NonFiniteInput);
    }
    let mut jt: SMatrix<T, 6, DOF> = *j; // J̃
    for (k, mut col) in jt.column_iter_mut().enumerate() {
        if held & (1 << k) != 0 {
            col.fill(T::zero());
        }
    }
    let sigma_min = sigma_min_below(&gram(&jt)?, params.eps);
    let lambda2 = sigma_min.map_or(T::zero(), |s| damping(s, params.eps, params.lambda_max));

    let mut jw: SMatrix<T, 6, DOF> = jt; // J̃ W⁻¹
    for (k, mut col) in jw.column_iter_mut().enumerate() {
        col /= params.weights[k];
    }
    let mut a: Matrix6<T> = jw * jt.transpose();
    for i in 0..6 {
        a[(i, i)] += lambda2;
    }
    let chol = Cholesky::new(a).ok_or(IkError::SolverFailed)?;
    let mut y = xdot - j * z;
    chol.solve_mut(&mut y);
    let qdot = z + jw.transpose() * y;

    if !qdot.iter().all(|v| v.is_finite()) {
        return Err(IkError::NonFiniteResult);
    }
    Ok(DlsSolution { qdot, sigma_min, lambda2 })
}

//! Eigenvalues of a small symmetric matrix by cyclic Jacobi rotations.
//!
//! Used instead of nalgebra's `SymmetricEigen` because it has no panic paths at all (nalgebra's
//! keeps an `unwrap` and an index check the compiler cannot remove) and because Jacobi finds the
//! small eigenvalues of a positive semi-definite matrix to high relative accuracy, which is the one
//! that matters for the singularity measure.

use nalgebra::{RealField, SMatrix, SVector};

/// Sweeps after which the iteration stops even if not converged (it converges quadratically; a
/// 6×6 needs about 6–8).
const MAX_SWEEPS: usize = 30;

/// Eigenvalues of the symmetric `a` (only the upper triangle is read), in no particular order.
pub(crate) fn symmetric_eigenvalues<T: RealField + Copy, const N: usize>(a: &SMatrix<T, N, N>) -> SVector<T, N> {
    let mut m = *a;
    for i in 0..N {
        for j in 0..i {
            m[(i, j)] = m[(j, i)];
        }
    }
    let eps = T::default_epsilon();
    for _ in 0..MAX_SWEEPS {
        let (mut off, mut diag) = (T::zero(), T::zero());
        for i in 0..N {
            diag += m[(i, i)] * m[(i, i)];
            for j in (i + 1)..N {
                off += m[(i, j)] * m[(i, j)];
            }
        }
        if off <= eps * eps * diag || off == T::zero() {
            break;
        }
        for p in 0..N {
            for q in (p + 1)..N {
                rotate(&mut m, p, q);
            }
        }
    }
    SVector::from_fn(|i, _| m[(i, i)])
}

/// One Jacobi rotation in the (p, q) plane that zeroes `m[(p, q)]`.
fn rotate<T: RealField + Copy, const N: usize>(m: &mut SMatrix<T, N, N>, p: usize, q: usize) {
    let apq = m[(p, q)];
    if apq == T::zero() {
        return;
    }
    let two = T::one() + T::one();
    let theta = (m[(q, q)] - m[(p, p)]) / (two * apq);
    // The smaller root of t² + 2θt − 1 = 0; for huge θ this underflows harmlessly to 0.
    let t = {
        let r = T::one() / (theta.abs() + (theta * theta + T::one()).sqrt());
        if theta < T::zero() {
            -r
        } else {
            r
        }
    };
    let c = T::one() / (t * t + T::one()).sqrt();
    let s = t * c;
    for k in 0..N {
        let (mkp, mkq) = (m[(k, p)], m[(k, q)]);
        m[(k, p)] = c * mkp - s * mkq;
        m[(k, q)] = s * mkp + c * mkq;
    }
    for k in 0..N {
        let (mpk, mqk) = (m[(p, k)], m[(q, k)]);
        m[(p, k)] = c * mpk - s * mqk;
        m[(q, k)] = s * mpk + c * mqk;
    }
}

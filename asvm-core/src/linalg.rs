//! Small dense linear algebra on `[[T; N]; N]` for the model checks: Cholesky factorisation as a
//! test of positive definiteness.

use crate::scalar::Scalar;

/// The lower Cholesky factor of the symmetric matrix `a` (only its lower triangle is read), or
/// `None` if a pivot is not above `min_pivot` (the matrix is not positive definite with that
/// margin) or not finite.
pub fn cholesky<T: Scalar, const N: usize>(a: &[[T; N]; N], min_pivot: T) -> Option<[[T; N]; N]> {
    let mut l = [[T::ZERO; N]; N];
    for i in 0..N {
        for j in 0..=i {
            let mut s = a[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            if i == j {
                if !(s > min_pivot) || !s.is_finite() {
                    return None;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    Some(l)
}

/// The largest absolute entry.
pub fn max_abs<T: Scalar, const N: usize>(a: &[[T; N]; N]) -> T {
    let mut m = T::ZERO;
    for row in a {
        for v in row {
            m = m.max(v.abs());
        }
    }
    m
}

/// −(AᵀP + PA), the matrix that must be positive definite for V = xᵀPx to decrease along A.
pub fn lyapunov_margin<T: Scalar, const N: usize>(a: &[[T; N]; N], p: &[[T; N]; N]) -> [[T; N]; N] {
    let mut q = [[T::ZERO; N]; N];
    for i in 0..N {
        for j in 0..N {
            let mut s = T::ZERO;
            for k in 0..N {
                s += a[k][i] * p[k][j] + p[i][k] * a[k][j];
            }
            q[i][j] = -s;
        }
    }
    q
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_known_answer() {
        let a = [[4.0, 2.0], [2.0, 3.0]];
        let l = cholesky(&a, 0.0).unwrap();
        assert_eq!(l[0][0], 2.0);
        assert_eq!(l[1][0], 1.0);
        assert!((l[1][1] - 2f64.sqrt()).abs() < 1e-15);
        assert!(cholesky(&[[1.0, 2.0], [2.0, 1.0]], 0.0).is_none());
        assert!(cholesky(&[[f64::NAN, 0.0], [0.0, 1.0]], 0.0).is_none());
    }

    #[test]
    fn lyapunov_margin_of_minus_identity() {
        let a = [[-1.0, 0.0], [0.0, -2.0]];
        let p = [[1.0, 0.0], [0.0, 1.0]];
        assert_eq!(lyapunov_margin(&a, &p), [[2.0, 0.0], [0.0, 4.0]]);
    }
}

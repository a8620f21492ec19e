//! Eigenvalues of a small symmetric matrix by cyclic Jacobi rotations, with a cap on the sweeps.
//!
//! Used instead of nalgebra's `SymmetricEigen` because it has no panic paths at all (nalgebra's
//! keeps an `unwrap` and an index check the compiler cannot remove), because Jacobi finds the
//! small eigenvalues of a positive semi-definite matrix to high relative accuracy (the one that
//! matters for the singularity measure), and because its work is bounded: at most `max_sweeps`
//! sweeps of 15 rotations each (the matrices are 6×6).
//!
//! A rotation in the (p, q) plane is skipped when `|a_pq| ≤ tol·√(a_pp·a_qq)` (the relative
//! criterion of Demmel and Veselić, 1992, which keeps the small eigenvalues accurate); the
//! iteration has converged when a pass over the pairs finds none to rotate. Where the cap stops it first,
//! [`Eigenvalues::min_lower_bound`] still gives a guaranteed lower bound on the smallest
//! eigenvalue (Gershgorin's and Weyl's bounds around the diagonal), so a caller that needs
//! "σ_min at most this large" stays on the safe side.

use nalgebra::{RealField, SVector};

use super::fsqrt::sqrt;

/// The diagonal after the sweeps and how the iteration ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Eigenvalues<T, const N: usize> {
    /// The eigenvalues (in no particular order) when `converged`, else the diagonal so far.
    pub values: SVector<T, N>,
    /// A guaranteed lower bound on the smallest eigenvalue: the smallest value when
    /// `converged`, else the better of the Gershgorin and Weyl bounds of the last iterate.
    pub min_lower_bound: T,
    /// Sweeps that rotated (the pass that finds nothing left is not counted).
    pub sweeps: u8,
    /// Whether a sweep found nothing left to rotate before the cap.
    pub converged: bool,
}

/// Eigenvalues of the symmetric 6×6 `a` (only the upper triangle is read) by at most
/// `max_sweeps` Jacobi sweeps.
///
/// A sweep visits the 15 pairs in row order, written out (`sweep!`) so that every index is a
/// constant: the compiler keeps the matrix in registers instead of computing addresses, about a
/// third of the instructions of the loop on the Cortex-M4F.
pub(crate) fn symmetric_eigenvalues<T: RealField + Copy>(a: &[[T; 6]; 6], max_sweeps: u8) -> Eigenvalues<T, 6> {
    let mut m: [[T; 6]; 6] = core::array::from_fn(|i| core::array::from_fn(|j| a[i.min(j)][i.max(j)]));
    let tol = T::default_epsilon();
    let tol2 = tol * tol;
    let mut sweeps = 0u8;
    let mut converged = false;
    macro_rules! sweep {
        ($allowed:ident, $pending:ident; $(($p:literal, $q:literal))*) => {
            $(
                let apq = m[$p][$q];
                if apq * apq > tol2 * (m[$p][$p] * m[$q][$q]).abs() {
                    if $allowed {
                        rotate::<T, $p, $q>(&mut m);
                    }
                    $pending = true;
                }
            )*
        };
    }
    // A pass that finds nothing to rotate ends the iteration (converged) and is not counted: it
    // costs the 15 tests only. The pass after the last allowed sweep only tests.
    loop {
        let allowed = sweeps < max_sweeps;
        let mut pending = false;
        sweep!(allowed, pending; (0, 1) (0, 2) (0, 3) (0, 4) (0, 5) (1, 2) (1, 3) (1, 4) (1, 5) (2, 3) (2, 4) (2, 5)
            (3, 4) (3, 5) (4, 5));
        if !pending {
            converged = true;
            break;
        }
        if !allowed {
            break;
        }
        sweeps += 1;
    }
    for i in 0..6 {
        for j in 0..i {
            m[i][j] = m[j][i];
        }
    }
    let values = SVector::<T, 6>::from_fn(|i, _| m[i][i]);
    let min = values.iter().fold(values[0], |acc, v| if *v < acc { *v } else { acc });
    let min_lower_bound = if converged { min } else { lower_bound(&m, min) };
    Eigenvalues { values, min_lower_bound, sweeps, converged }
}

/// A lower bound on the smallest eigenvalue of the symmetric `m` with smallest diagonal entry
/// `min_diag`: Gershgorin (`min_i a_ii − Σ_{j≠i} |a_ij|`) or Weyl (`min_i a_ii − ‖offdiag‖_F`),
/// whichever is larger.
fn lower_bound<T: RealField + Copy, const N: usize>(m: &[[T; N]; N], min_diag: T) -> T {
    let mut gershgorin = min_diag;
    let mut off2 = T::zero();
    for (i, row) in m.iter().enumerate() {
        let mut radius = T::zero();
        for (j, v) in row.iter().enumerate() {
            if j != i {
                radius += v.abs();
                off2 += *v * *v;
            }
        }
        let g = row[i] - radius;
        if g < gershgorin {
            gershgorin = g;
        }
    }
    let weyl = min_diag - sqrt(off2);
    if weyl > gershgorin {
        weyl
    } else {
        gershgorin
    }
}

/// One Jacobi rotation in the (p, q) plane that zeroes `m[p][q]` (Rutishauser's form: the
/// diagonal moves by `∓t·a_pq`, the other entries of rows p and q by the rotation through
/// `τ = s/(1 + c)`), in the upper triangle of `m`.
#[inline(always)]
fn rotate<T: RealField + Copy, const P: usize, const Q: usize>(m: &mut [[T; 6]; 6]) {
    let (p, q) = (P, Q);
    let apq = m[p][q];
    let two = T::one() + T::one();
    let theta = (m[q][q] - m[p][p]) / (two * apq);
    // The smaller root of t² + 2θt − 1 = 0; for huge θ this underflows harmlessly to 0 (a_pq is
    // then negligible against the diagonal difference and is simply dropped).
    let t = {
        let r = T::one() / (theta.abs() + sqrt(theta * theta + T::one()));
        if theta < T::zero() {
            -r
        } else {
            r
        }
    };
    let c = T::one() / sqrt(t * t + T::one());
    let s = t * c;
    let tau = s / (T::one() + c);
    m[p][p] -= t * apq;
    m[q][q] += t * apq;
    m[p][q] = T::zero();
    // Only the upper triangle is kept up to date: (r, p) is stored at (min, max).
    for r in 0..6 {
        if r == p || r == q {
            continue;
        }
        let (rp, rq) = ((r.min(p), r.max(p)), (r.min(q), r.max(q)));
        let (g, h) = (m[rp.0][rp.1], m[rq.0][rq.1]);
        m[rp.0][rp.1] = g - s * (h + g * tau);
        m[rq.0][rq.1] = h + s * (g - h * tau);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix6;

    fn arr<T: RealField + Copy>(m: &Matrix6<T>) -> [[T; 6]; 6] {
        core::array::from_fn(|i| core::array::from_fn(|j| m[(i, j)]))
    }

    fn spd(seed: u64, smallest: f64) -> Matrix6<f64> {
        // Q diag(d) Qᵀ with a random orthogonal Q (from a QR of a random matrix).
        let mut s = seed;
        let r = Matrix6::from_fn(|_, _| (asvm_core::rng::splitmix64(&mut s) >> 11) as f64 / (1u64 << 53) as f64 - 0.5);
        let q = r.qr().q();
        let d = Matrix6::from_diagonal(&SVector::<f64, 6>::from_column_slice(&[smallest, 0.3, 1.0, 2.0, 3.0, 5.0]));
        q * d * q.transpose()
    }

    #[test]
    fn converges_to_the_eigenvalues_with_relative_accuracy() {
        for seed in 0..50 {
            for smallest in [1e-12, 1e-6, 1e-3, 0.1] {
                let e = symmetric_eigenvalues(&arr(&spd(seed, smallest)), 30);
                assert!(e.converged, "seed {seed}");
                let mut v: std::vec::Vec<f64> = e.values.iter().copied().collect();
                v.sort_by(f64::total_cmp);
                // The test matrix itself is rounded (about 1e-16 absolute).
                assert!((v[0] - smallest).abs() < 1e-14 + 1e-9 * smallest, "{} vs {smallest}", v[0]);
                assert!((v[5] - 5.0).abs() < 1e-12);
                assert_eq!(e.min_lower_bound, v[0]);
            }
        }
    }

    #[test]
    fn the_cap_stops_it_and_the_bound_stays_below() {
        for seed in 0..50 {
            let a = spd(seed, 1e-4);
            let exact = 1e-4;
            for cap in 0..4 {
                let e = symmetric_eigenvalues(&arr(&a), cap);
                assert!(e.sweeps <= cap);
                if !e.converged {
                    assert!(e.min_lower_bound <= exact + 1e-14, "cap {cap}: {} > {exact}", e.min_lower_bound);
                }
            }
            assert!(!symmetric_eigenvalues(&arr(&a), 1).converged);
            let full = symmetric_eigenvalues(&arr(&a), 30);
            assert!(full.converged && full.sweeps <= 7, "{} sweeps", full.sweeps);
            // Capped exactly at what it needs, it still knows it converged.
            assert!(symmetric_eigenvalues(&arr(&a), full.sweeps).converged);
        }
    }

    #[test]
    fn diagonal_and_zero_matrices_take_no_sweep() {
        let d = Matrix6::from_diagonal(&SVector::<f32, 6>::from_column_slice(&[3.0, 1.0, 0.0, 2.0, 5.0, 4.0]));
        let e = symmetric_eigenvalues(&arr(&d), 0);
        assert!(e.converged && e.sweeps == 0 && e.min_lower_bound == 0.0);
        let e = symmetric_eigenvalues(&[[0.0f32; 6]; 6], 30);
        assert!(e.converged && e.sweeps == 0 && e.min_lower_bound == 0.0);
    }
}

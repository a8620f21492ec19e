//! The QP's matrix against derivatives of the kernel taken numerically, a hand-solvable
//! problem, and positive semidefiniteness.

use asvm_train::fit::{check_fit, h_from_solution};
use asvm_train::problem::ClassProblem;
use asvm_train::qp::{solve_subset, Entries, QpSettings};

fn problem(ax: Vec<f64>, ay: Vec<f64>, bx: Vec<f64>, bv: Vec<f64>, att: Vec<f64>, lam: f64) -> ClassProblem {
    ClassProblem { class: 0, dim: att.len(), precision: lam, c_beta: 10.0, attractor: att, ax, ay, bx, bv }
}

fn k(lam: f64, a: &[f64], b: &[f64]) -> f64 {
    (-lam * a.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum::<f64>()).exp()
}

/// G_ij = y_i v̂_jᵀ ∂k(x_i, b)/∂b at b = x_j; H_jl = v̂_jᵀ ∂²k(a, b)/∂a∂bᵀ v̂_l; the γ blocks are
/// the same with the attractor as the second point and −e_c as the direction. Checked by central
/// differences (step 1e-4: error O(1e-8) against entries of order 1).
#[test]
fn q_entries_are_kernel_derivatives() {
    let lam = 1.7;
    let xa = [0.3, -0.2];
    let xb = [0.1, 0.4];
    let vb = [0.6, 0.8];
    let xl = [-0.2, 0.1];
    let vl = [0.0, -1.0];
    let att = vec![0.05, 0.15];
    let p = problem(xa.to_vec(), vec![-1.0], [xb, xl].concat(), [vb, vl].concat(), att.clone(), lam);
    let e = Entries::new(&p);
    let h = 1e-4;
    let dir = |f: &dyn Fn(&[f64]) -> f64, at: &[f64], v: &[f64]| {
        let plus: Vec<f64> = at.iter().zip(v).map(|(a, d)| a + h * d).collect();
        let minus: Vec<f64> = at.iter().zip(v).map(|(a, d)| a - h * d).collect();
        (f(&plus) - f(&minus)) / (2.0 * h)
    };
    // G_00
    let y = -1.0;
    let g = y * dir(&|b| k(lam, &xa, b), &xb, &vb);
    assert!((e.ab(0, 0) - g).abs() < 1e-7, "{} vs {g}", e.ab(0, 0));
    // H_01: mixed second derivative along v̂_0 in a and v̂_1 in b.
    let mixed = dir(&|a| dir(&|b| k(lam, a, b), &xl, &vl), &xb, &vb);
    assert!((e.bb(0, 1) - mixed).abs() < 1e-6, "{} vs {mixed}", e.bb(0, 1));
    // α–γ: a_iᵀc_c = −y_i ∂k(x_i, x*)/∂x*_c.
    for c in 0..2 {
        let ec: Vec<f64> = (0..2).map(|i| if i == c { 1.0 } else { 0.0 }).collect();
        let d = dir(&|b| k(lam, &xa, b), &att, &ec);
        assert!((e.ag(0, c) - (-(-1.0) * d)).abs() < 1e-7);
        // β–γ: b_jᵀc_c = −v̂_jᵀ ∂²k(x_j, x*)/∂a∂x*_c.
        let m = dir(&|a| dir(&|b| k(lam, a, b), &att, &ec), &xb, &vb);
        assert!((e.bg(0, c) + m).abs() < 1e-6, "{} vs {}", e.bg(0, c), -m);
    }
    assert_eq!(e.gg(0, 0), 2.0 * lam);
    assert_eq!(e.gg(0, 1), 0.0);
}

/// Q is a Gram matrix: positive semidefinite (smallest eigenvalue ≥ −1e-12·largest).
#[test]
fn q_is_positive_semidefinite() {
    let mut s = 1u64;
    let mut r = || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let (na, nb) = (30, 12);
    let ax: Vec<f64> = (0..2 * na).map(|_| r()).collect();
    let ay: Vec<f64> = (0..na).map(|i| if i % 3 == 0 { 1.0 } else { -1.0 }).collect();
    let bx: Vec<f64> = (0..2 * nb).map(|_| r()).collect();
    let bv: Vec<f64> = (0..nb)
        .flat_map(|_| {
            let a = r() * 3.14;
            [a.cos(), a.sin()]
        })
        .collect();
    let p = problem(ax, ay, bx, bv, vec![0.1, -0.1], 3.0);
    let e = Entries::new(&p);
    let n = na + nb + 2;
    let q = nalgebra::DMatrix::from_fn(n, n, |i, j| {
        let f = |i: usize, j: usize| -> f64 {
            match (i < na, j < na, i < na + nb, j < na + nb) {
                (true, true, _, _) => e.aa(i, j),
                (true, false, _, true) => e.ab(i, j - na),
                (false, true, true, _) => e.ab(j, i - na),
                (true, false, _, false) => e.ag(i, j - na - nb),
                (false, true, false, _) => e.ag(j, i - na - nb),
                (false, false, true, true) => e.bb(i - na, j - na),
                (false, false, true, false) => e.bg(i - na, j - na - nb),
                (false, false, false, true) => e.bg(j - na, i - na - nb),
                _ => e.gg(i - na - nb, j - na - nb),
            }
        };
        f(i, j)
    });
    assert!((&q - q.transpose()).abs().max() < 1e-14, "Q not symmetric");
    let eig = q.symmetric_eigenvalues();
    let (lo, hi) = (eig.min(), eig.max());
    assert!(lo >= -1e-12 * hi, "Q has eigenvalue {lo} (max {hi})");
}

/// Two points of opposite classes and the attractor far away: the dual is the hard-margin SVM
/// with α₁ = α₂ = 1/(1 − k₁₂), b = 0 by symmetry, and h(x₁) = 1, h(x₂) = −1.
#[test]
fn two_point_svm_known_answer() {
    let lam = 2.0;
    let (x1, x2) = ([0.5, 0.0], [-0.5, 0.0]);
    let p = problem([x1, x2].concat(), vec![1.0, -1.0], vec![], vec![], vec![0.0, 50.0], lam);
    let s = solve_subset(&p, &[0, 1], &[], "t", &QpSettings::default()).unwrap();
    let k12 = k(lam, &x1, &x2);
    let want = 1.0 / (1.0 - k12);
    assert!((s.alpha[0] - want).abs() < 1e-8 * want, "{} vs {want}", s.alpha[0]);
    assert!((s.alpha[1] - want).abs() < 1e-8 * want);
    assert!((s.objective - (-want)).abs() < 1e-8 * want, "objective {} vs {}", s.objective, -want);
    let h = h_from_solution(&p, &s, 1e-8);
    assert!(h.bias.abs() < 1e-9);
    assert!((h.value_grad(&x1).0 - 1.0).abs() < 1e-9);
    assert!((h.value_grad(&x2).0 + 1.0).abs() < 1e-9);
    let c = check_fit(&p, &h);
    assert!(c.worst_margin.abs() < 1e-9);
    assert!((c.w_norm2 - c.w_norm2_expected).abs() < 1e-9 * c.w_norm2);
}

//! The QP's matrix against derivatives of the kernel taken numerically, a hand-solvable
//! problem, and positive semidefiniteness.

use asvm_train::fit::{check_fit, h_from_solution};
use asvm_train::problem::ClassProblem;
use asvm_train::qp::{solve_subset, Entries, QpSettings};

fn problem(ax: Vec<f64>, ay: Vec<f64>, bx: Vec<f64>, bv: Vec<f64>, att: Vec<f64>, lam: f64) -> ClassProblem {
    let nb = bx.len() / att.len();
    ClassProblem {
        class: 0,
        dim: att.len(),
        precision: lam,
        c_beta: 10.0,
        attractor: att,
        ax,
        ay,
        bx,
        bv,
        bmargin: vec![0.0; nb],
        amargin: 1.0,
        hessian_margin: None,
    }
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
            let a = r() * 3.0;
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
    let c = check_fit(&p, &s, &h);
    assert!(c.worst_margin.abs() < 1e-9);
    assert!((c.w_norm2 - c.w_norm2_expected).abs() < 1e-9 * c.w_norm2);
}

/// The Hessian-constraint blocks: ⟨B_k, y_iφ_i⟩ = −c_k y_i ∂²k(x_i, x*)/∂x*_a∂x*_b,
/// ⟨B_k, ψ_j⟩ = −c_k v̂_jᵀ∇_x ∂²k(x, x*)/∂x*_a∂x*_b at x_j, ⟨B_k, B_l⟩ = c_k c_l ∂⁴k at
/// coincident points (c_k = 1 on the diagonal, √2 off it). Checked by central differences
/// (steps 1e-4 and 1e-3: errors of order 1e-6 against entries of order 1–10).
#[test]
fn hessian_constraint_entries_are_kernel_derivatives() {
    use asvm_train::qp::{entry, svec_pairs, Var};
    let lam = 1.3;
    let xa = [0.4, -0.25];
    let xb = [-0.1, 0.35];
    let vb = [0.28, 0.96];
    let att = vec![0.05, 0.1];
    let p = problem(xa.to_vec(), vec![-1.0], xb.to_vec(), vb.to_vec(), att.clone(), lam);
    let e = Entries::new(&p);
    let h = 1e-4;
    let unit = |c: usize| -> Vec<f64> { (0..2).map(|i| if i == c { 1.0 } else { 0.0 }).collect() };
    let d1 = |f: &dyn Fn(&[f64]) -> f64, at: &[f64], v: &[f64], h: f64| {
        let plus: Vec<f64> = at.iter().zip(v).map(|(a, d)| a + h * d).collect();
        let minus: Vec<f64> = at.iter().zip(v).map(|(a, d)| a - h * d).collect();
        (f(&plus) - f(&minus)) / (2.0 * h)
    };
    for (kk, (a, b)) in svec_pairs(2).into_iter().enumerate() {
        let c = if a == b { 1.0 } else { std::f64::consts::SQRT_2 };
        // ∂²k(x, s)/∂s_a∂s_b at s = x*.
        let g2 = |x: &[f64]| d1(&|s| d1(&|t| k(lam, x, t), s, &unit(b), h), &att, &unit(a), h);
        let want_a = -c * -1.0 * g2(&xa);
        assert!((entry(&e, Var::A(0), Var::Z(kk)) - want_a).abs() < 1e-5, "α–Z {kk}: {} vs {want_a}", e.az(0, kk));
        let want_b = -c * d1(&|x| g2(x), &xb, &vb, 1e-3);
        assert!((entry(&e, Var::Z(kk), Var::B(0)) - want_b).abs() < 1e-4, "β–Z {kk}: {} vs {want_b}", e.bz(0, kk));
        for c2 in 0..2 {
            assert_eq!(entry(&e, Var::G(c2), Var::Z(kk)), 0.0);
        }
    }
    // Z–Z: 4λ² c_k c_l (δ_ac δ_bd + δ_ad δ_bc + δ_ab δ_cd): the (0,0)–(0,0) entry is 12λ², the
    // (0,0)–(1,1) entry 4λ², the off-diagonal's own 2·4λ², and the rest 0.
    let l2 = 4.0 * lam * lam;
    assert!((e.zz(0, 0) - 3.0 * l2).abs() < 1e-12);
    assert!((e.zz(0, 2) - l2).abs() < 1e-12);
    assert!((e.zz(1, 1) - 2.0 * l2).abs() < 1e-12);
    assert_eq!(e.zz(0, 1), 0.0);
}

/// h with a curvature term: ∇h against central differences of h, the Hessian against central
/// differences of ∇h, and at x* the closed form −4λ²(2Z + tr Z·I) added to the rest.
#[test]
fn curvature_term_derivatives() {
    use asvm_train::hfun::HFunction;
    let lam = 2.0;
    let centres = vec![(vec![0.3, -0.1], 0.7, 0.4, vec![0.6, 0.8]), (vec![-0.2, 0.25], -0.5, 0.0, vec![0.0, 0.0])];
    let att = vec![0.05, 0.02];
    let plain = HFunction::new(lam, 0.1, centres.clone(), att.clone(), vec![0.2, -0.3]);
    let z = [0.8, 0.3, 0.3, 0.5];
    let h = plain.clone().with_curvature(&z);
    let step = 1e-5;
    for x in [[0.1, 0.1], [-0.3, 0.2], [0.05, 0.02], [0.6, -0.4]] {
        let (_, g) = h.value_grad(&x);
        let hs = h.hessian(&x);
        for i in 0..2 {
            let mut p = x.to_vec();
            let mut m = x.to_vec();
            p[i] += step;
            m[i] -= step;
            let fd = (h.value_grad(&p).0 - h.value_grad(&m).0) / (2.0 * step);
            assert!((g[i] - fd).abs() < 1e-7, "∂h/∂x{i} at {x:?}: {} vs {fd}", g[i]);
            let (gp, gm) = (h.value_grad(&p).1, h.value_grad(&m).1);
            for j in 0..2 {
                let fd2 = (gp[j] - gm[j]) / (2.0 * step);
                assert!((hs[j * 2 + i] - fd2).abs() < 1e-6, "H[{j}][{i}] at {x:?}: {} vs {fd2}", hs[j * 2 + i]);
            }
        }
    }
    let (h0, h1) = (plain.hessian(&att), h.hessian(&att));
    let tr = z[0] + z[3];
    for i in 0..2 {
        for j in 0..2 {
            let eye = if i == j { 1.0 } else { 0.0 };
            let want = -4.0 * lam * lam * (2.0 * z[i * 2 + j] + tr * eye);
            assert!((h1[i * 2 + j] - h0[i * 2 + j] - want).abs() < 1e-12);
        }
    }
    // The curvature term has no gradient at x*.
    assert!(h.value_grad(&att).1.iter().zip(plain.value_grad(&att).1).all(|(a, b)| (a - b).abs() < 1e-15));
}

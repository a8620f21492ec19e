//! The decomposition solver (`asvm_train::smo`) against clarabel's exact solve: the same optimum
//! (dual objective within 1e-6 relative, h within 1e-6 at the data) on the built-in sets, with
//! and without the Hessian constraint, with virtual constraints (β margins > 0), and its KKT
//! violations below its tolerance.

use std::path::Path;

use asvm_train::examples::{generate, ExampleKind, ExampleOptions};
use asvm_train::fit::{fit_class, ClassFitOptions, SolverKind};
use asvm_train::problem::{ClassProblem, TrainingSet};
use asvm_train::smo::{solve, SmoSettings};

fn problem(kind: ExampleKind, demos: usize, samples: usize, class: usize, sigma: f64, hm: Option<f64>) -> ClassProblem {
    let data = generate(kind, &ExampleOptions { demos, samples, ..ExampleOptions::default() });
    let set = TrainingSet::build(&data, &[], Path::new("example")).unwrap();
    set.class_problem(class, sigma, 10.0, hm.map(|r| r / (sigma * sigma)))
}

/// SMO alone (no polish) and the full clarabel solve, on one class problem.
fn compare(p: &ClassProblem, name: &str) {
    let exact =
        fit_class(p, name, &ClassFitOptions { solver: SolverKind::Full, ..Default::default() }, &|_| {}).unwrap();
    let tight = SmoSettings { tol: 1e-9, ..SmoSettings::default() };
    let out = solve(p, name, &tight, None, &|| Ok(()), &|_| {}).unwrap();
    assert!(out.converged, "{name}: SMO did not converge ({:?})", (out.alpha_violation, out.beta_violation));
    assert!(out.alpha_violation <= 1e-9 && out.beta_violation <= 1e-9);
    let rel = (out.sol.objective - exact.stats.objective).abs() / exact.stats.objective.abs();
    println!(
        "{name}: clarabel {:.12e}, SMO {:.12e} ({} iterations, {} columns, {:.3} s): relative difference {rel:.2e}",
        exact.stats.objective, out.sol.objective, out.iterations, out.columns, out.seconds
    );
    assert!(rel <= 1e-6, "{name}: objectives differ by {rel:e}");
    // The SMO fit (SMO, check, polish) gives the same h at every α candidate.
    let fit = fit_class(p, name, &ClassFitOptions { solver: SolverKind::Smo, ..Default::default() }, &|_| {}).unwrap();
    let rel2 = (fit.stats.objective - exact.stats.objective).abs() / exact.stats.objective.abs();
    assert!(rel2 <= 1e-6, "{name}: fit objectives differ by {rel2:e}");
    let mut worst = 0.0f64;
    for i in 0..p.n_alpha() {
        let x = p.a_pos(i);
        worst = worst.max((fit.h.value_grad(x).0 - exact.h.value_grad(x).0).abs());
    }
    println!("{name}: max |h_smo − h_clarabel| over the α candidates {worst:.2e}");
    assert!(worst <= 1e-6, "{name}: h differs by {worst:e}");
    assert!(
        fit.checks.worst_margin >= -1e-7 && fit.checks.lyapunov_violations_below_c == 0,
        "{name}: {:?}",
        fit.checks
    );
}

#[test]
fn same_optimum_as_clarabel_without_the_hessian_constraint() {
    for class in 0..4 {
        compare(&problem(ExampleKind::Curved2d, 3, 30, class, 0.3, None), &format!("curved-2d/{class}"));
    }
}

#[test]
fn same_optimum_as_clarabel_with_the_hessian_constraint() {
    for (kind, class) in [(ExampleKind::Curved2d, 0), (ExampleKind::Curved2d, 2), (ExampleKind::Curved3d, 1)] {
        for sigma in [0.3, 0.8] {
            compare(&problem(kind, 3, 30, class, sigma, Some(0.01)), &format!("{kind:?}/{class} σ={sigma}"));
        }
    }
}

/// A Hessian margin large enough that Z is active: the Z block moves and the optimum still
/// matches.
#[test]
fn active_hessian_constraint() {
    let p = problem(ExampleKind::Curved2d, 3, 30, 1, 0.5, Some(0.5));
    let exact =
        fit_class(&p, "z", &ClassFitOptions { solver: SolverKind::Full, ..Default::default() }, &|_| {}).unwrap();
    assert!(exact.h.curvature.iter().any(|z| z.abs() > 1e-6), "the constraint is not active: pick a larger margin");
    compare(&p, "active Z");
}

/// Virtual constraints (β margins μ > 0) enter the linear term.
#[test]
fn beta_margins() {
    let mut p = problem(ExampleKind::Straight2d, 3, 30, 0, 0.4, Some(0.01));
    for (j, m) in p.bmargin.iter_mut().enumerate() {
        if j % 7 == 0 {
            *m = 0.5;
        }
    }
    compare(&p, "β margins");
}

/// Classes that cannot be separated (the same point in two classes) give the typed unbounded-dual
/// error, not an endless loop.
#[test]
fn overlapping_classes_are_reported() {
    let mut p = problem(ExampleKind::Curved2d, 2, 20, 0, 0.3, None);
    let own = (0..p.n_alpha()).find(|&i| p.ay[i] > 0.0).unwrap();
    let other = (0..p.n_alpha()).find(|&i| p.ay[i] < 0.0).unwrap();
    let x = p.a_pos(own).to_vec();
    p.ax[other * p.dim..(other + 1) * p.dim].copy_from_slice(&x);
    let e = solve(&p, "overlap", &SmoSettings::default(), None, &|| Ok(()), &|_| {}).unwrap_err();
    assert!(e.to_string().contains("unbounded"), "{e}");
}

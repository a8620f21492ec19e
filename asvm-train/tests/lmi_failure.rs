//! When a solve with the Hessian constraint fails numerically, the error names the constraint and
//! what to change (the trainer solves once more without it to tell).
//!
//! The case: the built-in straight-2d set (3 demonstrations of 30 samples per class) with every
//! velocity reversed, so that the demonstrations' Lyapunov constraints ask h to fall towards x*
//! while the Hessian constraint asks for a strict maximum there. At σ = 0.5 clarabel alone (no
//! reduced-accuracy subproblems accepted) ends AlmostSolved with the constraint and solves
//! without it (clarabel 0.11, the version in Cargo.lock); the default solver trains it.

use asvm_train::examples::{generate, ExampleKind, ExampleOptions};
use asvm_train::train::{train, TrainOptions};
use std::path::Path;

#[test]
fn a_failed_solve_with_the_lmi_is_diagnosed_and_the_default_solver_trains_it() {
    let mut data = generate(ExampleKind::Straight2d, &ExampleOptions { demos: 3, samples: 30, ..Default::default() });
    for c in &mut data.classes {
        for d in &mut c.demos {
            d.velocities.iter_mut().flatten().for_each(|v| *v = -*v);
        }
    }
    // clarabel's path without accepting a reduced-accuracy subproblem fails on this case; the
    // error names the Hessian constraint, the class and what to change.
    let mut o = TrainOptions { sigma: 0.5, ..TrainOptions::default() };
    o.fit.solver = asvm_train::fit::SolverKind::WorkingSet;
    o.fit.qp.accept_almost_solved = false;
    let e = train(&data, Path::new("opp"), &o, &|_, _| {}).expect_err("clarabel alone stalls here").to_string();
    assert!(
        e.contains("the solve with the Hessian constraint H(x*) <= -delta*I")
            && e.contains("lower --hessian-margin or try another --sigma")
            && e.contains("class '"),
        "{e}"
    );
    // The default solver (SMO, then the exact polish or the working set) trains it, with x* a
    // strict maximum of every class, and certification does not fail the fit.
    let mut o = TrainOptions { sigma: 0.5, ..TrainOptions::default() };
    let (plain, _) = train(&data, Path::new("opp"), &o, &|_, _| {}).expect("the default solver trains it");
    assert!(plain.classes.iter().all(|c| c.checks.strict_maximum));
    o.certify.enabled = true;
    let (m, _) = train(&data, Path::new("opp"), &o, &|_, _| {}).expect("certification does not fail the fit");
    assert!(m.certificate.is_some());
    assert!(m.classes.iter().all(|c| c.checks.strict_maximum));
}

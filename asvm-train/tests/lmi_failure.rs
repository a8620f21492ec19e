//! When a solve with the Hessian constraint fails numerically, the error names the constraint and
//! what to change (the trainer solves once more without it to tell), and a failing re-solve ends
//! the certification search with the best model before it instead of failing the fit.
//!
//! The case: the built-in straight-2d set (3 demonstrations of 30 samples per class) with every
//! velocity reversed, so that the demonstrations' Lyapunov constraints ask h to fall towards x*
//! while the Hessian constraint asks for a strict maximum there. At σ = 0.5 the plain fit solves;
//! the third certification round's re-solve of class d ends AlmostSolved (clarabel 0.11, the
//! version in Cargo.lock).

use asvm_train::examples::{generate, ExampleKind, ExampleOptions};
use asvm_train::train::{train, TrainOptions};
use std::path::Path;

#[test]
fn a_failed_resolve_stops_certification_with_the_lmi_diagnosis() {
    let mut data = generate(ExampleKind::Straight2d, &ExampleOptions { demos: 3, samples: 30, ..Default::default() });
    for c in &mut data.classes {
        for d in &mut c.demos {
            d.velocities.iter_mut().flatten().for_each(|v| *v = -*v);
        }
    }
    let mut o = TrainOptions { sigma: 0.5, ..TrainOptions::default() };
    let (plain, _) = train(&data, Path::new("opp"), &o, &|_, _| {}).expect("the plain fit solves");
    assert!(plain.classes.iter().all(|c| c.checks.strict_maximum));
    o.certify.enabled = true;
    let (m, warnings) = train(&data, Path::new("opp"), &o, &|_, _| {}).expect("certification does not fail the fit");
    let cert = m.certificate.as_ref().unwrap();
    let why = cert.stopped.as_deref().expect("the search stopped early");
    assert!(
        why.contains("the solve with the Hessian constraint H(x*) <= -delta*I")
            && why.contains("--hessian-margin 0.01")
            && why.contains("lower --hessian-margin or try another --sigma")
            && why.contains("class '"),
        "{why}"
    );
    assert!(!cert.certified && !cert.budget_spent);
    // The model is the last one that solved, with x* still a strict maximum of every class.
    assert!(m.classes.iter().all(|c| c.checks.strict_maximum));
    let w = warnings.iter().find(|w| w.class == "*").expect("a not-certified warning");
    assert!(w.msg.contains("the search stopped early"), "{}", w.msg);
}
